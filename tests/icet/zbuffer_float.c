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
  const IceTFloat background[4] = {0.25f, 0.5f, 0.75f, 0.5f};
  IceTInt rank, num_proc, frame;
  const TestHandles handles =
      start_test(&argc, &argv, ICET_DIAG_ALL_NODES | ICET_DIAG_WARNINGS, &rank, &num_proc);
  IceTInt* order = malloc(sizeof(IceTInt) * (size_t)num_proc);

  for (frame = 0; frame < SWEEP_FRAMES; ++frame) {
    const int display = (num_proc - 1 + frame) % num_proc;
    const int with_depth = frame % 2;
    const TestFrame f = start_sweep_frame(frame, ICET_IMAGE_COLOR_RGBA_FLOAT, 0,
                                          2000u + (unsigned)frame, display, 2 + frame % 5);
    char what[160];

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
    composite_and_check(&f, rank, num_proc, display, with_depth ? order : NULL, background, 0, 0.0,
                        with_depth ? 0.0 : -1.0, what);
  }

  free(order);
  return end_test("icet_zbuffer_float", handles);
}
