"""Bellows friction and elastic end stops (model/bellows.py) in the plant and the loop."""

import numpy as np
import pytest
import sympy as sp

from pneugen.model import bellows as B
from pneugen.model.rigfile import parse_rig
from pneugen.sim.run import run_scenario
from pneugen.sim.scenario import load_scenario


def _rig(model_text, extra):
    return parse_rig(model_text.replace("damping = 0.0 ", extra + "\ndamping = 0.0 ", 1))


def test_bellows_force_is_zero_inside_the_range_and_smooth_at_contact():
    f = B.bellows_force().subs({B.F_c: 0, B.c_stop: 0, B.k_stop: 1e5, B.z_min: 0.08,
                                B.z_max: 0.13})
    for zz in (0.081, 0.105, 0.129):
        assert f.subs({B.z: zz, B.zd: 0.3}) == 0
    # stiffness builds from zero at contact (C1) to k_stop far in
    df = sp.diff(f, B.z)
    assert float(df.subs({B.z: 0.13 + 1e-9, B.zd: 0})) == pytest.approx(0, abs=1.0)  # 1e-5 k_stop
    assert float(df.subs({B.z: 0.13 + 0.05, B.zd: 0})) == pytest.approx(-1e5, rel=0.05)
    assert float(f.subs({B.z: 0.075, B.zd: 0})) > 0  # the lower stop pushes up
    fr = B.bellows_force().subs({B.F_c: 20, B.v_eps: 1e-3, B.k_stop: 0, B.c_stop: 0})
    assert float(fr.subs({B.zd: 0.1, B.z: 0.1})) == pytest.approx(-20, rel=1e-6)


def test_stops_keep_the_run_going_and_report_the_time_on_them(tmp_path, model_text):
    """The wide pipe at its resonance with 1 mm input leaves the stroke (the laminar rig stops
    there); with bump stops the run goes on, the height stays near the range, the time counts."""
    rig = _rig(model_text, "stop_stiffness = 2.0e5\nstop_damping = 500.0")
    p = tmp_path / "s.toml"
    p.write_text('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 8.0\n'
                 'amplitude = 1e-3\nfrequency = "peak:wide"\n')
    r = run_scenario(rig, load_scenario(p), ["passive:wide"], progress=False).results["passive:wide"]
    assert r.stopped is None and r.t[-1] == pytest.approx(8.0, abs=2e-3)
    assert 0 < r.stop_time < 8.0
    z = rig.z0 + r.x - r.y
    ch = rig.characteristic
    assert ch.z_min - 0.02 < z.min() and z.max() < ch.z_max + 0.02
    assert np.all(np.isfinite(r.x))


def test_coulomb_friction_damps_a_free_oscillation(tmp_path, model_text):
    """Narrow pipe, a harmonic input switched off: friction ends the ringing much sooner."""
    p = tmp_path / "s.toml"
    p.write_text('[excitation]\nkind = "piecewise"\n[[excitation.segment]]\nduration = 2.0\n'
                 'amplitude = 1e-3\nfrequency = "peak:wide"\n[[excitation.segment]]\n'
                 'duration = 4.0\namplitude = 1e-7\nfrequency = 2.0\n')
    rms = {}
    for fc in (0.0, 30.0):
        rig = _rig(model_text, f"friction = {fc}")
        r = run_scenario(rig, load_scenario(p), ["passive:wide"], progress=False).results[
            "passive:wide"]
        tail = r.t > 4.0
        rms[fc] = float(np.sqrt(np.mean(r.x[tail] ** 2)))
    assert rms[30.0] < 0.2 * rms[0.0]
