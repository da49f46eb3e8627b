/* pneugen rig firmware: start-up, the fixed-rate loop's iteration, fault handling.
 *
 * Start-up (Sec. 3): PNEUGEN_FW_STARTUP_SAMPLES static readings of pressure and height are
 * summed, then pneugen_init_counts turns them into the sprung mass and omega_tr (Eq. 9, the
 * generated routine). An implausible reading (or a pressure sensor at a rail) is a refusal to
 * run: the valves stay in the safe configuration and the fault code stays set until reset.
 *
 * Each iteration: the LVDT and pressure samples -> pneugen_step_counts (front end, estimator,
 * controller) -> valves -> pneugen_valves_applied (the mask driven; announced before the step
 * with pneugen_valves_expected where it is known then: recovering, an LVDT at a rail). Faults
 * (LVDT at a rail, LVDT stuck, a non-finite output, a missed deadline) put the valves in the
 * safe configuration and count one fault per onset; the controller drives the valves again
 * after PNEUGEN_FW_RECOVER_SAMPLES clean samples. While the valves are overridden the
 * controller is told so every iteration: the front end's observer and the estimator's re-arming
 * follow the safe configuration (with the valve delay), and the transient law's command state
 * is the safe configuration, so that when control returns it moves from there as from any
 * configuration it commanded (a valid estimate, its gap and token bucket), instead of the valves
 * jumping back to a command its observers assumed had acted all along (docs/firmware.md,
 * "Faults and the valves"). The watchdog is kicked once per iteration that completed. */
#include "app.h"

#include <math.h>

#include "hal.h"
#include "pneugen.h"

#define SAFE_VALVES (1u << PNEUGEN_SAFE_PIPE)
#define LVDT_MAX ((int32_t)((1L << PNEUGEN_LVDT_BITS) - 1))
#define PRESSURE_MAX ((int32_t)((1L << PNEUGEN_PRESSURE_BITS) - 1))

#if PNEUGEN_LVDT_BITS < 1 || PNEUGEN_LVDT_BITS > 16
#error "the firmware reads the LVDT through a 12-bit ADC oversampled to at most 16 bits"
#endif
#if PNEUGEN_PRESSURE_BITS < 1 || PNEUGEN_PRESSURE_BITS > 12
#error "the firmware reads the pressure through a 12-bit ADC"
#endif

static struct {
  uint8_t state;
  uint32_t seq;
  int32_t startup_n;
  int32_t p_sum, z_sum;
  uint32_t faults, fault_count;
  int32_t recover;   /* clean samples still to wait before the controller drives the valves */
  int32_t stuck;     /* consecutive samples the estimator flagged stuck */
  int32_t lvdt_last, lvdt_same; /* the front end's LVDT: the last count, identical repeats */
  uint32_t boot_faults;
} s;

void app_init(void) {
  s.state = APP_STARTUP;
  s.seq = 0;
  s.startup_n = 0;
  s.p_sum = 0;
  s.z_sum = 0;
  s.faults = 0;
  s.fault_count = 0;
  s.recover = 0;
  s.stuck = 0;
  s.lvdt_last = -1;
  s.lvdt_same = 0;
  s.boot_faults = 0;
  pneugen_reset();
  hal_set_valves(SAFE_VALVES);
  if (hal_reset_was_watchdog()) {
    s.boot_faults = APP_FAULT_WATCHDOG_RESET;
    s.fault_count = 1;
  }
  hal_watchdog_start();
}

static void startup(hal_report_t *r) {
  int32_t p = hal_read_pressure(), z = hal_read_lvdt();
  if (p <= 0 || p >= PRESSURE_MAX) s.faults |= APP_FAULT_PRESSURE_RANGE;
  if (z <= 0 || z >= LVDT_MAX) s.faults |= APP_FAULT_SENSOR_RANGE;
  s.p_sum += p;
  s.z_sum += z;
  if (++s.startup_n < PNEUGEN_FW_STARTUP_SAMPLES) return;
  if (s.faults == 0) {
    pneugen_init_t info;
    if (pneugen_init_counts(s.p_sum, s.z_sum, s.startup_n, &info) == 0) {
      s.state = APP_RUN;
      return;
    }
  }
  s.faults |= APP_FAULT_INIT_IMPLAUSIBLE;
  s.fault_count++;
  s.state = APP_REFUSED;
  r->faults = s.faults;
}

static void run(hal_report_t *r, uint32_t start) {
  pneugen_out_t o;
  uint32_t faults = 0, valves;
  int32_t z = hal_read_lvdt(), pc = hal_read_pressure(), mc = hal_read_measured();
  /* a count on a rail is no reading (NaN in pneugen_step_counts): a measured channel there
   * stops the estimator's windows (a fault); a pressure there, the transient law's observer
   * skips it and the valves follow the paper law until it has recovered */
  if (mc <= 0 || mc >= LVDT_MAX) faults |= APP_FAULT_SENSOR_RANGE;
  /* recovering, or a fault already seen: the valves stay safe whatever this step commands; the
   * controller's update is made with them at once (else pneugen_valves_applied below makes it
   * again: a fault found after the step) */
  if (s.recover > 0 || faults) (void)pneugen_valves_expected(SAFE_VALVES);
  pneugen_step_counts(mc, z, pc, &o);
#if PNEUGEN_FRONT_OBSERVER
  /* the estimator reads the observer's y_hat, which a frozen LVDT does not freeze: the LVDT's
   * own count is tested as the estimator tests its input (stuck_samples identical repeats) */
  s.lvdt_same = (z == s.lvdt_last) ? s.lvdt_same + 1 : 0;
  s.lvdt_last = z;
  if (PNEUGEN_EST_STUCK_SAMPLES > 0 && s.lvdt_same >= PNEUGEN_EST_STUCK_SAMPLES) o.sample_good = 0;
#endif
  if (!o.sample_good && !(faults & APP_FAULT_SENSOR_RANGE)) {
    if (++s.stuck >= PNEUGEN_FW_STUCK_FAULT_SAMPLES) faults |= APP_FAULT_SENSOR_STUCK;
  } else {
    s.stuck = 0;
  }
  if (!isfinite(o.f_hat) || !isfinite(o.quality)) faults |= APP_FAULT_NONFINITE;
  if (hal_deadline_missed(start)) faults |= APP_FAULT_DEADLINE;
  if (faults & ~s.faults) s.fault_count++; /* an onset: a fault bit that was clear */
  s.faults = faults;
  if (faults) s.recover = PNEUGEN_FW_RECOVER_SAMPLES;
  valves = (faults || s.recover > 0) ? SAFE_VALVES : o.valves;
  if (!faults && s.recover > 0) s.recover--; /* safe for exactly RECOVER clean samples */
  hal_set_valves(valves);
  (void)pneugen_valves_applied(valves); /* the controller follows the valves (both masks are
                                           configurations: returns 0) */
  r->f_hat = isfinite(o.f_hat) ? o.f_hat : 0.0f;
  r->quality = isfinite(o.quality) ? o.quality : 0.0f;
  r->valid = (uint8_t)(o.valid && !faults);
  r->pipe = (uint8_t)o.pipe;
  r->valves = (uint8_t)valves;
}

void app_iteration(void) {
  hal_report_t r = {0};
  uint32_t start = hal_counter();
  r.seq = s.seq++;
  r.pipe = PNEUGEN_SAFE_PIPE;
  r.valves = SAFE_VALVES;
  if (s.state == APP_STARTUP) {
    startup(&r);
  } else if (s.state == APP_RUN) {
    run(&r, start);
  } else {
    hal_set_valves(SAFE_VALVES); /* refused: safe until reset */
  }
  r.state = s.state;
  r.faults = s.faults | s.boot_faults;
  r.fault_count = s.fault_count;
  hal_watchdog_kick();
  r.instructions = hal_counter() - start;
  hal_report(&r);
}
