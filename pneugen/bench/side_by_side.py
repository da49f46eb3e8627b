"""Table 2 and the responses of Figs. 8-10 on several plants side by side (issue 14, item 5):
the paper's laminar connection, the physical one (valve + tube per line), a calibrated one.

Every plant runs the same five switches of Table 2, each a switch of the valves at a known
instant, without the estimator (its delay moves the instant of a switch, not the decay after it):

  Fig. 10(a), 10(b)   the scenario's scheduled switch (t = 2 s) at one pipe's resonance;
  Fig. 9              the chirp, the pipe the paper's rule picks for the TRUE frequency
                      (narrow -> wide where the chirp crosses f_tr, t = 44.8 s);
  Fig. 8              the piecewise signal, the rule's pipe for the true frequency (narrow ->
                      wide at 10 s, wide -> narrow at 20 s).

Delay: the time from the switch until |x - x_ss| stays below 5 % of the new steady amplitude
(`sim.transients.THRESHOLD`). x_ss, the new configuration's steady response to the excitation:

  laminar plant    the linear model's (quasi-)steady response (`sim.transients.analyse_switch`;
                   when the run does not settle, the slowest free mode's estimate);
  physical plants  from the simulation: for a tone, the periodic fit of x over the last 3 s of
                   the segment (`delay_periodic`); for the chirp, the same plant kept in the new
                   configuration from t = 0 (`delay_after`); when the deviation has not settled
                   2 s before the segment ends, its envelope's decay extrapolated.

A plant's damping ratio grows with amplitude on the wide line and falls on the narrow one, so
no linear model gives x_ss there; the simulated reference needs no model.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

import casadi as ca

from ..control.switching import SwitchingController
from ..model.bellows import time_on_stops
from ..model.plant import (equilibrium, inertive_pipes, physical_plant_expressions,
                            plant_expressions)
from ..model.rigfile import Rig
from ..sim.excitation import ExcitationSeries, build_excitation
from ..sim.loop import LoopResult, fixed_schedule
from ..sim.plant import assumption_monitor, valve_inputs
from ..sim.scenario import Scenario, load_scenario, resolve_frequency
from ..sim.transients import (PAPER_TABLE2, THRESHOLD, analyse_switch, delay_after,
                              delay_periodic, slowest_mode)
from ..toolchain import SCENARIOS

FIG9_SPAN = 200.0  # s of the Fig. 9 chirp simulated (all of it)
CHIRP_AFTER = 25.0  # s after the chirp's switch over which its delay is measured
FIT_WINDOW = 3.0  # s: the periodic fit of a tone's steady response, at the end of the segment

# Table 2's rows: (scenario, how the switch is made, the pipe switched to, which switch to it)
CASES = (("fig10a", "scheduled", "wide"), ("fig10b", "scheduled", "narrow"),
         ("fig9", "rule", "wide"), ("fig8", "rule", "wide"), ("fig8", "rule", "narrow"))


@dataclass
class Delay:
    """One Table 2 entry of one plant."""
    label: str
    t_switch: float
    delay: float | None  # s, measured within the run (None: it does not settle there)
    estimate: float  # s: the delay, or the model's / the envelope's estimate when not settled
    amplitude: float  # m, new steady amplitude
    method: str
    t: np.ndarray  # after the switch
    x: np.ndarray
    x_ss: np.ndarray
    amplitude_before: float = math.nan  # m, half the peak-to-peak of x over the second before
    visible: float | None = None  # s, the delay at 5 % of max(amplitude, amplitude_before)
    visible_estimate: float = math.nan  # s (as estimate, for that threshold)


@dataclass
class PlantRuns:
    label: str
    rig: Rig
    runs: dict = field(default_factory=dict)  # scenario -> LoopResult
    excitations: dict = field(default_factory=dict)  # scenario -> ExcitationSeries
    references: dict = field(default_factory=dict)  # scenario -> LoopResult (chirp reference)
    delays: list = field(default_factory=list)  # Delay per CASES row
    seconds: float = 0.0

    @property
    def max_mach(self) -> float | None:
        """Largest Mach number of the open line over every run (None: laminar, no diameters)."""
        m = [r.assumptions.max_mach for r in [*self.runs.values(), *self.references.values()]
             if r.assumptions is not None and r.assumptions.max_mach is not None]
        return max(m) if m else None

    def stop_time(self) -> float:
        return sum(r.stop_time for r in self.runs.values())

    def stopped(self) -> list[str]:
        return [f"{k}: {r.stopped}" for k, r in self.runs.items() if r.stopped]


def cut(ex: ExcitationSeries, t_max: float) -> ExcitationSeries:
    """The excitation up to t_max (s)."""
    n = int(np.searchsorted(ex.t, t_max, side="right"))
    return dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], f_true=ex.f_true[:n],
                               noise=ex.noise[:n], steps=tuple(s for s in ex.steps if s < t_max))


# ------------------------------------------------------------------ the plant run by CVODES
# A fixed valve schedule needs no loop: CVODES (BDF, variable step, the plant's exact Jacobian)
# integrates the same model as the loop's fixed-step SDIRK3 (which agrees with it within 0.5 %
# rms, tests/test_physical_plant.py), restarted at every valve change and excitation segment,
# with the excitation as the closed-form function of time it is. On the physical plant that is
# 20-40x faster than the 1 kHz loop (whose implicit steps solve the nested flow laws each ms).
RTOL = 1e-8


def excitation_pieces(sc: Scenario, rig: Rig) -> list[tuple[float, float, object]]:
    """[(t_start, t_end, f(t) -> (y, ydot) as CasADi expressions)]: the scenario's tone segments
    (phase-continuous, as `signals.piecewise`) or its chirp (`signals.chirp`)."""
    e = sc.file.excitation
    if e.kind == "chirp":
        phi1 = 2 * math.pi * e.f_start
        phi2 = math.pi * (e.f_end - e.f_start) / e.duration
        A, ph0 = e.amplitude, e.phase

        def chirp(t):
            return (A * ca.sin(ph0 + phi1 * t + phi2 * t**2),
                    A * (phi1 + 2 * phi2 * t) * ca.cos(ph0 + phi1 * t + phi2 * t**2))
        return [(0.0, e.duration, chirp)]
    if e.kind not in ("harmonic", "piecewise"):
        raise ValueError(f"{sc.source}: a {e.kind} excitation has no closed form here")
    out, start, phase = [], 0.0, e.phase
    for i, s in enumerate(e.segment):
        f = resolve_frequency(s.frequency, rig, f"{sc.source}: segment #{i + 1} frequency")

        def tone(t, A=s.amplitude, w=2 * math.pi * f, t0=start, p0=phase):
            return A * ca.sin(p0 + w * (t - t0)), A * w * ca.cos(p0 + w * (t - t0))
        out.append((start, start + s.duration, tone))
        phase += 2 * math.pi * f * s.duration
        start += s.duration
    return out


def reference_run(rig: Rig, ex: ExcitationSeries, pieces, C_r: np.ndarray, pipe: np.ndarray,
                  mode: str, rtol: float = RTOL) -> LoopResult:
    """The plant over the samples ex.t with the valve schedule (C_r, pipe) per sample, by
    CVODES (module note above); a `LoopResult` with the assumption checks and stop time."""
    t0 = time.perf_counter()
    xi, u, par, rhs, _ = (physical_plant_expressions if rig.physical else plant_expressions)(rig)
    W = valve_inputs(rig, C_r, pipe)
    t = ex.t
    ts, p = ca.SX.sym("t"), ca.SX.sym("p", par.numel())
    # x, v, p_s, p_r, then (mdot, p_m) per inertive pipe ([[pipe]] inertance = true)
    scale = np.array([1e-3, 1e-2, 1e5, 1e5] + [1e-4, 1e5] * len(inertive_pipes(rig)))
    xs = ca.SX.sym("xs", len(scale))
    # a valve change between samples k-1 and k acts at their midpoint (the loop ramps C_r over
    # that sample: the same flow to first order); an excitation segment starts at its sample
    wcuts = set((np.flatnonzero(np.any(np.diff(W, axis=0) != 0, axis=1)) + 1).tolist())
    cuts = wcuts | {int(np.searchsorted(t, a - 1e-9)) for a, _, _ in pieces}
    last = len(t) - 1
    bounds = sorted(k for k in cuts | {0, last} if 0 <= k <= last)
    out = np.empty((len(t), len(scale)))
    x = equilibrium(rig) / scale
    out[0] = x * scale
    made: dict = {}
    t_cur = float(t[0])
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b <= a:
            continue
        j = max(i for i, (s0, _, _) in enumerate(pieces) if s0 <= t[a] + 1e-9)
        if j not in made:
            y, yd = pieces[j][2](ts)
            ode = ca.substitute(rhs, ca.vertcat(xi, u, par), ca.vertcat(xs * scale, y, yd, p))
            made[j] = {"x": xs, "t": ts, "p": p, "ode": ode / scale}
        first = a if t_cur < t[a] - 1e-12 else a + 1
        mid = b in wcuts and b < last
        idx = np.arange(first, b if mid else b + 1)
        grid = np.append(t[idx], 0.5 * (t[b - 1] + t[b])) if mid else t[idx]
        F = ca.integrator(f"side_by_side_{j}", "cvodes", made[j], t_cur, grid,
                          {"reltol": rtol, "abstol": rtol, "max_num_steps": 10**6})
        res = np.array(F(x0=x, p=W[a])["xf"]).T
        out[idx] = res[:len(idx)] * scale
        x, t_cur = res[-1], float(grid[-1])
    r = LoopResult(mode=mode, t=t, y=ex.y, x=out[:, 0], pressures=out[:, 2:4], C_r=C_r,
                   pipe=pipe, f_hat=None, valid=None, f_true=ex.f_true,
                   seconds=time.perf_counter() - t0, v=out[:, 1])
    d = [pp.diameter for pp in rig.pipes]
    diam = None if all(v is None for v in d) else \
        np.array([np.nan if v is None else v for v in d])[np.clip(pipe, 0, len(d) - 1)]
    r.assumptions = assumption_monitor(rig, t, out, ex.y, C_r, diam, pipe)
    r.stop_time = time_on_stops(rig, t, r.x, ex.y)
    return r


def rule_schedule(rig: Rig, ex: ExcitationSeries) -> tuple[np.ndarray, np.ndarray]:
    """(C_r, pipe) per sample: the pipe the paper's rule picks for the true frequency."""
    pipe = SwitchingController(rig, sample_rate=rig.estimator.sample_rate).best_pipes(ex.f_true)
    pipe = np.where(pipe < 0, 0, pipe)
    return np.array([p.restriction for p in rig.pipes])[pipe], pipe


def _switch_to(r: LoopResult, rig: Rig, pipe: str) -> float:
    j = [p.name for p in rig.pipes].index(pipe)
    for ts in r.switch_times():
        if r.pipe[int(np.searchsorted(r.t, ts))] == j:
            return ts
    raise ValueError(f"{r.mode}: no switch to {pipe}")


def _segment_end(ex: ExcitationSeries, t: float) -> float:
    ends = [s for s in ex.steps if s > t + 1e-9] + [float(ex.t[-1])]
    return min(ends)


def amplitude_before(r: LoopResult, ts: float, span: float = 1.0) -> float:
    """Half the peak-to-peak of x over the `span` s before the switch at ts."""
    sel = (r.t >= ts - span) & (r.t < ts)
    return float((r.x[sel].max() - r.x[sel].min()) / 2) if np.any(sel) else math.nan


def _visible(d: Delay, r: LoopResult, estimate_at) -> Delay:
    """The delay at the threshold of the motion's scale: 5 % of the larger of the steady
    amplitudes before and after the switch (what a plot of x at the scale of the motion
    shows); estimate_at(thr) -> s when it does not settle within the window."""
    d.amplitude_before = amplitude_before(r, d.t_switch)
    scale = max(d.amplitude, d.amplitude_before)
    v = delay_after(d.label, d.t + d.t_switch, d.x, d.x_ss, scale, d.t_switch,
                    d.t_switch + float(d.t[-1]), d.method)
    d.visible = v.delay if v.within else None
    d.visible_estimate = v.delay if v.within else estimate_at(THRESHOLD * scale, v)
    return d


def _laminar_delay(rig, ex, r, ts, label) -> Delay:
    tr = analyse_switch(rig, ex, r, ts, label)
    d = Delay(label, tr.t_switch, tr.delay if tr.within_run else None,
              tr.delay if tr.within_run else tr.delay_model, tr.amplitude_ss,
              "linear quasi-steady response" + ("" if tr.within_run else
                                                 "; slowest free mode (not settled)"),
              tr.t, tr.x_sim, tr.x_ss)
    zeta, wn = slowest_mode(rig, tr.C_new)

    def model_at(thr, _v):  # the slowest mode's estimate moved to the other threshold
        thr0 = THRESHOLD * tr.amplitude_ss
        return max(tr.delay_model - math.log(thr / thr0) / (zeta * wn), 0.0)
    return _visible(d, r, model_at)


def _from_switch_delay(d, r: LoopResult) -> Delay:
    out = Delay(d.label, d.t_switch, d.delay if d.within else None, d.estimate, d.amplitude,
                d.reference + ("" if d.within else "; envelope extrapolated (not settled)"),
                d.t, d.x, d.x_ss)
    return _visible(out, r, lambda thr, v: v.estimate)


def run_plant(label: str, rig: Rig, log=lambda *a: None, fig9_span: float = FIG9_SPAN
              ) -> PlantRuns:
    """The five Table 2 switches (and the runs behind Figs. 8-10) on one plant."""
    t0 = time.perf_counter()
    out = PlantRuns(label, rig)
    fs = rig.estimator.sample_rate
    pieces: dict = {}
    for name in ("fig10a", "fig10b", "fig8", "fig9"):
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        ex = build_excitation(sc, rig, fs)
        pieces[name] = excitation_pieces(sc, rig)
        if name == "fig9":
            ex = cut(ex, fig9_span)
        log(f"side by side: {label}, {name} ({ex.t[-1]:.0f} s)")
        if sc.file.loop.switch:
            names = [p.name for p in rig.pipes]
            initial = names.index(sc.file.loop.initial_pipe)
            C, pipe = fixed_schedule(rig, len(ex.t), ex.t, "scheduled", sc.file.loop.switch,
                                     initial)
        else:
            C, pipe = rule_schedule(rig, ex)
        out.runs[name] = reference_run(rig, ex, pieces[name], C, pipe,
                                       "scheduled" if sc.file.loop.switch else "rule")
        out.excitations[name] = ex
    for (name, _, to), (row, _, _) in zip(CASES, PAPER_TABLE2):
        r, ex = out.runs[name], out.excitations[name]
        ts = _switch_to(r, rig, to)
        if not rig.physical:
            out.delays.append(_laminar_delay(rig, ex, r, ts, row))
        elif name == "fig9":  # the chirp: the plant kept in the new configuration from t = 0
            t_end = min(ts + CHIRP_AFTER, float(ex.t[-1]))
            if name not in out.references:
                exr = cut(ex, t_end)
                C, pipe = fixed_schedule(rig, len(exr.t), exr.t, f"passive:{to}")
                log(f"side by side: {label}, {name} reference (passive {to}, {t_end:.0f} s)")
                out.references[name] = reference_run(rig, exr, pieces[name], C, pipe,
                                                     f"passive:{to}")
            ref = out.references[name]
            n = len(ref.t)
            w = 2 * math.pi * ex.f_true[:n]
            k = int(np.searchsorted(ref.t, ts))
            sl = slice(k, min(k + int(fs), n))  # the new steady amplitude over the second after it
            amp = float(np.hypot(ref.x[sl], ref.v[sl] / w[sl]).mean())
            out.delays.append(_from_switch_delay(delay_after(
                row, r.t[:n], r.x[:n], ref.x, amp, ts, t_end,
                f"the plant kept on the {to} pipe from t = 0"), r))
        else:
            t_end = _segment_end(ex, ts)
            f = float(ex.f_true[int(np.searchsorted(ex.t, ts)) + 1])
            out.delays.append(_from_switch_delay(delay_periodic(row, r.t, r.x, f, ts, t_end,
                                                                FIT_WINDOW), r))
    out.seconds = time.perf_counter() - t0
    return out


def table2_rows(plants: list[PlantRuns]) -> list[dict]:
    """One dict per Table 2 row: the paper's numbers and each plant's delay."""
    rows = []
    for i, (label, exp, model) in enumerate(PAPER_TABLE2):
        row = {"transient": label, "paper_experiment": exp, "paper_model": model}
        for p in plants:
            d = p.delays[i]
            row[p.label] = {"delay": d.delay, "estimate": d.estimate, "t_switch": d.t_switch,
                            "amplitude": d.amplitude, "method": d.method,
                            "amplitude_before": d.amplitude_before, "visible": d.visible,
                            "visible_estimate": d.visible_estimate}
        rows.append(row)
    return rows


def within(rows: list[dict], plant: str, tolerance: float = 0.3, key: str = "delay"
           ) -> list[tuple[str, float, bool]]:
    """Per row: (transient, relative error of the plant's delay (key: "delay", or "visible" at
    the motion's scale) against the paper's measured one, within tolerance); a delay that does
    not settle within its run fails."""
    out = []
    for r in rows:
        d = r[plant][key]
        err = math.inf if d is None else d / r["paper_experiment"] - 1.0
        out.append((r["transient"], err, abs(err) <= tolerance))
    return out


def format_delay(d: dict, key: str = "delay") -> str:
    if d[key] is not None:
        return f"{d[key]:.2f}"
    e = d["estimate" if key == "delay" else "visible_estimate"]
    return "> run" + ("" if not math.isfinite(e) else f" (~{e:.0f})" if e >= 10 else
                      f" (~{e:.1f})")
