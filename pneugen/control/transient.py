"""The transient-aware valve law: the paper's steady-state choice, plus moves that damp transients.

Why: at omega_tr the narrow and wide configurations transmit the same |X/Y| with different phase,
so the paper's switch leaves a free oscillation at the new natural frequency, which the wide pipe
barely damps (zeta ~ 1e-3). This law keeps the paper's choice as the *target* configuration t and
moves the valves (any pipe alone, or all shut) whenever that is predicted to remove the free
oscillation faster than staying put.

Pieces, all from the derived linearisation (`model.derivation`, `numeric.linear_matrices`):

- configurations c: each pipe alone (C_r of the pipe) and, with `[valves] allow_closed`, all valves shut
  (C_r = 0); per c the scaled state matrix A_c and its exact discretisation Ad_c = exp(A_c dt);
- the steady forced response to a harmonic excitation w = (y, ydot/omega): xi_ss = Pi_c(omega) w
  with Pi_c = [Re X_c, Im X_c], X_c(i omega) = (i omega I - A_c)^-1 (b_y + i omega b_ydot) (the
  Sylvester equation A Pi - Pi S + B = 0). Each entry is evaluated as a rational function of
  Omega = omega^2 from the numerator and denominator polynomials of the state transfer functions;
- the free-oscillation energy around the target, J = e^T P_t e, e = xi - Pi_t w, with P_t the
  Lyapunov matrix of A_t for the weight x^2 (J = integral of the free response's x^2 in mm^2 s);
- an observer (Kalman filter) of z = (xi, w): xi from the LVDT (x) and the spring pressure (p_s),
  w a harmonic exosystem rotating at the estimated frequency. With w harmonic the discretisation
  is exact: xi+ = Ad xi + (Pi R - Ad Pi) w, w+ = R w, R the rotation by omega dt; with
  `[controller] observer_prediction` the state's prediction adds Eq. (1)'s remainder beyond
  the linear model ("lines", the default: in a physical line's configuration, through the
  line's own flow law; "nonlinear": in every configuration; `control.remainder`, the base
  motion taken from w), the gain and covariance staying the linear filter's. Its gain
  (`[controller] observer_gain`): "steady", the steady-state gain of the configuration
  acting at the estimated frequency, precomputed on a grid of frequencies and interpolated
  (`gain_table`, `steady_filter`); or "propagated" (the default), the covariance propagated
  every sample. Or none of its own (`shared_observer`): xi from the board's base-motion
  observer and w from a tone filter on its y_hat (`_tone_update`; docs/laws.md, "Observers",
  why it is off);
- the decision, every sample: predict the state when a command would act (after the valve delay,
  under the current configuration), then for every c the state `horizon` later, and its J.
  Stay, unless some c cuts J by `band`; once J is below `free_threshold` of the forced response's
  own energy, go to the target; away from the target, stay only while that configuration is
  still removing free energy (`away_rule`, `_stay_away`); with the board's LVDT cross-check a
  target change is held back where the LVDT's own estimate contradicts it (`_keep`). Moves are
  rate limited (min_gap, a token bucket of max_switch_rate), never made while a command is in
  flight, while the estimate is invalid or before the start-up reading;
- a health monitor: the normalised innovation squared (NIS) of the observer, low-pass filtered;
  above `observer_nis_limit`, or on an implausible sensor sample, the observer is declared
  diverged: its covariance is reset (steady gains: its innovation test pauses for
  STEADY_GRACE) and the valves follow the paper's law until it has been
  healthy for `observer_recover_time`;
- no tone (a random road): while neither the health nor the estimate's validity holds on most
  samples (their shares low-passed, `broadband_level`), the target is the safe pipe and the law
  makes no move of its own (`_broadband`).

The step is a CasADi SX function (the reference in double, `pneugen generate` emits it as float
C); `TransientDesign` holds every number it is built from.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from ..config.timing import Timing
from ..estimators.windowed import CasadiOps
from ..model import numeric as N
from ..model.rigfile import Rig
from ..config.controller import ControllerConfig
from ..model.describing import line_laws
from . import schedule as SC
from .kalman import (P0, SCALE, W_SCALE, YD_SCALE, measurement_update, measurement_variances,
                     propagate, riccati, steady_update)
from .observer import design as observer_design
from .remainder import Remainder, rig_gamma
from .select import _blend, _num, _sel, _sel_mat, applied_config
from .switching import SwitchingController

LYAP_SHIFT = 1e-3  # 1/s: A - shift I for the Lyapunov equation (the marginal total-mass mode)
NZ = 6  # observer state: xi (4) + w (2)


def _tri_index():
    return [(i, j) for i in range(NZ) for j in range(i, NZ)]


@dataclass(frozen=True)
class Configuration:
    """One valve state: a pipe alone, or all shut."""

    name: str
    C_r: float
    valves: int  # bit k: the valve of pipe k is open


@dataclass(frozen=True)
class OmegaPoly:
    """Re/Im parts of the state transfer functions X_i(i omega) as polynomials in Omega_n.

    p(s) = sum_k p_k s^k -> p(i omega) = pr(Omega) + i omega pi(Omega); omega is normalised by
    omega_ref (coefficients rescaled) so that the float evaluation is well conditioned."""

    omega_ref: float
    den_r: np.ndarray  # highest power first
    den_i: np.ndarray
    num_r: list  # per state
    num_i: list
    norm: float = 1.0  # every coefficient was divided by this (the largest of the denominator's)


def _split_iw(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p(s) (highest power first) -> (pr, pi) in Omega (highest first): p(iw) = pr + i w pi."""
    c = p[::-1]  # lowest first
    pr = [c[k] * (-1) ** (k // 2) for k in range(0, len(c), 2)]
    pim = [c[k] * (-1) ** ((k - 1) // 2) for k in range(1, len(c), 2)]
    return np.array(pr[::-1] or [0.0]), np.array(pim[::-1] or [0.0])


def _ss2tf(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Numerators (one per state) and denominator of (sI - A)^-1 b (scipy.signal.ss2tf with C =
    I, D = 0): det(sI - A) and, by the matrix determinant lemma, the k-th entry of adj(sI - A) b
    as det(sI - A + b e_k^T) - det(sI - A).

    Computed exactly on the double entries (sympy rationals, Berkowitz's characteristic
    polynomial), then rounded once: a structurally zero coefficient is exactly zero, and the
    result does not depend on the machine. (numpy.poly's route through the eigenvalues left
    round-off of 1e-15 in those coefficients, whose value depended on the CPU's BLAS kernel, so a
    fresh `pneugen generate` differed between an AVX2 and an AVX-512 machine.)"""
    n = len(b)
    s = sp.Symbol("s")
    Ar = sp.Matrix(n, n, [sp.Rational(float(v)) for v in np.asarray(A, float).ravel()])
    br = [sp.Rational(float(v)) for v in np.asarray(b, float)]

    def charpoly(M):
        c = M.charpoly(s).all_coeffs()
        return [sp.Integer(0)] * (n + 1 - len(c)) + list(c)

    den = charpoly(Ar)
    num = []
    for k in range(n):
        Mk = Ar - sp.Matrix(n, n, lambda i, j: br[i] if j == k else 0)
        num.append([float(a - d) for a, d in zip(charpoly(Mk), den)])
    return np.array(num), np.array([float(d) for d in den])


def omega_poly(A: np.ndarray, B: np.ndarray, omega_ref: float, norm: float | None = None
               ) -> OmegaPoly:
    """The Re/Im polynomials of X(i omega) = (i omega I - A)^-1 (b_y + i omega b_yd), one per
    state of A (state space in any units; `omega` normalised by omega_ref)."""
    n = A.shape[0]
    num_y, den = _ss2tf(A, B[:, 0])
    num_yd, _ = _ss2tf(A, B[:, 1])
    deg = len(den) - 1
    # in normalised s_n = s / omega_ref: p_k s^k = (p_k omega_ref^k) s_n^k
    pw = omega_ref ** np.arange(deg + 1)[::-1]
    nums = []
    for i in range(n):
        ny = np.concatenate([np.zeros(deg + 1 - len(num_y[i])), num_y[i]])
        nyd = np.concatenate([np.zeros(deg + 1 - len(num_yd[i])), num_yd[i]])
        # b_y + s b_yd: the ydot numerator shifted one power up
        full = np.concatenate([[0.0], ny]) + np.concatenate([nyd, [0.0]])
        pw1 = omega_ref ** np.arange(deg + 2)[::-1]
        nums.append(full * pw1)
    d = np.concatenate([[0.0], den * pw])
    k = np.max(np.abs(d)) if norm is None else norm
    d, nums = d / k, [v / k for v in nums]
    dr, di = _split_iw(d)
    nr, ni = zip(*(_split_iw(v) for v in nums))
    return OmegaPoly(omega_ref, dr, di, list(nr), list(ni), float(k))


def _horner(coeffs, x):
    acc = 0.0
    for c in coeffs:
        acc = acc * x + (c if isinstance(c, ca.SX) else float(c))
    return acc


def pi_matrix(poly: OmegaPoly, omega, scale_rows=None):
    """Pi(omega) = [Re X, Im X] (n x 2), numpy or CasADi omega; rows divided by scale_rows.

    X_i = N_i / D with N_i = nr + i wn ni, D = dr + i wn di: X_i = N_i conj(D) / |D|^2, the
    reciprocal's parts (dr, wn di) / |D|^2 shared by the rows and each row's 1 / scale folded
    into its numerator's coefficients (6 operations a row besides its two polynomials)."""
    wn = omega * (1.0 / poly.omega_ref)
    Om = wn * wn
    dr, di = _horner(poly.den_r, Om), _horner(poly.den_i, Om)
    inv = 1.0 / (dr * dr + Om * (di * di))
    qr, qi = dr * inv, di * inv
    Oqi, wqr, wqi = Om * qi, wn * qr, wn * qi
    rows = []
    for i, (nr_c, ni_c) in enumerate(zip(poly.num_r, poly.num_i)):
        s = 1.0 if scale_rows is None else float(scale_rows[i])
        nr, ni = _horner(_scaled(nr_c, s), Om), _horner(_scaled(ni_c, s), Om)
        rows.append((nr * qr + ni * Oqi, ni * wqr - nr * wqi))
    return rows


def _scaled(coeffs, s: float):
    """Polynomial coefficients (numbers or SX) divided by s."""
    return coeffs if s == 1.0 else [c / s for c in coeffs]


@dataclass(frozen=True)
class TransientDesign:
    """Every number of the transient law, computed from the model file (never typed in)."""

    configs: tuple  # Configuration
    n_pipes: int
    dt: float
    delay: int  # samples
    horizon: int  # samples
    gap: int  # samples
    Ad: tuple  # per config, 4x4, scaled
    Ed: tuple  # Ad^delay
    Eh: tuple  # Ad^horizon
    P: tuple  # per pipe configuration: Lyapunov matrix (4x4) of the weight x^2 (mm^2 s)
    polys: tuple  # OmegaPoly per config (physical units; rows scaled at evaluation)
    row_scale: np.ndarray  # SCALE / W_SCALE
    Qd: np.ndarray  # observer process noise per sample (6)
    Rm: np.ndarray  # measurement noise variances (2): x (mm^2), p_s (kPa^2)
    nis_alpha: float
    recover: int  # samples
    settle: int  # samples without a move away from the target after a step of the estimate
    switch_brake: int  # samples after a change of the target during which brakes do not wait
    guard: float  # m: the stroke guard's level (0: off)
    guard_hold: int  # samples the stroke guard holds the safe pipe
    token_rate: float  # tokens per sample
    burst: float
    x_limit: float  # plausible |LVDT deviation| (m)
    p_limit: float  # plausible |pressure deviation| (Pa)
    schedule: "LawSchedule | None" = None  # `[controller] line_model = "describing"`
    phasor_alpha: float = 1.0  # low-pass coefficient per sample of the phasor check
    broadband_alpha: float = 1.0  # low-pass coefficient per sample of the tone share
    timing: int = 0  # samples after a change of the target during which moves to it are timed
    omega_tr: float = 0.0  # rad/s (the design rig's)


def _matrices(rig: Rig, C_r: float, dt: float, delay: int, horizon: int, omega_ref: float,
              norm: float | None = None):
    """(Ad, Ed, Eh, P, OmegaPoly) of one restriction (scaled state): Ad = exp(A dt), its powers
    at the delay and the horizon, the Lyapunov matrix of the weight x^2 (A shifted by
    LYAP_SHIFT), and the forced response's polynomials (divided by norm, default their own
    largest denominator coefficient)."""
    import scipy.linalg as sla  # heavy: only where the design is built

    A, B = N.linear_matrices(rig, C_r)
    As = np.diag(1.0 / SCALE) @ A @ np.diag(SCALE)
    ad = sla.expm(As * dt)
    Pl = sla.solve_continuous_lyapunov((As - LYAP_SHIFT * np.eye(4)).T,
                                       -np.diag([1.0, 0.0, 0.0, 0.0]))
    return (ad, np.linalg.matrix_power(ad, delay), np.linalg.matrix_power(ad, horizon), Pl,
            omega_poly(A, B, omega_ref, norm))


@dataclass(frozen=True)
class LawSchedule:
    """`[controller] line_model = "describing"` on a rig with a nonlinear line: every matrix of
    the law (Ad, Ed, Eh, P, the forced response's polynomials) of configuration k at its line's
    describing-function C_eq(dp_hat) (`model.describing`), dp_hat = (pi / 2) times the
    low-passed |p_s - p_r| of the law's observer (time constant `describing_time`). Tabulated on
    a grid uniform in u = (dp_hat / dp_max)^(1/4) per configuration (rows: Ad, Ed, Eh row by
    row, P's upper triangle, den_r, den_i, num_r, num_i per state), interpolated linearly,
    configuration c's segment after c - 1's on one axis (as `GainTable`); a configuration
    without a nonlinear line has constant columns. One call per configuration."""

    dp_max: float  # Pa (the static absolute pressure)
    alpha: float  # low-pass coefficient per sample
    points: int
    shapes: tuple  # the degrees of (den_r, den_i, num_r, num_i) (one model)
    values: np.ndarray  # (rows, points x configurations)



def _flatten(ad, ed, eh, pl, poly) -> list[float]:
    tri = [pl[i, j] for i in range(4) for j in range(i, 4)]
    return ([*ad.ravel(), *ed.ravel(), *eh.ravel(), *tri, *poly.den_r, *poly.den_i]
            + [c for r in poly.num_r for c in r] + [c for r in poly.num_i for c in r])


def _law_schedule(rig: Rig, cfg: ControllerConfig, configs, laws, dt: float, delay: int,
                  horizon: int, omega_ref: float) -> LawSchedule | None:
    if (cfg.line_model != "describing" or cfg.observer_gain != "propagated"
            or cfg.shared_observer or not any(law.nonlinear for law in laws)):
        return None
    dp_max, u = SC.dp_max(rig), SC.grid()
    cols, shapes = [], None
    for k, c in enumerate(configs):
        line = laws[k] if k < len(laws) and laws[k].nonlinear else None
        # one normalisation of the polynomials per configuration (its small-signal design's):
        # with A affine in C_r their coefficients are then smooth in it, and interpolate (each
        # point's own largest coefficient would change the scale from point to point)
        norm = _matrices(rig, c.C_r, dt, delay, horizon, omega_ref)[4].norm
        for v in u:
            C = float(line.C_eq(SC.dp_at(v, dp_max))) if line is not None else c.C_r
            m = _matrices(rig, C, dt, delay, horizon, omega_ref, norm)
            shapes = (len(m[4].den_r), len(m[4].den_i), len(m[4].num_r[0]), len(m[4].num_i[0]))
            cols.append(_flatten(*m))
    return LawSchedule(dp_max, SC.alpha(dt, cfg.describing_time), len(u), shapes,
                       np.array(cols).T)


def scheduled_matrices(d: TransientDesign, table: ca.Function, dpa):
    """The design with Ad, Ed, Eh, P and polys of every configuration at the low-passed
    |p_s - p_r| dpa (Pa, SX): `LawSchedule`'s table at u = ((pi / 2) dpa / dp_max)^(1/4)."""
    sch = d.schedule
    u = SC.coordinate(dpa, sch.dp_max)
    nr, ni, mr, mi = sch.shapes
    Ad, Ed, Eh, P, polys = [], [], [], [], []
    for k in range(len(d.configs)):
        v = table(SC.at(u, k, sch.points))
        mats = [ca.reshape(v[16 * n:16 * n + 16], 4, 4).T for n in range(3)]
        Pl, q = ca.SX(4, 4), 48
        for i in range(4):
            for j in range(i, 4):
                Pl[i, j] = Pl[j, i] = v[q]
                q += 1
        den_r, den_i = [v[q + n] for n in range(nr)], [v[q + nr + n] for n in range(ni)]
        q += nr + ni
        num_r = [[v[q + i * mr + n] for n in range(mr)] for i in range(4)]
        q += 4 * mr
        num_i = [[v[q + i * mi + n] for n in range(mi)] for i in range(4)]
        Ad.append(mats[0])
        Ed.append(mats[1])
        Eh.append(mats[2])
        P.append(Pl)
        polys.append(OmegaPoly(d.polys[k].omega_ref, den_r, den_i, num_r, num_i, d.polys[k].norm))
    return dataclasses.replace(d, Ad=tuple(Ad), Ed=tuple(Ed), Eh=tuple(Eh),
                               P=tuple(P[:d.n_pipes]), polys=tuple(polys))


def design(rig: Rig, cfg: ControllerConfig | None = None, sample_rate: float = 1000.0
           ) -> TransientDesign:
    """The law's matrices for the rig (the controller's rig: the file's, or the start-up mass)."""
    cfg = cfg or rig.file.controller
    fs = float(sample_rate)
    dt = 1.0 / fs
    laws = line_laws(rig)
    configs = [Configuration(p.name, laws[k].small_signal if laws[k].nonlinear else p.restriction,
                             1 << k) for k, p in enumerate(rig.pipes)]
    if rig.file.valves.allow_closed:
        configs.append(Configuration("closed", 0.0, 0))
    omega_ref = math.sqrt(N.value(rig, "omega_tr_sq"))
    tm = Timing.of(rig, fs, cfg)
    delay, horizon = tm.valve_delay, tm.horizon
    Ad, Ed, Eh, P, polys = zip(*(_matrices(rig, c.C_r, dt, delay, horizon, omega_ref)
                                  for c in configs))
    P = P[:len(rig.pipes)]
    sens = rig.file.sensors
    var_x, var_p = measurement_variances(sens)
    qx, qw = cfg.observer_model_noise, cfg.observer_excitation_noise
    return TransientDesign(
        configs=tuple(configs), n_pipes=len(rig.pipes), dt=dt, delay=delay, horizon=horizon,
        gap=tm.min_gap,
        Ad=tuple(Ad), Ed=tuple(Ed), Eh=tuple(Eh), P=tuple(P), polys=tuple(polys),
        schedule=_law_schedule(rig, cfg, configs, laws, dt, delay, horizon, omega_ref),
        row_scale=SCALE / W_SCALE, Qd=np.array([qx, qx, qx, qx, qw, qw]) * dt,
        Rm=np.array([var_x, var_p]), nis_alpha=min(1.0, dt / cfg.observer_nis_time),
        recover=tm.observer_recover, settle=tm.estimate_settle,
        switch_brake=tm.switch_brake, guard=cfg.stroke_guard, guard_hold=tm.guard_hold,
        token_rate=cfg.max_switch_rate * dt, burst=cfg.switch_burst,
        x_limit=sens.lvdt_range, p_limit=sens.pressure_range,
        phasor_alpha=min(1.0, dt / cfg.phasor_check_time),
        broadband_alpha=min(1.0, dt / cfg.broadband_time),
        timing=tm.move_timing, omega_tr=omega_ref)


# ------------------------------------------------------------------------------- state layout
OBSERVERS = ("propagated", "steady", "shared")


# the law's named scalars, after its observer's state (and dpa)
SCALARS = ("paper_pipe", "paper_since", "cmd", "prev", "since", "tokens", "nis", "healthy_for",
           "f_last", "quiet", "guard", "away", "slip", "tone", "tone_valid", "broadband",
           "j_move", "waited")


@dataclass(frozen=True)
class StateLayout:
    """Positions in the law's state vector: its own observer (z, and with "propagated" the
    covariance's upper triangle) or, "shared" (the base-motion observer's), the tone filter's
    w; then the scalars."""

    observer: str = "propagated"
    describing: bool = False  # a LawSchedule: the low-passed |p_s - p_r| (Pa), "dpa"

    @property
    def names(self) -> list[str]:
        obs = {"propagated": [f"z{i}" for i in range(NZ)] + [f"P{i}{j}" for i, j in _tri_index()],
               "steady": [f"z{i}" for i in range(NZ)] + ["obs_age"],
               "shared": ["w0", "w1"]}[self.observer]
        return obs + ["dpa"] * self.describing + list(SCALARS)

    @property
    def size(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)


LAYOUT = StateLayout()  # the law with its own observer, covariance propagated


def _const(M):
    """A constant matrix as DM, an SX one (scheduled) as it is."""
    return M if isinstance(M, ca.SX) else ca.DM(M)


def selected_poly(polys, idx, rows=None) -> OmegaPoly:
    """The OmegaPoly of configuration idx (symbolic): every coefficient an if_else chain over
    the configurations' (same degrees: one model, different C_r); rows: the states kept."""
    def pick(arrs):
        return [_sel(idx, [_num(a[k]) for a in arrs]) for k in range(len(arrs[0]))]

    p0 = polys[0]
    rows = range(len(p0.num_r)) if rows is None else rows
    return OmegaPoly(p0.omega_ref, pick([p.den_r for p in polys]), pick([p.den_i for p in polys]),
                     [pick([p.num_r[i] for p in polys]) for i in rows],
                     [pick([p.num_i[i] for p in polys]) for i in rows])


def _rot_pow(c, s, n: int):
    """(cos n theta, sin n theta) from (cos theta, sin theta) by binary powering."""
    rc, rs = None, None
    bc, bs = c, s
    while n > 0:
        if n & 1:
            if rc is None:
                rc, rs = bc, bs
            else:
                rc, rs = rc * bc - rs * bs, rc * bs + rs * bc
        n >>= 1
        if n:
            bc, bs = bc * bc - bs * bs, 2 * bc * bs
    return (1.0, 0.0) if rc is None else (rc, rs)


def _rotate(w, c, s):
    return ca.vertcat(c * w[0] + s * w[1], -s * w[0] + c * w[1])


def _reset(P, flag):
    """P, or P0 where flag (0/1): P (1 - flag) + diag(P0) flag, the same for a finite P. Not an
    if_else: CasADi would carry if_else(flag, 0, P_ij) into every product with P_ij, one
    compare and select each, through the whole prediction."""
    keep = 1.0 - flag
    n = P.size1()
    out = ca.SX(n, n)
    for i in range(n):
        for j in range(i, n):
            v = P[i, j] * keep
            out[i, j] = v + float(P0[i]) * flag if i == j else v
            out[j, i] = out[i, j]
    return out


def _rot_pows(c, s, ns):
    """[(cos n theta, sin n theta) for n in ns]: the rotation by their greatest common divisor
    (`_rot_pow`), then each a power of it."""
    g = math.gcd(*ns)
    cg, sg = _rot_pow(c, s, g)
    return [_rot_pow(cg, sg, n // g) for n in ns]


def _quad(P, e, Q=None):
    """e^T P e (or, Q given, trace(P Q) = sum P_ij Q_ij) for a symmetric P (n x n): the diagonal
    terms plus twice those above it."""
    n = P.size1()
    if Q is None:
        Q = ca.mtimes(e, e.T)
    diag = sum((P[i, i] * Q[i, i] for i in range(1, n)), P[0, 0] * Q[0, 0])
    off = [P[i, j] * Q[i, j] for i in range(n) for j in range(i + 1, n)]
    return diag + 2.0 * sum(off[1:], off[0]) if off else diag
def tone_gain(c1, s1, a: float):
    """(l1, l2): the gain of the tone filter w = R w_prev + l (y - (R w_prev)_0) that puts the
    poles of its error dynamics (I - l e_0^T) R at a e^(+-i theta) (the rotation R = [[c1, s1],
    [-s1, c1]] of one sample at the estimated frequency, damped to the time constant
    -dt / ln a): det(z I - (I - l e_0^T) R) = z^2 - (2 c1 - c1 l1 - s1 l2) z + 1 - l1
    = z^2 - 2 a c1 z + a^2. Its innovation is then y notched at the estimated frequency (a
    notch of width about 1 / (pi time constant) Hz), elsewhere y itself: no gain on the
    slow drift of an observer's y (a real double pole would amplify it)."""
    l1 = 1.0 - a * a
    return l1, c1 * (1.0 - a) * (1.0 - a) / s1


STEADY_SHIFT = 1.0  # 1/s: the steady filter's Riccati equation is solved for F e^(-shift dt)


def steady_filter(d: TransientDesign, k: int, omega: float):
    """(K (6x2), S^-1 (2x2), P_post (6x6)): the steady state of the law's own Kalman filter of
    (xi, w) in configuration k with the exosystem rotating at omega (the discrete Riccati
    equation of F(omega) = [[Ad, Pi R - Ad Pi], [0, R]], H = rows (x, p_s)). Solved for
    F e^(-STEADY_SHIFT dt): a mode slower than a second gets the variance it reaches within
    about a second. The propagated filter's covariance of the narrow configuration's nearly
    marginal mode (the total air mass, a time constant of 5 s) grows for ~10 s after every
    move, so the unshifted steady state overstates it, and with it the gain and the
    significance floor, compared to the filter in operation (moves seconds apart); with the
    shift the law matches the propagated one (docs/laws.md)."""
    th = omega * d.dt
    R = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
    Pi = np.array(pi_matrix(d.polys[k], omega, d.row_scale))
    F = np.block([[d.Ad[k], Pi @ R - d.Ad[k] @ Pi], [np.zeros((2, 4)), R]])
    H = np.zeros((2, NZ))
    H[0, 0] = H[1, 2] = 1.0
    Rm = np.diag(d.Rm)
    P = riccati(F * math.exp(-STEADY_SHIFT * d.dt), H, np.diag(d.Qd), Rm)
    S = H @ P @ H.T + Rm
    K = P @ H.T @ np.linalg.inv(S)
    Pu = (np.eye(NZ) - K @ H) @ P
    return K, np.linalg.inv(S), 0.5 * (Pu + Pu.T)


@dataclass(frozen=True)
class GainTable:
    """The steady-state filter of every configuration on a grid of the estimated frequency,
    uniform in u = (omega / omega_lo)^(1/4) (the gain is smooth in log omega; a fourth root
    costs two square roots on the target, a logarithm a library call): per grid point and
    configuration the gain K (12, row by row), S^-1 (00, 01, 11) and, per target pipe t, the
    free energy of the steady state error trace(P_t Cov(xi)). Interpolated linearly
    (`casadi.interpolant`, uniform grid: no search): configuration c's segment follows c - 1's
    on one axis, x = u - 1 + c (u_max - 1 + h), so one table serves all."""

    omega_lo: float
    u_max: float
    points: int
    values: np.ndarray  # (n outputs, points x configurations)

    @property
    def step(self) -> float:
        return (self.u_max - 1.0) / (self.points - 1)


GAIN_POINTS = 16  # grid points per configuration (interpolation error of the gain < 6 %)
GAIN_LAG = 0.010  # s: a move changes the steady gain this long after it acts
STEADY_GRACE = 0.1  # s: after start and divergence the steady observer's innovation is not tested


def gain_table(d: TransientDesign, f_lo: float, f_hi: float, points: int = GAIN_POINTS
               ) -> GainTable:
    w_lo, w_hi = 2 * math.pi * f_lo, 2 * math.pi * f_hi
    u_max = (w_hi / w_lo) ** 0.25
    u = np.linspace(1.0, u_max, points)
    cols = []
    for k in range(len(d.configs)):
        for uk in u:
            K, S_inv, Pu = steady_filter(d, k, w_lo * uk**4)
            noise = [float(np.sum(Pt * Pu[:4, :4])) for Pt in d.P]
            cols.append(np.concatenate([K.ravel(), [S_inv[0, 0], S_inv[0, 1], S_inv[1, 1]],
                                        noise]))
    return GainTable(w_lo, u_max, points, np.array(cols).T)


def _law_remainder(rig: Rig, cfg: ControllerConfig, d: TransientDesign, observer: str
                   ) -> Remainder | None:
    """The law's own observer's "nonlinear" prediction (`[controller] observer_prediction`,
    `control.remainder`): Gamma_c (4x3) of each configuration at its restriction (a physical
    line's small-signal one), the remainder against the scheduled model where the law has a
    LawSchedule; None for "linear", the shared observer, or "lines" on an all-laminar rig."""
    if cfg.observer_prediction == "linear" or observer == "shared":
        return None
    cs = [c.C_r for c in d.configs]
    rem = Remainder(rig, cs, [rig_gamma(rig, c, d.dt) for c in cs], rig.file.estimator.f_max,
                    d.p_limit, d.schedule is not None,
                    lines_only=cfg.observer_prediction == "lines")
    return rem if rem.active else None


class TransientLaw:
    """The law for one rig; `step_function` is what the loop, the SIL and the firmware run."""

    def __init__(self, rig: Rig, cfg: ControllerConfig | None = None, sample_rate: float = 1000.0):
        self.rig = rig
        self.cfg = cfg or rig.file.controller
        self.fs = float(sample_rate)
        self.d = design(rig, self.cfg, self.fs)
        # the target: the paper's choice, with the law's own (smaller) hysteresis
        self.paper = SwitchingController(
            rig, dataclasses.replace(self.cfg, hysteresis=self.cfg.target_hysteresis), self.fs)
        self.observer = "shared" if self.cfg.shared_observer else self.cfg.observer_gain
        self.shared = self.observer == "shared"
        self.layout = StateLayout(self.observer, self.d.schedule is not None)
        self.m = self.d  # the matrices a step uses (`scheduled_matrices` with a LawSchedule)
        self._rem = _law_remainder(rig, self.cfg, self.d, self.observer)
        if self.d.schedule is not None:
            sch = self.d.schedule
            self._schedule_fn = SC.table("pneugen_law_schedule", sch.values, sch.points,
                                         self.n_configs)
        if self.shared:
            self._shared_design(rig)
        elif self.observer == "steady":
            est = rig.file.estimator
            self.gains = gain_table(self.d, est.f_min, est.f_max)
            self.gain_lag = int(round(GAIN_LAG * self.fs))
            self.grace = float(round(STEADY_GRACE * self.fs))
            g = self.gains
            grid = g.step * np.arange(g.points * self.n_configs)
            self._gain_fn = ca.interpolant("pneugen_gain_table", "linear", [grid],
                                           g.values.ravel(order="F"),
                                           {"lookup_mode": ["exact"]})

    def _shared_design(self, rig: Rig) -> None:
        """The numbers the law takes from the base-motion observer it shares (the design the
        board's front end builds: the same rig, configurations and rate): per configuration the
        variance of y's error after the update (mm^2; the tone filter's innovation variance)
        and, per target and configuration, the free energy of the observer's steady state
        error, trace(P_t Cov(xi)) (mm^2 s; the significance floor)."""

        od = observer_design(rig, self.restrictions(), rig.file.estimator, self.fs)
        self.tone_a = math.exp(-self.d.dt / self.cfg.observer_tone_time)
        self.tone_hold = float(self.d.delay + round(self.cfg.observer_tone_hold * self.fs))
        self.tone_var = tuple(float(P[4, 4]) for P in od.P_post)
        self.noise_table = tuple(tuple(float(np.sum(Pt * P[:4, :4])) for P in od.P_post)
                                 for Pt in self.d.P)

    @property
    def n_configs(self) -> int:
        return len(self.d.configs)

    def initial_state(self) -> list[float]:
        if self.shared:
            st = [0.0, 0.0]
        else:
            st = [0.0] * NZ
        if self.observer == "steady":
            st += [0.0]  # obs_age
        if self.observer == "propagated":
            st += [float(P0[i]) if i == j else 0.0 for i, j in _tri_index()]
        st += [0.0] * self.layout.describing  # dpa
        safe = float(self.paper.safe)
        st += self.paper.initial_state()
        st += [safe, safe, 1e9, float(self.d.burst), 0.0, float(self.d.recover), 0.0, 1e9, 1e9,
               0.0, 0.0, 1.0, 1.0, 0.0, 1e9, 0.0]
        return st

    # ------------------------------------------------------------------------------- the step
    def step(self, X, f_hat, valid, x_meas, p_meas, ref, mod2, ready, shared=None,
             applied=-1.0, lvdt_check=None):
        """One sample (SX). X: state; x_meas: LVDT displacement (m), p_meas: spring gauge pressure
        (Pa), ref: (x, p) of the start-up reading; ready: the start-up reading is in use.
        shared: the base-motion observer's update (`observer.ObserverUpdate`), required with
        `[controller] shared_observer`: the law then takes xi from it and w from its y through
        the tone filter (`_tone_update`) instead of running its own filter (x_meas and ref then
        serve the stroke guard alone, p_meas nothing). applied: the valve mask driven at this sample when it is not the
        law's command (the firmware's safe valves during a fault): the command state then
        follows it (`_gate`); a mask that is no configuration (-1: the default) leaves the
        law's own command. lvdt_check: (f_lvdt, ok) of the board's LVDT cross-check
        (`control.lvdt_check`), which may hold the target back (`_keep`), or None. Returns
        (state_next, configuration index commanded, diagnostics (healthy, nis, J_stay)); the
        command does not depend on `applied`, the next state does."""
        z, Pm, g = self._unpack(X)
        if self.d.schedule is not None:
            self.m = scheduled_matrices(self.d, self._schedule_fn, g["dpa"])
        omega = 2 * math.pi * ca.fmax(f_hat, 0.05)
        c1, s1, Pis = self._forced(omega)
        J_noise = None
        if self.shared:
            if shared is None:
                raise ValueError("the transient law with [controller] shared_observer = true "
                                 "needs the base-motion observer's update")
            zu, nis_f, healthy_for, healthy = self._tone_update(g, shared, omega, c1, s1)
            Pu = None
        elif self.observer == "steady":
            zu, nis_f, healthy_for, healthy, noise = self._steady_update(z, g, x_meas, p_meas,
                                                                          ref, omega)
            Pu = None
        else:
            zu, Pu, nis_f, healthy_for, healthy = self._update(z, Pm, g, x_meas, p_meas, ref)
        # ---- 2. the paper's law: the target (and the fallback)
        pst, target = self.paper.step([g["paper_pipe"], g["paper_since"]], f_hat, valid,
                                      CasadiOps, [mod2[i] for i in range(mod2.numel())],
                                      self._keep(lvdt_check))
        tone, broadband, target = self._broadband(g, healthy, valid, target)
        if self.shared:  # the observer's steady error: a constant per (target, configuration)
            J_noise = _sel(target, [_sel(shared.last, list(row)) for row in self.noise_table])
        elif self.observer == "steady":
            J_noise = _sel(target, noise)
        want, J_stay, J = self._want(zu, Pu, Pis, c1, s1, g["cmd"], target, healthy, omega,
                                     J_noise)
        want, timing = self._timed(g, pst[1], want, g["cmd"], target, J, omega)
        slip, contradicted = self._phasor(g, z, zu, omega, target, Pis)
        want, f_last, quiet = self._after_step(g, f_hat, want, target, contradicted)
        want = ca.if_else(broadband, target, want)
        want, guard, held = self._guard(g, want, x_meas, ref, ready)
        command, track, acting, away = self._gate(g, want, target, valid, ready, healthy,
                                                  applied, held)
        if self.shared:
            obs_next = [zu[4], zu[5]]
        elif self.observer == "steady":
            obs_next = [self._predict_state(zu, Pis, c1, s1, acting, omega),
                        self._age_next]
        else:
            zp, Pp = self._predict(zu, Pu, Pis, c1, s1, acting, omega, g)
            obs_next = [zp, *[Pp[i, j] for i, j in _tri_index()]]
        if self.d.schedule is not None:
            obs_next.append(SC.low_pass(g["dpa"], zu[2] * SCALE[2], zu[3] * SCALE[2],
                                        self.d.schedule.alpha))
            self.m = self.d
        state_next = ca.vertcat(*obs_next, *pst, *track, nis_f, healthy_for, f_last, quiet,
                                guard, away, slip, *tone, broadband, *timing)
        return state_next, command, ca.vertcat(ca.if_else(healthy, 1.0, 0.0), nis_f, J_stay)

    def _broadband(self, g, healthy, valid, target):
        """([the two shares next], broadband next, the target): the shares of samples on which
        the law's filter passes its innovation test and on which the estimate is valid, each
        low-passed over `broadband_time`. The filter's excitation model is a tone at the
        estimated frequency and the estimator's a tone in every window: on a random road both
        fail on about half the samples, on a tone at most one of them for long (the filter
        at a large stroke of the physical plant, where the linearisation errs; the estimate
        at a response small against the LVDT's noise, Fig. 10(b)). While the larger share is
        below `broadband_level` (until it is back above `broadband_release`) the excitation is
        broadband: the target is the safe pipe and the law makes no move of its own (its
        frequency rule and its brakes rest on a tone). 0: off."""
        lo = self.cfg.broadband_level
        if lo <= 0.0:
            return [g["tone"], g["tone_valid"]], g["broadband"], target
        hi = self.cfg.broadband_release  # >= lo: `ControllerConfig.check`
        a = self.d.broadband_alpha
        tone = g["tone"] + a * (ca.if_else(healthy, 1.0, 0.0) - g["tone"])
        tone_v = g["tone_valid"] + a * (ca.if_else(valid > 0.5, 1.0, 0.0) - g["tone_valid"])
        share = ca.fmax(tone, tone_v)
        broad = ca.if_else(g["broadband"] > 0.5, share < hi, share < lo)
        return [tone, tone_v], ca.if_else(broad, 1.0, 0.0), ca.if_else(
            broad, float(self.paper.safe), target)

    def _keep(self, lvdt_check):
        """The target's hold of the LVDT cross-check: keep(current, coefficients) true where ok
        and the LVDT's estimate f_lvdt is not on another configuration's side at both f (1 - m)
        and f (1 + m) (m: `[estimator] lvdt_check_margin`); f_lvdt = 0 (none yet: the start-up
        hold, `control.lvdt_check`) is on no side. None without the check."""
        if lvdt_check is None:
            return None
        f_l, ok = lvdt_check
        m = self.rig.file.estimator.lvdt_check_margin
        best = self.paper._best

        def keep(cur, cf):
            lo, hi = (best(f_l * k, CasadiOps, cf) for k in (1.0 - m, 1.0 + m))
            other = ca.logic_and(ca.logic_and(lo == hi, lo != cur), f_l > 0.0)
            return ca.logic_and(ok > 0.5, ca.logic_not(other))
        return keep

    def _unpack(self, X):
        """(observer state z, its covariance P, the named scalars) of the law's state; steady:
        (z, None, ...); sharing the base-motion observer: (None, None, the scalars and the tone
        filter's w0, w1)."""
        names = list(SCALARS)
        if self.shared:
            return None, None, {name: X[self.layout.index(name)] for name in names + ["w0", "w1"]}
        g = {name: X[self.layout.index(name)] for name in names}
        if self.layout.describing:
            g["dpa"] = X[self.layout.index("dpa")]
        z = X[0:NZ]
        if self.observer == "steady":
            g["obs_age"] = X[self.layout.index("obs_age")]
            return z, None, g
        Pm = ca.SX(NZ, NZ)
        for k, (i, j) in enumerate(_tri_index()):
            Pm[i, j] = X[NZ + k]
            Pm[j, i] = X[NZ + k]
        return z, Pm, g

    def gain_lookup(self, omega, config):
        """(K (6x2), S^-1 (2x2), [trace(P_t Cov(xi)) per target pipe]) of the steady filter of
        `config` at omega (SX; the table `gains`, interpolated; omega clamped to its range)."""
        g = self.gains
        u = ca.sqrt(ca.sqrt(omega / g.omega_lo))
        u = ca.fmin(ca.fmax(u, 1.0), g.u_max)
        out = self._gain_fn(u - 1.0 + config * (g.u_max - 1.0 + g.step))
        K = ca.reshape(out[0:12], 2, 6).T
        S_inv = ca.vertcat(ca.horzcat(out[12], out[13]), ca.horzcat(out[13], out[14]))
        return K, S_inv, [out[15 + t] for t in range(self.d.n_pipes)]

    def _steady_update(self, z, g, x_meas, p_meas, ref, omega):
        """1. measurement update of the law's own observer with the steady-state gain of the
        configuration it was last propagated under, at the estimated frequency (`gain_lookup`),
        the innovation filter and the health (no covariance to restart on divergence: the
        state converges at the steady filter's rate). The gain follows a move GAIN_LAG after it
        acts: the propagated filter's gain takes 10-20 samples to move over to the new
        configuration's, and stays nearer the old one until then."""
        d = self.d
        last = ca.if_else(g["since"] >= d.delay + self.gain_lag, g["cmd"], g["prev"])
        K, S_inv, noise = self.gain_lookup(omega, last)
        zu, nis, plaus = steady_update(z, x_meas, p_meas, ref, K, S_inv, d.x_limit, d.p_limit)
        # the propagated filter's innovation covariance is large after its start and after a
        # reset, its innovation test quiet until it has converged: the steady one's innovation
        # is not tested for STEADY_GRACE after either
        age = g["obs_age"]
        nis = ca.if_else(age < self.grace, 0.0, nis)
        nis_f, healthy_for, healthy, diverged = self._health(g, nis, plaus)
        self._age_next = ca.if_else(diverged, 0.0, ca.fmin(age + 1.0, 1e9))
        return zu, nis_f, healthy_for, healthy, noise

    def _health(self, g, nis, plaus):
        """The innovation filter and the observer's health: (nis_f, healthy_for, healthy,
        diverged)."""
        d = self.d
        nis_f = g["nis"] + d.nis_alpha * (ca.if_else(plaus, nis, 0.0) - g["nis"])
        diverged = ca.logic_or(nis_f > self.cfg.observer_nis_limit, ca.logic_not(plaus))
        healthy_for = ca.if_else(diverged, 0.0, ca.fmin(g["healthy_for"] + 1.0, 1e9))
        healthy = healthy_for >= d.recover
        return ca.if_else(diverged, 0.0, nis_f), healthy_for, healthy, diverged

    def _tone_update(self, g, shared, omega, c1, s1):
        """1'. sharing the base-motion observer: (z_u = (xi, w), nis_f, healthy_for, healthy).
        xi is the observer's. w = (y, ydot / omega) is the tone filter's: a harmonic oscillator at
        the estimated frequency, w+ = R w + l nu, nu = y_hat - (R w)_0 (`tone_gain`, time
        constant `observer_tone_time`), run on the observer's y_hat. Why not w = (y_hat,
        ydot_hat / omega) itself: the observer's y is a frequency-free model (integrated white
        noise), whose ydot_hat lags a tone (8 degrees at f_tr in the wide configuration), and
        its innovation stays white when the estimated frequency is wrong; the tone filter's
        innovation does not, so nis = the observer's (2 degrees of freedom) + nu^2 / var(y
        error) (1) tells the health monitor, as the law's own filter's does, that the tone at
        the estimated frequency does not explain the motion. On divergence w restarts from
        (y_hat, ydot_hat / omega)."""
        zo = shared.z
        wp = _rotate(ca.vertcat(g["w0"], g["w1"]), c1, s1)
        # after a move the observer's y_hat carries the move's transient: the tone coasts
        coast = g["since"] < self.tone_hold
        nu = ca.if_else(coast, 0.0, zo[4] - wp[0])
        l1, l2 = tone_gain(c1, s1, self.tone_a)
        w = wp + ca.vertcat(l1, l2) * nu
        tol = self.cfg.observer_tone_tolerance
        var = _sel(shared.last, list(self.tone_var)) + tol * tol * ca.sumsqr(wp)
        nis = shared.nis + nu * nu / var
        nis_f, healthy_for, healthy, diverged = self._health(g, nis, shared.plausible)
        direct = ca.vertcat(zo[4], zo[5] * (YD_SCALE / W_SCALE) / omega)
        w = ca.if_else(diverged, direct, w)
        return ca.vertcat(zo[0:4], w), nis_f, healthy_for, healthy

    def _update(self, z, Pm, g, x_meas, p_meas, ref):
        """1. measurement update of the law's own observer (x, p_s deviations from the start-up
        reading, scaled; `kalman.measurement_update`), the innovation filter and the observer's
        health; diverged, the covariance restarts from P0."""
        d = self.d
        zu, Pu, nis, plaus = measurement_update(z, Pm, x_meas, p_meas, ref, d.Rm, d.x_limit,
                                                d.p_limit)
        nis_f, healthy_for, healthy, diverged = self._health(g, nis, plaus)
        return zu, _reset(Pu, diverged), nis_f, healthy_for, healthy

    def _forced(self, omega):
        """3. the one-sample rotation (c1, s1) at omega and every configuration's forced
        response matrix Pi (4 x 2)."""
        d = self.d
        th = omega * d.dt
        th2 = th * th
        c1 = 1 - th2 / 2 * (1 - th2 / 12 * (1 - th2 / 30))
        s1 = th * (1 - th2 / 6 * (1 - th2 / 20 * (1 - th2 / 42)))
        return c1, s1, [self._pi(poly, omega) for poly in self.m.polys]

    def _pi(self, poly: OmegaPoly, omega) -> ca.SX:
        """Pi_c(omega) (4x2, scaled rows) as an SX matrix."""
        Pi = ca.SX(4, 2)
        for i, (re, im) in enumerate(pi_matrix(poly, omega, self.d.row_scale)):
            Pi[i, 0], Pi[i, 1] = re, im
        return Pi

    def _frequency_floor(self, omega, w, target, P_t, Pis):
        """The free energy an error of the estimated frequency fakes: with omega off by the
        relative `frequency_uncertainty` delta the target's forced displacement is off by
        s = (X_t(omega (1 + delta)) - X_t(omega)) w (the x row of Pi_t), a residual no move
        removes: J_f = P_t[x, x] s^2. (X_t's coefficients are selected by the target, then
        evaluated once.)"""
        delta = self.cfg.frequency_uncertainty
        if delta <= 0:
            return 0.0
        n = self.d.n_pipes
        poly = selected_poly(self.m.polys[:n], target, rows=(0,))
        (re, im), = pi_matrix(poly, omega * (1.0 + delta), self.d.row_scale)
        now = _sel(target, Pis[:n])
        s = (re - now[0, 0]) * w[0] + (im - now[0, 1]) * w[1]
        return P_t[0, 0] * s * s

    def _want(self, zu, Pu, Pis, c1, s1, cmd, target, healthy, omega, J_noise=None):
        """(the configuration the law wants, J_stay, [J per configuration]): the predicted free
        energy J of every configuration a horizon after a command would act; a move must gain
        `band` and the noise floor.
        J_noise: the free energy of the observer's state error (default trace(P_t Cov(xi))
        from Pu)."""
        d = self.d
        xi, w = zu[0:4], zu[4:6]
        m = self.m
        P_t = _sel_mat(target, m.P, symmetric=True)
        (cd, sd), (ch, sh) = _rot_pows(c1, s1, (d.delay, d.delay + d.horizon))
        w_d = _rotate(w, cd, sd)
        w_h = _rotate(w, ch, sh)
        # forced responses of every configuration when a command acts, a horizon later
        Pwd = [ca.mtimes(Pi, w_d) for Pi in Pis]
        Pwh = [ca.mtimes(Pi, w_h) for Pi in Pis]
        # the state when a command issued now acts (nothing in flight: the current command),
        # per configuration with its constant (or scheduled) Ed, then the command's
        xi_d = _blend(cmd, [Pwd[k] + ca.mtimes(_const(m.Ed[k]), xi - ca.mtimes(Pis[k], w))
                          for k in range(len(Pis))])
        ref_h = _blend(target, Pwh[:d.n_pipes])
        J = [_quad(P_t, Pwh[k] + ca.mtimes(_const(m.Eh[k]), xi_d - Pwd[k]) - ref_h)
             for k in range(len(Pis))]
        J_stay = _sel(cmd, J)
        best, J_best = 0.0, J[0]
        for k in range(1, len(J)):
            better = J[k] < J_best
            best = ca.if_else(better, float(k), best)
            J_best = ca.if_else(better, J[k], J_best)
        # the scale of "small": the free energy of an x offset as large as the forced response
        x_re = _sel(target, [Pi[0, 0] for Pi in Pis[:d.n_pipes]])
        x_im = _sel(target, [Pi[0, 1] for Pi in Pis[:d.n_pipes]])
        E_f = 0.5 * ca.sumsqr(w) * (x_re * x_re + x_im * x_im) * P_t[0, 0]
        # what the observer cannot resolve: the free energy of its own state error,
        # trace(P_t Cov(xi)); a move must gain more than `significance` times that
        if J_noise is None:
            J_noise = _quad(P_t, None, Pu)
        floor = self.cfg.significance * (J_noise + self._frequency_floor(omega, w, target, P_t,
                                                                         Pis))
        small = J_stay < ca.fmax(self.cfg.free_threshold * E_f, floor)
        gain = J_stay - J_best
        J_d = None
        if self.cfg.away_rule == "braking":  # the free energy when a command would act
            J_d = _quad(P_t, xi_d - _blend(target, Pwd[:d.n_pipes]))
        stay = self._stay_away(J_stay, J_d, cmd, target)
        want_t = ca.if_else(small, target,
                            ca.if_else(ca.logic_and(gain > self.cfg.band * J_stay, gain > floor),
                                       best, stay))
        return ca.if_else(healthy, want_t, target), J_stay, J

    def _timed(self, g, since, want, cmd, target, J, omega):
        """(want, [J of the move to the target, samples waited] next): the move to the target at
        its minimum in time. For `move_timing` after a change of the target, while the estimate
        is within `move_timing_band` of f_tr, a move to the target waits while the free energy
        it would leave (J of the target, a horizon after it would act) still falls from one
        sample to the next, each wait at most half a period of the excitation (a move's J is
        periodic in the phasor's phase with half its period). That is the switch at the phase
        of the cycle that leaves the least free energy, and a brake's end where returning
        leaves the least. Near f_tr both pipes transmit alike, so a wait costs little forced
        response on the wrong pipe; far from it the switch does not wait. (The sample of the
        change compares with the old target's J: it waits.) Measured: docs/laws.md, "The move
        to the target at its minimum in time"."""
        J_move = _sel(target, J)
        d = self.d
        if d.timing <= 0:
            return want, [J_move, g["waited"]]
        # since: samples since the target changed, this sample's (1 at the change)
        falling = ca.logic_or(J_move < g["j_move"], since < 1.5)
        near = ca.fabs(omega - d.omega_tr) < self.cfg.move_timing_band * d.omega_tr
        short = g["waited"] * omega < math.pi / d.dt
        wait = ca.logic_and(ca.logic_and(ca.logic_and(want == target, cmd != target),
                                         ca.logic_and(since <= d.timing, falling)),
                            ca.logic_and(near, short))
        return ca.if_else(wait, cmd, want), [J_move, ca.if_else(wait, g["waited"] + 1.0, 0.0)]

    def _phasor(self, g, z, zu, omega, target, Pis):
        """(the low-passed turn of the phasor's update, the estimate contradicted): the law's
        filter predicts w turned by omega dt (the estimated frequency) and its update turns it
        by the angle the measurements ask for; that correction, low-passed
        (`phasor_check_time`), is the estimate's error: the phasor turns at f_w = f_hat (1 -
        slip / (omega dt)). Contradicted: |slip| > `phasor_check` omega dt; a brake on it would
        remove free energy that is not there; only while the target's forced stroke |X_t| |w|
        is below `phasor_check_stroke` (beyond it the linearisation's error turns the phasor:
        the physical plant's pw_near, docs/laws.md). The angle is the cross product of the
        predicted and the updated w over their mean square (its sine where both are as long).
        Off (0), or sharing the base-motion observer: never contradicted. (An exception where f_w is
        clearly on another configuration's side was measured: no better on the random
        scenarios, 140 instructions and 520 B more: docs/laws.md, "The phasor check".)"""
        tol = self.cfg.phasor_check
        if tol <= 0.0 or self.shared:
            return g["slip"], False
        a, b = z[4:6], zu[4:6]
        e = (a[0] * b[1] - a[1] * b[0]) / ca.fmax(0.5 * (ca.sumsqr(a) + ca.sumsqr(b)), 1e-12)
        slip = g["slip"] + self.d.phasor_alpha * (e - g["slip"])
        # the target's forced stroke |X_t| |w| (mm): beyond `phasor_check_stroke` the
        # linearisation's error turns the phasor as a frequency error would
        n = self.d.n_pipes
        x_re = _sel(target, [Pi[0, 0] for Pi in Pis[:n]])
        x_im = _sel(target, [Pi[0, 1] for Pi in Pis[:n]])
        small = (x_re * x_re + x_im * x_im) * ca.sumsqr(b) < (self.cfg.phasor_check_stroke
                                                              / SCALE[0]) ** 2
        return slip, ca.logic_and(ca.fabs(slip) > tol * omega * self.d.dt, small)

    def _after_step(self, g, f_hat, want, target, contradicted=False):
        """(want, the estimate kept for the next sample, samples since it last stepped): a move
        away from the target waits `estimate_settle` after a step of the estimate (a change
        larger than `estimate_step`, relative, from the previous sample's: a new window).
        Why: Pi(omega) w jumps with omega, and the filter's free response xi - Pi w carries
        the jump until the filter has re-converged; a brake on it removes no free energy and
        starts a transient of its own. Measured on a 6.5 -> 1 Hz down-chirp without damping
        (docs/laws.md, "A step of the estimate"): the brake pairs came at the estimator's
        windows, 0.5 s apart, with J three to ten times the oracle's, and did not lower it.
        Moves to the target do not wait, nor do brakes within `switch_brake_time` of a change
        of the target: a switch leaves real free energy, and damping it is what the law is for
        (without the exception Fig. 8's middle segment 0.49 -> 0.66 mm rms)."""
        f = ca.fmin(ca.fmax(f_hat, 0.0), 1e6)  # NaN -> 0, inf -> 1e6: the state stays finite
        jump = ca.fabs(f - g["f_last"]) > self.cfg.estimate_step * ca.fmax(g["f_last"], 0.05)
        quiet = ca.if_else(jump, 0.0, ca.fmin(g["quiet"] + 1.0, 1e9))
        # within `switch_brake_time` of a change of the target the free response is the
        # switch's own, real: its brakes do not wait (Fig. 8's middle segment)
        free = ca.logic_or(quiet >= self.d.settle, g["paper_since"] < self.d.switch_brake)
        ok = ca.logic_or(want == target, ca.logic_and(free, ca.logic_not(contradicted)))
        return ca.if_else(ok, want, g["cmd"]), f, quiet

    def _guard(self, g, want, x_meas, ref, ready):
        """(want, samples since the stroke guard fired, held): the stroke guard. An LVDT reading
        farther than `stroke_guard` from the start-up reading while the command is not the safe
        pipe (the lowest resonance peak: the narrow pipe, whose free modes decay in about half
        a second) moves to the safe pipe and holds it `stroke_guard_hold`; then the law decides
        again. Why: between the wide pipe's resonance and the narrow one's (2.3-3.2 Hz on the
        paper's rig) a switch leaves free energy in the wide configuration, which has almost no
        damping (zeta 0.001); the estimate read from the LVDT then follows the ringing and the
        observer is declared unhealthy, and the paper law's fallback does not brake. Measured
        (docs/laws.md, "The way back from a brake, and a stroke guard"): tones of 2.4-3 mm at
        2.6-2.9 Hz ran to the end stop. It fires only off the safe pipe, so the narrow pipe's
        own forced response (18.7 mm for a 3 mm tone at 3.2 Hz) cannot hold it there."""
        d = self.d
        if d.guard <= 0.0:
            return want, g["guard"], False
        safe = float(self.paper.safe)
        fire = ca.logic_and(ca.logic_and(ca.fabs(x_meas - ref[0]) > d.guard, g["cmd"] != safe),
                            ready > 0.5)
        since = ca.if_else(fire, 0.0, ca.fmin(g["guard"] + 1.0, 1e9))
        held = since < d.guard_hold
        return ca.if_else(held, safe, want), since, held

    def _stay_away(self, J_stay, J_d, cmd, target):
        """The configuration kept when no move gains: the command, but away from the target only
        while it still removes free energy, J a horizon after a command would act below J when
        it would act (J_d; `away_rule` "braking"). Without it ("until_small") a configuration
        away from the target was kept until its free energy was small or a move gained `band`
        and the floor: at small excitation (Fig. 10(b)'s 0.05 mm) the floor is of the size of
        every J, and the law stayed on the wrong pipe for the rest of the run."""
        if J_d is None:
            return cmd
        return ca.if_else(ca.logic_or(cmd == target, J_stay < J_d), cmd, target)

    def _gate(self, g, want, target, valid, ready, healthy, applied=-1.0, held=False):
        """(the command, [cmd, prev, since, tokens] next, the configuration acting over the next
        sample, away next): whether the move happens (gap, token bucket, a valid estimate; held:
        the stroke guard's move, on any estimate). The command state follows the configuration
        at the valves: the command, or `applied` (a valve mask) where that is a configuration; a
        move there that the law did not command (an override) costs no token, and the gap runs
        from it. away: the valves are off the target by the law's own move (a brake, the
        stroke guard), not by an override."""
        d = self.d
        cmd, since = g["cmd"], g["since"]
        tokens = ca.fmin(g["tokens"] + d.token_rate, d.burst)
        # a move away from the target keeps a token to come back with
        need = ca.if_else(ca.logic_or(want == target, held), 1.0, 2.0)
        free = ca.logic_and(since >= d.gap, tokens >= need)
        # a move on a valid estimate; the way back to the target from the law's own move away
        # from it (a brake, the stroke guard) also on an invalid one: the target is then the
        # paper law's last valid choice, and a brake left standing while the estimate is
        # invalid puts the wrong pipe on the spring (a 2.9 Hz tone of 3 mm on the narrow pipe:
        # 13 mm in 0.6 s). After an override (the firmware's safe valves) the valves wait for a
        # valid estimate: the target may be stale.
        back = ca.logic_and(ca.logic_and(want == target, cmd != target), g["away"] > 0.5)
        ok = ca.logic_and(ca.logic_or(ca.logic_or(valid > 0.5, back), held), ready > 0.5)
        # the fallback to the paper's pipe: also out of the all-shut state before the start-up
        # reading (never left shut on an observer that cannot be trusted)
        shut = cmd >= d.n_pipes
        gate = ca.logic_and(free, ca.if_else(healthy, ok, ca.logic_or(ok, shut)))
        switch = ca.logic_and(gate, want != cmd)
        command = ca.if_else(switch, want, cmd)
        a = applied_config(applied, [c.valves for c in d.configs])
        cmd_n = ca.if_else(a >= 0.0, a, command)  # at the valves (= command unless overridden)
        moved = cmd_n != cmd
        prev_n = ca.if_else(moved, cmd, g["prev"])
        since_n = ca.if_else(moved, 0.0, ca.fmin(since + 1.0, 1e9))
        tokens_n = ca.if_else(ca.logic_and(switch, cmd_n == want), tokens - 1.0, tokens)
        acting = ca.if_else(since_n >= d.delay, cmd_n, prev_n)
        own = ca.logic_and(switch, cmd_n == want)
        away = ca.if_else(moved, ca.if_else(ca.logic_and(own, want != target), 1.0, 0.0),
                          g["away"])
        return command, [cmd_n, prev_n, since_n, tokens_n], acting, away

    def _predict(self, zu, Pu, Pis, c1, s1, applied, omega, g):
        """4. observer prediction to the next sample under the configuration that acts (with
        Eq. (1)'s remainder: `_increment`); the covariance stays the linear filter's."""
        d = self.d
        Pi_a = _blend(applied, Pis)
        Ad_a = _sel_mat(applied, self.m.Ad)
        R = ca.vertcat(ca.horzcat(c1, s1), ca.horzcat(-s1, c1))
        G = ca.mtimes(Pi_a, R) - ca.mtimes(Ad_a, Pi_a)
        F = ca.vertcat(ca.horzcat(Ad_a, G), ca.horzcat(ca.SX(2, 4), R))
        zp = ca.mtimes(F, zu) + self._increment(zu, omega, applied,
                                                g.get("dpa"))
        Pp = propagate(F, Pu, ca.diag(ca.DM(d.Qd)))
        return zp, Pp

    def _predict_state(self, zu, Pis, c1, s1, applied, omega):
        """4'. the state alone to the next sample under the configuration that acts."""
        Pi_a = _sel(applied, Pis)
        Ad_a = _sel_mat(applied, self.m.Ad)
        w = zu[4:6]
        xi = ca.mtimes(Ad_a, zu[0:4] - ca.mtimes(Pi_a, w))
        w_n = _rotate(w, c1, s1)
        return ca.vertcat(xi + ca.mtimes(Pi_a, w_n), w_n) + self._increment(zu, omega, applied)

    def _increment(self, zu, omega, config, dpa=None):
        """What Eq. (1) adds over one sample to the linear step (`control.remainder`; rows of
        xi, w none), with the base motion of the law's phasor: y = w_0, ydot = omega w_1."""
        if self._rem is None:
            return ca.SX.zeros(NZ)
        u = ca.vertcat(zu[4] * W_SCALE, zu[5] * W_SCALE * omega)
        return ca.vertcat(self._rem.step(zu[0:4], u, config, dpa), 0.0, 0.0)

    def step_function(self, name: str = "pneugen_transient_step", applied: bool = False,
                      front=None, lvdt_check: bool = False) -> ca.Function:
        """(state, f_hat, valid, x_meas, p_meas, ref (2), mod2, ready[, update][, applied]) ->
        (state_next, config, diag) as a CasADi SX Function; applied: the valve mask at the
        valves is the last input (`step`; what the C is generated with); front: the board's
        front end (`control.board.BoardFront`) whose observer the law shares: its packed update
        (`BoardFront.pack_update`) is an input, "update" (required when the law shares it);
        lvdt_check: the board's LVDT cross-check (f_lvdt, lvdt_ok) are the last two inputs."""
        X = ca.SX.sym("state", self.layout.size)
        f, v, xm, pm, rd = (ca.SX.sym(n) for n in ("f_hat", "valid", "x_meas", "p_meas", "ready"))
        ref = ca.SX.sym("ref", 2)
        m = ca.SX.sym("mod2", len(self.paper.coefficient_vector()))
        ins, names = [X, f, v, xm, pm, ref, m, rd], ["state", "f_hat", "valid", "x_meas",
                                                     "p_meas", "ref", "mod2", "ready"]
        shared = None
        if front is not None:
            u = ca.SX.sym("update", front.update_size)
            ins, names, shared = ins + [u], names + ["update"], front.unpack_update(u)
        a = ca.SX.sym("applied") if applied else -1.0
        chk = (ca.SX.sym("f_lvdt"), ca.SX.sym("lvdt_ok")) if lvdt_check else None
        outs = ca.cse(list(self.step(*ins[:8], shared=shared, applied=a, lvdt_check=chk)))
        if applied:
            ins, names = ins + [a], names + ["applied"]
        if chk is not None:
            ins, names = ins + list(chk), names + ["f_lvdt", "lvdt_ok"]
        return ca.Function(name, ins, outs, names, ["state_next", "config", "diag"])

    def restrictions(self) -> np.ndarray:
        return np.array([c.C_r for c in self.d.configs])
