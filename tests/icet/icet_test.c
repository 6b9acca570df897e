#include "icet_test.h"

#include <IceTDevState.h>

#include <math.h>
#include <mpi.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int g_failures = 0;

static int my_rank(void) {
  int r = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}

void fail_check(const char* fmt, ...) {
  va_list ap;
  char msg[512];
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  printf("[rank %d] FAIL: %s\n", my_rank(), msg);
  fflush(stdout);
  ++g_failures;
}

int failures(void) {
  return g_failures;
}

int finish_test(const char* name) {
  int total = 0;
  MPI_Allreduce(&g_failures, &total, 1, MPI_INT, MPI_SUM, MPI_COMM_WORLD);
  if (my_rank() == 0) {
    int size = 1;
    MPI_Comm_size(MPI_COMM_WORLD, &size);
    printf("%s on %d ranks: %s (%d failed checks)\n", name, size, total ? "FAILED" : "passed",
           total);
  }
  return total;
}

TestHandles start_test(int* argc, char*** argv, IceTEnum diagnostics, int* rank, int* size) {
  TestHandles s;
  MPI_Init(argc, argv);
  s.comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  s.context = icetCreateContext(s.comm);
  icetGetIntegerv(ICET_RANK, rank);
  icetGetIntegerv(ICET_NUM_PROCESSES, size);
  icetDiagnostics(diagnostics);
  return s;
}

int end_test(const char* name, TestHandles handles) {
  int total;
  icetDestroyContext(handles.context);
  if (handles.comm != ICET_COMM_NULL) icetDestroyMPICommunicator(handles.comm);
  total = finish_test(name);
  MPI_Finalize();
  return total ? 1 : 0;
}

void expect_error(IceTEnum expected, const char* what) {
  const IceTEnum got = icetGetError();
  if (got != expected) fail_check("%s: icetGetError() is 0x%X, expected 0x%X", what, got, expected);
}

/* A 32-bit mixing hash (Wang/Jenkins style) of three words. */
static unsigned hash3(unsigned a, unsigned b, unsigned c) {
  unsigned h = a * 0x9E3779B1u ^ (b + 0x7F4A7C15u) * 0x85EBCA77u ^ (c + 0x165667B1u) * 0xC2B2AE3Du;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return h;
}

static size_t color_bytes(IceTEnum f) {
  switch (f) {
    case ICET_IMAGE_COLOR_RGBA_UBYTE:
      return 4;
    case ICET_IMAGE_COLOR_RGBA_FLOAT:
      return 16;
    case ICET_IMAGE_COLOR_RGB_FLOAT:
      return 12;
    default:
      return 0;
  }
}

/* Rank r's valid pixels: every third rank has the whole buffer, the others a sub-rectangle that
 * may be empty on tiny tiles. */
static void valid_viewport(const TestFrame* f, int rank, Partial* p) {
  unsigned h = hash3(f->seed, (unsigned)rank, 0xFFFFFFFFu);
  int x0, y0, x1, y1;
  p->has_valid = !f->full_valid && rank % 3 != 2;
  if (!p->has_valid) {
    p->valid[0] = 0;
    p->valid[1] = 0;
    p->valid[2] = f->width;
    p->valid[3] = f->height;
    return;
  }
  x0 = (int)(h % (unsigned)(f->width / 3 + 1));
  y0 = (int)((h >> 8) % (unsigned)(f->height / 3 + 1));
  x1 = f->width - (int)((h >> 16) % (unsigned)(f->width / 3 + 1));
  y1 = f->height - (int)((h >> 24) % (unsigned)(f->height / 3 + 1));
  p->valid[0] = x0;
  p->valid[1] = y0;
  p->valid[2] = x1 > x0 ? x1 - x0 : 0;
  p->valid[3] = y1 > y0 ? y1 - y0 : 0;
}

static int inside(const IceTInt v[4], int x, int y) {
  return x >= v[0] && x < v[0] + v[2] && y >= v[1] && y < v[1] + v[3];
}

/* The fragment of rank r at pixel i: premultiplied colour, depth, and whether there is one. */
typedef struct {
  int active;
  double c[4];
  float depth;
  unsigned char c8[4];
  float cf[4];
} Fragment;

static Fragment fragment(const TestFrame* f, int rank, long i) {
  Fragment fr;
  const unsigned h = hash3(f->seed, (unsigned)rank, (unsigned)i);
  const unsigned h2 = hash3(f->seed ^ 0x5bd1e995u, (unsigned)rank, (unsigned)i);
  int ch;
  memset(&fr, 0, sizeof fr);
  fr.active = h % 5 != 0;
  /* 16 depth levels: ranks often tie, which exercises the documented tie rule. */
  fr.depth = (float)((h >> 24) & 15u) / 16.0f;
  if (f->color_format == ICET_IMAGE_COLOR_RGBA_UBYTE) {
    const unsigned a = (h >> 3) & 255u;
    fr.c8[3] = (unsigned char)a;
    for (ch = 0; ch < 3; ++ch) fr.c8[ch] = (unsigned char)(((h2 >> (8 * ch)) & 255u) * a / 255u);
    for (ch = 0; ch < 4; ++ch) fr.c[ch] = fr.c8[ch] / 255.0;
  } else {
    const float a = f->color_format == ICET_IMAGE_COLOR_RGB_FLOAT
                        ? 1.0f
                        : (float)((h >> 3) & 0xFFFFu) / 65535.0f;
    fr.cf[3] = a;
    for (ch = 0; ch < 3; ++ch) fr.cf[ch] = a * ((float)((h2 >> (8 * ch)) & 255u) / 255.0f);
    for (ch = 0; ch < 4; ++ch) fr.c[ch] = fr.cf[ch];
  }
  return fr;
}

void make_partial(const TestFrame* f, int rank, Partial* p) {
  const long n = (long)f->width * f->height;
  const size_t bpp = color_bytes(f->color_format);
  long i;
  valid_viewport(f, rank, p);
  p->color = bpp ? malloc((size_t)n * bpp + 1) : NULL;
  p->depth = malloc((size_t)n * sizeof(float) + 1);
  for (i = 0; i < n; ++i) {
    const int x = (int)(i % f->width), y = (int)(i / f->width);
    const Fragment fr = fragment(f, rank, i);
    unsigned char* c8 = p->color ? (unsigned char*)p->color + (size_t)i * bpp : NULL;
    float* cf = (float*)c8;
    int ch;
    if (!inside(p->valid, x, y)) {
      /* Garbage outside the valid viewport: a depth that would win and a bright colour. */
      if (c8) memset(c8, 0xAB, bpp);
      p->depth[i] = 0.0f;
      continue;
    }
    if (!fr.active) {
      /* No fragment: IceT's far plane (or beyond) in z mode, transparent in blend mode. In z mode
       * the colour is garbage that must be ignored. */
      p->depth[i] = (i & 1) ? 1.0f : 1.5f;
      if (c8) {
        if (f->blend)
          memset(c8, 0, bpp);
        else
          memset(c8, 0x5A, bpp);
      }
      continue;
    }
    p->depth[i] = f->blend ? 0.0f : fr.depth;
    if (!c8) continue;
    if (f->color_format == ICET_IMAGE_COLOR_RGBA_UBYTE)
      memcpy(c8, fr.c8, 4);
    else
      for (ch = 0; ch < (f->color_format == ICET_IMAGE_COLOR_RGB_FLOAT ? 3 : 4); ++ch)
        cf[ch] = fr.cf[ch];
  }
}

void free_partial(Partial* p) {
  free(p->color);
  free(p->depth);
  p->color = NULL;
  p->depth = NULL;
}

void reference_composite(const TestFrame* f, int ranks, const IceTInt* order, const IceTInt* valid,
                         const float bg[4], int correct_background, double* rgba, double* depth) {
  const long n = (long)f->width * f->height;
  Partial* parts = calloc((size_t)ranks, sizeof(Partial));
  double bgd[4];
  unsigned char word[4];
  int r, ch;
  long i;
  for (r = 0; r < ranks; ++r) {
    valid_viewport(f, r, &parts[r]);
    if (valid) memcpy(parts[r].valid, valid + 4 * r, sizeof parts[r].valid);
  }
  /* IceT packs the background into bytes by truncation: (IceTUByte)(255 * v). */
  for (ch = 0; ch < 4; ++ch) {
    word[ch] = (unsigned char)(255.0f * bg[ch]);
    bgd[ch] = f->color_format == ICET_IMAGE_COLOR_RGBA_UBYTE ? word[ch] / 255.0 : (double)bg[ch];
  }
  for (i = 0; i < n; ++i) {
    const int x = (int)(i % f->width), y = (int)(i / f->width);
    double acc[4] = {0, 0, 0, 0};
    double best = 1.0;
    int winner = -1, pos;
    for (pos = 0; pos < ranks; ++pos) {
      const int rk = order ? order[pos] : pos;
      Fragment fr;
      if (!inside(parts[rk].valid, x, y)) continue;
      fr = fragment(f, rk, i);
      if (!fr.active) continue;
      if (f->blend) {
        const double t = 1.0 - acc[3];
        for (ch = 0; ch < 4; ++ch) acc[ch] += t * fr.c[ch];
      } else if (fr.depth < best) { /* strict: on a tie the earlier position keeps the pixel */
        best = fr.depth;
        winner = rk;
        for (ch = 0; ch < 4; ++ch) acc[ch] = fr.c[ch];
      }
    }
    if (!f->blend && winner < 0)
      for (ch = 0; ch < 4; ++ch) acc[ch] = bgd[ch];
    if (f->blend && correct_background && (word[0] | word[1] | word[2] | word[3])) {
      const double t = 1.0 - acc[3];
      for (ch = 0; ch < 4; ++ch) acc[ch] += t * bgd[ch];
    }
    for (ch = 0; ch < 4; ++ch) rgba[4 * i + ch] = acc[ch];
    depth[i] = f->blend ? 1.0 : best;
  }
  free(parts);
}

long compare_with_reference(IceTImage image, const TestFrame* f, const double* rgba,
                            const double* depth, long begin, long end, double color_tol,
                            double depth_tol, const char* what) {
  const IceTEnum cf = icetImageGetColorFormat(image);
  const IceTUByte* c8 = NULL;
  const IceTFloat* cfl = NULL;
  const IceTFloat* d = NULL;
  const int channels = cf == ICET_IMAGE_COLOR_RGB_FLOAT ? 3 : 4;
  long bad = 0, i;
  if (icetImageIsNull(image)) {
    fail_check("%s: the display rank got a null image", what);
    return end - begin;
  }
  if (icetImageGetWidth(image) != f->width || icetImageGetHeight(image) != f->height) {
    fail_check("%s: image is %dx%d, expected %dx%d", what, (int)icetImageGetWidth(image),
               (int)icetImageGetHeight(image), f->width, f->height);
    return end - begin;
  }
  if (cf != f->color_format) {
    fail_check("%s: image colour format 0x%X, expected 0x%X", what, cf, f->color_format);
    return end - begin;
  }
  if (cf == ICET_IMAGE_COLOR_RGBA_UBYTE) c8 = icetImageGetColorcub(image);
  if (cf == ICET_IMAGE_COLOR_RGBA_FLOAT || cf == ICET_IMAGE_COLOR_RGB_FLOAT)
    cfl = icetImageGetColorcf(image);
  if (depth_tol >= 0) {
    if (icetImageGetDepthFormat(image) != ICET_IMAGE_DEPTH_FLOAT) {
      fail_check("%s: the image has no depth", what);
      return end - begin;
    }
    d = icetImageGetDepthcf(image);
  }
  for (i = begin; i < end; ++i) {
    double worst = 0, got[4] = {0, 0, 0, 0};
    int ch, wrong;
    for (ch = 0; ch < channels && (c8 || cfl); ++ch) {
      got[ch] = c8 ? c8[4 * i + ch] / 255.0 : cfl[channels * i + ch];
      if (fabs(got[ch] - rgba[4 * i + ch]) > worst || got[ch] != got[ch])
        worst = got[ch] != got[ch] ? 1e9 : fabs(got[ch] - rgba[4 * i + ch]);
    }
    wrong = worst > color_tol;
    if (d && fabs(d[i] - depth[i]) > depth_tol) wrong = 1;
    if (wrong) {
      if (bad < 3)
        fail_check(
            "%s: pixel (%ld, %ld) is (%.9g %.9g %.9g %.9g) depth %.9g, reference "
            "(%.9g %.9g %.9g %.9g) depth %.9g, tolerance %g",
            what, i % f->width, i / f->width, got[0], got[1], got[2], got[3], d ? d[i] : -1.0,
            rgba[4 * i], rgba[4 * i + 1], rgba[4 * i + 2], rgba[4 * i + 3], depth[i], color_tol);
      ++bad;
    }
  }
  if (bad > 3) fail_check("%s: %ld pixels differ in all", what, bad);
  return bad;
}

void shuffled_order(int n, unsigned seed, IceTInt* order) {
  int i;
  for (i = 0; i < n; ++i) order[i] = i;
  for (i = n - 1; i > 0; --i) {
    const int j = (int)(hash3(seed, 77u, (unsigned)i) % (unsigned)(i + 1));
    const IceTInt t = order[i];
    order[i] = order[j];
    order[j] = t;
  }
}

void use_frame_formats(const TestFrame* f) {
  icetSetColorFormat(f->color_format);
  icetSetDepthFormat(f->blend ? ICET_IMAGE_DEPTH_NONE : ICET_IMAGE_DEPTH_FLOAT);
  icetCompositeMode(f->blend ? ICET_COMPOSITE_MODE_BLEND : ICET_COMPOSITE_MODE_Z_BUFFER);
}

void use_frame(const TestFrame* f, int display) {
  use_frame_formats(f);
  icetResetTiles();
  icetAddTile(f->tile_x, f->tile_y, f->width, f->height, display);
}

long check_against_reference(IceTImage image, const TestFrame* f, int ranks, const IceTInt* order,
                             const IceTInt* valid, const float bg[4], int correct_background,
                             double color_tol, double depth_tol, const char* what) {
  const long n = (long)f->width * f->height;
  /* At least one element, so that an empty tile still gets buffers to pass. */
  double* rgba = malloc(sizeof(double) * 4 * (size_t)(n > 0 ? n : 1));
  double* depth = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
  long bad;
  reference_composite(f, ranks, order, valid, bg, correct_background, rgba, depth);
  bad = compare_with_reference(image, f, rgba, depth, 0, n, color_tol, depth_tol, what);
  free(rgba);
  free(depth);
  return bad;
}

IceTImage composite_and_check(const TestFrame* f, int rank, int ranks, int display,
                              const IceTInt* order, const float bg[4], int correct_background,
                              double color_tol, double depth_tol, const char* what) {
  Partial part;
  IceTImage image;
  make_partial(f, rank, &part);
  image = icetCompositeImage(part.color, f->blend ? NULL : part.depth,
                             part.has_valid ? part.valid : NULL, NULL, NULL, bg);
  expect_error(ICET_NO_ERROR, what);
  if (rank == display)
    check_against_reference(image, f, ranks, order, NULL, bg, correct_background, color_tol,
                            depth_tol, what);
  else if (icetIsEnabled(ICET_COLLECT_IMAGES) && !icetImageIsNull(image))
    fail_check("%s: a rank that does not display the tile got an image", what);
  free_partial(&part);
  return image;
}

TestFrame start_sweep_frame(int frame, IceTEnum color_format, int blend, unsigned seed, int display,
                            IceTInt magic_k) {
  static const int tiles[3][4] = {{3, 5, 37, 23}, {0, 0, 1, 1}, {0, 0, 16, 9}};
  TestFrame f = {0, 0, 0, 0, 0, 0, 0, 0};
  int t, s, si, k = 0;
  for (t = 0; t < 3; ++t)
    for (s = 0; s < NUM_STRATEGIES; ++s) {
      const int uses_si =
          kStrategies[s] == ICET_STRATEGY_SEQUENTIAL || kStrategies[s] == ICET_STRATEGY_REDUCE;
      for (si = 0; si < (uses_si ? NUM_SINGLE_IMAGE_STRATEGIES : 1); ++si, ++k) {
        if (k != frame) continue;
        f.tile_x = tiles[t][0];
        f.tile_y = tiles[t][1];
        f.width = tiles[t][2];
        f.height = tiles[t][3];
        f.color_format = color_format;
        f.blend = blend;
        f.seed = seed;
        use_frame(&f, display);
        icetStrategy(kStrategies[s]);
        icetSingleImageStrategy(kSingleImageStrategies[si]);
        icetStateSetInteger(ICET_MAGIC_K, magic_k);
        return f;
      }
    }
  fail_check("frame %d is past the sweep's %d frames", frame, k);
  return f;
}
