/* IceT example: the radix-k tuning state, ICET_MAGIC_K and ICET_MAX_IMAGE_SPLIT.
 *
 * IceT stores whatever icetStateSetInteger sets and interprets the values when it composites: a
 * max image split below 1 means no limit, and numacomp reads a magic k below 2 as the default
 * (IceT's radix-k has no meaning for it). Programs set 0 to mean "no limit", so setting must not
 * raise errors. Only the environment variables of the same names are checked, when a context is
 * created: an invalid one raises ICET_INVALID_VALUE and the default stays. The program checks the
 * environment it was started with against that rule, then sets values through the state API and
 * composites with the radix-k strategies, checking each image against the serial reference. */
#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "icet_test.h"

static IceTInt g_rank, g_size;

/* Stored values, including the ones that mean "no limit" / "the default" and the largest. */
static const IceTInt kValues[] = {-1, 0, 1, 2, 3, 1000, 2147483647};
#define NUM_VALUES 7

/* What IceT makes of an environment variable at context creation: the value when atoi gives
 * more than `min_valid` - 1, else the default, with an error. */
static IceTInt expected_from_env(const char* name, IceTInt min_valid, IceTInt def, int* invalid) {
  const char* v = getenv(name);
  if (v == NULL) return def;
  if (atoi(v) >= min_valid) return atoi(v);
  *invalid = 1;
  return def;
}

static void check_environment(void) {
  int invalid = 0;
  IceTInt k, split;
  const IceTInt want_k = expected_from_env("ICET_MAGIC_K", 2, ICET_MAGIC_K_DEFAULT, &invalid);
  const IceTInt want_split =
      expected_from_env("ICET_MAX_IMAGE_SPLIT", 1, ICET_MAX_IMAGE_SPLIT_DEFAULT, &invalid);
  expect_error(invalid ? ICET_INVALID_VALUE : ICET_NO_ERROR, "icetCreateContext's environment");
  icetGetIntegerv(ICET_MAGIC_K, &k);
  icetGetIntegerv(ICET_MAX_IMAGE_SPLIT, &split);
  if (k != want_k || split != want_split)
    fail_check("from the environment: ICET_MAGIC_K %d (want %d), ICET_MAX_IMAGE_SPLIT %d (want %d)",
               k, want_k, split, want_split);
  if (g_rank == 0)
    printf("environment: ICET_MAGIC_K=%s ICET_MAX_IMAGE_SPLIT=%s -> %d, %d%s\n",
           getenv("ICET_MAGIC_K") ? getenv("ICET_MAGIC_K") : "(unset)",
           getenv("ICET_MAX_IMAGE_SPLIT") ? getenv("ICET_MAX_IMAGE_SPLIT") : "(unset)", k, split,
           invalid ? " (invalid: default kept)" : "");
}

/* The radix-k k-vector the current state resolves to. */
static IceTInt k_vector(IceTInt k[32]) {
  IceTInt rounds;
  icetGetIntegerv(NUMACOMP_ICET_NUM_ROUNDS, &rounds);
  icetGetIntegerv(NUMACOMP_ICET_K_VECTOR, k);
  return rounds;
}

static int same_k(IceTInt na, const IceTInt* a, IceTInt nb, const IceTInt* b) {
  return na == nb && memcmp(a, b, sizeof(IceTInt) * (size_t)na) == 0;
}

static void test_set_and_read_back(void) {
  IceTInt def_k[32], k[32], split_k[32], def_rounds, rounds, got, product;
  int i, j;
  icetStrategy(ICET_STRATEGY_REDUCE);
  icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_RADIXK);
  icetStateSetInteger(ICET_MAGIC_K, ICET_MAGIC_K_DEFAULT);
  def_rounds = k_vector(def_k);

  for (i = 0; i < NUM_VALUES; ++i) {
    const IceTInt v = kValues[i];
    icetStateSetInteger(ICET_MAGIC_K, v);
    expect_error(ICET_NO_ERROR, "icetStateSetInteger(ICET_MAGIC_K)");
    icetGetIntegerv(ICET_MAGIC_K, &got);
    if (got != v) fail_check("ICET_MAGIC_K set to %d reads %d", v, got);
    rounds = k_vector(k);
    for (j = 0, product = 1; j < rounds; ++j) product *= k[j];
    if (product != g_size)
      fail_check("ICET_MAGIC_K %d: the k-vector multiplies to %d, not %d", v, product, g_size);
    /* Below 2 the default applies; at least P, one round among all ranks. */
    if (v < 2 && !same_k(rounds, k, def_rounds, def_k))
      fail_check("ICET_MAGIC_K %d: %d rounds, not the default's %d", v, rounds, def_rounds);
    if (v >= g_size && g_size > 1 && (rounds != 1 || k[0] != g_size))
      fail_check("ICET_MAGIC_K %d: %d rounds (k[0] = %d), not one of %d", v, rounds, k[0], g_size);
  }

  icetStateSetInteger(ICET_MAGIC_K, ICET_MAGIC_K_DEFAULT);
  for (i = 0; i < NUM_VALUES; ++i) {
    const IceTInt v = kValues[i];
    icetStateSetIntegerv(ICET_MAX_IMAGE_SPLIT, 1, &v);
    expect_error(ICET_NO_ERROR, "icetStateSetIntegerv(ICET_MAX_IMAGE_SPLIT)");
    icetGetIntegerv(ICET_MAX_IMAGE_SPLIT, &got);
    if (got != v) fail_check("ICET_MAX_IMAGE_SPLIT set to %d reads %d", v, got);
    /* numacomp never limits the split: the schedule does not depend on it. */
    rounds = k_vector(split_k);
    if (!same_k(rounds, split_k, def_rounds, def_k))
      fail_check("ICET_MAX_IMAGE_SPLIT %d changed the k-vector", v);
  }
  icetStateSetInteger(ICET_MAX_IMAGE_SPLIT, ICET_MAX_IMAGE_SPLIT_DEFAULT);
}

/* Composites with every pair of stored values under the strategies that map to radix-k, in
 * z-buffer mode (exact) and ordered blending (float rounding). */
static void test_composites(void) {
  static const IceTEnum strategies[][2] = {
      {ICET_STRATEGY_REDUCE, ICET_SINGLE_IMAGE_STRATEGY_RADIXK},
      {ICET_STRATEGY_REDUCE, ICET_SINGLE_IMAGE_STRATEGY_RADIXKR},
      {ICET_STRATEGY_SEQUENTIAL, ICET_SINGLE_IMAGE_STRATEGY_RADIXK},
      {ICET_STRATEGY_SEQUENTIAL, ICET_SINGLE_IMAGE_STRATEGY_RADIXKR}};
  const float bg[4] = {0.25f, 0.5f, 0.75f, 1.0f};
  IceTInt* order = malloc(sizeof(IceTInt) * (size_t)g_size);
  int a, b, s, frame = 0;
  for (a = 0; a < NUM_VALUES; ++a)
    for (b = 0; b < NUM_VALUES; ++b)
      for (s = 0; s < 4; ++s, ++frame) {
        const int blend = frame % 2;
        TestFrame f = {
            0, 0, 13 + frame % 5, 11, ICET_IMAGE_COLOR_RGBA_UBYTE, blend, 500u + (unsigned)frame,
            0};
        const int display = frame % g_size;
        char what[160];

        if (blend) f.color_format = ICET_IMAGE_COLOR_RGBA_FLOAT;
        use_frame(&f, display);
        if (blend) {
          icetEnable(ICET_ORDERED_COMPOSITE);
          shuffled_order(g_size, 3u * (unsigned)frame + 1u, order);
          icetCompositeOrder(order);
        } else {
          icetDisable(ICET_ORDERED_COMPOSITE);
        }
        icetStrategy(strategies[s][0]);
        icetSingleImageStrategy(strategies[s][1]);
        icetStateSetInteger(ICET_MAGIC_K, kValues[a]);
        icetStateSetInteger(ICET_MAX_IMAGE_SPLIT, kValues[b]);
        expect_error(ICET_NO_ERROR, "setting the state for a frame");
        snprintf(what, sizeof what, "%s/%s %s, ICET_MAGIC_K %d, ICET_MAX_IMAGE_SPLIT %d (%s)",
                 icetGetStrategyName(), icetGetSingleImageStrategyName(),
                 blend ? "ordered blend" : "z-buffer", kValues[a], kValues[b],
                 numacompIcetGetScheduleName());

        /* ubyte is exact; float blending within the rounding of P - 1 blends (blend_float.c). */
        composite_and_check(&f, g_rank, g_size, display, blend ? order : NULL, bg, 0,
                            blend ? 1e-5 : 1e-12, -1.0, what);
      }
  free(order);
}

int main(int argc, char** argv) {
  const TestHandles handles =
      start_test(&argc, &argv, ICET_DIAG_ERRORS | ICET_DIAG_ROOT_NODE, &g_rank, &g_size);
  check_environment();
  test_set_and_read_back();
  test_composites();

  return end_test("icet_state", handles);
}
