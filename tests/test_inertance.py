"""Air-column inertance ([[pipe]] inertance = true, model/flow.py): off changes nothing; the
small-signal transfer equals the network's closed form; the fixed point moves; a closed valve
leaves a bounded column whose flow relaxes to zero."""

import math

import numpy as np
import pytest

from pneugen.errors import ModelFileError
from pneugen.model import numeric as N
from pneugen.model.flow import R_AIR, RHO_0, T_0, X_LINEAR
from pneugen.model.plant import equilibrium, small_signal_transmissibility, state_size
from pneugen.model.rigfile import load_rig, parse_rig
from pneugen.sim.harness import harness
from pneugen.sim.plant import plant, simulate_fixed, valve_inputs

from .helpers import ROOT

PHYS = ROOT / "models" / "nieto2011_physical.toml"
TEXT = PHYS.read_text()


def _inertive(which=("narrow",), value="true"):
    """The physical model file with `inertance = value` on the named lines."""
    lines, out, name = TEXT.split("\n"), [], None
    for ln in lines:
        out.append(ln)
        if ln.startswith("name = "):
            name = ln.split('"')[1]
        if ln.startswith("valve_m") and name in which:
            out.append(f"inertance = {value}")
    return parse_rig("\n".join(out))


def test_inertance_off_changes_nothing():
    """inertance = false written out is the file without the key: same states, same steps."""
    base, off = load_rig(PHYS), _inertive(("narrow", "wide"), "false")
    assert state_size(off) == 4 and len(equilibrium(off)) == 4
    n = 400
    t = np.arange(n) / 1000.0
    y = 1e-3 * np.sin(2 * math.pi * 3 * t)
    yd = np.gradient(y, 1e-3)
    W = valve_inputs(base, np.zeros(n), np.where(t < 0.2, 0, 1))
    a = simulate_fixed(plant(base, 1e-3), y, yd, W)
    b = simulate_fixed(plant(off, 1e-3), y, yd, W)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("flow", ["laminar", "pipe", "valve"])
def test_inertance_needs_a_valve_in_series(model_text, flow):
    text = TEXT.replace('flow = "valve+pipe"\ndiameter = 0.0014',
                        f'flow = "{flow}"\ndiameter = 0.0014', 1)
    text = text.replace("valve_m = 0.5\n", "valve_m = 0.5\ninertance = true\n", 1)
    if flow == "laminar":
        text = text.replace("diameter = 0.0014                # m, tube bore\n", "", 1)
    with pytest.raises(ModelFileError, match="inertance = true needs flow"):
        parse_rig(text)


def _line(rig, j):
    """(R_p, I, C_m, R_v) of line j in volumetric units at the static pressure P (closed form,
    independent of model/flow.py): Eq. 2's laminar resistance, I = rho L / A, the tube's
    compliance A L / P (isothermal), the valve's small-signal resistance from ISO 6358's law
    with its linear region (x > X_LINEAR) and the smoothing factors of its clamp and |.|."""
    P = equilibrium(rig)[2]
    RT = R_AIR * rig.file.rig.temperature
    c = rig.pipes[j].connection
    area = math.pi * c.diameter**2 / 4
    s = (1 - X_LINEAR) / (1 - c.valve_b)
    eps = s * (2 - s)
    smooth = (2 - 1e-6) / math.sqrt(1 + 1e-4)  # d w / d sigma at 0 (flow.valve_mass_flow)
    k_v = c.valve_C * RHO_0 * math.sqrt(T_0 / rig.file.rig.temperature) * smooth / (
        (1 - c.valve_b) * eps ** (1 - c.valve_m))  # kg/(s Pa)
    R_p = 128 * rig.file.rig.air_viscosity * c.length / (math.pi * c.diameter**4)
    return R_p, P / RT * c.length / area, area * c.length / P, P / (RT * k_v)


def closed_form(rig, open_pipe: int, omega: np.ndarray) -> np.ndarray:
    """X/Y(j omega) of the network: the spring sees the open line (R_p + I s, then the tube's
    compliance C_m, the valve R_v and the reservoir's compliance C_rv = V_r/(n P)) in parallel
    with each closed inertive line (R_p + I s + 1/(s C_m)). Eq. (8) depends on the connection
    only through the admittance the spring sees, 1/(1/C_r + 1/(s C_rv)): so X/Y = Eq. (8)
    with C_r replaced by C_eq(s) = 1/(1/Y(s) - 1/(s C_rv))."""
    P = equilibrium(rig)[2]
    C_rv = rig.file.reservoir.volume / (rig.file.rig.polytropic_exponent * P)
    out = []
    for om in omega:
        s = 1j * om
        Y = 0.0
        for j, p in enumerate(rig.pipes):
            inert = p.connection is not None and p.connection.inertance
            R_p, I, C_m, R_v = _line(rig, j)
            if j == open_pipe:
                Y += 1 / (R_p + I * s + 1 / (s * C_m + 1 / (R_v + 1 / (s * C_rv))))
            elif inert:
                Y += 1 / (R_p + I * s + 1 / (s * C_m))
        C_eq = 1 / (1 / Y - 1 / (s * C_rv))
        out.append(N.frequency_response(rig, "transmissibility", C_eq, np.array([om]))[0])
    return np.array(out)


@pytest.mark.parametrize("which, open_pipe", [(("narrow",), 0), (("narrow", "wide"), 0),
                                              (("narrow", "wide"), 1)])
def test_small_signal_transfer_equals_the_closed_form(which, open_pipe):
    rig = _inertive(which)
    w = np.zeros(len(rig.pipes) + 1)
    w[open_pipe] = 1.0
    om = 2 * math.pi * np.array([0.3, 1.0, 2.6, 3.4, 5.0, 20.0])
    lin = small_signal_transmissibility(rig, w, om)
    ref = closed_form(rig, open_pipe, om)
    assert np.max(np.abs(lin - ref) / np.abs(ref)) < 1e-6


def test_the_fixed_point_moves_with_inertance(capsys):
    """Without inertance every C_r gives |X/Y| = 2.83 at omega_tr (Eq. 10); with the narrow
    tube's column (I = 1.4e6 kg/m^4) in series the curves no longer meet there
    (../shared/notes/physics-facts.md)."""
    rig = _inertive()
    _, I, _, _ = _line(rig, 0)
    assert I == pytest.approx(1.4e6, rel=0.02)
    w_tr = math.sqrt(N.value(rig, "omega_tr_sq"))
    rows = []
    for C_r in (1e-10, 1e-9, 3e-9, 1e-8, N.value(rig, "Cr_opt"), 1e-7, 1e-6, 1e-5):
        lam = abs(N.frequency_response(rig, "transmissibility", C_r, np.array([w_tr]))[0])
        col = abs(N.frequency_response(rig, "transmissibility", 1 / (1 / C_r + 1j * w_tr * I),
                                       np.array([w_tr]))[0])
        rows.append((C_r, lam, col))
    # the model's own lines: narrow (inertive, valve + tube) and wide (quasi-steady)
    lines = [abs(small_signal_transmissibility(rig, w, [w_tr])[0])
             for w in ([1.0, 0, 0], [0, 1.0, 0])]
    with capsys.disabled():
        print(f"\n|X1/Y| at omega_tr = {w_tr / (2 * math.pi):.3f} Hz; I = {I:.3g} kg/m^4")
        print("C_r (m^5/(N s))   laminar   laminar + inertance")
        for C_r, lam, col in rows:
            print(f"{C_r:12.3g}   {lam:8.4f}   {col:8.4f}")
        print(f"model file, narrow inertive valve + tube: {lines[0]:.4f}; wide: {lines[1]:.4f}")
    lam = np.array([r[1] for r in rows])
    col = np.array([r[2] for r in rows])
    assert np.ptp(lam) < 1e-9 * lam[0] and lam[0] == pytest.approx(2.8266, abs=1e-4)
    assert col[0] == pytest.approx(lam[0], rel=1e-3)  # a tiny C_r: the column does not matter
    assert np.ptp(col) > 2.0 and np.all(np.diff(col) < 0)  # it moves, monotonically
    assert abs(lines[0] - lam[0]) > 0.05 * lam[0]


def test_a_closed_valve_leaves_a_bounded_column_whose_flow_relaxes():
    """Both lines inertive, the narrow one carrying a strong surge (0.5 g/s, half its valve's choked flow, p_m 0.3 bar above
    the spring) when every valve shuts: the column rings against the tube's volume and the
    spring, its flow never exceeds the surge and decays to zero; the pressures stay finite."""
    rig = _inertive(("narrow", "wide"))
    x0 = equilibrium(rig).copy()
    x0[4], x0[5] = 5e-4, x0[2] + 0.3e5
    n = 2000
    W = np.zeros((n, len(rig.pipes) + 1))
    xs = simulate_fixed(plant(rig, 1e-3), np.zeros(n), np.zeros(n), W, x0)
    mdot = xs[:, 4]
    assert np.all(np.isfinite(xs))
    assert np.max(np.abs(mdot[1:])) <= abs(mdot[0])
    assert np.max(np.abs(mdot[-200:])) < 1e-3 * abs(mdot[0])
    # the closed wide line breathes with the spring (its tube's volume fills) and settles too
    assert np.max(np.abs(xs[:, 6])) < 0.2 * abs(mdot[0])
    assert np.max(np.abs(xs[-200:, 6])) < 1e-3 * abs(mdot[0])
    assert np.all(np.abs(xs[-200:, 5] - xs[-200:, 2]) < 50.0)  # no column pressure drop left


def test_the_harness_carries_the_column_states():
    """The loop's rig side: state = 4 + 2 per inertive pipe, then the valve delay line."""
    rig = _inertive(("narrow", "wide"))
    hs = harness(rig, 1e-3, 10)
    assert hs.size == 8 + 10 + 2
    h = hs.initial_state(1)
    hn, _ = hs.advance(h, np.zeros(5), 1.0)
    assert np.allclose(np.array(hn).ravel()[:8], h[:8])
