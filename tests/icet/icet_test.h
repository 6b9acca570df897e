/* Shared helpers of the IceT example programs (the .c files of tests/icet).
 *
 * The programs are written the way an IceT application uses IceT; this file supplies what an
 * application would get from its renderer (per-rank partial images) and what a test needs on top:
 * a serial double-precision reference written from IceT's documented semantics, independently of
 * numacomp, and a comparison with a stated tolerance.
 *
 * Images follow IceT's conventions: rows bottom to top, pixel (x, y) at index y * width + x,
 * premultiplied colour, depth in [0, 1] with 1 (and beyond) meaning no fragment. */
#ifndef NUMACOMP_TESTS_ICET_TEST_H
#define NUMACOMP_TESTS_ICET_TEST_H

#include <IceT.h>
#include <IceTMPI.h>

/* What every rank composites in one frame. */
typedef struct {
  IceTInt tile_x, tile_y; /* the tile's position in the display */
  int width, height;      /* the tile, and so every buffer */
  IceTEnum color_format;  /* ICET_IMAGE_COLOR_* */
  int blend;              /* 0: z-buffer, 1: blend */
  unsigned seed;
  int full_valid; /* every rank's whole buffer is valid (no valid pixels viewport) */
} TestFrame;

/* One rank's pre-rendered input, as its renderer would have left it. Pixels outside `valid` (when
 * has_valid) hold garbage that must not reach the result. */
typedef struct {
  void* color; /* NULL for ICET_IMAGE_COLOR_NONE */
  float* depth;
  IceTInt valid[4];
  int has_valid;
} Partial;

void make_partial(const TestFrame* f, int rank, Partial* p);
void free_partial(Partial* p);

/* The reference composite of the partial images of ranks 0..ranks-1 in visibility order `order`
 * (front first; NULL means rank order), in double. `valid` (NULL: each rank's valid viewport of
 * make_partial) gives 4 integers per rank, the pixels of each rank that count. rgba is 4 * width
 * * height premultiplied
 * channels in [0, 1], depth width * height values (1 where no fragment). Background as IceT:
 * z-buffer mode fills pixels without a fragment with the background colour (for ubyte the
 * truncated byte IceT packs); blend mode composites on black and, when correct_background is set
 * and the background is not black, blends the background under the result. */
void reference_composite(const TestFrame* f, int ranks, const IceTInt* order, const IceTInt* valid,
                         const float bg[4], int correct_background, double* rgba, double* depth);

/* Compares pixels [begin, end) of `image` with the reference. color_tol and depth_tol are the
 * largest accepted absolute differences (in [0, 1] units); pass a negative depth_tol to skip
 * depth. Prints the first mismatches and returns how many pixels differ. */
long compare_with_reference(IceTImage image, const TestFrame* f, const double* rgba,
                            const double* depth, long begin, long end, double color_tol,
                            double depth_tol, const char* what);

/* Sets IceT's colour format, depth format and composite mode to f's: depth with z-buffering, none
 * with blending. */
void use_frame_formats(const TestFrame* f);
/* Uses f's formats (use_frame_formats) and makes f's tile, displayed on `display`, IceT's only
 * tile. */
void use_frame(const TestFrame* f, int display);

/* Computes the reference composite (reference_composite) and compares the whole of `image` with
 * it (compare_with_reference). Returns how many pixels differ. */
long check_against_reference(IceTImage image, const TestFrame* f, int ranks, const IceTInt* order,
                             const IceTInt* valid, const float bg[4], int correct_background,
                             double color_tol, double depth_tol, const char* what);

/* Composites this rank's partial image of f (with depth unless f blends) under the current IceT
 * state, the tile's display rank being `display`, and checks the result: on the display rank
 * against the reference of ranks 0..ranks-1 in `order` (check_against_reference), on the others,
 * when ICET_COLLECT_IMAGES is on, that IceT returned the null image. Returns the image. */
IceTImage composite_and_check(const TestFrame* f, int rank, int ranks, int display,
                              const IceTInt* order, const float bg[4], int correct_background,
                              double color_tol, double depth_tol, const char* what);

/* The sweep of the single-tile examples: three tiles (one offset in the display, one of a single
 * pixel), each under every strategy and, for the strategies that use one, every single-image
 * strategy. SWEEP_FRAMES is its number of frames. start_sweep_frame returns frame `frame` of the
 * sweep with the given colour format, mode and seed, after making it IceT's frame (use_frame) and
 * setting its strategies and ICET_MAGIC_K. */
#define SWEEP_FRAMES 45
TestFrame start_sweep_frame(int frame, IceTEnum color_format, int blend, unsigned seed, int display,
                            IceTInt magic_k);

/* Deterministic permutation of 0..n-1 (the same on every rank for the same seed). */
void shuffled_order(int n, unsigned seed, IceTInt* order);

/* Records a failure (printed with the rank) and counts it; the programs exit with the sum of the
 * failures over all ranks. */
void fail_check(const char* fmt, ...);
int failures(void);
/* Collective: every rank returns the total number of failures, and rank 0 prints a summary. */
int finish_test(const char* name);

/* What start_test opens and end_test closes: an IceT communicator of MPI_COMM_WORLD and a context
 * on it. */
typedef struct {
  IceTCommunicator comm;
  IceTContext context;
} TestHandles;

/* The start of a test program: MPI, an IceT communicator of MPI_COMM_WORLD and a context on it,
 * this rank and the number of ranks (from IceT's state), and the given diagnostics. */
TestHandles start_test(int* argc, char*** argv, IceTEnum diagnostics, int* rank, int* size);
/* The end: destroys the context and the communicator (unless ICET_COMM_NULL), prints the
 * summary (finish_test) and finalises MPI. Returns the program's exit status. */
int end_test(const char* name, TestHandles handles);

/* Checks icetGetError() returns `expected`; `what` names the call. */
void expect_error(IceTEnum expected, const char* what);

/* Every IceT 2.x strategy, and every single-image strategy (used by SEQUENTIAL and REDUCE). */
static const IceTEnum kStrategies[] = {ICET_STRATEGY_DIRECT, ICET_STRATEGY_SEQUENTIAL,
                                       ICET_STRATEGY_SPLIT, ICET_STRATEGY_REDUCE,
                                       ICET_STRATEGY_VTREE};
static const IceTEnum kSingleImageStrategies[] = {
    ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC, ICET_SINGLE_IMAGE_STRATEGY_BSWAP,
    ICET_SINGLE_IMAGE_STRATEGY_TREE,      ICET_SINGLE_IMAGE_STRATEGY_RADIXK,
    ICET_SINGLE_IMAGE_STRATEGY_RADIXKR,   ICET_SINGLE_IMAGE_STRATEGY_BSWAP_FOLDING};
#define NUM_STRATEGIES 5
#define NUM_SINGLE_IMAGE_STRATEGIES 6

#endif
