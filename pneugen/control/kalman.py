"""The Kalman measurement update both rig observers share (the transient law's, `transient`,
and the base-motion observer, `observer`): the LVDT (x) and the spring gauge pressure (p_s),
as deviations from the start-up reading, on a state whose rows 0 and 2 are x and p_s.

Units: the observers' state is scaled (x mm, v cm/s, p_s and p_r kPa; SCALE).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg as sla

# state scaling: x (m), v (m/s), p_s (Pa), p_r (Pa) -> mm, cm/s, kPa, kPa; w, y (m) -> mm
SCALE = np.array([1e-3, 1e-2, 1e3, 1e3])
W_SCALE = 1e-3
YD_SCALE = 1e-2  # ydot (m/s) -> cm/s
# initial covariance of both observers' filters (diagonal, scaled units^2): xi, then w or (y, ydot)
P0 = np.array([1.0, 1.0, 100.0, 100.0, 10.0, 10.0])


def measurement_variances(sens) -> tuple[float, float]:
    """(x, p_s) measurement noise variances in the scaled units (mm^2, kPa^2): the LVDT's stated
    accuracy (or its quantisation), the pressure ADC's quantisation (its static accuracy is an
    offset, removed by the start-up reference); 1 Pa^2 keeps an ideal ADC (bits = 0) from a
    singular innovation covariance."""
    lsb_x = 2 * sens.lvdt_range / 2**sens.lvdt_bits if sens.lvdt_bits > 0 else 0.0
    lsb_p = sens.pressure_range / 2**sens.pressure_bits if sens.pressure_bits > 0 else 0.0
    var_x = max(sens.lvdt_accuracy**2, lsb_x**2 / 12) / SCALE[0] ** 2
    var_p = max(lsb_p**2 / 12, 1.0) / SCALE[2] ** 2
    return var_x, var_p


def innovation(z, x_meas, p_meas, ref, x_limit: float, p_limit: float):
    """(nu0, nu1, plausible) (SX): the innovation of (x, p_s) (scaled) against the state z (rows 0
    and 2); an implausible sample (NaN, beyond the sensor's range) gives nu = -z (unused)."""
    dx, dp = x_meas - ref[0], p_meas - ref[1]
    plaus = ca.logic_and(ca.fabs(dx) < x_limit, ca.fabs(dp) < p_limit)
    nu0 = ca.if_else(plaus, dx / SCALE[0], 0.0) - z[0]
    nu1 = ca.if_else(plaus, dp / SCALE[2], 0.0) - z[2]
    return nu0, nu1, plaus


def measurement_update(z, P, x_meas, p_meas, ref, Rm, x_limit: float, p_limit: float):
    """(z_u, P_u, nis, plausible) (SX): the update with H = rows (x, p_s), K = P H^T S^-1,
    P_u = P - K H P (built symmetric), nis = nu^T S^-1 nu. An implausible sample (NaN, beyond
    the sensor's range) is skipped: z_u = z, P_u = P (a zero gain: exact for a finite P)."""
    n = z.numel()
    nu0, nu1, plaus = innovation(z, x_meas, p_meas, ref, x_limit, p_limit)
    S00, S01, S11 = P[0, 0] + Rm[0], P[0, 2], P[2, 2] + Rm[1]
    idet = 1.0 / (S00 * S11 - S01 * S01)
    i00, i01, i11 = S11 * idet, -S01 * idet, S00 * idet
    nis = nu0 * (i00 * nu0 + i01 * nu1) + nu1 * (i01 * nu0 + i11 * nu1)
    PH0, PH1 = P[:, 0], P[:, 2]
    # an implausible sample: a zero gain (z + 0 = z and P - 0 = P exactly). As products with
    # the 0/1 flag, not branches: CasADi moves every product with an if_else(c, x, 0) inside
    # it, one compare and select per element of z and P
    j00, j01, j11 = (v * plaus for v in (i00, i01, i11))
    K0, K1 = PH0 * j00 + PH1 * j01, PH0 * j01 + PH1 * j11
    zu = z + K0 * nu0 + K1 * nu1
    Pu = ca.SX(n, n)
    for i in range(n):
        for j in range(i, n):
            Pu[i, j] = P[i, j] - K0[i] * PH0[j] - K1[i] * PH1[j]
            Pu[j, i] = Pu[i, j]
    return zu, Pu, nis, plaus


def steady_update(z, x_meas, p_meas, ref, K, S_inv, x_limit: float, p_limit: float):
    """(z_u, nis, plausible) (SX): the update with a fixed gain K (n x 2, SX or numbers) and
    inverse innovation covariance S_inv (2 x 2): z_u = z + K nu, nis = nu^T S_inv nu; an
    implausible sample is skipped (z_u = z, nis = 0)."""
    nu0, nu1, plaus = innovation(z, x_meas, p_meas, ref, x_limit, p_limit)
    zu = ca.if_else(plaus, z + K[:, 0] * nu0 + K[:, 1] * nu1, z)
    nis = nu0 * (S_inv[0, 0] * nu0 + 2.0 * S_inv[0, 1] * nu1) + nu1 * (S_inv[1, 1] * nu1)
    return zu, ca.if_else(plaus, nis, 0.0), plaus


def propagate(F, P, Q=None):
    """F P F^T (+ Q) (SX, P and Q symmetric): only the upper triangle is computed (the lower one
    is the same expressions) and only over F's structural nonzeros (constant zeros of a
    selected matrix dropped, `select._sel_mat`), so a block structure such as
    [[Ad, G], [0, R]] costs what the blocks do."""
    n = F.size1()
    M = ca.mtimes(F, P)
    rows = [[k for k in range(F.size2()) if F.has_nz(j, k)] for j in range(n)]
    out = ca.SX(n, n)
    for i in range(n):
        for j in range(i, n):
            terms = [M[i, k] * F[j, k] for k in rows[j]]
            acc = sum(terms[1:], terms[0]) if terms else ca.SX(0)
            if Q is not None:
                acc = acc + Q[i, j]
            out[i, j] = acc
            out[j, i] = acc
    return out


def riccati(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The steady prior covariance P of the Kalman filter of x' = F x + w (cov Q), z = H x + v
    (cov R): P = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q, symmetric. SciPy's solver
    first; where it fails (at a range's end, e.g. a 10 ml reservoir: a pressure mode of
    -3.6e5 1/s next to 20 rad/s and marginal modes, a pencil too ill-conditioned for it) the
    structure-preserving doubling algorithm (Chu, Fan, Lin & Wang 2004), which converges
    quadratically from any stabilisable, detectable pair."""
    Q = 0.5 * (Q + Q.T)
    try:
        P = sla.solve_discrete_are(F.T, H.T, Q, R)
        if np.all(np.isfinite(P)):
            return 0.5 * (P + P.T)
    except (np.linalg.LinAlgError, ValueError):
        pass
    return _doubling(F, H, Q, R)


def _doubling(F, H, Q, R, iterations: int = 100) -> np.ndarray:
    """SDA for the filter's Riccati equation (`riccati`): A_0 = F^T, G_0 = H^T R^-1 H,
    X_0 = Q; X_k -> P. Raises LinAlgError when it does not converge."""
    n = F.shape[0]
    A, G, X = F.T.copy(), H.T @ np.linalg.solve(R, H), Q.copy()
    I = np.eye(n)
    for _ in range(iterations):
        W = I + G @ X
        WA, WG = np.linalg.solve(W, A), np.linalg.solve(W, G)
        X_new = X + A.T @ X @ WA
        A, G = A @ WA, G + A @ WG @ A.T
        X_new = 0.5 * (X_new + X_new.T)
        if not np.all(np.isfinite(X_new)):
            break
        if np.linalg.norm(X_new - X, 1) <= 1e-13 * max(np.linalg.norm(X_new, 1), 1e-300):
            return X_new
        X = X_new
    raise np.linalg.LinAlgError("the filter's Riccati equation has no finite steady solution")
