"""Issue 14, deliverable 5: Table 2 and Figs. 8-10 on the laminar, the physical and the
calibrated plant (`pneugen.bench.side_by_side`, the report's section 6), and the road scenario
scaled to the rig (models/scenarios/road_rig.toml)."""

import math

import numpy as np
import pytest

from pneugen.bench import side_by_side as SB
from pneugen.model.rigfile import load_rig
from pneugen.sim.excitation import build_excitation
from pneugen.sim.loop import fixed_schedule, run_fixed
from pneugen.sim.run import damping_for_ratio, run_scenario
from pneugen.sim.scenario import load_scenario
from pneugen.sim.transients import PAPER_TABLE2, delay_after, periodic_fit
from pneugen.toolchain import SCENARIOS

from .helpers import ROOT

FS = 1000.0
PHYS = ROOT / "models" / "nieto2011_physical.toml"
CAL = ROOT / "models" / "nieto2011_calibrated.toml"


@pytest.fixture(scope="module")
def laminar_runs(rig):
    return SB.run_plant("laminar", rig)


@pytest.mark.parametrize("name", ["fig8", "fig9", "fig10a", "fig10b"])
def test_closed_form_excitation_is_the_scenario_series(rig, name):
    """The CVODES runs integrate the excitation in closed form: the same y, y' as the samples."""
    import casadi as ca

    sc = load_scenario(SCENARIOS / f"{name}.toml")
    ex = build_excitation(sc, rig, FS)
    for a, b, f in SB.excitation_pieces(sc, rig):
        ts = ca.SX.sym("t")
        fy = ca.Function("y", [ts], list(f(ts)))
        k = (ex.t >= a) & (ex.t < b)
        y, yd = (np.array(v).ravel() for v in fy.map(int(k.sum()))(ex.t[k][None, :]))
        np.testing.assert_allclose(y, ex.y[k], atol=1e-9 * np.abs(ex.y).max())
        np.testing.assert_allclose(yd, ex.yd[k], atol=1e-6 * np.abs(ex.yd).max())


def test_cvodes_run_is_the_loop_plant(rig):
    """`reference_run` (CVODES) against the loop's fixed-step plant, with a switch (Fig. 10a)."""
    sc = load_scenario(SCENARIOS / "fig10a.toml")
    ex = SB.cut(build_excitation(sc, rig, FS), 6.0)
    C, pipe = fixed_schedule(rig, len(ex.t), ex.t, "scheduled", sc.file.loop.switch, 0)
    ref = SB.reference_run(rig, ex, SB.excitation_pieces(sc, rig), C, pipe, "scheduled")
    loop = run_fixed(rig, ex, C, pipe, "scheduled")
    err = np.sqrt(np.mean((ref.x - loop.x) ** 2)) / np.sqrt(np.mean(loop.x ** 2))
    assert err < 5e-3, err
    assert ref.switch_times() == pytest.approx([2.0])


def test_periodic_fit_and_delay_on_a_known_decay():
    """A tone plus a decaying free oscillation: the fit finds the tone, the delay is where the
    free part falls below 5 % of the tone's amplitude, ln(e0 / (0.05 A)) / sigma."""
    t = np.arange(0, 20, 1e-3)
    A, e0, sig = 1e-3, 4e-3, 2.0
    x = A * np.sin(2 * math.pi * 3 * t) + e0 * np.exp(-sig * t) * np.cos(2 * math.pi * 2.2 * t)
    fit = periodic_fit(t, x, 3.0, 16.0, 19.0)
    assert fit.amplitude == pytest.approx(A, rel=1e-6)
    d = delay_after("x", t, x, fit(t), fit.amplitude, 0.0, 20.0, "fit")
    assert d.within
    assert d.delay == pytest.approx(math.log(e0 / (0.05 * A)) / sig, abs=0.25)
    short = delay_after("x", t, x, fit(t), fit.amplitude, 0.0, 2.0, "fit")
    assert not short.within and short.delay is None or math.isnan(short.delay)
    assert short.estimate == pytest.approx(d.delay, rel=0.3)  # the envelope's extrapolation


def test_laminar_table2_the_wide_pipe_rings_for_minutes(laminar_runs):
    """The paper's model: every switch to the wide pipe leaves a ring of minutes (damping
    ratio 0.0012), a switch to the narrow one settles in seconds."""
    d = laminar_runs.delays
    assert len(d) == len(PAPER_TABLE2) == 5
    for i in (0, 2, 3):  # -> wide
        assert d[i].delay is None and d[i].estimate > 100, (i, d[i].estimate)
    for i in (1, 4):  # -> narrow
        assert d[i].delay is not None and 1.0 < d[i].delay < 5.0, (i, d[i].delay)
    assert [x.t_switch for x in d] == pytest.approx([2.0, 2.0, 44.78, 10.0, 20.0], abs=0.01)


def test_table2_rows_carry_every_plant(laminar_runs):
    rows = SB.table2_rows([laminar_runs])
    assert [r["paper_experiment"] for r in rows] == [r[1] for r in PAPER_TABLE2]
    assert all("laminar" in r for r in rows)
    assert SB.format_delay(rows[0]["laminar"]).startswith("> run")
    chk = SB.within(rows, "laminar")
    assert [ok for *_, ok in chk] == [False] * 5  # no laminar row is near the paper's delays


def test_physical_smoke_fig10b_settles_and_stays_subsonic():
    """A short physical run (the physical plant is slow in the suite): Fig. 10(b)'s switch on
    the valve + pipe lines settles within seconds and no line reaches Mach 1."""
    prig = load_rig(PHYS)
    sc = load_scenario(SCENARIOS / "fig10b.toml")
    ex = SB.cut(build_excitation(sc, prig, FS), 9.0)
    C, pipe = fixed_schedule(prig, len(ex.t), ex.t, "scheduled", sc.file.loop.switch, 1)
    r = SB.reference_run(prig, ex, SB.excitation_pieces(sc, prig), C, pipe, "scheduled")
    assert r.assumptions.max_mach is not None and r.assumptions.max_mach < 1.0
    from pneugen.sim.transients import delay_periodic

    d = delay_periodic("10b", r.t, r.x, float(ex.f_true[0]), 2.0, 9.0)
    assert d.within and 1.0 < d.delay < 6.0, d.delay


def test_cvodes_run_takes_an_inertive_line():
    """`reference_run` on a rig whose narrow line carries its air column as states (mdot, p_m:
    six states): it runs (it assumed four before), the extra states start at rest and the
    spring's pressure stays near the four-state plant's (3.5 % of its swing: the column's mass)."""
    from pneugen.model.rigfile import parse_rig

    text = PHYS.read_text().replace('name = "narrow"\n', 'name = "narrow"\ninertance = true\n', 1)
    irig, prig = parse_rig(text, "inertive"), load_rig(PHYS)
    sc = load_scenario(SCENARIOS / "fig10b.toml")
    out = {}
    for k, r in (("inertive", irig), ("quasi-steady", prig)):
        ex = SB.cut(build_excitation(sc, r, FS), 3.0)
        C, pipe = fixed_schedule(r, len(ex.t), ex.t, "scheduled", sc.file.loop.switch, 1)
        out[k] = SB.reference_run(r, ex, SB.excitation_pieces(sc, r), C, pipe, "scheduled")
    ri, rq = out["inertive"], out["quasi-steady"]
    assert np.all(np.isfinite(ri.x)) and ri.assumptions.max_mach < 1.0
    ps_i, ps_q = ri.pressures[:, 0], rq.pressures[:, 0]
    assert 0 < np.abs(ps_i - ps_q).max() < 0.05 * np.ptp(ps_q), np.abs(ps_i - ps_q).max()


# ----------------------------------------------------------------------------------- the road
def _road_checks(rig, damping=None):
    sc = load_scenario(SCENARIOS / "road_rig.toml")
    run = run_scenario(rig, sc, damping=damping, progress=False)
    dur = sc.file.excitation.duration
    ch = rig.characteristic
    for m, r in run.results.items():
        z = rig.z0 + r.x - r.y
        assert r.stopped is None, (m, r.stopped)
        assert r.t[-1] == pytest.approx(dur - 1 / FS), m  # the whole duration
        assert r.stop_time == 0.0, m
        margin = min(z.min() - ch.z_min, ch.z_max - z.max())
        assert margin > 5e-3, (m, margin)  # at least 5 mm from either end of the range
    return run


def test_road_is_inside_what_the_actuator_played(rig):
    """The scaled road's base motion: peak and velocity within the paper's hydraulic unit's
    (tones of 1.5-3 mm; 1.5 mm at 10 Hz = 0.094 m/s)."""
    ex = build_excitation(load_scenario(SCENARIOS / "road_rig.toml"), rig, FS)
    assert np.abs(ex.y).max() <= 3e-3 and np.abs(ex.yd).max() <= 0.094
    assert np.sqrt(np.mean(ex.y**2)) > 0.3e-3  # not a trivial road either


@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_road_keeps_every_mode_inside_the_valid_range_on_the_laminar_plant(rig, zeta):
    run = _road_checks(rig, damping_for_ratio(rig, zeta) if zeta else None)
    assert set(run.results) == {"adaptive", "oracle", "passive:narrow", "passive:wide",
                                "passive:optimal"}


@pytest.mark.slow
def test_road_keeps_every_mode_inside_the_valid_range_on_the_physical_plant():
    """The valve + tube lines without added damping (the calibrated file damps more): about
    8-15 min, the physical closed loop runs at about 1 ms per 1 kHz step."""
    _road_checks(load_rig(PHYS))


# ------------------------------------------------------------------- the calibrated example
@pytest.fixture(scope="module")
def calibrated_rows():
    cal = SB.run_plant("calibrated", load_rig(CAL))
    return cal, SB.table2_rows([cal])


@pytest.mark.slow
def test_calibrated_example_meets_what_it_can(calibrated_rows):
    """models/nieto2011_calibrated.toml against the paper's measured delays at section 5's
    threshold: Fig. 10(a) and 10(b) within 30 %, every row within 45 % (the file before this
    calibration: Fig. 8's narrow -> wide +94 %); Mach <= 1 and no stop in every run
    (docs/model.md "A calibrated example")."""
    cal, rows = calibrated_rows
    strict = SB.within(rows, "calibrated", 0.30)
    assert [ok for *_, ok in strict[:2]] == [True] * 2, strict
    assert all(ok for *_, ok in SB.within(rows, "calibrated", 0.45)), strict
    assert cal.max_mach is not None and cal.max_mach <= 1.0
    assert cal.stop_time() == 0.0


def test_calibrated_example_differs_from_the_physical_file_only_where_marked():
    """The calibrated file is the physical one except its CALIBRATED keys (the report lists
    them, `report.physical.calibrated_changes`); every one carries the CALIBRATED mark."""
    from pneugen.report.physical import calibrated_changes

    changes = calibrated_changes(load_rig(PHYS), load_rig(CAL))
    keys = sorted(c.split(" = ")[0] for c in changes)
    assert keys == ["air_spring.damping", "pipe wide.valve_C", "rig.polytropic_exponent"], keys
    text = CAL.read_text()
    for k in keys:
        table, key = k.split(".")
        part = text[text.index(f'name = "{table[5:]}"'):] if table.startswith("pipe ") else text
        line = next(ln for ln in part.splitlines() if ln.startswith(key + " "))
        assert "CALIBRATED" in line, line


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="Fig. 9 against Fig. 8's narrow -> wide (one configuration, "
                                       "decay rates 3 /s and 7.3 /s), and Fig. 8's wide -> narrow "
                                       "mean-pressure offset (docs/model.md, 'A calibrated "
                                       "example')")
def test_calibrated_example_reproduces_every_measured_table2_row_within_30_percent(
        calibrated_rows):
    """The issue's target; it fails today (strict xfail: it will say so when it passes)."""
    _, rows = calibrated_rows
    bad = [(t, e) for t, e, ok in SB.within(rows, "calibrated", 0.30) if not ok]
    assert not bad, bad


@pytest.mark.slow
def test_physical_table2_is_seconds_not_minutes_and_subsonic():
    phy = SB.run_plant("physical", load_rig(PHYS))
    est = [d.estimate for d in phy.delays]
    assert all(1.0 < e < 30.0 for e in est), est  # seconds: the valve + tube lines damp
    assert phy.max_mach is not None and phy.max_mach <= 1.0
