"""The chirp's peak at the f_tr crossing: how low a two-configuration valve schedule can hold it
(issue 13's chirp target, peak <= 1.10 x C_r,opt's).

The oracle transient law (the same law on the true frequency) misses the target on every
chirp of `pneugen bench laws`. Is that the law, or the physics? This bench takes the oracle's
own sequence of configurations through the crossing (its switch and its brake moves), places
its first move at f_tr (1 + m) for a few margins m, and lets IPOPT choose the moves' times to
minimise the peak |x| over the crossing with the same number of moves, none holding a
configuration for less than the valves take to act (`min_interval`): a valve schedule that
exists, and the peak it reaches. IPOPT's model is the laminar file's linearisation; the
schedule it returns is replayed on the model file's plant (the one the board's targets are
measured on), which is what the bench reports. The excitation is known to the optimiser: an
upper bound on the lowest peak of any law that switches through this sequence, not a law.

    python -m pneugen.bench.crossing [--scenario FILE ...] [--damping-ratio Z ...]
        [--margins=-0.01,-0.005,0,0.005] [--json OUT.json]

(the defaults: the four chirps of `pneugen bench laws` at 0 and 5 %, these margins; ~25 min, a
row at a time, 1.5-6.5 min each)

Formulation (`optimise`): single shooting over the moves' intervals d_i (the sum fixed, each
at least `min_interval` and at most SLACK longer than the oracle's), each interval in n_i
trapezoidal steps (A-stable: the wide configuration's pressures equalise at ~6e3 1/s) with the
chirp's analytic y, ydot; minimise s subject to -s <= x(t_j) <= s at every step; the result
replayed at the loop's rate on the nonlinear plant (`sim.loop.run_fixed`).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import ModelFileError, PneugenError
from ..model import numeric as N
from ..model.rigfile import Rig, load_rig
from ..signals import chirp_coefficients
from ..sim.excitation import build_excitation
from ..sim.loop import run_fixed
from ..sim.run import damping_for_ratio, run_scenario, with_damping
from ..sim.scenario import load_scenario
from ..control.laws import law_of
from ..toolchain import SCENARIOS as SCENARIO_DIR
from ..util import check_output, write_json

SCALE = np.array([1e-3, 1e-2, 1e3, 1e3])  # x (mm), v, p_s, p_r (kPa): IPOPT's state units
STEP = 2e-3        # s: the longest trapezoidal step
SLACK = 0.3        # s: how much longer than the oracle's an interval may become
MIN_HOLD = 0.01    # s: the shortest configuration held (`min_interval`)
PRE, POST = 4.0, 6.0  # s of the window before the first and after the last crossing move
NEAR = 0.15        # the crossing: the oracle's moves within +-15 % of f_tr
MARGINS = (-0.01, -0.005, 0.0, 0.005)  # the bench's (docs/laws.md)
CHIRPS = ("fig9", "chirp_down", "up_fast", "down_slow")


@dataclass
class Crossing:
    """The oracle's schedule through the crossing: per sample configuration `pipe`, the window
    [ka, kb) of samples, the configurations in order `seq` and the moves' samples `moves`."""
    pipe: np.ndarray
    ka: int
    kb: int
    seq: list
    moves: np.ndarray


def _configs(rig: Rig) -> list[tuple[np.ndarray, np.ndarray]]:
    """(A, B) of the linearisation per configuration of the law (scaled state, input (y, ydot))."""
    out = []
    for c in law_of(rig).d.configs:
        A, B = N.linear_matrices(rig, c.C_r)
        out.append((np.diag(1 / SCALE) @ A @ np.diag(SCALE), np.diag(1 / SCALE) @ B))
    return out


def crossing_of(pipe: np.ndarray, f_true: np.ndarray, f_tr: float, fs: float) -> Crossing:
    """The oracle's moves within NEAR of f_tr, and the window around them."""
    mv = np.flatnonzero(np.diff(pipe) != 0) + 1
    mv = mv[np.abs(f_true[mv] / f_tr - 1) < NEAR]
    if mv.size == 0:
        raise ModelFileError("the oracle makes no move within 15 % of f_tr: no crossing")
    ka = max(int(mv[0] - PRE * fs), 0)
    kb = min(int(mv[-1] + POST * fs), len(pipe))
    return Crossing(pipe, ka, kb, [int(pipe[ka])] + [int(pipe[k]) for k in mv], mv)


def placed(cr: Crossing, f_true: np.ndarray, f_tr: float, margin: float) -> Crossing:
    """The same moves shifted so that the first sits where the true frequency is f_tr (1 +
    margin) (the window kept; the moves stay inside it)."""
    k_at = int(np.argmin(np.abs(f_true[cr.ka:cr.kb] / f_tr - 1 - margin))) + cr.ka
    shift = int(np.clip(k_at - cr.moves[0], cr.ka + 1 - cr.moves[0],
                        cr.kb - 1 - cr.moves[-1]))
    return _with_moves(cr, cr.moves + shift)


def _with_moves(cr: Crossing, moves: np.ndarray) -> Crossing:
    pipe = cr.pipe.copy()
    bounds = np.concatenate([[cr.ka], moves, [cr.kb]])
    for c, a, b in zip(cr.seq, bounds[:-1], bounds[1:]):
        pipe[a:b] = c
    return Crossing(pipe, cr.ka, cr.kb, cr.seq, moves)


def _step_functions(configs, e) -> list[ca.Function]:
    """Per configuration: one trapezoidal step (x, t, h) -> x_next with the chirp's y, ydot."""
    x, t, h = ca.MX.sym("x", 4), ca.MX.sym("t"), ca.MX.sym("h")
    p0, p1, p2 = chirp_coefficients(e.f_start, e.f_end, e.duration, e.phase)

    def u(tt):
        ph = p0 + p1 * tt + p2 * tt * tt
        return ca.vertcat(e.amplitude * ca.sin(ph), e.amplitude * ca.cos(ph) * (p1 + 2 * p2 * tt))

    out = []
    for k, (A, B) in enumerate(configs):
        A, B, eye = ca.DM(A), ca.DM(B), ca.DM.eye(4)
        rhs = ca.mtimes(eye + h / 2 * A, x) + h / 2 * ca.mtimes(B, u(t) + u(t + h))
        out.append(ca.Function(f"trap{k}", [x, t, h], [ca.solve(eye - h / 2 * A, rhs)]))
    return out


def optimise(steps, cr: Crossing, x_a: np.ndarray, t_a: float, fs: float,
             min_interval: float, s0: float, max_iter: int = 300) -> tuple[np.ndarray, str, float]:
    """(the moves' samples, IPOPT's status, the window's peak |x| (m) on the linearisation):
    the intervals between the window's start, the moves and its end that minimise the peak
    |x| in the window (same sequence, same end), started from `cr`'s with the bound s0 (m)."""
    d0 = np.diff(np.concatenate([[cr.ka], cr.moves, [cr.kb]])) / fs
    d, s = ca.MX.sym("d", len(d0)), ca.MX.sym("s")
    x, tc, g = ca.DM(x_a / SCALE), ca.MX(t_a), []
    for i, c in enumerate(cr.seq):
        n_i = max(4, int(math.ceil((d0[i] + SLACK) / STEP)))
        for _ in range(n_i):
            x = steps[c](x, tc, d[i] / n_i)
            tc = tc + d[i] / n_i
            g.append(x[0])
    g = ca.vertcat(*g)
    ng = g.numel()
    nlp = {"x": ca.vertcat(d, s), "f": s, "g": ca.vertcat(g - s, g + s, ca.sum1(d))}
    solver = ca.nlpsol("crossing", "ipopt", nlp, {
        "ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": max_iter,
        "ipopt.hessian_approximation": "limited-memory", "ipopt.sb": "yes"})
    lo = max(min_interval, 1.0 / fs)
    r = solver(x0=np.concatenate([d0, [s0 / SCALE[0]]]),
               lbx=np.concatenate([np.full(len(d0), lo), [0.0]]),
               ubx=np.concatenate([d0 + SLACK, [np.inf]]),
               lbg=np.concatenate([np.full(ng, -np.inf), np.zeros(ng), [d0.sum()]]),
               ubg=np.concatenate([np.zeros(ng), np.full(ng, np.inf), [d0.sum()]]))
    z = np.array(r["x"]).ravel()
    moves = cr.ka + np.round(np.cumsum(z[:-1])[:-1] * fs).astype(int)
    return np.maximum.accumulate(moves), solver.stats()["return_status"], float(z[-1] * SCALE[0])


def min_interval(rig: Rig) -> float:
    """The shortest time a configuration may be held (s): a solenoid valve that takes its
    `[valves] delay` (and travel) to act passes no shorter pulse, and at least MIN_HOLD."""
    v = rig.file.valves
    return max(v.delay + v.travel, MIN_HOLD)


def _peak(rig: Rig, ex, pipe: np.ndarray, settle: float, window=None) -> float:
    """The peak |x| after `settle` (or within the samples `window`, a slice) of the schedule
    on the model file's (nonlinear) plant."""
    cfg = law_of(rig).d.configs
    C = np.array([cfg[c].C_r for c in pipe])
    r = run_fixed(rig, ex, C, np.where(pipe < len(rig.pipes), pipe, -1), "schedule")
    x = np.abs(np.asarray(r.x))
    return float(np.max(x[window] if window is not None else x[ex.t[:len(x)] >= settle]))


def _state_at(configs, ex, pipe: np.ndarray, k: int, fs: float) -> np.ndarray:
    """The linear plant's state (SI) at sample k under the schedule, from rest (exact ZOH)."""
    import scipy.linalg as sla  # heavy: only here

    mats = []
    for A, B in configs:
        M = np.zeros((6, 6))
        M[:4, :4], M[:4, 4:] = A / fs, B / fs
        E = sla.expm(M)
        mats.append((E[:4, :4], E[:4, 4:]))
    s = np.zeros(4)
    for j in range(k):
        Ad, Bd = mats[pipe[j]]
        s = Ad @ s + Bd @ np.array([ex.y[j], ex.yd[j]])
    return s * SCALE


def bound(rig0: Rig, path: Path, zeta: float, margins=MARGINS) -> dict:
    """One chirp at one damping ratio: C_r,opt's and the oracle's peaks and, per margin, the
    oracle's sequence placed there and then re-timed by `optimise` (peaks x C_r,opt's on the
    model file's plant, moves, IPOPT's status)."""
    t0 = time.perf_counter()
    sc = load_scenario(path)
    e = sc.file.excitation
    if e.kind != "chirp":
        raise ModelFileError(f"{path}: [excitation] kind = {e.kind!r}: the crossing bound is for "
                             "chirps")
    if rig0.physical:
        raise ModelFileError("the crossing bound needs the laminar line law (its linearisation is "
                             "the plant's at every stroke): the model file has physical lines")
    damping = damping_for_ratio(rig0, zeta) if zeta else None
    rig = with_damping(rig0, damping) if zeta else rig0
    fs = rig.estimator.sample_rate
    ex = build_excitation(sc, rig, fs)
    f_tr = math.sqrt(N.value(rig, "omega_tr_sq")) / (2 * math.pi)
    run = run_scenario(rig0, sc, ("oracle:transient", "passive:optimal"), damping=damping,
                       progress=False)
    s = run.summary()["modes"]
    pk_opt, pk_orc = s["passive:optimal"]["peak_x"], s["oracle:transient"]["peak_x"]
    cr = crossing_of(np.asarray(run.results["oracle:transient"].pipe), ex.f_true, f_tr, fs)
    configs = _configs(rig)
    steps = _step_functions(configs, e)
    x_a = _state_at(configs, ex, cr.pipe, cr.ka, fs)
    settle = sc.file.loop.settle_time
    rows = []
    for m in margins:
        cm = placed(cr, ex.f_true, f_tr, m)
        pk_placed = _peak(rig, ex, cm.pipe, settle)
        moves, status, pk_model = optimise(steps, cm, x_a, float(ex.t[cr.ka]), fs,
                                           min_interval(rig), pk_placed)
        best = _with_moves(cm, moves)
        pk_best = _peak(rig, ex, best.pipe, settle)
        # the same window on the plant: what IPOPT's model (the linearisation) is worth
        pk_window = _peak(rig, ex, best.pipe, settle, slice(cr.ka, cr.kb))
        if pk_best > pk_placed:  # a local search that ended worse than its start: keep the start
            best, pk_best = cm, pk_placed
        rows.append({"margin": m, "placed_peak": pk_placed / pk_opt,
                     "optimised_peak": pk_best / pk_opt, "status": status,
                     "model_window_peak_mm": pk_model * 1e3,
                     "plant_window_peak_mm": pk_window * 1e3,
                     "moves": [float(ex.t[k]) for k in best.moves]})
    return {"scenario": sc.name, "damping_ratio": zeta, "f_tr": f_tr, "opt_peak_mm": pk_opt * 1e3,
            "oracle_peak": pk_orc / pk_opt, "oracle_replayed": _peak(rig, ex, cr.pipe, settle) /
            pk_opt, "crossing_moves": len(cr.moves), "rows": rows,
            "seconds": time.perf_counter() - t0}


def _floats(text: str, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: a comma-separated list of numbers") from None
    if not vals or not all(math.isfinite(v) and -0.1 <= v <= 0.1 for v in vals):
        raise argparse.ArgumentTypeError(f"{what}: each in [-0.1, 0.1] (relative to f_tr)")
    return vals


def _ratios(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError("a comma-separated list of numbers") from None
    if not all(math.isfinite(v) and 0.0 <= v <= 0.5 for v in vals):
        raise argparse.ArgumentTypeError("each damping ratio in [0, 0.5]")
    return vals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pneugen.bench.crossing",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, default=None, help="rig model file (laminar lines)")
    ap.add_argument("--scenario", type=Path, action="append",
                    help="a chirp scenario (default: the bench's four chirps)")
    ap.add_argument("--damping-ratio", type=_ratios, default=[0.0, 0.05],
                    help="comma-separated structural damping ratios (default 0,0.05)")
    ap.add_argument("--margins", type=lambda t: _floats(t, "--margins"), default=list(MARGINS),
                    help="where the first crossing move is placed, relative to f_tr")
    ap.add_argument("--json", type=Path, help="write the rows here")
    a = ap.parse_args(argv)
    try:
        paths = a.scenario or [SCENARIO_DIR / f"{n}.toml" for n in CHIRPS]
        if a.json:  # refused before the work, not after it
            check_output(a.json, "--json", *paths, a.model)
        rig = load_rig(a.model) if a.model else load_rig()
        out = []
        for p in paths:
            for z in a.damping_ratio:
                r = bound(rig, p, z, a.margins)
                out.append(r)
                _print(r)
    except PneugenError as err:
        print(f"pneugen: error: {err}", file=sys.stderr)
        return 2
    if a.json:
        write_json(a.json, out)
    return 0


def _print(r: dict) -> None:
    best = min(r["rows"], key=lambda w: w["optimised_peak"])
    print(f"{r['scenario']} zeta {r['damping_ratio']:g}: C_r,opt peak {r['opt_peak_mm']:.3f} mm; "
          f"oracle law {r['oracle_peak']:.3f} x (its schedule replayed {r['oracle_replayed']:.3f}),"
          f" {r['crossing_moves']} moves at the crossing; best re-timed {best['optimised_peak']:.3f}"
          f" x with the first move at f_tr {100 * best['margin']:+.1f} % ({r['seconds']:.0f} s)")
    for w in r["rows"]:
        print(f"    first move at f_tr {100 * w['margin']:+5.1f} %: placed {w['placed_peak']:.3f} x,"
              f" re-timed {w['optimised_peak']:.3f} x ({w['status']})")


if __name__ == "__main__":
    sys.exit(main())
