/* IceT example: depth compositing of float colour, with the depth buffer returned.
 *
 * Like zbuffer_ubyte.c with RGBA float colour. On every other frame ICET_COMPOSITE_ONE_BUFFER is
 * off, so IceT returns the composited depth too (1 where no rank drew), and ICET_ORDERED_COMPOSITE
 * is on with a shuffled icetCompositeOrder: IceT leaves depth ties undefined, numacomp gives a
 * tied pixel to the rank earlier in the composite order (rank order when unordered), which the
 * reference does too. Colour and depth must match the reference exactly. */
#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>
#include <stdio.h>
#include <stdlib.h>

#include "icet_test.h"

int main(int argc, char** argv) {
  static const int tiles[3][4] = {{3, 5, 37, 23}, {0, 0, 1, 1}, {0, 0, 16, 9}};
  const IceTFloat background[4] = {0.25f, 0.5f, 0.75f, 0.5f};
  IceTCommunicator comm;
  IceTContext context;
  IceTInt rank, num_proc;
  IceTInt* order;
  int frame = 0, t, s, si, total;

  MPI_Init(&argc, &argv);
  comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  context = icetCreateContext(comm);
  icetGetIntegerv(ICET_RANK, &rank);
  icetGetIntegerv(ICET_NUM_PROCESSES, &num_proc);
  order = malloc(sizeof(IceTInt) * (size_t)num_proc);

  icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_FLOAT);
  icetSetDepthFormat(ICET_IMAGE_DEPTH_FLOAT);
  icetCompositeMode(ICET_COMPOSITE_MODE_Z_BUFFER);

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
                       0,
                       2000u + (unsigned)frame,
                       0};
        const int display = (num_proc - 1 + frame) % num_proc;
        const int with_depth = frame % 2;
        char what[160];
        Partial part;
        IceTImage image;

        icetResetTiles();
        icetAddTile(f.tile_x, f.tile_y, f.width, f.height, display);
        icetStrategy(kStrategies[s]);
        icetSingleImageStrategy(kSingleImageStrategies[si]);
        icetStateSetInteger(ICET_MAGIC_K, 2 + frame % 5);
        if (with_depth) {
          icetDisable(ICET_COMPOSITE_ONE_BUFFER);
          icetEnable(ICET_ORDERED_COMPOSITE);
          shuffled_order(num_proc, (unsigned)frame, order);
          icetCompositeOrder(order);
        } else {
          icetEnable(ICET_COMPOSITE_ONE_BUFFER);
          icetDisable(ICET_ORDERED_COMPOSITE);
        }
        snprintf(what, sizeof what, "%s/%s tile %dx%d display %d%s", icetGetStrategyName(),
                 icetGetSingleImageStrategyName(), f.width, f.height, display,
                 with_depth ? " ordered, with depth" : "");

        make_partial(&f, rank, &part);
        image = icetCompositeImage(part.color, part.depth, part.has_valid ? part.valid : NULL, NULL,
                                   NULL, background);
        expect_error(ICET_NO_ERROR, what);

        if (rank == display) {
          const long n = (long)f.width * f.height;
          double* rgba = malloc(sizeof(double) * 4 * (size_t)n);
          double* depth = malloc(sizeof(double) * (size_t)n);
          reference_composite(&f, num_proc, with_depth ? order : NULL, NULL, background, 0, rgba,
                              depth);
          compare_with_reference(image, &f, rgba, depth, 0, n, 0.0, with_depth ? 0.0 : -1.0, what);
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
  total = finish_test("icet_zbuffer_float");
  MPI_Finalize();
  return total ? 1 : 0;
}
