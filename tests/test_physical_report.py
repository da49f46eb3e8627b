"""Issue 14, deliverable 5: the equivalent damping ratio of each line against stroke amplitude
(laminar: constant; valve + pipe: wide rising, narrow falling) and the fixed point |X1/Y| at
omega_tr under the nonlinear connection (`pneugen.bench.physical`, `pneugen bench physical`)."""

import json
import math

import numpy as np
import pytest

from pneugen.bench import physical as P
from pneugen.model import numeric as N
from pneugen.model.rigfile import load_rig

from .helpers import ROOT, assert_one_line_error, run_cli

AMPS = (0.05e-3, 1e-3, 5e-3)  # m


@pytest.fixture(scope="module")
def laminar():
    return load_rig(ROOT / "models" / "nieto2011.toml")


@pytest.fixture(scope="module")
def physical():
    return load_rig(ROOT / "models" / "nieto2011_physical.toml")


def _zeta(rows, pipe):
    return np.array([r.zeta_eq for r in rows if r.pipe == pipe])


@pytest.fixture(scope="module")
def lam_rows(laminar):
    return P.damping_table(laminar, AMPS, cycles=5)


@pytest.fixture(scope="module")
def phy_rows(physical):
    return P.damping_table(physical, AMPS, cycles=5)


def test_laminar_damping_is_independent_of_amplitude(laminar, lam_rows):
    """Eq. (2) is linear in p_r^2 - p_s^2: zeta_eq = k''/(2 k') of the linear model at every a,
    and the narrow line damps far more than the wide one (about .082 vs .0012)."""
    for pipe in ("narrow", "wide"):
        z = _zeta(lam_rows, pipe)
        assert z.max() / z.min() - 1 < 0.05, (pipe, z)
        # the linear complex stiffness k' + j k'' at the same frequency gives the same ratio
        om = P.natural_frequency(laminar, [p.name for p in laminar.pipes].index(pipe))
        k = complex(N.frequency_response(laminar, "stiffness",
                                         laminar.pipe(pipe).restriction, [om])[0])
        assert z[0] == pytest.approx(k.imag / (2 * k.real), rel=0.03), (pipe, z[0], k)
    assert _zeta(lam_rows, "narrow")[0] > 30 * _zeta(lam_rows, "wide")[0]


def test_physical_damping_wide_rises_narrow_falls(phy_rows, lam_rows):
    wide, narrow = _zeta(phy_rows, "wide"), _zeta(phy_rows, "narrow")
    assert np.all(np.diff(wide) > 0), wide
    assert np.all(np.diff(narrow) < 0), narrow
    assert wide[-1] > 2 * wide[0] and narrow[0] > 3 * narrow[-1]
    # the valve adds a resistance to the wide line even at the smallest stroke
    assert wide[0] > 5 * _zeta(lam_rows, "wide")[0]
    assert all(r.periodic < 1e-2 and r.energy > 0 for r in phy_rows)


def test_fixed_point_survives_the_nonlinear_connection(physical):
    """At small amplitude both pipes give the same |X1/Y| at omega_tr, Eq. (8)'s fixed point."""
    rows = [P.fixed_point_gain(physical, j, 0.3e-3, periods=15) for j in range(2)]
    g = [r.gain for r in rows]
    assert g[0] == pytest.approx(g[1], rel=0.01), g
    assert g[0] == pytest.approx(rows[0].gain_linear, rel=0.01)
    om = math.sqrt(N.value(physical, "omega_tr_sq"))
    assert all(r.omega_tr == pytest.approx(om) for r in rows)


def test_outputs_written(tmp_path, phy_rows):
    paths = P.write_outputs(phy_rows, [], tmp_path, "x")
    assert sorted(p.name for p in paths) == ["x_damping.csv", "x_damping.png"]
    head = (tmp_path / "x_damping.csv").read_text().splitlines()
    assert head[0].startswith("pipe_index,a_m") and len(head) == 1 + len(phy_rows)


def test_cli_rejects_bad_cycles():
    cp = run_cli("bench", "physical", "--cycles", "1")
    assert_one_line_error(cp, "--cycles", code=2)


def test_cli_json(tmp_path):
    cp = run_cli("bench", "physical", "--out", tmp_path, "--json", "--cycles", "3",
                 "--periods", "12", check=True)
    obj = json.loads(cp.stdout)
    assert set(obj["damping"]) == {"nieto2011", "nieto2011_physical"}
    assert len(obj["damping"]["nieto2011_physical"]) == 2 * len(P.AMPLITUDES)
    assert [r["amplitude"] for r in obj["fixed_point"]] == list(P.BASE_AMPLITUDES) * 2
    assert (tmp_path / "nieto2011_physical_damping.png").stat().st_size > 1000
