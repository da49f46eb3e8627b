"""The excitation-frequency estimator of the board: the windowed algebraic estimator on the
base-motion observer's y_hat (`control.observer`), re-armed at every valve move.

Between moves y -> y_hat is linear and time invariant, so the windowed estimator
(`estimators.windowed`, Eq. 11-13 in windows) sees the excitation's tone and not the free
response. At a move the linearised pressure equalisation misses the nonlinear one (the flow of
Eq. 2 is quadratic in the pressures, the force p_s A_s(z) bilinear) by a few per cent of the
pressure step, and y_hat carries a short error. So, at every move (the commanded configuration
that acts changes):

- every chain stops, and none restarts for `move_settle`: no window spans the move's transient;
- the output holds the estimate of the moment of the move, still valid, for up to `move_hold`
  (the excitation's frequency does not change because the valves moved), until a window started
  after the move is usable; the windows are planned from the held estimate. A later gap of the
  estimator (no usable window, within move_hold of its last estimate) is filled the same way.
  For a chirp the held estimate moves along the chirp's rate (phi2): the move's estimate by the
  time since the move, in a later gap the estimator's last estimate by the time since it.

Backend-neutral like the windowed step (numpy or CasADi SX through `ops`).
"""

from __future__ import annotations

import math

from ..config.estimator import EstimatorConfig
from .windowed import BIG, NumpyOps, WindowedEstimator

EXTRA = ("last_config", "since_move", "f_hold", "v_hold", "since_est")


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
        lay = self.est.layout
        m = len(lay.chain_fields)
        self._active = [k * m + lay.chain_fields.index("active") for k in range(lay.K)]
        base = lay.K * m
        self._g = {name: base + lay.global_fields.index(name)
                   for name in ("f_out", "valid", "since_valid", "noise")}

    @property
    def size(self) -> int:
        return self.est.layout.size + len(EXTRA)

    def initial_state(self) -> list[float]:
        return self.est.initial_state() + [self.initial_config, BIG, 0.0, 0.0, BIG]

    def step(self, state: list, y, config, ops=NumpyOps, noise_floor=None):
        """One sample: (new_state, [f_hat, valid, quality(, phi2)]). config: the configuration that acted over the
        last sample (a move is a change of it); noise_floor: the input's white-equivalent noise
        variance is at least this (the observer's y_hat is smooth: its second differences, from
        which the estimator tracks its noise, do not show its in-band error)."""
        n = self.est.layout.size
        last, since, f_hold, v_hold, since_est = state[n:n + 5]
        est_state = list(state[:n])
        if noise_floor is not None:
            k = self._g["noise"]
            est_state[k] = ops.fmax(est_state[k], noise_floor)
        new, outs = self.est.step(est_state, y, ops)
        f_est, v_est = outs[0], outs[1]
        moved = config != last
        # the output of the moment of the move (the previous sample's) is what is held
        f_prev, v_prev = state[self._g["f_out"]], state[self._g["valid"]]
        f_hold = ops.where(moved, f_prev, f_hold)
        v_hold = ops.where(moved, v_prev, v_hold)
        since = ops.where(moved, 0.0, ops.fmin(since + 1.0, BIG))
        settling = since < self.settle
        for i in self._active:
            new[i] = ops.where(settling, 0.0, new[i])
        # held until the first window planned after the settling is complete (a window that
        # started later is short: noisy), while the held estimate is younger than move_hold
        full = self.settle + self.cfg.window_periods * self.cfg.sample_rate / ops.fmax(
            f_hold, self.cfg.f_min)
        held = ops.land(ops.land(since_est < self.hold, v_hold > 0.5),
                        ops.lor(since < full, v_est < 0.5))
        since_est = ops.where(held, ops.fmin(since_est + 1.0, BIG),
                              ops.where(v_est > 0.5, 0.0, ops.fmin(since_est + 1.0, BIG)))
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
        f = ops.where(held, f_held, f_est)
        v = ops.where(held, 1.0, v_est)
        # while held, the windows are planned from the held estimate
        new[self._g["f_out"]] = f
        new[self._g["valid"]] = v
        new[self._g["since_valid"]] = ops.where(held, 0.0, new[self._g["since_valid"]])
        # the windowed estimator's further outputs (quality[, phi2]) follow, as they are
        return list(new) + [config, since, f_hold, v_hold, since_est], [f, v, *outs[2:]]
