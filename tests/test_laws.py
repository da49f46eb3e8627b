"""`pneugen bench laws`: the transient law against the paper's and C_r,opt in the rig loop."""

import pytest

from pneugen.bench.laws import checks, compare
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
