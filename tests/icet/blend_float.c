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
  const IceTFloat background[4] = {0.1f, 0.3f, 0.5f, 1.0f};
  IceTInt rank, num_proc;
  const TestHandles handles =
      start_test(&argc, &argv, ICET_DIAG_ALL_NODES | ICET_DIAG_WARNINGS, &rank, &num_proc);
  const int ordered = argc > 1 && strcmp(argv[1], "ordered") == 0;
  IceTInt* order = malloc(sizeof(IceTInt) * (size_t)num_proc);
  int frame;

  if (ordered)
    icetEnable(ICET_ORDERED_COMPOSITE);
  else
    icetDisable(ICET_ORDERED_COMPOSITE);

  for (frame = 0; frame < SWEEP_FRAMES; ++frame) {
    const int display = (frame * 3) % num_proc;
    const int correct = frame % 2;
    const TestFrame f = start_sweep_frame(frame, ICET_IMAGE_COLOR_RGBA_FLOAT, 1,
                                          3000u + (unsigned)frame, display, 2 + frame % 7);
    char what[160];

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
    composite_and_check(&f, rank, num_proc, display, ordered ? order : NULL, background, correct,
                        1e-5, -1.0, what);
  }

  free(order);
  return end_test(ordered ? "icet_blend_float ordered" : "icet_blend_float unordered", handles);
}
