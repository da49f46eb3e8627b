"""Run a scenario in several modes side by side: what `pneugen simulate` does.

Results per mode: rms and peak of the sprung-mass displacement after the scenario's settle time,
switch count and times, the wrong-side time (time the open pipe is not the one the rule picks
for the true excitation frequency), per-segment rms for piecewise excitations, and the
assumption checks (Reynolds, Mach, height range).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config.controller import LAWS
from ..control.switching import SwitchingController
from ..errors import ModelFileError
from ..identify.mass import startup_rig
from ..model import numeric as N
from ..model.rigfile import Rig
from ..signal_io import write_columns
from ..util import atomic_write, write_json
from .excitation import ExcitationSeries, build_excitation
from .loop import LoopResult, fixed_schedule, loop_harness, run_closed, run_fixed
from .scenario import Scenario

DEFAULT_MODES = ("adaptive", "oracle", "passive:*", "passive:optimal")


def with_damping(rig: Rig, damping: float) -> Rig:
    """The rig with another structural damping of the air spring (N s/m)."""
    a = dataclasses.replace(rig.file.air_spring, damping=float(damping))
    return dataclasses.replace(rig, file=dataclasses.replace(rig.file, air_spring=a))


def damping_for_ratio(rig: Rig, zeta: float) -> float:
    """c = 2 zeta sqrt(K M): zeta of critical damping on the soft (pipe open) configuration."""
    return 2 * zeta * math.sqrt(N.value(rig, "groups.K") * rig.M)


def expand_modes(rig: Rig, sc: Scenario, modes) -> list[str]:
    modes = list(modes or sc.file.loop.modes or DEFAULT_MODES)
    out = []
    names = [p.name for p in rig.pipes]
    for m in modes:
        if m == "passive:*":
            out += [f"passive:{n}" for n in names]
        elif m in ("adaptive", "oracle", "passive:optimal"):
            out.append(m)
        elif m.startswith(("adaptive:", "oracle:")):
            if m.split(":", 1)[1] not in LAWS:
                raise ModelFileError(f"mode {m!r}: no law named {m.split(':', 1)[1]!r} "
                                     f"(laws: {', '.join(LAWS)})")
            out.append(m)
        elif m == "scheduled":
            if not sc.file.loop.switch:
                raise ModelFileError(f"{sc.source}: mode 'scheduled' needs [[loop.switch]] entries")
            out.append(m)
        elif m.startswith("passive:"):
            if m.split(":", 1)[1] not in names:
                raise ModelFileError(f"mode {m!r}: no pipe named {m.split(':', 1)[1]!r} "
                                     f"(pipes: {', '.join(names)})")
            out.append(m)
        else:
            raise ModelFileError(f"unknown mode {m!r} (adaptive, adaptive:<law>, oracle, "
                                 f"oracle:<law>, scheduled, passive:<pipe>, passive:optimal)")
    for sw in sc.file.loop.switch:
        if sw.pipe not in names:
            raise ModelFileError(f"{sc.source}: [[loop.switch]] pipe = {sw.pipe!r}: no such pipe")
    if sc.file.loop.initial_pipe and sc.file.loop.initial_pipe not in names:
        raise ModelFileError(f"{sc.source}: [loop] initial_pipe = {sc.file.loop.initial_pipe!r}: "
                             f"no such pipe (pipes: {', '.join(names)})")
    return list(dict.fromkeys(out))


@dataclass
class ScenarioRun:
    rig: Rig
    scenario: Scenario
    excitation: ExcitationSeries
    results: dict  # mode -> LoopResult
    want: np.ndarray | None  # per sample: the pipe the rule picks for the true frequency
    f_tr: float
    damping: float
    seconds: float
    notes: list = field(default_factory=list)

    def summary(self) -> dict:
        st = self.scenario.file.loop.settle_time
        modes = {m: r.summary(st, self.want) for m, r in self.results.items()}
        for m, r in self.results.items():
            modes[m]["segments"] = self.segment_stats(r)
            modes[m]["assumptions"] = r.assumptions.messages() if r.assumptions else []
        return {"scenario": self.scenario.name, "damping": self.damping, "f_tr": self.f_tr,
                "modes": modes}

    def segment_stats(self, r: LoopResult) -> list[dict]:
        """rms of x per excitation segment (after the first second of each)."""
        bounds = [0.0, *self.excitation.steps, float(self.excitation.t[-1]) + 1e-9]
        out = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            sel = (r.t >= a + 1.0) & (r.t < b)
            if np.any(sel):
                out.append({"from": a, "to": b, "rms_x": float(np.sqrt(np.mean(r.x[sel] ** 2)))})
        return out


def _progress(label: str, total_s: float):
    """A progress line on stderr for runs longer than a few seconds of computing."""
    if total_s < 20:
        return lambda frac: None
    tty = sys.stderr.isatty()
    state = {"last": -1}

    def show(frac: float) -> None:
        pct = int(100 * frac)
        if tty:
            bar = "#" * (pct // 5) + "." * (20 - pct // 5)
            print(f"\r[{bar}] {pct:3d} % {label}", end="" if pct < 100 else "\n", file=sys.stderr,
                  flush=True)
        elif pct // 25 > state["last"]:
            state["last"] = pct // 25
            print(f"{label}: {pct} %", file=sys.stderr, flush=True)

    return show


def run_scenario(rig: Rig, sc: Scenario, modes=None, damping: float | None = None,
                 controller_rig: Rig | None = None, progress: bool = True,
                 c_controller=None, design_rig: Rig | None = None,
                 plant_valve_delay: float | None = None) -> ScenarioRun:
    """Every mode of the scenario. c_controller: a `codegen.sil.CController`: the adaptive mode
    then runs on the generated C (estimator + controller, and the plant generated from the same
    CasADi model), the others in Python. plant_valve_delay (s): the plant's valve delay
    (default: the scenario's [loop] plant_valve_delay, else the model file's)."""
    t0 = time.perf_counter()
    if design_rig is None:
        # the transient law's matrices: the model file's (what `pneugen generate` emits)
        design_rig = rig if controller_rig is None else controller_rig
    if controller_rig is None:
        # the adaptive controller knows the model file and the mass of its start-up reading
        # (what the firmware does), not the plant's damping override
        controller_rig = startup_rig(rig)
    if damping is not None:
        rig = with_damping(rig, damping)
    fs = rig.estimator.sample_rate
    ex = build_excitation(sc, rig, fs)
    modes = expand_modes(rig, sc, modes)
    late = [sw.time for sw in sc.file.loop.switch if sw.time > ex.t[-1]]
    if late:
        raise ModelFileError(f"{sc.source}: [[loop.switch]] time = {late[0]:g} s: after the end of "
                             f"the excitation ({ex.t[-1]:g} s)")
    ctl = SwitchingController(rig, sample_rate=fs)  # the rule for the true plant
    want = None
    if np.any(np.isfinite(ex.f_true)):
        want = ctl.best_pipes(ex.f_true)
    names = [p.name for p in rig.pipes]
    initial = names.index(sc.file.loop.initial_pipe) if sc.file.loop.initial_pipe else ctl.safe
    pd = plant_valve_delay if plant_valve_delay is not None else sc.file.loop.plant_valve_delay
    if pd is not None and not 0.0 <= pd <= 0.1:
        raise ModelFileError(f"plant valve delay = {pd:g} s: must be in [0, 0.1] s")
    results = {}
    dur = float(ex.t[-1])
    for i, m in enumerate(modes):
        show = _progress(f"{sc.name}: {m} ({i + 1}/{len(modes)})", dur) if progress else None
        if m == "adaptive" and c_controller is not None:
            meas = sc.file.loop.measured
            r = c_controller.loop(ex, meas, loop_harness(c_controller.rig, meas, pd))
            if show:
                show(1.0)
        elif m.split(":")[0] in ("adaptive", "oracle"):
            # the oracle: the true frequency and the true plant's rule
            kind, _, law = m.partition(":")
            r = run_closed(rig, ex, sc.file.loop.measured, kind == "oracle",
                           None if kind == "oracle" else controller_rig, progress=show,
                           law=law or None, design_rig=None if kind == "oracle" else design_rig,
                           plant_delay=pd)
        else:
            C, pipe = fixed_schedule(rig, len(ex.t), ex.t, m, sc.file.loop.switch, initial)
            r = run_fixed(rig, ex, C, pipe, m)
            if show:
                show(1.0)
        r.mode = m
        results[m] = r
    run = ScenarioRun(rig, sc, ex, results, want, math.sqrt(N.value(rig, "omega_tr_sq")) /
                      (2 * math.pi), rig.file.air_spring.damping, time.perf_counter() - t0)
    if sc.file.loop.measured == "excitation" and not rig.file.sensors.base_lvdt:
        run.notes.append("measured = excitation: the estimator reads the base motion, which "
                         "needs an actuator LVDT ([sensors] base_lvdt = false: this rig has "
                         "none; the board's configuration is measured = response)")
    return run


def summary_json(run: ScenarioRun) -> dict:
    """What `pneugen simulate --json` prints (and `pneugen pil --json`, with more keys)."""
    s = run.summary()
    keys = ("rms_x", "peak_x", "switches", "switch_times", "wrong_side_time")
    if run.rig.file.air_spring.stop_stiffness > 0:  # bump stops: the time spent on them
        keys = keys + ("stop_time",)
    return {"modes": {m: {k: d[k] for k in keys} for m, d in s["modes"].items()},
            "scenario": s["scenario"], "damping": s["damping"], "f_tr": s["f_tr"],
            "stopped": {m: d["stopped"] for m, d in s["modes"].items() if d["stopped"]},
            "assumptions": {m: d["assumptions"] for m, d in s["modes"].items()
                            if d["assumptions"]}}


def write_outputs(run: ScenarioRun, out_dir: Path) -> dict[str, Path]:
    """Time series CSV, the figure (like Fig. 8c / 9c-d) and the JSON summary."""
    out_dir = Path(out_dir)
    n = len(run.excitation.t)
    header, cols = ["t", "y"], [run.excitation.t, run.excitation.y]
    for m, r in run.results.items():
        x = np.full(n, np.nan)
        x[:len(r.x)] = r.x
        p = np.full(n, np.nan)
        p[:len(r.pipe)] = r.pipe
        header += [f"x[{m}]", f"pipe[{m}]"]
        cols += [x, p]
        if r.f_hat is not None:
            f = np.full(n, np.nan)
            f[:len(r.f_hat)] = np.where(r.valid, r.f_hat, np.nan)
            header.append(f"f_hat[{m}]")
            cols.append(f)
    stem = f"{run.scenario.name}_c{run.damping:g}"
    paths = {"csv": write_columns(out_dir / f"{stem}.csv", header, cols),
             "json": write_json(out_dir / f"{stem}.json", run.summary()),
             "png": plot_run(run, out_dir / f"{stem}.png")}
    return paths


def plot_run(run: ScenarioRun, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = list(run.results)
    fig, axes = plt.subplots(len(modes) + 1, 1, figsize=(9, 1.6 * (len(modes) + 1)), sharex=True)
    ex = run.excitation
    axes[0].plot(ex.t, 1e3 * ex.y, lw=0.5, color="0.3")
    axes[0].set_ylabel("y [mm]")
    axes[0].set_title(f"{run.scenario.name}: sprung-mass response per mode "
                      f"(structural damping {run.damping:g} N s/m)", fontsize=9)
    for ax, m in zip(axes[1:], modes):
        r = run.results[m]
        ax.plot(r.t, 1e3 * r.x, lw=0.5)
        rms = np.sqrt(np.mean(r.x[r.t >= run.scenario.file.loop.settle_time] ** 2)) * 1e3
        ax.set_ylabel("x [mm]", fontsize=8)
        ax.text(0.01, 0.85, f"{m}: rms {rms:.2f} mm, {len(r.switch_times())} switches"
                + (f" ({r.stopped.split(':')[0]})" if r.stopped else ""),
                transform=ax.transAxes, fontsize=8)
        for ts in r.switch_times()[:50]:
            ax.axvline(ts, color="r", lw=0.4, alpha=0.6)
    axes[-1].set_xlabel("t [s]")
    atomic_write(path, lambda fh: fig.savefig(fh, dpi=100, bbox_inches="tight", format="png"))
    plt.close(fig)
    return path


def format_table(run: ScenarioRun) -> str:
    s = run.summary()
    lines = [f"{run.scenario.name}: structural damping {run.damping:g} N s/m, "
             f"f_tr = {run.f_tr:.3f} Hz",
             f"{'mode':<18} {'rms x mm':>9} {'peak x mm':>10} {'switches':>9} {'wrong-side s':>13}"]
    for m, d in s["modes"].items():
        ws = "-" if d["wrong_side_time"] is None else f"{d['wrong_side_time']:.2f}"
        lines.append(f"{m:<18} {1e3 * d['rms_x']:>9.3f} {1e3 * d['peak_x']:>10.3f} "
                     f"{d['switches']:>9d} {ws:>13}" + (f"  {d['stopped']}" if d["stopped"] else ""))
        for msg in d["assumptions"]:
            lines.append(f"{'':<18} ! {msg}")
    lines += [f"note: {n}" for n in run.notes]
    return "\n".join(lines)
