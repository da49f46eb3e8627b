"""Validation in one style (issue 11, item 6): every configuration error, whichever entry point
it comes through, is a one-line ModelFileError naming the key, the value and the rule."""

import pytest

from pneugen.codegen.generate import CodegenConfig
from pneugen.config import rig as rigtables
from pneugen.config.estimator import MIN_WINDOW_SAMPLES
from pneugen.config.schema import replace_checked
from pneugen.errors import ModelFileError, PneugenError
from pneugen.model.rigfile import parse_rig
from pneugen.sim.scenario import load_scenario

from .helpers import assert_one_line_error, run_cli


def _raises(call, *fragments):
    with pytest.raises(ModelFileError) as e:
        call()
    msg = str(e.value)
    assert "\n" not in msg
    for frag in fragments:
        assert frag in msg, (frag, msg)
    return msg


# ---- the programmatic entry points: Rig.with_* and replace_checked
@pytest.mark.parametrize("method, changes, fragments", [
    ("with_controller", {"lawx": "paper"}, ["[controller] lawx", "unknown key", "known keys"]),
    ("with_controller", {"law": "fuzzy"}, ["[controller] law = 'fuzzy'", "must be one of"]),
    ("with_controller", {"law": 3}, ["[controller] law = 3", "must be a string"]),
    ("with_controller", {"hysteresis": 0.9}, ["[controller] hysteresis = 0.9", "[0, 0.5]"]),
    ("with_controller", {"min_dwell": float("nan")}, ["[controller] min_dwell", "finite"]),
    ("with_estimator", {"kindd": "chirp"}, ["[estimator] kindd", "unknown key"]),
    ("with_estimator", {"kind": "sine"}, ["[estimator] kind = 'sine'", "must be one of"]),
    ("with_estimator", {"chains": 2.5}, ["[estimator] chains = 2.5", "must be an integer"]),
    ("with_estimator", {"f_min": 30.0}, ["[estimator]", "f_min < f_max"]),
])
def test_rig_with_refuses_in_the_file_style(rig, method, changes, fragments):
    msg = _raises(lambda: getattr(rig, method)(**changes), *fragments)
    assert msg.startswith(rig.source)


def test_rig_with_mass_and_damping_are_checked(rig):
    _raises(lambda: rig.with_mass(-3.0), "[rig] sprung_mass = -3.0", "must be in [0.1, 5000]", "kg")
    _raises(lambda: rig.with_mass("heavy"), "[rig] sprung_mass = 'heavy'", "must be a number")
    _raises(lambda: rig.with_damping(-5.0), "[air_spring] damping = -5.0", "must be in [0, 100000]")
    assert rig.with_mass(130.0).M == 130.0
    assert rig.with_damping(40.0).file.air_spring.damping == 40.0


def test_accepted_changes_are_typed_as_the_file_would_be(rig):
    import numpy as np

    r = rig.with_estimator(chains=np.int64(3), sample_rate=np.float64(1000.0))
    assert type(r.estimator.chains) is int and r.estimator.chains == 3
    assert rig.with_controller(law="paper").file.controller.law == "paper"
    # the original is untouched (frozen tables)
    assert rig.file.controller.law == "transient"


def test_replace_checked_runs_the_table_check(rig):
    _raises(lambda: replace_checked(rig.estimator, "[estimator]", "x.toml", window_min=1.0),
            "x.toml: [estimator]", "need window_min <= window_initial")


# ---- shared rules, stated once
def test_window_rule_is_the_estimator_tables(model_text):
    text = model_text.replace("window_min = 0.08", "window_min = 0.01", 1)
    _raises(lambda: parse_rig(text, "w.toml"), "w.toml: [estimator]",
            f"need >= {MIN_WINDOW_SAMPLES}")


def test_pipe_count_limit_is_the_boards(model_text):
    extra = "".join(f'\n[[pipe]]\nname = "p{i}"\nrestriction = 1e-8\n'
                    for i in range(rigtables.MAX_PIPES))
    msg = _raises(lambda: parse_rig(model_text + extra, "p.toml"), "p.toml: [pipe]",
                  f"at most {rigtables.MAX_PIPES} entries")
    assert len(msg) < 200  # the value is summarised, not dumped


def test_codegen_config_refuses_bad_options():
    with pytest.raises(PneugenError, match="real = 'half'"):
        CodegenConfig(real="half").check()


# ---- files and the command line
def test_scenario_unknown_key_is_one_line(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[excitation]\nkind = "harmonic"\nwobble = 1\n')
    _raises(lambda: load_scenario(p), "[excitation] wobble", "unknown key")


def test_cli_unknown_mode_and_bad_model_key(write_model, model_text):
    cp = run_cli("simulate", "--scenario", "models/scenarios/fig10a.toml", "--modes", "adaptive:fuzzy")
    assert_one_line_error(cp, "adaptive:fuzzy", "laws", code=2)
    bad = write_model(model_text.replace("[reservoir]", "[reservoir]\nvolumee = 1.0", 1))
    cp = run_cli("formulas", "--model", bad)
    assert_one_line_error(cp, "[reservoir] volumee", "unknown key", code=2)


def test_the_key_reference_is_current():
    from pathlib import Path

    from pneugen.config.doc import reference_markdown

    doc = Path(__file__).resolve().parents[1] / "docs" / "model-file.md"
    assert doc.read_text() == reference_markdown(), \
        "docs/model-file.md is stale: python -m pneugen.config.doc > docs/model-file.md"
