"""`run`: the whole benchmark, case by case, then targets, figures, report and JSON."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np

from ... import signals
from ...model.formulas import formulas
from ...model.rigfile import load_rig
from .cases import _chirp_windows, fig5_and_tuning, fig8_piecewise, fig9_chirp, long_run, noise_sweep
from .figures import _figures
from .helpers import BREAK_NEVER, BREAK_RMSE, FIG9_T, FS, TOL, TUNING_FACTOR, ours_ops
from .markdown import _report
from .tables import _tables_text
from .targets import _baseline_wins, _targets
from ...util import write_json, write_text

CASES = ["fig5", "long", "fig8", "fig9", "sweep", "cwin", "figs"]  # one random stream each


def run(out_dir: Path, runs: int = 200, seed: int = 2026, quick: bool = False,
        log=print) -> dict:
    """Run the benchmark, write the report, JSON and figures to out_dir; return all numbers."""
    import matplotlib

    matplotlib.use("Agg")
    t_all = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = _config(min(runs, 20) if quick else runs, seed, quick, formulas(load_rig()).f_tr)
    rng = {k: np.random.default_rng(s)
           for k, s in zip(CASES, np.random.SeedSequence(seed).spawn(len(CASES)))}
    timing: dict = {}
    res: dict = {"config": cfg, "timing": timing, "sources": _source_hashes()}
    traces: dict = {}  # run-0 traces for the figures

    def tick(name, t0):
        timing[name] = time.perf_counter() - t0
        log(f"[bench] {name}: {timing[name]:.1f} s")

    ops_h, ops_c = ours_ops("harmonic"), ours_ops("chirp")
    res["ops"] = {"ours": ops_h, "ours-chirp": ops_c}
    t0 = time.perf_counter()
    methods_h, t5 = fig5_and_tuning(cfg, rng["fig5"], ops_h, res, traces)
    tick("fig5 + tuning", t0)
    if cfg["long_runs"]:
        t0 = time.perf_counter()
        res["long"] = long_run(cfg, methods_h["ours"], rng["long"])
        tick("long run", t0)
    t0 = time.perf_counter()
    res["fig8"] = fig8_piecewise(cfg, methods_h, rng["fig8"], traces)
    tick("fig8 piecewise", t0)
    t0 = time.perf_counter()
    res["fig9"] = fig9_chirp(cfg, methods_h, ops_c, rng["fig9"], traces)
    tick("fig9 chirp", t0)
    t0 = time.perf_counter()
    res["sweep"] = noise_sweep(cfg, methods_h, rng["sweep"], t5)
    tick("noise sweep", t0)
    t0 = time.perf_counter()
    res["chirp_windows"] = _chirp_windows(cfg["chirp_windows"], cfg["chirp_window_runs"],
                                          signals.PAPER_NOISE_VARIANCE, rng["cwin"])
    tick("chirp windows", t0)
    res["targets"] = _targets(res, quick)
    res["wins"] = _baseline_wins(res)
    t0 = time.perf_counter()
    res["figures"] = _figures(out_dir, res, traces, rng["figs"], signals.PAPER_NOISE_VARIANCE)
    tick("figures", t0)
    timing["total"] = time.perf_counter() - t_all
    _write(out_dir, res)
    log(_tables_text(res))
    log(f"[bench] total {timing['total']:.1f} s; report {out_dir / 'estimators.md'}")
    return res


def _config(runs: int, seed: int, quick: bool, f_tr: float) -> dict:
    """The run's configuration (quick: fewer runs, shorter records, coarser grids, no long run)."""
    return {
        "fs": FS, "runs": runs, "seed": seed, "quick": quick, "f_tr": f_tr, "tol": TOL,
        "noise_variance": signals.PAPER_NOISE_VARIANCE,
        "long_runs": 0 if quick else 4, "long_duration": 600.0,
        "fig8_segment": 3.0 if quick else 10.0,
        "fig9_duration": 20.0 if quick else FIG9_T,
        "fig9_runs": runs, "fig9_paper_runs": 2 if quick else 20,
        "snrs": [0.0, 10.0, 20.0, 30.0, 40.0] if quick else [float(s) for s in range(0, 41, 5)],
        "ours_window_periods": [1.0, 1.2, 2.0] if quick else [0.9, 1.0, 1.2, 1.5, 2.0],
        "tradeoff_duration": 7.0,
        "chirp_windows": [(0.0, 2.0), (20.0, 1.0), (100.0, 0.4), (190.0, 0.2)],
        "chirp_window_runs": runs,
        "tuning_factor": TUNING_FACTOR, "break_rmse": BREAK_RMSE, "break_never": BREAK_NEVER,
    }


def _write(out_dir: Path, res: dict) -> None:
    write_text(out_dir / "estimators.md", _report(res))
    write_json(out_dir / "estimators.json", res, indent=1)  # strict JSON: NaN as null


def _source_hashes() -> dict:
    """sha256 (first 12 hex digits) of the modules the numbers depend on (provenance)."""
    root = Path(__file__).resolve().parents[2]
    files = ["signals.py", "bench/metrics.py",
             *(f"bench/estimators/{p.name}" for p in sorted(Path(__file__).parent.glob("*.py"))),
             "estimators/windowed.py", "config/estimator.py", "estimators/kernels.py",
             "estimators/growing.py", "estimators/baselines.py", "estimators/derive.py"]
    return {f: hashlib.sha256((root / f).read_bytes()).hexdigest()[:12] for f in files
            if (root / f).exists()}
