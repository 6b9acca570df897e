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
  const IceTFloat background[4] = {0.2f, 0.4f, 0.6f, 1.0f};
  IceTInt rank, num_proc;
  int frame;
  const TestHandles handles =
      start_test(&argc, &argv, ICET_DIAG_ALL_NODES | ICET_DIAG_WARNINGS, &rank, &num_proc);

  icetDisable(ICET_ORDERED_COMPOSITE);

  for (frame = 0; frame < SWEEP_FRAMES; ++frame) {
    const int display = frame % num_proc;
    const TestFrame f = start_sweep_frame(frame, ICET_IMAGE_COLOR_RGBA_UBYTE, 0,
                                          1000u + (unsigned)frame, display, 2 + frame % 7);
    char what[128];
    IceTImage image;

    snprintf(what, sizeof what, "%s/%s tile %dx%d display %d", icetGetStrategyName(),
             icetGetSingleImageStrategyName(), f.width, f.height, display);
    /* Exact: 8-bit values compared after the same /255 on both sides. */
    image =
        composite_and_check(&f, rank, num_proc, display, NULL, background, 0, 1e-12, -1.0, what);
    if (rank == display && icetImageGetDepthFormat(image) != ICET_IMAGE_DEPTH_NONE)
      fail_check("%s: ICET_COMPOSITE_ONE_BUFFER is on, yet the image has depth", what);
  }

  return end_test("icet_zbuffer_ubyte", handles);
}
