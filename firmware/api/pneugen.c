/* pneugen C API (see pneugen.h). Hand-written; composes the generated functions. */
#include "pneugen.h"

#include <math.h>

#include "pneugen_controller.h"
#include "pneugen_estimator.h"
#include "pneugen_init.h"

#define K PNEUGEN_EST_CHAINS
#define NC PNEUGEN_EST_CHAIN_SIZE
#define NG PNEUGEN_EST_GLOB_SIZE

#define MAX2(a, b) ((a) > (b) ? (a) : (b))
#define MAX4(a, b, c, d) MAX2(MAX2(a, b), MAX2(c, d))
/* the largest work sizes of the functions the API calls: the estimator's input and output
 * pieces, or the front end's that contain them */
#if PNEUGEN_FRONT_OBSERVER && PNEUGEN_LVDT_CHECK
#define PIECES_SZ(what) MAX2(MAX4(pneugen_front_input_SZ_##what, pneugen_front_output_SZ_##what, \
                                  pneugen_front_commit_SZ_##what, pneugen_front_check_SZ_##what), \
                             MAX2(pneugen_est_input_SZ_##what, pneugen_est_output_SZ_##what))
#elif PNEUGEN_FRONT_OBSERVER
#define PIECES_SZ(what) MAX4(pneugen_front_input_SZ_##what, pneugen_front_output_SZ_##what, \
                             pneugen_front_commit_SZ_##what, 0)
#else
#define PIECES_SZ(what) MAX2(pneugen_est_input_SZ_##what, pneugen_est_output_SZ_##what)
#endif
#define SZ(what) MAX2(MAX4(pneugen_est_update_SZ_##what, pneugen_est_evaluate_SZ_##what, \
                           pneugen_controller_step_SZ_##what, pneugen_init_reading_SZ_##what), \
                      PIECES_SZ(what))

/* state. The generated functions never write over their inputs, so every state vector has two
 * buffers and a selector: a piece reads the current one and writes the other, then the selector
 * flips (no copies: they were a fifth of the step on a Cortex-M4). */
/* a windowed estimator's state: its chains (in storage order) and globals */
typedef struct {
  casadi_real chain[2][K][NC];
  unsigned char chain_sel[K];
  casadi_real glob[2][NG];
  unsigned char glob_sel;
  unsigned pos0; /* storage index of the chain in position 0 */
} est_state_t;
static est_state_t ey; /* the estimator: on y_hat (board front end) or the measured channel */
#if PNEUGEN_LVDT_CHECK
/* the LVDT cross-check (control/lvdt_check.py): the same estimator on the LVDT itself, and the
 * check's own state */
static est_state_t ex;
static casadi_real check_buf[2][PNEUGEN_FRONT_CHECK_SIZE];
static unsigned char check_sel;
#define CHECK check_buf[check_sel]
#define CHECK_NEXT check_buf[check_sel ^ 1]
#endif
static casadi_real ctl_buf[2][PNEUGEN_CTL_STATE_SIZE];
static unsigned char ctl_sel;
#if PNEUGEN_FRONT_OBSERVER
/* the board front end (control/board.py): the base-motion observer's state, the estimator's
 * re-arming at valve moves (EXTRA), the tracking of the acting configuration (the last command,
 * the one before it, samples since the command); the observer's update passes from
 * front_input to front_commit (and to a law that shares it) */
static casadi_real obs_buf[2][PNEUGEN_FRONT_OBS_SIZE];
static unsigned char obs_sel;
static casadi_real extra_buf[2][PNEUGEN_FRONT_EXTRA_SIZE];
static unsigned char extra_sel;
static casadi_real track_buf[2][PNEUGEN_FRONT_TRACK_SIZE];
static unsigned char track_sel;
static casadi_real update[PNEUGEN_FRONT_UPDATE_SIZE];
#define OBS obs_buf[obs_sel]
#define OBS_NEXT obs_buf[obs_sel ^ 1]
#define EXTRA extra_buf[extra_sel]
#define EXTRA_NEXT extra_buf[extra_sel ^ 1]
#define TRACK track_buf[track_sel]
#define TRACK_NEXT track_buf[track_sel ^ 1]
#endif
static casadi_real mod2[PNEUGEN_MOD2_SIZE];
static casadi_real ref[2]; /* (LVDT displacement, gauge pressure) of the start-up reading */
static int initialised;
/* the last step's inputs of the law and of front_commit: pneugen_valves_applied makes the
 * sample's state update again from them (the state before it is still in the other buffer) */
static struct {
  casadi_real f_hat, gate, lvdt, p_gauge, ready, pipe, f_lvdt, lvdt_ok;
  uint32_t valves; /* the command's valve mask */
  uint32_t used;   /* the valve mask the state update was made with */
  int pending;     /* a step ran since the last reset, start-up reading or front step */
} last;
static uint32_t expected;  /* pneugen_valves_expected: the mask the next step's update assumes */
static int expected_set;

#define CHAIN(e, k) (e)->chain[(e)->chain_sel[k]][k]
#define CHAIN_NEXT(e, k) (e)->chain[(e)->chain_sel[k] ^ 1][k]
#define GLOB(e) (e)->glob[(e)->glob_sel]
#define GLOB_NEXT(e) (e)->glob[(e)->glob_sel ^ 1]
#define CTL ctl_buf[ctl_sel]
#define CTL_NEXT ctl_buf[ctl_sel ^ 1]

/* work buffers */
static const casadi_real *arg[SZ(ARG)];
static casadi_real *res[SZ(RES)];
static casadi_int iw[SZ(IW) + 1];
static casadi_real w[SZ(W) + 1];
static int stepped; /* a step ran since power-on */

static void copy(casadi_real *restrict dst, const casadi_real *restrict src, int n) {
  int i;
  for (i = 0; i < n; ++i) dst[i] = src[i];
}

static void est_reset(est_state_t *e) {
  int k;
  for (k = 0; k < K; ++k) e->chain_sel[k] = 0;
  copy(&e->chain[0][0][0], &pneugen_est_chain_init[0][0], K * NC);
  e->glob_sel = 0;
  copy(e->glob[0], pneugen_est_glob_init, NG);
  e->pos0 = 0;
}

void pneugen_reset(void) {
  est_reset(&ey);
#if PNEUGEN_LVDT_CHECK
  est_reset(&ex);
  check_sel = 0;
  copy(CHECK, pneugen_front_check_init, PNEUGEN_FRONT_CHECK_SIZE);
#endif
  ctl_sel = 0;
  copy(CTL, pneugen_ctl_state_init, PNEUGEN_CTL_STATE_SIZE);
  copy(mod2, pneugen_mod2_nominal, PNEUGEN_MOD2_SIZE);
#if PNEUGEN_FRONT_OBSERVER
  obs_sel = extra_sel = track_sel = 0;
  copy(OBS, pneugen_front_obs_init, PNEUGEN_FRONT_OBS_SIZE);
  copy(EXTRA, pneugen_front_extra_init, PNEUGEN_FRONT_EXTRA_SIZE);
  copy(TRACK, pneugen_front_track_init, PNEUGEN_FRONT_TRACK_SIZE);
#endif
  ref[0] = (casadi_real)0;
  ref[1] = PNEUGEN_P_GAUGE_NOMINAL;
  initialised = 0;
  last.pending = 0;
  expected_set = 0;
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
  last.pending = 0; /* the law's coefficients and reference may change here */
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

#if !PNEUGEN_FRONT_OBSERVER || PNEUGEN_LVDT_CHECK
/* estimator 1: input (faults, noise estimate); the sample's value and whether it is good */
static inline void est_input(est_state_t *e, casadi_real sample, casadi_real *yv, casadi_real *good) {
  arg[0] = GLOB(e);
  arg[1] = &sample;
  res[0] = GLOB_NEXT(e);
  res[1] = yv;
  res[2] = good;
  pneugen_est_input(arg, res, iw, w, 0);
  e->glob_sel ^= 1;
}
#endif

/* estimator 2-3: every chain accumulates the sample; the chain in position 0 is evaluated (and
 * maybe restarted): its weight, frequency and likelihood */
static inline void est_chains(est_state_t *e, casadi_real *yv, casadi_real *good, casadi_real *w0,
                       casadi_real *f0, casadi_real *L0) {
  int k;
  /* the chains' updates are independent: in storage order (no position arithmetic); the
   * generated functions never write arg or res */
  arg[1] = yv;
  arg[2] = good;
  for (k = 0; k < K; ++k) {
    arg[0] = CHAIN(e, k);
    res[0] = CHAIN_NEXT(e, k);
    pneugen_est_update(arg, res, iw, w, 0);
    e->chain_sel[k] ^= 1;
  }
  arg[0] = CHAIN(e, e->pos0);
  arg[3] = GLOB(e);
  res[0] = CHAIN_NEXT(e, e->pos0);
  res[1] = GLOB_NEXT(e);
  res[2] = w0;
  res[3] = f0;
  res[4] = L0;
  pneugen_est_evaluate(arg, res, iw, w, 0);
  e->chain_sel[e->pos0] ^= 1;
  e->glob_sel ^= 1;
}

/* estimator 4: the weighted mean of the usable chains, in position order; then rotate. With the
 * board front end (board: the estimator on y_hat), its output piece: the windowed one, then the
 * estimate held across a move */
static inline void est_output(est_state_t *e, int board, casadi_real *w0, casadi_real *f0,
                       casadi_real *L0, casadi_real *f_hat, casadi_real *valid,
                       casadi_real *quality) {
  casadi_real ws[K], wfs[K], wqs[K];
#if PNEUGEN_EST_CHIRP
  casadi_real phi2;
#endif
  unsigned p, k;
  int r = 0;
  for (p = 0; p < K; ++p) {
    k = (e->pos0 + p) % K;
    ws[p] = CHAIN(e, k)[PNEUGEN_EST_W_INDEX];
    wfs[p] = CHAIN(e, k)[PNEUGEN_EST_WF_INDEX];
    wqs[p] = CHAIN(e, k)[PNEUGEN_EST_WQ_INDEX];
  }
  arg[0] = ws;
  arg[1] = wfs;
  arg[2] = wqs;
  arg[3] = w0;
  arg[4] = f0;
  arg[5] = L0;
  arg[6] = GLOB(e);
  res[r++] = GLOB_NEXT(e);
#if PNEUGEN_FRONT_OBSERVER
  if (board) {
    arg[7] = EXTRA;
    res[r++] = EXTRA_NEXT;
  }
#endif
  res[r++] = f_hat;
  res[r++] = valid;
  res[r++] = quality;
#if PNEUGEN_EST_CHIRP
  res[r++] = &phi2;
#endif
#if PNEUGEN_FRONT_OBSERVER
  if (board) {
    pneugen_front_output(arg, res, iw, w, 0);
    extra_sel ^= 1;
  }
#endif
#if !PNEUGEN_FRONT_OBSERVER || PNEUGEN_LVDT_CHECK
  if (!board) pneugen_est_output(arg, res, iw, w, 0);
#endif
  e->glob_sel ^= 1;
  e->pos0 = (e->pos0 + 1) % K; /* rotate: the next chain moves to position 0 */
}

#if PNEUGEN_FRONT_OBSERVER
/* front 1: the observer's measurement update on the LVDT and the pressure (against the start-up
 * reading), the move detection and noise floor of the estimator, its input piece on y_hat */
static void front_input(casadi_real *lvdt, casadi_real *p_gauge, casadi_real *yv,
                        casadi_real *good, casadi_real *settling, casadi_real *y_hat) {
  arg[0] = OBS;
  arg[1] = lvdt;
  arg[2] = p_gauge;
  arg[3] = ref;
  arg[4] = GLOB(&ey);
  arg[5] = EXTRA;
  res[0] = update;
  res[1] = GLOB_NEXT(&ey);
  res[2] = EXTRA_NEXT;
  res[3] = yv;
  res[4] = good;
  res[5] = settling;
  res[6] = y_hat;
  pneugen_front_input(arg, res, iw, w, 0);
  ey.glob_sel ^= 1;
  extra_sel ^= 1;
}

/* front 2: while settling after a move every chain stops (MoveAwareEstimator.settle_chains) */
static void front_settle(casadi_real settling) {
  int k;
  if (settling > (casadi_real)0.5)
    for (k = 0; k < K; ++k) CHAIN(&ey, k)[PNEUGEN_EST_ACTIVE_INDEX] = (casadi_real)0;
}

/* front 3: the configuration at the valves (the command, or the valve mask `applied` when it is
 * a configuration; acting `delay` samples later) and the observer's prediction under the one
 * acting over the next sample: from the tracking `track` into `track_next` and `obs_next` */
static void front_commit(const casadi_real *track, casadi_real *track_next, casadi_real *obs_next,
                         casadi_real config, casadi_real delay, casadi_real applied) {
  arg[0] = update;
  arg[1] = track;
  arg[2] = &config;
  arg[3] = &delay;
  arg[4] = &applied;
  res[0] = obs_next;
  res[1] = track_next;
  pneugen_front_commit(arg, res, iw, w, 0);
}
#endif

#if PNEUGEN_LVDT_CHECK
/* front 4: the LVDT cross-check (control/lvdt_check.py, BoardFront._check): the estimator on the
 * LVDT itself, then the check's step on its output, against the tracking at the sample's start,
 * and y_hat (its start-up hold's gate); its (f_lvdt, lvdt_ok) go to the law */
static void lvdt_check(casadi_real lvdt, casadi_real y_hat) {
  casadi_real yv, good, w0, f0, L0, f, v, q, noise;
  est_input(&ex, lvdt, &yv, &good);
  est_chains(&ex, &yv, &good, &w0, &f0, &L0);
  est_output(&ex, 0, &w0, &f0, &L0, &f, &v, &q);
  noise = GLOB(&ex)[PNEUGEN_EST_NOISE_INDEX];
  arg[0] = CHECK;
  arg[1] = &f;
  arg[2] = &v;
  arg[3] = &noise;
  arg[4] = &yv;
  arg[5] = &good;
  arg[6] = TRACK;
  arg[7] = &y_hat;
  res[0] = CHECK_NEXT;
  res[1] = &last.f_lvdt;
  res[2] = &last.lvdt_ok;
  pneugen_front_check(arg, res, iw, w, 0);
  check_sel ^= 1;
}
#endif

/* the estimate of one sample, in the order of the Python step (estimators/windowed.py, and
 * control/board.py with the front end); y: the estimator's input (y_hat, or the sample) */
static void estimate(casadi_real sample, casadi_real *lvdt, casadi_real *p_gauge, casadi_real *y,
                     casadi_real *good, casadi_real *f_hat, casadi_real *valid,
                     casadi_real *quality) {
  casadi_real yv, w0, f0, L0;
#if PNEUGEN_FRONT_OBSERVER
  casadi_real settling;
  (void)sample;
  front_input(lvdt, p_gauge, &yv, good, &settling, y);
#else
  (void)lvdt;
  (void)p_gauge;
  est_input(&ey, sample, &yv, good);
  *y = sample;
#endif
  est_chains(&ey, &yv, good, &w0, &f0, &L0);
  est_output(&ey, PNEUGEN_FRONT_OBSERVER, &w0, &f0, &L0, f_hat, valid, quality);
#if PNEUGEN_FRONT_OBSERVER
  front_settle(settling);
#endif
#if PNEUGEN_LVDT_CHECK
  lvdt_check(*lvdt, *y);
#endif
}

/* the law's step on the inputs kept in `last`, from `state` into `state_next`; applied: the
 * valve mask driven at the sample (-1: the command; the transient law's command state follows
 * it, the paper law has no such input) */
static void law(const casadi_real *state, casadi_real *state_next, casadi_real applied,
                casadi_real *pipe, casadi_real *diag) {
  arg[0] = state;
  arg[1] = &last.f_hat;
  arg[2] = &last.gate;
#if PNEUGEN_LAW_TRANSIENT
  arg[3] = &last.lvdt;
  arg[4] = &last.p_gauge;
  arg[5] = ref;
  arg[6] = mod2;
  arg[7] = &last.ready;
#if PNEUGEN_FRONT_OBSERVER && PNEUGEN_LAW_SHARED
  arg[8] = update; /* the front end's observer update: the law's observer */
  arg[9] = &applied;
#define LAW_NEXT_ARG 10
#else
  arg[8] = &applied;
#define LAW_NEXT_ARG 9
#endif
#if PNEUGEN_LVDT_CHECK
  arg[LAW_NEXT_ARG] = &last.f_lvdt; /* the LVDT cross-check: it may hold the target back */
  arg[LAW_NEXT_ARG + 1] = &last.lvdt_ok;
#endif
  res[0] = state_next;
  res[1] = pipe;
  res[2] = diag;
#else
  (void)applied;
  arg[3] = mod2;
  res[0] = state_next;
  res[1] = pipe;
  diag[0] = (casadi_real)1;
#endif
  pneugen_controller_step(arg, res, iw, w, 0);
}

/* 5. controller (held until initialised). Paper law: the pipe with the lowest |X/Y| at f_hat.
 * Transient law: observer + valve moves around that choice (control/transient.py). Returns the
 * observer's health (1 for the paper law). */
static int controller(casadi_real f_hat, casadi_real valid, casadi_real lvdt,
                      casadi_real p_gauge, casadi_real applied, casadi_real *pipe) {
  casadi_real diag[3];
  last.f_hat = f_hat;
  last.gate = initialised ? valid : (casadi_real)0;
  last.lvdt = lvdt;
  last.p_gauge = p_gauge;
  last.ready = initialised ? (casadi_real)1 : (casadi_real)0;
  law(CTL, CTL_NEXT, applied, pipe, diag);
  ctl_sel ^= 1;
  return diag[0] > (casadi_real)0.5;
}

/* the configuration index the law answered, as the C API reports it (out of range: safe) */
static int config_of(casadi_real pipe) {
  int k = (int)(pipe + (casadi_real)0.5);
  return (k < 0 || k >= PNEUGEN_N_CONFIGS) ? PNEUGEN_SAFE_CONFIG : k;
}

static void fill(pneugen_out_t *out, casadi_real f_hat, casadi_real quality, casadi_real valid,
                 casadi_real pipe, int healthy, casadi_real good, casadi_real y) {
  if (!out) return;
  out->f_hat = f_hat;
  out->quality = quality;
  out->valid = valid > (casadi_real)0.5;
  out->pipe = config_of(pipe);
  out->valves = pneugen_config_valves[out->pipe];
  out->healthy = healthy;
  out->initialised = initialised;
  out->sample_good = good > (casadi_real)0.5;
  out->y = y;
}

int pneugen_step(casadi_real sample, casadi_real lvdt, casadi_real p_gauge, pneugen_out_t *out) {
  casadi_real good, f_hat, valid, quality, pipe, y, applied;
  int healthy;
  if (!stepped && !initialised) pneugen_reset();
  stepped = 1;
  /* the valve mask the update assumes: the one announced (a configuration), else the command */
  applied = expected_set ? (casadi_real)expected : (casadi_real)-1;
  estimate(sample, &lvdt, &p_gauge, &y, &good, &f_hat, &valid, &quality);
  healthy = controller(f_hat, valid, lvdt, p_gauge, applied, &pipe);
#if PNEUGEN_FRONT_OBSERVER
  front_commit(TRACK, TRACK_NEXT, OBS_NEXT, pipe, (casadi_real)PNEUGEN_FRONT_DELAY, applied);
  obs_sel ^= 1;
  track_sel ^= 1;
#endif
  last.pipe = pipe;
  last.valves = pneugen_config_valves[config_of(pipe)];
  last.used = expected_set ? expected : last.valves;
  last.pending = 1;
  expected_set = 0;
  fill(out, f_hat, quality, valid, pipe, healthy, good, y);
  return 0;
}

static int is_config(uint32_t valves) {
  int k;
  for (k = 0; k < PNEUGEN_N_CONFIGS; ++k)
    if (pneugen_config_valves[k] == valves) return 1;
  return 0;
}

/* the sample's update again with the valve mask `a` (-1: the command), from the state before it
 * (the other buffer) and the same inputs; the command it answers is the same. The paper law's
 * state is its own choice (no input for the valves): only the front end's tracking follows. */
static void reapply(casadi_real a) {
#if PNEUGEN_LAW_TRANSIENT
  casadi_real pipe, diag[3];
  law(ctl_buf[ctl_sel ^ 1], CTL, a, &pipe, diag);
#endif
#if PNEUGEN_FRONT_OBSERVER
  front_commit(track_buf[track_sel ^ 1], TRACK, OBS, last.pipe, (casadi_real)PNEUGEN_FRONT_DELAY,
               a);
#endif
  (void)a;
}

int pneugen_valves_applied(uint32_t valves) {
  int known = is_config(valves);
  uint32_t at;
  if (!last.pending) return known ? 2 : 1;
  at = known ? valves : last.valves; /* no configuration: the controller follows its command */
  if (at != last.used) {
    reapply((casadi_real)at); /* the command's own mask updates as -1 does */
    last.used = at;
  }
  return known ? 0 : 1;
}

int pneugen_valves_expected(uint32_t valves) {
  if (!is_config(valves)) return 1;
  expected = valves;
  expected_set = 1;
  return 0;
}

#if PNEUGEN_FRONT_OBSERVER
int pneugen_front_step(casadi_real lvdt, casadi_real p_gauge, int config, pneugen_out_t *out) {
  casadi_real good, f_hat, valid, quality, y, c;
  if (config < 0 || config >= PNEUGEN_N_CONFIGS) return 1;
  if (!stepped && !initialised) pneugen_reset();
  stepped = 1;
  c = (casadi_real)config;
  estimate((casadi_real)0, &lvdt, &p_gauge, &y, &good, &f_hat, &valid, &quality);
  front_commit(TRACK, TRACK_NEXT, OBS_NEXT, c, (casadi_real)0, (casadi_real)-1); /* acting now */
  obs_sel ^= 1;
  track_sel ^= 1;
  last.pending = 0; /* no law ran: nothing for pneugen_valves_applied */
  expected_set = 0;
  fill(out, f_hat, quality, valid, c, 1, good, y);
  return 0;
}
#endif
