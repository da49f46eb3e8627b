"""Replay: the model driven by a recording's base displacement and valve sequence (acting the
model file's [valves] delay after the recorded mask, `recording.delayed_openings`), from the
recorded initial state, compared with the recorded x and p_s.

The initial state (x, v, p_s, p_r; an inertive pipe's column at rest at p_s) is fitted to the
record's first INIT_TIME by Gauss-Newton on the model itself (`initial_state`), not read off its
first samples: v from two samples of an LVDT with 0.1 mm of noise (the paper's is 70 um rms) is
0.07 m/s off, a free oscillation of ~5 mm that the truth itself replayed at 12.9 % of x's rms
(now 3.1 %, the noise alone 2.9 %); and a record that starts in motion had p_r = p_s, wrong by
the line's pressure drop (260 % cut 5 s into the benchmark's record, now 0.3 %)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.plant import equilibrium
from ..model.rigfile import Rig
from ..sim.plant import plant, simulate_fixed
from .recording import Recording, delayed_openings, motion_and_noise


@dataclass(frozen=True)
class ReplayResult:
    t: np.ndarray
    x: np.ndarray  # simulated, m
    p_s: np.ndarray  # simulated gauge, Pa
    rms_x: float  # of the recorded x
    rms_p_s: float  # of the recorded p_s about its mean
    rms_error_x: float
    rms_error_p_s: float

    def to_json(self) -> dict:
        return {"rms_x": self.rms_x, "rms_error_x": self.rms_error_x,
                "rms_error_p_s": self.rms_error_p_s, "rms_p_s": self.rms_p_s,
                "relative_error_x": self.rms_error_x / self.rms_x,
                "relative_error_p_s": self.rms_error_p_s / self.rms_p_s}


def plant_parameter(rig: Rig, valves: np.ndarray, dt: float = 1.0, delay: float = 0.0
                    ) -> np.ndarray:
    """The plant's parameter per sample for a valve bitmask acting `delay` s late: the
    openings of a physical rig, the sum of the open C_j (Eq. 2) of a laminar one."""
    w = delayed_openings(rig, valves, dt, delay)
    if rig.physical:
        return w
    return w[:, :-1] @ np.array([p.restriction for p in rig.pipes])


INIT_TIME = 0.3  # s: the record's start the initial state is fitted to
INIT_STEP = np.array([1e-6, 1e-4, 10.0, 10.0])  # finite-difference steps: m, m/s, Pa, Pa
INIT_ITERATIONS = 8


def _state(rig: Rig, th: np.ndarray) -> np.ndarray:
    """The plant's state from (x, v, p_s, p_r) (gauge pressures): an inertive pipe's column at
    rest at the spring's pressure."""
    p_atm = rig.file.rig.atmospheric_pressure
    xi = np.asarray(equilibrium(rig), float).copy()
    xi[:4] = [th[0], th[1], th[2] + p_atm, th[3] + p_atm]
    xi[5::2] = th[2] + p_atm
    return xi


def initial_state(rig: Rig, rec: Recording, pl=None) -> np.ndarray:
    """The plant's state at the record's first sample: (x, v, p_s, p_r) minimising the misfit of
    x and p_s over its first INIT_TIME, each in units of its own noise (`recording.
    motion_and_noise`), with p_r - p_s weighted by the larger of p_s's noise and swing there (at
    rest the two are equal; in motion the line's drop is at most of the size of the swing).
    Gauss-Newton on forward differences of the fixed-step plant, each step kept only where it
    lowers the misfit; the start is the first samples' x, their difference quotient, p_s."""
    pl = pl or plant(rig, rec.dt)
    n = min(len(rec.t), max(3, int(round(INIT_TIME / rec.dt)) + 1))
    W = plant_parameter(rig, rec.valves[:n], rec.dt, rig.file.valves.delay)
    y, yd, x, p = rec.y[:n], rec.ydot()[:n], rec.x[:n], rec.p_s[:n]
    p_atm = rig.file.rig.atmospheric_pressure
    (_, sx), (mp, sp) = motion_and_noise(x), motion_and_noise(p)
    sx, sp = max(sx, 1e-6), max(sp, 10.0)
    sr = max(sp, mp)

    def residual(th):
        X = simulate_fixed(pl, y, yd, W, _state(rig, th))
        return np.concatenate([(X[:, 0] - x) / sx, (X[:, 2] - p_atm - p) / sp,
                               [(th[3] - th[2]) / sr]])

    th = np.array([x[0], (x[1] - x[0]) / rec.dt, p[0], p[0]])
    r = residual(th)
    for _ in range(INIT_ITERATIONS):
        J = np.column_stack([(residual(th + INIT_STEP[k] * e) - r) / INIT_STEP[k]
                             for k, e in enumerate(np.eye(4))])
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        for _ in range(4):  # halve a step that does not lower the misfit
            r_new = residual(th + step)
            if np.all(np.isfinite(r_new)) and r_new @ r_new < r @ r:
                break
            step = step / 2
        else:
            break
        th, r = th + step, r_new
        if np.all(np.abs(step) < 0.01 * INIT_STEP):
            break
    return _state(rig, th)


def replay(rig: Rig, rec: Recording) -> ReplayResult:
    p_atm = rig.file.rig.atmospheric_pressure
    pl = plant(rig, rec.dt)
    W = plant_parameter(rig, rec.valves, rec.dt, rig.file.valves.delay)
    xi = simulate_fixed(pl, rec.y, rec.ydot(), W, initial_state(rig, rec, pl))
    x, p = xi[:, 0], xi[:, 2] - p_atm

    def rms(a):
        return float(np.sqrt(np.mean(a**2)))

    return ReplayResult(rec.t, x, p, rms(rec.x), rms(rec.p_s - rec.p_s.mean()), rms(x - rec.x),
                        rms(p - rec.p_s))
