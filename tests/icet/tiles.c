/* IceT example: tiled displays.
 *
 *   composite   icetCompositeImage of global-viewport buffers onto displays of 1x1, 2x1, 2x2 and
 *               3x1 tiles of 64x48 (one with the display offset from the origin, one with two
 *               tiles that overlap), z-buffer (ubyte and float colour, with the depth returned
 *               on every other frame) and blend (float, ordered, with and without background
 *               correction), ICET_STRATEGY_SEQUENTIAL and ICET_STRATEGY_REDUCE with several
 *               single-image strategies, DIRECT and VTREE; per-rank valid pixels viewports that
 *               cross tile borders, and one rank whose bounds miss every tile; the same on random
 *               layouts (grids of equal and of unequal columns, loose tiles that overlap or leave
 *               gaps), two by default, ICET_TEST_RANDOM_LAYOUTS=N and ICET_TEST_SEED=S for more
 *   distributed ICET_COLLECT_IMAGES off: each rank's piece of the last tile, as IceT's sequential
 *               strategy leaves it
 *   draw        icetDrawFrame with a draw callback that renders each rank's geometry through the
 *               projection it is given: boxes that cross tile borders and fit the physical render
 *               size (IceT's floating viewport, rendered once for every tile it covers), boxes
 *               larger than it (rendered once per tile with the tile's projection), a box inside
 *               one tile and a box that misses the display, on the largest of the 1x1, 2x1 and
 *               2x2 layouts the ranks allow, the 3x1 display offset from the origin and the
 *               overlapping tiles; ICET_FLOATING_VIEWPORT on and off;
 *               render windows of the tile size and larger; ICET_RENDER_EMPTY_IMAGES (every tile
 *               drawn, garbage left where the readback viewport is empty)
 *   state       icetAddTile, icetResetTiles and the tile state (ICET_NUM_TILES,
 *               ICET_TILE_VIEWPORTS, ICET_GLOBAL_VIEWPORT, ICET_DISPLAY_NODES,
 *               ICET_TILE_DISPLAYED, ICET_TILE_MAX_WIDTH/HEIGHT, contained tiles)
 *
 * Every tile's image, on its display rank, is checked against the same serial double reference
 * of the whole display (tests/icet/icet_test.c), cut to the tile: a tile that got another tile's
 * pixels, pixels shifted by the tile's offset, or a contribution of a rank whose geometry misses
 * the tile shows as wrong pixels, since every rank's fragments are random. Ranks that display no
 * tile must get the null image.
 *
 * IceT lets a process display at most one tile, so a layout of more tiles than ranks cannot be
 * defined; such layouts are skipped (at 1 rank only 1x1 runs, at 2 and 3 ranks no 2x2).
 *
 * Tolerances: z-buffer results are exact (selection). Float blending rounds each over twice at
 * 2^-24 relative, and errors already in an operand are scaled by factors <= 1, so P images and
 * the background stay within 2 (P + 1) 2^-24 < 1e-6 for P <= 5; the check uses 1e-5, far below
 * the difference any wrong fragment makes. */
#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "icet_test.h"

#define TILE_W 64
#define TILE_H 48

static IceTInt g_rank, g_size;

typedef struct {
  const char* name;
  int num_tiles;
  IceTInt viewports[4 * 4]; /* x, y, width, height of each tile */
} Layout;

static const Layout kLayouts[] = {
    {"1x1", 1, {0, 0, TILE_W, TILE_H}},
    {"2x1", 2, {0, 0, TILE_W, TILE_H, TILE_W, 0, TILE_W, TILE_H}},
    {"2x2",
     4,
     {0, 0, TILE_W, TILE_H, TILE_W, 0, TILE_W, TILE_H, 0, TILE_H, TILE_W, TILE_H, TILE_W, TILE_H,
      TILE_W, TILE_H}},
    {"3x1 offset",
     3,
     {7, 5, TILE_W, TILE_H, 7 + TILE_W, 5, TILE_W, TILE_H, 7 + 2 * TILE_W, 5, TILE_W, TILE_H}},
    /* Two tiles that share 16 columns, the second also shifted up by 8 rows: the global viewport
     * has corners no tile covers. */
    {"2x1 overlapping", 2, {0, 0, TILE_W, TILE_H, TILE_W - 16, 8, TILE_W, TILE_H}},
};
#define NUM_LAYOUTS 5

/* Random layouts for the composite checks, a pure function of (seed, number), so that every rank
 * builds the same: grids of equal-width columns (which the IceT layer composites as one display),
 * grids whose columns differ in width, and loose tiles that may overlap or leave gaps, at most
 * four tiles and at most one a rank, tiles of 1 to 40 x 1 to 30 pixels anywhere near the origin.
 * ICET_TEST_RANDOM_LAYOUTS=N (default 2) and ICET_TEST_SEED=S run others or more. */
static unsigned long long g_rng;
static int rnd(int n) {
  g_rng = g_rng * 6364136223846793005ull + 1442695040888963407ull;
  return (int)((g_rng >> 33) % (unsigned long long)n);
}

static Layout random_layout(int k) {
  static char names[64][48];
  Layout l;
  const int most = g_size < 4 ? g_size : 4;
  const int kind = rnd(3);
  int i;
  memset(&l, 0, sizeof l);
  snprintf(names[k % 64], sizeof names[0], "random %d (%s)", k,
           kind == 0   ? "grid"
           : kind == 1 ? "uneven grid"
                       : "loose");
  l.name = names[k % 64];
  if (kind < 2) {
    int cols = 1 + rnd(most), rows, c, r, x, y;
    const int w = 1 + rnd(40), ox = rnd(9), oy = rnd(9);
    rows = 1 + rnd(most / cols);
    l.num_tiles = cols * rows;
    for (r = 0, y = oy; r < rows; ++r) {
      const int h = 1 + rnd(30);
      for (c = 0, x = ox; c < cols; ++c) {
        const int cw = kind == 0 ? w : 1 + rnd(40);
        IceTInt* v = l.viewports + 4 * (r * cols + c);
        v[0] = x;
        v[1] = y;
        v[2] = cw;
        v[3] = h;
        x += cw;
      }
      y += h;
    }
  } else {
    l.num_tiles = 1 + rnd(most);
    for (i = 0; i < l.num_tiles; ++i) {
      IceTInt* v = l.viewports + 4 * i;
      v[0] = rnd(50);
      v[1] = rnd(40);
      v[2] = 1 + rnd(40);
      v[3] = 1 + rnd(30);
    }
  }
  return l;
}

static double* alloc_d(long n) {
  return malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
}

/* The global viewport of a layout: the bounding box of its tiles. */
static void global_viewport(const Layout* l, IceTInt g[4]) {
  int i, x1, y1;
  g[0] = l->viewports[0];
  g[1] = l->viewports[1];
  x1 = g[0] + l->viewports[2];
  y1 = g[1] + l->viewports[3];
  for (i = 1; i < l->num_tiles; ++i) {
    const IceTInt* v = l->viewports + 4 * i;
    if (v[0] < g[0]) g[0] = v[0];
    if (v[1] < g[1]) g[1] = v[1];
    if (v[0] + v[2] > x1) x1 = v[0] + v[2];
    if (v[1] + v[3] > y1) y1 = v[1] + v[3];
  }
  g[2] = x1 - g[0];
  g[3] = y1 - g[1];
}

/* The display rank of tile i: distinct for distinct tiles, moving with `shift`. */
static int display_rank(int i, int shift) {
  return (i + shift) % g_size;
}

static void define_tiles(const Layout* l, int shift) {
  int i;
  icetResetTiles();
  for (i = 0; i < l->num_tiles; ++i) {
    const IceTInt* v = l->viewports + 4 * i;
    if (icetAddTile(v[0], v[1], v[2], v[3], display_rank(i, shift)) != i)
      fail_check("%s: icetAddTile did not return tile %d", l->name, i);
  }
}

/* Checks each tile on its display rank against the display reference (rgba, depth over the
 * global viewport g), and the null image elsewhere. */
static void check_tiles(IceTImage image, const Layout* l, int shift, const IceTInt g[4],
                        IceTEnum color_format, const double* rgba, const double* depth,
                        double color_tol, double depth_tol, const char* what) {
  IceTInt displayed = -2, valid_tile = -2, valid_num = -1;
  int i;
  icetGetIntegerv(ICET_TILE_DISPLAYED, &displayed);
  icetGetIntegerv(ICET_VALID_PIXELS_TILE, &valid_tile);
  icetGetIntegerv(ICET_VALID_PIXELS_NUM, &valid_num);
  for (i = 0; i < l->num_tiles; ++i) {
    const IceTInt* v = l->viewports + 4 * i;
    const long n = (long)v[2] * v[3];
    TestFrame tf = {v[0], v[1], v[2], v[3], color_format, 0, 0u, 1};
    double *trgba, *tdepth;
    long p;
    char tile_what[256];
    if (display_rank(i, shift) != g_rank) continue;
    if (displayed != i)
      fail_check("%s: ICET_TILE_DISPLAYED is %d, expected %d", what, displayed, i);
    if (valid_tile != i || valid_num != n)
      fail_check("%s: ICET_VALID_PIXELS_TILE %d / NUM %d, expected %d / %ld", what, valid_tile,
                 valid_num, i, n);
    trgba = alloc_d(4 * n);
    tdepth = alloc_d(n);
    for (p = 0; p < n; ++p) {
      const long x = p % v[2] + v[0] - g[0], y = p / v[2] + v[1] - g[1];
      const long q = y * g[2] + x;
      memcpy(trgba + 4 * p, rgba + 4 * q, 4 * sizeof(double));
      tdepth[p] = depth[q];
    }
    snprintf(tile_what, sizeof tile_what, "%s, tile %d", what, i);
    compare_with_reference(image, &tf, trgba, tdepth, 0, n, color_tol, depth_tol, tile_what);
    free(trgba);
    free(tdepth);
  }
  if (displayed < 0 && !icetImageIsNull(image))
    fail_check("%s: a rank that displays no tile got an image", what);
}

/* --- icetCompositeImage ---------------------------------------------------------------------- */
typedef struct {
  IceTEnum strategy, single_image;
} StrategyPair;

static const StrategyPair kPairs[] = {
    {ICET_STRATEGY_SEQUENTIAL, ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC},
    {ICET_STRATEGY_SEQUENTIAL, ICET_SINGLE_IMAGE_STRATEGY_RADIXK},
    {ICET_STRATEGY_SEQUENTIAL, ICET_SINGLE_IMAGE_STRATEGY_BSWAP},
    {ICET_STRATEGY_REDUCE, ICET_SINGLE_IMAGE_STRATEGY_TREE},
    {ICET_STRATEGY_REDUCE, ICET_SINGLE_IMAGE_STRATEGY_RADIXKR},
    {ICET_STRATEGY_DIRECT, ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC},
    {ICET_STRATEGY_VTREE, ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC},
};
#define NUM_PAIRS 7

static void test_composite(void) {
  const IceTDouble identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  const IceTFloat background[4] = {0.25f, 0.5f, 0.75f, 1.0f};
  IceTInt* order = malloc(sizeof(IceTInt) * (size_t)g_size);
  IceTInt* valid = malloc(sizeof(IceTInt) * 4 * (size_t)g_size);
  const char* nr = getenv("ICET_TEST_RANDOM_LAYOUTS");
  const char* seed = getenv("ICET_TEST_SEED");
  const int randoms = nr ? atoi(nr) : 2;
  int frame = 0, li, pi, mode;
  g_rng = seed ? strtoull(seed, NULL, 10) : 1u;
  for (li = 0; li < NUM_LAYOUTS + randoms; ++li) {
    const Layout random = li >= NUM_LAYOUTS ? random_layout(li - NUM_LAYOUTS) : kLayouts[0];
    const Layout* l = li < NUM_LAYOUTS ? &kLayouts[li] : &random;
    IceTInt g[4];
    if (l->num_tiles > g_size) {
      if (g_rank == 0) printf("tiles: %s skipped (more tiles than ranks)\n", l->name);
      continue;
    }
    global_viewport(l, g);
    for (mode = 0; mode < 3; ++mode) /* z ubyte, z float, blend float */
      for (pi = 0; pi < NUM_PAIRS; ++pi, ++frame) {
        const int blend = mode == 2;
        const IceTEnum cf = mode == 0 ? ICET_IMAGE_COLOR_RGBA_UBYTE : ICET_IMAGE_COLOR_RGBA_FLOAT;
        /* The display: one frame over the global viewport (buffer coordinates). */
        /* Two frames in four without valid pixels viewports, so that a grid of tiles can be
         * composited as one display. */
        TestFrame f = {g[0], g[1], g[2], g[3], cf, blend, 7000u + (unsigned)frame, (frame / 2) % 2};
        const int shift = frame % g_size;
        /* A rank whose bounds project outside the display (not rank 0 at one rank). */
        const int missing = g_size > 1 ? 1 + frame % (g_size - 1) : -1;
        const int with_depth = !blend && frame % 2;
        const int ordered = blend || frame % 3 == 0;
        const int correct = blend && frame % 2;
        const long n = (long)g[2] * g[3];
        double *rgba = alloc_d(4 * n), *depth = alloc_d(n);
        IceTInt num_contained = -1;
        Partial part;
        IceTImage image;
        char what[200];
        int r;

        define_tiles(l, shift);
        use_frame_formats(&f);
        icetStrategy(kPairs[pi].strategy);
        icetSingleImageStrategy(kPairs[pi].single_image);
        if (with_depth)
          icetDisable(ICET_COMPOSITE_ONE_BUFFER);
        else
          icetEnable(ICET_COMPOSITE_ONE_BUFFER);
        if (ordered) {
          icetEnable(ICET_ORDERED_COMPOSITE);
          shuffled_order(g_size, 11u * (unsigned)frame, order);
          icetCompositeOrder(order);
        } else {
          icetDisable(ICET_ORDERED_COMPOSITE);
        }
        if (correct)
          icetEnable(ICET_CORRECT_COLORED_BACKGROUND);
        else
          icetDisable(ICET_CORRECT_COLORED_BACKGROUND);
        /* IceT's default interlaces; one frame in five does not. */
        if (frame % 5 == 4)
          icetDisable(ICET_INTERLACE_IMAGES);
        else
          icetEnable(ICET_INTERLACE_IMAGES);
        if (g_rank == missing)
          icetBoundingBoxd(1.25, 1.75, -0.5, 0.5, -0.5, 0.5); /* right of the display */
        else
          icetBoundingVertices(0, ICET_VOID, 0, 0, NULL);
        snprintf(what, sizeof what, "composite %s %s%s %s/%s shift %d%s%s%s", l->name,
                 blend ? "blend" : "z", mode == 0 ? " ubyte" : " float", icetGetStrategyName(),
                 icetGetSingleImageStrategyName(), shift, with_depth ? " with depth" : "",
                 ordered ? " ordered" : "", frame % 5 == 4 ? " not interlaced" : "");

        make_partial(&f, g_rank, &part);
        image =
            icetCompositeImage(part.color, blend ? NULL : part.depth,
                               part.has_valid ? part.valid : NULL, identity, identity, background);
        expect_error(ICET_NO_ERROR, what);
        icetGetIntegerv(ICET_NUM_CONTAINED_TILES, &num_contained);
        if (g_rank == missing && num_contained != 0)
          fail_check("%s: the rank outside the display is in %d tiles", what, num_contained);

        /* The reference: every rank's valid viewport, none for the rank that misses. */
        for (r = 0; r < g_size; ++r) {
          Partial other;
          make_partial(&f, r, &other);
          memcpy(valid + 4 * r, other.valid, sizeof other.valid);
          if (r == missing) memset(valid + 4 * r, 0, 4 * sizeof(IceTInt));
          free_partial(&other);
        }
        reference_composite(&f, g_size, ordered ? order : NULL, valid, background, correct, rgba,
                            depth);
        check_tiles(image, l, shift, g, cf, rgba, depth, blend ? 1e-5 : 0.0,
                    with_depth ? 0.0 : -1.0, what);
        free(rgba);
        free(depth);
        free_partial(&part);
      }
  }
  icetBoundingVertices(0, ICET_VOID, 0, 0, NULL);
  icetEnable(ICET_COMPOSITE_ONE_BUFFER);
  icetDisable(ICET_CORRECT_COLORED_BACKGROUND);
  icetEnable(ICET_INTERLACE_IMAGES);
  free(order);
  free(valid);
}

/* ICET_COLLECT_IMAGES off: as IceT's sequential strategy, every rank keeps its piece of the last
 * tile (ICET_VALID_PIXELS_*); the pieces cover that tile exactly once and match the reference. */
static void test_distributed(void) {
  const IceTFloat background[4] = {0.5f, 0.25f, 0.0f, 1.0f};
  const Layout* l = &kLayouts[g_size >= 3 ? 3 : g_size >= 2 ? 1 : 0];
  const int last = l->num_tiles - 1;
  const IceTInt* v = l->viewports + 4 * last;
  const long tn = (long)v[2] * v[3];
  IceTInt g[4], piece[2] = {0, 0}, tile = -2, *all = malloc(sizeof(IceTInt) * 2 * (size_t)g_size);
  TestFrame f, tf = {v[0], v[1], v[2], v[3], ICET_IMAGE_COLOR_RGBA_FLOAT, 0, 0u, 1};
  double *rgba, *depth, *trgba = alloc_d(4 * tn), *tdepth = alloc_d(tn);
  char* covered = calloc((size_t)tn, 1);
  long p, n;
  int r;
  Partial part;
  IceTImage image;
  global_viewport(l, g);
  f.tile_x = g[0];
  f.tile_y = g[1];
  f.width = g[2];
  f.height = g[3];
  f.color_format = ICET_IMAGE_COLOR_RGBA_FLOAT;
  f.blend = 0;
  f.seed = 8800u;
  f.full_valid = 0;
  n = (long)g[2] * g[3];
  rgba = alloc_d(4 * n);
  depth = alloc_d(n);
  define_tiles(l, 0);
  use_frame_formats(&f);
  icetDisable(ICET_ORDERED_COMPOSITE);
  icetStrategy(ICET_STRATEGY_SEQUENTIAL);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_RADIXK);
  icetDisable(ICET_COLLECT_IMAGES);
  make_partial(&f, g_rank, &part);
  image = icetCompositeImage(part.color, part.depth, part.has_valid ? part.valid : NULL, NULL, NULL,
                             background);
  expect_error(ICET_NO_ERROR, "distributed");
  icetGetIntegerv(ICET_VALID_PIXELS_TILE, &tile);
  icetGetIntegerv(ICET_VALID_PIXELS_OFFSET, &piece[0]);
  icetGetIntegerv(ICET_VALID_PIXELS_NUM, &piece[1]);
  if (piece[1] > 0 && tile != last)
    fail_check("distributed: ICET_VALID_PIXELS_TILE %d, expected %d", tile, last);
  reference_composite(&f, g_size, NULL, NULL, background, 0, rgba, depth);
  for (p = 0; p < tn; ++p) {
    const long q = (p / v[2] + v[1] - g[1]) * g[2] + p % v[2] + v[0] - g[0];
    memcpy(trgba + 4 * p, rgba + 4 * q, 4 * sizeof(double));
    tdepth[p] = depth[q];
  }
  if (piece[1] > 0)
    compare_with_reference(image, &tf, trgba, tdepth, piece[0], piece[0] + piece[1], 0.0, -1.0,
                           "distributed, this rank's piece of the last tile");
  MPI_Allgather(piece, 2, MPI_INT, all, 2, MPI_INT, MPI_COMM_WORLD);
  for (r = 0; r < g_size; ++r)
    for (p = all[2 * r]; p < all[2 * r] + all[2 * r + 1]; ++p)
      if (p >= 0 && p < tn) ++covered[p];
  for (p = 0; p < tn; ++p)
    if (covered[p] != 1) {
      fail_check("distributed: pixel %ld of the last tile is in %d pieces", p, covered[p]);
      break;
    }
  icetEnable(ICET_COLLECT_IMAGES);
  free_partial(&part);
  free(rgba);
  free(depth);
  free(trgba);
  free(tdepth);
  free(covered);
  free(all);
}

/* --- icetDrawFrame ---------------------------------------------------------------------------- */
/* Rank r's geometry: the pixels [x0, x1) x [y0, y1) of the global viewport (before clipping to
 * it), as a box in normalised device coordinates. Edges stay at least 2 pixels from tile borders
 * so the bounds' rounding (floor and ceil of the projected corners) cannot add a tile. */
static void box_of(int r, int boxes[4]) {
  static const int kBoxes[5][4] = {
      {44, 84, 33, 63},   /* crosses both borders of a 2x2 display, fits 64x48: floating */
      {150, 170, 10, 20}, /* right of a 128-wide display: misses every tile */
      {5, 30, 4, 20},     /* inside tile 0 */
      {10, 118, 10, 40},  /* wider than the render window, across the bottom row */
      {70, 100, 30, 70},  /* crosses the horizontal border of a 2x2 display: floating */
  };
  memcpy(boxes, kBoxes[r % 5], sizeof kBoxes[0]);
}

static IceTInt g_global[4];
static Partial g_scene; /* this rank's fragments over the global viewport */
static int g_box[4];    /* this rank's box clipped to the global viewport */
static int g_calls;
static int g_draw_blend;

/* Renders this rank's box through the projection: render pixel (px, py) shows the global
 * viewport pixel the projection maps there, a fragment of g_scene inside the box, none outside.
 * Only the readback viewport is drawn; the rest of the buffer is garbage that must not be read. */
static void draw(const IceTDouble* projection, const IceTDouble* modelview,
                 const IceTFloat* background, const IceTInt* readback, IceTImage result) {
  const int pw = (int)icetImageGetWidth(result), ph = (int)icetImageGetHeight(result);
  const int gw = g_global[2], gh = g_global[3];
  const size_t bpp = g_draw_blend ? 16 : 4;
  unsigned char* color = g_draw_blend ? (unsigned char*)icetImageGetColorf(result)
                                      : (unsigned char*)icetImageGetColorub(result);
  IceTFloat* depth = g_draw_blend ? NULL : icetImageGetDepthf(result);
  int x, y;
  (void)background;
  ++g_calls;
  if (modelview[0] != 1.0 || modelview[5] != 1.0) fail_check("draw: bad modelview");
  if (projection[1] != 0.0 || projection[4] != 0.0 || projection[10] != 1.0)
    fail_check("draw: the projection is not a viewport transform");
  memset(color, 0xAB, (size_t)pw * (size_t)ph * bpp);
  if (depth)
    for (x = 0; x < pw * ph; ++x) depth[x] = 0.0f;
  for (y = readback[1]; y < readback[1] + readback[3]; ++y)
    for (x = readback[0]; x < readback[0] + readback[2]; ++x) {
      /* Normalised render coordinates of the pixel centre, back through the projection to
       * normalised display coordinates, then to a global viewport pixel. */
      const double rx = (2.0 * x + 1.0) / pw - 1.0, ry = (2.0 * y + 1.0) / ph - 1.0;
      const double nx = (rx - projection[12]) / projection[0];
      const double ny = (ry - projection[13]) / projection[5];
      const long gx = lround((nx + 1.0) * gw / 2.0 - 0.5), gy = lround((ny + 1.0) * gh / 2.0 - 0.5);
      const long dst = (long)y * pw + x;
      if (gx >= g_box[0] && gx < g_box[1] && gy >= g_box[2] && gy < g_box[3]) {
        const long src = gy * gw + gx;
        memcpy(color + bpp * (size_t)dst, (unsigned char*)g_scene.color + bpp * (size_t)src, bpp);
        if (depth) depth[dst] = g_scene.depth[src];
      } else {
        if (g_draw_blend) memset(color + bpp * (size_t)dst, 0, bpp);
        if (depth) depth[dst] = 1.0f;
      }
    }
}

/* How often IceT calls the draw callback for a box (clipped to the display, b) on layout l. */
static int expected_calls(const Layout* l, const int b[4], int floating, int pw, int ph) {
  int i, overlapped = 0, inside = -1;
  if (b[1] <= b[0] || b[3] <= b[2]) return 0;
  for (i = 0; i < l->num_tiles; ++i) {
    const IceTInt* v = l->viewports + 4 * i;
    const int x0 = v[0] - g_global[0], y0 = v[1] - g_global[1];
    if (b[0] < x0 + v[2] && b[1] > x0 && b[2] < y0 + v[3] && b[3] > y0) ++overlapped;
    if (b[0] >= x0 && b[1] <= x0 + v[2] && b[2] >= y0 && b[3] <= y0 + v[3]) inside = i;
  }
  if (inside >= 0) return 1; /* the tile's projection, once */
  if (floating && b[1] - b[0] <= pw && b[3] - b[2] <= ph) return 1; /* floating viewport */
  return overlapped; /* the tile's projection, per tile */
}

static void test_draw(const Layout* l) {
  const IceTDouble identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  const IceTFloat background[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  IceTInt* valid = malloc(sizeof(IceTInt) * 4 * (size_t)g_size);
  int pass;
  global_viewport(l, g_global);
  for (pass = 0; pass < 10; ++pass) {
    /* The last passes render every tile, also those a rank's box misses
     * (ICET_RENDER_EMPTY_IMAGES): the callback gets an empty readback viewport there and leaves
     * garbage in the whole buffer, which must not be read. */
    const int empty = pass >= 8;
    const int blend = pass % 2, floating = !empty && (pass / 2) % 2 == 0;
    const int shift = pass % g_size;
    /* Passes 4 to 7 render into a window larger than the tiles: a tile's projection then puts
     * the tile in the window's lower-left corner. */
    const int pw = pass < 4 || empty ? TILE_W : 80, ph = pass < 4 || empty ? TILE_H : 60;
    const IceTEnum cf = blend ? ICET_IMAGE_COLOR_RGBA_FLOAT : ICET_IMAGE_COLOR_RGBA_UBYTE;
    TestFrame f = {
        g_global[0], g_global[1], g_global[2], g_global[3], cf, blend, 9100u + (unsigned)pass, 1};
    const long n = (long)g_global[2] * g_global[3];
    double *rgba = alloc_d(4 * n), *depth = alloc_d(n);
    int r, b[4], expect;
    IceTImage image;
    char what[200];

    define_tiles(l, shift);
    use_frame_formats(&f);
    icetDisable(ICET_ORDERED_COMPOSITE);
    icetStrategy(pass < 4 ? ICET_STRATEGY_SEQUENTIAL : ICET_STRATEGY_REDUCE);
    icetSingleImageStrategy(pass < 4 ? ICET_SINGLE_IMAGE_STRATEGY_RADIXK
                                     : ICET_SINGLE_IMAGE_STRATEGY_BSWAP);
    if (floating)
      icetEnable(ICET_FLOATING_VIEWPORT);
    else
      icetDisable(ICET_FLOATING_VIEWPORT);
    if (empty)
      icetEnable(ICET_RENDER_EMPTY_IMAGES);
    else
      icetDisable(ICET_RENDER_EMPTY_IMAGES);
    icetDrawCallback(draw);
    icetPhysicalRenderSize(pw, ph);
    g_draw_blend = blend;

    /* Boxes clipped to the display; the bounds are the unclipped box. */
    for (r = 0; r < g_size; ++r) {
      box_of(r, b);
      valid[4 * r + 0] = b[0] < 0 ? 0 : b[0];
      valid[4 * r + 1] = b[2] < 0 ? 0 : b[2];
      valid[4 * r + 2] = (b[1] > g_global[2] ? g_global[2] : b[1]) - valid[4 * r];
      valid[4 * r + 3] = (b[3] > g_global[3] ? g_global[3] : b[3]) - valid[4 * r + 1];
      if (valid[4 * r + 2] < 0) valid[4 * r + 2] = 0;
      if (valid[4 * r + 3] < 0) valid[4 * r + 3] = 0;
    }
    box_of(g_rank, b);
    icetBoundingBoxd(-1.0 + 2.0 * b[0] / g_global[2], -1.0 + 2.0 * b[1] / g_global[2],
                     -1.0 + 2.0 * b[2] / g_global[3], -1.0 + 2.0 * b[3] / g_global[3], -0.5, 0.5);
    g_box[0] = valid[4 * g_rank];
    g_box[1] = valid[4 * g_rank] + valid[4 * g_rank + 2];
    g_box[2] = valid[4 * g_rank + 1];
    g_box[3] = valid[4 * g_rank + 1] + valid[4 * g_rank + 3];
    make_partial(&f, g_rank, &g_scene);
    snprintf(what, sizeof what, "draw %s %s floating %s shift %d, render window %dx%d%s", l->name,
             blend ? "blend" : "z", floating ? "on" : "off", shift, pw, ph,
             empty ? ", empty images rendered" : "");

    g_calls = 0;
    image = icetDrawFrame(identity, identity, background);
    expect_error(ICET_NO_ERROR, what);
    expect = empty ? l->num_tiles : expected_calls(l, g_box, floating, pw, ph);
    if (g_calls != expect)
      fail_check("%s: the draw callback was called %d times, expected %d", what, g_calls, expect);

    reference_composite(&f, g_size, NULL, valid, background, 0, rgba, depth);
    check_tiles(image, l, shift, g_global, cf, rgba, depth, blend ? 1e-5 : 0.0, -1.0, what);
    free(rgba);
    free(depth);
    free_partial(&g_scene);
  }
  icetEnable(ICET_FLOATING_VIEWPORT);
  icetDisable(ICET_RENDER_EMPTY_IMAGES);
  icetBoundingVertices(0, ICET_VOID, 0, 0, NULL);
  icetPhysicalRenderSize(TILE_W, TILE_H);
  free(valid);
}

/* --- state ------------------------------------------------------------------------------------ */
static void test_state(void) {
  const Layout* l = &kLayouts[g_size >= 3 ? 3 : g_size >= 2 ? 4 : 0];
  IceTInt v[16], g[4], n = -1, displayed = -2, mw = -1, mh = -1;
  int i;
  define_tiles(l, 1);
  global_viewport(l, g);
  icetGetIntegerv(ICET_NUM_TILES, &n);
  if (n != l->num_tiles) fail_check("state: ICET_NUM_TILES %d, expected %d", n, l->num_tiles);
  icetGetIntegerv(ICET_TILE_VIEWPORTS, v);
  if (memcmp(v, l->viewports, sizeof(IceTInt) * 4 * (size_t)l->num_tiles) != 0)
    fail_check("state: ICET_TILE_VIEWPORTS differ from the tiles added");
  icetGetIntegerv(ICET_GLOBAL_VIEWPORT, v);
  if (memcmp(v, g, sizeof g) != 0)
    fail_check("state: ICET_GLOBAL_VIEWPORT %d %d %d %d, expected %d %d %d %d", v[0], v[1], v[2],
               v[3], g[0], g[1], g[2], g[3]);
  icetGetIntegerv(ICET_DISPLAY_NODES, v);
  for (i = 0; i < l->num_tiles; ++i)
    if (v[i] != display_rank(i, 1)) fail_check("state: ICET_DISPLAY_NODES[%d] is %d", i, v[i]);
  icetGetIntegerv(ICET_TILE_DISPLAYED, &displayed);
  {
    int expected = -1;
    for (i = 0; i < l->num_tiles; ++i)
      if (display_rank(i, 1) == g_rank) expected = i;
    if (displayed != expected)
      fail_check("state: ICET_TILE_DISPLAYED %d, expected %d", displayed, expected);
  }
  icetGetIntegerv(ICET_TILE_MAX_WIDTH, &mw);
  icetGetIntegerv(ICET_TILE_MAX_HEIGHT, &mh);
  if (mw != TILE_W || mh != TILE_H) fail_check("state: largest tile %dx%d", mw, mh);
  if (g_size >= 2) {
    /* A display rank may drive one tile only. */
    if (icetAddTile(0, 0, 4, 4, display_rank(0, 1)) != -1)
      fail_check("state: a second tile on one display rank was accepted");
    expect_error(ICET_INVALID_VALUE, "icetAddTile on a display rank already used");
  }
  icetResetTiles();
  icetGetIntegerv(ICET_NUM_TILES, &n);
  icetGetIntegerv(ICET_GLOBAL_VIEWPORT, v);
  icetGetIntegerv(ICET_TILE_DISPLAYED, &displayed);
  if (n != 0 || displayed != -1 || v[0] || v[1] || v[2] || v[3])
    fail_check("state: after icetResetTiles %d tiles, displayed %d, global %d %d %d %d", n,
               displayed, v[0], v[1], v[2], v[3]);
  expect_error(ICET_NO_ERROR, "tile state");
}

int main(int argc, char** argv) {
  const TestHandles handles =
      start_test(&argc, &argv, ICET_DIAG_ERRORS | ICET_DIAG_ALL_NODES, &g_rank, &g_size);
  test_state();
  test_composite();
  test_distributed();
  /* 2x2 where there are ranks for it, else 2x1, else 1x1; then the display offset from the
   * origin and the overlapping tiles. */
  test_draw(&kLayouts[g_size >= 4 ? 2 : g_size >= 2 ? 1 : 0]);
  if (g_size >= 3) test_draw(&kLayouts[3]);
  if (g_size >= 2) test_draw(&kLayouts[4]);

  return end_test("icet_tiles", handles);
}
