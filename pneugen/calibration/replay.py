"""Replay: the model driven by a recording's base displacement and valve sequence (acting the
model file's [valves] delay after the recorded mask, `recording.delayed_openings`), from the
recorded initial state, compared with the recorded x and p_s.

The initial state (x, v, p_s, p_r; an inertive pipe's column at rest at p_s) is fitted to the
record's first INIT_TIME by Gauss-Newton on the model itself (`initial_state`), not read off its
first samples: v from two samples of an LVDT with 0.1 mm of noise (the paper's is 70 um rms) is
0.07 m/s off, a free oscillation of ~5 mm that the truth itself replayed at 12.9 % of x's rms
(now 3.1 %, the noise alone 2.9 %); and a record that starts in motion had p_r = p_s, wrong by
the line's pressure drop (260 % cut 5 s into the benchmark's record, now 0.3 %).

The LVDT's zero (`lvdt_zero`): a record that starts at rest (README, "Recording the rig") is
at the static position there, where x is 0 by the recording's definition; what the LVDT reads
there beyond the model's own response to the record's start is its offset, removed before the
fit and the replay (as the board takes its start-up reading as its reference). A 0.5 mm offset
left in the benchmark's fit record distorted the fit (narrow valve_C 0.73e-9 for 3.25e-9) and
its replay missed both targets: 23 % of x's rms and 20 % of p_s's, against 3.3 % and 3.3 %
without it. A pressure gauge's offset needs no such step: the sprung mass identified at the
record's start takes it (a 1.5 kPa offset: 115.7 kg for 115.0, replayed at 2.8 % and 2.8 %)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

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
    lvdt_offset: float | None = None  # m, removed from the recorded x (`lvdt_zero`; None: not read)

    def to_json(self) -> dict:
        return {"rms_x": self.rms_x, "rms_error_x": self.rms_error_x,
                "rms_error_p_s": self.rms_error_p_s, "rms_p_s": self.rms_p_s,
                "lvdt_offset": self.lvdt_offset,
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


REST_TOLERANCE = 0.02  # relative: p_s's motion over the start window (the identified mass's
# error is at most about this: a rig 5 % off its file's mass replayed at 177 %)


def start_samples(rig: Rig, rec: Recording) -> int:
    """Samples of the record's start window: the board's `[firmware] startup_time`."""
    return max(2, min(len(rec.p_s), int(round(rig.file.firmware.startup_time / rec.dt))))


def starts_at_rest(rig: Rig, rec: Recording) -> bool:
    """p_s moves over the start window by at most REST_TOLERANCE of its mean, beyond its noise."""
    p = rec.p_s[:start_samples(rig, rec)]
    return motion_and_noise(p)[0] <= REST_TOLERANCE * abs(float(np.mean(p)))


def lvdt_zero(rig: Rig, rec: Recording, pl=None) -> tuple[Recording, tuple[float, float] | None]:
    """(the record with the LVDT's offset removed from x, (the offset, its standard error) in m)
    for a record that starts at rest, else (rec, None): the offset is the mean over the start
    window of x minus the model's x from its equilibrium under the record's y and valves there
    (what motion the start has; exact for the model's own record). At rest: p_s quiet
    (`starts_at_rest`) and that difference moving by at most the LVDT's static accuracy
    (`[sensors] lvdt_accuracy`) beyond its noise; with the wide pipe open a record cut 2.5 s
    into the benchmark's excitation has p_s within 0.3 % while x swings by 2 mm, which read as a
    2 mm offset before this test."""
    if not starts_at_rest(rig, rec):
        return rec, None
    pl = pl or plant(rig, rec.dt)
    n = start_samples(rig, rec)
    W = plant_parameter(rig, rec.valves[:n], rec.dt, rig.file.valves.delay)
    r = rec.x[:n] - simulate_fixed(pl, rec.y[:n], rec.ydot()[:n], W)[:, 0]
    motion, noise = motion_and_noise(r)
    if motion > rig.file.sensors.lvdt_accuracy:  # x moves there beyond the model's response
        return rec, None
    b = float(np.mean(r))
    return replace(rec, x=rec.x - b), (b, math.hypot(noise / math.sqrt(n), motion))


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
    """The model driven by the record (module doc), against its x (the LVDT's offset removed,
    `lvdt_zero`) and p_s."""
    p_atm = rig.file.rig.atmospheric_pressure
    pl = plant(rig, rec.dt)
    rec, zero = lvdt_zero(rig, rec, pl)
    W = plant_parameter(rig, rec.valves, rec.dt, rig.file.valves.delay)
    xi = simulate_fixed(pl, rec.y, rec.ydot(), W, initial_state(rig, rec, pl))
    x, p = xi[:, 0], xi[:, 2] - p_atm

    def rms(a):
        return float(np.sqrt(np.mean(a**2)))

    return ReplayResult(rec.t, x, p, rms(rec.x), rms(rec.p_s - rec.p_s.mean()), rms(x - rec.x),
                        rms(p - rec.p_s), None if zero is None else zero[0])
