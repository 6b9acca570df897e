/* The smallest IceT program: every rank draws one horizontal band of a 16x8 tile at its own
 * depth, IceT composites by depth, the display rank checks the bands. Built outside numacomp's
 * build against an installed numacomp, once with CMake (find_package(numacomp), numacomp::icet)
 * and once with pkg-config (numacomp-icet), by tests/icet/install_test.cmake. */
#include <IceT.h>
#include <IceTMPI.h>
#include <stdio.h>

#define W 16
#define H 8

int main(int argc, char** argv) {
  IceTUByte color[W * H * 4];
  IceTFloat depth[W * H];
  const IceTFloat background[4] = {0.0f, 0.0f, 0.0f, 1.0f};
  IceTCommunicator comm;
  IceTContext context;
  IceTImage image;
  IceTInt rank, size;
  int i, bad = 0;

  MPI_Init(&argc, &argv);
  comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  context = icetCreateContext(comm);
  icetGetIntegerv(ICET_RANK, &rank);
  icetGetIntegerv(ICET_NUM_PROCESSES, &size);

  icetResetTiles();
  icetAddTile(0, 0, W, H, 0);
  icetStrategy(ICET_STRATEGY_REDUCE);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC);
  icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_UBYTE);
  icetSetDepthFormat(ICET_IMAGE_DEPTH_FLOAT);
  icetCompositeMode(ICET_COMPOSITE_MODE_Z_BUFFER);

  /* Rank r covers rows r % H (and every rank the last column, nearest for the highest rank). */
  for (i = 0; i < W * H; ++i) {
    const int x = i % W, y = i / W;
    const int mine = y == rank % H || x == W - 1;
    color[4 * i + 0] = (IceTUByte)(10 * rank + 1);
    color[4 * i + 1] = (IceTUByte)y;
    color[4 * i + 2] = (IceTUByte)x;
    color[4 * i + 3] = 255;
    depth[i] = mine ? 1.0f / (float)(rank + 2) : 1.0f;
  }
  image = icetCompositeImage(color, depth, NULL, NULL, NULL, background);

  if (rank == 0) {
    const IceTUByte* out = icetImageGetColorcub(image);
    for (i = 0; i < W * H; ++i) {
      const int x = i % W, y = i / W;
      int owner = -1, r;
      for (r = 0; r < size; ++r)
        if (y == r % H || x == W - 1) owner = r; /* later ranks are nearer */
      if (owner < 0 ? out[4 * i] != 0 || out[4 * i + 3] != 255
                    : out[4 * i] != 10 * owner + 1 || out[4 * i + 1] != y)
        ++bad;
    }
    printf("hello_icet: %d ranks, %s, %d wrong pixels\n", size, icetGetStrategyName(), bad);
  }
  icetDestroyContext(context);
  icetDestroyMPICommunicator(comm);
  MPI_Finalize();
  return bad ? 1 : 0;
}
