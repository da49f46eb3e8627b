"""The `pneugen` command line.

Every subcommand takes `--model FILE` (default models/nieto2011.toml). Problems with the input
(a wrong model file, a malformed signal, a missing tool) end in one line on stderr and a non-zero
exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings
from pathlib import Path

from .errors import PneugenError, SignalError
from .util import check_folder, check_output, dumps

ROOT = Path(__file__).resolve().parents[1]


def _model_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", metavar="FILE", default=None,
                   help="rig model file (default: models/nieto2011.toml)")


def _load(args):
    from .model.rigfile import load_rig

    return load_rig(args.model)


class _Parser(argparse.ArgumentParser):
    """argparse with the project's error style: one line on stderr, exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(lo: float, hi: float, kind: type = float, unit: str = ""):
    """An argparse type: a finite number of `kind` in [lo, hi] (the option's plausible range)."""
    def parse(text: str):
        what = "an integer" if kind is int else "a number"
        try:
            v = kind(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not (math.isfinite(v) and lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"{text} is outside [{lo:g}, {hi:g}]"
                                             + (f" {unit}" if unit else ""))
        return v

    return parse


def _float_list(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not vals or any(not (0.1 <= v <= 5000) for v in vals):
        raise argparse.ArgumentTypeError(f"expected masses in [0.1, 5000] kg, got {text!r}")
    return vals


# ----------------------------------------------------------------------------------- commands
def cmd_formulas(args) -> int:
    from .model.formulas import format_text, formulas

    f = formulas(_load(args))
    if args.json:
        print(dumps(f.to_dict(), indent=2))
    else:
        print(format_text(f))
    return 0


def cmd_transmissibility(args) -> int:
    from .report.transmissibility import figure2, figure4a

    if not args.f_min < args.f_max:
        raise PneugenError(f"--f-min {args.f_min:g} Hz must be below --f-max {args.f_max:g} Hz")
    check_output(args.out, "--out", args.model)
    rig = _load(args)
    if args.masses:
        png, csv = figure4a(rig, args.masses, Path(args.out), args.f_min, args.f_max)
    else:
        png, csv = figure2(rig, Path(args.out), args.f_min, args.f_max)
    print(f"wrote {png} and {csv}")
    return 0


def cmd_verify_model(args) -> int:
    from .model.derivation import derive
    from .verify.small_signal import format_table, small_signal_table

    rig = _load(args)
    t0 = time.perf_counter()
    d = derive()
    rows = small_signal_table(rig, amplitude=args.amplitude)
    worst = max(abs(r.rel_error) for r in rows)
    if args.json:
        print(dumps({
            "derivation_seconds": d.seconds, "load_seconds": time.perf_counter() - t0,
            "max_rel_error": worst,
            "rows": [{"pipe": r.pipe, "f_hz": r.f_hz, "amplitude": r.amplitude,
                      "gain_nonlinear": r.gain_nonlinear, "gain_linear": r.gain_linear,
                      "rel_error": r.rel_error} for r in rows]}, indent=2))
    else:
        print(f"symbolic derivation: {d.seconds:.2f} s when not cached")
        print("nonlinear model (CVODES, rtol 1e-10) vs linear transmissibility Eq. (8):")
        print(format_table(rows))
        print(f"largest relative gain error: {worst:.2e} (limit 2e-2)")
    return 0 if worst <= 0.02 else 1


def cmd_estimate(args) -> int:
    import math

    import numpy as np

    from .calibration.recording import BOARD_COLUMNS
    from .estimators.windowed import WindowedEstimator
    from .signal_io import read_header, read_signal, write_columns

    rig = _load(args)
    check_output(args.output, "--output", args.input, args.model, args.plot)
    if args.plot:
        check_output(args.plot, "--plot", args.input, args.model)
    cfg = rig.estimator if args.kind is None else rig.with_estimator(kind=args.kind).estimator
    header = read_header(args.input)
    if header and "y" not in header:
        if not all(c in header for c in BOARD_COLUMNS):
            raise SignalError(f"{args.input}: missing column y (header is {','.join(header)}; "
                              f"expected columns t,y (the base motion) or "
                              f"{','.join(BOARD_COLUMNS)} (what the board measures))")
        return _estimate_board(args, rig, cfg)
    t, y, fs = read_signal(args.input, min_samples=2)
    est = WindowedEstimator(cfg, sample_rate=fs)  # the sample rate is the file's
    need = int(math.ceil(cfg.initial_window * fs))
    if len(t) < need:
        raise SignalError(f"{args.input}: {len(t)} samples, fewer than one estimator window "
                          f"({need} samples = window_initial {cfg.initial_window:g} s at {fs:g} Hz)")
    over = np.flatnonzero(np.abs(y) > cfg.sample_limit)
    if over.size:
        raise SignalError(f"{args.input}: line {over[0] + 2}: y = {y[over[0]]:g} m is beyond the "
                          f"sensor's range +-{cfg.sample_limit:g} m ([estimator] sample_limit, "
                          f"default the [sensors] LVDT range; is the signal in metres?)")
    tr = est.run_compiled(y)
    header, cols = _estimate_columns(cfg, t, tr)
    write_columns(args.output, header, cols)
    print(_estimate_message(args.output, t, fs, cfg.kind, tr))
    if args.plot:
        _plot_estimate(args.plot, t, y, tr, cfg.kind)
        print(f"wrote {args.plot}")
    return 0


def _estimate_columns(cfg, t, tr):
    """(header, columns) of an estimate file: t, f_hat[, phi1, phi2], valid, quality."""
    import numpy as np

    header, cols = ["t", "f_hat"], [t, tr.f_hat]
    if cfg.kind == "chirp":
        phi2 = tr.extra["phi2"]
        # phi(t) = phi0 + phi1 t + phi2 t^2: phi1 from the instantaneous frequency now
        phi1 = 2 * np.pi * tr.f_hat - 2 * phi2 * (t - t[0])
        header += ["phi1", "phi2"]
        cols += [np.where(tr.valid, phi1, 0.0), phi2]
    header += ["valid", "quality"]
    cols += [tr.valid.astype(float), tr.quality]
    return header, cols


def _estimate_message(output, t, fs, kind, tr) -> str:
    v = tr.valid
    msg = f"wrote {output}: {len(t)} samples at {fs:g} Hz, {kind} estimator, " \
          f"valid {100 * v.mean():.1f} %"
    if v.any():
        msg += f", last estimate {tr.f_hat[-1]:.4g} Hz"
    return msg


def _estimate_board(args, rig, cfg) -> int:
    """`pneugen estimate` on t,x,p_s,valves: the board's front end (the base-motion observer,
    `control.board`) reconstructs y_hat, the move-aware estimator estimates from it."""
    import numpy as np

    from .calibration.recording import BOARD_COLUMNS, read_columns
    from .control.board import BoardFront
    from .control.laws import loop_law
    from .estimators.base import EstimateTrace
    from .sim.loop import controller_reference
    from .signal_io import write_columns

    cols = read_columns(args.input, rig, BOARD_COLUMNS)
    t, masks = cols["t"], cols["valves"]
    fs = 1.0 / float(np.median(np.diff(t)))
    if abs(fs / cfg.sample_rate - 1.0) > 1e-6:
        raise SignalError(f"{args.input}: sample rate {fs:g} Hz, but the board's front end runs at "
                          f"the model file's [estimator] sample_rate {cfg.sample_rate:g} Hz (its "
                          f"observer is discretised at it); resample the recording")
    ref = controller_reference(rig)  # the start-up reading the board references
    law = loop_law(rig, cfg.sample_rate, reference=ref)
    valves = law.valves
    config = np.full(len(t), -1)
    for k, m in enumerate(valves):
        config[masks == m] = k
    bad = np.flatnonzero(config < 0)
    if bad.size:
        raise SignalError(f"{args.input}: line {bad[0] + 2}: valves = {masks[bad[0]]} is not a "
                          f"configuration of the model file's {law.name} law (open-valve masks "
                          f"{', '.join(str(v) for v in valves)})")
    front = BoardFront(rig, law.restrictions, int(config[0]), cfg, 0)  # the valves recorded act
    o = front.replay(cols["x"], cols["p_s"], ref, config)
    tr = EstimateTrace(f_hat=o[0], valid=o[1] > 0.5, quality=o[2],
                       extra={"phi2": o[3]} if cfg.kind == "chirp" else {})
    header, out = _estimate_columns(cfg, t, tr)
    write_columns(args.output, header + ["y_hat"], out + [o[-1]])
    print(_estimate_message(args.output, t, fs, cfg.kind, tr) + ", y_hat from the board's observer")
    if args.plot:
        _plot_estimate(args.plot, t, o[-1], tr, cfg.kind, "y_hat (observer) [mm]")
        print(f"wrote {args.plot}")
    return 0


def _plot_estimate(path, t, y, tr, kind, ylabel="y [mm]"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .util import atomic_write

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a1.plot(t, 1e3 * y, lw=0.6)
    a1.set_ylabel(ylabel)
    f = np.where(tr.valid, tr.f_hat, np.nan)
    a2.plot(t, f, lw=1.0, label=f"{kind} estimate (valid samples)")
    a2.set_ylabel("frequency [Hz]")
    a2.set_xlabel("t [s]")
    a2.grid(True, lw=0.3)
    a2.legend(fontsize=8)
    atomic_write(Path(path), lambda fh: fig.savefig(fh, dpi=110, bbox_inches="tight", format="png"))
    plt.close(fig)


def cmd_generate(args) -> int:
    from .codegen.generate import check, generate

    rig = _load(args)
    out = Path(args.out)
    if args.check:
        t0 = time.perf_counter()
        diff = check(rig, out)
        if diff:
            sys.stdout.write(diff)
            raise PneugenError(f"{out} is stale: it differs from a fresh generation from "
                               f"{rig.source} (run `pneugen generate` and commit the result)")
        print(f"{out} is up to date ({time.perf_counter() - t0:.1f} s)")
        return 0
    res = generate(rig, out)
    print(f"generated {len(res['files'])} files into {out} in {res['seconds']:.1f} s")
    return 0


def cmd_simulate(args) -> int:
    from .sim.run import damping_for_ratio, format_table, run_scenario, write_outputs
    from .sim.scenario import load_scenario

    rig = _load(args)
    sc = load_scenario(args.scenario)
    if args.out:
        check_folder(args.out)
    damping = args.damping
    if args.damping_ratio is not None:
        damping = damping_for_ratio(rig, args.damping_ratio)
    modes = [m.strip() for m in args.modes.split(",")] if args.modes else None
    ctl = None
    if args.controller == "c":
        from .codegen.sil import CController
        from .sim.loop import c_rig

        # the C of the model file (with [estimator] source = "observer": the board front end;
        # where the scenario measures the excitation, the estimator on that channel), on the
        # plant with the damping asked for
        ctl = CController(rig if damping is None else rig.with_damping(damping), "float",
                          design=c_rig(rig, sc.file.loop.measured))
    run = run_scenario(rig, sc, modes, damping, progress=not args.json, c_controller=ctl,
                       plant_valve_delay=args.plant_valve_delay)
    paths = write_outputs(run, Path(args.out)) if args.out else {}
    if args.json:
        from .sim.run import summary_json

        print(dumps(summary_json(run), indent=2))
    else:
        print(format_table(run))
        dur = float(run.excitation.t[-1])
        for m, r in run.results.items():
            if m == "adaptive":
                print(f"adaptive loop: {dur:.0f} s of rig in {r.seconds:.2f} s "
                      f"({dur / r.seconds:.0f}x real time)")
        for k, p in paths.items():
            print(f"wrote {p}")
    return 0


def cmd_bench_estimators(args) -> int:
    from .bench.estimators import run

    res = run(check_folder(args.out), runs=args.runs, seed=args.seed, quick=args.quick)
    print(f"wrote {Path(args.out) / 'estimators.md'}")
    failed = [k for k, v in res.get("targets", {}).items() if not v.get("pass")]
    for k in failed:
        print(f"target not met: {k}")
    return 0


def cmd_bench_codegen(args) -> int:
    from .bench.codegen import run

    res = run(_load(args), check_folder(args.out))
    if args.json:
        print(dumps({k: v for k, v in res.items() if k != "text"}, indent=1, default=str))
    else:
        print("\n\n".join(res["text"]))
        print(f"wrote {Path(args.out) / 'codegen.md'}")
    return 0


def cmd_bench_laws(args) -> int:
    from .bench.laws import run

    res = run(_load(args), check_folder(args.out), sweep=not args.no_sweep)
    print(res["text"])
    print(f"wrote {Path(args.out) / 'laws.md'}")
    return 0


def cmd_bench_physical(args) -> int:
    from .bench.physical import run
    from .model.rigfile import load_rig

    physical = load_rig(args.model or ROOT / "models" / "nieto2011_physical.toml")
    laminar = load_rig(args.laminar or ROOT / "models" / "nieto2011.toml")
    res = run(physical, laminar, check_folder(args.out), cycles=args.cycles, periods=args.periods)
    if args.json:
        print(dumps({k: v for k, v in res.items() if k != "text"}, indent=1, default=str))
    else:
        print("\n\n".join(res["text"]))
        print("wrote " + ", ".join(res["paths"]))
    return 0


def cmd_bench_fuzz(args) -> int:
    from .codegen.fuzz import fuzz_all

    rig = _load(args)
    print(f"fuzzing the generated C and the C API (ASan + UBSan), {args.steps:,d} steps per "
          f"estimator kind and law, seed {args.seed}:", flush=True)
    fuzz_all(rig, args.steps, args.seed, log=lambda line: print("  " + line, flush=True))
    return 0


def cmd_bench_longrun(args) -> int:
    from .bench.longrun import format_result, run

    rig = _load(args)
    if args.kind and args.kind != rig.estimator.kind:
        raise PneugenError("bench longrun: --kind must be the model file's [estimator] kind "
                           f"({rig.estimator.kind}); the SIL library is built from generated/")
    if not (args.hours > 0):
        raise PneugenError(f"bench longrun: --hours = {args.hours}: must be > 0")
    res = run(rig, hours=args.hours, seed=args.seed, out=check_folder(args.out),
              progress=None if args.json else
              (lambda r: print(f"  period {r['period']}: probe float/double "
                               f"{r['probe_float_double_rel_p99']:.2e}, non-finite {r['nonfinite']}",
                               flush=True)))
    if args.json:
        print(dumps(res, indent=1))
    else:
        print(format_result(res))
    return 0 if res["pass"] else 1


def cmd_firmware_build(args) -> int:
    from .firmware.build import build_all

    rig = _load(args)
    for k, img in build_all(rig).items():
        print(f"wrote {img.elf}")
        print("  " + img.memory_usage.strip().replace("\n", "\n  "))
    return 0


def cmd_firmware_report(args) -> int:
    from .firmware.report import checks, firmware_report, format_report, to_json

    rep = firmware_report(_load(args), with_chirp=not args.no_chirp)
    if args.json:
        print(to_json({k: v for k, v in rep.items()
                       if k not in ("images",)} | {"images": {k: {kk: vv for kk, vv in v.items()
                                                                  if kk != "sections"}
                                                              for k, v in rep["images"].items()}}))
    else:
        print(format_report(rep))
    return 0 if all(ok for _, ok, _ in checks(rep)) else 1


def cmd_pil(args) -> int:
    from .firmware.build import pil_image
    from .firmware.pil import run_pil
    from .sim.excitation import build_excitation
    from .sim.run import ScenarioRun, summary_json
    from .sim.scenario import load_scenario
    import math
    import numpy as np

    from .sim.loop import c_rig

    rig = _load(args)
    sc = load_scenario(args.scenario)
    # the model file's image (the board front end); a scenario that measures the excitation
    # runs the image that estimates from that channel (`sim.loop.c_rig`)
    elf = Path(args.elf) if args.elf else pil_image(c_rig(rig, sc.file.loop.measured))
    fs = rig.estimator.sample_rate
    ex = build_excitation(sc, rig, fs)
    pr = run_pil(rig, ex, sc.file.loop.measured, elf)
    from .control.switching import SwitchingController
    from .model import numeric as N

    ctl = SwitchingController(rig, sample_rate=fs)
    want = ctl.best_pipes(ex.f_true) if np.any(np.isfinite(ex.f_true)) else None
    pr.result.mode = "adaptive"
    run = ScenarioRun(rig, sc, ex, {"adaptive": pr.result}, want,
                      math.sqrt(N.value(rig, "omega_tr_sq")) / (2 * math.pi),
                      rig.file.air_spring.damping, pr.seconds)
    out = summary_json(run)
    out["instructions_per_step"] = {"median": int(np.median(pr.instructions)),
                                    "max": int(pr.instructions.max())}
    out["pil"] = {"elf": str(elf), "samples": len(ex.t), "seconds": pr.seconds,
                  "samples_per_second": pr.samples_per_second,
                  "transport": "semihosting on named pipes, lock-step",
                  "instruction_count": "QEMU -icount shift=0, TIM2 (exact instructions)"}
    if args.json:
        print(dumps(out, indent=2))
    else:
        m = out["modes"]["adaptive"]
        print(f"PIL {sc.name}: {len(ex.t)} samples in {pr.seconds:.1f} s "
              f"({pr.samples_per_second:.0f} samples/s) on QEMU netduinoplus2")
        print(f"  rms x {m['rms_x'] * 1e3:.3f} mm, peak {m['peak_x'] * 1e3:.3f} mm, "
              f"{m['switches']} switches at {', '.join(f'{t:.3f}' for t in m['switch_times'])} s")
        print(f"  instructions per step: median {out['instructions_per_step']['median']}, "
              f"max {out['instructions_per_step']['max']}")
    return 0


def cmd_flash(args) -> int:
    from .firmware.build import BUILD
    from .firmware.flash import flash

    elf = Path(args.elf) if args.elf else BUILD / "pneugen-rig.elf"
    print(flash(elf, _load(args), args.probe, args.tool))
    return 0


def cmd_report(args) -> int:
    from .report.report import build

    rig = _load(args)
    out = check_folder(args.out)
    res = build(rig, out, bench=args.bench)
    print(f"report: {out / 'report.md'} and {out / 'report.html'} ({res['seconds']:.0f} s)")
    for c in res["claims"]:
        print(f"  [{c['verdict']}] {c['claim']}")
    return 0


def cmd_all(args) -> int:
    """The main job: regenerate the C, build the firmware, verify the chain, simulate the
    default rig and write the report."""
    from .codegen.generate import DEFAULT_OUT, check, generate
    from .firmware.build import build_all
    from .firmware.verify import format_chain, verify_chain

    rig = _load(args)
    args.bench = getattr(args, "bench", "quick")
    stale = check(rig, DEFAULT_OUT)
    res = generate(rig, DEFAULT_OUT)
    print(f"[1/4] generate: {len(res['files'])} files in {res['seconds']:.1f} s ("
          + ("generated/ changed: review and commit it" if stale else "generated/ unchanged") + ")")
    imgs = build_all(rig)
    print("[2/4] firmware: " + ", ".join(str(i.elf) for i in imgs.values()))
    v = verify_chain(rig, ROOT / "models" / "scenarios" / "fig8_base.toml", imgs["pil"].elf)
    print("[3/4] verify (Python / SIL / PIL, fig8):\n" + format_chain(v))
    print("[4/4] report:")
    rc = cmd_report(args)
    ok = v["pil_sil_same_pipe_every_sample"] and v["sil_double_python_same_pipe_every_sample"]
    return rc if ok else 1


# ----------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="pneugen", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_parser_formulas, _parser_transmissibility, _parser_verify_model,
                _parser_estimate, _parser_generate, _parser_simulate, _parser_calibrate,
                _parser_replay, _parser_bench,
                _parser_firmware, _parser_pil, _parser_flash, _parser_report, _parser_all):
        add(sub)
    return ap


def _parser_formulas(sub) -> None:
    p = sub.add_parser("formulas", help="print the rig's stiffnesses, omega_tr, T_tr, C_r,opt, peaks")
    _model_arg(p)
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=cmd_formulas)


def _parser_transmissibility(sub) -> None:
    p = sub.add_parser("transmissibility", help="draw Fig. 2 (or Fig. 4a with --masses) + CSV")
    _model_arg(p)
    p.add_argument("--out", required=True, metavar="FIG.png", help="figure path (CSV beside it)")
    p.add_argument("--masses", type=_float_list, default=None, metavar="M1,M2,...",
                   help="sprung masses in kg: draw the mass sweep of Fig. 4(a)")
    p.add_argument("--f-min", type=_number(0.01, 1000, unit="Hz"), default=0.3,
                   help="lowest frequency, Hz")
    p.add_argument("--f-max", type=_number(0.01, 1000, unit="Hz"), default=30.0,
                   help="highest frequency, Hz (> --f-min)")
    p.set_defaults(run=cmd_transmissibility)


def _parser_verify_model(sub) -> None:
    p = sub.add_parser("verify-model", help="nonlinear model vs linear transmissibility (CVODES)")
    _model_arg(p)
    p.add_argument("--amplitude", type=_number(1e-7, 0.02, unit="m"), default=1e-4,
                   help="excitation amplitude, m")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=cmd_verify_model)


def _parser_estimate(sub) -> None:
    p = sub.add_parser("estimate", help="estimate the excitation frequency of a signal CSV (t,y), or of what "
                       "the board measures (t,x,p_s,valves: through the base-motion observer)")
    _model_arg(p)
    p.add_argument("--kind", choices=["harmonic", "chirp"], default=None,
                   help="signal model (default: the model file's [estimator] kind)")
    p.add_argument("--input", required=True, metavar="SIGNAL.csv",
                   help="columns t (s), y (m); or t (s), x (m), p_s (gauge Pa), valves (open-valve "
                        "bitmask, bit 0 = first pipe)")
    p.add_argument("--output", required=True, metavar="EST.csv",
                   help="columns t, f_hat (Hz) [, phi1 (rad/s), phi2 (rad/s^2)], valid, quality "
                        "[, y_hat (m): board input]")
    p.add_argument("--plot", metavar="EST.png", default=None, help="also draw the estimate")
    p.set_defaults(run=cmd_estimate)


def _parser_generate(sub) -> None:
    p = sub.add_parser("generate", help="generate the controller's C sources (CasADi)")
    _model_arg(p)
    p.add_argument("--out", default=str(ROOT / "generated"), metavar="DIR")
    p.add_argument("--check", action="store_true",
                   help="regenerate into a temporary folder; exit 1 with a diff if DIR is stale")
    p.set_defaults(run=cmd_generate)


def _parser_calibrate(sub) -> None:
    p = sub.add_parser("calibrate", help="fit connection, damping, friction to a rig recording")
    _model_arg(p)
    p.add_argument("--recording", required=True, metavar="R.csv",
                   help="columns t,y,x,p_s,valves (s, m, m, Pa gauge, bitmask of open pipes)")
    p.add_argument("--out", required=True, metavar="M2.toml", help="the fitted model file")
    p.add_argument("--fit", default=None, metavar="K1,K2",
                   help="keys to fit (default: each valve's valve_C, a bare pipe's length, "
                        "a laminar pipe's restriction; damping, friction, "
                        "polytropic_exponent, valve_delay, air_spring.volume, "
                        "air_spring.effective_area_slope; also e.g. <pipe>.length, "
                        "<pipe>.diameter)")
    p.add_argument("--keep-mass", action="store_true",
                   help="keep the model file's sprung_mass (default: identified from the "
                        "recording's first startup_time at rest, Sec. 3)")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="stop the fit after S s of IPOPT at its last iterate (default 240: "
                        "the set-up and the standard errors take the rest of 5 minutes)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=cmd_calibrate)


def _parser_replay(sub) -> None:
    p = sub.add_parser("replay", help="simulate a recording's input and valves, compare")
    _model_arg(p)
    p.add_argument("--recording", required=True, metavar="R.csv", help="as for calibrate")
    p.add_argument("--plot", default=None, metavar="F.png", help="measured vs simulated")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=cmd_replay)


def cmd_calibrate(args) -> int:
    from .calibration.fit import calibrate, check_keys, check_time_limit, fitted_model_text
    from .calibration.recording import read_recording
    from .util import write_text

    rig = _load(args)
    check_output(args.out, "--out", args.recording, args.model)
    keys = None if args.fit is None else [k.strip() for k in args.fit.split(",")]
    if keys is not None:
        check_keys(rig, keys)
    lim = {} if args.time_limit is None else {"time_limit": args.time_limit}
    if lim:
        check_time_limit(args.time_limit)
    rec = read_recording(args.recording, rig)
    fit = calibrate(rig, rec, keys, keep_mass=args.keep_mass, **lim)
    src = Path(rig.source).read_text(encoding="utf-8")
    write_text(Path(args.out), fitted_model_text(src, fit.values))
    if args.json:
        print(dumps(fit.to_json(), indent=2))
    else:
        for k, v in fit.values.items():
            se = fit.stderr[k]
            err = f"+- {se:.2g}" if math.isfinite(se) else "(not identified by the record)"
            side = fit.at_bound.get(k)
            if side:  # the bound's value, not the record's (`fit._at_bounds`)
                err = f"at its {side} bound (the record asks for a value at or beyond it)"
            print(f"{k:31s} {v:.5g} {err}   (start {fit.start[k]:.5g})")
        for k, why in fit.skipped.items():
            print(f"{k:31s} not fitted: {why}")
        if fit.lvdt_offset is not None:
            print(f"{'LVDT offset (removed from x)':31s} {fit.lvdt_offset[0]:.3g} m +- "
                  f"{fit.lvdt_offset[1]:.2g}   (read at the recording's start, at rest)")
        print(f"residual rms: x {fit.residual_rms['x']:.3g} m, p_s {fit.residual_rms['p_s']:.3g} Pa;"
              f" {fit.iterations} iterations, {fit.seconds:.1f} s -> {args.out}")
        if not fit.converged:
            why = ("the time limit stopped it: a longer --time-limit"
                   if fit.status == "Maximum_WallTime_Exceeded" else
                   "the record may not excite every fitted key: fewer keys, or a longer "
                   "record with more switches")
            print(f"warning: the fit did not converge ({fit.status}): {why}")
    return 0


def cmd_replay(args) -> int:
    from .calibration.recording import read_recording
    from .calibration.replay import replay

    rig = _load(args)
    rec = read_recording(args.recording, rig)
    if args.plot:
        check_output(args.plot, "--plot", args.recording, args.model)
    r = replay(rig, rec)
    if args.plot:
        _replay_plot(rec, r, args.plot)
    d = r.to_json()
    if args.json:
        print(dumps(d, indent=2))
    else:
        print(f"x: rms {d['rms_x']:.3g} m, error {d['rms_error_x']:.3g} m "
              f"({100 * d['relative_error_x']:.1f} %); p_s: error {d['rms_error_p_s']:.3g} Pa "
              f"({100 * d['relative_error_p_s']:.1f} % of its rms about the mean)"
              + ("" if d["lvdt_offset"] is None else
                 f"; LVDT offset {d['lvdt_offset']:.3g} m removed from x"))
    return 0


def _replay_plot(rec, r, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .util import save_figure

    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(9, 5))
    ax[0].plot(rec.t, rec.x * 1e3, lw=0.6, label="recorded")
    ax[0].plot(r.t, r.x * 1e3, lw=0.6, label="model")
    ax[0].set_ylabel("x (mm)")
    ax[0].legend()
    ax[1].plot(rec.t, rec.p_s / 1e5, lw=0.6)
    ax[1].plot(r.t, r.p_s / 1e5, lw=0.6)
    ax[1].set_ylabel("p_s gauge (bar)")
    ax[1].set_xlabel("t (s)")
    save_figure(fig, Path(path))
    plt.close(fig)


def _parser_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="run a scenario in the rig loop, every mode side by side")
    _model_arg(p)
    p.add_argument("--scenario", required=True, metavar="FILE", help="scenario TOML")
    p.add_argument("--modes", default=None, metavar="M1,M2",
                   help="adaptive, oracle, scheduled, passive:<pipe>, passive:optimal "
                        "(default: the scenario's, else all)")
    p.add_argument("--out", default=None, metavar="DIR", help="write CSV, figure and JSON here")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--controller", choices=["python", "c"], default="python",
                   help="run the adaptive mode on the generated float C (SIL) or in Python")
    p.add_argument("--plant-valve-delay", type=float, default=None, metavar="S", help="the plant's valve delay (default: the scenario's, else the model file's)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--damping", type=_number(0, 1e5, unit="N s/m"), default=None,
                   metavar="N_S_PER_M",
                   help="structural damping of the air spring (overrides the model file)")
    g.add_argument("--damping-ratio", type=_number(0, 2), default=None, metavar="ZETA",
                   help="structural damping as a fraction of critical on the soft configuration")
    p.set_defaults(run=cmd_simulate)


def _bench_out_arg(b: argparse.ArgumentParser) -> None:
    b.add_argument("--out", default=str(ROOT / "build" / "bench"), metavar="DIR")


def _parser_bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks")
    bsub = p.add_subparsers(dest="bench_command", required=True, metavar="BENCH")
    b = bsub.add_parser("estimators", help="Monte Carlo of the estimators against baselines")
    b.add_argument("--runs", type=_number(1, 100000, int), default=200,
                   help="Monte Carlo runs per case")
    b.add_argument("--seed", type=_number(0, 2**32 - 1, int), default=2026)
    b.add_argument("--quick", action="store_true", help="a reduced run (about a minute)")
    _bench_out_arg(b)
    _model_arg(b)
    b.set_defaults(run=cmd_bench_estimators)

    b = bsub.add_parser("codegen", help="cost of the generated C: ops, work, bytes, instructions, time")
    _model_arg(b)
    _bench_out_arg(b)
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.set_defaults(run=cmd_bench_codegen)

    b = bsub.add_parser("laws", help="valve laws vs passive pipes and C_r,opt; valve-delay sweep")
    _model_arg(b)
    _bench_out_arg(b)
    b.add_argument("--no-sweep", action="store_true", help="skip the valve-delay sweep")
    b.set_defaults(run=cmd_bench_laws)

    b = bsub.add_parser("longrun", help="hours of mixed signal through the float and double C")
    _model_arg(b)
    b.add_argument("--hours", type=_number(1e-3, 1000, unit="h"), default=24.0)
    b.add_argument("--seed", type=_number(0, 2**32 - 1, int), default=2026)
    b.add_argument("--kind", choices=["harmonic", "chirp"], default=None)
    _bench_out_arg(b)
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.set_defaults(run=cmd_bench_longrun)

    b = bsub.add_parser("physical", help="damping ratio vs stroke per line; fixed point, physical laws")
    b.add_argument("--model", metavar="FILE", default=None,
                   help="physical rig file (default: models/nieto2011_physical.toml)")
    b.add_argument("--laminar", metavar="FILE", default=None,
                   help="laminar rig file compared (default: models/nieto2011.toml)")
    b.add_argument("--cycles", type=_number(3, 1000, int), default=8,
                   help="prescribed-stroke cycles per damping point (the last one is measured)")
    b.add_argument("--periods", type=_number(12, 10000, int), default=30,
                   help="excitation periods per fixed-point run (the last ten are fitted)")
    _bench_out_arg(b)
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.set_defaults(run=cmd_bench_physical)

    b = bsub.add_parser("fuzz", help="hostile inputs through the generated C under ASan/UBSan")
    _model_arg(b)
    b.add_argument("--steps", type=_number(1, 10**9, int), default=10_000_000,
                   help="steps per estimator kind and law")
    b.add_argument("--seed", type=_number(0, 2**32 - 1, int), default=1)
    b.set_defaults(run=cmd_bench_fuzz)


def _parser_firmware(sub) -> None:
    p = sub.add_parser("firmware", help="the rig controller's firmware (STM32F405/F407)")
    fsub = p.add_subparsers(dest="firmware_command", required=True, metavar="ACTION")
    b = fsub.add_parser("build", help="firmware/build/pneugen-rig.elf and pneugen-pil.elf")
    _model_arg(b)
    b.set_defaults(run=cmd_firmware_build)
    b = fsub.add_parser("report", help="flash, RAM, stack, instructions per step, CPU load")
    _model_arg(b)
    b.add_argument("--json", action="store_true", help="one JSON object on stdout")
    b.add_argument("--no-chirp", action="store_true",
                   help="skip the chirp-mode build and its instruction count")
    b.set_defaults(run=cmd_firmware_report)


def _parser_pil(sub) -> None:
    p = sub.add_parser("pil", help="processor-in-the-loop: the firmware in QEMU, the plant here")
    _model_arg(p)
    p.add_argument("--scenario", required=True, metavar="FILE", help="scenario TOML")
    p.add_argument("--elf", default=None, metavar="ELF", help="default firmware/build/pneugen-pil.elf")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=cmd_pil)


def _parser_flash(sub) -> None:
    p = sub.add_parser("flash", help="check the board image, then program it (openocd)")
    _model_arg(p)
    p.add_argument("--elf", default=None, metavar="ELF", help="default firmware/build/pneugen-rig.elf")
    p.add_argument("--probe", choices=["stlink", "cmsis-dap"], default="stlink")
    p.add_argument("--tool", choices=["openocd", "pyocd"], default="openocd")
    p.set_defaults(run=cmd_flash)


def _report_out_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default=str(ROOT / "build" / "report"), metavar="DIR")


def _parser_report(sub) -> None:
    p = sub.add_parser("report", help="the paper's figures, Table 2 and claims, regenerated")
    _model_arg(p)
    _report_out_arg(p)
    p.add_argument("--bench", choices=["quick", "full", "skip"], default="quick",
                   help="estimator benchmark inside the report (default quick)")
    p.set_defaults(run=cmd_report)


def _parser_all(sub) -> None:
    p = sub.add_parser("all", help="the main job: formulas, figures, checks, report")
    _model_arg(p)
    _report_out_arg(p)
    p.add_argument("--bench", choices=["quick", "full", "skip"], default="quick")
    p.set_defaults(run=cmd_all)

def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"pneugen: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help (0) or a bad argument (2, one line: _Parser.error)
        return int(e.code or 0)
    warnings.showwarning = _show_warning
    try:
        return args.run(args)
    except PneugenError as e:
        print(f"pneugen: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("pneugen: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as e:  # a bug, not bad input: still one line unless asked for details
        if os.environ.get("PNEUGEN_DEBUG"):
            raise
        print(f"pneugen: internal error: {type(e).__name__}: {e} "
              f"(set PNEUGEN_DEBUG=1 for the traceback)", file=sys.stderr)
        return 70


if __name__ == "__main__":
    sys.exit(main())
