"""The excitation-frequency estimator of the board: the windowed algebraic estimator on the
base-motion observer's y_hat (`control.observer`), re-armed at every valve move.

Between moves y -> y_hat is linear and time invariant, so the windowed estimator
(`estimators.windowed`, Eq. 11-13 in windows) sees the excitation's tone and not the free
response. At a move the linearised pressure equalisation misses the nonlinear one (the flow of
Eq. 2 is quadratic in the pressures, the force p_s A_s(z) bilinear) by a few per cent of the
pressure step, and y_hat carries a short error. So, at every move (the commanded configuration
that acts changes):

- every chain stops, and none restarts for `move_settle`: no window spans the move's transient;
- power-on is a move: the observer converges from its initial state, and its y_hat's
  transient read as a tone (Fig. 8's 2 Hz as 5-17 Hz from a 50 ms window), so the first window
  starts after `move_settle` too;
- the output holds the estimate of the moment of the move, still valid, for up to `move_hold`
  (the excitation's frequency does not change because the valves moved), until a window started
  after the move is usable; the windows are planned from the held estimate. A later gap of the
  estimator (no usable window, within move_hold of its last estimate) is filled the same way.
  For a chirp the held estimate moves along the chirp's rate (phi2): the move's estimate by the
  time since the move, in a later gap the estimator's last estimate by the time since it.
- when the held estimate is older than move_hold and no window since the last move is complete
  (moves faster than a window), the output is invalid until one is, and a move meanwhile waits
  again: the windows that started after the settlings are short, and their estimate (4.02 Hz
  for 2.81 Hz on a closed-loop up-chirp at f_tr, then 2.47 Hz for 2.88) would be held through
  the next moves on the wrong pipe.

Backend-neutral like the windowed step (numpy or CasADi SX through `ops`).
"""

from __future__ import annotations

import math

from ..config.estimator import EstimatorConfig
from .windowed import BIG, NumpyOps, WindowedEstimator

EXTRA = ("last_config", "since_move", "f_hold", "v_hold", "since_est", "y_mean")


class MoveAwareEstimator:
    """`WindowedEstimator` plus the re-arming at valve moves (state: the estimator's, then
    EXTRA)."""

    def __init__(self, cfg: EstimatorConfig, initial_config: int = 0):
        self.est = WindowedEstimator(cfg)
        self.cfg = self.est.cfg
        fs = self.cfg.sample_rate
        self.settle = float(math.floor(self.cfg.move_settle * fs + 0.5))
        self.hold = float(math.floor(self.cfg.move_hold * fs + 0.5))
        self.initial_config = float(initial_config)
        dc = self.cfg.dc_time
        self.dc_alpha = 0.0 if dc == 0.0 else -math.expm1(-1.0 / (dc * fs))
        lay = self.est.layout
        m = len(lay.chain_fields)
        self._active = [k * m + lay.chain_fields.index("active") for k in range(lay.K)]

    @property
    def size(self) -> int:
        return self.est.layout.size + len(EXTRA)

    def initial_state(self) -> list[float]:
        # since = 0: power-on is a move (`pre`). The observer converges from its initial state,
        # and y_hat's transient reads as a tone, as a move's does
        return self.est.initial_state() + [self.initial_config, 0.0, 0.0, 0.0, BIG, 0.0]

    # The step is three pieces around the windowed estimator's (`WindowedEstimator.step`):
    # `pre` (noise floor, move detection: on the globals and EXTRA), the windowed step, the
    # chains' re-arming (`settle_chains`), then `post` (hold, output). Code generation emits
    # `pre` with the windowed input piece and `post` with its output piece (`control.board`);
    # the C API composes them exactly as `step` does.

    def step(self, state: list, y, config, ops=NumpyOps, noise_floor=None):
        """One sample: (new_state, [f_hat, valid, quality(, phi2)]). config: the configuration
        that acted over the last sample (a move is a change of it); noise_floor: the input's
        white-equivalent noise variance is at least this (the observer's y_hat is smooth: its
        second differences, from which the estimator tracks its noise, do not show its in-band
        error)."""
        lay = self.est.layout
        n = lay.size
        chains, g = lay.split(list(state[:n]))
        g, extra, settling, y_in = self.pre(g, list(state[n:n + len(EXTRA)]), config, y, ops,
                                            noise_floor)
        new, outs = self.est.step(lay.join(chains, g), y_in, ops)
        new = self.settle_chains(new, settling, ops)
        chains, g = lay.split(new)
        g, extra, outs = self.post(g, extra, outs, ops)
        return lay.join(chains, g) + extra, outs

    def pre(self, g: dict, extra: list, config, y, ops=NumpyOps, noise_floor=None):
        """(globals, EXTRA, settling, the windowed step's input) before the windowed step: the
        noise floor, the move (config != the last one), the estimate of the moment of the move
        (the globals' output, still the previous sample's) held, the settling after it; the
        input is y less its mean (`dc_block`)."""
        last, since, f_hold, v_hold, since_est, y_mean = extra
        g2 = dict(g)
        if noise_floor is not None:
            g2["noise"] = ops.fmax(g["noise"], noise_floor)
        moved = config != last
        f_hold = ops.where(moved, g["f_out"], f_hold)
        # a move while the output waits for a complete window (`post`: the held estimate too old)
        # waits again
        waiting = ops.land(v_hold > 0.5, since_est >= self.hold)
        v_hold = ops.where(moved, ops.fmax(g["valid"], ops.where(waiting, 1.0, 0.0)), v_hold)
        since = ops.where(moved, 0.0, ops.fmin(since + 1.0, BIG))
        y_in, y_mean = self.dc_block(y, y_mean, ops)
        return g2, [config, since, f_hold, v_hold, since_est, y_mean], since < self.settle, y_in

    def dc_block(self, y, y_mean, ops=NumpyOps):
        """(y - m, m's next value): the input less its mean m, a first-order low-pass of time
        constant `[estimator] dc_time` (m = 0 without: y itself). The harmonic model (Eq. 11)
        has no constant, and a constant c in a window adds theta c int k to its symmetric
        kernel's equation: the observer's y_hat carries one (the start-up reading's
        quantisation, up to half a pressure LSB, reads as a base offset: -0.2 um per Pa on
        Table 1's rig, 13 um from the 65 Pa of the default rig's reading), which at 0.1 mm of
        base motion put the estimate 7 % low (docs/laws.md). A tone passes with its
        frequency (a first-order high-pass changes its phase only); y_hat's constant does not
        depend on the configuration, so a move leaves no step in y - m. The price: anything
        slower than the tone that enters y_hat (a move's transient) leaves a decaying constant
        in y - m (not held while settling after a move: a held m leaves the tone's ripple in
        it, A / (omega tau), as a step). Off by default: docs/estimators.md, section 4.
        """
        if self.dc_alpha == 0.0:
            return y, y_mean
        ok = ops.fabs(y) < BIG  # false for NaN and inf: the mean is not poisoned by a fault
        return y - y_mean, ops.where(ok, y_mean + self.dc_alpha * (y - y_mean), y_mean)

    def settle_chains(self, state: list, settling, ops=NumpyOps) -> list:
        """While settling after a move every chain stops (none restarts before it ends)."""
        new = list(state)
        for i in self._active:
            new[i] = ops.where(settling, 0.0, new[i])
        return new

    def post(self, g: dict, extra: list, outs: list, ops=NumpyOps):
        """(globals, EXTRA, outputs) after the windowed step: the held estimate while no window
        planned after the move is usable, for at most move_hold; then invalid until one is."""
        _, since, f_hold, v_hold, since_est, y_mean = extra
        f_est, v_est = outs[0], outs[1]
        # held until the first window planned after the settling is complete (a window that
        # started later is short: noisy), while the held estimate is younger than move_hold
        full = self.settle + self.cfg.window_periods * self.cfg.sample_rate / ops.fmax(
            f_hold, self.cfg.f_min)
        held = ops.land(ops.land(since_est < self.hold, v_hold > 0.5),
                        ops.lor(since < full, v_est < 0.5))
        # no window since the last move is complete and the held estimate is too old: invalid
        # (moves faster than a window; the short windows' estimate is not issued)
        blank = ops.land(ops.land(v_hold > 0.5, since < full), ops.lnot(held))
        keep = ops.lor(held, blank)
        since_est = ops.where(keep, ops.fmin(since_est + 1.0, BIG),
                              ops.where(v_est > 0.5, 0.0, ops.fmin(since_est + 1.0, BIG)))
        # the episode ends at the first estimate of its own after the move: a later invalid
        # gap is the windowed estimator's own (the move's held estimate is not issued again)
        v_hold = ops.where(keep, v_hold, ops.where(v_est > 0.5, 0.0, v_hold))
        f_held = f_hold
        if self.est.layout.chirp:
            # a chirp goes on while the valves move: along its rate (phi2 / pi Hz/s per s), the
            # estimate of the moment of the move by the time since the move, or in a later gap
            # of the estimator its last output by one sample (the estimator holds the output it
            # was given; both bounded: since < full, and a gap is shorter than move_hold); in
            # [f_min, f_max] as a valid estimate always is
            rate = outs[3] * (1.0 / (math.pi * self.cfg.sample_rate))
            f_held = ops.where(since < full, f_hold + rate * since, f_est + rate)
            f_held = ops.fmin(ops.fmax(f_held, self.cfg.f_min), self.cfg.f_max)
        f = ops.where(keep, f_held, f_est)
        v = ops.where(held, 1.0, ops.where(blank, 0.0, v_est))
        # while held or waiting, the windows are planned from the held estimate
        g2 = dict(g)
        g2["f_out"] = f
        g2["valid"] = v
        g2["since_valid"] = ops.where(held, 0.0, g["since_valid"])
        # the windowed estimator's further outputs (quality[, phi2]) follow, as they are
        return g2, [extra[0], since, f_hold, v_hold, since_est, y_mean], [f, v, *outs[2:]]
