"""The rig side of one sample, defined once: sensors (ADC counts), the valves (command delay
line, travel), C_r and the plant step, as CasADi Functions built from the symbolic plant.

State h = [xi (x, v, p_s, p_r, then an inertive pipe's mdot, p_m: `model.plant.state_size`), the valve masks in flight (`delay` samples), the valve
openings (n_pipes, 0..1)]; exogenous inputs per sample exo = [y_k, yd_k, y_k+1, yd_k+1, n_k].

    sense(h, exo) -> counts [measured channel, LVDT, spring gauge pressure]
    advance(h, exo, mask) -> (h_next, [C_r at the step start, the acting mask])

Sample k: the ADC reads the state at t_k (`sense`); the controller answers with a valve mask;
the valves act on the mask `delay` samples old, each opening moves toward its target by at most
dt / travel, C_r = sum of open C_j ramps over the step, and the plant advances to t_k+1
(SDIRK3, `sim.plant`). The Python loop inlines these Functions (`sim.loop`), the SIL build
generates them to double C (`codegen.build`), the PIL host evaluates them (`run_loop`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.plant import state_size
from ..model.rigfile import Rig
from .native import native
from .plant import NATIVE_MIN_WORK, plant
from ..model.sensors import lvdt_adc, pressure_adc

N_EXO = 5
N_COUNTS = 3


@dataclass(frozen=True)
class Harness:
    rig: Rig
    dt: float
    delay: int  # valve command delay, samples (the plant's: `[loop] plant_valve_delay`)
    n_pipes: int
    sense: ca.Function  # (h, exo) -> counts (3)
    advance: ca.Function  # (h, exo, mask) -> (h_next, [C_start, acting mask])

    @property
    def size(self) -> int:
        return state_size(self.rig) + self.delay + self.n_pipes

    def initial_state(self, safe_mask: int) -> np.ndarray:
        """At rest at the operating point, the safe valves open and in flight."""
        op = [1.0 if safe_mask & (1 << j) else 0.0 for j in range(self.n_pipes)]
        return np.concatenate([plant(self.rig, self.dt).x0, np.full(self.delay, float(safe_mask)),
                               op])


def _sense(rig: Rig, h, exo, measured: str):
    """The three ADC channels of the state (the ADC formula is `model.sensors.Adc.counts`)."""
    s = rig.file.sensors
    la, pa = lvdt_adc(s), pressure_adc(s)
    noise = exo[4]
    lvdt = la.counts(h[0] + (noise if measured == "response" else 0.0), ca.floor, ca.fmin, ca.fmax)
    meas = lvdt if measured == "response" else la.counts(exo[0] + noise, ca.floor, ca.fmin,
                                                         ca.fmax)
    p = pa.counts(h[2] - rig.file.rig.atmospheric_pressure, ca.floor, ca.fmin, ca.fmax)
    return ca.vertcat(meas, lvdt, p)


def _advance(rig: Rig, dt: float, delay: int, travel: float, h, exo, mask):
    n, nx = len(rig.pipes), state_size(rig)
    xi, line, op = h[0:nx], h[nx:nx + delay], h[nx + delay:nx + delay + n]
    acting = line[0] if delay else mask
    line_next = [line[i] for i in range(1, delay)] + [mask] if delay else []
    C = [p.restriction for p in rig.pipes]
    C_start = sum(op[j] * C[j] for j in range(n))
    rate = 1.0 if travel <= 0 else min(1.0, dt / travel)
    op_next = []
    for j in range(n):
        target = ca.fmod(ca.floor(acting / 2**j), 2.0)  # bit j of the mask
        op_next.append(op[j] + ca.fmin(ca.fmax(target - op[j], -rate), rate))
    C_end = sum(op_next[j] * C[j] for j in range(n))
    if rig.physical:  # the openings themselves (`sim.plant.valve_inputs`), C_r for the record
        w0, w1 = ca.vertcat(*[op[j] for j in range(n)], 0.0), ca.vertcat(*op_next, 0.0)
    else:
        w0, w1 = C_start, C_end
    xi_next = plant(rig, dt).step(xi, exo[0], exo[1], exo[2], exo[3], w0, w1)
    return ca.vertcat(xi_next, *line_next, *op_next), ca.vertcat(C_start, acting)


@functools.lru_cache(maxsize=32)
def _build(rig: Rig, dt: float, delay: int, travel: float, measured: str) -> Harness:
    n = len(rig.pipes)
    h = ca.SX.sym("h", state_size(rig) + delay + n)
    exo = ca.SX.sym("exo", N_EXO)
    mask = ca.SX.sym("mask")
    sense = ca.Function("pneugen_harness_sense", [h, exo], [_sense(rig, h, exo, measured)],
                        ["h", "exo"], ["counts"])
    hn, diag = _advance(rig, dt, delay, travel, h, exo, mask)
    advance = ca.Function("pneugen_harness_advance", [h, exo, mask], [hn, diag],
                          ["h", "exo", "mask"], ["h_next", "diag"])
    return Harness(rig, dt, delay, n, sense, advance)


def harness(rig: Rig, dt: float, delay: int, travel: float = 0.0,
            measured: str = "response") -> Harness:
    """The rig side of `rig` at period dt (s): valve delay in samples, travel (s), the
    estimator's channel ("response": the LVDT on the sprung mass; "excitation": the base)."""
    if measured not in ("response", "excitation"):
        raise ValueError(f"measured = {measured!r}")
    return _build(rig, float(dt), int(delay), float(travel), measured)


def exogenous(ex) -> np.ndarray:
    """(5, n): per sample y_k, yd_k, y_k+1, yd_k+1, noise_k of an `ExcitationSeries` (the last
    sample holds the excitation)."""
    y_next = np.append(ex.y[1:], ex.y[-1])
    yd_next = np.append(ex.yd[1:], ex.yd[-1])
    return np.vstack([ex.y, ex.yd, y_next, yd_next, np.asarray(ex.noise, float)])


REC = ("x", "v", "p_s", "p_r", "C_r", "mask", "f_hat", "valid", "healthy")


def _advance_runner(hs: Harness, n: int) -> ca.Function:
    """The rig's advance for a run of n samples: a physical rig's (its implicit flow laws, a
    few hundred thousand VM instructions per sample) compiled to C when the run repays it
    (`sim.native`, the same operations: round-off), else CasADi's virtual machine."""
    if hs.rig.physical and n * hs.advance.n_instructions() >= NATIVE_MIN_WORK:
        return native(hs.advance) or hs.advance
    return hs.advance


@dataclass
class Overridden:
    """A controller of `run_loop` whose valves are driven to `mask` at the samples in `at`, as
    the firmware drives the safe valves during a fault and its recovery (firmware/src/app.c),
    the faults aside. As app.c, it tells the controller every sample which mask it drove
    (`valves_applied`) and, on a sample that follows an overridden one (app.c: recovering),
    announces the mask before the step (`valves_expected`); report=False: neither (the firmware
    before pneugen_valves_applied)."""

    controller: object
    at: object  # sample indices (a range, a set)
    mask: int
    report: bool = True
    k: int = 0

    def step(self, counts):
        over = self.k in self.at
        if self.report and over and self.k - 1 in self.at:
            self.controller.valves_expected(self.mask)
        cmd, f_hat, valid, healthy = self.controller.step(counts)
        driven = self.mask if over else cmd
        if self.report:
            self.controller.valves_applied(driven)
        self.k += 1
        return driven, f_hat, valid, healthy


def run_loop(hs: Harness, controller, ex, safe_mask: int, stop=None) -> np.ndarray:
    """The generic closed loop, one sample at a time: h -> sense -> counts -> controller.step
    -> valve mask -> advance -> h_next, for any controller with `step(counts) -> (mask, f_hat,
    valid, healthy)` (Python, the C library, the firmware in QEMU). stop(k, h): True ends the
    run before sample k. Returns (m, 9) records (`REC`), the layout of the C driver's."""
    exo = exogenous(ex)
    n = exo.shape[1]
    h = hs.initial_state(safe_mask)
    q, hn, diag, e, mask = np.zeros(N_COUNTS), np.zeros(hs.size), np.zeros(2), np.zeros(N_EXO), \
        np.zeros(1)
    sb, sense = hs.sense.buffer()
    ab, advance = _advance_runner(hs, n).buffer()
    for buf, args in ((sb, (h, e)), (ab, (h, e, mask))):
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
    sb.set_res(0, memoryview(q))
    ab.set_res(0, memoryview(hn))
    ab.set_res(1, memoryview(diag))
    rec = np.empty((n, len(REC)))
    for k in range(n):
        if stop is not None and stop(k, h):
            return rec[:k]
        e[:] = exo[:, k]
        sense()
        mask[0], f_hat, valid, healthy = controller.step(q)
        advance()
        rec[k] = (*h[:4], diag[0], diag[1], f_hat, valid, healthy)
        h[:] = hn
    return rec
