"""The Monte Carlo cases of the benchmark, each a function of the run's configuration and its own
random generator (the numbering follows the report's sections):

1 + 6. the Fig. 5 case and the trade-off grids / baseline tuning (`fig5_and_tuning`);
2. the long run (`long_run`); 3. Fig. 8 piecewise (`fig8_piecewise`); 4. Fig. 9 chirp
(`fig9_chirp`); 5. the noise sweep (`noise_sweep`); 7. the single-window chirp annihilator
(`_chirp_windows`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ... import signals
from ...estimators.baselines import tradeoff_grid
from ...estimators.kernels import design, functionals, scaled_moments, solve_window
from .. import metrics
from .helpers import (BASELINE_KEYS, FIG5, FIG9_A, FIG9_F0, FIG9_F1, FIG9_T, FS, TOL,
                      TUNING_FACTOR, _fin, _inf, breakdown, crb_span, select_tuning,
                      settle_at_rmse, settle_summary)
from .methods import (Method, _band, _baseline, _batch, _harmonic_case, _ours, _paper_chirp,
                      _paper_harmonic, _phases, _settle_runs, fig9_signal)

A5, F5, VAR = FIG5["amplitude"], FIG5["f"], signals.PAPER_NOISE_VARIANCE


# ------------------------------------------------------------------- 1 + 6: Fig. 5 and tuning
@dataclass
class _Fig5Records:
    """One record per run of the Fig. 5 tone, tradeoff_duration long. Every method is causal, so
    its first 3 s are exactly the Fig. 5 case (table 1); the trade-off grid is measured on the
    whole record (steady RMSE over its last 1.5 s), so that the slow tunings (windows up to 4 s)
    are not judged on their start-up."""

    tT: np.ndarray
    YT: np.ndarray
    n5: int
    steady_T: float

    @property
    def t5(self) -> np.ndarray:
        return self.tT[:self.n5]

    @property
    def Y5(self) -> np.ndarray:
        return self.YT[:, :self.n5]

    def stats(self, F, V) -> tuple[dict, dict]:
        """(Fig. 5 case stats on the first 3 s, trade-off stats on the whole record)."""
        st5, _ = _harmonic_case(self.t5, F[:, :self.n5], V[:, :self.n5], F5, FIG5["steady_from"])
        stT, _ = _harmonic_case(self.tT, F, V, F5, self.steady_T)
        return st5, {"settle": stT["median"], "p95": stT["p95"], "never": stT["never"],
                     "rmse": stT["rmse"]}


def _fig5_records(cfg: dict, rng) -> _Fig5Records:
    tT, YT, _, _ = _batch(lambda p: signals.harmonic(A5, F5, cfg["tradeoff_duration"], FS, p),
                          VAR, rng, cfg["runs"])
    return _Fig5Records(tT, YT, int(round(FIG5["duration"] * FS)), cfg["tradeoff_duration"] - 1.5)


def _ours_tradeoff(cfg: dict, rec: _Fig5Records) -> tuple[list, tuple]:
    """Our trade-off curve over window_periods, and (Fig. 5 stats, trade-off point, 5-95 % band)
    of the default window_periods = 1.2."""
    ours_curve = []
    ours_default = None
    for wp in cfg["ours_window_periods"]:
        F, V = _ours("harmonic", window_periods=wp).runner(rec.YT)
        st5, pt = rec.stats(F, V)
        ours_curve.append({"window_periods": wp, **pt})
        if abs(wp - 1.2) < 1e-12:
            ours_default = (st5, pt, _band(F[:, :rec.n5], V[:, :rec.n5]))
    if ours_default is None:  # 1.2 not in the list: run the default
        F, V = _ours("harmonic").runner(rec.YT)
        st5, pt = rec.stats(F, V)
        ours_default = (st5, pt, _band(F[:, :rec.n5], V[:, :rec.n5]))
    return ours_curve, ours_default


def _baseline_tuning(rec: _Fig5Records, ours_settle: float,
                     ours_rmse: float) -> tuple[dict, dict]:
    """Each baseline's trade-off grid and its selected tuning (`select_tuning`), and the Fig. 5
    stats of the selected tuning."""
    tuning: dict = {}
    base_fig5: dict = {}
    for key in BASELINE_KEYS:
        grid = tradeoff_grid(key)
        pts, st5s = [], []
        for params in grid:
            F, V = _baseline(key, params).runner(rec.YT)
            st5, pt = rec.stats(F, V)
            pts.append({"params": params, **pt})
            st5s.append(st5)
        i = select_tuning(pts, ours_settle)
        tuning[key] = {"grid": pts, "selected": i, "params": grid[i],
                       "within_factor": bool(_inf(pts[i]["settle"]) <= TUNING_FACTOR * ours_settle),
                       "settle_at_our_rmse": settle_at_rmse(pts, ours_rmse)}
        base_fig5[key] = st5s[i]
    return tuning, base_fig5


def _harmonic_methods(tuning: dict, ops_h: dict) -> dict[str, Method]:
    """The methods of the harmonic cases: ours, the paper's, the baselines at their tuning."""
    methods_h = {"ours": _ours("harmonic"), "paper": _paper_harmonic(),
                 **{k: _baseline(k, tuning[k]["params"]) for k in BASELINE_KEYS}}
    methods_h["ours"].ops = {"arithmetic": ops_h["arithmetic"], "total": ops_h["total"]}
    return methods_h


def _add_crb(row: dict, key: str, m: Method, tt: np.ndarray) -> None:
    """The Cramer-Rao bound of the method's data span, RMSE/CRB, ops and params of a Fig. 5 row."""
    if key == "paper":
        span, how = math.inf, "elapsed time (growing window)"
    else:
        span, how = crb_span(key, m.params, F5)
    # the span at time t is at most the elapsed time; CRB^2 averaged over the steady interval
    crb = math.sqrt(np.mean([metrics.crb_frequency_std(
        A5, VAR, max(int(round(min(span, x) * FS)), 2), FS) ** 2 for x in tt]))
    row.update({"crb": crb, "crb_span": span if math.isfinite(span) else float(tt.mean()),
                "crb_span_rule": how, "rmse_over_crb": row["rmse"] / crb,
                "ops_arithmetic": m.ops["arithmetic"] if m.ops else math.nan,
                "ops_total": m.ops["total"] if m.ops else math.nan,
                "params": m.params})


def fig5_and_tuning(cfg: dict, rng, ops_h: dict, res: dict,
                    traces: dict) -> tuple[dict[str, Method], np.ndarray]:
    """Cases 1 and 6: fills res["tradeoff"], res["fig5"] and traces["fig5"]; returns the harmonic
    methods (baselines at their selected tuning) and the Fig. 5 time base."""
    rec = _fig5_records(cfg, rng)
    ours_curve, ours_default = _ours_tradeoff(cfg, rec)
    ours_settle, ours_rmse_T = ours_default[1]["settle"], ours_default[1]["rmse"]
    tuning, base_fig5 = _baseline_tuning(rec, ours_settle, ours_rmse_T)
    res["tradeoff"] = {"duration": cfg["tradeoff_duration"], "steady_from": rec.steady_T,
                       "ours": ours_curve, "ours_settle": ours_settle, "ours_rmse": ours_rmse_T,
                       "baselines": tuning}
    methods_h = _harmonic_methods(tuning, ops_h)
    fig5_rows: dict = {"ours": ours_default[0], **base_fig5}
    Fp, Vp = methods_h["paper"].runner(rec.Y5)
    fig5_rows["paper"], _ = _harmonic_case(rec.t5, Fp, Vp, F5, FIG5["steady_from"])
    traces["fig5"] = {"t": rec.t5, "band": ours_default[2]}
    tt = rec.t5[rec.t5 >= FIG5["steady_from"]]
    for key, row in fig5_rows.items():
        _add_crb(row, key, methods_h[key], tt)
    res["fig5"] = {k: fig5_rows[k] for k in methods_h}
    return methods_h, rec.t5


# ----------------------------------------------------------------------------- 2: the long run
def long_run(cfg: dict, ours: Method, rng) -> dict:
    """Ours on the Fig. 5 case for long_duration s: per run settling, then the worst relative
    error, the share outside +-TOL and the valid share."""
    tL, YL, _, _ = _batch(lambda p: signals.harmonic(A5, F5, cfg["long_duration"], FS, p),
                          VAR, rng, cfg["long_runs"])
    F, V = ours.runner(YL)
    fl = np.full_like(tL, F5)
    settle = _settle_runs(tL, F, V, fl)
    per = []
    for r in range(F.shape[0]):
        s = settle[r]
        sel = tL >= (s if math.isfinite(s) else np.inf)
        rel = np.abs(F[r, sel] / F5 - 1.0)
        per.append({"settle": _fin(s), "max_rel": float(rel.max()) if rel.size else math.nan,
                    "outside": float(np.mean(rel > TOL)) if rel.size else math.nan,
                    "valid": float(np.mean(V[r, sel])) if rel.size else math.nan})
    return {"runs": per,
            "max_rel": float(np.max(_inf([p["max_rel"] for p in per]))),
            "outside": float(np.max(_inf([p["outside"] for p in per]))),
            "never": float(np.mean(~np.isfinite(settle)))}


# ------------------------------------------------------------------------- 3: Fig. 8 piecewise
def fig8_piecewise(cfg: dict, methods_h: dict[str, Method], rng, traces: dict) -> dict:
    """Re-settling and wrong-side time (w.r.t. f_tr) after each step; run-0 traces of ours and
    the paper's estimator in traces["fig8"]."""
    seg = cfg["fig8_segment"]
    t8, Y8, f8, s8 = _batch(lambda p: signals.fig8(FS, seg, p), VAR, rng, cfg["runs"])
    steps = list(s8.meta["steps"])
    bounds = steps + [t8[-1] + 1.0 / FS]
    out = {}
    traces["fig8"] = {"t": t8, "f_true": f8}
    for key, m in methods_h.items():
        F, V = m.runner(Y8)
        out[key] = {"steps": [_fig8_step(t8, F, V, f8, cfg["f_tr"], ts, bounds[k + 1])
                              for k, ts in enumerate(steps)]}
        if key in ("ours", "paper"):
            traces["fig8"][key] = np.where(V[0], F[0], np.nan)
            traces["fig8"][key + "_held"] = F[0].copy()
    return out


def _fig8_step(t8, F, V, f8, f_tr: float, ts: float, t_next: float) -> dict:
    """Settling summary and wrong-side time of one step at ts (until t_next)."""
    st = settle_summary(_settle_runs(t8, F, V, f8, ts, t_next))
    ws = np.array([metrics.wrong_side_time(t8, F[r], f8, f_tr, ts, t_next)
                   for r in range(F.shape[0])])
    return {"t_step": ts, "f_from": float(f8[int(ts * FS) - 1]), "f_to": float(f8[int(ts * FS)]),
            **st, "wrong_median": float(np.median(ws)), "wrong_max": float(np.max(ws))}


# ------------------------------------------------------------------------------ 4: Fig. 9 chirp
def _chirp_methods(methods_h: dict[str, Method], ops_c: dict) -> dict[str, Method]:
    """The methods of the chirp case: ours (chirp and harmonic), the paper's chirp estimator and
    the baselines at their harmonic tuning."""
    methods_c = {"ours-chirp": _ours("chirp"), "ours": _ours("harmonic"),
                 "paper-chirp": _paper_chirp(), **{k: methods_h[k] for k in BASELINE_KEYS}}
    methods_c["ours-chirp"].ops = {"arithmetic": ops_c["arithmetic"], "total": ops_c["total"]}
    methods_c["ours"].ops = methods_h["ours"].ops
    return methods_c


def fig9_chirp(cfg: dict, methods_h: dict[str, Method], ops_c: dict, rng, traces: dict) -> dict:
    """Converged time and instantaneous-frequency errors of every method on the Fig. 9 chirp;
    run-0 traces in traces["fig9"]."""
    dur9 = cfg["fig9_duration"]
    t9, Y9, f9, _ = _batch(lambda p: fig9_signal(dur9, p), VAR, rng, cfg["fig9_runs"])
    out = {}
    traces["fig9"] = {"t": t9, "f_true": f9}
    for key, m in _chirp_methods(methods_h, ops_c).items():
        t1 = time.perf_counter()
        Yk = Y9[:cfg["fig9_paper_runs"]] if key == "paper-chirp" else Y9
        F, V = m.runner(Yk)
        out[key] = {**_chirp_errors(t9, F, V, f9),
                    "ops_arithmetic": m.ops["arithmetic"] if m.ops else math.nan,
                    "ops_total": m.ops["total"] if m.ops else math.nan,
                    "seconds": time.perf_counter() - t1}
        traces["fig9"][key] = np.where(V[0], F[0], np.nan)
    return out


def _chirp_errors(t9, F, V, f9) -> dict:
    """Converged-time summary, errors after each run's convergence and over t >= 2 s."""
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
    after = t9 >= 2.0
    rel2 = (F[:, after] / f9[after] - 1.0)
    # the share of the samples t >= 2 s (every run) outside +-TOL, a sample without a valid
    # estimate counting as outside; and the worst run's share
    out2 = (np.abs(rel2) > TOL) | ~np.asarray(V[:, after], bool)
    return {"runs": int(F.shape[0]), **settle_summary(conv),
            "outside_after_2s": float(np.mean(out2)),
            "outside_after_2s_worst": float(np.max(np.mean(out2, axis=1))),
            "rmse_after_conv": math.sqrt(se / cnt) if cnt else math.nan,
            "rel_rmse_after_conv": math.sqrt(se_rel / cnt) if cnt else math.nan,
            "max_rel_after_conv": max(mx) if mx else math.nan,
            "rel_rmse_after_2s": float(np.sqrt(np.mean(rel2**2))),
            "max_rel_after_2s": float(np.max(np.abs(rel2)))}


# ------------------------------------------------------------------------------ 5: noise sweep
def noise_sweep(cfg: dict, methods_h: dict[str, Method], rng, t5: np.ndarray) -> dict:
    """The Fig. 5 case at each SNR of cfg["snrs"] (the same phases at every SNR): per method the
    rows and where it breaks down (pooled and typical-run relative RMSE)."""
    snrs, runs = cfg["snrs"], cfg["runs"]
    ph = _phases(rng, runs)
    Ys = []
    for snr in snrs:
        v = metrics.variance_for_snr(A5, snr)
        Ys += [signals.harmonic(A5, F5, FIG5["duration"], FS, p).with_noise(v, rng).y
               for p in ph]
    Ys = np.stack(Ys)
    sweep: dict = {}
    for key, m in methods_h.items():
        F, V = m.runner(Ys)
        sweep[key] = _sweep_method(F, V, snrs, runs, t5)
    return sweep


def _sweep_method(F, V, snrs, runs: int, t5) -> dict:
    rows = []
    for i, snr in enumerate(snrs):
        sl = slice(i * runs, (i + 1) * runs)
        st, _ = _harmonic_case(t5, F[sl], V[sl], F5, FIG5["steady_from"])
        rows.append({"snr": snr, "variance": metrics.variance_for_snr(A5, snr),
                     "rel_rmse": st["rel_rmse"], "settle": st["median"],
                     "never": st["never"], "typical_rel_rmse": st["run_rmse_median"] / F5,
                     "worst_run_rel_rmse": st["run_rmse_max"] / F5})
    b = breakdown(snrs, [r["rel_rmse"] for r in rows], [r["never"] for r in rows])
    bt = breakdown(snrs, [r["typical_rel_rmse"] for r in rows], [r["never"] for r in rows])
    out = {"rows": rows, **{k: v for k, v in b.items() if k != "broken"},
           "typical_works_down_to": bt["works_down_to"], "typical_broken_at": bt["broken_at"]}
    for r, br in zip(rows, b["broken"]):
        r["broken"] = br
    return out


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

