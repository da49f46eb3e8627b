"""The LVDT cross-check of the transient law's target (`[estimator] lvdt_check`, docs/laws.md).

Why: the board's estimate reads y_hat, the base motion reconstructed from the LVDT and the
spring pressure (`control.observer`). Where the response is small against the LVDT's noise the
reconstruction divides that noise by the plant and adds the linear model's error: at Fig.
10(b) (0.05 mm at the wide pipe's resonance) the estimate on y_hat is 30 % off at p50 in the
closed loop, and every wrong crossing of f_tr sends the target to the wide pipe at its
resonance. The LVDT itself, on a configuration that has settled, is the forced tone alone (a
linear plant maps a tone to a tone): the same windowed estimator on it was 96 % valid and 2.3 %
off there. It is no good right after a move (the move's free response at the configuration's
own frequency) or at a large response (the estimate on y_hat is then accurate and faster), so
it only ever holds a target back, and only where all of these hold:

- small: the LVDT's rms about its mean (both low-passed over `lvdt_check_rms_time`) is below
  `lvdt_check_level` times the LVDT noise's std (the second estimator's own noise estimate,
  from second differences);
- settled: `lvdt_check_settle` time constants of the acting configuration's slowest
  oscillatory mode (the linearisation's poles) since the last move;
- recent: the LVDT's estimate was valid within `lvdt_check_hold`; its valid estimates are
  low-passed over `lvdt_check_time` (one wrong window is not a verdict either), each one's
  innovation clipped to `lvdt_check_clip` times the low-pass's value (a robust, Huber-type
  update): at Fig. 10(b) a few dozen windows of the LVDT noise read 7-11 Hz for 2.3 Hz
  (noise seed 7, at 11.75 s) and carried the plain low-pass from 2.29 to 3.51 Hz, across f_tr,
  in 0.25 s; clipped at 10 % they move it by about 0.06 Hz, and a true change is followed at
  10 % of the value per time constant (50 %/s). Not during the start-up hold (below): the
  first windows carry the start's free response and the noise (13 Hz for 2.3 Hz on seed 5),
  and the plain low-pass forgets them within the hold; clipped from the start it took 4 s.

Then the target may leave its side only if the LVDT's estimate is on the new side at both
f (1 - m) and f (1 + m), m = `lvdt_check_margin` (`TransientLaw._keep`).

Power-on is a move for the check: the plant starts from rest, and the LVDT carries the start's
free response as it carries a move's (at Fig. 10(b) its first estimates read 2.7-4.2 Hz for
2.26 Hz by the noise seed). And until the configuration at power-on (the safe one) has settled,
`lvdt_check_settle` of its time constants (at most `lvdt_check_start_max`: a barely damped
safe pipe settles in minutes), a small base motion holds the target where it is,
whatever either estimate says (ok, and f_lvdt = 0: no side): y_hat's rms (its mean square
since the end of the estimator's `move_settle` after power-on: no low-pass lag) below
`lvdt_check_level` times the white-equivalent std of its noise (the observer's noise floor of
the acting configuration). There the first short windows on y_hat are a lottery on the noise
(Fig. 10(b), 0.05 mm: 2.54 Hz, then 3.84 Hz; over nine noise seeds the law left the narrow pipe
for the wide pipe's resonance on six), and the check has no verdict of its own before then.
The gate is on y_hat, not on the LVDT: a tone well above the narrow pipe's resonance moves the
sprung mass little, but its base motion (1.1 mm at 6.4 Hz) is far out of y_hat's noise and
its estimate is right at once.
"""

from __future__ import annotations

import math

import numpy as np

from ..config.estimator import EstimatorConfig
from ..estimators.windowed import BIG
from ..model import numeric as N
from ..model.rigfile import Rig

STATE = ("mean", "mean_square", "since_valid", "f_lvdt", "since_start", "y_sum_square")


def settle_samples(rig: Rig, restrictions, cfg: EstimatorConfig) -> list[float]:
    """Per configuration: `lvdt_check_settle` time constants of its slowest oscillatory mode (the
    poles of the linearisation at its C_r), in samples; a configuration without a decaying
    oscillatory mode never settles (BIG)."""
    out = []
    for C_r in restrictions:
        lam = np.linalg.eigvals(N.linear_matrices(rig, float(C_r))[0])
        osc = [-z.real for z in lam if abs(z.imag) > 1e-9 and z.real < 0.0]
        tau = 1.0 / min(osc) if osc else math.inf
        out.append(min(cfg.lvdt_check_settle * tau * cfg.sample_rate, BIG))
    return out


class LvdtCheck:
    """One sample of the cross-check (module doc): state `STATE`."""

    def __init__(self, cfg: EstimatorConfig, settle: list[float], initial: int = 0,
                 y_noise=None, y_start: float = 0.0):
        """settle: per configuration, `settle_samples`; initial: the configuration at power-on
        (the safe one): the start-up hold lasts its settle, at most lvdt_check_start_max;
        y_noise: per configuration, the white-equivalent noise variance of y_hat (the
        observer's floor; None: no start-up hold); y_start: samples after power-on before
        y_hat's mean square starts (the estimator's move_settle: the observer's own start
        transient)."""
        fs = cfg.sample_rate
        self.cfg = cfg
        self.settle = [float(v) for v in settle]
        cap = math.floor(cfg.lvdt_check_start_max * fs + 0.5)
        self.start = min(self.settle[int(initial)], cap) if y_noise is not None else 0.0
        self.y_noise = [0.0] * len(settle) if y_noise is None else [float(v) for v in y_noise]
        self.y_start = float(y_start)
        self.a_rms = 1.0 / (cfg.lvdt_check_rms_time * fs)
        self.a_f = 1.0 / (cfg.lvdt_check_time * fs)
        self.hold = math.floor(cfg.lvdt_check_hold * fs + 0.5)

    @staticmethod
    def initial_state() -> list[float]:
        return [0.0, 0.0, BIG, 0.0, 0.0, 0.0]

    def step(self, C: list, f_x, valid_x, noise_x, yv, good, acting, since, y_hat, ops):
        """(state_next, f_lvdt, ok): C the state, (f_x, valid_x) the LVDT estimator's output and
        noise_x its noise variance, (yv, good) its input piece's sample and verdict, acting the
        configuration acting (the command), `since` the samples since it was commanded and
        y_hat the base motion the observer reconstructs (the start-up hold's gate)."""
        mean, ms, since_valid, f_l, age, y_ss = C
        dev = yv - mean
        mean2 = ops.where(good > 0.5, mean + self.a_rms * dev, mean)
        ms2 = ops.where(good > 0.5, ms + self.a_rms * (dev * dev - ms), ms)
        v = valid_x > 0.5
        age2 = ops.fmin(age + 1.0, BIG)
        hold = age2 < self.start
        # the innovation clipped after the start-up hold (module doc)
        lim = ops.where(hold, BIG, self.cfg.lvdt_check_clip * f_l)
        step = ops.fmin(ops.fmax(f_x - f_l, -lim), lim)
        f_l2 = ops.where(v, ops.where(f_l > 0.0, f_l + self.a_f * step, f_x), f_l)
        since2 = ops.where(v, 0.0, ops.fmin(since_valid + 1.0, BIG))
        need, floor = 0.0, 0.0
        for k, n in enumerate(self.settle):
            need = need + ops.where(acting == float(k), n, 0.0)
            floor = floor + ops.where(acting == float(k), self.y_noise[k], 0.0)
        small = ms2 < self.cfg.lvdt_check_level ** 2 * noise_x
        settled = ops.fmin(since, age2) >= need  # power-on is a move
        held = ops.land(small, ops.land(settled, ops.land(since2 <= self.hold, f_l2 > 0.0)))
        # the start-up hold (module doc): y_hat's sum of squares over its n_y samples so far
        n_y = age2 - self.y_start
        use = ops.land(ops.land(n_y > 0.0, hold), ops.fabs(y_hat) < BIG)  # not a fault's NaN
        y_ss2 = ops.where(use, y_ss + y_hat * y_hat, y_ss)
        quiet = y_ss2 <= self.cfg.lvdt_check_level ** 2 * floor * ops.fmax(n_y, 0.0)
        start = ops.land(hold, quiet)
        ok = ops.lor(held, start)
        f_out = ops.where(start, 0.0, f_l2)
        return [mean2, ms2, since2, f_l2, age2, y_ss2], f_out, ops.where(ok, 1.0, 0.0)
