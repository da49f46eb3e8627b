"""Formatting of the benchmark's numbers: Markdown tables, the tables printed
on the console."""

from __future__ import annotations

import math

from .helpers import TUNING_FACTOR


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
    """Every table of the report as Markdown, by name (in the report's order)."""
    T = {"fig5": _table_fig5(res["fig5"])}
    if "long" in res:
        T["long"] = _table_long(res["long"])
    T["fig8"] = _table_fig8(res["fig8"])
    T["fig9"] = _table_fig9(res["fig9"])
    T["sweep"], T["sweep_runs"] = _tables_sweep(res["sweep"], res["config"]["snrs"])
    T["tradeoff"] = _table_tradeoff(res["tradeoff"])
    T["tuning"] = _table_tuning(res["tradeoff"]["baselines"])
    T["chirp_windows"] = _table_chirp_windows(res["chirp_windows"])
    rows = [[k, _f(t["value"], "{:.4g}"), _f(t["limit"], "{:g}"),
             "PASS" if t["pass"] else "FAIL", t["note"]] for k, t in res["targets"].items()]
    T["targets"] = _md_table(["target", "value", "limit", "verdict", "note"], rows)
    return T


def _table_fig5(fig5: dict) -> str:
    rows = []
    for k, r in fig5.items():
        rows.append([_label(k), _f(r["median"]), _f(r["p95"]), _f(r["never"], pct=True),
                     _f(r["bias"], "{:.2e}"), _f(r["std"], "{:.2e}"), _f(r["rmse"], "{:.2e}"),
                     _f(r["crb_span"], "{:.2f}"), _f(r["crb"], "{:.2e}"),
                     _f(r["rmse_over_crb"], "{:.2f}"), _f(r["ops_arithmetic"], "{:.0f}", nan="n/a"),
                     _f(r["ops_total"], "{:.0f}", nan="n/a")])
    return _md_table(["method", "settle med s", "settle p95 s", "never", "bias Hz",
                      "std Hz", "RMSE Hz", "CRB span s", "CRB Hz", "RMSE/CRB",
                      "ops arith", "ops total"], rows)


def _table_long(long: dict) -> str:
    rows = [[i, _f(p["settle"]), _f(p["max_rel"], pct=True), _f(p["outside"], "{:.2e}"),
             _f(p["valid"], pct=True)] for i, p in enumerate(long["runs"])]
    return _md_table(["run", "settle s", "max rel. err after settling",
                      "fraction outside 2 %", "valid"], rows)


def _table_fig8(fig8: dict) -> str:
    rows = []
    for k, r in fig8.items():
        row = [_label(k)]
        for s in r["steps"]:
            row += [_f(s["median"]), _f(s["p95"]), _f(s["never"], pct=True),
                    _f(s["wrong_median"]), _f(s["wrong_max"])]
        rows.append(row)
    hd = ["method"]
    for i, s in enumerate(next(iter(fig8.values()))["steps"]):
        tag = f"{i + 1} ({s['f_from']:g}->{s['f_to']:g} Hz)"
        hd += [f"step {tag} med s", "p95 s", "never", "wrong-side med s", "wrong-side max s"]
    return _md_table(hd, rows)


def _table_fig9(fig9: dict) -> str:
    rows = []
    for k, r in fig9.items():
        rows.append([_label(k), r["runs"], _f(r["median"]), _f(r["p95"]),
                     _f(r["never"], pct=True), _f(r["rmse_after_conv"], "{:.2e}"),
                     _f(r["rel_rmse_after_conv"], pct=True), _f(r["max_rel_after_conv"], pct=True),
                     _f(r["rel_rmse_after_2s"], pct=True), _f(r["max_rel_after_2s"], pct=True),
                     _f(r["outside_after_2s"], "{:.2%}"), _f(r["outside_after_2s_worst"], "{:.2%}"),
                     _f(r["ops_total"], "{:.0f}", nan="n/a")])
    return _md_table(["method", "runs", "conv med s", "conv p95 s", "never",
                      "RMSE after conv Hz", "rel RMSE after conv", "max rel after conv",
                      "rel RMSE t>=2 s", "max rel t>=2 s", "outside 2 % t>=2 s",
                      "worst run outside", "ops total"], rows)


def _tables_sweep(sweep: dict, snrs) -> tuple[str, str]:
    """(pooled rel. RMSE / settling / never per SNR with the breakdown, per-run rel. RMSE)."""
    rows = []
    for k, r in sweep.items():
        rows.append([_label(k)] + [
            ("**" if x["broken"] else "") + f"{_f(x['rel_rmse'], pct=True)} / {_f(x['settle'])}"
            f" / {_f(x['never'], pct=True)}" + ("**" if x["broken"] else "") for x in r["rows"]]
            + [_f(r["works_down_to"], "{:g}"), _f(r["broken_at"], "{:g}").replace("never", "-"),
               _f(r["typical_works_down_to"], "{:g}")])
    pooled = _md_table(["method"] + [f"{s:g} dB" for s in snrs]
                       + ["works down to dB", "broken at dB", "typical run: works down to dB"],
                       rows)
    rows = [[_label(k)] + [f"{_f(x['typical_rel_rmse'], pct=True)} / "
                           f"{_f(x['worst_run_rel_rmse'], pct=True)}" for x in r["rows"]]
            for k, r in sweep.items()]
    return pooled, _md_table(["method"] + [f"{s:g} dB" for s in snrs], rows)


def _params_text(params: dict) -> str:
    return ", ".join(f"{a}={v:g}" for a, v in params.items())


def _table_tradeoff(o: dict) -> str:
    rows = []
    for p in o["ours"]:
        rows.append(["ours", f"window_periods={p['window_periods']:g}", _f(p["settle"]),
                     _f(p["p95"]), _f(p["never"], pct=True), _f(p["rmse"], "{:.2e}"), ""])
    for k, b in o["baselines"].items():
        for i, p in enumerate(b["grid"]):
            rows.append([k, _params_text(p["params"]),
                         _f(p["settle"]), _f(p["p95"]), _f(p["never"], pct=True),
                         _f(p["rmse"], "{:.2e}"), "selected" if i == b["selected"] else ""])
    return _md_table(["method", "tuning", "settle med s", "p95 s", "never", "RMSE Hz", ""], rows)


def _table_tuning(baselines: dict) -> str:
    rows = [[k, _f(b["settle_at_our_rmse"]), _params_text(b["params"]),
             "yes" if b["within_factor"] else "no (fastest point)"]
            for k, b in baselines.items()]
    return _md_table(["baseline", "settle med at our RMSE s", "selected tuning",
                      f"within {TUNING_FACTOR:g}x our settling"], rows)


def _table_chirp_windows(windows: list) -> str:
    rows = [[_f(w["t0"], "{:g}"), _f(w["L"], "{:g}"), w["n"], _f(w["periods"], "{:.2f}"),
             _f(w["f_end"], "{:.4g}"), _f(w["clean_rel_err"], "{:.2e}"),
             _f(w["rel_bias"], "{:.2e}"), _f(w["rel_rmse"], "{:.2e}"), _f(w["rel_crb"], "{:.2e}"),
             _f(w["rmse_over_crb"], "{:.1f}"), _f(w["rho_median"], "{:.2e}")]
            for w in windows]
    return _md_table(["t0 s", "L s", "samples", "periods", "f end Hz",
                      "noise-free max rel err", "rel bias", "rel RMSE", "rel CRB",
                      "RMSE/CRB", "median rho"], rows)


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
