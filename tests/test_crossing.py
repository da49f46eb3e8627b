"""The crossing bound (`bench/crossing.py`): how low a chirp's peak the oracle's own sequence of
valve moves reaches when re-timed, on the laminar file."""

from __future__ import annotations

import pytest

from pneugen.bench import crossing as X
from pneugen.model.rigfile import load_rig
from pneugen.toolchain import SCENARIOS

from .helpers import CHIRP

# a short down-chirp through f_tr (2.63 Hz) at the paper's 1.2 mm
SHORT = CHIRP.format(name="crossing_short", seed=6, amplitude=1.2e-3, f_start=3.4, f_end=2.0,
                     duration=30.0)


@pytest.mark.slow
def test_re_timing_the_oracles_moves_lowers_the_peak_and_the_model_is_the_plant(tmp_path):
    """~30 s: the oracle's run on a short chirp at 5 % damping, one IPOPT search."""
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    r = X.bound(load_rig(), p, 0.05, margins=(0.0,))
    # the oracle's record replayed as a schedule is the oracle's run
    assert abs(r["oracle_replayed"] / r["oracle_peak"] - 1.0) < 0.01, r
    w = r["rows"][0]
    assert w["status"] == "Solve_Succeeded", w
    # the search found what the oracle's timing does not: 1.27 -> 1.12 x C_r,opt when written,
    # 1.41 -> 1.29 with the law's timed move to the target (`move_timing`)
    assert w["optimised_peak"] < 0.95 * w["placed_peak"], w
    assert w["optimised_peak"] < 0.93 * r["oracle_peak"], w
    assert len(w["moves"]) == r["crossing_moves"]
    # IPOPT's model (the linearisation, trapezoidal steps) and the plant agree on the window
    assert abs(w["model_window_peak_mm"] / w["plant_window_peak_mm"] - 1.0) < 0.02, w


@pytest.mark.parametrize("argv, message", [
    (["--scenario", str(SCENARIOS / "fig8.toml")], "for chirps"),
    (["--model", "models/nieto2011_physical.toml"], "laminar line law"),
    (["--scenario", "/nonexistent/chirp.toml"], "not found"),
    (["--json", "/dev/null/rows.json"], "not a folder"),
    (["--json", "."], "is a directory"),
])
def test_the_crossing_bound_refuses_what_it_cannot_bound(argv, message, capsys):
    assert X.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize("argv", [["--margins", "abc"], ["--margins", "0.5"],
                                  ["--damping-ratio", "nan"], ["--no-such-option"]])
def test_the_crossing_bound_rejects_bad_options(argv, capsys):
    with pytest.raises(SystemExit) as e:
        X.main(argv)
    assert e.value.code == 2
    assert "Traceback" not in capsys.readouterr().err
