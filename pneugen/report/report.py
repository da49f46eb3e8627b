"""`pneugen report`: every figure of the paper regenerated, Table 2 side by side, the errata, and
a claim-by-claim verdict, as one Markdown page (figures beside it) and one self-contained HTML.

What it runs: the formulas (Eqs. 4-10, C_r,opt), Figs. 2, 3, 4(a); the mass identification
(Sec. 3, Fig. 4(b)); the estimator benchmark (Figs. 5, 6, 8(b), 9(b); quick or full); the rig
loop on the paper's scenarios in every mode, at the paper's structural damping (0) and at 5 % of
critical on the soft configuration; the switching transients (Fig. 10, Table 2); the laminar and
the physical connection side by side (Table 2, Figs. 8-10, damping against amplitude, the fixed
point, a calibrated example: `report.physical`); the generated C's cost, the firmware's budgets
and the Python / SIL / PIL chain on Fig. 8 and Fig. 9.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..bench.estimators import run as bench_run
from ..bench.laws import PHASE_LOCKED, board_checks, checks as law_checks, compare
from ..codegen.cost import cost_report, format_report as cost_text
from ..codegen.generate import DEFAULT_OUT, check
from ..errors import PneugenError
from ..firmware.report import checks as firmware_checks, firmware_report, format_report as fw_text
from ..firmware.verify import format_chain, verify_chain
from ..identify.mass_report import report as mass_report
from ..model import numeric as N
from ..model.derivation import derive
from ..model.formulas import format_text, formulas
from ..model.rigfile import Rig, parse_rig
from ..sim.run import damping_for_ratio, run_scenario, write_outputs
from ..sim.scenario import load_scenario
from ..sim.transients import PAPER_TABLE2, THRESHOLD, analyse_switch
from ..toolchain import SCENARIOS
from ..util import atomic_write, write_json
from . import physical as side_by_side
from .document import Document
from .transmissibility import figure2, figure3, figure4a


# road_rig: the ISO 8608 road scaled to the rig's stroke and actuator (the scenario file says why)
LOOP_SCENARIOS = ("fig8", "fig8_base", "fig9", "fig9_base", "chirp_down", "road_rig")
ZETA = 0.05


def _fmt_mm(v):
    return "-" if v is None or not np.isfinite(v) else f"{1e3 * v:.2f}"


def build(rig: Rig, out_dir: Path, bench: str = "quick", log=print) -> dict:
    """Write report.md, report.html, report.json and the figures into out_dir."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    doc = Document(f"pneugen report: {rig.file.rig.name or Path(rig.source).stem}")
    res: dict = {"model": rig.source, "model_sha256": rig.sha256}
    claims: list = []
    fm = formulas(rig)
    _intro(doc, rig, fm)
    _section_model(doc, rig, out, fm, claims)
    _section_mass(doc, rig, out, res, claims)
    _section_estimators(doc, out, bench, res, claims)
    loop, c5 = _section_loop(doc, rig, out, fm, res, claims)
    _section_transients(doc, rig, out, loop, c5, res, claims)
    side_by_side.section(doc, rig, out, res, claims, log, number=6)
    _section_laws(doc, rig, bench, res, log)
    doc.h(1, "8. The generated C and the rig firmware")
    res["firmware"] = _firmware(doc, rig, out, log)
    _section_errata_claims(doc, res, claims)
    res["seconds"] = time.perf_counter() - t_start
    doc.p(f"Report computed in {res['seconds']:.0f} s.")
    atomic_write(out / "report.md", lambda fh: fh.write(doc.markdown(out)), text=True)
    atomic_write(out / "report.html", lambda fh: fh.write(doc.html()), text=True)
    write_json(out / "report.json", res)
    return res


def _intro(doc, rig: Rig, fm) -> None:
    d = derive()
    doc.p(f"Model `{rig.source}` (sha256 `{rig.sha256[:16]}`), gas pressure "
          f"{fm.gas_pressure} (ERRATA 4), symbolic derivation {d.seconds:.1f} s when not cached. "
          f"Every number below is computed from the model file; see docs/model.md and "
          f"docs/estimators.md for the derivations.")


def _section_model(doc, rig: Rig, out: Path, fm, claims: list) -> None:
    """1. Formulas, Figs. 2, 3, 4(a), f_tr and T_tr against the mass, the wide pipe's pole."""
    doc.h(1, "1. The model: stiffness, transmissibility, the fixed point (Sec. 2)")
    doc.pre(format_text(fm))
    png2, _ = figure2(rig, out / "fig2_transmissibility.png")
    doc.image(png2, "Fig. 2: transmissibility of both pipes and of C_r,opt; A is the fixed point.")
    png3, _, notes3 = figure3(rig, out / "fig3_parameters.png")
    doc.image(png3, "Fig. 3: (a) stiffness |F/Z|, (b) transmissibility for the two parameter "
                    "sets of the caption.")
    for n in notes3:
        doc.p(n)
    png4, _ = figure4a(rig, [70.0, 100.0, 115.0, 130.0], out / "fig4a_mass.png", 1.0, 10.0)
    doc.image(png4, "Fig. 4(a): influence of the sprung mass (circles: each mass's fixed point).")
    _mass_dependence(doc, rig, fm, claims)
    wide = fm.pipes[-1]
    pole = max(-p.real for p in N.state_space(rig, wide.restriction).poles())
    claims.append(("Sec. 2.2: the wide pipe damps the resonance", "differs",
                   f"with C_r = {wide.restriction:g} the pipe's pole is at {pole:.0f} rad/s, far "
                   f"above the mass mode near 14 rad/s: |X/Y| peaks at {wide.T_peak:.0f} "
                   f"(damping ratio about 0.001)"))


def _mass_dependence(doc, rig: Rig, fm, claims: list) -> None:
    """f_tr and T_tr for 70 / 115 / 130 kg, absolute and gauge gas pressure; the Sec. 2-3 claims."""
    gauge = parse_rig(Path(rig.source).read_text().replace('gas_pressure = "absolute"',
                                                          'gas_pressure = "gauge"')) \
        if Path(rig.source).exists() else rig
    mass_rows = []
    for m in (70.0, 115.0, 130.0):
        fa, fg = formulas(rig.with_mass(m)), formulas(gauge.with_mass(m))
        mass_rows.append([f"{m:g}", f"{fa.f_tr:.4f}", f"{fa.T_tr:.3f}", f"{fg.f_tr:.4f}",
                          f"{fg.T_tr:.3f}"])
    doc.table(["M kg", "f_tr Hz (absolute)", "T_tr (absolute)", "f_tr Hz (gauge)",
               "T_tr (gauge)"], mass_rows)
    f70, f130 = float(mass_rows[0][1]), float(mass_rows[2][1])
    T70, T130 = float(mass_rows[0][2]), float(mass_rows[2][2])
    claims.append(("Sec. 2.2: all transmissibility curves cross at one point A, independent of "
                   "C_r (Eq. 9-10)", "reproduced",
                   f"derived symbolically; |X/Y| at omega_tr equals {fm.T_tr:.4f} for every C_r "
                   f"(hypothesis test on random rigs, 1e-9)"))
    claims.append(("Sec. 3: |X/Y| at omega_tr does not depend on the sprung mass", "differs",
                   f"holds only in the literal gauge reading ({mass_rows[0][4]} for all masses); "
                   f"with absolute pressure in the gas law it goes {T70:.2f} -> {T130:.2f} "
                   f"for 70 -> 130 kg"))
    claims.append(("Sec. 3: the sprung mass changes omega_tr, so it must be known", "differs",
                   f"with absolute pressure f_tr moves only {f70:.3f} -> {f130:.3f} Hz "
                   f"({100 * (f130 / f70 - 1):+.1f} %) over 70-130 kg; in the gauge reading it "
                   f"does not move at all"))


def _section_mass(doc, rig: Rig, out: Path, res: dict, claims: list) -> None:
    """2. The sprung-mass identification (identify.mass_report) and the 2 bar claim."""
    doc.h(1, "2. Sprung-mass identification (Sec. 3, Fig. 4(b))")
    mr = mass_report(rig, out / "mass", verbose=False)
    res["mass_identification"] = {k: mr[k] for k in ("two_bar_at_z0", "seconds")}
    doc.pre(mr["error_table_text"])
    doc.image(out / "mass" / mr["figure"], "Fig. 4(b): regression of the sprung mass on the "
                                           "static pressure for several heights.")
    two = mr["two_bar_at_z0"]
    claims.append(("Sec. 5: 2 bar at z0 = 105 mm lifts the 115 kg mass", "differs",
                   f"2 bar x A_s gives {two['M_model']:.1f} kg; 115 kg needs "
                   f"{two['p_for_115kg'] / 1e5:.3f} bar (ERRATA 6)"))


def _section_estimators(doc, out: Path, bench: str, res: dict, claims: list) -> None:
    """3. The estimator benchmark (quick or full; nothing with --bench skip)."""
    doc.h(1, "3. Frequency estimators (Sec. 4, Figs. 5, 6, 8(b), 9(b))")
    if bench == "skip":
        return
    br = bench_run(out / "estimators", quick=(bench == "quick"), log=lambda *a, **k: None)
    res["estimators"] = {"targets": br.get("targets", {}), "quick": bench == "quick"}
    doc.p(("Quick benchmark (few runs; `pneugen bench estimators` runs the full one). "
           if bench == "quick" else "Full benchmark. ")
          + "Tables: [estimators/estimators.md](estimators/estimators.md).")
    for fig, cap in (("fig5.png", "Fig. 5: noisy 2 Hz tone and its estimate"),
                     ("fig6.png", "Fig. 6: the Fig. 6 chirp with the paper's estimator"),
                     ("fig8b.png", "Fig. 8(b): estimate of the piecewise signal"),
                     ("fig9b.png", "Fig. 9(b): estimate of the 0.5-10 Hz chirp")):
        doc.image(out / "estimators" / fig, cap)
    rows = [[k, _num(v.get("value")), _num(v.get("limit")),
             "PASS" if v.get("pass") else "FAIL"] for k, v in br.get("targets", {}).items()]
    doc.table(["estimator target", "value", "limit", "verdict"], rows)
    _claims_estimators(claims, br.get("targets", {}))


def _section_loop(doc, rig: Rig, out: Path, fm, res: dict, claims: list) -> tuple[dict, float]:
    """4. Every loop scenario in every mode at damping 0 and ZETA; returns ({(name, c): (run,
    summary)}, c at ZETA)."""
    doc.h(1, "4. The rig loop (Sec. 5): every mode side by side")
    c5 = damping_for_ratio(rig, ZETA)
    doc.p(f"Structural damping of the air spring: 0 (the paper's model) and {c5:.0f} N s/m "
          f"({100 * ZETA:g} % of critical on the soft configuration). Modes: adaptive "
          f"(estimator-driven), oracle (the same controller on the true frequency), each passive "
          f"pipe, passive C_r,opt = {fm.Cr_opt:.3g}. rms and peak of the sprung-mass "
          f"displacement after the first second; wrong-side time: the open pipe is not the one "
          f"the rule picks for the true frequency. `fig8`/`fig9`/`chirp_down` measure what the "
          f"board reads (the LVDT on the sprung mass and the spring pressure: the estimate "
          f"comes from the base-motion observer), the `_base` variants the base motion (a rig "
          f"with an actuator LVDT). `road_rig`: an ISO 8608 road scaled to the rig's stroke and "
          f"actuator (class A at 1 m/s, i.e. class A at 10 m/s at -10 dB; the scenario file "
          f"says why): every mode must run its whole duration inside the valid height range "
          f"(run s, on a stop s).")
    loop = {}
    for name in LOOP_SCENARIOS:
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        for c in (0.0, c5):
            run = run_scenario(rig, sc, damping=c, progress=False)
            paths = write_outputs(run, out / "loop")
            s = run.summary()
            loop[(name, c)] = (run, s)
            doc.h(2, f"{name}, damping {c:.0f} N s/m")
            doc.table(["mode", "rms x mm", "peak x mm", "switches", "wrong-side s",
                       "rms per segment mm", "run s", "on a stop s", "notes"], _mode_rows(s, run))
            doc.image(paths["png"], f"{name}: response per mode, damping {c:.0f} N s/m")
    res["loop"] = {f"{n}@{c:.0f}": s for (n, c), (_, s) in loop.items()}
    res["loop_damping"] = c5
    _loop_targets(doc, res, loop, claims, c5)
    return loop, c5


def _mode_rows(s: dict, run) -> list:
    """One table row per mode of a loop run's summary (run s: the simulated duration)."""
    rows = []
    for m, v in s["modes"].items():
        dur = float(run.results[m].t[-1]) if len(run.results[m].t) else 0.0
        segs = ", ".join(_fmt_mm(g["rms_x"]) for g in v["segments"]) if len(v["segments"]) > 1 else ""
        ws = "-" if v["wrong_side_time"] is None else f"{v['wrong_side_time']:.2f}"
        rows.append([m, _fmt_mm(v["rms_x"]), _fmt_mm(v["peak_x"]), v["switches"], ws, segs,
                     f"{dur:.1f}", f"{v['stop_time']:.2f}", (v["stopped"] or "") + ("; " if v["stopped"] and v["assumptions"] else "")
                     + "; ".join(v["assumptions"])])
    return rows


def _section_transients(doc, rig: Rig, out: Path, loop: dict, c5: float, res: dict,
                        claims: list) -> None:
    """5. The switching transients against Eq. (20)-(21) and Table 2."""
    doc.h(1, "5. Switching transients (Sec. 6, Fig. 10, Table 2)")
    doc.p(f"Delay: time from the switch until |x - x_ss| (the deviation from the new "
          f"configuration's steady response) stays below {100 * THRESHOLD:g} % of the new steady "
          f"amplitude; when that does not happen within the run, the estimate from the slowest "
          f"free mode of the linear model. Eq. (20)-(21) are evaluated with the three initial "
          f"conditions of the state at the switch, and with the print's two.")
    res["table2"] = _transients(doc, rig, out, loop, c5, claims)


def _section_laws(doc, rig: Rig, bench: str, res: dict, log) -> None:
    """7. The valve laws against every passive pipe (skipped with --bench skip)."""
    doc.h(1, "7. Valve laws: the paper's, the transient law, and every passive pipe")
    if bench == "skip":
        doc.p("Skipped (--bench skip): `pneugen bench laws`.")
    else:
        res["laws"] = _laws(doc, rig, log)


def _section_errata_claims(doc, res: dict, claims: list) -> None:
    """9. The errata in short; 10. every claim of the paper with its verdict."""
    doc.h(1, "9. Errata")
    doc.p("Each defect of the printed equations and the test that proves it: docs/model.md "
          "(errata table). In short: Eq. (1) line 3 mixes orders (M x''' = f'); Eq. (13) has the "
          "wrong sign on 4 t y; Eq. (16) is second order (the chirp needs y'''); gas law and pipe "
          "flow need absolute pressure, the force gauge pressure; gamma is the polytropic index "
          "(1 here); 2 bar does not lift 115 kg; phi_3 means phi_2; Fig. 6's chirp sweeps "
          "0.08-0.32 Hz; the printed estimators integrate from t = 0 and drift.")
    doc.h(1, "10. The paper's claims, one by one")
    doc.table(["claim", "verdict", "why (numbers from this run)"], [list(c) for c in claims])
    res["claims"] = [{"claim": a, "verdict": b, "why": c} for a, b, c in claims]


def _laws(doc, rig: Rig, log) -> dict:
    """Every law against every passive pipe and C_r,opt (`bench.laws`, without the delay sweep)."""
    log("report: valve laws (5 scenarios x 2 dampings)")
    rows = compare(rig)
    doc.p(f"Estimator-driven, valves with a {rig.file.valves.delay * 1e3:g} ms delay; "
          "x after each scenario's settle time; zeta: structural damping of the soft "
          "configuration, stated in the controller's model. The valve-delay sweep and its plot: "
          "`pneugen bench laws`; the law: docs/laws.md.")
    doc.table(["scenario", "zeta", "law / pipe", "rms x mm", "peak x mm", "moves/s",
               "wrong-side s", "rms per segment mm"],
              [[r["scenario"], f"{r['damping_ratio']:.2f}", r["mode"], f"{r['rms_mm']:.3f}",
                f"{r['peak_mm']:.3f}", f"{r['switches_per_s']:.2f}",
                "-" if r["wrong_side_s"] is None else f"{r['wrong_side_s']:.1f}",
                " / ".join(f"{v:.2f}" for v in r["segments_mm"])] for r in rows])
    lines = law_checks(rows)
    doc.pre("\n".join(lines))
    board = board_checks(rows)
    doc.p("The board's targets (issue 13: the estimate from the LVDT and the pressure; "
          "piecewise against the oracle, chirps against C_r,opt, Fig. 10 against the better "
          "pipe):")
    doc.pre("\n".join(board))
    doc.p(PHASE_LOCKED)
    return {"rows": rows, "checks": lines, "board_checks": board}


def _firmware(doc, rig: Rig, out: Path, log) -> dict:
    """Generated-code cost, firmware budgets, and the Python/SIL/PIL chain on Fig. 8 and 9."""
    res: dict = {}
    stale = check(rig, DEFAULT_OUT)
    res["generated_up_to_date"] = not stale
    doc.p("generated/ is " + ("up to date with the model file." if not stale else
                              "STALE: it differs from a fresh generation (run `pneugen generate`)."))
    try:
        cr = cost_report(rig, DEFAULT_OUT, timing=False)
        doc.pre(cost_text(cr))
        fw = firmware_report(rig)
        doc.pre(fw_text(fw))
        res["firmware_checks"] = [{"check": w, "pass": ok, "value": f}
                                  for w, ok, f in firmware_checks(fw)]
        res["firmware"] = {k: fw[k] for k in ("flash_bytes", "ram_bytes", "stack_bytes",
                                               "instructions_per_step", "cpu_load_1khz_168mhz",
                                               "forbidden_symbols")}
        chain = []
        for name in ("fig8", "fig9"):  # the board's configuration: the front end in C
            v = verify_chain(rig, SCENARIOS / f"{name}.toml", Path(fw["images"]["pil"]["elf"]))
            chain.append(v)
            doc.pre(format_chain(v))
        res["chain"] = chain
    except PneugenError as e:  # a missing cross compiler or QEMU: say so, keep the report
        doc.p(f"Not run: {e}")
        res["error"] = str(e)
    return res


def _num(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _claims_estimators(claims, tg):
    def val(k):
        return tg.get(k, {}).get("value")

    settle = [k for k in tg if "settl" in k and "median" in k]
    if settle:
        claims.append(("Fig. 5: the harmonic estimate reaches the correct value in about 0.3 s",
                       "reproduced (corrected)",
                       f"the printed Eq. (13) does not converge (sign, ERRATA 2); the corrected "
                       f"growing estimator and our windowed one settle (median) in "
                       f"{_num(val(settle[0]))} s"))
    conv = [k for k in tg if "chirp" in k.lower() or "fig9" in k.lower()]
    if conv:
        claims.append(("Fig. 9(b): the chirp estimate converges in less than three seconds",
                       "see value", f"{conv[0]}: {_num(val(conv[0]))} (limit "
                       f"{_num(tg[conv[0]].get('limit'))})"))


def _loop_targets(doc, res, loop, claims, c5):
    rows = []
    tgt = {}
    for name in ("fig8_base", "fig9_base"):  # the estimator on the base motion vs the oracle
        for c in (0.0, c5):
            run, s = loop[(name, c)]
            a, o = s["modes"]["adaptive"], s["modes"]["oracle"]
            ratio = a["rms_x"] / o["rms_x"]
            ta, to = a["switch_times"], o["switch_times"]
            dts = [min((abs(x - y) for x in ta), default=math.inf) for y in to]
            worst = max(dts, default=0.0)
            ok = ratio <= 1.05 and worst <= 0.3
            tgt[f"{name}@{c:.0f}"] = {"rms_ratio": ratio, "switch_dt_max": worst, "pass": ok}
            rows.append([f"{name} @ {c:.0f} N s/m", f"{ratio:.3f}", f"{worst:.3f}",
                         "PASS" if ok else "FAIL"])
    doc.h(2, "Targets: the estimator-driven loop against the oracle (base motion measured)")
    doc.table(["scenario", "rms adaptive / oracle (<= 1.05)", "worst switch-time difference s "
               "(<= 0.3)", "verdict"], rows)
    run9, _ = loop[("fig9", 0.0)]
    r9 = run9.results["adaptive"]
    dur = float(r9.t[-1])
    doc.p(f"Speed: the 200 s Fig. 9 chirp, adaptive mode, in {r9.seconds:.2f} s "
          f"({dur / r9.seconds:.0f}x real time; fixed-step SDIRK3 plant at 1 kHz, checked "
          f"against CVODES to < 1e-3 rms in the tests).")
    res["loop_targets"] = tgt
    res["speed_realtime_factor"] = dur / r9.seconds
    # claims on performance vs the passive pipes and C_r,opt
    for name in ("fig8", "fig9"):
        for c in (0.0, c5):
            _, s = loop[(name, c)]
            m = s["modes"]
            best_passive = min(((k, v["rms_x"]) for k, v in m.items() if k.startswith("passive:")
                                and k != "passive:optimal" and not v["stopped"]),
                               key=lambda kv: kv[1], default=(None, math.inf))
            opt = m.get("passive:optimal", {}).get("rms_x", math.inf)
            a = m["adaptive"]["rms_x"]
            verdict = "reproduced" if a < best_passive[1] and a < opt else "differs"
            claims.append((f"Sec. 5 ({name}, damping {c:.0f} N s/m): the adaptive suspension "
                           f"beats its passive counterparts", verdict,
                           f"rms x adaptive {_fmt_mm(a)} mm, best passive pipe "
                           f"({best_passive[0]}) {_fmt_mm(best_passive[1])} mm, C_r,opt "
                           f"{_fmt_mm(opt)} mm"))
    # the board (LVDT and pressure, through the base-motion observer) against the base motion
    for name in ("fig8", "fig9"):
        _, s = loop[(name, 0.0)]
        base = loop[(f"{name}_base", 0.0)][1]
        n_b, n_a = s["modes"]["adaptive"]["switches"], base["modes"]["adaptive"]["switches"]
        claims.append((f"Sec. 5 ({name}): the estimator on the sprung mass's LVDT drives the "
                       f"switching as well as on the excitation", "differs"
                       if n_b > 2 * max(1, n_a) else "reproduced",
                       f"{n_b} switches (base-motion measurement: {n_a}); the estimate comes "
                       f"from the base-motion observer (control/observer.py), which explains the "
                       f"free ringing after a move by the rig's own states"))


def _transients(doc, rig, out, loop, c5, claims) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, table = [], []
    fig, axes = plt.subplots(2, 1, figsize=(9, 6))
    cases = []
    for i, name in enumerate(("fig10a", "fig10b")):
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        per_c = {}
        for c in (0.0, c5):
            run = run_scenario(rig, sc, ["scheduled"], damping=c, progress=False)
            tr = analyse_switch(run.rig, run.excitation, run.results["scheduled"],
                                sc.file.loop.switch[0].time, name)
            per_c[c] = tr
            if c == 0.0:
                ax = axes[i]
                r = run.results["scheduled"]
                sel = r.t <= tr.t_switch + 8
                ax.plot(r.t[sel], 1e3 * r.x[sel], lw=0.8, label="nonlinear simulation")
                k = tr.t <= 8
                ax.plot(tr.t_switch + tr.t[k], 1e3 * tr.x_eq20[k], "--", lw=0.8,
                        label="Eq. (20)-(21), three initial conditions")
                ax.plot(tr.t_switch + tr.t[k], 1e3 * tr.x_eq20_printed[k], ":", lw=1.0,
                        label="Eq. (20) as printed (two)")
                ax.axvline(tr.t_switch, color="r", lw=0.5)
                ax.set_ylabel("x [mm]")
                ax.set_title(f"Fig. 10({'ab'[i]}): {sc.file.description}", fontsize=8)
                ax.legend(fontsize=7, loc="upper right")
        cases.append(per_c)
    axes[-1].set_xlabel("t [s]")
    png = out / "fig10_transients.png"
    atomic_write(png, lambda fh: fig.savefig(fh, dpi=100, bbox_inches="tight", format="png"))
    plt.close(fig)
    doc.image(png, "Fig. 10: switching transients, simulation against Eq. (20)-(21).")

    def delay_txt(tr):
        if tr is None:
            return "-"
        if tr.within_run:
            return f"{tr.delay:.2f}"
        return f"> run ({tr.delay_model:.0f} from the model)"

    # rows 3-5: switches of the adaptive runs
    def adaptive_switch(name, c, direction):
        run, _ = loop[(name, c)]
        r = run.results["adaptive"]
        narrow = min(range(len(rig.pipes)), key=lambda j: rig.pipes[j].restriction)
        for ts in r.switch_times():
            k = int(np.searchsorted(r.t, ts))
            to_narrow = r.pipe[k] == narrow
            if (direction == "wide") != to_narrow:
                return analyse_switch(run.rig, run.excitation, r, ts, f"{name} {direction}")
        return None

    sources = [lambda c: cases[0][c], lambda c: cases[1][c],
               lambda c: adaptive_switch("fig9", c, "wide"),
               lambda c: adaptive_switch("fig8", c, "wide"),
               lambda c: adaptive_switch("fig8", c, "narrow")]
    for (label, exp, model), src in zip(PAPER_TABLE2, sources):
        t0, t5 = src(0.0), src(c5)
        rows.append([label, f"{exp:.2f}", f"{model:.2f}", delay_txt(t0), delay_txt(t5)])
        table.append({"transient": label, "paper_experiment": exp, "paper_model": model,
                      "pneugen_c0": None if t0 is None else (t0.delay if t0.within_run else None),
                      "pneugen_c0_model_estimate": None if t0 is None else t0.delay_model,
                      "pneugen_c5": None if t5 is None else (t5.delay if t5.within_run else None)})
    doc.table(["Table 2 transient", "paper experiment s", "paper model s",
               "pneugen, damping 0 s", f"pneugen, damping {c5:.0f} N s/m s"], rows)
    worst = max((r["pneugen_c0_model_estimate"] or 0) for r in table)
    claims.append(("Sec. 6 / Table 2: the switching transient lasts less than about three cycles "
                   "(0.4-1.1 s)", "differs",
                   f"the paper's model (Eq. 1, no structural damping) needs up to {worst:.0f} s "
                   f"after a switch to the wide pipe (damping ratio ~0.001); with 5 % structural "
                   f"damping the delays are seconds. The measured fast settling points to damping "
                   f"the model omits: the physical lines (valve + tube) and the bellows' and "
                   f"guides' dissipation, section 6"))
    return table
