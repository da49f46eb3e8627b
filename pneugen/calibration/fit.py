"""Calibration of the connection, damping and friction parameters from a rig recording, and replay.

Multiple shooting over the symbolic plant (`model.plant.physical_plant_expressions` with the
fitted parameters as CasADi symbols), solved by IPOPT with a Gauss-Newton Hessian (Bock's
generalised Gauss-Newton: the objective's exact, constant Hessian, no constraint curvature):

    min_{X, eta}  sum_k ((x_k - x_k^meas)/s_x)^2 + ((p_s,k - p_s,k^meas)/s_p)^2 + PRIOR |eta|^2
    s.t.          X_{k+1} = Phi(X_k, y, w, theta(eta))   inside each window

Phi: RK4 over one shooting interval (10 ms = 5 steps of 2 ms on the 1 kHz samples of y, ydot);
with an inertive pipe (its tube's node, ~1e4 1/s) the L-stable, linearly implicit ROS2 instead,
one step per sample (`ros2_step`), the pipe's (mdot, p_m) at each window's first node held at
their settled start (`_Problem.held`, `_settled_nodes`),
theta_i = theta0_i exp(eta_i) (positive, scaled, |eta_i| <= ETA_MAX and theta_i within the key's
documented range, `key_bounds`, so that the file written loads; the weak prior keeps a
parameter the record does not excite at its start). The recording is fitted on windows (WINDOW s each, one at each valve switch,
spread over the record, their initial states free), which keeps the fit to a minute. Standard
errors: s^2 (J^T J)^-1 of the condensed residual Jacobian J = d r / d(window states, eta), s^2 =
RSS / (m - n); correlations from the same matrix.

The valve delay (`--fit valve_delay`, written to [valves] delay): the recorded mask acts d s
late (`recording.delayed_openings`: a one-sample ramp). In the fit each switch is a logistic
step 1/2 (1 + tanh((t - t_sw - d)/tau)) about the ramp's centre t_sw, tau = dt/pi (the ramp's
variance), and each RK4 step takes its exact mean over the step, closed form in log cosh
(`StepOpenings`): C-infinity in d (the exact mean of the ramp is only C1, and its kinks at
whole samples stall IPOPT at a whole-sample delay), the same time shift as the ramp. So d is
one more IPOPT variable (d = d_0 + 10 ms eta_d, inside [0, 0.1] s), no outer search. Without
the key d is the model file's [valves] delay.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..config.rig import AirSpringTable, PipeTable, RigTable
from ..config.schema import field_bounds
from ..errors import PneugenError
from ..identify.static_reading import identify
from ..model.characteristic import LinearCharacteristic
from ..model.plant import SPRING_KEYS, inertive_pipes, physical_plant_expressions
from ..model import numeric as N
from ..model.rigfile import Rig
from .recording import Recording, openings, motion_and_noise
from .replay import REST_TOLERANCE, lvdt_zero, start_samples

RK4_STEP = 2  # samples of the 1 kHz record per RK4 step
INTERVAL = 5  # RK4 steps per shooting interval
ROS2_SUBSTEPS = RK4_STEP  # ROS2 steps per RK4 step (an inertive rig): one per sample
WINDOW = 0.5  # s per fitted window
LEAD = 0.1  # s of a window before the valve switch it holds
PRIOR = 1e-4  # weight of eta^2: keeps a parameter the data cannot see at its start value
ETA_MAX = 3.0  # |ln(theta/theta0)| <= 3: a fitted value within a factor 20 of its start
DEFAULT_FLOOR = {"damping": 50.0, "friction": 5.0,  # start of a key that is 0 in the file
                 "air_spring.effective_area_slope": -1e-2}
DELAY_KEY = "valve_delay"  # --fit key of the valve delay ([valves] delay)
MASS_KEY = "sprung_mass"  # identified from the recording's static pressure, not fitted
DELAY_SCALE = 0.01  # s per unit of the delay's IPOPT variable
DELAY_MAX = 0.1  # s: the range of [valves] delay
TIME_LIMIT = 240.0  # s of IPOPT's wall clock by default (the 5 minutes of fitting, with
# the set-up and the standard errors): past it the fit stops at its last iterate, not converged
TIME_LIMIT_RANGE = (1.0, 86400.0)  # s: what --time-limit accepts


def fit_keys(rig: Rig) -> list[str]:
    """Every key `--fit` accepts for this rig."""
    keys = ["damping", "friction", "polytropic_exponent", DELAY_KEY]
    linear = isinstance(rig.characteristic, LinearCharacteristic)
    if linear and all(p.name != "air_spring" for p in rig.pipes):  # (a pipe's keys are name.key)
        keys += list(SPRING_KEYS)
    for p in rig.pipes:
        law = "laminar" if p.connection is None else p.connection.law
        mine = (["restriction"] if law == "laminar" else
                (["valve_C"] if "valve" in law else []) +
                (["length", "diameter", "K_in", "K_out"] if "pipe" in law else []))
        keys += [f"{p.name}.{k}" for k in mine]
    return keys


def default_keys(rig: Rig) -> list[str]:
    """The physical connection model: each valve's sonic conductance (a laminar pipe: its C_r);
    the bellows' viscous damping and Coulomb friction; the polytropic index and the valve delay;
    on a linear characteristic the spring's volume and the slope of its effective area. The
    lines' lengths are kept: with the valves they are ~0.99 correlated on a switching record
    (fit them with --fit when a blow-down test separates them). Why the keys besides the valves
    and the damping (docs/model.md, "What the default fit covers"): a rig whose n is 1.3
    against the file's 1.0 replayed at 107 % error after a fit of the valves and the damping
    alone, one with 5 N of friction at 31 %, one whose spring is 10 % larger at 49 % and one
    whose area slope is 30 % smaller at 119 % after a fit of the keys before these two; with
    them, every noise-free variant tried within 5 % (with 0.1 mm and 1 kPa of noise within
    7.4 %, of which the noise alone is 3 %)."""
    keys = [f"{p.name}.restriction" if p.connection is None else
            f"{p.name}.valve_C" if "valve" in p.connection.law else f"{p.name}.length"
            for p in rig.pipes]
    spring = [k for k in SPRING_KEYS if k in fit_keys(rig)]
    return keys + ["damping", "friction", "polytropic_exponent", DELAY_KEY] + spring


def unexcited(rig: Rig, keys: list[str], valves: np.ndarray) -> dict:
    """{key: why} for the pipe keys among `keys` whose pipe the recording never opens (its bit
    of the valves mask is never set): nothing in the record depends on them."""
    opened = int(np.bitwise_or.reduce(np.asarray(valves, int))) if len(valves) else 0
    out = {}
    for k in keys:
        name = k.split(".", 1)[0] if "." in k and k not in SPRING_KEYS else None
        if name is None:
            continue
        j = [p.name for p in rig.pipes].index(name)
        if not opened >> j & 1:
            out[k] = f"the recording never opens pipe {name} (valves bit {j})"
    return out


def key_bounds(key: str) -> tuple[float, float]:
    """The documented range of a plant key (docs/model-file.md): a fitted value stays in it,
    so that the model file calibrate writes is one the loader takes."""
    if key in ("damping", "friction"):
        return field_bounds(AirSpringTable, key)
    if key in SPRING_KEYS:
        return field_bounds(AirSpringTable, key.split(".", 1)[1])
    if key == "polytropic_exponent":
        return field_bounds(RigTable, key)
    return field_bounds(PipeTable, key.split(".", 1)[1])


def _eta_bounds(keys: list[str], theta0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of eta = ln(theta / theta0): within ETA_MAX and within each key's range (theta
    keeps theta0's sign: a negative start, the area slope's, is bounded by its range's lower
    end in magnitude)."""
    lo, hi = np.full(len(keys), -ETA_MAX), np.full(len(keys), ETA_MAX)
    for i, (k, t0) in enumerate(zip(keys, theta0)):
        a, b = key_bounds(k)
        if t0 < 0:
            a, b = -b, -a
        if a > 0:
            lo[i] = max(lo[i], math.log(a / abs(t0)))
        if math.isfinite(b):
            hi[i] = min(hi[i], math.log(b / abs(t0)))
    return lo, hi


def current_value(rig: Rig, key: str) -> float:
    if key == MASS_KEY:
        return float(rig.M)
    a = rig.file.air_spring
    if key in ("damping", "friction"):
        return getattr(a, key)
    if key == "polytropic_exponent":
        return rig.file.rig.polytropic_exponent
    if key == DELAY_KEY:
        return rig.file.valves.delay
    if key in SPRING_KEYS:
        return getattr(a, key.split(".", 1)[1])
    name, k = key.split(".", 1)
    p = rig.pipe(name)
    return p.restriction if k == "restriction" else getattr(p.connection, k)


def check_keys(rig: Rig, keys: list[str]) -> None:
    """One-line errors for keys this rig cannot fit (unknown, repeated, none)."""
    known = fit_keys(rig)
    bad = [k for k in keys if k not in known]
    if bad:
        raise PneugenError(f"--fit: unknown key {bad[0]!r} (this model: {', '.join(known)})")
    if not keys or len(set(keys)) != len(keys):
        raise PneugenError("--fit: give each key once, at least one")


@dataclass
class FitResult:
    keys: list
    values: dict
    start: dict
    stderr: dict
    correlation: np.ndarray
    residual_rms: dict
    seconds: float  # wall clock
    iterations: int
    windows: int
    cpu_seconds: float = 0.0  # process CPU time (all threads): the fit's cost on a loaded machine
    converged: bool = True  # IPOPT's convergence test passed (else: max_iter or the time limit)
    skipped: dict = field(default_factory=dict)  # default keys the record cannot fit: why
    status: str = "Solve_Succeeded"  # IPOPT's return status
    lvdt_offset: tuple | None = None  # (m, its standard error) removed from x (`lvdt_zero`)
    at_bound: dict = field(default_factory=dict)  # key: "lower" / "upper" (`_at_bounds`)

    def to_json(self) -> dict:
        se = {k: (v if math.isfinite(v) else None) for k, v in self.stderr.items()}
        return {"parameters": self.values, "start": self.start, "standard_errors": se,
                "not_fitted": self.skipped,
                "correlation": [[(float(c) if math.isfinite(c) else None) for c in row]
                                for row in np.asarray(self.correlation)],
                "residual_rms": self.residual_rms,
                "seconds": self.seconds, "cpu_seconds": self.cpu_seconds,
                "iterations": self.iterations, "windows": self.windows,
                "converged": self.converged, "status": self.status,
                "lvdt_offset": None if self.lvdt_offset is None else
                {"value": self.lvdt_offset[0], "standard_error": self.lvdt_offset[1]},
                "at_bound": self.at_bound}


def interval_function(rig: Rig, keys: list[str], theta0: np.ndarray, dt: float,
                      method: str | None = None) -> ca.Function:
    """Phi(X, Y (2 x (S+1) y, ydot per sample), W (n_w x INTERVAL), eta) -> X at the interval end:
    INTERVAL steps of RK4_STEP samples, each with its mean openings W[:, k]. method "rk4": one
    classical RK4 step each (y, ydot at its start, middle and end sample); "ros2": ROS2_SUBSTEPS
    `ros2_step`s each (one per sample, both with the step's W[:, k]), J the inertive pipes'
    (mdot, p_m) block. Default: ros2 for a rig with an inertive pipe (its tube's node, 0.3-1.7e4
    1/s, is far outside RK4's stability region at h = 2 ms) or a fast laminar pipe (J the (p_s,
    p_r) block, `_stiff_pressures`; RK4 met NaN on the paper's wide pipe), else rk4. The block J: the other
    states' fastest mode (~8e2 1/s) is inside the explicit part's region at 1 ms as it is inside
    RK4's at 2 ms; against the whole J it had the same accuracy (test_calibration_inertance) with
    a third of the operations and a fit 4x faster."""
    h = RK4_STEP * dt
    fast = _stiff_pressures(rig, h)
    method = method or ("ros2" if inertive_pipes(rig) or fast else "rk4")
    eta = ca.SX.sym("eta", len(keys))
    theta = {k: theta0[i] * ca.exp(eta[i]) for i, k in enumerate(keys)}
    xi, u, w, rhs, _ = physical_plant_expressions(rig, theta)
    f = ca.Function("f", [xi, u, w, eta], [rhs])
    S = RK4_STEP * INTERVAL
    X, Y = ca.SX.sym("X", xi.numel()), ca.SX.sym("Y", 2, S + 1)
    W = ca.SX.sym("W", w.numel(), INTERVAL)
    stiff = list(range(4, xi.numel())) or fast or None  # the inertive pipes' (mdot, p_m)
    ros2 = ros2_step(xi, u, w, eta, rhs, h / ROS2_SUBSTEPS, stiff) if method == "ros2" else None
    x = X
    for k in range(INTERVAL):
        a, m, b = Y[:, RK4_STEP * k], Y[:, RK4_STEP * k + RK4_STEP // 2], Y[:, RK4_STEP * (k + 1)]
        wk = W[:, k]
        if ros2 is not None:  # one step per sample, the step's mean openings for each
            for j in range(ROS2_SUBSTEPS):
                c = RK4_STEP * k + j * RK4_STEP // ROS2_SUBSTEPS
                x = ros2(x, Y[:, c], Y[:, c + RK4_STEP // ROS2_SUBSTEPS], wk, eta)
            continue
        k1 = f(x, a, wk, eta)
        k2 = f(x + h / 2 * k1, m, wk, eta)
        k3 = f(x + h / 2 * k2, m, wk, eta)
        k4 = f(x + h * k3, b, wk, eta)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("Phi", [X, Y, W, eta], [x])


RK4_LIMIT = 2.0  # |lambda| h beyond which RK4 is not used (its region ends at 2.79 on the real axis)


def _stiff_pressures(rig: Rig, h: float) -> list[int]:
    """[2, 3] (p_s, p_r: ROS2 takes their block implicitly) for a rig with a laminar pipe whose
    linearised fastest mode, the pressures' equalisation through it (about n p C_r / V_s:
    6.4e3 1/s for the paper's wide pipe), is beyond RK4_LIMIT / h; else []. (A physical line's
    modes are slower: its conductance falls with the flow.)"""
    lam = [p.restriction for p in rig.pipes if p.connection is None]
    if not lam:
        return []
    fastest = max(np.max(np.abs(np.linalg.eigvals(N.linear_matrices(rig, c)[0]))) for c in lam)
    return [2, 3] if fastest * h > RK4_LIMIT else []


ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)  # L-stable: R(z) -> 0 as z -> -infinity


def ros2_step(xi, u, w, eta, rhs, h: float, stiff: list[int] | None = None) -> ca.Function:
    """One step of ROS2 (Verwer, Spee, Blom, Hundsdorfer, SIAM J. Sci. Comput. 20 (1999) 1456),
    the two-stage, second-order, L-stable linearly implicit Rosenbrock(-W) method, for
    dxi/dt = rhs(xi, u, w, eta):

        (I - g h J) k1 = f(x, u_n)
        (I - g h J) k2 = f(x + h k1, u_n+1) - 2 k1,    g = 1 + 1/sqrt(2)
        x+ = x + 3/2 h k1 + 1/2 h k2

    The coefficients checked against PETSc's TSROSW2P (src/ts/impls/rosw/rosw.c, "two stage
    second order L-stable Rosenbrock-W scheme"): alpha_21 = 1, Gamma = [[g, 0], [-2 g, g]],
    b = (1/2, 1/2) in Hairer-Wanner form, which is the above with h k2 = K2 - 2 K1. A W-method,
    second order for any J: so no d rhs/dt term for the input u = (y, ydot) (the second stage
    takes u at the step's end), and J may be the stiff block only: J = d rhs_s/d xi_s at
    (x, u_n) for the states `stiff` (CasADi's jacobian), zero elsewhere (there the step is
    Heun's); None: the whole d rhs/d xi. The linear solves: one explicit LU of I - g h J per
    step (`_lu`), two substitutions. -> Function (x, u_n, u_n+1, w, eta) -> x+ (one w for
    both stages)."""
    n = xi.numel()
    s = list(range(n)) if stiff is None else list(stiff)
    J = ca.SX(n, n)
    J[s, s] = ca.jacobian(rhs[s], xi[s])
    f = ca.Function("f", [xi, u, w, eta], [rhs])
    fJ = ca.Function("fJ", [xi, u, w, eta], [rhs, J])
    x, ua, ub = ca.SX.sym("x", n), ca.SX.sym("ua", u.numel()), ca.SX.sym("ub", u.numel())
    wk, e = ca.SX.sym("w", w.numel()), ca.SX.sym("e", eta.numel())
    f0, Jx = fJ(x, ua, wk, e)
    lu = _lu(ca.SX.eye(n) - ROS2_GAMMA * h * Jx)
    k1 = _lu_solve(lu, f0)
    k2 = _lu_solve(lu, f(x + h * k1, ub, wk, e) - 2 * k1)
    return ca.Function("ros2", [x, ua, ub, wk, e], [x + 1.5 * h * k1 + 0.5 * h * k2])


def _lu(M) -> list:
    """Doolittle LU of the square SX matrix M without pivoting, as one table: the unit lower
    factor's multipliers below the diagonal, U on and above; structural zeros skipped. For the
    fit's M = I - g h J (h = 1 ms, J the columns' block) the pivots stayed >= 1 along a 10 s run
    with switches, one or both lines inertive (with the whole J: >= 0.998); they do not depend
    on the states' scaling."""
    n = M.shape[0]
    A = [[M[i, j] for j in range(n)] for i in range(n)]
    for k in range(n):
        for i in range(k + 1, n):
            if A[i][k].is_zero():
                continue
            A[i][k] = A[i][k] / A[k][k]
            for j in range(k + 1, n):
                if not A[k][j].is_zero():
                    A[i][j] = A[i][j] - A[i][k] * A[k][j]
    return A


def _lu_solve(A: list, b):
    """x with L U x = b (`_lu`'s table): forward, then back substitution."""
    n = len(A)
    y = [b[i] for i in range(n)]
    for i in range(n):
        for j in range(i):
            if not A[i][j].is_zero():
                y[i] = y[i] - A[i][j] * y[j]
    for i in reversed(range(n)):
        for j in range(i + 1, n):
            if not A[i][j].is_zero():
                y[i] = y[i] - A[i][j] * y[j]
        y[i] = y[i] / A[i][i]
    return ca.vertcat(*y)


def _windows(rec: Recording, n_windows: int) -> list[int]:
    """Start samples of the fitted windows: one starting LEAD s before each valve switch (the
    transients carry both lines' flow laws), then evenly spread ones, n_windows in all."""
    S = RK4_STEP * INTERVAL
    per = int(round(WINDOW / rec.dt / S)) * S
    last = len(rec.t) - per - 1
    if last < 0:
        raise PneugenError(f"recording of {rec.t[-1] - rec.t[0]:.2f} s: calibration needs at least "
                           f"{WINDOW:g} s")
    sw = np.flatnonzero(np.diff(rec.valves) != 0) + 1 - int(LEAD / rec.dt)
    sw = sw[(sw >= 0) & (sw <= last)]
    if len(sw) > n_windows:
        sw = sw[np.linspace(0, len(sw) - 1, n_windows).round().astype(int)]
    fill = np.linspace(0, last, max(n_windows - len(sw), 0) + 2)[1:-1]
    picks = sorted({int(v) // S * S for v in np.concatenate([sw, fill])})
    return [a for i, a in enumerate(picks) if i == 0 or a - picks[i - 1] >= per]


RAMP = 1 / math.pi  # samples: the switch's logistic width, the one-sample ramp's variance


def _logcosh(x, fabs, log1p, exp):
    return fabs(x) + log1p(exp(-2 * fabs(x))) - math.log(2.0)


@dataclass(frozen=True)
class StepOpenings:
    """Each RK4 step's mean valve openings as a function of the valve delay d (module doc)."""

    u0: np.ndarray  # (n_switch, n_steps): step start - the switch's ramp centre (samples)
    delta: np.ndarray  # (n_switch, n_w): the openings' change at each recorded switch
    first: np.ndarray  # (n_w,): the openings of the first sample
    dt: float

    @staticmethod
    def of(w_all: np.ndarray, steps: np.ndarray, dt: float) -> "StepOpenings":
        k = np.flatnonzero(np.any(np.diff(w_all, axis=0) != 0, axis=1)) + 1
        return StepOpenings(steps[None, :] - (k[:, None] - 0.5), w_all[k] - w_all[k - 1],
                            w_all[0], dt)

    def _x(self, d):
        x0 = (self.u0 - d / self.dt) / RAMP
        return x0, x0 + RK4_STEP / RAMP

    def numeric(self, d: float) -> tuple[np.ndarray, np.ndarray]:
        """(W (n_w, n_steps), dW/dd) at delay d."""
        x0, x1 = self._x(d)
        lc = lambda x: _logcosh(x, np.abs, np.log1p, np.exp)  # noqa: E731
        mean = 0.5 + RAMP / (2 * RK4_STEP) * (lc(x1) - lc(x0))
        slope = (np.tanh(x0) - np.tanh(x1)) / (2 * RK4_STEP * self.dt)
        return self.first[:, None] + self.delta.T @ mean, self.delta.T @ slope

    def symbolic(self, d):
        """W (n_w, n_steps) as a CasADi expression of the delay d."""
        if not len(self.delta):
            return ca.DM(np.repeat(self.first[:, None], self.u0.shape[1], 1))
        x0, x1 = self._x(d)
        lc = lambda x: _logcosh(x, ca.fabs, ca.log1p, ca.exp)  # noqa: E731
        mean = 0.5 + RAMP / (2 * RK4_STEP) * (lc(x1) - lc(x0))
        return self.first[:, None] + ca.mtimes(self.delta.T, mean)


@dataclass
class _Problem:
    """The multiple-shooting NLP's data: nodes, interval inputs, measurements, scaling."""

    starts: np.ndarray  # node index at each interval's start (its end is start + 1)
    node_samples: np.ndarray  # sample index of every node
    Y: np.ndarray  # (2, (S + 1) n_int)
    openings: StepOpenings  # W (n_w, INTERVAL n_int) of the valve delay
    xm: np.ndarray
    pm: np.ndarray  # absolute, Pa
    off: np.ndarray
    scale: np.ndarray
    sx: float
    sp: float

    @property
    def nx(self) -> int:
        return len(self.scale)

    @property
    def firsts(self) -> np.ndarray:
        """Node index of each window's first node."""
        return np.setdiff1d(np.arange(len(self.node_samples)), self.starts + 1)

    def held(self) -> np.ndarray:
        """Decision-vector indices held at their start: the inertive pipes' (mdot, p_m) at each
        window's first node. The column settles in < 1 ms (its ~1e4 1/s mode, damped by the
        L-stable step), so these values barely move the residual: free, they made the
        reduced Hessian near-singular (IPOPT's steps of ~1e7 Pa in p_m, NaN trial points)."""
        return np.array([self.nx * k + s for k in self.firsts for s in range(4, self.nx)], int)


def _problem(rig: Rig, rec: Recording, n_windows: int) -> _Problem:
    S = RK4_STEP * INTERVAL
    per = int(round(WINDOW / rec.dt / S))
    yd, w_all = rec.ydot(), openings(rig, rec.valves)
    starts, nodes, Y, steps = [], [], [], []
    for s0 in _windows(rec, n_windows):
        base = len(nodes)
        nodes += [s0 + k * S for k in range(per + 1)]
        for k in range(per):
            a = s0 + k * S
            starts.append(base + k)
            Y.append(np.vstack([rec.y[a:a + S + 1], yd[a:a + S + 1]]))
            steps += list(range(a, a + S, RK4_STEP))
    ns = np.array(nodes)
    p_atm = rig.file.rig.atmospheric_pressure
    pm = rec.p_s[ns] + p_atm
    n_in = len(inertive_pipes(rig))  # each adds (mdot, p_m): at rest, at the spring's pressure
    off = np.array([0.0, 0.0, pm.mean(), pm.mean()] + [0.0, pm.mean()] * n_in)
    scale = np.array([1e-3, 1e-2, 1e4, 1e4] + [1e-4, 1e4] * n_in)
    return _Problem(np.array(starts), ns, np.hstack(Y),
                    StepOpenings.of(w_all, np.array(steps, float), rec.dt), rec.x[ns], pm, off,
                    scale, float(np.std(rec.x[ns])) or 1e-6, float(np.std(pm)) or 1.0)


def _initial_nodes(pr: _Problem, rec: Recording) -> np.ndarray:
    v = np.gradient(rec.x, rec.dt)[pr.node_samples]
    n = len(pr.xm)
    rows = [pr.xm, v, pr.pm, np.full(n, pr.pm.mean())] + [np.zeros(n), pr.pm] * ((pr.nx - 4) // 2)
    return (np.vstack(rows) - pr.off[:, None]) / pr.scale[:, None]


def _settled_nodes(Phi: ca.Function, pr: _Problem, z: np.ndarray, d: float) -> np.ndarray:
    """Scaled initial nodes (nx, nn) with an inertive pipe's (mdot, p_m) on the slow manifold:
    at each interval's end node they are Phi's from the node before it (eta = 0, the measured
    x, p_s and the guessed v, p_r); a window's first node keeps (0, p_s)."""
    z = z.copy()
    if pr.nx == 4:
        return z
    W = pr.openings.numeric(d)[0]
    S = RK4_STEP * INTERVAL
    eta = np.zeros(Phi.size1_in(3))
    for i, k in enumerate(pr.starts):
        X = pr.off + pr.scale * z[:, k]
        end = np.array(Phi(X, pr.Y[:, i * (S + 1):(i + 1) * (S + 1)],
                           W[:, i * INTERVAL:(i + 1) * INTERVAL], eta)).ravel()
        z[4:, k + 1] = ((end - pr.off) / pr.scale)[4:]
    return z


def _nlp(Phi: ca.Function, pr: _Problem, n_eta: int, delay: tuple[float, bool]):
    """(nlp dict, GN hess_lag Function, n_nodes) of the multiple-shooting problem; the decision
    vector is (nodes, eta, [eta_d if the delay is fitted]); delay = (d_0, fitted)."""
    nn, ni, nx = len(pr.node_samples), len(pr.starts), pr.nx
    n_par = n_eta + int(delay[1])
    Z = ca.MX.sym("Z", nx * nn + n_par)
    Xs = ca.reshape(Z[:nx * nn], nx, nn)
    eta = Z[nx * nn:nx * nn + n_eta]
    d = delay[0] + DELAY_SCALE * Z[-1] if delay[1] else delay[0]
    W = pr.openings.symbolic(d) if delay[1] else ca.DM(pr.openings.numeric(d)[0])
    X = pr.off + pr.scale * Xs  # broadcast over columns
    F = Phi.map(ni, "thread", 2)
    ends = F(X[:, pr.starts.tolist()], pr.Y, W, ca.repmat(eta, 1, ni))
    g = ca.vec((ends - X[:, (pr.starts + 1).tolist()]) / pr.scale)
    rx = (X[0, :].T - pr.xm) / pr.sx
    rp = (X[2, :].T - pr.pm) / pr.sp
    f = ca.sumsqr(rx) + ca.sumsqr(rp) + PRIOR * ca.sumsqr(Z[nx * nn:])
    diag = np.full(nx * nn + n_par, 2 * PRIOR)
    diag[:nx * nn] = 0.0
    diag[0:nx * nn:nx] = 2 * (pr.scale[0] / pr.sx) ** 2
    diag[2:nx * nn:nx] = 2 * (pr.scale[2] / pr.sp) ** 2
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    H = ca.diag(ca.DM(diag)) * lam_f
    hess = ca.Function("nlp_hess_l", [Z, ca.MX.sym("p", 0), lam_f, lam_g], [ca.triu(H)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"x": Z, "f": f, "g": g}, hess, nn


def _bounds(nx_nodes: int, eta: tuple[np.ndarray, np.ndarray], delay: tuple[float, bool]
            ) -> np.ndarray:
    """Upper and lower bounds (2, n) of the decision vector: eta within `_eta_bounds`, d in
    [0, 0.1]."""
    lo = np.concatenate([np.full(nx_nodes, -np.inf), eta[0]])
    hi = np.concatenate([np.full(nx_nodes, np.inf), eta[1]])
    if delay[1]:
        lo = np.append(lo, -delay[0] / DELAY_SCALE)
        hi = np.append(hi, (DELAY_MAX - delay[0]) / DELAY_SCALE)
    return np.vstack([lo, hi])


AT_BOUND = 1e-3  # of eta (a relative 0.1 % of the value; 10 us of the delay): at a bound


def _at_bounds(keys: list[str], par: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> dict:
    """{key: "lower" or "upper"} for the fitted parameters that end at a bound of their IPOPT
    variable (a factor exp(ETA_MAX) from the start, the key's documented range, the delay's
    [0, 0.1] s): the record asks for a value at or beyond it, so the value is the bound's, not
    the record's, and its standard error (the curvature there) does not say how well it is
    known. E.g. the benchmark's friction (truth 0: at its floor, 5 N e^-3 = 0.249 N) and n
    (truth 1, the lower end of its range), and the laminar
    model's damping on the physical rig's 8 s record (50 e^-3 = 2.49 N s/m)."""
    out = {}
    for k, v, a, b in zip(keys, par, lo, hi):
        if v - a <= AT_BOUND:
            out[k] = "lower"
        elif b - v <= AT_BOUND:
            out[k] = "upper"
    return out


def check_time_limit(time_limit: float) -> None:
    """A time limit within TIME_LIMIT_RANGE, else one line (before any work)."""
    lo, hi = TIME_LIMIT_RANGE
    if isinstance(time_limit, bool) or not (isinstance(time_limit, (int, float))
                                            and lo <= time_limit <= hi):
        raise PneugenError(f"time limit {time_limit!r}: must be {lo:g} to {hi:g} s")


def calibrate(rig: Rig, rec: Recording, keys: list[str] | None = None, n_windows: int = 6,
              max_iter: int = 40, keep_mass: bool = False,
              time_limit: float = TIME_LIMIT) -> FitResult:
    """Fit `keys` (default `default_keys`) of `rig` to the recording (module doc), at the
    sprung mass identified from its start (`identified_mass`; keep_mass: the model file's), on
    its x with the LVDT's offset read there removed (`replay.lvdt_zero`); IPOPT stops after
    max_iter iterations or time_limit s, at its last iterate."""
    check_time_limit(time_limit)
    t0, c0 = time.perf_counter(), time.process_time()
    given = keys is not None
    keys = list(keys or default_keys(rig))
    check_keys(rig, keys)
    skipped = unexcited(rig, keys, rec.valves)
    if skipped and given:
        k = next(iter(skipped))
        raise PneugenError(f"--fit: {k}: {skipped[k]}: nothing in it depends on the key")
    keys = [k for k in keys if k not in skipped]
    _check_static(rig, rec)
    rig, mass = (rig, None) if keep_mass else identified_mass(rig, rec)
    rec, zero = lvdt_zero(rig, rec)
    if not keys:
        raise PneugenError("the recording opens no pipe and no key is left to fit (record "
                           "switches of every pipe: README, \"Recording the rig\")")
    start = {k: current_value(rig, k) for k in keys}
    pkeys = [k for k in keys if k != DELAY_KEY]  # log-scaled plant parameters
    delay = (rig.file.valves.delay, DELAY_KEY in keys)
    theta0 = np.array([start[k] or DEFAULT_FLOOR.get(k, 1.0) for k in pkeys])
    Phi = interval_function(rig, pkeys, theta0, rec.dt)
    pr = _problem(rig, rec, n_windows)
    nlp, hess, nn = _nlp(Phi, pr, len(pkeys), delay)
    opts = {"hess_lag": hess, "print_time": False,
            "ipopt": {"print_level": 0, "max_iter": max_iter, "tol": 1e-6,
                      "max_wall_time": float(time_limit),
                      "hessian_constant": "yes", "sb": "yes"}}
    S = ca.nlpsol("calibrate", "ipopt", nlp, opts)
    nz = pr.nx * nn
    z0 = _settled_nodes(Phi, pr, _initial_nodes(pr, rec), delay[0]).ravel(order="F")
    z0 = np.concatenate([z0, np.zeros(len(pkeys) + int(delay[1]))])
    lb, ub = _bounds(nz, _eta_bounds(pkeys, theta0), delay)
    lb[pr.held()] = ub[pr.held()] = z0[pr.held()]
    z = np.array(S(x0=z0, lbg=0, ubg=0, lbx=lb, ubx=ub)["x"]).ravel()
    if not np.all(np.isfinite(z)) or S.stats()["return_status"] == "Invalid_Number_Detected":
        raise PneugenError(f"the fit met a non-finite value of the model along the recording "
                           f"(IPOPT: {S.stats()['return_status']}): fewer keys, or start values "
                           f"nearer the rig in the model file")
    par = z[nz:]
    d = delay[0] + DELAY_SCALE * par[-1] if delay[1] else delay[0]
    fitted = dict(zip(pkeys, theta0 * np.exp(par[:len(pkeys)])), **({DELAY_KEY: d} if delay[1] else {}))
    X = pr.off[:, None] + pr.scale[:, None] * z[:nz].reshape(pr.nx, nn, order="F")
    at = _at_bounds(pkeys + [DELAY_KEY] * int(delay[1]), par, lb[nz:], ub[nz:])
    sd, corr = _standard_errors(Phi, pr, X, par, delay, d)
    unit = np.append(np.abs(theta0) * np.exp(par[:len(pkeys)]), [DELAY_SCALE] * int(delay[1]))
    se = dict(zip(pkeys + [DELAY_KEY] * int(delay[1]), unit * sd))
    res = {"x": float(np.sqrt(np.mean((X[0] - pr.xm) ** 2))),
           "p_s": float(np.sqrt(np.mean((X[2] - pr.pm) ** 2)))}
    order = pkeys + [DELAY_KEY] * int(delay[1])
    perm = [order.index(k) for k in keys]
    m = {} if mass is None else {MASS_KEY: mass}  # (M, its standard error, the file's M)
    return FitResult(keys, {**{k: float(fitted[k]) for k in keys}, **{k: v[0] for k, v in m.items()}},
                     {**start, **{k: v[2] for k, v in m.items()}},
                     {**{k: float(se[k]) for k in keys}, **{k: v[1] for k, v in m.items()}},
                     corr[np.ix_(perm, perm)], res,
                     time.perf_counter() - t0, int(S.stats()["iter_count"]),
                     len(pr.node_samples) - len(pr.starts), time.process_time() - c0,
                     bool(S.stats()["success"]), skipped, str(S.stats()["return_status"]), zero,
                     at)


STATIC_TOLERANCE = 0.5  # relative: the recording's mean p_s against the model's static pressure


class CalibrationWarning(UserWarning):
    """A calibration that goes on with a fallback (the CLI prints it on stderr)."""


def identified_mass(rig: Rig, rec: Recording) -> tuple[Rig, tuple[float, float, float] | None]:
    """(the rig carrying the recording's sprung mass, (M, its standard error, the model's M)):
    Sec. 3's static identification (`identify.static_reading`), as the board makes it at
    power-on: the mean spring pressure over the record's first `[firmware] startup_time` (a
    recording starts at rest: README, "Recording the rig") at the static height z0 (x is
    measured from it; the mean over a whole record is off by the mean sag the excitation and
    the switches leave, ~1 % on 4 s). The load is the rig's state of the day, not a parameter
    to fit: a reference rig 5 % heavier than its model file replayed at 177 % after a fit at
    the file's mass (docs/model.md). The standard error counts the noise and the motion in
    that window (`motion_and_noise`). A start that moves by more than REST_TOLERANCE of the
    pressure, or an implausible reading, keeps the model file's mass (None) with a
    CalibrationWarning: the record is still one to fit, at the file's load."""
    n = start_samples(rig, rec)
    p = float(np.mean(rec.p_s[:n]))
    motion, noise = motion_and_noise(rec.p_s[:n])
    kept = f"the model file's sprung_mass ({float(rig.M):g} kg) is kept"
    if motion > REST_TOLERANCE * abs(p):
        warnings.warn(
            f"the recording does not start at rest: over its first {n * rec.dt:.3g} s (the "
            f"sprung mass is identified there, Sec. 3) p_s moves by {motion:.3g} Pa rms beyond "
            f"its noise, {100 * motion / max(abs(p), 1.0):.2g} % of its mean (more than "
            f"{100 * REST_TOLERANCE:g} %): {kept}", CalibrationWarning, stacklevel=2)
        return rig, None
    ident = identify(rig, p, rig.z0)
    if not bool(ident.valid):
        warnings.warn(f"the recording's static reading ({p:.4g} Pa gauge at z0) gives no "
                      f"plausible mass (Sec. 3): {kept}", CalibrationWarning, stacklevel=2)
        return rig, None
    M = float(ident.M)
    se = M * math.hypot(noise / math.sqrt(n), motion) / max(abs(p), 1.0)
    return rig.with_mass(M), (M, se, float(rig.M))


def _check_static(rig: Rig, rec: Recording) -> None:
    """The recording is of this rig at this load: its mean spring pressure is the model's
    static gauge pressure (M g / A_s(z0)) within STATIC_TOLERANCE (the fit starts from the
    model's rig; at another load its plant has no state near the record and meets NaN)."""
    p_g, p_m = rig.static_gauge_pressure, float(np.mean(rec.p_s))
    if abs(p_m - p_g) > STATIC_TOLERANCE * p_g:
        raise PneugenError(f"the recording's mean p_s is {p_m:.4g} Pa gauge, the model's static "
                           f"pressure {p_g:.4g} Pa (sprung_mass g / effective_area): not within "
                           f"{100 * STATIC_TOLERANCE:g} %, a recording of another rig or load")


def _standard_errors(Phi: ca.Function, pr: _Problem, X: np.ndarray, par: np.ndarray,
                     delay: tuple[float, bool], d: float):
    """Standard deviations and correlations of the decision parameters (eta, [eta_d]) from the
    condensed Gauss-Newton matrix: dX_k/d(X_window, par) by the recursion
    M_k+1 = A_k M_k + [0 B_k] along each window."""
    nx, ni, npar = pr.nx, len(pr.starts), len(par)
    A, B = _interval_jacobians(Phi, pr, X, par, delay, d)
    nwin = len(pr.node_samples) - ni
    starts = {int(k): i for i, k in enumerate(pr.starts)}
    Jr = np.zeros((2 * len(pr.node_samples), nx * nwin + npar))
    win, M = -1, None
    for k in range(len(pr.node_samples)):
        if k - 1 not in starts:  # the first node of a window
            win += 1
            M = np.hstack([np.eye(nx), np.zeros((nx, npar))])
        for j, (row, s) in enumerate(((0, pr.sx), (2, pr.sp))):
            Jr[2 * k + j, nx * win:nx * win + nx] = M[row, :nx] / s
            Jr[2 * k + j, nx * nwin:] = M[row, nx:] / s
        if k in starts:
            i = starts[k]
            M = A[i] @ M + np.hstack([np.zeros((nx, nx)), B[i]])
    Jr[:, [nx * w + s for w in range(nwin) for s in range(4, nx)]] = 0.0  # held (_Problem.held)
    res = np.concatenate([(X[0] - pr.xm) / pr.sx, (X[2] - pr.pm) / pr.sp])
    s2 = float(res @ res) / max(len(res) - Jr.shape[1], 1)
    try:
        cov = s2 * np.linalg.pinv(Jr.T @ Jr)[nx * nwin:, nx * nwin:]
    except np.linalg.LinAlgError:  # a Jacobian with non-finite entries: nothing is identified
        cov = np.full((npar, npar), np.inf)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # a parameter no residual depends on has no standard error (pinv's 0 would claim an
    # exact value): infinite, reported as not identified
    col = np.linalg.norm(Jr[:, nx * nwin:], axis=0)
    sd = np.where(col > 1e-12 * max(float(col.max()), 1e-300), sd, np.inf)
    inv = np.where(sd > 0, 1.0 / np.where(sd > 0, sd, 1.0), 0.0)
    return sd, cov * np.outer(inv, inv)


def _interval_jacobians(Phi: ca.Function, pr: _Problem, X: np.ndarray, par: np.ndarray,
                        delay: tuple[float, bool], d: float):
    """A_i = dPhi/dX (ni, nx, nx), B_i = dPhi/d(eta, [eta_d]) (ni, nx, npar) at the solution;
    the delay's column through the openings: dPhi/dW dW/dd DELAY_SCALE."""
    nx, ni = pr.nx, len(pr.starts)
    ne = len(par) - int(delay[1])
    Xs, E = ca.MX.sym("X", nx), ca.MX.sym("e", ne)
    Ys, Ws = ca.MX.sym("Y", *Phi.size_in(1)), ca.MX.sym("W", *Phi.size_in(2))
    out = Phi(Xs, Ys, Ws, E)
    J = ca.Function("J", [Xs, Ys, Ws, E], [ca.jacobian(out, Xs), ca.jacobian(out, E),
                                           ca.jacobian(out, Ws)])
    W, dW = pr.openings.numeric(d)
    A, B, JW = J.map(ni, "thread", 2)(X[:, pr.starts], pr.Y, W, np.repeat(par[:ne, None], ni, 1))
    A = np.array(A).reshape(nx, ni, nx).transpose(1, 0, 2)
    B = np.array(B).reshape(nx, ni, ne).transpose(1, 0, 2)
    if delay[1]:
        nw = Phi.size_in(2)[0] * INTERVAL
        JW = np.array(JW).reshape(nx, ni, nw).transpose(1, 0, 2)
        dWi = dW.reshape(dW.shape[0], ni, INTERVAL).transpose(1, 2, 0).reshape(ni, nw)
        B = np.concatenate([B, DELAY_SCALE * np.einsum("inw,iw->in", JW, dWi)[:, :, None]], 2)
    return A, B


# ------------------------------------------------------------------------ the fitted model file
def _set_key(lines: list[str], lo: int, hi: int, key: str, value: float) -> list[str]:
    """Set `key = value` in lines[lo:hi] (one table), replacing the key's line or adding it
    after the table's first line."""
    how = ("identified from the recording's start (pneugen calibrate, Sec. 3)"
           if key == MASS_KEY else "fitted (pneugen calibrate)")
    line = f"{key} = {value:.6g}  # {how}"
    for i in range(lo, hi):
        if lines[i].split("=", 1)[0].strip() == key:
            return lines[:i] + [line] + lines[i + 1:]
    return lines[:lo + 1] + [line] + lines[lo + 1:]


def _table_span(lines: list[str], header: str, pipe: str | None = None) -> tuple[int, int]:
    heads = [i for i, ln in enumerate(lines) if ln.strip().startswith("[")] + [len(lines)]
    for a, b in zip(heads[:-1], heads[1:]):
        if lines[a].strip() != header:
            continue
        if pipe is None or any(ln.split("#")[0].replace(" ", "") == f'name="{pipe}"'
                               for ln in lines[a:b]):
            return a, b
    raise PneugenError(f"model file has no {header} table" + (f" for pipe {pipe!r}" if pipe else ""))


def fitted_model_text(text: str, values: dict) -> str:
    """The model file's text with the fitted values written in (comments kept)."""
    lines = text.split("\n")
    if DELAY_KEY in values and not any(ln.strip() == "[valves]" for ln in lines):
        lines += ["", "[valves]"]
    for key, v in values.items():
        if key == DELAY_KEY:
            lines = _set_key(lines, *_table_span(lines, "[valves]"), "delay", v)
            continue
        if key in ("damping", "friction") or key in SPRING_KEYS:
            span = _table_span(lines, "[air_spring]")
            key = key.split(".", 1)[-1]
        elif key in ("polytropic_exponent", MASS_KEY):
            span = _table_span(lines, "[rig]")
        else:
            name, key = key.split(".", 1)
            span = _table_span(lines, "[[pipe]]", name)
        lines = _set_key(lines, *span, key, v)
    return "\n".join(lines)
