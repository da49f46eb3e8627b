"""The benchmark's targets ({"value", "limit", "pass"}) and where a baseline beats ours."""

from __future__ import annotations

import math

from .helpers import ANF_KEYS, BASELINE_KEYS, BASELINE_LABELS, BLOCK_KEYS, TOL, _inf, target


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
    T["fig9_outside_2pct_after_2s"] = target(f9["outside_after_2s"], 0.02,
                                             note="ours (chirp), share of the samples t >= 2 s "
                                                  "(all runs) outside +-2 % or not valid")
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
