/* Host-only fuzz driver (not firmware): drives the generated C and the C API with hostile
 * inputs, built with -fsanitize=address,undefined -fno-sanitize-recover=all by
 * pneugen.codegen.fuzz. After every step it checks the API's promises:
 *   - f_hat and quality are finite, quality in [0, 1];
 *   - the configuration is one of the model's and its valve mask is that configuration's;
 *   - valid implies f_min <= f_hat <= f_max.
 * Usage: fuzz_driver STEPS SEED F_MIN F_MAX. Prints one line "steps valid_steps faults" on
 * success; on a broken promise prints the step, the inputs and the outputs, and exits 1. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pneugen.h"

static uint64_t rng_state;

static uint64_t next(void) { /* xorshift64* */
  rng_state ^= rng_state >> 12;
  rng_state ^= rng_state << 25;
  rng_state ^= rng_state >> 27;
  return rng_state * 2685821657736338717ULL;
}

static double uniform(void) { return (double)(next() >> 11) * (1.0 / 9007199254740992.0); }

static int32_t any_int32(void) { return (int32_t)(uint32_t)next(); }

static float any_float(void) { /* random bits: NaN, inf, denormals, huge, tiny */
  uint32_t b = (uint32_t)next();
  float f;
  memcpy(&f, &b, sizeof f);
  return f;
}

/* The hostile input classes, each held for a random stretch of samples. */
enum { CLEAN, BITS, RAILS, STUCK, JUMPS, SPIKES, FLOAT_BITS, NONFINITE, HUGE_COUNTS, N_CLASSES };

typedef struct {
  int kind, left;
  double f, phase, amp;
  int32_t stuck;
} regime_t;

static void new_regime(regime_t *r) {
  r->kind = (int)(next() % N_CLASSES);
  if (next() % 3 == 0) r->kind = CLEAN; /* clean tones a third of the time */
  r->left = 1 + (int)(next() % 4000);
  r->f = 0.3 + 8.0 * uniform();
  r->amp = (double)(PNEUGEN_LVDT_ZERO_COUNTS) * (0.01 + 0.5 * uniform());
  r->stuck = (int32_t)(next() % (1u << PNEUGEN_LVDT_BITS));
}

static int32_t clean_counts(regime_t *r, int k) {
  double v = PNEUGEN_LVDT_ZERO_COUNTS + r->amp * sin(r->phase + 6.283185307179586 * r->f * k * 1e-3);
  return (int32_t)v;
}

static int32_t lvdt_sample(regime_t *r, int k) {
  int32_t top = (1 << PNEUGEN_LVDT_BITS) - 1;
  switch (r->kind) {
    case CLEAN: return clean_counts(r, k);
    case BITS: return (int32_t)(next() % (uint32_t)(top + 1));
    case RAILS: return (next() & 1) ? top : 0;
    case STUCK: return r->stuck;
    case JUMPS: return ((k / 5) & 1) ? top : 0;
    case SPIKES: return (next() % 50 == 0) ? any_int32() : clean_counts(r, k);
    case HUGE_COUNTS: return any_int32();
    default: return clean_counts(r, k);
  }
}

static int check(const pneugen_out_t *o, double f_min, double f_max) {
  if (!isfinite(o->f_hat) || !isfinite(o->quality)) return 1;
  if (o->quality < 0.0f || o->quality > 1.0f) return 2;
  if (o->pipe < 0 || o->pipe >= PNEUGEN_N_CONFIGS) return 3;
  if (o->valves != pneugen_config_valves[o->pipe]) return 4;
  if (o->valid && !((double)o->f_hat >= f_min && (double)o->f_hat <= f_max)) return 5;
  return 0;
}

int main(int argc, char **argv) {
  long steps, k, valid_steps = 0, faults = 0;
  double f_min, f_max;
  regime_t r;
  pneugen_out_t o;
  pneugen_init_t info;
  int32_t p_nominal, top_p = (1 << PNEUGEN_PRESSURE_BITS) - 1;
  if (argc != 5) {
    fprintf(stderr, "usage: %s STEPS SEED F_MIN F_MAX\n", argv[0]);
    return 2;
  }
  steps = atol(argv[1]);
  rng_state = (uint64_t)strtoull(argv[2], NULL, 10) * 0x9E3779B97F4A7C15ULL + 1;
  f_min = atof(argv[3]);
  f_max = atof(argv[4]);
  pneugen_reset();
  /* hostile start-up readings first (every int32 edge), then a plausible one */
  pneugen_init_counts(INT32_MIN, INT32_MIN, INT32_MAX, &info);
  pneugen_init_counts(INT32_MAX, INT32_MAX, 1, &info);
  pneugen_init_counts(-1, -1, -1, &info);
  pneugen_init_counts(0, 0, 0, &info);
  (void)pneugen_lvdt_from_counts(INT32_MIN);
  (void)pneugen_lvdt_from_counts(INT32_MAX);
  (void)pneugen_pressure_from_counts(INT32_MIN);
  (void)pneugen_pressure_from_counts(INT32_MAX);
  p_nominal = (int32_t)(PNEUGEN_P_GAUGE_NOMINAL / PNEUGEN_PRESSURE_LSB + 0.5f);
  pneugen_init_counts(p_nominal, PNEUGEN_LVDT_ZERO_COUNTS, 1, &info);
  new_regime(&r);
  for (k = 0; k < steps; ++k) {
    int32_t lv, pr;
    int bad;
    if (--r.left <= 0) new_regime(&r);
    lv = lvdt_sample(&r, (int)(k % 1000000));
    pr = r.kind == HUGE_COUNTS ? any_int32()
       : (r.kind == CLEAN ? p_nominal + (int32_t)(next() % 64) - 32 : (int32_t)(next() % (uint32_t)(top_p + 1)));
    if (r.kind == FLOAT_BITS || r.kind == NONFINITE) {
      float s = r.kind == FLOAT_BITS ? any_float() : (next() & 1 ? NAN : -INFINITY);
      pneugen_step((casadi_real)s, (casadi_real)any_float(), (casadi_real)any_float(), &o);
    } else {
      pneugen_step_counts(lv, lv, pr, &o);
    }
    bad = check(&o, f_min, f_max);
    if (bad) {
      fprintf(stderr, "step %ld (regime %d): check %d failed: f_hat %g quality %g valid %d "
              "pipe %d valves %u (lvdt %ld, pressure %ld)\n", k, r.kind, bad, (double)o.f_hat,
              (double)o.quality, o.valid, o.pipe, o.valves, (long)lv, (long)pr);
      return 1;
    }
    valid_steps += o.valid;
    faults += !o.sample_good;
  }
  printf("%ld %ld %ld\n", steps, valid_steps, faults);
  return 0;
}
