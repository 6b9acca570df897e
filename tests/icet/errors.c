/* IceT example: what an IceT application sees when it misuses the API.
 *
 * Every misuse must raise IceT's error code (icetGetError), print a diagnostic, leave the state
 * usable and, for the collective calls, give every rank the same error and a null image without
 * any rank blocking. Each case is followed by icetGetError() == ICET_NO_ERROR checks where the
 * call is valid, and the program ends with a correct frame to show the context still works. */
#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "icet_test.h"

static IceTInt g_rank, g_size;

/* A collective call must fail on every rank with `code` and return the null image. */
static void expect_collective_failure(IceTImage image, IceTEnum code, const char* what) {
  expect_error(code, what);
  if (!icetImageIsNull(image)) fail_check("%s: returned an image", what);
}

static void test_tiles(void) {
  IceTInt n;
  icetResetTiles();
  if (icetAddTile(0, 0, 8, 8, 0) != 0) fail_check("the first tile is not tile 0");
  expect_error(ICET_NO_ERROR, "first icetAddTile");
  /* As in IceT, a process displays at most one tile. */
  if (icetAddTile(8, 0, 8, 8, 0) != -1) fail_check("a second tile on display rank 0 was accepted");
  expect_error(ICET_INVALID_VALUE, "icetAddTile with a display rank used twice");
  icetGetIntegerv(ICET_NUM_TILES, &n);
  if (n != 1) fail_check("after the refused tile there are %d tiles", n);
  if (g_size > 1) {
    if (icetAddTile(8, 0, 8, 8, g_size - 1) != 1) fail_check("the second tile is not tile 1");
    expect_error(ICET_NO_ERROR, "second icetAddTile");
    icetGetIntegerv(ICET_NUM_TILES, &n);
    if (n != 2) fail_check("after a second tile there are %d tiles", n);
  }
  icetResetTiles();
  if (icetAddTile(0, 0, 8, 8, g_size) != -1) fail_check("display rank out of range accepted");
  expect_error(ICET_INVALID_VALUE, "icetAddTile with an invalid display rank");
  if (icetAddTile(0, 0, 0, 8, 0) != -1) fail_check("an empty tile was accepted");
  expect_error(ICET_INVALID_VALUE, "icetAddTile with width 0");
}

static void test_bad_enums(void) {
  IceTInt v;
  IceTEnum e;
  icetSetColorFormat((IceTEnum)0x1234);
  expect_error(ICET_INVALID_ENUM, "icetSetColorFormat(0x1234)");
  icetSetDepthFormat(ICET_IMAGE_COLOR_RGBA_UBYTE);
  expect_error(ICET_INVALID_ENUM, "icetSetDepthFormat(a colour format)");
  icetCompositeMode(ICET_STRATEGY_DIRECT);
  expect_error(ICET_INVALID_ENUM, "icetCompositeMode(a strategy)");
  icetStrategy(ICET_SINGLE_IMAGE_STRATEGY_BSWAP);
  expect_error(ICET_INVALID_ENUM, "icetStrategy(a single image strategy)");
  icetSingleImageStrategy(ICET_STRATEGY_REDUCE);
  expect_error(ICET_INVALID_ENUM, "icetSingleImageStrategy(a strategy)");
  icetGetIntegerv((IceTEnum)0x0FFF, &v);
  expect_error(ICET_INVALID_ENUM, "icetGetIntegerv(0x0FFF)");
  icetEnable(ICET_RANK);
  expect_error(ICET_INVALID_VALUE, "icetEnable(ICET_RANK)");
  icetIsEnabled((IceTEnum)0x9999);
  expect_error(ICET_INVALID_VALUE, "icetIsEnabled(0x9999)");
  icetGetEnumv(ICET_COMPOSITE_TIME, &e);
  expect_error(ICET_BAD_CAST, "icetGetEnumv(ICET_COMPOSITE_TIME)");
  /* ICET_MAGIC_K and ICET_MAX_IMAGE_SPLIT take any value, as in IceT (state.c); the state the
   * layer keeps itself cannot be set. */
  icetStateSetInteger(ICET_RANK, 3);
  expect_error(ICET_INVALID_OPERATION, "icetStateSetInteger(ICET_RANK)");
  /* The state is unchanged by the refused calls. */
  icetGetEnumv(ICET_COLOR_FORMAT, &e);
  if (e != ICET_IMAGE_COLOR_RGBA_UBYTE) fail_check("colour format changed to 0x%X", e);
  icetGetIntegerv(ICET_RANK, &v);
  if (v != g_rank) fail_check("ICET_RANK changed to %d", v);
}

static void test_composite_order(void) {
  IceTInt* order = malloc(sizeof(IceTInt) * (size_t)g_size);
  int i;
  for (i = 0; i < g_size; ++i) order[i] = 0; /* rank 0 listed P times */
  icetCompositeOrder(order);
  expect_error(g_size > 1 ? ICET_INVALID_VALUE : ICET_NO_ERROR, "icetCompositeOrder(0, 0, ...)");
  for (i = 0; i < g_size; ++i) order[i] = g_size - 1 - i;
  icetCompositeOrder(order);
  expect_error(ICET_NO_ERROR, "icetCompositeOrder(reversed)");
  free(order);
}

/* A frame whose ranks disagree fails on every rank with ICET_INVALID_VALUE; on one rank there is
 * nobody to disagree with, and the frame succeeds. */
static void expect_disagreement(IceTImage image, const char* what, const char* what_alone) {
  if (g_size > 1)
    expect_collective_failure(image, ICET_INVALID_VALUE, what);
  else
    expect_error(ICET_NO_ERROR, what_alone);
}

static void test_frames(void) {
  const float bg[4] = {0, 0, 0, 1};
  TestFrame f = {0, 0, 9, 7, ICET_IMAGE_COLOR_RGBA_UBYTE, 0, 21u, 0};
  Partial part;
  IceTImage image;
  make_partial(&f, g_rank, &part);
  icetResetTiles();
  icetAddTile(0, 0, f.width, f.height, 0);

  /* No strategy chosen yet (IceT has no default). */
  image = icetCompositeImage(part.color, part.depth, NULL, NULL, NULL, bg);
  expect_collective_failure(image, ICET_INVALID_ENUM, "composite without a strategy");
  icetStrategy(ICET_STRATEGY_REDUCE);

  /* One rank forgets its colour buffer: every rank fails, none blocks. */
  image = icetCompositeImage(g_rank == g_size - 1 ? NULL : part.color, part.depth, NULL, NULL, NULL,
                             bg);
  expect_collective_failure(image, ICET_INVALID_VALUE, "NULL colour buffer on the last rank");

  /* The ranks disagree on the tile size: the frame's agreement refuses it on all ranks. */
  icetResetTiles();
  icetAddTile(0, 0, g_rank == 0 && g_size > 1 ? f.width - 1 : f.width, f.height, 0);
  image = icetCompositeImage(part.color, part.depth, part.has_valid ? part.valid : NULL, NULL, NULL,
                             bg);
  expect_disagreement(image, "tile sizes that differ between ranks", "one rank, one tile size");
  /* The last rank defines a second tile the others lack: they would composite different
   * sequences of tiles, so every rank fails instead of blocking. */
  icetResetTiles();
  icetAddTile(0, 0, f.width, f.height, 0);
  if (g_size > 1 && g_rank == g_size - 1) icetAddTile(0, f.height, f.width, 1, g_size - 1);
  image = icetCompositeImage(part.color, part.depth, NULL, NULL, NULL, bg);
  expect_disagreement(image, "tile counts that differ between ranks", "one rank, one tile");
  icetResetTiles();
  icetAddTile(0, 0, f.width, f.height, 0);

  /* z-buffer compositing without depth, blending without alpha, drawing without a callback. */
  icetSetDepthFormat(ICET_IMAGE_DEPTH_NONE);
  image = icetCompositeImage(part.color, NULL, NULL, NULL, NULL, bg);
  expect_collective_failure(image, ICET_INVALID_OPERATION, "z-buffer mode without depth");
  icetSetColorFormat(ICET_IMAGE_COLOR_RGB_FLOAT);
  icetCompositeMode(ICET_COMPOSITE_MODE_BLEND);
  image = icetCompositeImage(part.color, NULL, NULL, NULL, NULL, bg);
  expect_collective_failure(image, ICET_INVALID_OPERATION, "blending RGB colour");
  icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_UBYTE);
  icetSetDepthFormat(ICET_IMAGE_DEPTH_FLOAT);
  icetCompositeMode(ICET_COMPOSITE_MODE_Z_BUFFER);
  image = icetDrawFrame(NULL, NULL, bg);
  expect_collective_failure(image, ICET_INVALID_OPERATION, "icetDrawFrame without a callback");

  /* Blending with a depth format set works, with IceT's warning that depth is ignored. */
  icetCompositeMode(ICET_COMPOSITE_MODE_BLEND);
  image = icetCompositeImage(part.color, NULL, NULL, NULL, NULL, bg);
  expect_error(ICET_INVALID_VALUE, "blend with ICET_IMAGE_DEPTH_FLOAT (a warning)");
  if (g_rank == 0 && icetImageIsNull(image)) fail_check("blend with depth format: no image");
  icetCompositeMode(ICET_COMPOSITE_MODE_Z_BUFFER);

  /* Accessors of the wrong type fail without crashing. */
  image = icetCompositeImage(part.color, part.depth, part.has_valid ? part.valid : NULL, NULL, NULL,
                             bg);
  expect_error(ICET_NO_ERROR, "a correct frame after the errors");
  if (g_rank == 0) {
    IceTFloat dummy[4];
    if (icetImageGetColorf(image) != NULL) fail_check("float colour of a ubyte image");
    expect_error(ICET_INVALID_OPERATION, "icetImageGetColorf on a ubyte image");
    if (icetImageGetDepthf(image) != NULL) fail_check("depth with ICET_COMPOSITE_ONE_BUFFER");
    expect_error(ICET_INVALID_OPERATION, "icetImageGetDepthf without depth");
    icetImageCopyColorf(image, dummy, ICET_IMAGE_COLOR_RGBA_UBYTE);
    expect_error(ICET_INVALID_ENUM, "icetImageCopyColorf to ubyte");
    check_against_reference(image, &f, g_size, NULL, NULL, bg, 0, 1e-12, -1.0,
                            "frame after errors");
  }
  if (icetImageGetColorub(icetImageNull()) != NULL) fail_check("colour of the null image");
  expect_error(ICET_INVALID_OPERATION, "icetImageGetColorub(null image)");
  if (icetImageGetWidth(icetImageNull()) != 0) fail_check("the null image has a width");
  free_partial(&part);
}

/* Frames after frames that succeeded, whose agreement the ranks may skip where nothing changed:
 * a change or an error on one rank still gives every rank the same outcome, and the frames
 * after it composite correctly. Under the root plan (small frames among crowded ranks) and
 * binary swap, whose frames load in an agreement of their own. */
static void good_frames(const TestFrame* f, int n, const float bg[4], const char* what) {
  int i;
  for (i = 0; i < n; ++i)
    composite_and_check(f, g_rank, g_size, 0, NULL, bg, 0, f->blend ? 2e-6 : 1e-12, -1.0, what);
}

static void test_standing_agreement(void) {
  const float bg[4] = {0, 0, 0, 1};
  const IceTEnum si[2] = {ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC, ICET_SINGLE_IMAGE_STRATEGY_BSWAP};
  int s;
  icetStrategy(ICET_STRATEGY_SEQUENTIAL);
  for (s = 0; s < 2; ++s) {
    TestFrame z = {0, 0, 13, 11, ICET_IMAGE_COLOR_RGBA_UBYTE, 0, 31u + (unsigned)s, 1};
    TestFrame b = {0, 0, 13, 11, ICET_IMAGE_COLOR_RGBA_FLOAT, 1, 41u + (unsigned)s, 1};
    Partial part;
    IceTImage image;
    icetSingleImageStrategy(si[s]);
    use_frame(&z, 0);
    good_frames(&z, 3, bg, "steady frames");

    /* One rank forgets its colour buffer. */
    make_partial(&z, g_rank, &part);
    image = icetCompositeImage(g_rank == g_size - 1 ? NULL : part.color, part.depth, NULL, NULL,
                               NULL, bg);
    expect_collective_failure(image, ICET_INVALID_VALUE, "NULL colour after steady frames");
    good_frames(&z, 2, bg, "frames after a NULL colour");

    /* One rank changes its tile: the ranks disagree. */
    icetResetTiles();
    icetAddTile(0, 0, g_rank == 0 && g_size > 1 ? z.width - 1 : z.width, z.height, 0);
    image = icetCompositeImage(part.color, part.depth, NULL, NULL, NULL, bg);
    expect_disagreement(image, "a tile changed on one rank after steady frames",
                        "one rank, a tile changed after steady frames");
    use_frame(&z, 0);
    good_frames(&z, 2, bg, "frames after the tile sizes agree again");
    /* One rank moves its tile, which keeps its size (and Compositor). */
    icetResetTiles();
    icetAddTile(g_rank == 0 && g_size > 1 ? 1 : 0, 0, z.width, z.height, 0);
    image = icetCompositeImage(part.color, part.depth, NULL, NULL, NULL, bg);
    expect_disagreement(image, "a tile moved on one rank after steady frames",
                        "one rank, a tile moved after steady frames");
    free_partial(&part);
    use_frame(&z, 0);
    good_frames(&z, 2, bg, "frames after the tiles agree again");

    /* Every rank changes its mode, format and tile size together. */
    use_frame(&b, 0);
    good_frames(&b, 2, bg, "blend frames after z frames");

    /* A NaN on one rank's colour, found while compositing: every rank fails. */
    make_partial(&b, g_rank, &part);
    if (g_rank == g_size - 1) ((float*)part.color)[4 * 17 + 1] = (float)NAN;
    image = icetCompositeImage(part.color, NULL, NULL, NULL, NULL, bg);
    expect_collective_failure(image, ICET_INVALID_VALUE, "a NaN after steady frames");
    free_partial(&part);
    good_frames(&b, 2, bg, "frames after a NaN");

    /* A NaN on rank 0 while the last rank changes its tile in the same frame: rank 0's error is
     * the frame's on every rank, the changed one's too. */
    make_partial(&b, g_rank, &part);
    if (g_rank == 0) ((float*)part.color)[4 * 3] = (float)NAN;
    icetResetTiles();
    icetAddTile(0, 0, g_rank == g_size - 1 ? b.width - 1 : b.width, b.height, 0);
    image = icetCompositeImage(part.color, NULL, NULL, NULL, NULL, bg);
    expect_collective_failure(image, ICET_INVALID_VALUE, "a changed tile and a NaN");
    free_partial(&part);
    use_frame(&b, 0);
    good_frames(&b, 2, bg, "frames after a changed tile and a NaN");
  }
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC);

  /* A grid of two tiles side by side, composited as one display: a NULL buffer on one rank after
   * steady frames fails every rank, and the frames after it succeed. */
  if (g_size > 1) {
    TestFrame g = {0, 0, 26, 11, ICET_IMAGE_COLOR_RGBA_UBYTE, 0, 51u, 1};
    Partial part;
    IceTImage image;
    int i;
    use_frame_formats(&g);
    icetResetTiles();
    icetAddTile(0, 0, 13, 11, 0);
    icetAddTile(13, 0, 13, 11, g_size - 1);
    make_partial(&g, g_rank, &part);
    for (i = 0; i < 5; ++i) {
      const int broken = i == 2 && g_rank == 1;
      image = icetCompositeImage(broken ? NULL : part.color, part.depth, NULL, NULL, NULL, bg);
      if (i == 2) {
        expect_collective_failure(image, ICET_INVALID_VALUE, "NULL colour in a steady grid");
      } else {
        expect_error(ICET_NO_ERROR, "a steady grid frame");
        if ((g_rank == 0 || g_rank == g_size - 1) && icetImageIsNull(image))
          fail_check("a steady grid frame: no image on a display rank");
      }
    }
    free_partial(&part);
  }
}

static void test_no_context(void) {
  IceTContext saved = icetGetContext();
  IceTInt v = -7;
  IceTCommunicator custom;
  icetSetContext(NULL);
  icetGetIntegerv(ICET_RANK, &v);
  expect_error(ICET_INVALID_OPERATION, "icetGetIntegerv with no context");
  if (v != -7) fail_check("icetGetIntegerv wrote without a context");
  if (icetCompositeImage(NULL, NULL, NULL, NULL, NULL, NULL).opaque_internals != NULL)
    fail_check("icetCompositeImage without a context returned an image");
  expect_error(ICET_INVALID_OPERATION, "icetCompositeImage with no context");
  /* A communicator that is not numacomp's MPI one cannot make a context. */
  custom = calloc(1, sizeof(*custom));
  if (icetCreateContext(custom) != NULL) fail_check("a foreign communicator made a context");
  expect_error(ICET_INVALID_VALUE, "icetCreateContext(foreign communicator)");
  free(custom);
  if (icetCreateMPICommunicator(MPI_COMM_NULL) != ICET_COMM_NULL)
    fail_check("MPI_COMM_NULL made a communicator");
  icetSetContext(saved);
  expect_error(ICET_NO_ERROR, "icetSetContext(saved)");
}

int main(int argc, char** argv) {
  const TestHandles handles =
      start_test(&argc, &argv, ICET_DIAG_ERRORS | ICET_DIAG_ROOT_NODE, &g_rank, &g_size);
  /* Errors only, from rank 0: the cases below raise many on purpose. */
  expect_error(ICET_NO_ERROR, "a new context");
  test_tiles();
  test_bad_enums();
  test_composite_order();
  test_frames();
  test_standing_agreement();
  test_no_context();

  return end_test("icet_errors", handles);
}
