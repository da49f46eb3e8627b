"""The generated C, loaded through ctypes (casadi.external crashes on float builds).

`CController(rig, real)` wraps a host SIL library: `init(p, z)`, `run(y)` (the estimator and
controller over a signal), and `loop(...)` (the closed rig loop in C with the generated plant).
"""

from __future__ import annotations

import ctypes as C
import math
import time
from dataclasses import dataclass

import numpy as np

from ..model.rigfile import Rig
from .build import sil_library

_D = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_I = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")


@dataclass
class CRun:
    f_hat: np.ndarray
    quality: np.ndarray
    valid: np.ndarray
    pipe: np.ndarray
    seconds: float


class CController:
    """One loaded SIL library (its static state is the controller's: one instance at a time)."""

    def __init__(self, rig: Rig, real: str = "float", lib=None):
        self.rig = rig
        self.real = real
        self.path = lib or sil_library(rig, real)
        self.lib = C.CDLL(str(self.path))
        L = self.lib
        L.pneugen_reset.restype = None
        L.pneugen_sil_run.argtypes = [C.c_int, _D, _D, _D, _I, _I]
        L.pneugen_sil_init.argtypes = [C.c_double, C.c_double, C.POINTER(C.c_double),
                                       C.POINTER(C.c_double)]
        L.pneugen_sil_loop.argtypes = [C.c_int, _D, _D, _D, _D, C.c_int, C.c_double, C.c_int,
                                       C.c_double, C.c_double, C.c_int, C.c_int, _D,
                                       C.c_double, _D, C.c_int, _I, _D, _D, _I, _I, _D, _I]
        L.pneugen_sil_init_counts.argtypes = [C.c_int, C.c_int, C.c_int, C.POINTER(C.c_double),
                                              C.POINTER(C.c_double)]
        L.pneugen_model_sha256.restype = C.c_char_p

    @property
    def model_sha256(self) -> str:
        return self.lib.pneugen_model_sha256().decode()

    def reset(self) -> None:
        self.lib.pneugen_reset()

    def init(self, p_gauge: float | None = None, z: float | None = None) -> tuple[int, float, float]:
        """(rc, mass, f_tr) from a static reading (default: the rig file's operating point)."""
        p = self.rig.static_gauge_pressure if p_gauge is None else p_gauge
        z = self.rig.z0 if z is None else z
        m, f = C.c_double(), C.c_double()
        rc = self.lib.pneugen_sil_init(float(p), float(z), C.byref(m), C.byref(f))
        return rc, m.value, f.value

    def init_counts(self, pressure_sum: int, lvdt_sum: int, n: int) -> tuple[int, float, float]:
        """(rc, mass, f_tr) from summed ADC counts, as the firmware starts up."""
        m, f = C.c_double(), C.c_double()
        rc = self.lib.pneugen_sil_init_counts(int(pressure_sum), int(lvdt_sum), int(n),
                                              C.byref(m), C.byref(f))
        return rc, m.value, f.value

    def run(self, y: np.ndarray, reset: bool = True, init: bool = True) -> CRun:
        if reset:
            self.reset()
        if init:
            self.init()
        y = np.ascontiguousarray(y, float)
        n = len(y)
        f, q = np.empty(n), np.empty(n)
        v, p = np.empty(n, np.int32), np.empty(n, np.int32)
        t0 = time.perf_counter()
        self.lib.pneugen_sil_run(n, y, f, q, v, p)
        return CRun(f, q, v.astype(bool), p, time.perf_counter() - t0)

    def loop(self, ex, measured: str = "response"):
        """The closed rig loop in C (estimator + controller in this library's precision, plant
        in double) over an `ExcitationSeries`; returns a `sim.loop.LoopResult`."""
        from ..codegen.generate import controller_layout
        from ..identify.mass import startup_counts
        from ..sim.loop import LoopResult, truncate_at_height_limit
        from ..sim.plant import equilibrium

        rig = self.rig
        self.reset()
        self.init_counts(*startup_counts(rig))
        _, valves, safe = controller_layout(rig)
        cc = rig.file.controller
        fs = rig.estimator.sample_rate
        n = len(ex.t)
        xi = equilibrium(rig).copy()
        y = np.ascontiguousarray(np.append(ex.y, ex.y[-1]))
        yd = np.ascontiguousarray(np.append(ex.yd, ex.yd[-1]))
        noise = np.ascontiguousarray(ex.noise, float)
        Cp = np.array([p.restriction for p in rig.pipes])
        opening = np.array([1.0 if valves[safe] & (1 << j) else 0.0
                            for j in range(len(rig.pipes))])
        delay = int(round(cc.valve_delay * fs))
        line = np.full(max(delay, 1), safe, np.int32)
        vt = cc.valve_time
        rate = 1.0 if vt <= 0 else min(1.0, 1.0 / (fs * vt))
        x, f = np.empty(n), np.empty(n)
        v, p = np.empty(n, np.int32), np.empty(n, np.int32)
        Cr = np.empty(n)
        healthy = np.empty(n, np.int32)
        s = rig.file.sensors
        t0 = time.perf_counter()
        self.lib.pneugen_sil_loop(n, xi, y, yd, noise, int(measured == "response"),
                                  float(s.lvdt_range), int(s.lvdt_bits),
                                  float(rig.file.rig.atmospheric_pressure),
                                  float(s.pressure_range), int(s.pressure_bits), len(rig.pipes),
                                  Cp, float(rate), opening, delay, line, x, f, v, p, Cr, healthy)
        secs = time.perf_counter() - t0
        r = LoopResult(mode=f"adaptive (C, {self.real})", t=ex.t, y=ex.y, x=x,
                       pressures=np.full((n, 2), math.nan), C_r=Cr, pipe=p.astype(int), f_hat=f,
                       valid=v.astype(bool), f_true=ex.f_true, seconds=secs)
        r.healthy = healthy.astype(bool)
        return truncate_at_height_limit(rig, r)
