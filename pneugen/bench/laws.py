"""`pneugen bench laws`: every valve law against every passive pipe and C_r,opt, and the valve
speed trade-off (the transient-law issue's report).

For each scenario (Fig. 8, 9, 10a, 10b, the ISO 8608 road) at 0 and 5 % structural damping:
passive pipes, C_r,opt, the paper's law and the transient law, estimator-driven, with the model
file's valves (delay, travel): rms and peak of x after the scenario's settle time, valve moves per
second, wrong-side time (the acting configuration differs from the paper rule's pipe for the
true frequency). With damping the controller's model file states it (the controller knows its
rig). Then the valve delay is swept (Fig. 9 and Fig. 8) and plotted.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..budgets import BOARD, RMS_ROUND_OFF
from ..budgets import LAWS as TARGETS
from ..budgets import verdict
from ..identify.mass import startup_rig
from ..model.rigfile import Rig
from ..sim.run import damping_for_ratio, run_scenario, with_damping
from ..sim.scenario import load_scenario
from ..util import atomic_write, write_json
from ..toolchain import SCENARIOS as SCENARIO_DIR

SCENARIOS = ("fig8", "fig9", "chirp_down", "fig10a", "fig10b", "road_rig")  # the board's
MODES = ("passive:*", "passive:optimal", "adaptive:paper", "adaptive:transient",
         "oracle:transient")
# issue 13's targets on the board (estimator-driven, measured on the response): which kind of
# target each scenario has
BOARD_KINDS = {"fig8": "piecewise", "fig9": "chirp", "chirp_down": "chirp", "fig10a": "passive",
               "fig10b": "passive", "pw_near": "piecewise", "pw_far": "piecewise",
               "up_fast": "chirp", "down_slow": "chirp"}
# the board's further cases (`pneugen bench laws` only; the report runs SCENARIOS)
BOARD_EXTRA = ("pw_near", "pw_far", "up_fast", "down_slow")
DELAYS_MS = (1, 2, 5, 10, 20, 30)
PLANT_DELAYS_MS = (0, 5, 10, 15, 20, 30)  # the plant's, the controller built for the file's


def _row(run, mode: str, r) -> dict:
    sc = run.scenario
    st = sc.file.loop.settle_time
    sel = r.t >= st
    x = r.x[sel]
    amp = sc.file.excitation.amplitude if sc.file.excitation.kind == "chirp" else None
    dur = float(r.t[-1] - r.t[0]) if len(r.t) > 1 else float("nan")
    closed = mode.startswith(("adaptive", "oracle"))
    wrong = r.wrong_side_time(run.want, st) if closed else None
    return {"scenario": sc.name, "damping_ratio": None, "mode": mode,
            "rms_mm": float(np.sqrt(np.mean(x**2)) * 1e3), "peak_mm": float(np.max(np.abs(x)) * 1e3),
            "rms_over_A": float(np.sqrt(np.mean(x**2)) / amp) if amp else None,
            "peak_over_A": float(np.max(np.abs(x)) / amp) if amp else None,
            "switches_per_s": len(r.switch_times()) / dur if closed else 0.0,
            "moves": len(r.switch_times()) if closed else 0,
            "wrong_side_s": wrong,
            "segments_mm": [s["rms_x"] * 1e3 for s in run.segment_stats(r)],
            "stopped": r.stopped}


def compare(rig: Rig, scenarios=SCENARIOS, ratios=(0.0, 0.05), progress: bool = False) -> list:
    rows = []
    for zeta in ratios:
        c = damping_for_ratio(rig, zeta) if zeta else 0.0
        prig = with_damping(rig, c) if zeta else rig
        crig = startup_rig(prig)
        for name in scenarios:
            sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
            run = run_scenario(prig, sc, MODES, controller_rig=crig, progress=progress,
                               design_rig=prig)
            for m, r in run.results.items():
                row = _row(run, m, r)
                row["damping_ratio"] = zeta
                rows.append(row)
    return rows


def valve_sweep(rig: Rig, delays_ms=DELAYS_MS, scenarios=("fig9", "fig8")) -> list:
    rows = []
    for name in scenarios:
        sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
        for dm in delays_ms:
            r2 = rig.with_valves(delay=dm * 1e-3)
            run = run_scenario(r2, sc, ("adaptive:paper", "adaptive:transient"),
                               controller_rig=startup_rig(r2), progress=False, design_rig=r2)
            for m, r in run.results.items():
                row = _row(run, m, r)
                row["valve_delay_ms"] = dm
                rows.append(row)
    return rows


def mismatch_sweep(rig: Rig, plant_ms=PLANT_DELAYS_MS, scenarios=("fig9", "fig8")) -> list:
    """The transient law built for the model file's valve delay (the firmware's belief) on
    plants whose valves are slower or faster (`[loop] plant_valve_delay`)."""
    rows = []
    crig = startup_rig(rig)
    for name in scenarios:
        sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
        for pm in plant_ms:
            run = run_scenario(rig, sc, ("adaptive:transient",), controller_rig=crig,
                               progress=False, design_rig=rig, plant_valve_delay=pm * 1e-3)
            for m, r in run.results.items():
                row = _row(run, m, r)
                row["valve_delay_ms"] = rig.file.valves.delay * 1e3
                row["plant_delay_ms"] = pm
                rows.append(row)
    return rows


def mismatch_table(rows: list) -> list[str]:
    out = ["| scenario | controller delay ms | plant delay ms | rms mm | peak mm | rms/A | "
           "moves/s | wrong side s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['scenario']} | {r['valve_delay_ms']:g} | {r['plant_delay_ms']:g} | "
                   f"{_fmt(r['rms_mm'], '{:.3f}')} | {_fmt(r['peak_mm'], '{:.3f}')} | "
                   f"{_fmt(r['rms_over_A'])} | {_fmt(r['switches_per_s'])} | "
                   f"{_fmt(r['wrong_side_s'], '{:.1f}')} |")
    return out


def _fmt(v, f="{:.2f}"):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f.format(v)


def table(rows: list) -> str:
    out = ["| scenario | zeta | law / pipe | rms mm | peak mm | rms/A | peak/A | moves/s | "
           "wrong side s | segments rms mm |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['scenario']} | {r['damping_ratio']:.2f} | {r['mode']} | "
                   f"{_fmt(r['rms_mm'])} | {_fmt(r['peak_mm'])} | {_fmt(r['rms_over_A'])} | "
                   f"{_fmt(r['peak_over_A'])} | {_fmt(r['switches_per_s'])} | "
                   f"{_fmt(r['wrong_side_s'], '{:.1f}')} | "
                   + " / ".join(f"{v:.2f}" for v in r["segments_mm"]) + " |")
    return "\n".join(out)


def checks(rows: list) -> list[str]:
    """Verdicts against `budgets.LAWS` (no damping) and the damped comparison with C_r,opt."""
    def get(sc, mode, zeta=0.0):
        for r in rows:
            if r["scenario"] == sc and r["mode"] == mode and r["damping_ratio"] == zeta:
                return r
        return None

    out = []
    t9 = get("fig9", "adaptive:transient")
    if t9:
        out.append(verdict(f"Fig. 9 rms/A <= {TARGETS['fig9_rms_over_A']}", t9["rms_over_A"],
                           TARGETS["fig9_rms_over_A"]))
        out.append(verdict(f"Fig. 9 peak/A <= {TARGETS['fig9_peak_over_A']}", t9["peak_over_A"],
                           TARGETS["fig9_peak_over_A"]))
    t8 = get("fig8", "adaptive:transient")
    if t8:
        for k, (v, lim) in enumerate(zip(t8["segments_mm"], TARGETS["fig8_segments_mm"])):
            out.append(verdict(f"Fig. 8 segment {k + 1} rms <= {lim} mm", v, lim))
    for r in rows:
        if r["mode"] == "adaptive:transient" and r["damping_ratio"] == 0.0:
            out.append(verdict(f"{r['scenario']}: valve moves per second <= "
                               f"{TARGETS['switches_per_second']}", r["switches_per_s"],
                               TARGETS["switches_per_second"]))
    for r in rows:
        if r["mode"] != "adaptive:transient" or r["damping_ratio"] == 0.0:
            continue
        opt = get(r["scenario"], "passive:optimal", r["damping_ratio"])
        if opt:
            out.append(verdict(f"{r['scenario']} zeta {r['damping_ratio']:.2f}: rms <= C_r,opt's "
                               f"{opt['rms_mm']:.3f} mm", r["rms_mm"], opt["rms_mm"] * (1 - 1e-9)))
            lim = opt["peak_mm"] * (1 + TARGETS["damped_peak_loss"])
            out.append(verdict(f"{r['scenario']} zeta {r['damping_ratio']:.2f}: peak <= 1.1 x "
                               f"C_r,opt's ({lim:.3f} mm)", r["peak_mm"], lim))
    return out


def _board_piecewise(a: dict, o: dict, tag: str) -> list[str]:
    B = BOARD
    lim_m = B["piecewise_moves_factor"] * o["moves"] + B["piecewise_moves_extra"]
    lim_w = B["piecewise_wrong_factor"] * o["wrong_side_s"] + B["piecewise_wrong_extra_s"]
    return [verdict(f"{tag}: rms <= {B['piecewise_rms_over_oracle']} x the oracle's "
                    f"{o['rms_mm']:.3f} mm (ratio)", a["rms_mm"] / o["rms_mm"],
                    B["piecewise_rms_over_oracle"]),
            verdict(f"{tag}: moves <= {B['piecewise_moves_factor']} x the oracle's {o['moves']} + "
                    f"{B['piecewise_moves_extra']} = {lim_m:g}", a["moves"], lim_m),
            verdict(f"{tag}: wrong side <= {B['piecewise_wrong_factor']} x the oracle's "
                    f"{o['wrong_side_s']:.2f} s + {B['piecewise_wrong_extra_s']} s = {lim_w:.2f} s",
                    a["wrong_side_s"], lim_w)]


def _board_chirp(a: dict, opt: dict, tag: str) -> list[str]:
    B = BOARD
    return [verdict(f"{tag}: rms <= {B['chirp_rms_over_opt']} x C_r,opt's {opt['rms_mm']:.3f} mm "
                    f"(ratio)", a["rms_mm"] / opt["rms_mm"], B["chirp_rms_over_opt"]),
            verdict(f"{tag}: peak <= {B['chirp_peak_over_opt']} x C_r,opt's {opt['peak_mm']:.3f} "
                    f"mm (ratio)", a["peak_mm"] / opt["peak_mm"], B["chirp_peak_over_opt"]),
            verdict(f"{tag}: moves per second <= {B['chirp_moves_per_s']}", a["switches_per_s"],
                    B["chirp_moves_per_s"])]


def board_stopped(a: dict, tag: str) -> list[str]:
    """A FAIL line where the adaptive run did not run its whole duration (the height left the
    valid range on a plant without bump stops): its rms and moves cover only what ran."""
    return [f"FAIL  {tag}: ran its whole duration: {a['stopped']}"] if a.get("stopped") else []


def board_checks(rows: list, law: str = "transient") -> list[str]:
    """Issue 13's targets for the board (`budgets.BOARD`), per scenario of `BOARD_KINDS` and
    damping: piecewise against the oracle, chirps against C_r,opt, Fig. 10 against the better
    of the rig's pipes."""
    out = []
    for a in rows:
        kind = BOARD_KINDS.get(a["scenario"])
        if a["mode"] != f"adaptive:{law}" or kind is None:
            continue
        peers = {r["mode"]: r for r in rows if r["scenario"] == a["scenario"]
                 and r["damping_ratio"] == a["damping_ratio"]}
        tag = f"{a['scenario']} zeta {a['damping_ratio']:.2f}"
        if kind == "piecewise" and f"oracle:{law}" in peers:
            out += _board_piecewise(a, peers[f"oracle:{law}"], tag)
        elif kind == "chirp" and "passive:optimal" in peers:
            out += _board_chirp(a, peers["passive:optimal"], tag)
        elif kind == "passive":
            pipes = [r for m, r in peers.items() if m.startswith("passive:") and
                     m != "passive:optimal"]
            best = min(pipes, key=lambda r: r["rms_mm"])
            out.append(verdict(f"{tag}: rms <= the best pipe's ({best['mode'].split(':')[1]}, "
                               f"{best['rms_mm']:.3f} mm; ratio, to round-off)",
                               a["rms_mm"] / best["rms_mm"],
                               BOARD["passive_rms_over_best_pipe"] * (1.0 + RMS_ROUND_OFF)))
        out += board_stopped(a, tag)
    return out


def plot_sweep(rows: list, path: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (sc, key, label) in zip(axes, (("fig9", "rms_over_A", "Fig. 9 chirp: rms/A"),
                                          ("fig8", "rms_mm", "Fig. 8: rms x, mm"))):
        for mode in ("adaptive:paper", "adaptive:transient"):
            pts = [(r["valve_delay_ms"], r[key]) for r in rows
                   if r["scenario"] == sc and r["mode"] == mode]
            if pts:
                a = np.array(pts)
                ax.plot(a[:, 0], a[:, 1], "o-", label=mode.split(":")[1])
        ax.set_xlabel("valve delay, ms")
        ax.set_title(label)
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


PHASE_LOCKED = (
    "A periodic, phase-locked valve pattern (several moves per excitation cycle, using the "
    "all-shut state to hold the spring stiff over part of the cycle) can push the response below "
    "the fixed point, but only when a valve acts within about 1-2 ms (a small fraction of the "
    "cycle at 2-10 Hz: 100-500 ms); with the rig's 10 ms valves each move lands 4-36 degrees of "
    "phase late at 1-10 Hz, and the rate limit (a few moves per second) forbids a pattern of "
    "several moves per cycle. The transient law therefore treats transients only and follows the lower envelope "
    "of the two transmissibilities in steady state.")


def run(rig: Rig, out_dir: Path, sweep: bool = True) -> dict:
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = compare(rig, SCENARIOS + BOARD_EXTRA)
    sw = valve_sweep(rig) if sweep else []
    mm = mismatch_sweep(rig) if sweep else []
    text = ["# Valve laws against the passive pipes and C_r,opt", "",
            f"Model {Path(rig.source).name}: valve delay {rig.file.valves.delay * 1e3:g} ms, "
            f"travel {rig.file.valves.travel * 1e3:g} ms; estimator-driven; x after each "
            "scenario's settle time. Damped rows: zeta of the soft configuration, stated in the "
            "controller's model.", "", table(rows), "", "## Targets", "",
            *[f"- {c}" for c in checks(rows)], "",
            "## The board's targets (issue 13: estimated from the LVDT and the pressure)", "",
            *[f"- {c}" for c in board_checks(rows)], ""]
    if sw:
        text += ["## Valve delay sweep", "", "| scenario | law | delay ms | rms mm | peak mm | "
                 "rms/A | peak/A | moves/s |", "|---|---|---|---|---|---|---|---|"]
        for r in sw:
            text.append(f"| {r['scenario']} | {r['mode'].split(':')[1]} | {r['valve_delay_ms']} | "
                        f"{_fmt(r['rms_mm'])} | {_fmt(r['peak_mm'])} | {_fmt(r['rms_over_A'])} | "
                        f"{_fmt(r['peak_over_A'])} | {_fmt(r['switches_per_s'])} |")
        png = plot_sweep(sw, out_dir / "valve_sweep.png")
        if png:
            text += ["", f"![valve delay sweep]({png.name})"]
    if mm:
        text += ["", "## Valve delay mismatch (the transient law built for "
                 f"{rig.file.valves.delay * 1e3:g} ms, the plant's valves differ)", "",
                 *mismatch_table(mm)]
    text += ["", "## Phase-locked patterns", "", PHASE_LOCKED, "",
             f"({time.perf_counter() - t0:.0f} s)"]
    md = "\n".join(text) + "\n"
    atomic_write(out_dir / "laws.md", lambda fh: fh.write(md), text=True)
    write_json(out_dir / "laws.json", {"rows": rows, "sweep": sw, "mismatch": mm,
                                       "checks": checks(rows), "board_checks": board_checks(rows)})
    return {"rows": rows, "sweep": sw, "mismatch": mm, "checks": checks(rows),
            "board_checks": board_checks(rows), "text": md}
