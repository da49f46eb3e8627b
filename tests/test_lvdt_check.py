"""The LVDT cross-check of the transient law's target (`control.lvdt_check`, `[estimator]
lvdt_check`): when it may hold a target back, and Fig. 10(b) with and without it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pneugen.control.laws import loop_law
from pneugen.control.lvdt_check import STATE, LvdtCheck, settle_samples
from pneugen.errors import ModelFileError
from pneugen.estimators.windowed import BIG, NumpyOps
from pneugen.model.rigfile import load_rig, parse_rig
from pneugen.sim.run import run_scenario
from pneugen.sim.scenario import load_scenario

from .helpers import MODEL, ROOT

FS = 1000.0


@pytest.fixture(scope="module")
def rig():
    return load_rig(MODEL)


def test_the_narrow_configuration_settles_in_seconds_and_the_wide_one_never(rig):
    """3 time constants of each configuration's slowest oscillatory mode: the narrow pipe's
    spring mode (zeta ~0.07 at 3.2 Hz) in about 2 s, the laminar wide pipe's (zeta ~1e-3) in
    minutes, more than any scenario lasts."""
    law = loop_law(rig, FS)
    narrow, wide = settle_samples(rig, law.restrictions, rig.estimator)[:2]
    assert 0.5 * FS < narrow < 5.0 * FS, narrow
    assert wide > 100.0 * FS, wide
    half = dataclasses.replace(rig.estimator, lvdt_check_settle=1.5)
    assert settle_samples(rig, law.restrictions, half)[0] == pytest.approx(narrow / 2)


def _check(**kw):
    cfg = dataclasses.replace(load_rig(MODEL).estimator, **kw)
    return LvdtCheck(cfg, [2000.0, BIG]), cfg


def _after_start():
    """The check's initial state, as long after power-on as the start-up hold lasts."""
    C = LvdtCheck.initial_state()
    C[STATE.index("since_start")] = BIG
    return C


def _run(chk, n, x, f_x=2.26, valid=1.0, noise=5e-9, acting=0.0, since0=1e6, C=None, y=None):
    C = _after_start() if C is None else C
    y = x if y is None else y
    for i in range(n):
        C, f_l, ok = chk.step(C, f_x, valid, noise, x[i % len(x)], 1.0, acting, since0 + i,
                              y[i % len(y)], NumpyOps)
    return C, f_l, ok


def test_the_check_holds_only_a_small_settled_response_with_a_recent_lvdt_estimate():
    chk, cfg = _check()
    t = np.arange(3000) / FS
    small = 0.1e-3 * np.sin(2 * np.pi * 2.26 * t)  # 0.07 mm rms: 1 x the LVDT noise's std
    large = 3e-3 * np.sin(2 * np.pi * 2.26 * t)  # 2.1 mm rms: 30 x
    C, f_l, ok = _run(chk, 3000, small)
    assert ok == 1.0 and f_l == pytest.approx(2.26)
    assert _run(chk, 3000, large)[2] == 0.0  # large: the estimate on y_hat decides
    assert _run(chk, 1500, small, since0=0.0)[2] == 0.0  # 1.5 s after a move: not settled
    assert _run(chk, 2500, small, since0=0.0)[2] == 1.0  # 2.5 s: settled (2 s)
    assert _run(chk, 3000, small, acting=1.0)[2] == 0.0  # the wide pipe never settles
    # the LVDT's estimate counts lvdt_check_hold after its last valid sample, no longer
    hold = int(cfg.lvdt_check_hold * FS)
    assert _run(chk, hold, small, valid=0.0, C=C)[2] == 1.0
    assert _run(chk, hold + 2, small, valid=0.0, C=C)[2] == 0.0


def test_power_on_is_a_move_and_a_small_base_motion_holds_the_target_until_it_has_settled():
    """Until the configuration at power-on has settled (2 s here) a base motion small against
    y_hat's noise holds the target where it is (ok, f_lvdt = 0: no side), whatever either
    estimate reads; a large base motion does not, even with a small response. Then the rule of
    a settled configuration: power-on counts as its last move."""
    cfg = load_rig(MODEL).estimator
    y_noise = [(0.1e-3) ** 2, (0.5e-3) ** 2]  # y_hat's white-equivalent noise, narrow and wide
    chk = LvdtCheck(cfg, [2000.0, BIG], 0, y_noise, 100.0)
    t = np.arange(3000) / FS
    small = 0.1e-3 * np.sin(2 * np.pi * 2.26 * t)  # on the LVDT and as the base motion
    base = 1.1e-3 * np.sin(2 * np.pi * 6.4 * t)  # 0.78 mm rms: above 5 x 0.1 mm
    C0 = LvdtCheck.initial_state()
    for n in (1, 500, 1998):
        C, f_l, ok = _run(chk, n, small, f_x=3.8, C=list(C0))
        assert ok == 1.0 and f_l == 0.0, n
        assert C[STATE.index("f_lvdt")] == pytest.approx(3.8)  # filtered meanwhile
    # a large base motion: the estimate on y_hat decides; not before y_start (the observer's
    # own start), and y_hat's mean square is the mean since then (no low-pass lag)
    assert _run(chk, 100, small, C=list(C0), y=base)[2] == 1.0
    assert _run(chk, 110, small, C=list(C0), y=base)[2] == 0.0
    # on the wide pipe the floor is higher: the same base motion is small there
    assert _run(chk, 500, small, acting=1.0, C=list(C0), y=base)[2] == 1.0
    # after the hold: the rule; the last move was power-on, 2 s ago (the narrow pipe settled)
    C, f_l, ok = _run(chk, 2001, small, f_x=3.8, C=list(C0))
    assert ok == 1.0 and f_l == pytest.approx(3.8)
    assert _run(chk, 2001, small, acting=1.0, C=list(C0))[2] == 0.0  # the wide pipe: never
    # a configuration at power-on that settles later holds longer; no floor: no hold
    late = LvdtCheck(cfg, [2000.0, 2500.0], 1, y_noise, 100.0)
    assert _run(late, 2200, small, acting=1.0, C=list(C0))[1] == 0.0
    assert _run(late, 2600, small, acting=1.0, C=list(C0))[1] == pytest.approx(2.26)
    assert _run(LvdtCheck(cfg, [2000.0, BIG]), 500, small, f_x=3.8, C=list(C0))[1] == 3.8


def test_the_start_up_hold_ends_at_lvdt_check_start_max_on_a_safe_pipe_that_never_settles():
    """A model file may make a barely damped pipe the safe one (settle: minutes, or BIG without
    a decaying mode); the start-up hold then ends at lvdt_check_start_max, not with it."""
    cfg = dataclasses.replace(load_rig(MODEL).estimator, lvdt_check_start_max=1.5)
    y_noise = [(0.1e-3) ** 2, (0.5e-3) ** 2]
    t = np.arange(3000) / FS
    small = 0.1e-3 * np.sin(2 * np.pi * 2.26 * t)
    C0 = LvdtCheck.initial_state()
    for settle in (BIG, 178.0 * FS):
        chk = LvdtCheck(cfg, [2000.0, settle], 1, y_noise, 100.0)
        assert chk.start == 1500.0
        assert _run(chk, 1499, small, f_x=3.8, acting=1.0, C=list(C0))[1:] == (0.0, 1.0)
        # then the rule: the wide pipe has not settled, so nothing holds the target
        assert _run(chk, 1501, small, f_x=3.8, acting=1.0, C=list(C0))[2] == 0.0
    # a safe pipe that settles before the cap keeps its own settle
    chk = LvdtCheck(cfg, [1000.0, BIG], 0, y_noise, 100.0)
    assert chk.start == 1000.0
    assert _run(chk, 999, small, f_x=3.8, C=list(C0))[1] == 0.0
    assert _run(chk, 1001, small, f_x=3.8, C=list(C0))[1] == pytest.approx(3.8)


def test_the_lvdt_estimate_is_low_passed_and_starts_at_its_first_value():
    chk, cfg = _check(lvdt_check_clip=10.0)  # the plain low-pass
    C, f_l, _ = _run(chk, 1, [0.0], f_x=3.0)
    assert f_l == 3.0
    n = int(cfg.lvdt_check_time * FS)
    _, f_l, _ = _run(chk, n, [0.0], f_x=2.0, C=C)
    assert f_l == pytest.approx(2.0 + np.exp(-1.0), rel=2e-3)  # one time constant


def test_wild_lvdt_windows_do_not_carry_the_low_pass_across_f_tr_and_a_true_change_is_followed():
    """Each valid estimate moves the low-pass by at most lvdt_check_clip of its value (times the
    gain): fig10b's burst (noise seed 7: 20 windows at 10.9 Hz, 30 at 7 Hz, for 2.3 Hz) carried
    the plain low-pass to 3.5 Hz, across f_tr (2.63 Hz); clipped, it moves by a few per cent. A
    true step of the frequency (2.3 -> 3.0 Hz) is followed within a second."""
    chk, cfg = _check()
    plain, _ = _check(lvdt_check_clip=10.0)
    C0, f0, _ = _run(chk, 1, [0.0], f_x=2.3)
    out = {}
    for name, c in (("clipped", chk), ("plain", plain)):
        C, _, _ = _run(c, 20, [0.0], f_x=10.9, C=list(C0))
        out[name] = _run(c, 30, [0.0], f_x=7.0, C=C)[1]
    assert out["plain"] > 2.63 * 1.02, out  # the failure: across f_tr and its margin
    # clipped: each of the 50 moves it by the limit, 0.1 x its value x the gain (1 / 200)
    slew = (1.0 + cfg.lvdt_check_clip / (cfg.lvdt_check_time * FS)) ** 50
    assert out["clipped"] == pytest.approx(f0 * slew, rel=1e-9) and out["clipped"] < 2.4, out
    # a true change: within 1 % of 3.0 Hz a second later, and not before 0.4 s (the slew limit)
    f_l = [_run(chk, n, [0.0], f_x=3.0, C=list(C0))[1] for n in (400, 1000)]
    assert f_l[0] < 0.97 * 3.0 and f_l[1] == pytest.approx(3.0, rel=1e-2), f_l
    # not during the start-up hold: a wild first window (13 Hz: the start's free response and
    # the noise) is forgotten within it, at the plain low-pass's rate
    y_noise = [(0.1e-3) ** 2, (0.5e-3) ** 2]
    start = LvdtCheck(cfg, [2000.0, BIG], 0, y_noise, 100.0)
    C = _run(start, 1, [0.0], f_x=13.0, C=LvdtCheck.initial_state())[0]
    C = _run(start, 1900, [0.0], f_x=2.3, C=C)[0]  # still within the hold (2 s)
    assert C[STATE.index("f_lvdt")] == pytest.approx(2.3, rel=1e-3)
    C = _run(chk, 1, [0.0], f_x=13.0, C=LvdtCheck.initial_state())[0]  # no hold: clipped
    assert _run(chk, 1000, [0.0], f_x=2.3, C=C)[1] > 5.0


def _fig10b(check: bool, zeta: float = 0.0, seed: int | None = None, tmp=None,
            controller: dict | None = None, **keys):
    rig = load_rig(MODEL)
    est = dataclasses.replace(rig.estimator, lvdt_check=check, **keys)
    ctl = dataclasses.replace(rig.file.controller, **(controller or {}))
    rig = dataclasses.replace(rig, file=dataclasses.replace(rig.file, estimator=est,
                                                            controller=ctl))
    path = ROOT / "models" / "scenarios" / "fig10b.toml"
    if seed is not None:  # the bench's scenario on another noise seed
        text = path.read_text()
        assert "\nseed = 4\n" in text
        path = tmp / f"fig10b_s{seed}.toml"
        path.write_text(text.replace("\nseed = 4\n", f"\nseed = {seed}\n"))
    sc = load_scenario(path)
    s = run_scenario(rig, sc, ["adaptive", "passive:narrow"], progress=False).summary()["modes"]
    return s["adaptive"]["rms_x"], s["passive:narrow"]["rms_x"], s["adaptive"]["switches"]


def test_fig10b_keeps_the_narrow_pipe_with_the_lvdt_check_and_leaves_it_without():
    """0.05 mm at the wide pipe's resonance (the narrow pipe is right): the estimate on y_hat
    crosses f_tr now and then; without the check the law follows it to the wide pipe at its
    resonance, with it the LVDT's own estimate (2.26 Hz) holds the target on the narrow pipe."""
    rms, narrow, moves = _fig10b(True)
    rms0, _, moves0 = _fig10b(False)
    assert rms0 > 1.3 * narrow and moves0 > 20, (rms0, narrow, moves0)  # the failure
    assert rms <= 1.02 * narrow, (rms, narrow)
    assert moves < moves0 / 4, (moves, moves0)


def test_fig10b_on_noise_seed_7_keeps_the_narrow_pipe_with_the_clipped_low_pass(tmp_path):
    """Seed 7: at 11.75 s a burst of the LVDT's noise windows (7-11 Hz) carried the plain
    low-pass of the LVDT's estimate across f_tr, and the law followed y_hat to the wide pipe
    at its resonance; clipped (`lvdt_check_clip`), the check holds the narrow pipe."""
    rms, narrow, moves = _fig10b(True, seed=7, tmp=tmp_path)
    # the plain low-pass's failure as it was (phasor_check 0: with the phasor check the law
    # does not brake the wide pipe there either, 1.66 mm rms with 7 moves)
    rms0, _, moves0 = _fig10b(True, seed=7, tmp=tmp_path, lvdt_check_clip=10.0,
                              controller={"phasor_check": 0.0})
    assert rms0 > 2.0 * narrow and moves0 > 20, (rms0, narrow, moves0)  # the failure
    assert rms <= 1.0 * narrow * (1 + 1e-9) and moves == 0, (rms, narrow, moves)


@pytest.mark.parametrize("key,value", [("lvdt_check_level", -1.0), ("lvdt_check_time", 0.0),
                                       ("lvdt_check_margin", 0.9), ("lvdt_check", 3),
                                       ("lvdt_check_start_max", -1.0),
                                       ("lvdt_check_start_max", 1e3),
                                       ("lvdt_check_clip", 0.0)])
def test_the_check_keys_are_range_checked(key, value):
    text = MODEL.read_text().replace("[estimator]", f"[estimator]\n{key} = {value}", 1)
    with pytest.raises(ModelFileError, match=key):
        parse_rig(text, MODEL)
