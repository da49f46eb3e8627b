"""The generated C, loaded through ctypes (casadi.external crashes on float builds).

`CController(rig, real)` wraps a host SIL library: `init(p, z)`, `run(y)` (the estimator and
controller over a signal), `step(counts)` (the controller interface of `sim.harness.run_loop`)
and `loop(...)` (the closed rig loop: the thin C driver with the generated harness).
"""

from __future__ import annotations

import ctypes as C
import time
from dataclasses import dataclass

import numpy as np

from ..control.laws import layout
from ..errors import PneugenError
from ..identify.mass import startup_counts
from ..model.rigfile import Rig
from ..sim.harness import Harness, exogenous
from ..sim.loop import loop_harness, loop_result
from .build import harness_library, sil_library

_D = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_I = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")


@dataclass
class CRun:
    f_hat: np.ndarray
    quality: np.ndarray
    valid: np.ndarray
    pipe: np.ndarray
    seconds: float


def _out_type(real: str) -> type:
    """pneugen_out_t (firmware/api/pneugen.h) of a float or double build."""
    r = C.c_float if real == "float" else C.c_double
    return type(f"Out_{real}", (C.Structure,), {"_fields_": [
        ("f_hat", r), ("quality", r), ("valid", C.c_int), ("pipe", C.c_int),
        ("valves", C.c_uint), ("healthy", C.c_int), ("initialised", C.c_int),
        ("sample_good", C.c_int), ("y", r)]})


def signal_rig(rig: Rig) -> Rig:
    """The model whose C estimates from the measured channel ([estimator] source = "direct"):
    what `CController.run` over a signal needs."""
    return rig if rig.estimator.source == "direct" else rig.with_estimator(source="direct")


class CController:
    """One loaded SIL library (its static state is the controller's: one instance at a time).
    rig: the plant the loop runs (and its start-up reading); design: the model the C is
    generated from (default `rig`; e.g. `sim.loop.c_rig` of the model file, when `rig` is
    that model with another damping)."""

    def __init__(self, rig: Rig, real: str = "float", lib=None, design: Rig | None = None):
        self.rig = rig
        self.design = design or rig
        self.real = real
        self.path = lib or sil_library(self.design, real)
        self.lib = C.CDLL(str(self.path))
        L = self.lib
        L.pneugen_reset.restype = None
        L.pneugen_sil_run.argtypes = [C.c_int, _D, _D, _D, _I, _I]
        L.pneugen_sil_init.argtypes = [C.c_double, C.c_double, C.POINTER(C.c_double),
                                       C.POINTER(C.c_double)]
        L.pneugen_sil_loop.argtypes = [C.c_int, C.c_void_p, C.c_void_p, C.c_int, _D, _D, _D, _I,
                                       _D, _D]
        L.pneugen_step_counts.argtypes = [C.c_int32, C.c_int32, C.c_int32, C.c_void_p]
        L.pneugen_valves_applied.argtypes = [C.c_uint32]
        L.pneugen_valves_expected.argtypes = [C.c_uint32]
        self._out = _out_type(real)()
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
        """The estimator and the controller over a signal (the estimator's channel, no
        pressure: NaN). With the board front end the estimator reads the observer's y_hat, which
        a signal without pressure does not drive: build from `signal_rig(rig)` for this."""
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

    @property
    def has_front(self) -> bool:
        """The library runs the board front end ([estimator] source = "observer")."""
        return hasattr(self.lib, "pneugen_sil_front")

    def replay(self, x_meas, p_meas, config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_hat, f_hat, valid): the board front end alone over a recording (LVDT m, spring
        gauge pressure Pa, the configuration acting from each sample on), from the front's
        current state (`start()` first: the start-up reading is its reference), as
        `control.board.BoardFront.replay` with delay 0."""
        if not self.has_front:
            raise PneugenError(f"{self.path}: built without the board front end ([estimator] "
                               f"source = 'direct')")
        x = np.ascontiguousarray(x_meas, float)
        p = np.ascontiguousarray(p_meas, float)
        c = np.ascontiguousarray(config, np.int32)
        n = len(x)
        y, f, v = np.empty(n), np.empty(n), np.empty(n, np.int32)
        L = self.lib
        L.pneugen_sil_front.argtypes = [C.c_int, _D, _D, _I, _D, _D, _I]
        if L.pneugen_sil_front(n, x, p, c, y, f, v):
            raise PneugenError(f"replay: a configuration outside 0..{len(layout(self.design)[1]) - 1}")
        return y, f, v.astype(bool)

    def step(self, counts) -> tuple[int, float, bool, bool]:
        """The controller interface: one sample of ADC counts -> (valve mask, f_hat, valid,
        healthy) through `pneugen_step_counts`."""
        o = self._out
        self.lib.pneugen_step_counts(int(counts[0]), int(counts[1]), int(counts[2]),
                                     C.byref(o))
        return o.valves, o.f_hat, bool(o.valid), bool(o.healthy)

    def valves_applied(self, mask: int) -> int:
        """The valves were driven with `mask` at the last step (`pneugen_valves_applied`: 0, 1
        for a mask that is no configuration, 2 with no step before)."""
        return self.lib.pneugen_valves_applied(int(mask))

    def valves_expected(self, mask: int) -> int:
        """The next step's valves, known before it (`pneugen_valves_expected`)."""
        return self.lib.pneugen_valves_expected(int(mask))

    def start(self) -> None:
        """Power-on: reset, then the start-up reading of the rig at rest (as the firmware)."""
        self.reset()
        self.init_counts(*startup_counts(self.rig))

    def loop(self, ex, measured: str = "response", hs: Harness | None = None):
        """The closed rig loop in C (the thin driver: generated harness + pneugen_step_counts)
        over an `ExcitationSeries`; hs: the rig side (default: the model file's valves);
        returns a `sim.loop.LoopResult`."""
        rig = self.rig
        hs = hs or loop_harness(rig, measured)
        _, valves, safe = layout(self.design)
        hl = C.CDLL(str(harness_library(hs)))
        fn = [C.cast(getattr(hl, f"pneugen_harness_{k}"), C.c_void_p) for k in ("sense", "advance")]
        exo = np.ascontiguousarray(exogenous(ex).T)
        n = exo.shape[0]
        h = np.ascontiguousarray(hs.initial_state(valves[safe]))
        w = np.zeros(max(hs.sense.sz_w(), hs.advance.sz_w()) + 1)
        iw = np.zeros(max(hs.sense.sz_iw(), hs.advance.sz_iw()) + 1, np.int32)
        rec = np.empty((n, 9))
        self.start()
        t0 = time.perf_counter()
        self.lib.pneugen_sil_loop(n, fn[0], fn[1], hs.size, h, np.zeros(hs.size), exo, iw, w, rec)
        return loop_result(rig, ex, rec, f"adaptive (C, {self.real})", valves, safe,
                           time.perf_counter() - t0)
