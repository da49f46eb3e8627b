"""The estimator benchmark (pneugen.bench.estimators): its small helpers (fast) and one quick
end-to-end run (slow) that checks the report, the JSON and the figures."""

import json
import math

import numpy as np
import pytest

from pneugen import signals
from pneugen.bench import estimators as B
from pneugen.util import strict

NAN = math.nan


# ---------------------------------------------------------------------------- settle_summary
def test_settle_summary_all_settled():
    s = B.settle_summary([0.1, 0.2, 0.3, 0.4, 0.5])
    assert s["median"] == pytest.approx(0.3)
    assert s["p95"] == pytest.approx(np.quantile([0.1, 0.2, 0.3, 0.4, 0.5], 0.95))
    assert s["never"] == 0.0


def test_settle_summary_never_counts_as_slowest():
    # 1 of 10 never settled: the median is finite, the p95 reaches the never-settled run
    s = B.settle_summary([0.2] * 9 + [NAN])
    assert s["median"] == pytest.approx(0.2)
    assert math.isnan(s["p95"])
    assert s["never"] == pytest.approx(0.1)
    # the never-settled run is treated as the slowest, not dropped
    assert B.settle_summary([0.1, 0.2, NAN])["median"] == pytest.approx(0.2)
    # majority never: median NaN
    s = B.settle_summary([0.2, NAN, NAN])
    assert math.isnan(s["median"]) and s["never"] == pytest.approx(2 / 3)


def test_settle_summary_empty():
    s = B.settle_summary([])
    assert all(math.isnan(v) for v in s.values())


# ----------------------------------------------------------------------------- select_tuning
GRID = [{"settle": 0.5, "rmse": 8e-3}, {"settle": 0.7, "rmse": 5e-3},
        {"settle": 0.9, "rmse": 3e-3}, {"settle": 1.5, "rmse": 1e-3},
        {"settle": NAN, "rmse": 5e-4}]


def test_select_tuning_smallest_rmse_within_factor():
    # ours settles in 0.5 s: within 1.5x = 0.75 s are points 0 and 1; 1 has the smaller RMSE
    assert B.select_tuning(GRID, 0.5) == 1
    # ours 0.6 s: limit 0.9 s includes point 2 (boundary included)
    assert B.select_tuning(GRID, 0.6) == 2
    # a generous factor reaches point 3, never the never-settled point 4
    assert B.select_tuning(GRID, 0.5, factor=10.0) == 3


def test_select_tuning_fastest_when_none_is_fast_enough():
    assert B.select_tuning(GRID, 0.2) == 0  # limit 0.3 s: none; the fastest point
    tie = [{"settle": 0.8, "rmse": 4e-3}, {"settle": 0.8, "rmse": 2e-3},
           {"settle": 1.0, "rmse": 1e-3}]
    assert B.select_tuning(tie, 0.1) == 1  # tie on speed: the smaller RMSE


def test_select_tuning_ignores_order_and_nan_rmse():
    g = [{"settle": 0.6, "rmse": NAN}, {"settle": 0.7, "rmse": 6e-3},
         {"settle": 0.65, "rmse": 7e-3}]
    assert B.select_tuning(g, 0.5) == 1
    assert B.select_tuning(list(reversed(g)), 0.5) == 1
    with pytest.raises(ValueError):
        B.select_tuning([], 0.5)


# ---------------------------------------------------------------------------- settle_at_rmse
def test_settle_at_rmse_exact_interpolated_and_unreachable():
    assert B.settle_at_rmse(GRID, 5e-3) == pytest.approx(0.7)
    # between points 1 (0.7 s, 5e-3) and 2 (0.9 s, 3e-3): log-linear interpolation
    r = math.sqrt(5e-3 * 3e-3)
    assert B.settle_at_rmse(GRID, r) == pytest.approx(0.8)
    assert B.settle_at_rmse(GRID, 1e-2) == pytest.approx(0.5)  # the fastest is good enough
    assert B.settle_at_rmse(GRID, 1e-4) == math.inf  # nothing reaches it (NaN point ignored)


def test_settle_at_rmse_uses_pareto_front_only():
    # a dominated point (slow and inaccurate) must not be used for interpolation
    g = [{"settle": 0.5, "rmse": 1e-2}, {"settle": 0.6, "rmse": 2e-2},
         {"settle": 1.0, "rmse": 1e-3}]
    r = math.sqrt(1e-2 * 1e-3)
    assert B.settle_at_rmse(g, r) == pytest.approx(0.75)


# --------------------------------------------------------------------------------- breakdown
def test_breakdown():
    snr = [0, 10, 20, 30]
    b = B.breakdown(snr, [0.05, 0.01, 0.005, 0.001], [0.0, 0.0, 0.0, 0.0])
    assert b["works_down_to"] == 10 and b["broken_at"] == 0
    assert b["broken"] == [True, False, False, False]
    # the never-settled share also breaks it, in any input order
    b = B.breakdown([30, 20, 10, 0], [0.001, 0.005, 0.01, 0.01], [0.0, 0.0, 0.6, 0.0])
    assert b["works_down_to"] == 20 and b["broken_at"] == 10
    assert b["broken"] == [False, False, True, False]
    b = B.breakdown(snr, [0.001] * 4, [0.0] * 4)
    assert b["works_down_to"] == 0 and math.isnan(b["broken_at"])
    b = B.breakdown(snr, [0.001, 0.001, 0.001, NAN], [0.0] * 4)  # NaN RMSE = broken
    assert math.isnan(b["works_down_to"]) and b["broken_at"] == 30


# ---------------------------------------------------------------------------------- crb_span
def test_crb_span():
    assert B.crb_span("ours", {"window_periods": 1.2}, 2.0)[0] == pytest.approx(0.6)
    assert B.crb_span("idft", {"window": 0.75}, 2.0)[0] == 0.75
    assert B.crb_span("zc", {"window": 0.25, "min_crossings": 3}, 2.0)[0] == pytest.approx(0.5)
    assert B.crb_span("zc", {"window": 2.0, "min_crossings": 3}, 2.0)[0] == 2.0
    assert B.crb_span("regalia", {"forgetting": 0.997}, 2.0)[0] == pytest.approx(2 / 3)
    assert B.crb_span("hod", {"gamma": 3.0}, 2.0)[0] == pytest.approx(2 / 3)
    with pytest.raises(ValueError):
        B.crb_span("nope", {}, 2.0)


def test_target():
    assert B.target(0.2, 0.25)["pass"] is True
    assert B.target(0.25, 0.25)["pass"] is True
    assert B.target(0.3, 0.25)["pass"] is False
    assert B.target(NAN, 0.25)["pass"] is False
    assert B.target(math.inf, 0.25)["pass"] is False


def test_fig9_signal_is_the_fig9_chirp_truncated():
    full = signals.fig9(B.FS, phase=0.7)
    part = B.fig9_signal(5.0, 0.7)
    n = part.y.size
    assert n == 5000
    np.testing.assert_allclose(part.y, full.y[:n], atol=1e-12)
    np.testing.assert_allclose(part.f_true, full.f_true[:n], rtol=1e-12)


def test_chirp_windows_noise_free_accuracy_and_crb():
    rng = np.random.default_rng(0)
    w = B._chirp_windows([(0.0, 2.0), (20.0, 1.0)], 3, 1e-20, rng)
    for row in w:
        assert row["clean_rel_err"] < 5e-3
        assert abs(row["rel_rmse"]) < 5e-3
        assert row["f_end"] == pytest.approx(0.5 + 9.5 * (row["t0"] + row["L"]) / 200, rel=1e-9)
    # the CRB of the window-end frequency scales as N^-3/2
    w2 = B._chirp_windows([(0.0, 1.0), (0.0, 2.0)], 2, 5e-9, rng)
    ratio = (w2[0]["rel_crb"] * w2[0]["f_end"]) / (w2[1]["rel_crb"] * w2[1]["f_end"])
    assert ratio == pytest.approx((w2[1]["n"] / w2[0]["n"]) ** 1.5, rel=1e-9)


def test_jsonable_replaces_non_finite():
    d = strict({"a": NAN, "b": [math.inf, 1.0], "c": np.float64(2.0), "d": np.bool_(True)})
    assert json.loads(json.dumps(d, allow_nan=False)) == {"a": None, "b": [None, 1.0], "c": 2.0,
                                                          "d": True}


# -------------------------------------------------------------------------- end to end (slow)
HARMONIC_METHODS = {"ours", "paper", "regalia", "hod", "idft", "zc"}
CHIRP_METHODS = {"ours-chirp", "ours", "paper-chirp", "regalia", "hod", "idft", "zc"}
FIGURES = ["fig5.png", "fig6.png", "fig8b.png", "fig9b.png", "tradeoff.png", "noise_sweep.png"]


def _finite(x):
    return x is not None and math.isfinite(x)


def _check_settle(d, where):
    """median/p95 may be missing only when some run never settled."""
    assert 0.0 <= d["never"] <= 1.0, where
    for k in ("median", "p95"):
        assert _finite(d[k]) or d["never"] > 0, (where, k, d)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    res = B.run(out, quick=True, log=lambda *a: None)
    return out, res


@pytest.mark.slow
def test_quick_run_files_and_json(quick_run):
    out, res = quick_run
    for f in ["estimators.md", "estimators.json", *FIGURES]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    for f in FIGURES:
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((out / "estimators.json").read_text())
    assert set(data) >= {"config", "fig5", "fig8", "fig9", "sweep", "tradeoff", "chirp_windows",
                         "targets", "ops", "timing"}
    assert data["config"]["quick"] is True
    assert data == strict(res)  # the JSON holds the same numbers as the returned dict
    md = (out / "estimators.md").read_text()
    for f in FIGURES:
        assert f"({f})" in md


@pytest.mark.slow
def test_quick_run_every_method_in_every_table(quick_run):
    out, _ = quick_run
    data = json.loads((out / "estimators.json").read_text())
    assert set(data["fig5"]) == HARMONIC_METHODS
    assert set(data["fig8"]) == HARMONIC_METHODS
    assert set(data["sweep"]) == HARMONIC_METHODS
    assert set(data["fig9"]) == CHIRP_METHODS
    assert set(data["tradeoff"]["baselines"]) == set(B.BASELINE_KEYS)
    md = (out / "estimators.md").read_text()
    sections = md.split("\n## ")

    def section(prefix):
        hits = [s for s in sections if s.startswith(prefix)]
        assert hits, prefix
        return hits[0]

    rows = lambda s: {line.split("|")[1].strip() for line in s.splitlines()  # noqa: E731
                      if line.startswith("| ")}
    for prefix, keys in (("1. ", HARMONIC_METHODS), ("3. ", HARMONIC_METHODS),
                         ("5. ", HARMONIC_METHODS), ("4. ", CHIRP_METHODS)):
        labels = rows(section(prefix))
        for k in keys:
            assert B._label(k) in labels, (prefix, k)
    labels = rows(section("6. "))
    assert {"ours", *B.BASELINE_KEYS} <= labels


@pytest.mark.slow
def test_quick_run_numbers_finite(quick_run):
    out, _ = quick_run
    d = json.loads((out / "estimators.json").read_text())
    for k, r in d["fig5"].items():
        _check_settle(r, ("fig5", k))
        for q in ("bias", "std", "rmse", "crb", "crb_span", "rmse_over_crb"):
            assert _finite(r[q]), ("fig5", k, q)
        assert r["crb"] > 0
        if k != "paper":
            assert _finite(r["ops_total"]) and _finite(r["ops_arithmetic"]), k
    for k, r in d["fig8"].items():
        assert len(r["steps"]) == 2
        for s in r["steps"]:
            _check_settle(s, ("fig8", k))
            assert _finite(s["wrong_median"]) and _finite(s["wrong_max"])
            assert 0 <= s["wrong_median"] <= s["wrong_max"]
    for k, r in d["fig9"].items():
        _check_settle(r, ("fig9", k))
        assert _finite(r["rel_rmse_after_2s"]) and _finite(r["max_rel_after_2s"]), k
        for q in ("rmse_after_conv", "rel_rmse_after_conv", "max_rel_after_conv"):
            assert _finite(r[q]) or r["never"] == 1.0, (k, q)
    snrs = d["config"]["snrs"]
    for k, r in d["sweep"].items():
        assert [x["snr"] for x in r["rows"]] == snrs
        for x in r["rows"]:
            assert _finite(x["rel_rmse"]), (k, x)
            assert _finite(x["settle"]) or x["never"] > 0, (k, x)
    for k, b in d["tradeoff"]["baselines"].items():
        assert len(b["grid"]) == 6 and 0 <= b["selected"] < 6
        for p in b["grid"]:
            assert _finite(p["rmse"]) and (_finite(p["settle"]) or p["never"] > 0)
    for w in d["chirp_windows"]:
        for q in ("rel_rmse", "rel_crb", "rmse_over_crb", "clean_rel_err"):
            assert _finite(w[q]), q
    assert d["targets"]
    for name, t in d["targets"].items():
        assert isinstance(t["pass"], bool), name
        assert _finite(t["limit"])
        assert _finite(t["value"]) or t["pass"] is False, name
    assert "long_run_within_2pct" not in d["targets"]  # skipped in quick mode
    for key in ("ours", "ours-chirp"):
        assert d["ops"][key]["arithmetic"] <= d["ops"][key]["total"]
