"""The plant with physical connection laws ([[pipe]] flow = ...): CVODES vs SDIRK3, the laminar
limit, the model file's rules, and `pneugen simulate` on models/nieto2011_physical.toml."""

import json
import math
import re

import casadi as ca
import numpy as np
import pytest

from pneugen.errors import ModelFileError
from pneugen.model.rigfile import load_rig, parse_rig
from pneugen.sim.native import native
from pneugen.sim.plant import _sample_step, plant, simulate_fixed, simulate_reference, valve_inputs

from .helpers import ROOT, run_cli

PHYS = ROOT / "models" / "nieto2011_physical.toml"
FS = 1000.0


@pytest.fixture(scope="module")
def prig():
    return load_rig(PHYS)


def _harmonic(A, f, T):
    t = np.arange(int(T * FS) + 1) / FS
    w = 2 * math.pi * f
    return t, A * np.sin(w * t), A * w * np.cos(w * t), (
        lambda ts: (A * ca.sin(w * ts), A * w * ca.cos(w * ts)))


@pytest.mark.parametrize("case", ["narrow", "switch"])
def test_physical_plant_matches_cvodes(prig, case):
    """SDIRK3 at 1 kHz against CVODES (rtol 1e-9) on the valve + pipe rig, 1 mm input."""
    t, y, yd, ex = _harmonic(1e-3, 3.0 if case == "narrow" else 2.5, 3.0)
    pipe = np.zeros(len(t), int) if case == "narrow" else np.where(t < 1.0, 0, 1)
    W = valve_inputs(prig, np.zeros(len(t)), pipe)
    ref = simulate_reference(prig, ex, t, W)
    xs = simulate_fixed(plant(prig, 1 / FS), y, yd, W)
    err = np.sqrt(np.mean((xs[:, 0] - ref[:, 0]) ** 2)) / np.sqrt(np.mean(ref[:, 0] ** 2))
    assert err < 5e-3
    tol = 2e-3 if case == "narrow" else 2e-2  # the switch's pressure surge, 1 ms steps
    assert np.max(np.abs(xs[:, 2] - ref[:, 2])) < tol * np.ptp(ref[:, 2])


def test_physical_plant_at_rest_stays_at_rest(prig):
    n = 1000
    W = valve_inputs(prig, np.zeros(n), np.ones(n, int))
    xs = simulate_fixed(plant(prig, 1 / FS), np.zeros(n), np.zeros(n), W)
    assert np.max(np.abs(xs[:, 0])) < 1e-12


def test_pipe_law_at_small_stroke_is_the_laminar_rig(model_text):
    """flow = "pipe" without entry/exit losses, D and L of Eq. (2): at 0.02 mm the run equals
    the laminar rig with the same C_r (the pipe law's laminar limit, in the plant)."""
    lam = parse_rig(model_text)
    text = model_text.replace('restriction = 1.0e-8             # C_r, m^5/(N s) (Sec. 2.2: "C_r ~ 1e-8")\n',
                              'flow = "pipe"\nlength = 0.52096\nK_in = 0.0\nK_out = 0.0\n')
    phys = parse_rig(text)
    assert phys.physical and phys.pipe("narrow").restriction == pytest.approx(1e-8, rel=1e-4)
    t, y, yd, _ = _harmonic(2e-5, 3.0, 3.0)
    pipe = np.zeros(len(t), int)
    a = simulate_fixed(plant(lam, 1 / FS), y, yd, np.full(len(t), lam.pipes[0].restriction))
    b = simulate_fixed(plant(phys, 1 / FS), y, yd, valve_inputs(phys, np.zeros(len(t)), pipe))
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < 1e-3 * np.max(np.abs(a[:, 0]))


@pytest.mark.parametrize("edit, fragment", [
    ('flow = "pipe"\n', "needs diameter and length"),
    ('flow = "valve"\nlength = 0.5\n', "takes no restriction"),
    ('flow = "bogus"\n', "one of"),
])
def test_physical_pipe_rules(model_text, edit, fragment):
    text = model_text.replace('name = "narrow"\n', 'name = "narrow"\n' + edit, 1)
    with pytest.raises(ModelFileError, match=fragment):
        parse_rig(text)


def test_valve_needs_its_conductance(model_text):
    text = re.sub(r'restriction = 1.0e-8[^\n]*\n', 'flow = "valve"\nlength = 0.5\n', model_text)
    with pytest.raises(ModelFileError, match="needs valve_C"):
        parse_rig(text)


def test_simulate_runs_the_physical_model_file(tmp_path):
    """`pneugen simulate --model models/nieto2011_physical.toml`: the Fig. 10a switch at 1 mm,
    shortened. The physical lines keep the pipe flow subsonic (the laminar law implies Mach ~18
    there) and the run reports it."""
    p = tmp_path / "s.toml"
    p.write_text('[excitation]\nkind = "harmonic"\n[[excitation.segment]]\nduration = 2.5\n'
                 'amplitude = 1e-3\nfrequency = "peak:narrow"\n[loop]\ninitial_pipe = "narrow"\n'
                 '[[loop.switch]]\ntime = 1.0\npipe = "wide"\n')
    cp = run_cli("simulate", "--model", PHYS, "--scenario", p, "--json", "--modes",
                 "scheduled,passive:optimal", check=True)
    obj = json.loads(cp.stdout)
    assert set(obj["modes"]) == {"scheduled", "passive:optimal"}
    assert obj["modes"]["scheduled"]["switch_times"] == [1.0]
    assert all(not m for m in obj["assumptions"].values()), obj["assumptions"]


def test_the_compiled_step_is_the_virtual_machines(prig, tmp_path):
    """sim.native: the step compiled to C (a long run's, `Plant.runner`) gives the virtual
    machine's results to round-off; a short run stays in the virtual machine."""
    pl = plant(prig, 1 / FS)
    fast = native(_sample_step(pl.rhs, pl.fJ, pl.dt, pl.substeps, pl.newton, ca.MX), tmp_path)
    if fast is None:
        pytest.skip("no host gcc")
    t, y, yd, _ = _harmonic(1e-3, 3.2, 1.5)
    W = valve_inputs(prig, np.zeros(len(t)), np.where(t < 0.7, 0, 1)).T
    args = (pl.x0, y[None, :-1], yd[None, :-1], y[None, 1:], yd[None, 1:], W[:, :-1], W[:, 1:])
    a = np.array(pl.step.mapaccum(len(t) - 1)(*args))
    b = np.array(fast.mapaccum(len(t) - 1)(*args))
    assert np.max(np.abs(a - b) / np.ptp(a, axis=1, keepdims=True)) < 1e-11
    assert pl.runner(100) is pl.step
