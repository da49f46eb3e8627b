/* pneugen C API (see pneugen.h). Hand-written; composes the generated functions. */
#include "pneugen.h"

#include <math.h>

#include "pneugen_controller.h"
#include "pneugen_estimator.h"
#include "pneugen_init.h"

#define K PNEUGEN_EST_CHAINS
#define NC PNEUGEN_EST_CHAIN_SIZE
#define NG PNEUGEN_EST_GLOB_SIZE

#define MAX4(a, b, c, d) ((a) > (b) ? ((a) > (c) ? ((a) > (d) ? (a) : (d)) : ((c) > (d) ? (c) : (d))) \
                                    : ((b) > (c) ? ((b) > (d) ? (b) : (d)) : ((c) > (d) ? (c) : (d))))
#define SZ_ARG MAX4(pneugen_est_input_SZ_ARG, pneugen_est_evaluate_SZ_ARG, \
                    pneugen_est_output_SZ_ARG, pneugen_controller_step_SZ_ARG)
#define SZ_RES MAX4(pneugen_est_input_SZ_RES, pneugen_est_evaluate_SZ_RES, \
                    pneugen_est_output_SZ_RES, pneugen_controller_step_SZ_RES)
#define MAX2(a, b) ((a) > (b) ? (a) : (b))
#define SZ_IW (MAX2(MAX4(pneugen_est_input_SZ_IW, pneugen_est_evaluate_SZ_IW, \
                         pneugen_est_output_SZ_IW, pneugen_init_reading_SZ_IW), \
                    pneugen_controller_step_SZ_IW) + 1)
#define SZ_W (MAX2(MAX4(pneugen_est_input_SZ_W, pneugen_est_evaluate_SZ_W, \
                        pneugen_est_output_SZ_W, pneugen_init_reading_SZ_W), \
                   pneugen_controller_step_SZ_W) + 1)

/* state. The generated functions never write over their inputs, so every state vector has two
 * buffers and a selector: a piece reads the current one and writes the other, then the selector
 * flips (no copies: they were a fifth of the step on a Cortex-M4). */
static casadi_real chain_buf[2][K][NC]; /* estimator chains, in storage order */
static unsigned char chain_sel[K];
static casadi_real glob_buf[2][NG];     /* estimator globals */
static unsigned char glob_sel;
static int pos0;                        /* storage index of the chain in position 0 */
static casadi_real ctl_buf[2][PNEUGEN_CTL_STATE_SIZE];
static unsigned char ctl_sel;
static casadi_real mod2[PNEUGEN_MOD2_SIZE];
static casadi_real ref[2]; /* (LVDT displacement, gauge pressure) of the start-up reading */
static int initialised;

#define CHAIN(k) chain_buf[chain_sel[k]][k]
#define CHAIN_NEXT(k) chain_buf[chain_sel[k] ^ 1][k]
#define GLOB glob_buf[glob_sel]
#define GLOB_NEXT glob_buf[glob_sel ^ 1]
#define CTL ctl_buf[ctl_sel]
#define CTL_NEXT ctl_buf[ctl_sel ^ 1]

/* work buffers */
static const casadi_real *arg[SZ_ARG > pneugen_init_reading_SZ_ARG ? SZ_ARG : pneugen_init_reading_SZ_ARG];
static casadi_real *res[SZ_RES > pneugen_init_reading_SZ_RES ? SZ_RES : pneugen_init_reading_SZ_RES];
static casadi_int iw[SZ_IW];
static casadi_real w[SZ_W];

static void copy(casadi_real *dst, const casadi_real *src, int n) {
  int i;
  for (i = 0; i < n; ++i) dst[i] = src[i];
}

void pneugen_reset(void) {
  int k;
  for (k = 0; k < K; ++k) {
    chain_sel[k] = 0;
    copy(CHAIN(k), pneugen_est_chain_init[k], NC);
  }
  glob_sel = 0;
  copy(GLOB, pneugen_est_glob_init, NG);
  ctl_sel = 0;
  copy(CTL, pneugen_ctl_state_init, PNEUGEN_CTL_STATE_SIZE);
  copy(mod2, pneugen_mod2_nominal, PNEUGEN_MOD2_SIZE);
  ref[0] = (casadi_real)0;
  ref[1] = PNEUGEN_P_GAUGE_NOMINAL;
  pos0 = 0;
  initialised = 0;
}

const char *pneugen_model_sha256(void) { return PNEUGEN_MODEL_SHA256; }

int pneugen_init(casadi_real p_gauge, casadi_real z, pneugen_init_t *info) {
  casadi_real M, wtr, ftr, Ttr, valid, m2[PNEUGEN_MOD2_SIZE];
  static int first = 1;
  if (first) {
    pneugen_reset();
    first = 0;
  }
  arg[0] = &p_gauge;
  arg[1] = &z;
  res[0] = &M;
  res[1] = &wtr;
  res[2] = &ftr;
  res[3] = &Ttr;
  res[4] = &valid;
  res[5] = m2;
  pneugen_init_reading(arg, res, iw, w, 0);
  initialised = valid > (casadi_real)0.5;
  if (initialised) {
    copy(mod2, m2, PNEUGEN_MOD2_SIZE);
    ref[0] = z - PNEUGEN_HEIGHT_NOMINAL;
    ref[1] = p_gauge;
  }
  if (info) {
    info->mass = M;
    info->omega_tr = wtr;
    info->f_tr = ftr;
    info->T_tr = Ttr;
    info->valid = initialised;
  }
  return initialised ? 0 : 1;
}

/* counts are offset from mid-scale (0 m) in integers first: subtracting the range in float
 * after the multiplication would cancel 0.05 m against 0.05 m and leave an error of one ulp of
 * 0.05 m (4e-9 m, 1e-6 of a 3 mm signal) */
#define LVDT_TOP ((int32_t)((1L << PNEUGEN_LVDT_BITS) - 1))
#define PRESSURE_TOP ((int32_t)((1L << PNEUGEN_PRESSURE_BITS) - 1))
#define WIDEST_BITS (PNEUGEN_LVDT_BITS > PNEUGEN_PRESSURE_BITS ? PNEUGEN_LVDT_BITS : PNEUGEN_PRESSURE_BITS)
#define MAX_READINGS ((int32_t)((1L << 24) >> WIDEST_BITS)) /* n * 2^bits < 2^24: exact in float */

/* a count outside the ADC's range is no reading (NaN); inside it, the integer offset cannot
 * overflow */
casadi_real pneugen_lvdt_from_counts(int32_t counts) {
  if (counts < 0 || counts > LVDT_TOP) return (casadi_real)NAN;
  return (casadi_real)(counts - PNEUGEN_LVDT_ZERO_COUNTS) * PNEUGEN_LVDT_LSB;
}

casadi_real pneugen_pressure_from_counts(int32_t counts) {
  if (counts < 0 || counts > PRESSURE_TOP) return (casadi_real)NAN;
  return (casadi_real)counts * PNEUGEN_PRESSURE_LSB;
}

int pneugen_init_counts(int32_t pressure_sum, int32_t lvdt_sum, int32_t n, pneugen_init_t *info) {
  casadi_real inv_n, p, x;
  /* sums that n readings cannot give are an implausible reading (no int32 overflow below) */
  if (n < 1 || n > MAX_READINGS || pressure_sum < 0 || lvdt_sum < 0 ||
      pressure_sum > n * PRESSURE_TOP || lvdt_sum > n * LVDT_TOP)
    return pneugen_init((casadi_real)NAN, (casadi_real)NAN, info);
  inv_n = (casadi_real)1 / (casadi_real)n;
  p = (casadi_real)pressure_sum * inv_n * PNEUGEN_PRESSURE_LSB;
  x = (casadi_real)(lvdt_sum - n * PNEUGEN_LVDT_ZERO_COUNTS) * inv_n * PNEUGEN_LVDT_LSB;
  return pneugen_init(p, PNEUGEN_HEIGHT_NOMINAL + x, info);
}

static casadi_real reading(int32_t counts, int32_t top, casadi_real si) {
  return (counts <= 0 || counts >= top) ? (casadi_real)NAN : si;
}

int pneugen_step_counts(int32_t measured, int32_t lvdt, int32_t pressure, pneugen_out_t *out) {
  const int32_t lvdt_top = (int32_t)((1L << PNEUGEN_LVDT_BITS) - 1);
  const int32_t p_top = (int32_t)((1L << PNEUGEN_PRESSURE_BITS) - 1);
  return pneugen_step(reading(measured, lvdt_top, pneugen_lvdt_from_counts(measured)),
                      reading(lvdt, lvdt_top, pneugen_lvdt_from_counts(lvdt)),
                      reading(pressure, p_top, pneugen_pressure_from_counts(pressure)), out);
}

/* estimator 1: input (faults, noise estimate); the sample's value and whether it is good */
static void est_input(casadi_real sample, casadi_real *yv, casadi_real *good) {
  arg[0] = GLOB;
  arg[1] = &sample;
  res[0] = GLOB_NEXT;
  res[1] = yv;
  res[2] = good;
  pneugen_est_input(arg, res, iw, w, 0);
  glob_sel ^= 1;
}

/* estimator 2-3: every chain accumulates the sample; the chain in position 0 is evaluated (and
 * maybe restarted): its weight, frequency and likelihood */
static void est_chains(casadi_real *yv, casadi_real *good, casadi_real *w0, casadi_real *f0,
                       casadi_real *L0) {
  int p, k;
  for (p = 0; p < K; ++p) {
    k = (pos0 + p) % K;
    arg[0] = CHAIN(k);
    arg[1] = yv;
    arg[2] = good;
    res[0] = CHAIN_NEXT(k);
    pneugen_est_update(arg, res, iw, w, 0);
    chain_sel[k] ^= 1;
  }
  arg[0] = CHAIN(pos0);
  arg[1] = yv;
  arg[2] = good;
  arg[3] = GLOB;
  res[0] = CHAIN_NEXT(pos0);
  res[1] = GLOB_NEXT;
  res[2] = w0;
  res[3] = f0;
  res[4] = L0;
  pneugen_est_evaluate(arg, res, iw, w, 0);
  chain_sel[pos0] ^= 1;
  glob_sel ^= 1;
}

/* estimator 4: the weighted mean of the usable chains, in position order; then rotate */
static void est_output(casadi_real *w0, casadi_real *f0, casadi_real *L0, casadi_real *f_hat,
                       casadi_real *valid, casadi_real *quality) {
  casadi_real ws[K], wfs[K], wqs[K];
#if PNEUGEN_EST_CHIRP
  casadi_real phi2;
#endif
  int p, k;
  for (p = 0; p < K; ++p) {
    k = (pos0 + p) % K;
    ws[p] = CHAIN(k)[PNEUGEN_EST_W_INDEX];
    wfs[p] = CHAIN(k)[PNEUGEN_EST_WF_INDEX];
    wqs[p] = CHAIN(k)[PNEUGEN_EST_WQ_INDEX];
  }
  arg[0] = ws;
  arg[1] = wfs;
  arg[2] = wqs;
  arg[3] = w0;
  arg[4] = f0;
  arg[5] = L0;
  arg[6] = GLOB;
  res[0] = GLOB_NEXT;
  res[1] = f_hat;
  res[2] = valid;
  res[3] = quality;
#if PNEUGEN_EST_CHIRP
  res[4] = &phi2;
#endif
  pneugen_est_output(arg, res, iw, w, 0);
  glob_sel ^= 1;
  pos0 = (pos0 + 1) % K; /* rotate: the next chain moves to position 0 */
}

/* 5. controller (held until initialised). Paper law: the pipe with the lowest |X/Y| at f_hat.
 * Transient law: observer + valve moves around that choice (control/transient.py). Returns the
 * observer's health (1 for the paper law). */
static int controller(casadi_real *f_hat, casadi_real valid, casadi_real *lvdt,
                      casadi_real *p_gauge, casadi_real *pipe) {
  casadi_real gate = initialised ? valid : (casadi_real)0;
  arg[0] = CTL;
  arg[1] = f_hat;
  arg[2] = &gate;
#if PNEUGEN_LAW_TRANSIENT
  casadi_real ready = initialised ? (casadi_real)1 : (casadi_real)0, diag[3];
  arg[3] = lvdt;
  arg[4] = p_gauge;
  arg[5] = ref;
  arg[6] = mod2;
  arg[7] = &ready;
  res[0] = CTL_NEXT;
  res[1] = pipe;
  res[2] = diag;
#else
  (void)lvdt;
  (void)p_gauge;
  arg[3] = mod2;
  res[0] = CTL_NEXT;
  res[1] = pipe;
#endif
  pneugen_controller_step(arg, res, iw, w, 0);
  ctl_sel ^= 1;
#if PNEUGEN_LAW_TRANSIENT
  return diag[0] > (casadi_real)0.5;
#else
  return 1;
#endif
}

int pneugen_step(casadi_real sample, casadi_real lvdt, casadi_real p_gauge, pneugen_out_t *out) {
  casadi_real yv, good, w0, f0, L0, f_hat, valid, quality, pipe;
  int healthy;
  static int first = 1;
  if (first && !initialised) pneugen_reset();
  first = 0;
  est_input(sample, &yv, &good);
  est_chains(&yv, &good, &w0, &f0, &L0);
  est_output(&w0, &f0, &L0, &f_hat, &valid, &quality);
  healthy = controller(&f_hat, valid, &lvdt, &p_gauge, &pipe);
  if (out) {
    out->f_hat = f_hat;
    out->quality = quality;
    out->valid = valid > (casadi_real)0.5;
    out->pipe = (int)(pipe + (casadi_real)0.5);
    if (out->pipe < 0 || out->pipe >= PNEUGEN_N_CONFIGS) out->pipe = PNEUGEN_SAFE_CONFIG;
    out->valves = pneugen_config_valves[out->pipe];
    out->healthy = healthy;
    out->initialised = initialised;
    out->sample_good = good > (casadi_real)0.5;
  }
  return 0;
}
