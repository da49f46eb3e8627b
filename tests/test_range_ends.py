"""A model-file value at an end of its documented range runs (scripts/range_sweep.py sweeps every
key): the four that reached internal errors, and the numerics that now carry them."""

import numpy as np
import pytest
import scipy.linalg as sla

from pneugen.control import kalman, observer
from pneugen.model.rigfile import load_rig

from .helpers import MODEL, run_cli

SCENARIO = ('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 2.0\n'
            'amplitude = 1e-3\nfrequency = 2.0\n')


@pytest.mark.parametrize("old, new", [
    ("sprung_mass = 115.0", "sprung_mass = 5000.0"),         # Qd asymmetric beyond SciPy's check
    ("volume = 24.0e-3", "volume = 1e-5"),                   # SciPy's Riccati solver fails
    ("restriction = 1.0e-5", "restriction = 1e-2"),          # Van Loan's e^(-A dt) overflows
    ("window_max = 2.0", "window_max = 2.0\nobserver_base_noise = 1e-9"),
])
def test_a_key_at_its_ranges_end_simulates(tmp_path, old, new):
    text = MODEL.read_text()
    assert old in text
    (tmp_path / "m.toml").write_text(text.replace(old, new, 1))
    (tmp_path / "s.toml").write_text(SCENARIO)
    cp = run_cli("simulate", "--model", tmp_path / "m.toml", "--scenario", tmp_path / "s.toml",
                 "--json", "--modes", "adaptive,passive:optimal")
    assert cp.returncode == 0, cp.stderr


def test_riccati_doubling_equals_scipys_solution():
    rig = load_rig(MODEL)
    d = observer.design(rig, [1e-8, 1e-5])
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 2] = 1.0
    R = np.diag(d.Rm)
    for k in range(2):
        Q = 0.5 * (d.Qd[k] + d.Qd[k].T)
        P = sla.solve_discrete_are(d.Ad[k].T, H.T, Q, R)
        Pd = kalman._doubling(d.Ad[k], H, Q, R)
        assert np.abs(Pd - P).max() <= 1e-8 * np.abs(P).max()


def test_van_loan_by_doubling_equals_the_direct_exponential(monkeypatch):
    Aa = observer.augmented(load_rig(MODEL), 1e-5)  # ||Aa|| dt = 6.6: the direct one is exact
    Qc = np.diag([1e-3] * 4 + [0.0, 1.0])
    Ad, Qd = observer.van_loan(Aa, Qc, 1e-3)
    monkeypatch.setattr(observer, "VAN_LOAN_MAX", 0.5)
    Ad2, Qd2 = observer.van_loan(Aa, Qc, 1e-3)
    assert np.abs(Ad2 - Ad).max() < 1e-12 and np.abs(Qd2 - Qd).max() < 1e-12 * np.abs(Qd).max()
