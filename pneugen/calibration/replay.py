"""Replay: the model driven by a recording's base displacement and valve sequence (acting the
model file's [valves] delay after the recorded mask, `recording.delayed_openings`), from the
recorded initial state (x, p_s; at rest, p_r = p_s, an inertive pipe's column at rest),
compared with the recorded x and p_s."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.plant import equilibrium
from ..model.rigfile import Rig
from ..sim.plant import plant, simulate_fixed
from .recording import Recording, delayed_openings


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


def replay(rig: Rig, rec: Recording) -> ReplayResult:
    p_atm = rig.file.rig.atmospheric_pressure
    v0 = (rec.x[1] - rec.x[0]) / rec.dt
    xi0 = equilibrium(rig)
    xi0[:4] = [rec.x[0], v0, rec.p_s[0] + p_atm, rec.p_s[0] + p_atm]
    xi0[5::2] = rec.p_s[0] + p_atm  # an inertive pipe's node at the spring's pressure
    W = plant_parameter(rig, rec.valves, rec.dt, rig.file.valves.delay)
    xi = simulate_fixed(plant(rig, rec.dt), rec.y, rec.ydot(), W, xi0)
    x, p = xi[:, 0], xi[:, 2] - p_atm

    def rms(a):
        return float(np.sqrt(np.mean(a**2)))

    return ReplayResult(rec.t, x, p, rms(rec.x), rms(rec.p_s - rec.p_s.mean()), rms(x - rec.x),
                        rms(p - rec.p_s))
