/* pneugen C API: the rig controller's front end, estimator, controller and start-up routine.
 *
 * Hand-written (not generated). It owns the static state and work buffers of the generated
 * functions (generated/pneugen_*.c) and composes the estimator's pieces exactly as
 * pneugen.estimators.windowed.WindowedEstimator.step does: input, the update of every chain,
 * the evaluation of the chain in position 0, the output, then the rotation of the chains.
 *
 * With PNEUGEN_FRONT_OBSERVER (pneugen_model.h: the model file's [estimator] source =
 * "observer", the board's configuration) the estimator reads the base motion y_hat that the
 * base-motion observer reconstructs from the LVDT, the spring pressure and the configuration
 * the controller commanded, re-armed at every valve move, exactly as
 * pneugen.control.board.BoardFront does (pneugen.sim.loop.PythonCounts): front_input (the
 * observer's update, the move detection, the estimator's input on y_hat), the chains, the
 * front's output (the estimate held across a move), the chains' re-arming, the controller,
 * front_commit (the configuration acting after the valve delay, the observer's prediction);
 * pneugen_valves_applied tells it (and the transient law) when the valves were driven with
 * something else than the command.
 * Without it (source = "direct") the estimator reads the measured channel.
 *
 * No malloc, no stdio, no recursion; every buffer is static and sized from the generated
 * headers. Single-threaded: call pneugen_step from one context (the sample interrupt). */
#ifndef PNEUGEN_H
#define PNEUGEN_H

#include <stdint.h>

#include "pneugen_model.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  casadi_real f_hat;    /* estimated excitation frequency, Hz (held while invalid) */
  casadi_real quality;  /* 0..1: consistency of the usable windows with the signal model */
  int valid;            /* 1: the estimate is trusted */
  int pipe;             /* the configuration: paper law, the pipe to open (model file's order);
                           transient law, the pipes then PNEUGEN_N_PIPES = all shut */
  unsigned valves;      /* bit k set: the valve of pipe k is open */
  int healthy;          /* transient law: 1 = the observer is trusted (0: the paper law acts) */
  int initialised;      /* 1: the coefficients come from a plausible static reading */
  int sample_good;      /* 0: the estimator's input was NaN/inf/absurd or stuck */
  casadi_real y;        /* the estimator's input: the observer's y_hat (m), or the sample */
} pneugen_out_t;

typedef struct {
  casadi_real mass;     /* sprung mass from the static reading, kg */
  casadi_real omega_tr; /* transition frequency, rad/s (Eq. 9) */
  casadi_real f_tr;     /* Hz */
  casadi_real T_tr;     /* |X/Y| at omega_tr (Eq. 10) */
  int valid;            /* 1: the reading was plausible and is in use */
} pneugen_init_t;

/* Start-up: one static reading, gauge pressure (Pa) and air-spring height (m). Returns 0 and
 * uses the reading's mass for the controller when it is plausible; otherwise returns 1 and keeps
 * the safe pipe until a plausible reading arrives (the estimator runs either way). */
int pneugen_init(casadi_real p_gauge, casadi_real z, pneugen_init_t *info);

/* Start-up from ADC counts: sums of n static readings of the pressure sensor and the LVDT
 * (n * 2^bits < 2^24, so the sums convert to float exactly); the height is
 * PNEUGEN_HEIGHT_NOMINAL + the LVDT's displacement. Same return as pneugen_init. */
int pneugen_init_counts(int32_t pressure_sum, int32_t lvdt_sum, int32_t n, pneugen_init_t *info);

/* ADC counts -> SI ([sensors] of the model file). */
casadi_real pneugen_lvdt_from_counts(int32_t counts);     /* m, displacement */
casadi_real pneugen_pressure_from_counts(int32_t counts); /* Pa, gauge */

/* One sample from ADC counts: the estimator's channel, the LVDT and the pressure sensor; a count
 * on a rail (0 or 2^bits - 1) is no reading (NaN below). The one counts -> SI conversion. */
int pneugen_step_counts(int32_t measured, int32_t lvdt, int32_t pressure, pneugen_out_t *out);

/* One sample: `sample` is the estimator's measured channel (m; unused with the front end, whose
 * estimator reads the observer's y_hat), `lvdt` the LVDT's displacement (m) and `p_gauge` the
 * spring's gauge pressure (Pa), read by the front end's observer and the transient law's (the
 * paper law ignores them). NaN marks a failed reading. The configuration the controller
 * commands is the front end's valve state (it acts PNEUGEN_FRONT_DELAY samples later).
 * Always returns 0; never writes NaN. */
int pneugen_step(casadi_real sample, casadi_real lvdt, casadi_real p_gauge, pneugen_out_t *out);

/* What the valves were driven with at the sample pneugen_step just computed, when it may not be
 * the controller's command (out->valves): the firmware's safe valves during a fault and its
 * recovery. Call it after every step, before the next; with the mask the step's update was made
 * with (out->valves, or the one pneugen_valves_expected announced) it costs nothing, and not
 * calling it leaves that update. Where `valves` is another configuration, the sample's state
 * update is made again with it, from the state before it and the step's inputs
 * (control/transient.py TransientLaw.step and control/board.py BoardFront.commit, their input
 * `applied`): the front end's tracking of the acting configuration (so its observer, and the
 * estimator's re-arming at a move) and the transient law's command state follow the valves,
 * with the valve delay (its observer propagates under them; a move it did not command costs no
 * token, and its gap runs from it); the paper law's state is its choice of pipe alone and
 * stays. When control returns, the law moves from the configuration at the valves as from any
 * other (a valid estimate, the gap, a token). The step's outputs do not change. The update
 * again costs one more law step and front_commit; pneugen_valves_expected, where the mask is
 * known before the step, avoids it.
 * Returns 0; 1 for a mask that is no configuration (e.g. all shut without [valves]
 * allow_closed, two pipes open): nothing is known of its dynamics, so the controller keeps
 * following its own command, as without this call (the transient law's innovation test sees
 * the mismatch if it lasts); 2 with no step to apply it to (after reset, the start-up reading,
 * or pneugen_front_step). */
int pneugen_valves_applied(uint32_t valves);

/* The valves will be driven with `valves` at the next step whatever it commands (the firmware's
 * recovery after a fault): that step's state update is made with it at once, as
 * pneugen_valves_applied(valves) after it would (which then costs nothing; a different mask
 * there still wins). Returns 0; 1 for a mask that is no configuration (then ignored). */
int pneugen_valves_expected(uint32_t valves);

#if PNEUGEN_FRONT_OBSERVER
/* The front end alone, on a recording: the LVDT (m), the spring gauge pressure (Pa) and the
 * configuration acting from this sample on (as pneugen.control.board.BoardFront.replay; the
 * front starts in PNEUGEN_SAFE_CONFIG). Fills f_hat, quality, valid, y, sample_good and pipe =
 * config; the controller does not run. Returns 1 (and does nothing) for a configuration out of
 * range, else 0. */
int pneugen_front_step(casadi_real lvdt, casadi_real p_gauge, int config, pneugen_out_t *out);
#endif

/* Back to the power-on state (not initialised, safe pipe). */
void pneugen_reset(void);

/* What the firmware was generated from: the model file's sha256 (hex). */
const char *pneugen_model_sha256(void);

#ifdef __cplusplus
}
#endif

#endif /* PNEUGEN_H */
