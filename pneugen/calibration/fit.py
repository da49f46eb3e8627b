"""Calibration of the connection, damping and friction parameters from a rig recording, and replay.

Multiple shooting over the symbolic plant (`model.plant.physical_plant_expressions` with the
fitted parameters as CasADi symbols), solved by IPOPT with a Gauss-Newton Hessian (Bock's
generalised Gauss-Newton: the objective's exact, constant Hessian, no constraint curvature):

    min_{X, eta}  sum_k ((x_k - x_k^meas)/s_x)^2 + ((p_s,k - p_s,k^meas)/s_p)^2 + PRIOR |eta|^2
    s.t.          X_{k+1} = Phi(X_k, y, w, theta(eta))   inside each window

Phi: RK4 over one shooting interval (10 ms = 5 steps of 2 ms on the 1 kHz samples of y, ydot),
theta_i = theta0_i exp(eta_i) (positive, scaled, |eta_i| <= ETA_MAX; the weak prior keeps a
parameter the record does not excite at its start). The recording is fitted on windows (WINDOW s each, one at each valve switch,
spread over the record, their initial states free), which keeps the fit to a minute. Standard
errors: s^2 (J^T J)^-1 of the condensed residual Jacobian J = d r / d(window states, eta), s^2 =
RSS / (m - n); correlations from the same matrix.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import PneugenError
from ..model.plant import physical_plant_expressions
from ..model.rigfile import Rig
from .recording import Recording, openings

RK4_STEP = 2  # samples of the 1 kHz record per RK4 step
INTERVAL = 5  # RK4 steps per shooting interval
WINDOW = 0.5  # s per fitted window
LEAD = 0.1  # s of a window before the valve switch it holds
PRIOR = 1e-4  # weight of eta^2: keeps a parameter the data cannot see at its start value
ETA_MAX = 3.0  # |ln(theta/theta0)| <= 3: a fitted value within a factor 20 of its start
DEFAULT_FLOOR = {"damping": 50.0, "friction": 5.0}  # start of a key that is 0 in the file


def fit_keys(rig: Rig) -> list[str]:
    """Every key `--fit` accepts for this rig."""
    keys = ["damping", "friction", "polytropic_exponent"]
    for p in rig.pipes:
        law = "laminar" if p.connection is None else p.connection.law
        mine = (["restriction"] if law == "laminar" else
                (["valve_C"] if "valve" in law else []) +
                (["length", "diameter", "K_in", "K_out"] if "pipe" in law else []))
        keys += [f"{p.name}.{k}" for k in mine]
    return keys


def default_keys(rig: Rig) -> list[str]:
    """The physical connection model: each valve's sonic conductance (a laminar pipe: its C_r),
    and the bellows damping. The lines' lengths are kept: with the valves they are ~0.99
    correlated on a switching record (fit them with --fit when a blow-down test separates them)."""
    keys = [f"{p.name}.restriction" if p.connection is None else
            f"{p.name}.valve_C" if "valve" in p.connection.law else f"{p.name}.length"
            for p in rig.pipes]
    return keys + ["damping"]


def current_value(rig: Rig, key: str) -> float:
    a = rig.file.air_spring
    if key in ("damping", "friction"):
        return getattr(a, key)
    if key == "polytropic_exponent":
        return rig.file.rig.polytropic_exponent
    name, k = key.split(".", 1)
    p = rig.pipe(name)
    return p.restriction if k == "restriction" else getattr(p.connection, k)


def check_keys(rig: Rig, keys: list[str]) -> None:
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

    def to_json(self) -> dict:
        return {"parameters": self.values, "start": self.start, "standard_errors": self.stderr,
                "correlation": self.correlation.tolist(), "residual_rms": self.residual_rms,
                "seconds": self.seconds, "cpu_seconds": self.cpu_seconds,
                "iterations": self.iterations, "windows": self.windows}


def interval_function(rig: Rig, keys: list[str], theta0: np.ndarray, dt: float) -> ca.Function:
    """Phi(X, Y (2 x (S+1) y, ydot per sample), W (n_w x INTERVAL), eta) -> X at the interval end."""
    eta = ca.SX.sym("eta", len(keys))
    theta = {k: theta0[i] * ca.exp(eta[i]) for i, k in enumerate(keys)}
    xi, u, w, rhs, _ = physical_plant_expressions(rig, theta)
    f = ca.Function("f", [xi, u, w, eta], [rhs])
    S = RK4_STEP * INTERVAL
    X, Y = ca.SX.sym("X", 4), ca.SX.sym("Y", 2, S + 1)
    W = ca.SX.sym("W", w.numel(), INTERVAL)
    h = RK4_STEP * dt
    x = X
    for k in range(INTERVAL):
        a, m, b = Y[:, RK4_STEP * k], Y[:, RK4_STEP * k + RK4_STEP // 2], Y[:, RK4_STEP * (k + 1)]
        wk = W[:, k]
        k1 = f(x, a, wk, eta)
        k2 = f(x + h / 2 * k1, m, wk, eta)
        k3 = f(x + h / 2 * k2, m, wk, eta)
        k4 = f(x + h * k3, b, wk, eta)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("Phi", [X, Y, W, eta], [x])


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


@dataclass
class _Problem:
    """The multiple-shooting NLP's data: nodes, interval inputs, measurements, scaling."""

    starts: np.ndarray  # node index at each interval's start (its end is start + 1)
    node_samples: np.ndarray  # sample index of every node
    Y: np.ndarray  # (2, (S + 1) n_int)
    W: np.ndarray  # (n_w, INTERVAL n_int)
    xm: np.ndarray
    pm: np.ndarray  # absolute, Pa
    off: np.ndarray
    scale: np.ndarray
    sx: float
    sp: float


def _problem(rig: Rig, rec: Recording, n_windows: int) -> _Problem:
    S = RK4_STEP * INTERVAL
    per = int(round(WINDOW / rec.dt / S))
    yd, w_all = rec.ydot(), openings(rig, rec.valves)
    starts, nodes, Y, W = [], [], [], []
    for s0 in _windows(rec, n_windows):
        base = len(nodes)
        nodes += [s0 + k * S for k in range(per + 1)]
        for k in range(per):
            a = s0 + k * S
            starts.append(base + k)
            Y.append(np.vstack([rec.y[a:a + S + 1], yd[a:a + S + 1]]))
            W.append(w_all[a:a + S:RK4_STEP].T)
    ns = np.array(nodes)
    p_atm = rig.file.rig.atmospheric_pressure
    pm = rec.p_s[ns] + p_atm
    return _Problem(np.array(starts), ns, np.hstack(Y), np.hstack(W), rec.x[ns], pm,
                    np.array([0.0, 0.0, pm.mean(), pm.mean()]), np.array([1e-3, 1e-2, 1e4, 1e4]),
                    float(np.std(rec.x[ns])) or 1e-6, float(np.std(pm)) or 1.0)


def _initial_nodes(pr: _Problem, rec: Recording) -> np.ndarray:
    v = np.gradient(rec.x, rec.dt)[pr.node_samples]
    X = np.vstack([pr.xm, v, pr.pm, np.full(len(pr.xm), pr.pm.mean())])
    return (X - pr.off[:, None]) / pr.scale[:, None]


def _nlp(Phi: ca.Function, pr: _Problem, n_eta: int):
    """(nlp dict, GN hess_lag Function, n_nodes) of the multiple-shooting problem."""
    nn, ni = len(pr.node_samples), len(pr.starts)
    Z = ca.MX.sym("Z", 4 * nn + n_eta)
    Xs = ca.reshape(Z[:4 * nn], 4, nn)
    eta = Z[4 * nn:]
    X = pr.off + pr.scale * Xs  # broadcast over columns
    F = Phi.map(ni, "thread", 2)
    ends = F(X[:, pr.starts.tolist()], pr.Y, pr.W, ca.repmat(eta, 1, ni))
    g = ca.vec((ends - X[:, (pr.starts + 1).tolist()]) / pr.scale)
    rx = (X[0, :].T - pr.xm) / pr.sx
    rp = (X[2, :].T - pr.pm) / pr.sp
    f = ca.sumsqr(rx) + ca.sumsqr(rp) + PRIOR * ca.sumsqr(eta)
    diag = np.full(4 * nn + n_eta, 2 * PRIOR)
    diag[:4 * nn] = 0.0
    diag[0:4 * nn:4] = 2 * (pr.scale[0] / pr.sx) ** 2
    diag[2:4 * nn:4] = 2 * (pr.scale[2] / pr.sp) ** 2
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    H = ca.diag(ca.DM(diag)) * lam_f
    hess = ca.Function("nlp_hess_l", [Z, ca.MX.sym("p", 0), lam_f, lam_g], [ca.triu(H)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"x": Z, "f": f, "g": g}, hess, nn


def calibrate(rig: Rig, rec: Recording, keys: list[str] | None = None, n_windows: int = 6,
              max_iter: int = 40) -> FitResult:
    """Fit `keys` (default `default_keys`) of `rig` to the recording (module doc)."""
    t0, c0 = time.perf_counter(), time.process_time()
    keys = list(keys or default_keys(rig))
    check_keys(rig, keys)
    start = {k: current_value(rig, k) for k in keys}
    theta0 = np.array([start[k] or DEFAULT_FLOOR.get(k, 1.0) for k in keys])
    Phi = interval_function(rig, keys, theta0, rec.dt)
    pr = _problem(rig, rec, n_windows)
    nlp, hess, nn = _nlp(Phi, pr, len(keys))
    opts = {"hess_lag": hess, "print_time": False,
            "ipopt": {"print_level": 0, "max_iter": max_iter, "tol": 1e-6,
                      "hessian_constant": "yes", "sb": "yes"}}
    S = ca.nlpsol("calibrate", "ipopt", nlp, opts)
    z0 = np.concatenate([_initial_nodes(pr, rec).ravel(order="F"), np.zeros(len(keys))])
    lbx = np.concatenate([np.full(4 * nn, -np.inf), np.full(len(keys), -ETA_MAX)])
    sol = S(x0=z0, lbg=0, ubg=0, lbx=lbx, ubx=-lbx)
    z = np.array(sol["x"]).ravel()
    eta = z[4 * nn:]
    theta = theta0 * np.exp(eta)
    X = pr.off[:, None] + pr.scale[:, None] * z[:4 * nn].reshape(4, nn, order="F")
    se, corr = _standard_errors(Phi, pr, X, eta, theta)
    res = {"x": float(np.sqrt(np.mean((X[0] - pr.xm) ** 2))),
           "p_s": float(np.sqrt(np.mean((X[2] - pr.pm) ** 2)))}
    return FitResult(keys, {k: float(v) for k, v in zip(keys, theta)}, start,
                     {k: float(v) for k, v in zip(keys, se)}, corr, res,
                     time.perf_counter() - t0, int(S.stats()["iter_count"]),
                     len(pr.node_samples) - len(pr.starts), time.process_time() - c0)


def _standard_errors(Phi: ca.Function, pr: _Problem, X: np.ndarray, eta: np.ndarray,
                     theta: np.ndarray):
    """Standard errors and correlations of theta from the condensed Gauss-Newton matrix:
    dX_k/d(X_window, eta) by the recursion M_k+1 = A_k M_k + [0 B_k] along each window."""
    ne, ni = len(eta), len(pr.starts)
    A, B = _interval_jacobians(Phi, pr, X, eta)
    nwin = len(pr.node_samples) - ni
    starts = {int(k): i for i, k in enumerate(pr.starts)}
    Jr = np.zeros((2 * len(pr.node_samples), 4 * nwin + ne))
    win, M = -1, None
    for k in range(len(pr.node_samples)):
        if k - 1 not in starts:  # the first node of a window
            win += 1
            M = np.hstack([np.eye(4), np.zeros((4, ne))])
        for j, (row, s) in enumerate(((0, pr.sx), (2, pr.sp))):
            Jr[2 * k + j, 4 * win:4 * win + 4] = M[row, :4] / s
            Jr[2 * k + j, 4 * nwin:] = M[row, 4:] / s
        if k in starts:
            i = starts[k]
            M = A[i] @ M + np.hstack([np.zeros((4, 4)), B[i]])
    res = np.concatenate([(X[0] - pr.xm) / pr.sx, (X[2] - pr.pm) / pr.sp])
    s2 = float(res @ res) / max(len(res) - Jr.shape[1], 1)
    cov = s2 * np.linalg.pinv(Jr.T @ Jr)[4 * nwin:, 4 * nwin:]
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    inv = np.where(sd > 0, 1.0 / np.where(sd > 0, sd, 1.0), 0.0)
    corr = cov * np.outer(inv, inv)
    return theta * sd, corr


def _interval_jacobians(Phi: ca.Function, pr: _Problem, X: np.ndarray, eta: np.ndarray):
    """A_i = dPhi/dX (ni, 4, 4), B_i = dPhi/deta (ni, 4, ne) at the solution."""
    ne, ni = len(eta), len(pr.starts)
    Xs, E = ca.MX.sym("X", 4), ca.MX.sym("e", ne)
    Ys, Ws = ca.MX.sym("Y", *Phi.size_in(1)), ca.MX.sym("W", *Phi.size_in(2))
    out = Phi(Xs, Ys, Ws, E)
    J = ca.Function("J", [Xs, Ys, Ws, E], [ca.jacobian(out, Xs), ca.jacobian(out, E)])
    A, B = J.map(ni, "thread", 2)(X[:, pr.starts], pr.Y, pr.W, np.repeat(eta[:, None], ni, 1))
    A = np.array(A).reshape(4, ni, 4).transpose(1, 0, 2)
    B = np.array(B).reshape(4, ni, ne).transpose(1, 0, 2)
    return A, B


# ------------------------------------------------------------------------ the fitted model file
def _set_key(lines: list[str], lo: int, hi: int, key: str, value: float) -> list[str]:
    """Set `key = value` in lines[lo:hi] (one table), replacing the key's line or adding it
    after the table's first line."""
    for i in range(lo, hi):
        if lines[i].split("=", 1)[0].strip() == key:
            return lines[:i] + [f"{key} = {value:.6g}  # fitted (pneugen calibrate)"] + lines[i + 1:]
    return lines[:lo + 1] + [f"{key} = {value:.6g}  # fitted (pneugen calibrate)"] + lines[lo + 1:]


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
    for key, v in values.items():
        if key in ("damping", "friction"):
            span = _table_span(lines, "[air_spring]")
        elif key == "polytropic_exponent":
            span = _table_span(lines, "[rig]")
        else:
            name, key = key.split(".", 1)
            span = _table_span(lines, "[[pipe]]", name)
        lines = _set_key(lines, *span, key, v)
    return "\n".join(lines)
