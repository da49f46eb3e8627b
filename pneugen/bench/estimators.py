"""Monte Carlo benchmark of the frequency estimators (ours, the paper's, four baselines).

`run(out_dir)` runs every case at fs = 1 kHz with a random phase per run (uniform in [0, 2 pi))
and seeded normal noise, all methods on the same noisy data, and writes

    out_dir/estimators.md     the report (tables, definitions, targets, figure links)
    out_dir/estimators.json   every number (NaN is written as null)
    out_dir/*.png             the figures (fig5, fig6, fig8b, fig9b, tradeoff, noise_sweep)

Cases (see the report for the definitions):
 1. Fig. 5 case (2 Hz, 1 mm, noise 5e-9 m^2, 3 s): settling, steady bias/std/RMSE over the last
    1.5 s, the Cramer-Rao bound of each method's data span, operations per sample;
 2. long run: ours on the Fig. 5 case for 600 s (a few runs in one batch);
 3. Fig. 8 piecewise: re-settling and wrong-side time (w.r.t. the rig's f_tr) after each step;
 4. Fig. 9 chirp (0.5 -> 10 Hz in 200 s): converged time, instantaneous-frequency errors;
 5. noise sweep on the Fig. 5 case (SNR 0..40 dB): where each method breaks down;
 6. trade-off curves of the baselines (their `tradeoff_grid`) and of ours (window_periods), and
    the tuning of each baseline used in the other tables (`select_tuning`);
 7. the paper's single-window chirp annihilator against the Cramer-Rao bound;
 8. figures reproducing the paper's Figs. 5, 6, 8(b), 9(b);
 9. targets, each computed as {"value", "limit", "pass"}.

The helpers (`settle_summary`, `select_tuning`, `settle_at_rmse`, `breakdown`, `crb_span`) are
small pure functions so that they can be unit tested.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import signals
from ..estimators import growing
from ..estimators.baselines import BASELINES, tradeoff_grid
from ..config.estimator import EstimatorConfig
from ..estimators.kernels import design, functionals, scaled_moments, solve_window
from ..estimators.windowed import WindowedEstimator, flop_count
from . import metrics

FS = 1000.0
TOL = 0.02  # the +-2 % band of every settling / convergence measure
ARITHMETIC_OPS = ("add", "sub", "mul", "div", "neg", "sq", "twice", "inv", "sqrt", "fmin", "fmax",
                  "floor", "fabs")
BASELINE_KEYS = ("regalia", "hod", "idft", "zc")
BASELINE_LABELS = {"regalia": "Regalia lattice ANF", "hod": "Hsu-Ortega-Damm ANF",
                   "idft": "interpolated sliding DFT", "zc": "zero-crossing counter"}
ANF_KEYS = ("regalia", "hod")
BLOCK_KEYS = ("idft", "zc")  # the windowed classical ones
TUNING_FACTOR = 1.5  # baselines are tuned to settle within 1.5x our median settling time
BREAK_NEVER = 0.5  # a method "breaks down" at an SNR where more than 50 % of runs never settle
BREAK_RMSE = 0.02  # ... or its steady relative RMSE exceeds 2 %

FIG5 = dict(amplitude=1e-3, f=2.0, duration=3.0, steady_from=1.5)
FIG9_A, FIG9_F0, FIG9_F1, FIG9_T = 1.5e-3, 0.5, 10.0, 200.0


# ====================================================================== small, tested helpers
def _inf(x) -> np.ndarray:
    a = np.asarray(x, float)
    return np.where(np.isnan(a), np.inf, a)


def _fin(x: float) -> float:
    x = float(x)
    return x if math.isfinite(x) else math.nan


def settle_summary(times) -> dict:
    """Median, 95th percentile and share never settled of per-run settling times (NaN = never).

    A never-settled run counts as infinitely slow, so the median (p95) is NaN exactly when the
    quantile reaches a never-settled run (about half (5 %) of the runs or more never settled).
    """
    a = _inf(times)
    if a.size == 0:
        return {"median": math.nan, "p95": math.nan, "never": math.nan}
    return {"median": _quantile(a, 0.5), "p95": _quantile(a, 0.95),
            "never": float(np.mean(np.isinf(a)))}


def _quantile(a, q: float) -> float:
    """Linear-interpolation quantile (numpy's default) of values that may be +inf; NaN where it
    touches an infinite value."""
    a = np.sort(np.asarray(a, float).ravel())
    pos = q * (a.size - 1)
    lo, hi = int(math.floor(pos)), int(math.ceil(pos))
    w = pos - lo
    if w == 0.0 or lo == hi:
        return _fin(a[lo])
    return _fin(a[lo] + w * (a[hi] - a[lo])) if math.isfinite(a[hi]) else math.nan


def select_tuning(points: list[dict], ours_settle: float, factor: float = TUNING_FACTOR) -> int:
    """The tuning rule of the tables: among the grid points whose median settling time is within
    `factor` x ours, the one with the smallest steady RMSE; if none is that fast, the fastest
    point (ties: smaller RMSE). points: [{"settle": median s (NaN = never), "rmse": Hz}, ...].
    Returns the index into points."""
    if not points:
        raise ValueError("empty grid")
    s = _inf([p["settle"] for p in points])
    r = _inf([p["rmse"] for p in points])
    limit = factor * ours_settle * (1 + 1e-9)  # (boundary included, despite rounding)
    fast = np.flatnonzero(s <= limit) if math.isfinite(ours_settle) else \
        np.flatnonzero(np.isfinite(s))
    if fast.size:
        return int(fast[np.lexsort((s[fast], r[fast]))[0]])
    return int(np.lexsort((r, s))[0])


def settle_at_rmse(points: list[dict], rmse: float) -> float:
    """Median settling time a method needs to reach a steady RMSE <= `rmse`, from its trade-off
    grid: the fastest grid point with RMSE <= rmse, improved by log-linear interpolation along
    the lower-left (Pareto) front between the neighbouring points that bracket `rmse`.
    inf when no grid point (and no interpolation) reaches that RMSE."""
    pts = [(float(p["settle"]), float(p["rmse"])) for p in points
           if math.isfinite(p["settle"]) and math.isfinite(p["rmse"]) and p["rmse"] > 0]
    best = min((s for s, r in pts if r <= rmse), default=math.inf)
    # Pareto front: sorted by settling time, keep strictly decreasing RMSE
    front = []
    for s, r in sorted(pts):
        if not front or r < front[-1][1]:
            front.append((s, r))
    for (s0, r0), (s1, r1) in zip(front, front[1:]):
        if r1 <= rmse <= r0:
            w = (math.log(r0) - math.log(rmse)) / (math.log(r0) - math.log(r1))
            best = min(best, s0 + w * (s1 - s0))
    return best


def breakdown(snrs, rel_rmse, never, rmse_limit: float = BREAK_RMSE,
              never_limit: float = BREAK_NEVER) -> dict:
    """Where a method breaks down in a noise sweep.

    broken at an SNR: share never settled > never_limit or relative steady RMSE > rmse_limit.
    works_down_to: the lowest SNR from which on (upwards) no tested SNR is broken (NaN: broken
    at the highest SNR); broken_at: the highest broken SNR (NaN: never broken).
    """
    snrs = np.asarray(snrs, float)
    order = np.argsort(snrs)
    snrs = snrs[order]
    bad = (_inf(rel_rmse)[order] > rmse_limit) | (np.asarray(never, float)[order] > never_limit)
    if not bad.any():
        return {"works_down_to": float(snrs[0]), "broken_at": math.nan,
                "broken": [bool(b) for b in bad]}
    last_bad = int(np.flatnonzero(bad)[-1])
    works = float(snrs[last_bad + 1]) if last_bad + 1 < snrs.size else math.nan
    return {"works_down_to": works, "broken_at": float(snrs[last_bad]),
            "broken": [bool(b) for b in bad[np.argsort(order)]]}


def crb_span(key: str, params: dict, f: float) -> tuple[float, str]:
    """Data span (s) used for a method's Cramer-Rao bound at frequency f, and how it is chosen.

    ours: its planned window, window_periods / f; idft: its window; zc: its window, but at least
    the (min_crossings - 1) half periods it always uses; the ANFs have no window, so an
    exponential memory of time constant tau is taken as equivalent to a rectangular window of
    2 tau (equal noise bandwidth): Regalia tau = 1/((1 - forgetting) fs) (its RLS forgetting),
    HOD tau = 1/gamma (its normalised adaptation law is theta' ~ -gamma (theta - w) near lock).
    """
    if key.startswith("ours"):
        return params.get("window_periods", 1.2) / f, "window_periods / f"
    if key == "idft":
        return params["window"], "DFT window"
    if key == "zc":
        w = max(params["window"], (params.get("min_crossings", 3) - 1) / (2 * f))
        return w, "max(window, (min_crossings - 1) half periods)"
    if key == "regalia":
        return 2.0 / ((1.0 - params["forgetting"]) * FS), "2 tau, tau = 1/((1 - lambda) fs)"
    if key == "hod":
        return 2.0 / params["gamma"], "2 tau, tau = 1/gamma"
    raise ValueError(key)


def ours_ops(kind: str) -> dict:
    """flop_count of our estimator's step: {"arithmetic", "total", "by_kind"}."""
    c = flop_count(WindowedEstimator(EstimatorConfig(kind=kind)).step_function())
    arith = sum(v for k, v in c.items() if k in ARITHMETIC_OPS)
    return {"arithmetic": int(arith), "total": int(c["total"]),
            "by_kind": {k: int(v) for k, v in c.items() if k != "total"}}


def target(value: float, limit: float, note: str = "") -> dict:
    """{"value", "limit", "pass": value <= limit} (NaN fails, inf fails)."""
    v = float(value)
    return {"value": v, "limit": float(limit), "pass": bool(v <= limit), "note": note}


# =================================================================================== methods
@dataclass
class Method:
    key: str
    label: str
    runner: Callable  # Y (runs, n) -> (f_hat, valid) arrays (runs, n)
    params: dict = field(default_factory=dict)
    ops: dict | None = None  # {"arithmetic", "total"}


def _ours(kind: str = "harmonic", **kw) -> Method:
    cfg = EstimatorConfig(kind=kind, **kw)
    est = WindowedEstimator(cfg)

    def runner(Y):
        tr = est.run(Y, FS)
        return tr.f_hat, tr.valid

    key = "ours" if kind == "harmonic" else "ours-chirp"
    return Method(key, f"ours ({kind})", runner, {"window_periods": cfg.window_periods, **kw})


def _baseline(key: str, params: dict) -> Method:
    est = BASELINES[key](**params)
    ops = est.ops_per_sample(FS)

    def runner(Y):
        tr = est.run(Y, FS)
        return tr.f_hat, tr.valid

    return Method(key, BASELINE_LABELS[key], runner, {**est.params(), **params},
                  {"arithmetic": ops, "total": ops})


def _paper_harmonic() -> Method:
    def runner(Y):
        tr = growing.run_harmonic(Y, FS)
        return tr.f_hat, tr.valid

    return Method("paper", "paper (growing, Eqs. 12-13)", runner)


def _paper_chirp(batch: int = 4) -> Method:
    def runner(Y):
        F = np.empty_like(Y)
        V = np.empty(Y.shape, bool)
        for i in range(0, Y.shape[0], batch):
            tr = growing.run_chirp(Y[i:i + batch], FS)
            F[i:i + batch], V[i:i + batch] = tr.f_hat, tr.valid
        return F, V

    return Method("paper-chirp", "paper (growing chirp, Eqs. 17-19)", runner)


def _band(F, V, q=(0.05, 0.95)):
    """Per-sample quantiles over runs of the valid estimates (NaN where none is valid)."""
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanquantile(np.where(V, F, np.nan), q, axis=0)


# ================================================================================ signal sets
def _phases(rng, runs):
    return rng.uniform(0.0, 2 * math.pi, runs)


def _batch(make, variance, rng, runs):
    """(t, Y (runs, n), f_true, first signal) from make(phase), noise of `variance`."""
    ph = _phases(rng, runs)
    sigs = [make(p) for p in ph]
    Y = np.stack([s.with_noise(variance, rng).y for s in sigs])
    return sigs[0].t, Y, sigs[0].f_true, sigs[0]


def fig9_signal(duration: float, phase: float = 0.0) -> signals.Signal:
    """The Fig. 9 chirp (1.5 mm, 0.5 -> 10 Hz in 200 s), its first `duration` seconds."""
    f_end = FIG9_F0 + (FIG9_F1 - FIG9_F0) * duration / FIG9_T
    return signals.chirp(FIG9_A, FIG9_F0, f_end, duration, FS, phase)


# ============================================================================ per-case metrics
def _settle_runs(t, F, V, f_true, t_start=0.0, t_end=None):
    return np.array([metrics.settling_time(t, F[r], f_true, TOL, t_start=t_start, t_end=t_end,
                                           valid=V[r]) for r in range(F.shape[0])])


def _steady(t, F, f_true, t_from, t_to=None):
    st = [metrics.steady_stats(t, F[r], f_true, t_from, t_to) for r in range(F.shape[0])]
    bias = float(np.mean([s["bias"] for s in st]))
    rmse = float(math.sqrt(np.mean([s["rmse"] ** 2 for s in st])))
    runs = [s["rmse"] for s in st]
    return {"bias": bias, "std": math.sqrt(max(rmse**2 - bias**2, 0.0)), "rmse": rmse,
            "max_rel": float(np.max([s["max_rel"] for s in st])),
            "run_rmse_median": float(np.median(runs)), "run_rmse_max": float(np.max(runs))}


def _harmonic_case(t, F, V, f, steady_from):
    settle = _settle_runs(t, F, V, np.full_like(t, f))
    out = {**settle_summary(settle), **_steady(t, F, np.full_like(t, f), steady_from)}
    out["rel_rmse"] = out["rmse"] / f
    return out, settle


# ==================================================================================== the run
def run(out_dir: Path, runs: int = 200, seed: int = 2026, quick: bool = False,
        log=print) -> dict:
    """Run the benchmark, write the report, JSON and figures to out_dir; return all numbers."""
    import matplotlib

    matplotlib.use("Agg")
    t_all = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if quick:
        runs = min(runs, 20)
    from ..model.formulas import formulas
    from ..model.rigfile import load_rig

    f_tr = formulas(load_rig()).f_tr
    cfg = {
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
    seqs = dict(zip(["fig5", "long", "fig8", "fig9", "sweep", "cwin", "figs"],
                    np.random.SeedSequence(seed).spawn(7)))
    rng = {k: np.random.default_rng(s) for k, s in seqs.items()}
    timing: dict = {}
    res: dict = {"config": cfg, "timing": timing, "sources": _source_hashes()}
    traces: dict = {}  # run-0 traces for the figures

    def tick(name, t0):
        timing[name] = time.perf_counter() - t0
        log(f"[bench] {name}: {timing[name]:.1f} s")

    ops_h, ops_c = ours_ops("harmonic"), ours_ops("chirp")
    res["ops"] = {"ours": ops_h, "ours-chirp": ops_c}

    # ---------------------------------------------------------------- 1 + 6: Fig. 5 and tuning
    # One record per run of the Fig. 5 tone, TRADEOFF_DURATION long. Every method is causal, so
    # its first 3 s are exactly the Fig. 5 case (table 1); the trade-off grid is measured on the
    # whole record (steady RMSE over its last 1.5 s), so that the slow tunings (windows up to
    # 4 s) are not judged on their start-up.
    t0 = time.perf_counter()
    A, f5, var = FIG5["amplitude"], FIG5["f"], signals.PAPER_NOISE_VARIANCE
    tT, YT, _, _ = _batch(lambda p: signals.harmonic(A, f5, cfg["tradeoff_duration"], FS, p),
                          var, rng["fig5"], runs)
    n5 = int(round(FIG5["duration"] * FS))
    t5, Y5 = tT[:n5], YT[:, :n5]
    steady_T = cfg["tradeoff_duration"] - 1.5

    def both(F, V):
        """(Fig. 5 case stats on the first 3 s, trade-off stats on the whole record)."""
        st5, _ = _harmonic_case(t5, F[:, :n5], V[:, :n5], f5, FIG5["steady_from"])
        stT, _ = _harmonic_case(tT, F, V, f5, steady_T)
        return st5, {"settle": stT["median"], "p95": stT["p95"], "never": stT["never"],
                     "rmse": stT["rmse"]}

    ours_curve = []
    ours_default = None
    for wp in cfg["ours_window_periods"]:
        F, V = _ours("harmonic", window_periods=wp).runner(YT)
        st5, pt = both(F, V)
        ours_curve.append({"window_periods": wp, **pt})
        if abs(wp - 1.2) < 1e-12:
            ours_default = (st5, pt, _band(F[:, :n5], V[:, :n5]))
    if ours_default is None:  # 1.2 not in the list: run the default
        F, V = _ours("harmonic").runner(YT)
        st5, pt = both(F, V)
        ours_default = (st5, pt, _band(F[:, :n5], V[:, :n5]))
    del F, V
    ours_settle, ours_rmse_T = ours_default[1]["settle"], ours_default[1]["rmse"]
    tuning: dict = {}
    base_fig5: dict = {}
    for key in BASELINE_KEYS:
        grid = tradeoff_grid(key)
        pts, st5s = [], []
        for params in grid:
            F, V = _baseline(key, params).runner(YT)
            st5, pt = both(F, V)
            pts.append({"params": params, **pt})
            st5s.append(st5)
        i = select_tuning(pts, ours_settle)
        tuning[key] = {"grid": pts, "selected": i, "params": grid[i],
                       "within_factor": bool(_inf(pts[i]["settle"]) <= TUNING_FACTOR * ours_settle),
                       "settle_at_our_rmse": settle_at_rmse(pts, ours_rmse_T)}
        base_fig5[key] = st5s[i]
    del YT
    res["tradeoff"] = {"duration": cfg["tradeoff_duration"], "steady_from": steady_T,
                       "ours": ours_curve, "ours_settle": ours_settle, "ours_rmse": ours_rmse_T,
                       "baselines": tuning}
    methods_h = {"ours": _ours("harmonic"), "paper": _paper_harmonic(),
                 **{k: _baseline(k, tuning[k]["params"]) for k in BASELINE_KEYS}}
    methods_h["ours"].ops = {"arithmetic": ops_h["arithmetic"], "total": ops_h["total"]}
    fig5_rows: dict = {"ours": ours_default[0], **base_fig5}
    Fp, Vp = methods_h["paper"].runner(Y5)
    fig5_rows["paper"], _ = _harmonic_case(t5, Fp, Vp, f5, FIG5["steady_from"])
    traces["fig5"] = {"t": t5, "band": ours_default[2]}
    tt = t5[t5 >= FIG5["steady_from"]]
    for key, row in fig5_rows.items():
        m = methods_h[key]
        if key == "paper":
            span, how = math.inf, "elapsed time (growing window)"
        else:
            span, how = crb_span(key, m.params, f5)
        # the span at time t is at most the elapsed time; CRB^2 averaged over the steady interval
        crb = math.sqrt(np.mean([metrics.crb_frequency_std(
            A, var, max(int(round(min(span, x) * FS)), 2), FS) ** 2 for x in tt]))
        row.update({"crb": crb, "crb_span": span if math.isfinite(span) else float(tt.mean()),
                    "crb_span_rule": how, "rmse_over_crb": row["rmse"] / crb,
                    "ops_arithmetic": m.ops["arithmetic"] if m.ops else math.nan,
                    "ops_total": m.ops["total"] if m.ops else math.nan,
                    "params": m.params})
    res["fig5"] = {k: fig5_rows[k] for k in methods_h}
    tick("fig5 + tuning", t0)

    # ----------------------------------------------------------------------- 2: the long run
    if cfg["long_runs"]:
        t0 = time.perf_counter()
        tL, YL, _, _ = _batch(lambda p: signals.harmonic(A, f5, cfg["long_duration"], FS, p),
                              var, rng["long"], cfg["long_runs"])
        F, V = methods_h["ours"].runner(YL)
        fl = np.full_like(tL, f5)
        settle = _settle_runs(tL, F, V, fl)
        per = []
        for r in range(F.shape[0]):
            s = settle[r]
            sel = tL >= (s if math.isfinite(s) else np.inf)
            rel = np.abs(F[r, sel] / f5 - 1.0)
            per.append({"settle": _fin(s), "max_rel": float(rel.max()) if rel.size else math.nan,
                        "outside": float(np.mean(rel > TOL)) if rel.size else math.nan,
                        "valid": float(np.mean(V[r, sel])) if rel.size else math.nan})
        res["long"] = {"runs": per,
                       "max_rel": float(np.max(_inf([p["max_rel"] for p in per]))),
                       "outside": float(np.max(_inf([p["outside"] for p in per]))),
                       "never": float(np.mean(~np.isfinite(settle)))}
        del YL, F, V
        tick("long run", t0)

    # ------------------------------------------------------------------- 3: Fig. 8 piecewise
    t0 = time.perf_counter()
    seg = cfg["fig8_segment"]
    t8, Y8, f8, s8 = _batch(lambda p: signals.fig8(FS, seg, p), var, rng["fig8"], runs)
    steps = list(s8.meta["steps"])
    bounds = steps + [t8[-1] + 1.0 / FS]
    res["fig8"] = {}
    traces["fig8"] = {"t": t8, "f_true": f8}
    for key, m in methods_h.items():
        F, V = m.runner(Y8)
        row = {"steps": []}
        for k, ts in enumerate(steps):
            st = settle_summary(_settle_runs(t8, F, V, f8, ts, bounds[k + 1]))
            ws = np.array([metrics.wrong_side_time(t8, F[r], f8, f_tr, ts, bounds[k + 1])
                           for r in range(F.shape[0])])
            row["steps"].append({"t_step": ts, "f_from": float(f8[int(ts * FS) - 1]),
                                 "f_to": float(f8[int(ts * FS)]), **st,
                                 "wrong_median": float(np.median(ws)),
                                 "wrong_max": float(np.max(ws))})
        res["fig8"][key] = row
        if key in ("ours", "paper"):
            traces["fig8"][key] = np.where(V[0], F[0], np.nan)
            traces["fig8"][key + "_held"] = F[0].copy()
        del F, V
    del Y8
    tick("fig8 piecewise", t0)

    # ------------------------------------------------------------------------ 4: Fig. 9 chirp
    t0 = time.perf_counter()
    dur9 = cfg["fig9_duration"]
    t9, Y9, f9, _ = _batch(lambda p: fig9_signal(dur9, p), var, rng["fig9"], cfg["fig9_runs"])
    methods_c = {"ours-chirp": _ours("chirp"), "ours": _ours("harmonic"),
                 "paper-chirp": _paper_chirp(), **{k: methods_h[k] for k in BASELINE_KEYS}}
    methods_c["ours-chirp"].ops = {"arithmetic": ops_c["arithmetic"], "total": ops_c["total"]}
    methods_c["ours"].ops = methods_h["ours"].ops
    res["fig9"] = {}
    traces["fig9"] = {"t": t9, "f_true": f9}
    after = t9 >= 2.0
    for key, m in methods_c.items():
        t1 = time.perf_counter()
        Yk = Y9[:cfg["fig9_paper_runs"]] if key == "paper-chirp" else Y9
        F, V = m.runner(Yk)
        conv = np.array([metrics.converged_time(t9, F[r], f9, TOL, valid=V[r])
                         for r in range(F.shape[0])])
        se, se_rel, cnt, mx = 0.0, 0.0, 0, []
        for r in range(F.shape[0]):
            if math.isfinite(conv[r]):
                sel = t9 >= conv[r]
                e = F[r, sel] - f9[sel]
                se += float(np.sum(e**2))
                se_rel += float(np.sum((e / f9[sel]) ** 2))
                cnt += e.size
                mx.append(float(np.max(np.abs(e / f9[sel]))))
        rel2 = (F[:, after] / f9[after] - 1.0)
        res["fig9"][key] = {
            "runs": int(F.shape[0]), **settle_summary(conv),
            "rmse_after_conv": math.sqrt(se / cnt) if cnt else math.nan,
            "rel_rmse_after_conv": math.sqrt(se_rel / cnt) if cnt else math.nan,
            "max_rel_after_conv": max(mx) if mx else math.nan,
            "rel_rmse_after_2s": float(np.sqrt(np.mean(rel2**2))),
            "max_rel_after_2s": float(np.max(np.abs(rel2))),
            "ops_arithmetic": m.ops["arithmetic"] if m.ops else math.nan,
            "ops_total": m.ops["total"] if m.ops else math.nan,
            "seconds": time.perf_counter() - t1}
        traces["fig9"][key] = np.where(V[0], F[0], np.nan)
        del F, V, rel2
    del Y9
    tick("fig9 chirp", t0)

    # ------------------------------------------------------------------------ 5: noise sweep
    t0 = time.perf_counter()
    snrs = cfg["snrs"]
    ph = _phases(rng["sweep"], runs)
    Ys = []
    for snr in snrs:
        v = metrics.variance_for_snr(A, snr)
        Ys += [signals.harmonic(A, f5, FIG5["duration"], FS, p).with_noise(v, rng["sweep"]).y
               for p in ph]
    Ys = np.stack(Ys)
    sweep: dict = {}
    for key, m in methods_h.items():
        F, V = m.runner(Ys)
        rows = []
        for i, snr in enumerate(snrs):
            sl = slice(i * runs, (i + 1) * runs)
            st, _ = _harmonic_case(t5, F[sl], V[sl], f5, FIG5["steady_from"])
            rows.append({"snr": snr, "variance": metrics.variance_for_snr(A, snr),
                         "rel_rmse": st["rel_rmse"], "settle": st["median"],
                         "never": st["never"], "typical_rel_rmse": st["run_rmse_median"] / f5,
                         "worst_run_rel_rmse": st["run_rmse_max"] / f5})
        b = breakdown(snrs, [r["rel_rmse"] for r in rows], [r["never"] for r in rows])
        bt = breakdown(snrs, [r["typical_rel_rmse"] for r in rows], [r["never"] for r in rows])
        sweep[key] = {"rows": rows, **{k: v for k, v in b.items() if k != "broken"},
                      "typical_works_down_to": bt["works_down_to"],
                      "typical_broken_at": bt["broken_at"]}
        for r, br in zip(rows, b["broken"]):
            r["broken"] = br
        del F, V
    del Ys
    res["sweep"] = sweep
    tick("noise sweep", t0)

    # -------------------------------------------------------- 7: single-window chirp annihilator
    t0 = time.perf_counter()
    res["chirp_windows"] = _chirp_windows(cfg["chirp_windows"], cfg["chirp_window_runs"], var,
                                          rng["cwin"])
    tick("chirp windows", t0)

    # ------------------------------------------------------------------------------ 9: targets
    res["targets"] = _targets(res, quick)
    res["wins"] = _baseline_wins(res)

    # ------------------------------------------------------------------------------ 8: figures
    t0 = time.perf_counter()
    res["figures"] = _figures(out_dir, res, traces, rng["figs"], var)
    tick("figures", t0)
    timing["total"] = time.perf_counter() - t_all
    md = _report(res)
    (out_dir / "estimators.md").write_text(md)
    (out_dir / "estimators.json").write_text(json.dumps(_jsonable(res), indent=1,
                                                        allow_nan=False))
    log(_tables_text(res))
    log(f"[bench] total {timing['total']:.1f} s; report {out_dir / 'estimators.md'}")
    return res


def _source_hashes() -> dict:
    """sha256 (first 12 hex digits) of the modules the numbers depend on (provenance)."""
    import hashlib

    root = Path(__file__).resolve().parent.parent
    files = ["signals.py", "bench/metrics.py", "bench/estimators.py", "estimators/windowed.py",
             "estimators/config.py", "estimators/kernels.py", "estimators/growing.py",
             "estimators/baselines.py", "estimators/derive.py"]
    return {f: hashlib.sha256((root / f).read_bytes()).hexdigest()[:12] for f in files
            if (root / f).exists()}


# ============================================================== 7: the chirp window, per window
def _chirp_windows(windows, runs, var, rng) -> list[dict]:
    """Single-window third-order annihilator (kernels.design('chirp', 3, 4)) on windows of the
    Fig. 9 chirp: relative RMSE of the window-end frequency against its Cramer-Rao bound."""
    des = design("chirp", 3, 4)
    phi1, phi2 = 2 * math.pi * FIG9_F0, math.pi * (FIG9_F1 - FIG9_F0) / FIG9_T
    out = []
    for t0, L in windows:
        ph = _phases(rng, runs)
        # the Fig. 9 chirp from t0: phi(t0 + s) = phi(t0) + phi'(t0) s + phi2 s^2
        segs = [signals.chirp_phi(FIG9_A, p + phi1 * t0 + phi2 * t0**2, phi1 + 2 * phi2 * t0,
                                  phi2, L + 1.0 / FS, FS) for p in ph]
        clean = np.stack([s.y for s in segs])
        noisy = np.stack([s.with_noise(var, rng).y for s in segs])
        f_end = float(segs[0].f_true[-1])
        n = clean.shape[1]
        N = float(n)
        res = {}
        for name, Y in (("clean", clean), ("noisy", noisy)):
            u = np.arange(n) / N
            mu = {j: (Y * u**j).sum(axis=1) / N for j in des.used_moments}
            G = functionals(des, scaled_moments(des.used_moments, mu, N / (n - 1)), Y[:, 0],
                            Y[:, -1], 0.5 / N)
            with np.errstate(all="ignore"):
                x, rho, _ = solve_window(des, G)
                p1, p2 = np.asarray(x[0]), np.asarray(x[1])
                sq = np.sqrt(np.maximum(p1, 1e-300))
                f = (sq + 2 * p2 / sq) / (2 * math.pi * (n - 1) / FS)
            f = np.where(p1 > 0, f, 0.0)
            res[name] = (f, np.asarray(rho))
        e = res["noisy"][0] / f_end - 1.0
        eta = FIG9_A**2 / (2 * var)
        crb = math.sqrt(192 * FS**2 / (eta * N**3)) / (2 * math.pi)
        rel_rmse = float(np.sqrt(np.mean(e**2)))
        out.append({"t0": t0, "L": L, "n": n, "f_end": f_end,
                    "periods": float((phi1 + 2 * phi2 * (t0 + L / 2)) * L / (2 * math.pi)),
                    "clean_rel_err": float(np.max(np.abs(res["clean"][0] / f_end - 1.0))),
                    "rel_bias": float(np.mean(e)), "rel_rmse": rel_rmse,
                    "rel_crb": crb / f_end, "rmse_over_crb": rel_rmse / (crb / f_end),
                    "rho_median": float(np.median(res["noisy"][1]))})
    return out


# ==================================================================================== targets
def _targets(res: dict, quick: bool) -> dict:
    f5 = res["fig5"]["ours"]
    T = {
        "fig5_settle_median": target(f5["median"], 0.25, note="s, Fig. 5 case, median over runs"),
        "fig5_settle_p95": target(f5["p95"], 0.35, note="s, 95th percentile"),
        "fig5_rmse_over_crb": target(f5["rmse_over_crb"], 2.0,
                                     note="steady RMSE / CRB of the 0.6 s window"),
    }
    if "long" in res:
        T["long_run_within_2pct"] = target(res["long"]["max_rel"], TOL,
                                           note="max relative error after settling, 600 s runs")
    st = res["fig8"]["ours"]["steps"]
    T["fig8_resettle_median"] = target(max(_inf([s["median"] for s in st])), 0.3,
                                       note="s, worst of the two steps")
    T["fig8_wrong_side"] = target(max(s["wrong_max"] for s in st), 0.3,
                                  note="s, worst run and worst step")
    f9 = res["fig9"]["ours-chirp"]
    T["fig9_converged_p95"] = target(float(_inf(f9["p95"])), 2.0,
                                     note="s, ours (chirp), 95th percentile")
    T["fig9_within_2pct_after_2s"] = target(f9["max_rel_after_2s"], TOL,
                                            note="worst run, max relative error for t >= 2 s")
    ours_s, ours_r = res["tradeoff"]["ours_settle"], res["tradeoff"]["ours_rmse"]
    tb = res["tradeoff"]["baselines"]
    for name, keys in (("faster_than_best_anf", ANF_KEYS), ("faster_than_dft_zc", BLOCK_KEYS)):
        lim = min(tb[k]["settle_at_our_rmse"] for k in keys)
        best = min(keys, key=lambda k: tb[k]["settle_at_our_rmse"])
        t = target(ours_s, lim, note=f"s: ours median settling vs the fastest {'/'.join(keys)} "
                                    f"tuning reaching our steady RMSE ({ours_r:.2e} Hz); "
                                    f"best: {best}")
        t["pass"] = bool(math.isfinite(ours_s) and ours_s < lim)
        T[name] = t
    ops = res["ops"]
    # floating-point arithmetic per sample; comparisons, logic and selects (if_else) are
    # reported beside it (the "ops total" column), not as floating-point operations
    T["flops_harmonic"] = target(ops["ours"]["arithmetic"], 200,
                                 note=f"per sample (plus {ops['ours']['total'] - ops['ours']['arithmetic']}"
                                      f" comparisons/logic/selects)")
    T["flops_chirp"] = target(ops["ours-chirp"]["arithmetic"], 1500,
                              note=f"per sample (plus {ops['ours-chirp']['total'] - ops['ours-chirp']['arithmetic']}"
                                   f" comparisons/logic/selects)")
    return T


def _baseline_wins(res: dict) -> list[str]:
    """Plain statements of every place where a baseline beats ours (computed)."""
    wins = []

    def cmp(case, metric, ours, base, key, unit, fmt="{:.3g}"):
        o, b = float(_inf(ours)), float(_inf(base))
        # better by more than 1 % (or, for the SNR, by a sweep step) counts; less is a tie
        if (b < o - 1e-9) if unit == "dB" else (b < o * (1 - 0.01) if o > 0 else b < o):
            wins.append(f"{case}: {BASELINE_LABELS[key]} ({key}) has the better {metric}: "
                        f"{fmt.format(float(b))} vs ours {fmt.format(float(o))} {unit}")

    f5 = res["fig5"]
    for k in BASELINE_KEYS:
        cmp("Fig. 5 case", "median settling time", f5["ours"]["median"], f5[k]["median"], k, "s")
        cmp("Fig. 5 case", "p95 settling time", f5["ours"]["p95"], f5[k]["p95"], k, "s")
        cmp("Fig. 5 case", "steady RMSE", f5["ours"]["rmse"], f5[k]["rmse"], k, "Hz")
        cmp("Fig. 5 case", "cost (total ops/sample)", f5["ours"]["ops_total"], f5[k]["ops_total"],
            k, "ops")
        tb = res["tradeoff"]["baselines"][k]
        cmp("Trade-off (Fig. 5 case)", "median settling at our steady RMSE",
            res["tradeoff"]["ours_settle"], tb["settle_at_our_rmse"], k, "s")
        for i, (so, sb) in enumerate(zip(res["fig8"]["ours"]["steps"], res["fig8"][k]["steps"])):
            cmp(f"Fig. 8 step {i + 1}", "median re-settling", so["median"], sb["median"], k, "s")
            cmp(f"Fig. 8 step {i + 1}", "worst wrong-side time", so["wrong_max"], sb["wrong_max"],
                k, "s")
        f9o, f9b = res["fig9"]["ours-chirp"], res["fig9"][k]
        cmp("Fig. 9 chirp", "median converged time", f9o["median"], f9b["median"], k, "s")
        cmp("Fig. 9 chirp", "relative RMSE after 2 s", f9o["rel_rmse_after_2s"],
            f9b["rel_rmse_after_2s"], k, "")
        so, sb = res["sweep"]["ours"], res["sweep"][k]
        cmp("Noise sweep", "lowest working SNR", so["works_down_to"], sb["works_down_to"], k, "dB")
    return wins


# ================================================================================= formatting
def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def _f(x, fmt="{:.3g}", pct=False, nan="never"):
    if x is None:
        return "n/a"
    x = float(x)
    if math.isnan(x):
        return nan if not pct else "n/a"
    if math.isinf(x):
        return "inf"
    return (f"{100 * x:.1f} %" if pct else fmt.format(x))


def _md_table(headers, rows) -> str:
    cells = [[str(c) for c in r] for r in rows]
    w = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h)
         for i, h in enumerate(headers)]
    line = lambda r: "| " + " | ".join(c.ljust(w[i]) for i, c in enumerate(r)) + " |"  # noqa
    return "\n".join([line(headers), "| " + " | ".join("-" * x for x in w) + " |",
                      *(line(r) for r in cells)])


def _label(key):
    return {"ours": "ours (harmonic)", "ours-chirp": "ours (chirp)", "paper": "paper (growing)",
            "paper-chirp": "paper (growing chirp)"}.get(key, key)


def _tables(res: dict) -> dict:
    T = {}
    rows = []
    for k, r in res["fig5"].items():
        rows.append([_label(k), _f(r["median"]), _f(r["p95"]), _f(r["never"], pct=True),
                     _f(r["bias"], "{:.2e}"), _f(r["std"], "{:.2e}"), _f(r["rmse"], "{:.2e}"),
                     _f(r["crb_span"], "{:.2f}"), _f(r["crb"], "{:.2e}"),
                     _f(r["rmse_over_crb"], "{:.2f}"), _f(r["ops_arithmetic"], "{:.0f}", nan="n/a"),
                     _f(r["ops_total"], "{:.0f}", nan="n/a")])
    T["fig5"] = _md_table(["method", "settle med s", "settle p95 s", "never", "bias Hz",
                           "std Hz", "RMSE Hz", "CRB span s", "CRB Hz", "RMSE/CRB",
                           "ops arith", "ops total"], rows)
    if "long" in res:
        rows = [[i, _f(p["settle"]), _f(p["max_rel"], pct=True), _f(p["outside"], "{:.2e}"),
                 _f(p["valid"], pct=True)] for i, p in enumerate(res["long"]["runs"])]
        T["long"] = _md_table(["run", "settle s", "max rel. err after settling",
                               "fraction outside 2 %", "valid"], rows)
    rows = []
    for k, r in res["fig8"].items():
        row = [_label(k)]
        for s in r["steps"]:
            row += [_f(s["median"]), _f(s["p95"]), _f(s["never"], pct=True),
                    _f(s["wrong_median"]), _f(s["wrong_max"])]
        rows.append(row)
    hd = ["method"]
    for i, s in enumerate(next(iter(res["fig8"].values()))["steps"]):
        tag = f"{i + 1} ({s['f_from']:g}->{s['f_to']:g} Hz)"
        hd += [f"step {tag} med s", "p95 s", "never", "wrong-side med s", "wrong-side max s"]
    T["fig8"] = _md_table(hd, rows)
    rows = []
    for k, r in res["fig9"].items():
        rows.append([_label(k), r["runs"], _f(r["median"]), _f(r["p95"]),
                     _f(r["never"], pct=True), _f(r["rmse_after_conv"], "{:.2e}"),
                     _f(r["rel_rmse_after_conv"], pct=True), _f(r["max_rel_after_conv"], pct=True),
                     _f(r["rel_rmse_after_2s"], pct=True), _f(r["max_rel_after_2s"], pct=True),
                     _f(r["ops_total"], "{:.0f}", nan="n/a")])
    T["fig9"] = _md_table(["method", "runs", "conv med s", "conv p95 s", "never",
                           "RMSE after conv Hz", "rel RMSE after conv", "max rel after conv",
                           "rel RMSE t>=2 s", "max rel t>=2 s", "ops total"], rows)
    snrs = res["config"]["snrs"]
    rows = []
    for k, r in res["sweep"].items():
        rows.append([_label(k)] + [
            ("**" if x["broken"] else "") + f"{_f(x['rel_rmse'], pct=True)} / {_f(x['settle'])}"
            f" / {_f(x['never'], pct=True)}" + ("**" if x["broken"] else "") for x in r["rows"]]
            + [_f(r["works_down_to"], "{:g}"), _f(r["broken_at"], "{:g}").replace("never", "-"),
               _f(r["typical_works_down_to"], "{:g}")])
    T["sweep"] = _md_table(["method"] + [f"{s:g} dB" for s in snrs]
                           + ["works down to dB", "broken at dB", "typical run: works down to dB"],
                           rows)
    rows = [[_label(k)] + [f"{_f(x['typical_rel_rmse'], pct=True)} / "
                           f"{_f(x['worst_run_rel_rmse'], pct=True)}" for x in r["rows"]]
            for k, r in res["sweep"].items()]
    T["sweep_runs"] = _md_table(["method"] + [f"{s:g} dB" for s in snrs], rows)
    rows = []
    o = res["tradeoff"]
    for p in o["ours"]:
        rows.append(["ours", f"window_periods={p['window_periods']:g}", _f(p["settle"]),
                     _f(p["p95"]), _f(p["never"], pct=True), _f(p["rmse"], "{:.2e}"), ""])
    for k, b in o["baselines"].items():
        for i, p in enumerate(b["grid"]):
            rows.append([k, ", ".join(f"{a}={v:g}" for a, v in p["params"].items()),
                         _f(p["settle"]), _f(p["p95"]), _f(p["never"], pct=True),
                         _f(p["rmse"], "{:.2e}"), "selected" if i == b["selected"] else ""])
    T["tradeoff"] = _md_table(["method", "tuning", "settle med s", "p95 s", "never", "RMSE Hz",
                               ""], rows)
    rows = [[k, _f(b["settle_at_our_rmse"]), ", ".join(f"{a}={v:g}" for a, v in
                                                      b["params"].items()),
             "yes" if b["within_factor"] else "no (fastest point)"]
            for k, b in o["baselines"].items()]
    T["tuning"] = _md_table(["baseline", "settle med at our RMSE s", "selected tuning",
                             f"within {TUNING_FACTOR:g}x our settling"], rows)
    rows = [[_f(w["t0"], "{:g}"), _f(w["L"], "{:g}"), w["n"], _f(w["periods"], "{:.2f}"),
             _f(w["f_end"], "{:.4g}"), _f(w["clean_rel_err"], "{:.2e}"),
             _f(w["rel_bias"], "{:.2e}"), _f(w["rel_rmse"], "{:.2e}"), _f(w["rel_crb"], "{:.2e}"),
             _f(w["rmse_over_crb"], "{:.1f}"), _f(w["rho_median"], "{:.2e}")]
            for w in res["chirp_windows"]]
    T["chirp_windows"] = _md_table(["t0 s", "L s", "samples", "periods", "f end Hz",
                                    "noise-free max rel err", "rel bias", "rel RMSE", "rel CRB",
                                    "RMSE/CRB", "median rho"], rows)
    rows = [[k, _f(t["value"], "{:.4g}"), _f(t["limit"], "{:g}"),
             "PASS" if t["pass"] else "FAIL", t["note"]] for k, t in res["targets"].items()]
    T["targets"] = _md_table(["target", "value", "limit", "verdict", "note"], rows)
    return T


def _tables_text(res: dict) -> str:
    T = _tables(res)
    names = {"fig5": "1. Fig. 5 case (2 Hz, 1 mm, 20 dB SNR, 3 s)", "long": "2. Long run (ours)",
             "fig8": "3. Fig. 8 piecewise", "fig9": "4. Fig. 9 chirp",
             "sweep": "5. Noise sweep (rel. RMSE / settle median s / never; **broken**)",
             "tradeoff": "6. Trade-off grids (Fig. 5 case)", "tuning": "6b. Selected tunings",
             "chirp_windows": "7. Single-window chirp annihilator", "targets": "9. Targets"}
    parts = [f"\n## {names[k]}\n\n{T[k]}" for k in names if k in T]
    wins = res.get("wins", [])
    parts.append("\n## Where a baseline wins\n\n" + ("\n".join(f"- {w}" for w in wins)
                                                      if wins else "- nowhere"))
    return "\n".join(parts)


def _report(res: dict) -> str:
    c = res["config"]
    T = _tables(res)
    f5 = res["fig5"]
    tm = res["timing"]
    sel_text = "; ".join(k + ": " + ", ".join(f"{a}={v:g}" for a, v in
                                             res["tradeoff"]["baselines"][k]["params"].items())
                         for k in BASELINE_KEYS)
    cw = res["chirp_windows"]
    ratios = [w["rmse_over_crb"] for w in cw]
    cw_text = (f"RMSE/CRB of the single-window chirp fit ranges from {_f(min(ratios), '{:.1f}')} "
               f"to "
               f"{_f(max(ratios), '{:.1f}')} over these windows (holding "
               f"{_f(min(w['periods'] for w in cw), '{:.2f}')} to "
               f"{_f(max(w['periods'] for w in cw), '{:.2f}')} periods), against "
               f"{_f(f5['ours']['rmse_over_crb'], '{:.2f}')} for our harmonic windows on the "
               f"Fig. 5 "
               f"case. This is the reason the practical chirp estimator (kind = \"chirp\") solves "
               f"harmonic windows (the window-centre frequency) and moves the estimate to \"now\" "
               f"with a forgetting least-squares trend instead.")
    md = [f"""# Frequency-estimator benchmark

Generated by `pneugen.bench.estimators.run` ({'quick mode' if c['quick'] else 'full run'}):
fs = {c['fs']:g} Hz, {c['runs']} Monte Carlo runs per case (unless stated), seed {c['seed']},
random phase per run (uniform in [0, 2 pi)), normal noise, all methods on the same noisy data.
Rig transition frequency f_tr = {c['f_tr']:.4g} Hz (computed from the rig file).
Total run time {tm['total']:.0f} s.

## Methods and definitions

- **ours (harmonic)**: `WindowedEstimator(EstimatorConfig())` (window_periods = 1.2); **ours
  (chirp)**: `EstimatorConfig(kind="chirp")`; **paper**: the paper's estimators with one window
  growing from t = 0 (`growing.run_harmonic`, `growing.run_chirp`, corrected per ERRATA 2, 3).
- Baselines: {', '.join(f'{k} = {v}' for k, v in BASELINE_LABELS.items())}
  (`pneugen.estimators.baselines`, initial guess 5 Hz).
- Settling time: `metrics.settling_time` (into +-{100 * TOL:g} % and valid for 2 periods), per run;
  median and 95th percentile over runs with a never-settled run counted as infinitely slow (so a
  median shows "never" only when >= 50 % of runs never settle); "never" = share never settled.
- Steady bias / std / RMSE: of f_hat - f over t >= {FIG5['steady_from']:g} s, pooled over runs
  (std = total spread about the mean bias, sqrt(RMSE^2 - bias^2)).
- Cramer-Rao bound: `metrics.crb_frequency_std` for the data span each method uses: ours its
  window window_periods / f (0.6 s at 2 Hz); DFT its window; zero crossing its window (at least
  the half periods it always uses); the ANFs have no window, so an exponential memory of time
  constant tau counts as a rectangular window of 2 tau (same noise bandwidth): Regalia
  tau = 1/((1 - lambda) fs), HOD tau = 1/gamma (its normalised law is theta' ~ -gamma (theta - w)
  near lock); the growing paper estimator spans the elapsed time (CRB^2 averaged over the steady
  interval). RMSE/CRB < 1 is possible for the ANFs: their equivalent span is a convention, not a
  window.
- Operations per sample: ours from `flop_count(step_function())`: "arith" = add, sub, mul, div,
  neg, sq, twice, inv, sqrt, fmin, fmax, floor, fabs; "total" adds comparisons, logic and selects
  (if_else). Baselines: their `ops_per_sample(fs)` (which counts comparisons as well, so compare
  with our "total"). The paper's growing estimators are not streaming (n/a).
- Baseline tuning rule (used in every table after the trade-off): from each baseline's
  `tradeoff_grid`, run on the Fig. 5 case, the grid point with the smallest steady RMSE among
  those whose median settling time is within {TUNING_FACTOR:g}x ours; if none is that fast, its
  fastest point.
- Wrong-side time: time during which f_hat and the true frequency lie on different sides of f_tr,
  from the step to the next step (or the end).
- Chirp convergence: `metrics.converged_time` (the time after which the error stays within
  +-{100 * TOL:g} % and the estimate valid until the end).
- Breakdown (noise sweep): a method is broken at an SNR where > {100 * BREAK_NEVER:g} % of runs
  never settle or its steady relative RMSE exceeds {100 * BREAK_RMSE:g} %; "works down to" is the
  lowest SNR from which on every higher tested SNR works.

## 1. Fig. 5 case: 2 Hz, A = 1 mm, noise 5e-9 m^2 (20 dB SNR), 3 s, {c['runs']} runs

{T['fig5']}

Selected baseline tunings (grid parameters; the rest are the class defaults):
{sel_text}.

![Fig. 5](fig5.png)
"""]
    if "long" in res:
        L = res["long"]
        md.append(f"""## 2. Long run: ours on the Fig. 5 case, {c['long_duration']:g} s, {c['long_runs']} runs

{T['long']}

Worst run: max relative error after settling {_f(L['max_rel'], pct=True)}, fraction of samples
outside +-2 % {_f(L['outside'], '{:.2e}')}.
""")
    else:
        md.append("## 2. Long run\n\nSkipped (quick mode).\n")
    md.append(f"""## 3. Fig. 8 piecewise: 3 mm @ 2 Hz, 1.5 mm @ 4.5 Hz, 3 mm @ 2 Hz ({c['fig8_segment']:g} s segments)

Re-settling time after each step (median, p95, share never) and wrong-side time per step
(median and max over runs).

{T['fig8']}

![Fig. 8(b)](fig8b.png)

## 4. Fig. 9 chirp: 1.5 mm, 0.5 -> 10 Hz in 200 s ({c['fig9_duration']:g} s simulated), noise 5e-9 m^2

{c['fig9_runs']} runs for every method except the paper's growing chirp estimator
({c['fig9_paper_runs']} runs: it solves a 6x6 system with a condition check at every sample, ~2 s
per run of 200 s, and it fails after a few periods anyway). "after conv": from each run's
converged time to the end (runs that converged); "t >= 2 s": all runs.

{T['fig9']}

![Fig. 9(b)](fig9b.png)

## 5. Noise sweep on the Fig. 5 case (SNR = A^2 / (2 sigma^2); the paper's noise is 20 dB)

Cells: steady relative RMSE (pooled over runs) / median settling s / share never settled;
**bold** = broken. "typical run" repeats the breakdown with the median over runs of the per-run
relative RMSE instead of the pooled one (a single run with a long outage dominates the pooled
RMSE).

{T['sweep']}

Per-run steady relative RMSE, median run / worst run:

{T['sweep_runs']}

![noise sweep](noise_sweep.png)

## 6. Trade-off curves (Fig. 5 case) and baseline tuning

{T['tradeoff']}

Measured on {res['tradeoff']['duration']:g} s records of the Fig. 5 tone (same noise; steady
RMSE over the last 1.5 s, so that tunings with windows up to 4 s are not judged on their
start-up; the first 3 s of the same records are the Fig. 5 case of table 1).

Median settling time each baseline needs to reach our steady RMSE
({_f(res['tradeoff']['ours_rmse'], '{:.2e}')} Hz)
(fastest grid point at or below it, log-linearly interpolated along its Pareto front; inf = no
tuning reaches it):

{T['tuning']}

![trade-off](tradeoff.png)

## 7. The chirp annihilator as the paper writes it, one window at a time

Third-order annihilator relations (`kernels.design("chirp", 3, 4)`, 4 equations, unknowns
(p1, p2, p3) = ((phi1 L)^2, phi1 phi2 L^3, (phi2 L^2)^2) at the window start), solved by
`solve_window` on single windows of the Fig. 9 chirp ({c['chirp_window_runs']} runs each,
noise 5e-9 m^2); the window-end frequency omega L = sqrt(p1) + 2 p2 / sqrt(p1) against the CRB of
the window-end frequency sqrt(192 fs^2 / (eta N^3)) / (2 pi), eta = A^2 / (2 sigma^2).

{T['chirp_windows']}

{cw_text}

## 8. Figures reproducing the paper

- [fig5.png](fig5.png): (a) one noisy 2 Hz run over 1 s; (b) estimated vs true frequency, ours
  and the paper's growing estimator (shaded: 5-95 % band of ours over 50 runs).
- [fig6.png](fig6.png): the Fig. 6 chirp (phi1 = 0.5 rad/s, phi2 = 0.25 rad/s^2, 1 mm, noise
  5e-9, 5 s) with the paper's growing chirp estimator (the chirp sweeps only 0.08-0.32 Hz in
  3 s, ERRATA 8; it starts below our f_min = 0.2 Hz, so ours is not shown).
- [fig8b.png](fig8b.png): the piecewise signal's frequency estimate, ours and the paper's.
- [fig9b.png](fig9b.png): the Fig. 9 chirp, first 20 s and the whole record.

![Fig. 6](fig6.png)

## Where a baseline wins

""")
    md.append("\n".join(f"- {w}" for w in res["wins"]) if res["wins"] else "- nowhere")
    md.append(f"""

## 9. Targets

{T['targets']}

## Run time

{_md_table(['part', 's'], [[k, f'{v:.1f}'] for k, v in tm.items()])}

## Provenance (sha256 prefixes of the modules the numbers depend on)

{_md_table(['file', 'sha256'], [[k, v] for k, v in res['sources'].items()])}
""")
    return "\n".join(md)


# ==================================================================================== figures
def _figures(out_dir, res, traces, rng, var) -> list[str]:
    import matplotlib.pyplot as plt

    f_tr = res["config"]["f_tr"]
    files = []

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        files.append(name)

    # ---- Fig. 5: phase 0 as in the paper
    s = signals.fig5(FS, FIG5["duration"]).with_noise(var, rng)
    fo, vo = (a[0] for a in _ours("harmonic").runner(s.y[None]))
    fo = np.where(vo, fo, np.nan)
    trp = growing.run_harmonic(s.y, FS)
    fp = np.where(trp.valid, trp.f_hat, np.nan)
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5))
    sel = s.t <= 1.0
    ax[0].plot(s.t[sel], 1e3 * s.y[sel], lw=0.6, color="0.3")
    ax[0].set(xlabel="t (s)", ylabel="y (mm)",
              title="(a) Fig. 5 signal: 1 mm, 2 Hz, noise 0.005 mm$^2$")
    band, t5 = traces["fig5"]["band"], traces["fig5"]["t"]
    ax[1].fill_between(t5, band[0], band[1], color="C0", alpha=0.2, lw=0,
                       label="ours, 5-95 % over runs")
    ax[1].plot(s.t, fp, color="C3", lw=1, label="paper (growing, Eqs. 12-13)")
    ax[1].plot(s.t, fo, color="C0", label="ours (windowed)")
    ax[1].axhline(2.0, color="k", ls="--", lw=1, label="true")
    ax[1].axhspan(2 * (1 - TOL), 2 * (1 + TOL), color="0.85", zorder=0, label="$\\pm$2 %")
    ax[1].set(xlabel="t (s)", ylabel="f (Hz)", ylim=(1.0, 3.0), xlim=(0, FIG5["duration"]),
              title="(b) frequency estimate (phase 0 as in the paper; invalid samples not drawn)")
    ax[1].legend(loc="upper right", fontsize=8)
    save(fig, "fig5.png")

    # ---- Fig. 6: the paper's growing chirp estimator
    s = signals.fig6(FS, 5.0).with_noise(var, rng)
    tr = growing.run_chirp(s.y, FS)
    m = s.meta
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5))
    ax = ax.ravel()
    ax[0].plot(s.t, 1e3 * s.y, lw=0.6, color="0.3")
    ax[0].set(xlabel="t (s)", ylabel="y (mm)", title="(a) Fig. 6 chirp, noise 0.005 mm$^2$")
    for a, est, true, lab, lim in ((ax[1], tr.extra["phi1"], m["phi1"], "$\\varphi_1$ (rad/s)",
                                    (-0.5, 1.5)),
                                   (ax[2], tr.extra["phi2"], m["phi2"], "$\\varphi_2$ (rad/s$^2$)",
                                    (-0.25, 0.75))):
        a.plot(s.t, np.where(tr.valid, est, np.nan), color="C3", label="paper (growing)")
        a.axhline(true, color="k", ls="--", lw=1, label="true")
        a.set(xlabel="t (s)", ylabel=lab, ylim=lim)
        a.legend(fontsize=8)
    ax[1].set_title("(b) $\\varphi_1$")
    ax[2].set_title("(c) $\\varphi_2$")
    ax[3].plot(s.t, np.where(tr.valid, tr.f_hat, np.nan), color="C3", label="paper (growing)")
    ax[3].plot(s.t, s.f_true, "k--", lw=1, label="true")
    ax[3].set(xlabel="t (s)", ylabel="f (Hz)", ylim=(0, 0.5),
              title=f"(d) instantaneous frequency ({s.f_true[0]:.2f}-{s.f_true[-1]:.2f} Hz "
                    f"in {s.t[-1] + 1 / FS:g} s)")
    ax[3].legend(fontsize=8)
    save(fig, "fig6.png")

    # ---- Fig. 8(b)
    d = traces["fig8"]
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5))
    ax[0].plot(d["t"], d["paper"], color="C3", lw=1, label="paper (growing)")
    ax[0].plot(d["t"], d["ours_held"], color="C0", lw=0.8, alpha=0.45,
               label="ours, held while invalid")
    ax[0].plot(d["t"], d["ours"], color="C0", label="ours (valid)")
    ax[0].plot(d["t"], d["f_true"], "k--", lw=1, label="true")
    ax[0].axhline(f_tr, color="C2", ls=":", label=f"f_tr = {f_tr:.3g} Hz")
    ax[0].set(xlabel="t (s)", ylabel="f (Hz)", ylim=(0, 6),
              title="Fig. 8(b): frequency estimate, piecewise harmonic input (one run)")
    ax[0].legend(fontsize=8, loc="upper right", ncol=2)
    steps = res["fig8"]["ours"]["steps"]
    for i, st in enumerate(steps):
        ts = st["t_step"]
        sel = (d["t"] >= ts - 0.5) & (d["t"] <= ts + 1.5)
        tt = d["t"][sel] - ts + (0 if i == 0 else 2.2)
        ax[1].plot(tt, d["ours_held"][sel], color="C0", lw=0.8, alpha=0.45,
                   label="ours, held while invalid" if i == 0 else None)
        ax[1].plot(tt, d["ours"][sel], color="C0", label="ours (valid)" if i == 0 else None)
        ax[1].plot(tt, d["paper"][sel], color="C3", lw=1,
                   label="paper (growing)" if i == 0 else None)
        ax[1].plot(tt, d["f_true"][sel], "k--", lw=1)
        ax[1].axvline(0 if i == 0 else 2.2, color="0.6", lw=0.8)
    ax[1].axhline(f_tr, color="C2", ls=":")
    ax[1].set(ylim=(0, 6), ylabel="f (Hz)",
              xlabel="time from step (s): step 1 (2 -> 4.5 Hz) left, step 2 (4.5 -> 2 Hz) "
                     "right (offset 2.2 s)")
    ax[1].legend(fontsize=8)
    save(fig, "fig8b.png")

    # ---- Fig. 9(b)
    d = traces["fig9"]
    fig, ax = plt.subplots(3, 1, figsize=(9, 9))
    sel = d["t"] <= 20.0
    for a, s_ in ((ax[0], sel), (ax[1], slice(None))):
        a.plot(d["t"][s_], d["paper-chirp"][s_], color="C3", lw=0.6, alpha=0.6,
               label="paper (growing chirp)")
        a.plot(d["t"][s_], d["ours"][s_], color="C1", lw=1, label="ours (harmonic)")
        a.plot(d["t"][s_], d["ours-chirp"][s_], color="C0", lw=1.5, label="ours (chirp)")
        a.plot(d["t"][s_], d["f_true"][s_], "k--", lw=1, label="true")
        a.axhline(f_tr, color="C2", ls=":", label="f_tr")
        a.set(xlabel="t (s)", ylabel="f (Hz)")
    ax[0].set(ylim=(0, 2.5), title="Fig. 9(b): chirp 0.5 -> 10 Hz in 200 s, first 20 s "
                                   "(one run; invalid samples not drawn)")
    ax[0].legend(fontsize=8, ncol=3)
    ax[1].set(ylim=(0, 12), title=f"whole record ({d['t'][-1] + 1 / FS:g} s)")
    for k, col in (("ours-chirp", "C0"), ("ours", "C1")):
        ax[2].plot(d["t"], 100 * (d[k] / d["f_true"] - 1), color=col, lw=0.7, label=_label(k))
    ax[2].axhspan(-100 * TOL, 100 * TOL, color="0.85", zorder=0, label="$\\pm$2 %")
    ax[2].set(xlabel="t (s)", ylabel="relative error (%)", ylim=(-5, 5),
              title="relative error of ours")
    ax[2].legend(fontsize=8)
    save(fig, "fig9b.png")

    # ---- trade-off
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for i, (k, b) in enumerate(res["tradeoff"]["baselines"].items()):
        g = b["grid"]
        ax.plot([p["settle"] for p in g], [p["rmse"] for p in g], "o-", color=f"C{i + 1}",
                label=BASELINE_LABELS[k])
        p = g[b["selected"]]
        ax.plot(p["settle"], p["rmse"], "o", ms=13, mfc="none", color=f"C{i + 1}")
    o = res["tradeoff"]["ours"]
    ax.plot([p["settle"] for p in o], [p["rmse"] for p in o], "s-", color="C0", ms=7,
            label="ours (window_periods)")
    for p in o:
        ax.annotate(f"{p['window_periods']:g}", (p["settle"], p["rmse"]), fontsize=7,
                    xytext=(4, 4), textcoords="offset points")
    ax.axvline(TUNING_FACTOR * res["tradeoff"]["ours_settle"], color="0.6", ls=":",
               label=f"{TUNING_FACTOR:g}x our settling")
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    ax.set(xscale="log", yscale="log", xlabel="median settling time to $\\pm$2 % (s)",
           ylabel="steady RMSE (Hz)",
           title="Trade-off, Fig. 5 case (circled: tuning used in the tables)")
    ax.xaxis.set_major_locator(FixedLocator([0.1, 0.15, 0.2, 0.3, 0.5, 0.7, 1, 1.5, 2, 3, 5, 7]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "tradeoff.png")

    # ---- noise sweep
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for i, (k, r) in enumerate(res["sweep"].items()):
        sn = [x["snr"] for x in r["rows"]]
        kw = dict(color=f"C{i}", marker="o", ms=4, label=_label(k))
        ax[0].plot(sn, [100 * x["rel_rmse"] for x in r["rows"]], **kw)
        if k == "ours":
            ax[0].plot(sn, [100 * x["typical_rel_rmse"] for x in r["rows"]], color=f"C{i}",
                       ls="--", lw=1, label="ours, median run")
        ax[1].plot(sn, [x["settle"] for x in r["rows"]], **kw)
        ax[2].plot(sn, [100 * x["never"] for x in r["rows"]], **kw)
    ax[0].axhline(100 * BREAK_RMSE, color="k", ls=":", lw=1, label="breakdown")
    ax[2].axhline(100 * BREAK_NEVER, color="k", ls=":", lw=1)
    ax[0].axvline(20, color="0.6", lw=0.8)
    ax[0].set(yscale="log", ylabel="steady rel. RMSE (%)",
              title="Noise sweep, Fig. 5 case (paper's noise = 20 dB)")
    ax[1].set(yscale="log", ylabel="median settling (s)")
    ax[2].set(ylabel="never settled (%)", xlabel="SNR (dB)")
    ax[0].legend(fontsize=7, ncol=2)
    for a in ax:
        a.grid(True, alpha=0.3)
    save(fig, "noise_sweep.png")
    return files
