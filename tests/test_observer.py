"""The base-motion observer (control/observer.py): y reconstructed from the LVDT, the spring
pressure and the valve state, so that the frequency estimator does not follow the free ringing."""

import dataclasses

import numpy as np
import pytest

from pneugen.control.observer import BaseMotionObserver, augmented, design, steady_gain, van_loan
from pneugen.estimators.windowed import WindowedEstimator
from pneugen.sim.excitation import build_excitation
from pneugen.sim.loop import board_front, controller_reference, fixed_schedule, run_fixed
from pneugen.control.laws import loop_law
from pneugen.sim.scenario import load_scenario

from .helpers import ROOT

SCEN = ROOT / "models" / "scenarios"


def test_van_loan_matches_the_matrix_exponential_and_a_fine_quadrature(rig):
    Aa = augmented(rig, rig.pipes[0].restriction)
    Qc = np.diag([1e-4] * 4 + [0.0, 100.0])
    dt = 1e-3
    Ad, Qd = van_loan(Aa, Qc, dt)
    import scipy.linalg as sla

    assert np.allclose(Ad, sla.expm(Aa * dt), rtol=1e-10, atol=1e-12)
    s = np.linspace(0.0, dt, 2001)
    E = [sla.expm(Aa * v) for v in s]
    integrand = np.array([e @ Qc @ e.T for e in E])
    assert np.allclose(Qd, np.trapezoid(integrand, s, axis=0), rtol=1e-4, atol=1e-12)


def test_every_configuration_has_a_stable_steady_state_filter(rig):
    d = design(rig, [p.restriction for p in rig.pipes] + [0.0])
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 2] = 1.0
    for k, (C_r, Ad) in enumerate(zip(d.restrictions, d.Ad)):
        K = steady_gain(d, k)
        err = (np.eye(6) - K @ H) @ Ad  # the estimation error's dynamics
        lam, vec = np.linalg.eig(err)
        if C_r == 0.0:  # all shut: the reservoir is cut off, p_r unobservable and constant
            keep = np.abs(vec[3]) < 0.99 * np.linalg.norm(vec, axis=0)
            assert np.sum(~keep) == 1 and np.isclose(lam[~keep][0], 1.0)
            lam = lam[keep]
        assert np.max(np.abs(lam)) < 1.0


@pytest.fixture(scope="module")
def switched_run(rig):
    """Fig. 10(a): the narrow pipe at its resonance, switched to the wide pipe at t = 2 s; the
    mass then rings at the wide configuration's 2.26 Hz on top of the 3.2 Hz excitation."""
    sc = load_scenario(SCEN / "fig10a.toml")
    ex = build_excitation(sc, rig, 1000.0)
    C, pipe = fixed_schedule(rig, len(ex.t), ex.t, "scheduled", sc.file.loop.switch, 0)
    r = run_fixed(rig, ex, C, pipe, "scheduled")
    x_meas = r.x + ex.noise[:len(r.x)]
    p_meas = r.pressures[:, 0] - rig.file.rig.atmospheric_pressure
    acting = np.append(pipe[1:], pipe[-1])  # the configuration acting from each sample on
    ob = BaseMotionObserver(rig, [p.restriction for p in rig.pipes])
    y_hat, _ = ob.run(x_meas, p_meas, controller_reference(rig), acting)
    return ex, r, x_meas, y_hat


def test_observer_reconstructs_the_base_motion(switched_run):
    ex, r, _, y_hat = switched_run
    late = r.t >= 4.0
    err = np.sqrt(np.mean((y_hat[late] - r.y[late]) ** 2))
    assert err < 0.1 * np.sqrt(np.mean(r.y[late] ** 2))


def test_estimator_on_the_observer_ignores_the_free_ringing(rig, switched_run):
    """Fed the LVDT the estimate sits at the ringing (2.3 Hz); fed y_hat, at the excitation."""
    ex, r, x_meas, y_hat = switched_run
    est = WindowedEstimator(rig.estimator)
    late = r.t >= 4.0
    f_true = ex.f_true[:len(r.t)][late]
    on_x = est.run_compiled(x_meas).f_hat[late]
    on_y = est.run_compiled(y_hat).f_hat[late]
    assert np.mean(np.abs(on_x / f_true - 1) > 0.02) > 0.9
    assert np.mean(np.abs(on_y / f_true - 1) > 0.02) < 0.02


def test_the_board_configuration_reads_through_the_observer(rig):
    law = loop_law(rig, 1000.0)
    assert board_front(rig, law, "response") is not None
    assert board_front(rig, law, "excitation") is None
    direct = dataclasses.replace(rig, file=dataclasses.replace(
        rig.file, estimator=dataclasses.replace(rig.file.estimator, source="direct")))
    assert board_front(direct, law, "response") is None
