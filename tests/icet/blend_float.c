/* IceT example: blending translucent float images, ordered or unordered.
 *
 *   blend_float ordered     icetCompositeOrder gives a shuffled front-to-back order
 *   blend_float unordered   ICET_ORDERED_COMPOSITE off: IceT leaves the order undefined;
 *                           numacomp blends in rank order, rank 0 in front, and the reference
 *                           uses that order
 *
 * Every rank renders premultiplied RGBA float without depth (ICET_IMAGE_DEPTH_NONE) and IceT
 * composites with the over operator on black; on every other frame
 * ICET_CORRECT_COLORED_BACKGROUND blends the background colour under the result.
 *
 * Tolerance: numacomp blends in float in the order its rounds combine the images; over is
 * associative, so only rounding differs from the double reference. Each over costs one rounding
 * of the product and one of the sum, both at most 2^-24 relative on values in [0, 1], and errors
 * already in an operand are scaled by factors <= 1, so P images (P - 1 overs) and the background
 * (one more) stay within 2 P 2^-24 < 1e-6 for P <= 8. The check uses 1e-5. */
#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "icet_test.h"

int main(int argc, char** argv) {
  static const int tiles[3][4] = {{3, 5, 37, 23}, {0, 0, 1, 1}, {0, 0, 16, 9}};
  const IceTFloat background[4] = {0.1f, 0.3f, 0.5f, 1.0f};
  IceTCommunicator comm;
  IceTContext context;
  IceTInt rank, num_proc;
  IceTInt* order;
  int ordered, frame = 0, t, s, si, total;

  MPI_Init(&argc, &argv);
  ordered = argc > 1 && strcmp(argv[1], "ordered") == 0;
  comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  context = icetCreateContext(comm);
  icetGetIntegerv(ICET_RANK, &rank);
  icetGetIntegerv(ICET_NUM_PROCESSES, &num_proc);
  order = malloc(sizeof(IceTInt) * (size_t)num_proc);

  icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_FLOAT);
  icetSetDepthFormat(ICET_IMAGE_DEPTH_NONE);
  icetCompositeMode(ICET_COMPOSITE_MODE_BLEND);
  if (ordered)
    icetEnable(ICET_ORDERED_COMPOSITE);
  else
    icetDisable(ICET_ORDERED_COMPOSITE);

  for (t = 0; t < 3; ++t)
    for (s = 0; s < NUM_STRATEGIES; ++s) {
      const int uses_si =
          kStrategies[s] == ICET_STRATEGY_SEQUENTIAL || kStrategies[s] == ICET_STRATEGY_REDUCE;
      for (si = 0; si < (uses_si ? NUM_SINGLE_IMAGE_STRATEGIES : 1); ++si, ++frame) {
        TestFrame f = {tiles[t][0],
                       tiles[t][1],
                       tiles[t][2],
                       tiles[t][3],
                       ICET_IMAGE_COLOR_RGBA_FLOAT,
                       1,
                       3000u + (unsigned)frame,
                       0};
        const int display = (frame * 3) % num_proc;
        const int correct = frame % 2;
        char what[160];
        Partial part;
        IceTImage image;

        icetResetTiles();
        icetAddTile(f.tile_x, f.tile_y, f.width, f.height, display);
        icetStrategy(kStrategies[s]);
        icetSingleImageStrategy(kSingleImageStrategies[si]);
        icetStateSetInteger(ICET_MAGIC_K, 2 + frame % 7);
        if (ordered) {
          shuffled_order(num_proc, 7u * (unsigned)frame, order);
          icetCompositeOrder(order);
        }
        if (correct)
          icetEnable(ICET_CORRECT_COLORED_BACKGROUND);
        else
          icetDisable(ICET_CORRECT_COLORED_BACKGROUND);
        snprintf(what, sizeof what, "%s/%s tile %dx%d display %d %s%s", icetGetStrategyName(),
                 icetGetSingleImageStrategyName(), f.width, f.height, display,
                 ordered ? "ordered" : "unordered", correct ? ", background corrected" : "");

        make_partial(&f, rank, &part);
        image = icetCompositeImage(part.color, NULL, part.has_valid ? part.valid : NULL, NULL, NULL,
                                   background);
        expect_error(ICET_NO_ERROR, what);

        if (rank == display) {
          const long n = (long)f.width * f.height;
          double* rgba = malloc(sizeof(double) * 4 * (size_t)n);
          double* depth = malloc(sizeof(double) * (size_t)n);
          reference_composite(&f, num_proc, ordered ? order : NULL, NULL, background, correct, rgba,
                              depth);
          compare_with_reference(image, &f, rgba, depth, 0, n, 1e-5, -1.0, what);
          free(rgba);
          free(depth);
        } else if (!icetImageIsNull(image)) {
          fail_check("%s: a rank that does not display the tile got an image", what);
        }
        free_partial(&part);
      }
    }

  free(order);
  icetDestroyContext(context);
  icetDestroyMPICommunicator(comm);
  total = finish_test(ordered ? "icet_blend_float ordered" : "icet_blend_float unordered");
  MPI_Finalize();
  return total ? 1 : 0;
}
