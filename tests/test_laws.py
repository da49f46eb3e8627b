"""`pneugen bench laws`: the transient law against the paper's and C_r,opt in the rig loop."""

import pytest

from pneugen.bench.laws import board_checks, checks, compare
from pneugen.budgets import LAWS
from pneugen.model.rigfile import load_rig

from .helpers import MODEL, assert_one_line_error, run_cli


@pytest.mark.slow
def test_transient_law_meets_its_met_targets_on_fig8_and_fig9():
    rows = compare(load_rig(MODEL), scenarios=("fig8", "fig9"), ratios=(0.0,))
    by = {(r["scenario"], r["mode"]): r for r in rows}
    t9, p9 = by[("fig9", "adaptive:transient")], by[("fig9", "adaptive:paper")]
    t8, p8 = by[("fig8", "adaptive:transient")], by[("fig8", "adaptive:paper")]
    assert t9["rms_over_A"] <= LAWS["fig9_rms_over_A"]
    assert t9["rms_over_A"] < by[("fig9", "passive:optimal")]["rms_over_A"]
    assert t9["peak_over_A"] < 0.6 * p9["peak_over_A"]  # (the 3.0 target is not met: docs/laws.md)
    for v, lim in zip(t8["segments_mm"], LAWS["fig8_segments_mm"]):
        assert v <= lim
    assert t8["rms_mm"] < min(p8["rms_mm"], by[("fig8", "passive:optimal")]["rms_mm"])
    for r in (t8, t9):
        assert r["switches_per_s"] <= LAWS["switches_per_second"]
    lines = checks(rows)
    assert any(line.startswith("PASS  Fig. 9 rms/A") for line in lines)


def test_bench_laws_refuses_a_missing_model(tmp_path):
    assert_one_line_error(run_cli("bench", "laws", "--model", str(tmp_path / "none.toml")),
                          "none.toml")


def _row(sc, mode, rms, peak=1.0, moves=0, wrong=0.0, zeta=0.0, rate=0.0):
    return {"scenario": sc, "mode": mode, "damping_ratio": zeta, "rms_mm": rms, "peak_mm": peak,
            "moves": moves, "wrong_side_s": wrong, "switches_per_s": rate}


def test_board_checks_apply_issue_13s_targets_per_kind():
    rows = [_row("fig8", "adaptive:transient", 1.04, moves=17, wrong=2.4),
            _row("fig8", "oracle:transient", 1.0, moves=10, wrong=1.0),
            _row("fig9", "adaptive:transient", 0.80, peak=1.2, rate=6.0),
            _row("fig9", "passive:optimal", 1.0, peak=1.0),
            _row("fig10b", "adaptive:transient", 0.11),
            _row("fig10b", "passive:narrow", 0.10), _row("fig10b", "passive:wide", 0.50),
            _row("fig10b", "passive:optimal", 0.05)]  # C_r,opt is not one of the rig's pipes
    lines = board_checks(rows)

    def says(scenario, what):
        hit = [ln[:4] for ln in lines if f"  {scenario} zeta 0.00: {what}" in ln]
        assert len(hit) == 1, (scenario, what, lines)
        return hit[0]

    assert says("fig8", "rms") == "PASS"       # 1.04 <= 1.05 x the oracle
    assert says("fig8", "moves") == "PASS"     # 17 <= 1.5 x 10 + 2
    assert says("fig8", "wrong side") == "FAIL"  # 2.4 > 2 x 1.0 + 0.3
    assert says("fig9", "rms") == "PASS"       # 0.80 <= 0.85 x C_r,opt
    assert says("fig9", "peak") == "FAIL"      # 1.2 > 1.10 x C_r,opt
    assert says("fig9", "moves per") == "FAIL"  # 6 > 5 per second
    assert says("fig10b", "rms") == "FAIL"     # 0.11 > narrow's 0.10 (not C_r,opt's 0.05)
    assert len(lines) == 7
    # a run that never moved is its pipe to round-off (the physical fig10b: 2.4e-14 above it)
    for rms, verdict in ((0.10 * (1 + 2.4e-14), "PASS"), (0.10 * 1.001, "FAIL")):
        rows[4] = _row("fig10b", "adaptive:transient", rms)
        lines = board_checks(rows)
        assert says("fig10b", "rms") == verdict, rms


def test_a_board_run_that_stopped_fails_whatever_its_figures():
    """A run whose height left the valid range stops: its rms covers only what ran (a short
    run can look good), so the board's checks fail it by name."""
    stop = "stopped at t = 4.481 s: the air-spring height z = 79.9 mm left the valid range"
    rows = [dict(_row("pw", "adaptive:transient", 0.9, moves=3), stopped=stop),
            _row("pw", "oracle:transient", 1.0, moves=10, wrong=1.0)]
    lines = board_checks(rows)
    assert [ln for ln in lines if "ran its whole duration" in ln] == []  # "pw": no kind
    rows = [dict(r, scenario="fig8") for r in rows]
    lines = board_checks(rows)
    assert all(ln.startswith("PASS") for ln in lines if "whole" not in ln)
    assert [ln[:4] for ln in lines if "ran its whole duration" in ln] == ["FAIL"]
    assert len(board_checks([dict(r, stopped=None) for r in rows])) == 3
