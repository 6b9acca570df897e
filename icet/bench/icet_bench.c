/* icet_bench: times icetCompositeImage the way an application that renders its whole tile uses it.
 *
 * Written against the IceT 2.x API only (IceT.h, IceTMPI.h, MPI), so the same source builds
 * against Kitware's IceT and against numacomp's IceT layer and the two can be compared.
 *
 * Every rank fills full-size colour (and, in z mode, depth) buffers once per run, outside the
 * timing, and composites them with no valid pixels viewport (NULL), as a renderer that drew the
 * whole tile does. Each frame starts after an MPI_Barrier; a frame's time is the largest over the
 * ranks of the time spent in icetCompositeImage, since the slowest rank is what the application
 * waits for. After the warm-up frames, the median and the minimum over the timed frames are
 * printed on the display rank (rank 0), one line per run, and a second line with how much the
 * ranks' resident memory and open descriptors grew over the timed frames (Linux), so that a long
 * run (--frames 10000 on a small image) shows whether anything leaks.
 *
 * A benchmark that composited garbage quickly would be worse than none, so every run ends with a
 * check: the display rank compares a few hundred pixels of the last frame's result with a serial
 * reference. Every pixel of every rank's input is a pure function of (seed, rank, pixel), so the
 * display rank regenerates the other ranks' inputs at those pixels without communicating.
 *
 *   mpirun -n P icet_bench [--width W] [--height H] [--frames N] [--warmup N] [--mode z|blend]
 *       [--pattern rects|random|dense] [--active F] [--strategy S] [--single-image S] [--seed N]
 *       [--tiles CxR] [--draw 0|1] [--interlace 0|1]
 *
 * --draw 1 composites with icetDrawFrame instead: the draw callback copies the part of the rank's
 * display-sized buffers that IceT renders (ICET_RENDERED_VIEWPORT in the global viewport) into the
 * render image IceT hands it, its readback viewport only (as a renderer's readback would); the
 * render window is the largest tile's size, and a frame's time leaves out the callback's
 * (ICET_RENDER_TIME).
 * --interlace 0 disables ICET_INTERLACE_IMAGES (enabled by default, as in IceT).
 *
 * --tiles cuts the W x H display into a grid of C columns and R rows of tiles (the last column and
 * row take the remainder), tile i displayed by rank i (IceT displays at most one tile a process:
 * at most P tiles); the buffers stay the display's size, and the check reads rank 0's tile (tile
 * 0, the lower left).
 *
 * --mode, --pattern, --active, --strategy and --single-image take comma-separated lists; the
 * program runs every combination. */
#include <IceT.h>
#include <IceTMPI.h>
#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_LIST 16
#define CHECK_PIXELS 400
/* Float blending rounds at 2^-24 per operation, two operations per image: far below this. */
#define BLEND_TOLERANCE 1e-5

enum { MODE_Z, MODE_BLEND };
enum { PATTERN_RECTS, PATTERN_RANDOM, PATTERN_DENSE };

typedef struct {
  const char* name;
  int value;
} Name;

static const Name kModes[] = {{"z", MODE_Z}, {"blend", MODE_BLEND}, {NULL, 0}};
static const Name kPatterns[] = {
    {"rects", PATTERN_RECTS}, {"random", PATTERN_RANDOM}, {"dense", PATTERN_DENSE}, {NULL, 0}};
/* IceT's multi-tile strategies (icetStrategy). With one tile, SEQUENTIAL and REDUCE hand the
 * image to the single-image strategy; the others ignore it. */
static const Name kStrategies[] = {
    {"sequential", (int)ICET_STRATEGY_SEQUENTIAL}, {"reduce", (int)ICET_STRATEGY_REDUCE},
    {"direct", (int)ICET_STRATEGY_DIRECT},         {"split", (int)ICET_STRATEGY_SPLIT},
    {"vtree", (int)ICET_STRATEGY_VTREE},           {NULL, 0}};
static const Name kSingleImage[] = {{"auto", (int)ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC},
                                    {"bswap", (int)ICET_SINGLE_IMAGE_STRATEGY_BSWAP},
                                    {"tree", (int)ICET_SINGLE_IMAGE_STRATEGY_TREE},
                                    {"radixk", (int)ICET_SINGLE_IMAGE_STRATEGY_RADIXK},
                                    {"radixkr", (int)ICET_SINGLE_IMAGE_STRATEGY_RADIXKR},
                                    {"fold", (int)ICET_SINGLE_IMAGE_STRATEGY_BSWAP_FOLDING},
                                    {NULL, 0}};

typedef struct {
  int width, height, frames, warmup;
  unsigned long seed;
  int modes[MAX_LIST], num_modes;
  int patterns[MAX_LIST], num_patterns;
  double actives[MAX_LIST];
  int num_actives;
  int strategies[MAX_LIST], num_strategies;
  int single_images[MAX_LIST], num_single_images;
  int tile_cols, tile_rows;
  int draw, interlace;
} Options;

/* One run: what every rank composites. */
typedef struct {
  int width, height, rank, ranks, mode, pattern;
  double active;
  uint64_t seed;
  int rects[4][4]; /* this rank's rectangles (x, y, w, h), PATTERN_RECTS only */
} Input;

static int rank_;

static void usage_error(const char* fmt, const char* arg) {
  if (rank_ == 0) {
    fprintf(stderr, "icet_bench: ");
    fprintf(stderr, fmt, arg);
    fprintf(stderr,
            "\nusage: icet_bench [--width W] [--height H] [--frames N] [--warmup N]"
            " [--mode z|blend] [--pattern rects|random|dense] [--active F]"
            " [--strategy sequential|reduce|direct|split|vtree]"
            " [--single-image auto|bswap|tree|radixk|radixkr|fold] [--seed N] [--tiles CxR]"
            " (mode, pattern, active and strategies: comma-separated lists)\n");
  }
  MPI_Finalize();
  exit(2);
}

static const char* name_of(const Name* names, int value) {
  for (; names->name; ++names)
    if (names->value == value) return names->name;
  return "?";
}

/* Parses a comma-separated list of names into values; returns the count. */
static int parse_names(const Name* names, const char* arg, int* out, const char* what) {
  char buf[256];
  char* tok;
  int n = 0;
  if (strlen(arg) >= sizeof buf) usage_error("list too long: %s", arg);
  strcpy(buf, arg);
  for (tok = strtok(buf, ","); tok; tok = strtok(NULL, ",")) {
    const Name* p = names;
    while (p->name && strcmp(p->name, tok) != 0) ++p;
    if (!p->name) {
      /* IceT's binary swap, radix-k and tree are single-image strategies, not icetStrategy's. */
      if (names == kStrategies && (strcmp(tok, "bswap") == 0 || strcmp(tok, "radixk") == 0 ||
                                   strcmp(tok, "tree") == 0 || strcmp(tok, "fold") == 0))
        usage_error("%s is a single-image strategy: use --strategy sequential --single-image it",
                    tok);
      usage_error(what, tok);
    }
    if (n == MAX_LIST) usage_error("too many values in %s", arg);
    out[n++] = p->value;
  }
  if (n == 0) usage_error("empty list: '%s'", arg);
  return n;
}

static int parse_int(const char* arg, int min) {
  char* end;
  const long v = strtol(arg, &end, 10);
  if (*end || end == arg || v < min || v > 1000000) usage_error("bad number: %s", arg);
  return (int)v;
}

static void parse_options(int argc, char** argv, Options* o) {
  int i;
  memset(o, 0, sizeof *o);
  o->width = o->height = 2048;
  o->frames = 7;
  o->warmup = 2;
  o->seed = 1;
  o->modes[0] = MODE_Z;
  o->patterns[0] = PATTERN_RECTS;
  o->actives[0] = 0.25;
  o->strategies[0] = (int)ICET_STRATEGY_SEQUENTIAL;
  o->single_images[0] = (int)ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC;
  o->num_modes = o->num_patterns = o->num_actives = o->num_strategies = o->num_single_images = 1;
  o->tile_cols = o->tile_rows = 1;
  o->draw = 0;
  o->interlace = 1;
  for (i = 1; i < argc; ++i) {
    const char* opt = argv[i];
    const char* arg;
    if (strcmp(opt, "--help") == 0 || strcmp(opt, "-h") == 0) usage_error("%s", "help");
    if (i + 1 >= argc) usage_error("missing value after %s", opt);
    arg = argv[++i];
    if (strcmp(opt, "--width") == 0) {
      o->width = parse_int(arg, 1);
    } else if (strcmp(opt, "--height") == 0) {
      o->height = parse_int(arg, 1);
    } else if (strcmp(opt, "--frames") == 0) {
      o->frames = parse_int(arg, 1);
    } else if (strcmp(opt, "--warmup") == 0) {
      o->warmup = parse_int(arg, 0);
    } else if (strcmp(opt, "--tiles") == 0) {
      char* end;
      const long c = strtol(arg, &end, 10);
      long r = 0;
      if (end != arg && *end == 'x') {
        const char* rows = end + 1;
        r = strtol(rows, &end, 10);
        if (end == rows) r = 0;
      }
      if (*end || c < 1 || r < 1 || c > 64 || r > 64) usage_error("--tiles wants CxR: %s", arg);
      o->tile_cols = (int)c;
      o->tile_rows = (int)r;
    } else if (strcmp(opt, "--draw") == 0) {
      o->draw = parse_int(arg, 0) != 0;
    } else if (strcmp(opt, "--interlace") == 0) {
      o->interlace = parse_int(arg, 0) != 0;
    } else if (strcmp(opt, "--seed") == 0) {
      o->seed = (unsigned long)parse_int(arg, 0);
    } else if (strcmp(opt, "--mode") == 0) {
      o->num_modes = parse_names(kModes, arg, o->modes, "unknown mode: %s");
    } else if (strcmp(opt, "--pattern") == 0) {
      o->num_patterns = parse_names(kPatterns, arg, o->patterns, "unknown pattern: %s");
    } else if (strcmp(opt, "--strategy") == 0) {
      o->num_strategies = parse_names(kStrategies, arg, o->strategies, "unknown strategy: %s");
    } else if (strcmp(opt, "--single-image") == 0) {
      o->num_single_images =
          parse_names(kSingleImage, arg, o->single_images, "unknown single-image strategy: %s");
    } else if (strcmp(opt, "--active") == 0) {
      char buf[256];
      char* tok;
      if (strlen(arg) >= sizeof buf) usage_error("list too long: %s", arg);
      strcpy(buf, arg);
      o->num_actives = 0;
      for (tok = strtok(buf, ","); tok; tok = strtok(NULL, ",")) {
        char* end;
        const double f = strtod(tok, &end);
        if (*end || end == tok || !(f >= 0.0 && f <= 1.0))
          usage_error("--active wants fractions in [0, 1]: %s", tok);
        if (o->num_actives == MAX_LIST) usage_error("too many values in %s", arg);
        o->actives[o->num_actives++] = f;
      }
      if (o->num_actives == 0) usage_error("empty list: '%s'", arg);
    } else {
      usage_error("unknown option %s", opt);
    }
  }
}

/* --- the inputs: a pure function of (seed, rank, pixel) ------------------------------------- */

/* splitmix64's finaliser: a bijection that mixes every input bit into every output bit. */
static uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

static uint64_t hash4(uint64_t seed, uint64_t rank, uint64_t pixel, uint64_t stream) {
  return mix64(mix64(mix64(seed) ^ rank) ^ (pixel << 4 | stream));
}

/* Four rectangles per rank, one in each quadrant of the image so that they never overlap, each
 * covering active / 4 of the image: together they cover `active` of it. Their place inside the
 * quadrant depends on (seed, rank), so the ranks' rectangles overlap partly, as the projections
 * of neighbouring blocks of a data set do. */
static void make_rects(Input* in) {
  const int qw = in->width / 2, qh = in->height / 2;
  const double side = sqrt(in->active);
  int k;
  for (k = 0; k < 4; ++k) {
    /* Quadrants 1 and 3 take the odd column / row of an odd-sized image. */
    const int x0 = (k & 1) ? qw : 0, y0 = (k & 2) ? qh : 0;
    const int qx = (k & 1) ? in->width - qw : qw, qy = (k & 2) ? in->height - qh : qh;
    const int w = (int)floor(side * qx + 0.5), h = (int)floor(side * qy + 0.5);
    const uint64_t r = hash4(in->seed, (uint64_t)in->rank, (uint64_t)k, 15);
    in->rects[k][0] = x0 + (qx > w ? (int)((r & 0xFFFFFFFFu) % (uint64_t)(qx - w + 1)) : 0);
    in->rects[k][1] = y0 + (qy > h ? (int)((r >> 32) % (uint64_t)(qy - h + 1)) : 0);
    in->rects[k][2] = w;
    in->rects[k][3] = h;
  }
}

static void setup_input(Input* in, int width, int height, int rank, int ranks, int mode,
                        int pattern, double active, unsigned long seed) {
  in->width = width;
  in->height = height;
  in->rank = rank;
  in->ranks = ranks;
  in->mode = mode;
  in->pattern = pattern;
  in->active = pattern == PATTERN_DENSE ? 1.0 : active;
  in->seed = (uint64_t)seed;
  make_rects(in);
}

static int is_active(const Input* in, long pixel) {
  switch (in->pattern) {
    case PATTERN_DENSE:
      return 1;
    case PATTERN_RANDOM:
      /* 53 bits, so that active 1 means every pixel and 0 none. */
      return (double)(hash4(in->seed, (uint64_t)in->rank, (uint64_t)pixel, 0) >> 11) *
                 (1.0 / 9007199254740992.0) <
             in->active;
    default: {
      const int x = (int)(pixel % in->width), y = (int)(pixel / in->width);
      int k;
      for (k = 0; k < 4; ++k)
        if (x >= in->rects[k][0] && x < in->rects[k][0] + in->rects[k][2] && y >= in->rects[k][1] &&
            y < in->rects[k][1] + in->rects[k][3])
          return 1;
      return 0;
    }
  }
}

/* z mode: RGBA8 colour (opaque, random) and depth uniform in [0, 1) on 2^-24 steps; inactive
 * pixels have depth 1 (IceT's far plane: no fragment) and colour 0. */
static void z_pixel(const Input* in, long pixel, IceTUByte rgba[4], IceTFloat* depth) {
  if (!is_active(in, pixel)) {
    rgba[0] = rgba[1] = rgba[2] = rgba[3] = 0;
    *depth = 1.0f;
  } else {
    const uint64_t h = hash4(in->seed, (uint64_t)in->rank, (uint64_t)pixel, 1);
    rgba[0] = (IceTUByte)(h);
    rgba[1] = (IceTUByte)(h >> 8);
    rgba[2] = (IceTUByte)(h >> 16);
    rgba[3] = 255;
    *depth = (IceTFloat)(h >> 40) * (1.0f / 16777216.0f);
  }
}

/* Blend mode: premultiplied RGBA float with alpha in (0, 1]; inactive pixels transparent black. */
static void blend_pixel(const Input* in, long pixel, IceTFloat rgba[4]) {
  if (!is_active(in, pixel)) {
    rgba[0] = rgba[1] = rgba[2] = rgba[3] = 0.0f;
  } else {
    const uint64_t h = hash4(in->seed, (uint64_t)in->rank, (uint64_t)pixel, 2);
    const IceTFloat a = (IceTFloat)(65536 - (h & 0xFFFF)) * (1.0f / 65536.0f);
    int c;
    for (c = 0; c < 3; ++c) rgba[c] = a * ((IceTFloat)((h >> (16 * (c + 1))) & 0xFFFF) / 65536.0f);
    rgba[3] = a;
  }
}

static void fill(const Input* in, void* color, IceTFloat* depth) {
  const long n = (long)in->width * in->height;
  long i;
  if (in->mode == MODE_Z)
    for (i = 0; i < n; ++i) z_pixel(in, i, (IceTUByte*)color + 4 * i, depth + i);
  else
    for (i = 0; i < n; ++i) blend_pixel(in, i, (IceTFloat*)color + 4 * i);
}

/* Deterministic visibility order (front first), the same on every rank: a permutation of the
 * ranks drawn from the seed, as a view direction would give. */
static void visibility_order(uint64_t seed, int ranks, IceTInt* order) {
  int i;
  for (i = 0; i < ranks; ++i) order[i] = i;
  for (i = ranks - 1; i > 0; --i) {
    const int j = (int)(hash4(seed, 0xFFFFFFFFu, (uint64_t)i, 3) % (uint64_t)(i + 1));
    const IceTInt t = order[i];
    order[i] = order[j];
    order[j] = t;
  }
}

/* Rank `rank`'s pixel as its generator draws it: `in` becomes that rank's input first. */
static void rank_z_pixel(Input* in, int rank, long pixel, IceTUByte rgba[4], IceTFloat* depth) {
  in->rank = rank;
  make_rects(in);
  z_pixel(in, pixel, rgba, depth);
}

static void rank_blend_pixel(Input* in, int rank, long pixel, IceTFloat rgba[4]) {
  in->rank = rank;
  make_rects(in);
  blend_pixel(in, pixel, rgba);
}

/* --- the check -------------------------------------------------------------------------------- */

/* Compares CHECK_PIXELS pixels of the display rank's result with the serial reference; returns
 * the number that differ (printing the first few). z mode must match exactly: the nearest
 * fragment's colour, or the background (0) where no rank has one; on a depth tie (IceT leaves the
 * winner undefined) any of the tied ranks' colours is accepted. Blend mode composites `order`
 * front to back with premultiplied over in double, and accepts 1e-5 of the value (and of full
 * scale for values below 1, so near-zero channels are not held to float rounding of larger
 * intermediate terms). */
static long check_result(IceTImage image, const Input* base, const IceTInt* order, int tile_w,
                         int tile_h) {
  const long n = (long)tile_w * tile_h;
  Input in = *base;
  long bad = 0;
  int s, r;
  if (icetImageIsNull(image) || icetImageGetWidth(image) != tile_w ||
      icetImageGetHeight(image) != tile_h) {
    fprintf(stderr, "icet_bench: the display rank got no %dx%d image\n", tile_w, tile_h);
    return 1;
  }
  for (s = 0; s < CHECK_PIXELS; ++s) {
    /* Pixel t of tile 0 (the display's lower left) is display pixel p. */
    const long t = (long)(hash4(base->seed, 0xFFFFFFFEu, (uint64_t)s, 4) % (uint64_t)n);
    const long p = (t / tile_w) * base->width + t % tile_w;
    if (base->mode == MODE_Z) {
      const IceTUByte* got = icetImageGetColorcub(image) + 4 * t;
      IceTFloat best = 1.0f;
      int match = 0, any = 0;
      IceTUByte want[4] = {0, 0, 0, 0};
      /* First the nearest depth, then whether the result is the colour of a rank at it. */
      for (r = 0; r < base->ranks; ++r) {
        IceTUByte c[4];
        IceTFloat d;
        rank_z_pixel(&in, r, p, c, &d);
        if (d < best) best = d;
      }
      for (r = 0; r < base->ranks; ++r) {
        IceTUByte c[4];
        IceTFloat d;
        rank_z_pixel(&in, r, p, c, &d);
        if (d < 1.0f && d == best) {
          any = 1;
          if (!match) memcpy(want, c, 4);
          if (memcmp(got, c, 4) == 0) match = 1;
        }
      }
      if (!any) match = got[0] == 0 && got[1] == 0 && got[2] == 0 && got[3] == 0;
      if (!match && bad++ < 5)
        fprintf(stderr,
                "icet_bench: pixel (%ld, %ld): got %u %u %u %u, want %u %u %u %u (depth %.9g)\n",
                p % base->width, p / base->width, got[0], got[1], got[2], got[3], want[0], want[1],
                want[2], want[3], (double)best);
    } else {
      const IceTFloat* got = icetImageGetColorcf(image) + 4 * t;
      double acc[4] = {0, 0, 0, 0};
      int c, ok = 1;
      for (r = 0; r < base->ranks; ++r) {
        IceTFloat px[4];
        rank_blend_pixel(&in, order[r], p, px);
        {
          const double t = 1.0 - acc[3];
          for (c = 0; c < 4; ++c) acc[c] += t * (double)px[c];
        }
      }
      for (c = 0; c < 4; ++c) {
        const double d = fabs((double)got[c] - acc[c]);
        if (!(d <= BLEND_TOLERANCE * (fabs(acc[c]) > 1.0 ? fabs(acc[c]) : 1.0))) ok = 0;
      }
      if (!ok && bad++ < 5)
        fprintf(stderr,
                "icet_bench: pixel (%ld, %ld): got %.9g %.9g %.9g %.9g, want %.9g %.9g %.9g "
                "%.9g\n",
                p % base->width, p / base->width, (double)got[0], (double)got[1], (double)got[2],
                (double)got[3], acc[0], acc[1], acc[2], acc[3]);
    }
  }
  return bad;
}

/* --- resources -------------------------------------------------------------------------------- */

/* Resident memory (KiB, VmRSS) and open descriptors of this process, from Linux's /proc; -1 where
 * unreadable. A long run (--frames 10000 on a small image) must leave both flat after warm-up. */
static void usage_now(long* kib, long* fds) {
  char line[256];
  FILE* f = fopen("/proc/self/status", "r");
  *kib = -1;
  if (f) {
    while (fgets(line, sizeof line, f))
      if (strncmp(line, "VmRSS:", 6) == 0) *kib = strtol(line + 6, NULL, 10);
    fclose(f);
  }
  *fds = -1;
  {
    DIR* d = opendir("/proc/self/fd");
    if (d) {
      const struct dirent* e;
      long n = 0;
      while ((e = readdir(d)) != NULL)
        if (e->d_name[0] != '.') ++n;
      closedir(d);
      *fds = n - 1; /* the listing holds the descriptor that reads it */
    }
  }
}

/* --- timing ----------------------------------------------------------------------------------- */

static int compare_doubles(const void* a, const void* b) {
  const double x = *(const double*)a, y = *(const double*)b;
  return x < y ? -1 : x > y;
}

/* --draw: what the draw callback copies (the rank's buffers, the size of the display). */
static struct {
  const void* color;
  const IceTFloat* depth;
  int width, mode;
} draw_;

/* Copies the readback viewport of the rank's buffers into the render image, row by row. */
static void draw_callback(const IceTDouble* projection, const IceTDouble* modelview,
                          const IceTFloat* background, const IceTInt* readback, IceTImage result) {
  const size_t bpp = draw_.mode == MODE_Z ? 4 : 4 * sizeof(IceTFloat);
  const long pw = (long)icetImageGetWidth(result);
  unsigned char* color = draw_.mode == MODE_Z ? (unsigned char*)icetImageGetColorub(result)
                                              : (unsigned char*)icetImageGetColorf(result);
  IceTFloat* depth = draw_.mode == MODE_Z ? icetImageGetDepthf(result) : NULL;
  IceTInt rendered[4], global[4];
  long y, origin;
  (void)projection;
  (void)modelview;
  (void)background;
  icetGetIntegerv(ICET_RENDERED_VIEWPORT, rendered);
  icetGetIntegerv(ICET_GLOBAL_VIEWPORT, global);
  origin = (long)(rendered[1] - global[1]) * draw_.width + (rendered[0] - global[0]);
  for (y = readback[1]; y < readback[1] + readback[3]; ++y) {
    const long in = origin + y * draw_.width + readback[0], out = y * pw + readback[0];
    memcpy(color + (size_t)out * bpp, (const unsigned char*)draw_.color + (size_t)in * bpp,
           (size_t)readback[2] * bpp);
    if (depth) memcpy(depth + out, draw_.depth + in, sizeof(IceTFloat) * (size_t)readback[2]);
  }
}

/* One run; returns 0 when the check passed. Collective. */
static int run(const Options* o, int ranks, int mode, int pattern, double active, int strategy,
               int single_image) {
  const IceTFloat background[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  const long n = (long)o->width * o->height;
  const int total = o->warmup + o->frames;
  double* times = malloc(sizeof(double) * (size_t)o->frames);
  IceTInt* order = malloc(sizeof(IceTInt) * (size_t)ranks);
  void* color = malloc((mode == MODE_Z ? 4 : 4 * sizeof(IceTFloat)) * (size_t)n);
  IceTFloat* depth = mode == MODE_Z ? malloc(sizeof(IceTFloat) * (size_t)n) : NULL;
  IceTImage image = icetImageNull();
  Input in;
  int f, failed = 0;
  long bad = 0;
  long growth[2] = {0, 0}, kib0 = 0, fds0 = 0; /* resident KiB, descriptors */

  if (!times || !order || !color || (mode == MODE_Z && !depth)) {
    fprintf(stderr, "icet_bench: rank %d: out of memory for %dx%d buffers\n", rank_, o->width,
            o->height);
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  setup_input(&in, o->width, o->height, rank_, ranks, mode, pattern, active, o->seed);
  fill(&in, color, depth);
  visibility_order(in.seed, ranks, order);

  icetResetTiles();
  {
    const int tw = o->width / o->tile_cols, th = o->height / o->tile_rows;
    int i, j;
    for (j = 0; j < o->tile_rows; ++j)
      for (i = 0; i < o->tile_cols; ++i) {
        const int w = i + 1 < o->tile_cols ? tw : o->width - i * tw;
        const int h = j + 1 < o->tile_rows ? th : o->height - j * th;
        icetAddTile(i * tw, j * th, w, h, j * o->tile_cols + i);
      }
  }
  icetStrategy((IceTEnum)strategy);
  icetSingleImageStrategy((IceTEnum)single_image);
  if (mode == MODE_Z) {
    icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_UBYTE);
    icetSetDepthFormat(ICET_IMAGE_DEPTH_FLOAT);
    icetCompositeMode(ICET_COMPOSITE_MODE_Z_BUFFER);
    icetDisable(ICET_ORDERED_COMPOSITE);
  } else {
    icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_FLOAT);
    icetSetDepthFormat(ICET_IMAGE_DEPTH_NONE);
    icetCompositeMode(ICET_COMPOSITE_MODE_BLEND);
    icetEnable(ICET_ORDERED_COMPOSITE);
    icetCompositeOrder(order);
  }
  if (o->interlace)
    icetEnable(ICET_INTERLACE_IMAGES);
  else
    icetDisable(ICET_INTERLACE_IMAGES);
  if (o->draw) {
    draw_.color = color;
    draw_.depth = depth;
    draw_.width = o->width;
    draw_.mode = mode;
    icetDrawCallback(draw_callback);
    /* The largest tile: the last column and row take the remainder. */
    icetPhysicalRenderSize(o->width - (o->tile_cols - 1) * (o->width / o->tile_cols),
                           o->height - (o->tile_rows - 1) * (o->height / o->tile_rows));
  }
  if (icetGetError() != ICET_NO_ERROR) failed = 1;

  for (f = 0; f < total && !failed; ++f) {
    double t0, frame[2];
    if (f == o->warmup) usage_now(&kib0, &fds0);
    MPI_Barrier(MPI_COMM_WORLD);
    t0 = MPI_Wtime();
    if (o->draw) {
      static const IceTDouble identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
      IceTDouble render = 0;
      image = icetDrawFrame(identity, identity, background);
      icetGetDoublev(ICET_RENDER_TIME, &render);
      frame[0] = MPI_Wtime() - t0 - render;
    } else {
      image = icetCompositeImage(color, depth, NULL, NULL, NULL, background);
      frame[0] = MPI_Wtime() - t0;
    }
    /* {time, error}: one reduction gives the slowest rank and whether any rank failed. */
    frame[1] = icetGetError() != ICET_NO_ERROR;
    MPI_Allreduce(MPI_IN_PLACE, frame, 2, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
    if (frame[1] > 0.0) failed = 1;
    if (f >= o->warmup) times[f - o->warmup] = frame[0];
  }

  {
    long kib, fds;
    usage_now(&kib, &fds);
    growth[0] = kib - kib0;
    growth[1] = fds - fds0;
    MPI_Allreduce(MPI_IN_PLACE, growth, 2, MPI_LONG, MPI_MAX, MPI_COMM_WORLD);
  }
  if (rank_ == 0 && !failed)
    bad = check_result(image, &in, order, o->width / o->tile_cols, o->height / o->tile_rows);
  MPI_Bcast(&bad, 1, MPI_LONG, 0, MPI_COMM_WORLD);
  if (bad) failed = 1;

  if (rank_ == 0) {
    char what[192];
    snprintf(what, sizeof what, "%d ranks %dx%d %s %s active %g %s/%s tiles %dx%d%s%s", ranks,
             o->width, o->height, name_of(kModes, mode), name_of(kPatterns, pattern), in.active,
             name_of(kStrategies, strategy), name_of(kSingleImage, single_image), o->tile_cols,
             o->tile_rows, o->draw ? " draw" : "", o->interlace ? "" : " no-interlace");
    if (failed && !bad) {
      printf("icet_bench: %s: %s raised an error, check FAILED\n", what,
             o->draw ? "icetDrawFrame" : "icetCompositeImage");
    } else {
      double median;
      qsort(times, (size_t)o->frames, sizeof(double), compare_doubles);
      median = o->frames % 2 ? times[o->frames / 2]
                             : 0.5 * (times[o->frames / 2 - 1] + times[o->frames / 2]);
      printf("icet_bench: %s: median %.3f ms min %.3f ms (%d frames) check %s\n", what,
             1e3 * median, 1e3 * times[0], o->frames, bad ? "FAILED" : "ok");
      printf(
          "icet_bench: %s: over the timed frames resident memory grew by %ld KiB, open "
          "descriptors by %ld (largest on a rank)\n",
          what, growth[0], growth[1]);
      if (bad) printf("icet_bench: %ld of %d checked pixels differ\n", bad, CHECK_PIXELS);
    }
    fflush(stdout);
  }
  free(times);
  free(order);
  free(color);
  free(depth);
  return failed;
}

int main(int argc, char** argv) {
  Options o;
  IceTCommunicator comm;
  IceTContext context;
  int ranks, m, p, a, s, si, failed = 0;

  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &ranks);
  parse_options(argc, argv, &o);
  if (o.tile_cols * o.tile_rows > ranks) {
    char buf[64];
    snprintf(buf, sizeof buf, "%dx%d", o.tile_cols, o.tile_rows);
    usage_error("--tiles %s: IceT displays at most one tile a process, and there are fewer", buf);
  }

  comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  context = icetCreateContext(comm);
  for (m = 0; m < o.num_modes && !failed; ++m)
    for (p = 0; p < o.num_patterns && !failed; ++p)
      for (a = 0; a < (o.patterns[p] == PATTERN_DENSE ? 1 : o.num_actives) && !failed; ++a)
        for (s = 0; s < o.num_strategies && !failed; ++s)
          for (si = 0; si < o.num_single_images && !failed; ++si)
            failed = run(&o, ranks, o.modes[m], o.patterns[p], o.actives[a], o.strategies[s],
                         o.single_images[si]);
  icetDestroyContext(context);
  icetDestroyMPICommunicator(comm);
  MPI_Finalize();
  return failed ? 1 : 0;
}
