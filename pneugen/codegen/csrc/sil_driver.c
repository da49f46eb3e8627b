/* Host-only software-in-the-loop driver (not firmware): runs the pneugen C API over a recorded
 * signal, or closes the rig loop with the plant generated from the same CasADi model.
 *
 * The loop mirrors pneugen.sim.loop.closed_loop_step sample by sample: measured channel (ADC),
 * pneugen_step, valves ramping toward the commanded pipe, one plant step. */
#include "pneugen.h"

/* the plant step generated in double precision (pneugen.codegen.build, host only) */
int pneugen_plant_step(const double **arg, double **res, int *iw, double *w, int mem);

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

/* the LVDT's ADC as the firmware sees it: counts (the same formula as
 * pneugen.model.sensors.lvdt_counts), then the firmware's conversion to metres */
static casadi_real adc(double v, double range, int bits) {
  double lsb, q, top;
  if (bits <= 0) return (casadi_real)v;
  lsb = 2.0 * range / (double)(1L << bits);
  q = __builtin_floor((v + range) / lsb + 0.5);
  top = (double)((1L << bits) - 1);
  q = q < 0.0 ? 0.0 : (q > top ? top : q);
  return pneugen_lvdt_from_counts((int32_t)q);
}

static casadi_real pressure_adc(double p, double range, int bits) {
  double lsb, q, top;
  if (bits <= 0) return (casadi_real)p;
  lsb = range / (double)(1L << bits);
  q = __builtin_floor(p / lsb + 0.5);
  top = (double)((1L << bits) - 1);
  q = q < 0.0 ? 0.0 : (q > top ? top : q);
  return pneugen_pressure_from_counts((int32_t)q);
}

/* closed loop: xi (4, in/out), excitation y, yd (n+1 samples: the last step needs y[n]),
 * measurement noise (n), per pipe C_r, the valve delay (samples; the delay line `line` holds
 * the commands in flight, in/out), per configuration the valve mask; outputs per sample x,
 * f_hat, valid, the configuration acting, C_r, the observer's health (transient law). */
int pneugen_sil_loop(int n, double *xi, const double *y, const double *yd, const double *noise,
                     int measure_response, double lvdt_range, int lvdt_bits, double p_atm,
                     double p_range, int p_bits, int n_pipes, const double *C, double valve_rate,
                     double *opening, int delay, int *line, double *x_out, double *f_out,
                     int *valid_out, int *pipe_out, double *C_out, int *healthy_out) {
  int k, j, acting;
  double xn[4], Cs, Ce, op_next[32];
  const double *arg[7];
  double *res[1];
  int iw[1];
  double w[1];
  pneugen_out_t o;
  if (n_pipes > 32) return -1;
  for (k = 0; k < n; ++k) {
    casadi_real lv = adc(xi[0] + (measure_response ? noise[k] : 0.0), lvdt_range, lvdt_bits);
    casadi_real m = measure_response ? lv : adc(y[k] + noise[k], lvdt_range, lvdt_bits);
    casadi_real pg = pressure_adc(xi[2] - p_atm, p_range, p_bits);
    pneugen_step(m, lv, pg, &o);
    if (delay > 0) {
      acting = line[0];
      for (j = 0; j + 1 < delay; ++j) line[j] = line[j + 1];
      line[delay - 1] = o.pipe;
    } else {
      acting = o.pipe;
    }
    Cs = 0.0;
    for (j = 0; j < n_pipes; ++j) Cs += opening[j] * C[j];
    Ce = 0.0;
    for (j = 0; j < n_pipes; ++j) {
      double target = (pneugen_config_valves[acting] >> j) & 1u ? 1.0 : 0.0;
      double d = target - opening[j];
      d = d < -valve_rate ? -valve_rate : (d > valve_rate ? valve_rate : d);
      op_next[j] = opening[j] + d;
      Ce += op_next[j] * C[j];
    }
    x_out[k] = xi[0];
    f_out[k] = (double)o.f_hat;
    valid_out[k] = o.valid;
    pipe_out[k] = acting;
    healthy_out[k] = o.healthy;
    C_out[k] = Cs;
    arg[0] = xi;
    arg[1] = &y[k];
    arg[2] = &yd[k];
    arg[3] = &y[k + 1];
    arg[4] = &yd[k + 1];
    arg[5] = &Cs;
    arg[6] = &Ce;
    res[0] = xn;
    pneugen_plant_step(arg, res, iw, w, 0);
    for (j = 0; j < 4; ++j) xi[j] = xn[j];
    for (j = 0; j < n_pipes; ++j) opening[j] = op_next[j];
  }
  return 0;
}
