"""The rig loop: excitation -> plant -> measured channel -> estimator -> controller -> valves.

Every sample k (period dt = 1 / estimator sample rate):
  1. the measured channel m_k = ADC(x_k + n_k) (LVDT on the sprung mass) or ADC(y_k + n_k);
  2. the estimator step on m_k -> f_hat_k, valid_k;
  3. the controller step -> the pipe to open (oracle: on the true excitation frequency);
  4. the valves move toward it (linearly over valve_time, or at once), C_r = sum open C_j;
  5. the plant advances from t_k to t_k+1 (SDIRK3, `sim.plant`), C_r ramping within the step.

Modes: `adaptive`, `oracle`, `passive:<pipe>`, `passive:optimal` (C_r,opt), `scheduled` (the
scenario's [[loop.switch]] list). The closed loop is one CasADi function per sample (plant,
estimator, controller), evaluated with mapaccum over blocks; a run that leaves the valid height
range stops at the end of that block with a message and keeps what it computed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..control.laws import LoopLaw, loop_law, valve_targets
from ..control.observer import BaseMotionObserver
from ..estimators.excitation import MoveAwareEstimator
from ..estimators.windowed import CasadiOps, WindowedEstimator
from ..model import numeric as N
from ..model.rigfile import Rig
from .excitation import ExcitationSeries
from .plant import AssumptionReport, assumption_monitor, plant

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
                "stopped": self.stopped, "seconds": self.seconds}


def height_violation(rig: Rig, t, x, y) -> tuple[int | None, str | None]:
    """The first sample whose air-spring height z = z0 + x - y leaves the valid range of
    A_s(z), V_s(z), and the message the loop stops with (None, None when it never does)."""
    ch = rig.characteristic
    z = rig.z0 + np.asarray(x) - np.asarray(y)
    bad = (z < ch.z_min) | (z > ch.z_max) | ~np.isfinite(z)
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
        for name in ("t", "y", "x", "C_r", "pipe", "f_hat", "valid", "f_true", "healthy"):
            v = getattr(r, name)
            if v is not None:
                setattr(r, name, v[:k])
        r.pressures = r.pressures[:k]
    return r


def _measure(v, sens):
    """LVDT ADC in CasADi: clip to +-range and round to the LSB."""
    if sens.lvdt_bits <= 0:
        return v
    lsb = 2 * sens.lvdt_range / 2**sens.lvdt_bits
    q = ca.floor((v + sens.lvdt_range) / lsb + 0.5)
    return ca.fmin(ca.fmax(q, 0.0), 2**sens.lvdt_bits - 1) * lsb - sens.lvdt_range


def _measure_pressure(p_gauge, sens):
    """Pressure-gauge ADC in CasADi: 0 .. pressure_range, rounded to the LSB."""
    if sens.pressure_bits <= 0:
        return p_gauge
    lsb = sens.pressure_range / 2**sens.pressure_bits
    q = ca.floor(p_gauge / lsb + 0.5)
    return ca.fmin(ca.fmax(q, 0.0), 2**sens.pressure_bits - 1) * lsb


def closed_loop_step(rig: Rig, est: WindowedEstimator | MoveAwareEstimator, law: LoopLaw, measured: str,
                     oracle: bool, delay: int = 0, valve_time: float = 0.0,
                     observer: BaseMotionObserver | None = None, reference=(0.0, 0.0)
                     ) -> tuple[ca.Function, int]:
    """One sample of the closed loop as a CasADi Function.

    state = [xi (4), estimator state, law state, valve command delay line (delay), valve
    openings (n_pipes), base-motion observer state (with `observer`)]
    observer: measured = "response" only; the estimator then reads the observer's y_hat
    (`control.observer`) instead of the LVDT, through `est` = a MoveAwareEstimator (re-armed at
    every move); reference: (x, p_gauge) of the start-up reading
    inputs: y_k, yd_k, y_k+1, yd_k+1, noise_k, f_true_k
    outputs: state_next, (x_k, p_s, p_r, f_hat_k, valid_k, configuration acting at k, C_r at the
    step start, v_k, the law's health (1 for the paper law))
    """
    dt = 1.0 / est.cfg.sample_rate
    pl = plant(rig, dt)
    ne = len(est.initial_state())
    nc = len(law.state0)
    npipe = len(rig.pipes)
    no = observer.size if observer is not None else 0
    nx = 4 + ne + nc + delay + npipe + no
    X = ca.SX.sym("state", nx)
    y0, yd0, y1, yd1, nz, ftrue = (ca.SX.sym(n) for n in ("y0", "yd0", "y1", "yd1", "n", "f_true"))
    xi = X[0:4]
    es = X[4:4 + ne]
    cs = X[4 + ne:4 + ne + nc]
    line = X[4 + ne + nc:4 + ne + nc + delay]
    op = X[4 + ne + nc + delay:4 + ne + nc + delay + npipe]
    sens = rig.file.sensors
    lvdt = _measure(xi[0] + (nz if measured == "response" else 0.0), sens)
    m = lvdt if measured == "response" else _measure(y0 + nz, sens)
    p_meas = _measure_pressure(xi[2] - rig.file.rig.atmospheric_pressure, sens)
    if observer is not None:
        ob_u, m, _ = observer.update(X[nx - no:], lvdt, p_meas, ca.DM(list(reference)))
    if observer is not None:  # re-armed at moves: the configuration the observer last used
        es_next, outs = est.step([es[i] for i in range(ne)], m, X[nx - 1], CasadiOps)
    else:
        es_next, outs = est.step([es[i] for i in range(ne)], m, CasadiOps)
    f_hat, valid = outs[0], outs[1]
    if oracle:
        # the true frequency is NaN where the excitation has none (NaN > 0 is false)
        f_in, v_in = ftrue, ca.if_else(ftrue > 0.0, 1.0, 0.0)
    else:
        f_in, v_in = f_hat, valid
    cs_next, config, healthy = law.step(cs, f_in, v_in, lvdt, p_meas,
                                        ob_u if observer is not None else None)
    # the valves act on the command `delay` samples old
    acting = line[0] if delay else config
    line_next = [line[i] for i in range(1, delay)] + [config] if delay else []
    C = [p.restriction for p in rig.pipes]
    C_start = sum(op[j] * C[j] for j in range(npipe))
    rate = 1.0 if valve_time <= 0 else min(1.0, dt / valve_time)
    op_next = []
    for j, target in enumerate(valve_targets(law.valves, acting, npipe)):
        op_next.append(op[j] + ca.fmin(ca.fmax(target - op[j], -rate), rate))
    C_end = sum(op_next[j] * C[j] for j in range(npipe))
    xi_next = pl.step(xi, y0, yd0, y1, yd1, C_start, C_end)
    ob_next = [observer.predict(ob_u, acting)] if observer is not None else []
    state_next = ca.vertcat(xi_next, *es_next, cs_next, *line_next, *op_next, *ob_next)
    f = ca.Function("pneugen_loop_step", [X, y0, yd0, y1, yd1, nz, ftrue],
                    [state_next, ca.vertcat(xi[0], xi[2], xi[3], f_hat, valid, acting, C_start,
                                            xi[1], healthy)],
                    ["state", "y0", "yd0", "y1", "yd1", "noise", "f_true"],
                    ["state_next", "out"])
    return f, nx


def _block_function(f: ca.Function, nx: int, m: int) -> ca.Function:
    """m samples of the loop: (state, inputs (1 x m each)) -> (final state, outputs (9 x m))."""
    F = f.mapaccum(m)
    ins = [ca.MX.sym("x0", nx)] + [ca.MX.sym(f"u{i}", 1, m) for i in range(6)]
    states, outs = F(*ins)
    return ca.Function(f"loop_block_{m}", ins, [states[:, -1], outs])


def _initial_loop_state(rig, est, law: LoopLaw, pl, delay: int,
                        observer: BaseMotionObserver | None = None) -> np.ndarray:
    op = np.array([1.0 if law.valves[law.safe] & (1 << j) else 0.0
                   for j in range(len(rig.pipes))])
    ob = observer.initial_state() if observer is not None else []
    return np.concatenate([pl.x0, est.initial_state(), law.state0, np.full(delay, law.safe), op,
                           ob])


def loop_observer(design_rig: Rig, law: LoopLaw, measured: str, sample_rate: float
                  ) -> BaseMotionObserver | None:
    """The base-motion observer the estimator reads through: on the board's configuration
    (measured = "response") with [estimator] source = "observer", designed from the model file
    for the law's configurations; else None (the estimator reads the measured channel)."""
    if measured != "response" or design_rig.file.estimator.source != "observer":
        return None
    return BaseMotionObserver(design_rig, law.restrictions, design_rig.file.estimator,
                              sample_rate, law.safe)


def controller_reference(rig: Rig) -> tuple[float, float]:
    """(x, p_gauge) of the quantised start-up reading (what the firmware's observer references)."""
    from ..identify.mass import reading_from_counts, startup_counts

    p, z = reading_from_counts(rig, *startup_counts(rig))
    return z - rig.z0, p


def run_closed(rig: Rig, ex: ExcitationSeries, measured: str, oracle: bool,
               controller_rig: Rig | None = None, progress=None, law: str | None = None,
               design_rig: Rig | None = None) -> LoopResult:
    """Adaptive (estimator-driven) or oracle loop over the whole excitation. law: "paper" or
    "transient" (default: the controller rig's [controller] law); design_rig: the model file the
    transient law was generated from (default the controller's rig)."""
    t0 = time.perf_counter()
    est = WindowedEstimator(rig.estimator)
    crig = controller_rig or rig
    cfg = crig.file.controller
    ref = controller_reference(rig)
    lw = loop_law(crig, est.cfg.sample_rate, law, reference=ref, design_rig=design_rig)
    delay = int(round(cfg.valve_delay * est.cfg.sample_rate))
    pl = plant(rig, 1.0 / est.cfg.sample_rate)
    ob = None if oracle else loop_observer(design_rig or crig, lw, measured, est.cfg.sample_rate)
    if ob is not None:
        est = MoveAwareEstimator(rig.estimator, lw.safe)
    f, nx = closed_loop_step(rig, est, lw, measured, oracle, delay, cfg.valve_time, ob, ref)
    n = len(ex.t)
    out = np.empty((9, n))  # x, p_s, p_r, f_hat, valid, pipe, C0, v, healthy
    state = _initial_loop_state(rig, est, lw, pl, delay, ob)
    stopped = None
    blk = _block_function(f, nx, BLOCK)
    y_next = np.append(ex.y[1:], ex.y[-1])
    yd_next = np.append(ex.yd[1:], ex.yd[-1])
    ftrue = np.where(np.isfinite(ex.f_true), ex.f_true, np.nan)
    last = n
    for i0 in range(0, n, BLOCK):
        i1 = min(i0 + BLOCK, n)
        m = i1 - i0
        F = blk if m == BLOCK else _block_function(f, nx, m)
        fin, o = F(state, ex.y[None, i0:i1], ex.yd[None, i0:i1], y_next[None, i0:i1],
                   yd_next[None, i0:i1], ex.noise[None, i0:i1], ftrue[None, i0:i1])
        state = np.array(fin).ravel()
        out[:, i0:i1] = np.array(o)
        if progress:
            progress(i1 / n)
        k, msg = height_violation(rig, ex.t[i0:i1], out[0, i0:i1], ex.y[i0:i1])
        if k is not None:
            last, stopped = i0 + k, msg
            break
    x = out[0]
    xi_all = np.column_stack([out[0], out[7], out[1], out[2]])
    outs = {"f_hat": out[3], "valid": out[4], "pipe": out[5], "C0": out[6]}
    sl = slice(0, last)
    res = LoopResult(mode="oracle" if oracle else "adaptive", t=ex.t[sl], y=ex.y[sl], x=x[sl],
                     pressures=xi_all[sl, 2:4], C_r=outs["C0"][sl],
                     pipe=outs["pipe"][sl].astype(int), f_hat=outs["f_hat"][sl],
                     valid=outs["valid"][sl] > 0.5, f_true=ex.f_true[sl],
                     seconds=time.perf_counter() - t0, stopped=stopped, v=xi_all[sl, 1],
                     healthy=out[8, sl] > 0.5)
    res.assumptions = assumption_monitor(rig, res.t, xi_all[sl], res.y, res.C_r,
                                         _diameters(rig, res.pipe))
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
    F = pl.step.mapaccum(BLOCK)
    xi = np.empty((n, 4))
    xi[0] = pl.x0
    stopped = None
    last = n
    y_next = np.append(ex.y[1:], ex.y[-1])
    yd_next = np.append(ex.yd[1:], ex.yd[-1])
    C_next = np.append(C_r[1:], C_r[-1])
    state = pl.x0
    for i0 in range(0, n - 1, BLOCK):
        i1 = min(i0 + BLOCK, n - 1)
        m = i1 - i0
        Fm = F if m == BLOCK else pl.step.mapaccum(m)
        res = np.array(Fm(state, ex.y[None, i0:i1], ex.yd[None, i0:i1], y_next[None, i0:i1],
                          yd_next[None, i0:i1], C_r[None, i0:i1], C_next[None, i0:i1])).T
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
    r.assumptions = assumption_monitor(rig, r.t, xi[sl], r.y, r.C_r, _diameters(rig, r.pipe))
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
