/* IceT example: depth compositing of 8-bit colour, as an IceT application does it.
 *
 * Every rank renders its part of the scene into an RGBA8 colour buffer and a float depth buffer
 * (rows bottom to top, as OpenGL reads them back; here the "renderer" is a generator), and IceT
 * composites them with icetCompositeImage. The display rank compares the tile with a serial
 * reference bit for bit: depth compositing only selects fragments, nothing is rounded, and the
 * background fills pixels no rank drew (with IceT's truncated 8-bit background colour).
 *
 * It runs every strategy and single-image strategy on three tiles (one offset in the display, one
 * of a single pixel), with the display rank and ICET_MAGIC_K changing from frame to frame. */
#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>
#include <stdio.h>
#include <stdlib.h>

#include "icet_test.h"

int main(int argc, char** argv) {
  static const int tiles[3][4] = {{3, 5, 37, 23}, {0, 0, 1, 1}, {0, 0, 16, 9}};
  const IceTFloat background[4] = {0.2f, 0.4f, 0.6f, 1.0f};
  IceTCommunicator comm;
  IceTContext context;
  IceTInt rank, num_proc;
  int frame = 0, t, s, si, total;

  MPI_Init(&argc, &argv);
  comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  context = icetCreateContext(comm);
  icetGetIntegerv(ICET_RANK, &rank);
  icetGetIntegerv(ICET_NUM_PROCESSES, &num_proc);

  icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_UBYTE);
  icetSetDepthFormat(ICET_IMAGE_DEPTH_FLOAT);
  icetCompositeMode(ICET_COMPOSITE_MODE_Z_BUFFER);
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
                       ICET_IMAGE_COLOR_RGBA_UBYTE,
                       0,
                       1000u + (unsigned)frame,
                       0};
        const int display = frame % num_proc;
        char what[128];
        Partial part;
        IceTImage image;

        icetResetTiles();
        icetAddTile(f.tile_x, f.tile_y, f.width, f.height, display);
        icetStrategy(kStrategies[s]);
        icetSingleImageStrategy(kSingleImageStrategies[si]);
        icetStateSetInteger(ICET_MAGIC_K, 2 + frame % 7);
        snprintf(what, sizeof what, "%s/%s tile %dx%d display %d", icetGetStrategyName(),
                 icetGetSingleImageStrategyName(), f.width, f.height, display);

        make_partial(&f, rank, &part);
        image = icetCompositeImage(part.color, part.depth, part.has_valid ? part.valid : NULL, NULL,
                                   NULL, background);
        expect_error(ICET_NO_ERROR, what);

        if (rank == display) {
          const long n = (long)f.width * f.height;
          double* rgba = malloc(sizeof(double) * 4 * (size_t)n);
          double* depth = malloc(sizeof(double) * (size_t)n);
          reference_composite(&f, num_proc, NULL, NULL, background, 0, rgba, depth);
          /* Exact: 8-bit values compared after the same /255 on both sides. */
          compare_with_reference(image, &f, rgba, depth, 0, n, 1e-12, -1.0, what);
          if (icetImageGetDepthFormat(image) != ICET_IMAGE_DEPTH_NONE)
            fail_check("%s: ICET_COMPOSITE_ONE_BUFFER is on, yet the image has depth", what);
          free(rgba);
          free(depth);
        } else if (!icetImageIsNull(image)) {
          fail_check("%s: a rank that does not display the tile got an image", what);
        }
        free_partial(&part);
      }
    }

  icetDestroyContext(context);
  icetDestroyMPICommunicator(comm);
  total = finish_test("icet_zbuffer_ubyte");
  MPI_Finalize();
  return total ? 1 : 0;
}
