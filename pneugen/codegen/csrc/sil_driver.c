/* Host-only software-in-the-loop driver (not firmware): runs the pneugen C API over a recorded
 * signal, or closes the rig loop with the harness generated from the same CasADi model.
 *
 * The loop only calls generated functions and the C API: per sample the harness's sense (the
 * ADC counts, `pneugen.sim.harness`), pneugen_step_counts, the harness's advance (valves and one
 * plant step, double). */
#include "pneugen.h"

/* a generated CasADi function (the harness: pneugen.codegen.build.harness_library) */
typedef int (*pneugen_fn_t)(const double **arg, double **res, int *iw, double *w, int mem);

int pneugen_sil_run(int n, const double *y, double *f_hat, double *quality, int *valid,
                    int *pipe) {
  int k;
  pneugen_out_t o;
  for (k = 0; k < n; ++k) {
    /* a recorded signal carries no pressure: NaN (the transient law then follows the paper) */
    pneugen_step((casadi_real)y[k], (casadi_real)y[k], (casadi_real)__builtin_nan(""), &o);
    f_hat[k] = (double)o.f_hat;
    quality[k] = (double)o.quality;
    valid[k] = o.valid;
    pipe[k] = o.pipe;
  }
  return 0;
}

#if PNEUGEN_FRONT_OBSERVER
/* the board front end alone over a recording: LVDT (m), spring gauge pressure (Pa), the
 * configuration acting from each sample on -> y_hat, f_hat, valid (returns 1 on a configuration
 * out of range) */
int pneugen_sil_front(int n, const double *x, const double *p, const int *config, double *y_hat,
                      double *f_hat, int *valid) {
  int k;
  pneugen_out_t o;
  for (k = 0; k < n; ++k) {
    if (pneugen_front_step((casadi_real)x[k], (casadi_real)p[k], config[k], &o)) return 1;
    y_hat[k] = (double)o.y;
    f_hat[k] = (double)o.f_hat;
    valid[k] = o.valid;
  }
  return 0;
}
#endif

int pneugen_sil_init(double p_gauge, double z, double *mass, double *f_tr) {
  pneugen_init_t info;
  int rc = pneugen_init((casadi_real)p_gauge, (casadi_real)z, &info);
  *mass = (double)info.mass;
  *f_tr = (double)info.f_tr;
  return rc;
}

int pneugen_sil_init_counts(int p_sum, int lvdt_sum, int n, double *mass, double *f_tr) {
  pneugen_init_t info;
  int rc = pneugen_init_counts(p_sum, lvdt_sum, n, &info);
  *mass = (double)info.mass;
  *f_tr = (double)info.f_tr;
  return rc;
}

/* closed loop over n samples: harness state h (nh, in/out; h_next: nh of scratch), exo (5 per
 * sample: y_k, yd_k, y_k+1, yd_k+1, noise_k), the generated functions' work (iw, w); per sample
 * rec gets x, v, p_s, p_r, C_r at the step start, the acting mask, f_hat, valid, healthy. */
int pneugen_sil_loop(int n, pneugen_fn_t sense, pneugen_fn_t advance, int nh, double *h,
                     double *h_next, const double *exo, int *iw, double *w, double *rec) {
  int k, j;
  double q[3], mask, diag[2];
  const double *arg[3];
  double *res[2];
  pneugen_out_t o;
  for (k = 0; k < n; ++k, exo += 5, rec += 9) {
    arg[0] = h;
    arg[1] = exo;
    res[0] = q;
    sense(arg, res, iw, w, 0);
    pneugen_step_counts((int32_t)q[0], (int32_t)q[1], (int32_t)q[2], &o);
    mask = (double)o.valves;
    arg[2] = &mask;
    res[0] = h_next;
    res[1] = diag;
    advance(arg, res, iw, w, 0);
    for (j = 0; j < 4; ++j) rec[j] = h[j];
    rec[4] = diag[0];
    rec[5] = diag[1];
    rec[6] = (double)o.f_hat;
    rec[7] = (double)o.valid;
    rec[8] = (double)o.healthy;
    for (j = 0; j < nh; ++j) h[j] = h_next[j];
  }
  return 0;
}
