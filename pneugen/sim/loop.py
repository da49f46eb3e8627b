"""The rig loop: excitation -> plant -> measured channel -> estimator -> controller -> valves.

Every sample k (period dt = 1 / estimator sample rate):
  1. the measured channel m_k = ADC(x_k + n_k) (LVDT on the sprung mass) or ADC(y_k + n_k);
  2. the estimator step on m_k -> f_hat_k, valid_k;
  3. the controller step -> the pipe to open (oracle: on the true excitation frequency);
  4. the valves move toward it (linearly over [valves] travel, or at once), C_r = sum open C_j;
  5. the plant advances from t_k to t_k+1 (SDIRK3, `sim.plant`), C_r ramping within the step.

Modes: `adaptive`, `oracle`, `passive:<pipe>`, `passive:optimal` (C_r,opt), `scheduled` (the
scenario's [[loop.switch]] list). The closed loop is one CasADi function per sample (plant,
estimator, controller), evaluated with mapaccum over blocks; a run that leaves the valid height
range stops at the end of that block with a message and keeps what it computed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..config.timing import Timing, samples
from ..control.board import BoardFront
from ..control.laws import LoopLaw, loop_law
from ..estimators.windowed import CasadiOps, WindowedEstimator
from ..identify.mass import reading_from_counts, startup_counts
from ..model import numeric as N
from ..model.bellows import time_on_stops
from ..model.rigfile import Rig, check_static_reading
from .excitation import ExcitationSeries
from .harness import REC, Harness, exogenous, harness
from .plant import AssumptionReport, assumption_monitor, plant, valve_inputs
from ..model.sensors import lvdt_adc, pressure_adc

BLOCK = 5000


@dataclass
class LoopResult:
    mode: str
    t: np.ndarray
    y: np.ndarray
    x: np.ndarray
    pressures: np.ndarray  # (n, 2) absolute p_s, p_r
    C_r: np.ndarray
    pipe: np.ndarray  # index of the commanded pipe (-1: a fixed restriction, e.g. C_r,opt)
    f_hat: np.ndarray | None
    valid: np.ndarray | None
    f_true: np.ndarray
    seconds: float
    stopped: str | None = None
    assumptions: AssumptionReport | None = None
    notes: list = field(default_factory=list)
    v: np.ndarray | None = None  # sprung-mass velocity, m/s
    healthy: np.ndarray | None = None  # transient law: the observer is trusted (per sample)
    stop_time: float = 0.0  # s with the height outside the valid range (on a bump stop)

    def states(self) -> np.ndarray:
        """(n, 4): x, v, p_s, p_r."""
        return np.column_stack([self.x, self.v, self.pressures])

    def switch_times(self) -> list[float]:
        k = np.flatnonzero(np.diff(self.pipe) != 0) + 1
        return [float(self.t[i]) for i in k]

    def wrong_side_time(self, want: np.ndarray | None, t_from: float = 0.0) -> float | None:
        """Time during which the open pipe differs from `want` (the pipe the rule picks for the
        true frequency, per sample; None where the excitation has no single frequency)."""
        if want is None or self.pipe.min() < 0:
            return None
        n = len(self.t)
        sel = (self.t >= t_from) & (want[:n] >= 0)
        return float(np.count_nonzero(self.pipe[sel] != want[:n][sel]) * (self.t[1] - self.t[0]))

    def summary(self, settle_time: float, want: np.ndarray | None) -> dict:
        """The `pneugen simulate --json` entry: rms and peak of x after settle_time."""
        sel = self.t >= settle_time
        x = self.x[sel]
        return {"rms_x": float(np.sqrt(np.mean(x**2))) if x.size else float("nan"),
                "peak_x": float(np.max(np.abs(x))) if x.size else float("nan"),
                "switches": len(self.switch_times()), "switch_times": self.switch_times(),
                "wrong_side_time": self.wrong_side_time(want),
                "stopped": self.stopped, "stop_time": self.stop_time, "seconds": self.seconds}


def height_violation(rig: Rig, t, x, y) -> tuple[int | None, str | None]:
    """The first sample whose air-spring height z = z0 + x - y leaves the valid range of
    A_s(z), V_s(z), and the message the loop stops with (None, None when it never does). With
    bump stops ([air_spring] stop_stiffness > 0) only a non-finite height stops the run."""
    ch = rig.characteristic
    z = rig.z0 + np.asarray(x) - np.asarray(y)
    bad = ~np.isfinite(z)
    if rig.file.air_spring.stop_stiffness <= 0:  # bump stops: the run goes on (time_on_stops)
        bad = bad | (z < ch.z_min) | (z > ch.z_max)
    if not np.any(bad):
        return None, None
    k = int(np.argmax(bad))
    return k, (f"stopped at t = {t[k]:.3f} s: the air-spring height z = {z[k] * 1e3:.1f} mm "
               f"left the valid range [{ch.z_min * 1e3:.1f}, {ch.z_max * 1e3:.1f}] mm of "
               f"A_s(z), V_s(z)")


def truncate_at_height_limit(rig: Rig, r: "LoopResult") -> "LoopResult":
    """Cut a loop result where the height left the valid range (the C and PIL loops)."""
    k, msg = height_violation(rig, r.t, r.x, r.y)
    if k is not None:
        r.stopped = msg
        for name in ("t", "y", "x", "C_r", "pipe", "f_hat", "valid", "f_true", "healthy", "v"):
            v = getattr(r, name)
            if v is not None:
                setattr(r, name, v[:k])
        r.pressures = r.pressures[:k]
    r.stop_time = time_on_stops(rig, r.t, r.x, r.y)
    return r


def config_masks(law: LoopLaw, config):
    """The valve mask of a (symbolic) configuration index."""
    return sum(ca.if_else(config == k, float(m), 0.0) for k, m in enumerate(law.valves))


def python_controller(rig: Rig, est: WindowedEstimator, law: LoopLaw, oracle: bool,
                      front: BoardFront | None = None, reference=(0.0, 0.0)
                      ) -> tuple[ca.Function, int]:
    """The Python controller behind the counts interface: (state, counts [measured, LVDT,
    pressure], f_true, applied) -> (state_next, [valve mask, f_hat, valid, configuration,
    healthy]). Counts -> SI is `model.sensors.Adc.to_si` (the C API's constants come from it
    too). front: the board's front end (`control.board`: the estimate from the base-motion
    observer on the LVDT and the pressure, against the start-up `reference`) instead of `est`
    on the measured channel, or (built with estimate=False) the observer alone for a law that
    shares it, `est` on the measured channel. applied: the valve mask driven at this sample
    (-1: the command, as the mask out; the firmware's safe valves during a fault): the front
    end's configuration tracking and the transient law's command state follow it; the outputs
    do not depend on it (the C API: pneugen_valves_applied)."""
    ne = ((front.size if front is not None else 0)
          + (est.layout.size if front is None or front.est is None else 0))
    nc = len(law.state0)
    X = ca.SX.sym("ctl", ne + nc)
    q = ca.SX.sym("counts", 3)
    ftrue, applied = ca.SX.sym("f_true"), ca.SX.sym("applied")
    sens = rig.file.sensors
    la, pa = lvdt_adc(sens), pressure_adc(sens)
    m, lvdt = la.to_si(q[0], ca.if_else), la.to_si(q[1], ca.if_else)
    p_meas = pa.to_si(q[2], ca.if_else)
    check = None
    if front is None or front.est is None:
        n_est = est.layout.size
        es_next, outs = est.step([X[i] for i in range(n_est)], m, CasadiOps)
        f_hat, valid, shared = outs[0], outs[1], None
    if front is not None:  # with the estimate, or the observer alone for the law
        ctx, f_e, v_e = front.sense(X[n_est if front.est is None else 0:ne], lvdt, p_meas,
                                    reference)
        if front.est is not None:
            f_hat, valid = f_e, v_e
        shared = front.shared(ctx)
        check = None if oracle else front.lvdt_check(ctx)
    if oracle:
        # the true frequency is NaN where the excitation has none (NaN > 0 is false)
        f_in, v_in = ftrue, ca.if_else(ftrue > 0.0, 1.0, 0.0)
    else:
        f_in, v_in = f_hat, valid
    cs_next, config, healthy = law.step(X[ne:], f_in, v_in, lvdt, p_meas, shared, applied,
                                        check)
    out = ca.vertcat(config_masks(law, config), f_hat, valid, config, healthy)
    if front is None:
        fr_next = ca.vertcat(*es_next)
    elif front.est is None:
        fr_next = ca.vertcat(*es_next, front.commit(X[n_est:ne], ctx, config, applied))
    else:
        fr_next = front.commit(X[:ne], ctx, config, applied)
    f = ca.Function("pneugen_python_controller", [X, q, ftrue, applied],
                    [ca.vertcat(fr_next, cs_next), out],
                    ["state", "counts", "f_true", "applied"], ["state_next", "out"])
    return f, ne + nc


def c_rig(rig: Rig, measured: str) -> Rig:
    """The model the generated C is built from to run this loop as the Python loop does
    (`python_controller`): the model file's where the loop measures the response (the board;
    with [estimator] source = "observer" the C runs the board front end, `control.board`);
    where it measures the excitation (a rig with an actuator LVDT) the Python estimator reads
    that channel directly (`board_front` is None), and so does the C: source = "direct"."""
    if measured == "response" or rig.file.estimator.source == "direct":
        return rig
    return rig.with_estimator(source="direct")


def board_front(design_rig: Rig, law: LoopLaw, measured: str | None) -> BoardFront | None:
    """The board's front end where the loop measures the response (the board's configuration)
    and [estimator] source = "observer": the base-motion observer of the model file's rig for
    the law's configurations; else None (the estimator reads the measured channel)."""
    if measured != "response" or design_rig.file.estimator.source != "observer":
        return None
    return BoardFront(design_rig, law.restrictions, law.safe, design_rig.file.estimator,
                      Timing.of(design_rig).valve_delay, law.valves)


class PythonCounts:
    """The Python controller (`python_controller`) one sample at a time: the controller
    interface of `sim.harness.run_loop`, step(counts) -> (mask, f_hat, valid, healthy), and as
    the C API: valves_applied(mask), the valves were driven with another mask at that sample
    (the sample's state update again, from the same inputs: pneugen_valves_applied), and
    valves_expected(mask), the next sample's update made with it at once
    (pneugen_valves_expected)."""

    def __init__(self, rig: Rig, oracle: bool = False, controller_rig: Rig | None = None,
                 law: str | None = None, design_rig: Rig | None = None,
                 measured: str | None = None):
        self.est = WindowedEstimator(rig.estimator)
        crig = controller_rig or rig
        ref = controller_reference(rig)
        self.law = loop_law(crig, self.est.cfg.sample_rate, law, reference=ref,
                            design_rig=design_rig)
        self.front = None if oracle else board_front(design_rig or crig, self.law, measured)
        if self.front is None and self.law.shared:
            # the law shares the base-motion observer: the observer alone (its estimator reads
            # the measured channel, or the oracle the true frequency)
            r = design_rig or crig
            self.front = BoardFront(r, self.law.restrictions, self.law.safe, r.file.estimator,
                                    Timing.of(r).valve_delay, self.law.valves, estimate=False)
        self.f, self.size = python_controller(rig, self.est, self.law, oracle, self.front, ref)
        self.state = self.initial_state()
        self.f_true = math.nan
        self._expected = None
        self._last = None  # [state before, counts, f_true, command mask, mask the update used]

    def initial_state(self) -> np.ndarray:
        parts = [] if self.front is None else [self.front.initial_state()]
        if self.front is None or self.front.est is None:
            parts.insert(0, self.est.initial_state())
        return np.concatenate([*parts, self.law.state0])

    def step(self, counts) -> tuple[int, float, bool, float]:
        before, a = self.state, self._expected
        st, out = self.f(before, counts, self.f_true, -1.0 if a is None else float(a))
        self.state = np.array(st).ravel()
        o = np.array(out).ravel()
        self._last = [before, np.array(counts, float), self.f_true, int(o[0]),
                      int(o[0]) if a is None else a]
        self._expected = None
        return int(o[0]), float(o[1]), bool(o[2] > 0.5), float(o[4])

    def valves_applied(self, mask: int) -> int:
        """The valves were driven with `mask` at the last step: where the update was made with
        another configuration, it is made again with this one (0; 1: `mask` is no
        configuration, the command stands; 2: no step yet)."""
        known = int(mask) in self.law.valves
        if self._last is None:
            return 2 if known else 1
        before, counts, f_true, cmd, used = self._last
        at = int(mask) if known else cmd
        if at != used:
            self.state = np.array(self.f(before, counts, f_true, float(at))[0]).ravel()
            self._last[4] = at
        return 0 if known else 1

    def valves_expected(self, mask: int) -> int:
        """The next step's valves, known before it (0; 1: no configuration, ignored)."""
        if int(mask) not in self.law.valves:
            return 1
        self._expected = int(mask)
        return 0


def closed_loop_step(hs: Harness, ctl: ca.Function, nctl: int, law: LoopLaw
                     ) -> tuple[ca.Function, int]:
    """One sample of the closed loop as a CasADi Function: harness.sense -> counts ->
    controller -> valve mask -> harness.advance (the Functions inlined).

    state = [harness state h, controller state]
    inputs: y_k, yd_k, y_k+1, yd_k+1, noise_k, f_true_k
    outputs: state_next, the record of sample k (`sim.harness.REC`: x, v, p_s, p_r, C_r at the
    step start, the acting mask, f_hat, valid, the law's health (1 for the paper law))
    """
    nh = hs.size
    X = ca.SX.sym("state", nh + nctl)
    u = [ca.SX.sym(n) for n in ("y0", "yd0", "y1", "yd1", "n", "f_true")]
    h, cs, exo = X[:nh], X[nh:], ca.vertcat(*u[:5])
    counts = hs.sense(h, exo)
    cs_next, out = ctl(cs, counts, u[5], -1.0)  # the valves follow the command
    h_next, diag = hs.advance(h, exo, out[0])
    f = ca.Function("pneugen_loop_step", [X, *u],
                    [ca.vertcat(h_next, cs_next), ca.vertcat(h[0:4], diag, out[1], out[2], out[4])],
                    ["state", "y0", "yd0", "y1", "yd1", "noise", "f_true"],
                    ["state_next", "out"])
    return f, nh + nctl


def _block_function(f: ca.Function, nx: int, m: int) -> ca.Function:
    """m samples of the loop: (state, inputs (1 x m each)) -> (final state, outputs (9 x m))."""
    F = f.mapaccum(m)
    ins = [ca.MX.sym("x0", nx)] + [ca.MX.sym(f"u{i}", 1, m) for i in range(6)]
    states, outs = F(*ins)
    return ca.Function(f"loop_block_{m}", ins, [states[:, -1], outs])


def loop_harness(rig: Rig, measured: str, plant_delay: float | None = None) -> Harness:
    """The rig side of the loop: the rig file's valves (travel; delay, unless the plant's own
    `plant_delay`, s, is given) at the estimator's rate."""
    fs = rig.estimator.sample_rate
    delay = Timing.of(rig).valve_delay if plant_delay is None else samples(plant_delay, fs)
    return harness(rig, 1.0 / fs, delay, rig.file.valves.travel, measured)


def loop_result(rig: Rig, ex: ExcitationSeries, rec: np.ndarray, mode: str, valves: list,
                safe: int, seconds: float) -> LoopResult:
    """A `LoopResult` from the records of `sim.harness.run_loop` or the C driver (cut where
    the height left its valid range); the acting mask read back as its configuration."""
    m = len(rec)
    pipe = np.full(m, safe, int)
    for k, v in reversed(list(enumerate(valves))):
        pipe[rec[:, 5] == v] = k
    r = LoopResult(mode=mode, t=ex.t[:m], y=ex.y[:m], x=rec[:, 0], pressures=rec[:, 2:4],
                   C_r=rec[:, 4], pipe=pipe, f_hat=rec[:, 6], valid=rec[:, 7] > 0.5,
                   f_true=ex.f_true[:m], seconds=seconds, v=rec[:, 1], healthy=rec[:, 8] > 0.5)
    return truncate_at_height_limit(rig, r)


def controller_reference(rig: Rig) -> tuple[float, float]:
    """(x, p_gauge) of the quantised start-up reading (what the firmware's observer references)."""
    p, z = reading_from_counts(rig, *startup_counts(rig))
    return z - rig.z0, p


def run_closed(rig: Rig, ex: ExcitationSeries, measured: str, oracle: bool,
               controller_rig: Rig | None = None, progress=None, law: str | None = None,
               design_rig: Rig | None = None, plant_delay: float | None = None) -> LoopResult:
    """Adaptive (estimator-driven) or oracle loop over the whole excitation. law: "paper" or
    "transient" (default: the controller rig's [controller] law); design_rig: the model file the
    transient law was generated from (default the controller's rig); plant_delay: the plant's
    valve delay, s (default the rig file's [valves] delay)."""
    t0 = time.perf_counter()
    check_static_reading(controller_rig or rig)  # the board reads its mass at power-on
    pc = PythonCounts(rig, oracle, controller_rig, law, design_rig, measured)
    lw = pc.law
    hs = loop_harness(rig, measured, plant_delay)
    f, nx = closed_loop_step(hs, pc.f, pc.size, lw)
    exo = exogenous(ex)
    n = exo.shape[1]
    rec = np.empty((len(REC), n))
    state = np.concatenate([hs.initial_state(lw.valves[lw.safe]), pc.initial_state()])
    blk = _block_function(f, nx, BLOCK)
    ftrue = np.where(np.isfinite(ex.f_true), ex.f_true, np.nan)
    last = n
    for i0 in range(0, n, BLOCK):
        i1 = min(i0 + BLOCK, n)
        F = blk if i1 - i0 == BLOCK else _block_function(f, nx, i1 - i0)
        fin, o = F(state, *(exo[j, None, i0:i1] for j in range(5)), ftrue[None, i0:i1])
        state = np.array(fin).ravel()
        rec[:, i0:i1] = np.array(o)
        if progress:
            progress(i1 / n)
        if height_violation(rig, ex.t[i0:i1], rec[0, i0:i1], ex.y[i0:i1])[0] is not None:
            last = i1  # stop at the end of this block (`loop_result` cuts at the sample)
            break
    res = loop_result(rig, ex, rec[:, :last].T, "oracle" if oracle else "adaptive", lw.valves,
                      lw.safe, time.perf_counter() - t0)
    res.assumptions = assumption_monitor(rig, res.t, res.states(), res.y, res.C_r,
                                         _diameters(rig, res.pipe), res.pipe)
    return res


def _diameters(rig: Rig, pipe: np.ndarray) -> np.ndarray | None:
    d = [p.diameter for p in rig.pipes]
    if all(v is None for v in d):
        return None
    arr = np.array([np.nan if v is None else v for v in d])
    return np.where((pipe >= 0) & (pipe < len(d)), arr[np.clip(pipe, 0, len(d) - 1)], np.nan)


def run_fixed(rig: Rig, ex: ExcitationSeries, C_r: np.ndarray, pipe: np.ndarray,
              mode: str) -> LoopResult:
    """Passive or scheduled run: the restriction is given per sample."""
    t0 = time.perf_counter()
    est_rate = rig.estimator.sample_rate
    pl = plant(rig, 1.0 / est_rate)
    n = len(ex.t)
    step = pl.runner(n - 1)  # compiled to C for a long run (`sim.native`)
    F = step.mapaccum(BLOCK)
    xi = np.empty((n, pl.nx))
    xi[0] = pl.x0
    stopped = None
    last = n
    y_next = np.append(ex.y[1:], ex.y[-1])
    yd_next = np.append(ex.yd[1:], ex.yd[-1])
    W = valve_inputs(rig, C_r, pipe).T
    W_next = np.column_stack([W[:, 1:], W[:, -1:]])
    state = pl.x0
    for i0 in range(0, n - 1, BLOCK):
        i1 = min(i0 + BLOCK, n - 1)
        m = i1 - i0
        Fm = F if m == BLOCK else step.mapaccum(m)
        res = np.array(Fm(state, ex.y[None, i0:i1], ex.yd[None, i0:i1], y_next[None, i0:i1],
                          yd_next[None, i0:i1], W[:, i0:i1], W_next[:, i0:i1])).T
        xi[i0 + 1:i1 + 1] = res
        state = res[-1]
        k, msg = height_violation(rig, ex.t[i0 + 1:i1 + 1], xi[i0 + 1:i1 + 1, 0],
                                  ex.y[i0 + 1:i1 + 1])
        if k is not None:
            last, stopped = i0 + 1 + k, msg
            break
    sl = slice(0, last)
    r = LoopResult(mode=mode, t=ex.t[sl], y=ex.y[sl], x=xi[sl, 0], pressures=xi[sl, 2:4],
                   C_r=C_r[sl], pipe=pipe[sl], f_hat=None, valid=None, f_true=ex.f_true[sl],
                   seconds=time.perf_counter() - t0, stopped=stopped, v=xi[sl, 1])
    r.assumptions = assumption_monitor(rig, r.t, xi[sl], r.y, r.C_r, _diameters(rig, r.pipe),
                                       r.pipe)
    r.stop_time = time_on_stops(rig, r.t, r.x, r.y)
    return r


def fixed_schedule(rig: Rig, n: int, t: np.ndarray, mode: str, switches=(), initial: int = 0):
    """(C_r, pipe) arrays for passive:<pipe>, passive:optimal and scheduled modes."""
    if mode == "passive:optimal":
        return np.full(n, N.value(rig, "Cr_opt")), np.full(n, -1)
    if mode.startswith("passive:"):
        k = [p.name for p in rig.pipes].index(mode.split(":", 1)[1])
        return np.full(n, rig.pipes[k].restriction), np.full(n, k)
    pipe = np.full(n, initial)
    for sw in sorted(switches, key=lambda s: s.time):
        k = [p.name for p in rig.pipes].index(sw.pipe)
        pipe[t >= sw.time] = k
    C = np.array([p.restriction for p in rig.pipes])[pipe]
    return C, pipe
