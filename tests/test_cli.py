"""The command line: outputs, files, and refusals."""

import csv
import json

import pytest

from pneugen.cli import build_parser

from .helpers import assert_one_line_error, run_cli


def test_formulas_text_and_json():
    cp = run_cli("formulas", check=True)
    assert "omega_tr" in cp.stdout and "Cr_opt" in cp.stdout and "narrow" in cp.stdout
    cp = run_cli("formulas", "--json", check=True)
    obj = json.loads(cp.stdout)
    assert isinstance(obj, dict) and [p["name"] for p in obj["pipes"]] == ["narrow", "wide"]


def test_transmissibility_writes_figure_and_csv(tmp_path):
    out = tmp_path / "fig2.png"
    run_cli("transmissibility", "--out", out, check=True)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.reader(open(out.with_suffix(".csv"))))
    assert rows[0] == ["f_Hz", "T_narrow", "T_wide", "T_optimal"]
    assert len(rows) > 1000
    f = [float(r[0]) for r in rows[1:]]
    assert f == sorted(f)
    # low-frequency transmissibility is 1 for every pipe
    assert all(abs(float(v) - 1) < 0.02 for v in rows[1][1:])


def test_mass_sweep_figure(tmp_path):
    out = tmp_path / "fig4a.png"
    run_cli("transmissibility", "--masses", "70,100,130", "--out", out, check=True)
    header = next(csv.reader(open(out.with_suffix(".csv"))))
    assert header == ["f_Hz", "T_70kg_narrow", "T_70kg_wide", "T_100kg_narrow", "T_100kg_wide",
                      "T_130kg_narrow", "T_130kg_wide"]


@pytest.mark.parametrize("argv,fragment", [
    (["formulas", "--jsn"], "unrecognized arguments: --jsn"),
    (["transmissibility"], "the following arguments are required: --out"),
    (["transmissibility", "--out", "x.png", "--masses", "70,abc"], "expected comma-separated"),
    (["transmissibility", "--out", "x.png", "--masses", "-70"], "expected masses in [0.1, 5000] kg"),
    (["nonsense"], "invalid choice"),
])
def test_bad_arguments_are_refused(argv, fragment):
    cp = run_cli(*argv)
    assert cp.returncode == 2 and fragment in cp.stderr and "Traceback" not in cp.stderr


def test_unwritable_output_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    cp = run_cli("transmissibility", "--out", blocker / "fig.png")
    assert_one_line_error(cp, "cannot create output folder", code=2)


def test_every_command_has_model_option():
    ap = build_parser()
    sub = next(a for a in ap._actions if a.dest == "command")
    for name, p in sub.choices.items():
        nested = [a for a in p._actions if a.dest in ("bench_command", "firmware_command")]
        parsers = list(nested[0].choices.items()) if nested else [(name, p)]
        for sub_name, q in parsers:
            assert any("--model" in a.option_strings for a in q._actions), (name, sub_name)
