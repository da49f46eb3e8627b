"""The report: documents render, and the full report regenerates every figure and verdict."""

import json
import re

import pytest

from pneugen.report.document import Document


def test_document_renders_markdown_and_self_contained_html(tmp_path):
    png = tmp_path / "a.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\nfake")
    d = Document("T")
    d.h(1, "Section")
    d.p("text with `code` and **bold**")
    d.table(["a", "b"], [["|x|", 1.23456789]])
    d.image(png, "caption")
    d.pre("x < y")
    md = d.markdown(tmp_path)
    assert "| \\|x\\| | 1.235 |" in md and "![caption](a.png)" in md
    html = d.html()
    assert "data:image/png;base64," in html and "<code>code</code>" in html
    assert "x &lt; y" in html and "<b>bold</b>" in html


@pytest.mark.slow
def test_report_regenerates_every_figure_table_and_claim(tmp_path, rig):
    from pneugen.report.report import build

    res = build(rig, tmp_path, bench="skip")
    md = (tmp_path / "report.md").read_text()
    for fig in ("fig2_transmissibility.png", "fig3_parameters.png", "fig4a_mass.png",
                "mass/figure4b.png", "fig10_transients.png", "loop/fig8_c0.png",
                "loop/fig9_c0.png", "loop/road_rig_c0.png",
                "side_by_side/fig10_side_by_side.png", "side_by_side/fig8_side_by_side.png",
                "side_by_side/fig9_side_by_side.png", "side_by_side/damping_vs_amplitude.png"):
        assert fig in md, fig
        assert (tmp_path / fig).exists(), fig
    # section 5's Table 2, and section 6's two (laminar, physical and calibrated side by side)
    assert md.count("Table 2 transient") == 3
    assert len(re.findall(r"^\| (narrow|wide) -> ", md, re.M)) == 15
    sbs = res["side_by_side"]
    assert set(sbs["plants"]) == {"laminar", "physical", "calibrated"}
    for row in sbs["table2"]:
        assert {"laminar", "physical", "calibrated"} <= set(row)
    assert sbs["mach_pass"] and max(sbs["max_mach"].values()) <= 1.0
    assert len(re.findall(r"^\*\*(PASS|FAIL)\*\* the calibrated example", md, re.M)) == 2
    # the road scaled to the rig: every mode runs its whole duration, no stop
    for key in ("road_rig@0", f"road_rig@{res['loop_damping']:.0f}"):
        for m, v in res["loop"][key]["modes"].items():
            assert not v["stopped"] and v["stop_time"] == 0.0, (key, m)
    verdicts = {c["verdict"] for c in res["claims"]}
    assert verdicts <= {"reproduced", "differs", "reproduced (corrected)", "see value"}
    assert len(res["claims"]) >= 10
    # the numbers behind the headline findings
    t2 = res["table2"]
    assert t2[0]["pneugen_c0_model_estimate"] > 30  # the wide pipe rings for minutes
    assert res["speed_realtime_factor"] > 0  # a figure the report prints, not a test of speed
    loop = res["loop_targets"]
    assert loop["fig8_base@0"]["rms_ratio"] <= 1.05 and loop["fig9_base@0"]["rms_ratio"] <= 1.05
    json.loads((tmp_path / "report.json").read_text())
    assert (tmp_path / "report.html").stat().st_size > 100_000
