/* IceT example: the rest of the single-tile API an IceT application may use.
 *
 *   depth_only       ICET_IMAGE_COLOR_NONE: composite depth alone
 *   rgb_float        ICET_IMAGE_COLOR_RGB_FLOAT, opaque colour without alpha
 *   blend_ubyte      8-bit blending, ordered, background corrected
 *   distributed      ICET_COLLECT_IMAGES off: each rank keeps a piece (ICET_VALID_PIXELS_*)
 *   draw_callback    icetDrawCallback + icetDrawFrame with icetBoundingBoxd, a physical render
 *                    size larger than the tile, and ICET_RENDER_EMPTY_IMAGES
 *   state            icetGet* of ranks, tiles, strategies, ICET_MAGIC_K, timings, bytes sent,
 *                    enable flags, image copies, and two contexts
 *
 * Tolerances: selection (z-buffer) results are exact. 8-bit blending rounds every over to the
 * nearest 1/255 (numacomp's rgba8 rule), at most 1/2 unit each, and an error already in an
 * operand is scaled by a factor <= 1, so P images and the background stay within P/2 units
 * (P - 1 overs plus the background). */
#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "icet_test.h"

static IceTInt g_rank, g_size;

static double* alloc_d(long n) {
  return malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
}

static void test_depth_only(void) {
  const float bg[4] = {0, 0, 0, 0};
  TestFrame f = {0, 0, 29, 13, ICET_IMAGE_COLOR_NONE, 0, 11u, 0};
  use_frame(&f, g_size - 1);
  icetStrategy(ICET_STRATEGY_REDUCE);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_BSWAP);
  composite_and_check(&f, g_rank, g_size, g_size - 1, NULL, bg, 0, 0.0, 0.0, "depth_only");
}

static void test_rgb_float(void) {
  const float bg[4] = {0.5f, 0.25f, 0.125f, 1.0f};
  TestFrame f = {2, 1, 23, 17, ICET_IMAGE_COLOR_RGB_FLOAT, 0, 12u, 0};
  use_frame(&f, 0);
  icetStrategy(ICET_STRATEGY_SEQUENTIAL);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_RADIXK);
  icetDisable(ICET_COMPOSITE_ONE_BUFFER);
  composite_and_check(&f, g_rank, g_size, 0, NULL, bg, 0, 0.0, 0.0, "rgb_float");
  icetEnable(ICET_COMPOSITE_ONE_BUFFER);
}

static void test_blend_ubyte(void) {
  const float bg[4] = {0.2f, 0.4f, 0.6f, 1.0f};
  TestFrame f = {0, 0, 31, 19, ICET_IMAGE_COLOR_RGBA_UBYTE, 1, 13u, 0};
  IceTInt* order = malloc(sizeof(IceTInt) * (size_t)g_size);
  const int display = g_size / 2;
  use_frame(&f, display);
  icetStrategy(ICET_STRATEGY_REDUCE);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC);
  icetEnable(ICET_ORDERED_COMPOSITE);
  shuffled_order(g_size, 99u, order);
  icetCompositeOrder(order);
  icetEnable(ICET_CORRECT_COLORED_BACKGROUND);
  /* The background is one more layer: P blends of 8-bit colour, each a rounding of rho = 1/510
   * reaching the result through its colour and (scaled by the colour behind) its alpha, the
   * bound of docs/ACCURACY.md, 2 (L - 1) rho (1 + L rho) for L = P + 1 layers, whatever order
   * the strategy blends them in. */
  const double rho = 0.5 / 255.0;
  composite_and_check(&f, g_rank, g_size, display, order, bg, 1,
                      2.0 * g_size * rho * (1.0 + (g_size + 1) * rho) + 1e-9, -1.0, "blend_ubyte");
  icetDisable(ICET_CORRECT_COLORED_BACKGROUND);
  icetDisable(ICET_ORDERED_COMPOSITE);
  free(order);
}

static void test_distributed(void) {
  const float bg[4] = {0.0f, 0.5f, 1.0f, 1.0f};
  TestFrame f = {0, 0, 27, 11, ICET_IMAGE_COLOR_RGBA_FLOAT, 0, 14u, 0};
  const long n = (long)f.width * f.height;
  int s;
  use_frame(&f, 0);
  icetDisable(ICET_COLLECT_IMAGES);
  for (s = 0; s < NUM_STRATEGIES; ++s) {
    IceTInt tile, offset, num;
    IceTInt* all = malloc(sizeof(IceTInt) * 2 * (size_t)g_size);
    IceTInt mine[2];
    Partial part;
    IceTImage image;
    double *rgba = alloc_d(4 * n), *depth = alloc_d(n);
    char what[96];
    long covered = 0;
    int r;
    icetStrategy(kStrategies[s]);
    snprintf(what, sizeof what, "distributed %s", icetGetStrategyName());
    make_partial(&f, g_rank, &part);
    image = icetCompositeImage(part.color, part.depth, part.has_valid ? part.valid : NULL, NULL,
                               NULL, bg);
    expect_error(ICET_NO_ERROR, what);
    icetGetIntegerv(ICET_VALID_PIXELS_TILE, &tile);
    icetGetIntegerv(ICET_VALID_PIXELS_OFFSET, &offset);
    icetGetIntegerv(ICET_VALID_PIXELS_NUM, &num);
    if (icetImageIsNull(image)) fail_check("%s: no image with ICET_COLLECT_IMAGES off", what);
    if ((num > 0) != (tile == 0)) fail_check("%s: tile %d with %d pixels", what, tile, num);
    reference_composite(&f, g_size, NULL, NULL, bg, 0, rgba, depth);
    compare_with_reference(image, &f, rgba, depth, offset, offset + num, 0.0, -1.0, what);
    /* The pieces of all ranks tile the image exactly once. */
    mine[0] = offset;
    mine[1] = num;
    MPI_Allgather(mine, 2, MPI_INT, all, 2, MPI_INT, MPI_COMM_WORLD);
    for (r = 0; r < g_size; ++r) {
      int q;
      covered += all[2 * r + 1];
      for (q = 0; q < r; ++q)
        if (all[2 * r + 1] > 0 && all[2 * q + 1] > 0 && all[2 * r] < all[2 * q] + all[2 * q + 1] &&
            all[2 * q] < all[2 * r] + all[2 * r + 1])
          fail_check("%s: ranks %d and %d both hold pixels %d..", what, q, r, all[2 * r]);
    }
    if (covered != n) fail_check("%s: the pieces cover %ld of %ld pixels", what, covered, n);
    free(rgba);
    free(depth);
    free(all);
    free_partial(&part);
  }
  icetEnable(ICET_COLLECT_IMAGES);
}

/* --- draw callback ------------------------------------------------------------------------------
 */
static TestFrame g_draw_frame;
static int g_calls;
static IceTInt g_expected_readback[4];
static int g_physical_w = 40, g_physical_h = 20; /* the render window the callback expects */

static void draw(const IceTDouble* projection, const IceTDouble* modelview,
                 const IceTFloat* background, const IceTInt* readback, IceTImage result) {
  const TestFrame* f = &g_draw_frame;
  const int pw = (int)icetImageGetWidth(result), ph = (int)icetImageGetHeight(result);
  IceTBoolean drawing = 0;
  IceTUByte* color = icetImageGetColorub(result);
  IceTFloat* depth = icetImageGetDepthf(result);
  Partial part;
  int x, y;
  ++g_calls;
  icetGetBooleanv(ICET_IS_DRAWING_FRAME, &drawing);
  if (!drawing) fail_check("draw callback: ICET_IS_DRAWING_FRAME is false");
  if (pw != g_physical_w || ph != g_physical_h)
    fail_check("draw callback: render image %dx%d, expected %dx%d", pw, ph, g_physical_w,
               g_physical_h);
  /* The tile (32x16) fills the lower-left of the render window: x' = sx x + sx - 1 with
   * sx = 32 / pw (0.8 in a 40x20 window, 1 in a window of the tile's size). */
  if (fabs(projection[0] - 32.0 / pw) > 1e-12 || fabs(projection[12] - (32.0 / pw - 1)) > 1e-12 ||
      fabs(projection[5] - 16.0 / ph) > 1e-12 || fabs(projection[13] - (16.0 / ph - 1)) > 1e-12 ||
      projection[10] != 1.0 || projection[15] != 1.0)
    fail_check("draw callback: unexpected tile projection (%g %g %g %g)", projection[0],
               projection[12], projection[5], projection[13]);
  if (modelview[0] != 1.0 || modelview[5] != 1.0) fail_check("draw callback: bad modelview");
  if (background[3] != 1.0f) fail_check("draw callback: bad background colour");
  if (memcmp(readback, g_expected_readback, sizeof g_expected_readback) != 0)
    fail_check("draw callback: readback viewport %d %d %d %d, expected %d %d %d %d", readback[0],
               readback[1], readback[2], readback[3], g_expected_readback[0],
               g_expected_readback[1], g_expected_readback[2], g_expected_readback[3]);
  if (!color || !depth) return;
  /* Garbage everywhere, then the rendered pixels inside the readback viewport only. */
  memset(color, 0xAB, (size_t)pw * (size_t)ph * 4);
  for (x = 0; x < pw * ph; ++x) depth[x] = 0.0f;
  make_partial(f, g_rank, &part);
  for (y = readback[1]; y < readback[1] + readback[3]; ++y)
    for (x = readback[0]; x < readback[0] + readback[2]; ++x) {
      const long src = (long)y * f->width + x, dst = (long)y * pw + x;
      memcpy(color + 4 * dst, (unsigned char*)part.color + 4 * src, 4);
      depth[dst] = part.depth[src];
    }
  free_partial(&part);
}

/* Rank r's geometry projects (identity matrices) to pixels [a0, a1) x [b0, b1) of the 32x16 tile;
 * the coordinates are exact binary fractions so the projection is exact. Rank 1 (of several)
 * draws nothing inside the view. */
static void draw_box(int r, IceTInt box[4], double ndc[4]) {
  const int a0 = (r * 5) % 20, a1 = a0 + 8 + r % 5, b0 = (r * 3) % 10, b1 = b0 + 4 + r % 3;
  if (r == 1 && g_size > 1) {
    ndc[0] = 2.0;
    ndc[1] = 3.0;
    ndc[2] = -0.5;
    ndc[3] = 0.5;
    box[0] = box[1] = box[2] = box[3] = 0;
    return;
  }
  ndc[0] = -1.0 + a0 / 16.0;
  ndc[1] = -1.0 + a1 / 16.0;
  ndc[2] = -1.0 + b0 / 8.0;
  ndc[3] = -1.0 + b1 / 8.0;
  box[0] = a0;
  box[1] = b0;
  box[2] = a1 - a0;
  box[3] = b1 - b0;
}

/* Two frames through icetDrawFrame, each checked on the display rank (the last). */
static void draw_and_check(const TestFrame* f, const IceTInt* boxes, const float bg[4],
                           const char* what) {
  const IceTDouble identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  int pass;
  for (pass = 0; pass < 2; ++pass) {
    const IceTImage image = icetDrawFrame(identity, identity, bg);
    expect_error(ICET_NO_ERROR, what);
    if (g_rank == g_size - 1)
      check_against_reference(image, f, g_size, NULL, boxes, bg, 0, 1e-12, -1.0, what);
  }
}

static void test_draw_callback(void) {
  const IceTDouble identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  const float bg[4] = {0.1f, 0.2f, 0.3f, 1.0f};
  TestFrame f = {4, 2, 32, 16, ICET_IMAGE_COLOR_RGBA_UBYTE, 0, 15u, 1};
  IceTInt* boxes = malloc(sizeof(IceTInt) * 4 * (size_t)g_size);
  double ndc[4];
  int r, pass;
  g_draw_frame = f;
  for (r = 0; r < g_size; ++r) draw_box(r, boxes + 4 * r, ndc);
  draw_box(g_rank, g_expected_readback, ndc);
  use_frame(&f, g_size - 1);
  icetStrategy(ICET_STRATEGY_REDUCE);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_RADIXK);
  icetPhysicalRenderSize(40, 20);
  icetDrawCallback(draw);
  icetBoundingBoxd(ndc[0], ndc[1], ndc[2], ndc[3], -0.5, 0.5);
  for (pass = 0; pass < 2; ++pass) {
    IceTImage image;
    IceTDouble render_time;
    const int expect_call = !(g_rank == 1 && g_size > 1) || pass == 1;
    g_calls = 0;
    if (pass == 1) icetEnable(ICET_RENDER_EMPTY_IMAGES);
    image = icetDrawFrame(identity, identity, bg);
    expect_error(ICET_NO_ERROR, "icetDrawFrame");
    if (g_calls != expect_call)
      fail_check("draw callback called %d times, expected %d (pass %d)", g_calls, expect_call,
                 pass);
    icetGetDoublev(ICET_RENDER_TIME, &render_time);
    if (render_time < 0) fail_check("ICET_RENDER_TIME is negative");
    if (g_rank == g_size - 1)
      check_against_reference(image, &f, g_size, NULL, boxes, bg, 0, 1e-12, -1.0, "draw_callback");
  }
  /* After those frames, the last rank loses its callback: every rank fails (the others, which
   * find nothing changed on their side, draw first), then a frame with it back is correct. */
  if (g_rank == g_size - 1) icetDrawCallback(NULL);
  {
    const IceTImage image = icetDrawFrame(identity, identity, bg);
    expect_error(ICET_INVALID_OPERATION, "icetDrawFrame without a callback on the last rank");
    if (!icetImageIsNull(image)) fail_check("a failed icetDrawFrame returned an image");
  }
  icetDrawCallback(draw);
  draw_and_check(&f, boxes, bg, "draw_callback after a frame without a callback");
  icetDisable(ICET_RENDER_EMPTY_IMAGES);
  /* A render window of exactly the tile, rows not interlaced: numacomp lends the callback its
   * Compositor's working image, of which only the readback viewport may count (the callback
   * writes garbage around it). Two frames, so that the first frame's compositing, which leaves
   * that memory undefined, cannot show in the second. */
  icetPhysicalRenderSize(f.width, f.height);
  icetDisable(ICET_INTERLACE_IMAGES);
  g_physical_w = f.width;
  g_physical_h = f.height;
  draw_and_check(&f, boxes, bg, "draw_callback, render window of the tile's size");
  icetEnable(ICET_INTERLACE_IMAGES);
  g_physical_w = 40;
  g_physical_h = 20;
  icetBoundingVertices(0, ICET_VOID, 0, 0, NULL);
  free(boxes);
}

/* --- state ----------------------------------------------------------------------------------- */
static int is_prime(int n) {
  int d;
  if (n < 2) return 0;
  for (d = 2; d * d <= n; ++d)
    if (n % d == 0) return 0;
  return 1;
}

static void test_state(void) {
  IceTInt v[16], rounds, k[32], product = 1, i, magic;
  IceTEnum e;
  IceTDouble total, composite, blend, collect, bytes_d;
  IceTInt bytes_i;
  double bytes_sum = 0;
  IceTBoolean b;

  icetGetIntegerv(ICET_RANK, v);
  icetGetIntegerv(ICET_NUM_PROCESSES, v + 1);
  if (v[0] != g_rank || v[1] != g_size) fail_check("ICET_RANK/ICET_NUM_PROCESSES wrong");

  icetResetTiles();
  icetAddTile(10, 20, 30, 40, 0);
  icetGetIntegerv(ICET_NUM_TILES, v);
  icetGetIntegerv(ICET_GLOBAL_VIEWPORT, v + 1);
  icetGetIntegerv(ICET_TILE_DISPLAYED, v + 5);
  icetGetIntegerv(ICET_DISPLAY_NODES, v + 6);
  if (v[0] != 1 || v[1] != 10 || v[2] != 20 || v[3] != 30 || v[4] != 40 ||
      v[5] != (g_rank == 0 ? 0 : -1) || v[6] != 0)
    fail_check("tile state wrong: %d tiles, viewport %d %d %d %d, displayed %d, display %d", v[0],
               v[1], v[2], v[3], v[4], v[5], v[6]);

  /* Defaults of the enable flags, as IceT's. */
  if (!icetIsEnabled(ICET_FLOATING_VIEWPORT) || icetIsEnabled(ICET_ORDERED_COMPOSITE) ||
      icetIsEnabled(ICET_CORRECT_COLORED_BACKGROUND) || !icetIsEnabled(ICET_COMPOSITE_ONE_BUFFER) ||
      !icetIsEnabled(ICET_INTERLACE_IMAGES) || !icetIsEnabled(ICET_COLLECT_IMAGES) ||
      icetIsEnabled(ICET_RENDER_EMPTY_IMAGES))
    fail_check("enable flags differ from IceT's defaults");

  /* Strategy enums read back as set. */
  icetStrategy(ICET_STRATEGY_VTREE);
  icetGetEnumv(ICET_STRATEGY, &e);
  if (e != ICET_STRATEGY_VTREE || strcmp(icetGetStrategyName(), "Virtual Tree") != 0)
    fail_check("ICET_STRATEGY reads 0x%X (%s)", e, icetGetStrategyName());

  /* ICET_MAGIC_K bounds the radix-k factors (a prime factor above it stays whole). */
  icetStrategy(ICET_STRATEGY_REDUCE);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_RADIXK);
  for (magic = 2; magic <= 8; ++magic) {
    IceTInt got;
    icetStateSetInteger(ICET_MAGIC_K, magic);
    icetGetIntegerv(ICET_MAGIC_K, &got);
    icetGetIntegerv(NUMACOMP_ICET_NUM_ROUNDS, &rounds);
    icetGetIntegerv(NUMACOMP_ICET_K_VECTOR, k);
    for (i = 0, product = 1; i < rounds; ++i) {
      product *= k[i];
      if (k[i] > magic && !is_prime(k[i]))
        fail_check("ICET_MAGIC_K %d: factor %d exceeds it and is not prime", magic, k[i]);
    }
    if (got != magic || product != g_size)
      fail_check("ICET_MAGIC_K %d (reads %d): k-vector multiplies to %d, not %d", magic, got,
                 product, g_size);
  }
  if (g_size == 8) {
    icetStateSetInteger(ICET_MAGIC_K, 4);
    icetGetIntegerv(NUMACOMP_ICET_K_VECTOR, k);
    if (k[0] != 4 || k[1] != 2)
      fail_check("8 ranks, ICET_MAGIC_K 4: k = %d,%d not 4,2", k[0], k[1]);
  }
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_BSWAP);
  icetGetIntegerv(NUMACOMP_ICET_NUM_ROUNDS, &rounds);
  icetGetIntegerv(NUMACOMP_ICET_FOLDED_RANKS, v);
  if ((1 << rounds) + v[0] != g_size || (1 << rounds) > g_size)
    fail_check("binary swap at %d ranks: %d rounds and %d folded", g_size, rounds, v[0]);
  if (g_rank == 0) printf("schedule for BSWAP: %s\n", numacompIcetGetScheduleName());

  /* Timings and bytes after a frame. */
  {
    const float bg[4] = {0, 0, 0, 1};
    TestFrame f = {0, 0, 64, 32, ICET_IMAGE_COLOR_RGBA_FLOAT, 0, 16u, 0};
    use_frame(&f, 0);
    composite_and_check(&f, g_rank, g_size, 0, NULL, bg, 0, 0.0, -1.0, "state frame");
  }
  icetGetDoublev(ICET_TOTAL_DRAW_TIME, &total);
  icetGetDoublev(ICET_COMPOSITE_TIME, &composite);
  icetGetDoublev(ICET_BLEND_TIME, &blend);
  icetGetDoublev(ICET_COLLECT_TIME, &collect);
  icetGetDoublev(ICET_BYTES_SENT, &bytes_d);
  icetGetIntegerv(ICET_BYTES_SENT, &bytes_i);
  if (!(total >= composite && composite >= 0 && blend >= 0 && collect >= 0 &&
        total >= blend + collect - 1e-6))
    fail_check("times inconsistent: total %g composite %g blend %g collect %g", total, composite,
               blend, collect);
  if (bytes_d != (double)bytes_i) fail_check("ICET_BYTES_SENT %g vs %d", bytes_d, bytes_i);
  MPI_Allreduce(&bytes_d, &bytes_sum, 1, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD);
  if ((g_size > 1) != (bytes_sum > 0))
    fail_check("ICET_BYTES_SENT summed over ranks is %g with %d ranks", bytes_sum, g_size);
  icetGetIntegerv(ICET_FRAME_COUNT, v);
  if (v[0] < 1) fail_check("ICET_FRAME_COUNT is %d", v[0]);
  icetGetBooleanv(ICET_IS_DRAWING_FRAME, &b);
  if (b) fail_check("ICET_IS_DRAWING_FRAME true outside a frame");
}

static void test_image_copies_and_contexts(void) {
  const float bg[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  TestFrame f = {0, 0, 5, 3, ICET_IMAGE_COLOR_RGBA_UBYTE, 0, 17u, 0};
  Partial part;
  IceTImage image;
  IceTContext first = icetGetContext(), second;
  IceTCommunicator comm;
  IceTEnum format;
  use_frame(&f, 0);
  icetDisable(ICET_COMPOSITE_ONE_BUFFER);
  make_partial(&f, g_rank, &part);
  image = icetCompositeImage(part.color, part.depth, part.has_valid ? part.valid : NULL, NULL, NULL,
                             bg);
  expect_error(ICET_NO_ERROR, "copies frame");
  if (g_rank == 0) {
    IceTFloat fl[4 * 15], d[15];
    IceTUByte ub[4 * 15];
    const IceTUByte* c8 = icetImageGetColorcub(image);
    const IceTFloat* dd = icetImageGetDepthcf(image);
    int i;
    icetImageCopyColorf(image, fl, ICET_IMAGE_COLOR_RGBA_FLOAT);
    icetImageCopyColorub(image, ub, ICET_IMAGE_COLOR_RGBA_UBYTE);
    icetImageCopyDepthf(image, d, ICET_IMAGE_DEPTH_FLOAT);
    expect_error(ICET_NO_ERROR, "image copies");
    if (icetImageGetNumPixels(image) != 15) fail_check("icetImageGetNumPixels is not 15");
    for (i = 0; i < 60; ++i)
      if (fl[i] != c8[i] / 255.0f || ub[i] != c8[i]) fail_check("copy of channel %d differs", i);
    for (i = 0; i < 15; ++i)
      if (d[i] != dd[i]) fail_check("depth copy of pixel %d differs", i);
    if (icetImageGetColorcf(image) != NULL) fail_check("float colour of a ubyte image");
    expect_error(ICET_INVALID_OPERATION, "icetImageGetColorcf on a ubyte image");
  }
  free_partial(&part);
  icetEnable(ICET_COMPOSITE_ONE_BUFFER);

  /* A second context has its own state; destroying the current context leaves none current. */
  comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  second = icetCreateContext(comm);
  icetDestroyMPICommunicator(comm);
  if (icetGetContext() != second) fail_check("a new context is not current");
  icetGetEnumv(ICET_COLOR_FORMAT, &format);
  if (format != ICET_IMAGE_COLOR_RGBA_UBYTE) fail_check("new context colour format 0x%X", format);
  icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_FLOAT);
  icetSetContext(first);
  icetGetEnumv(ICET_COLOR_FORMAT, &format);
  if (format != ICET_IMAGE_COLOR_RGBA_UBYTE) fail_check("contexts share state");
  icetSetContext(second);
  icetDestroyContext(second);
  if (icetGetContext() != NULL) fail_check("destroyed context still current");
  icetSetContext(first);
}

int main(int argc, char** argv) {
  IceTCommunicator comm;
  IceTContext context;
  int total;
  MPI_Init(&argc, &argv);
  comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  context = icetCreateContext(comm);
  icetDestroyMPICommunicator(comm); /* the context keeps its own duplicate */
  icetGetIntegerv(ICET_RANK, &g_rank);
  icetGetIntegerv(ICET_NUM_PROCESSES, &g_size);

  test_depth_only();
  test_rgb_float();
  test_blend_ubyte();
  test_distributed();
  test_draw_callback();
  test_state();
  test_image_copies_and_contexts();

  icetDestroyContext(context);
  total = finish_test("icet_features");
  MPI_Finalize();
  return total ? 1 : 0;
}
