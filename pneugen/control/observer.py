"""The base-motion observer: y and ydot reconstructed from what the board measures.

The board reads the LVDT on the sprung mass (x), the spring gauge pressure (p_s) and knows the
valve configuration it commanded; it has no sensor of the base motion y. Fed x, the frequency
estimator follows the free ringing a valve move leaves at the new configuration's natural
frequency. This observer explains that ringing by the rig's own states, so it does not reach the
estimate of y:

- plant: the derived linearisation of Eq. (1), d/dt xi = A_c xi + B_c (y, ydot)
  (`model.numeric.linear_matrices`, xi = (x, v, p_s, p_r)), for the configuration c acting
  (its C_r; switched at every move); with `[estimator] observer_prediction = "nonlinear"`
  (default) the state's prediction adds Eq. (1)'s remainder beyond it (`remainder_step`;
  through a physical line with the line's own flow law), the gain and covariance staying the
  linear filter's;
- base motion: y modelled without any frequency, as integrated white noise (a double
  integrator driven by a white acceleration of spectral density `observer_base_noise`),
  d/dt (y, ydot) = (ydot, w);
- the augmented system z = (xi, y, ydot) is discretised exactly (Van Loan: Ad = exp(Aa dt),
  Qd = int exp(Aa s) Qc exp(Aa s)^T ds), measured through H = rows (x, p_s), and observed by a
  Kalman filter. `[estimator] observer_gain`:
  - "propagated" (default): the covariance is propagated (`kalman.measurement_update`, then
    P+ = Ad_c P Ad_c^T + Qd_c; 28 numbers of state), and `observer_move_uncertainty` can widen
    it at a move;
  - "steady": the steady-state gain K_c of the configuration c the state was last propagated
    under (the discrete Riccati equation per configuration, `steady_filter`, precomputed):
    z_u = z + K_c nu, z+ = Ad_c z_u; nis = nu^T S_c^-1 nu with the steady innovation
    covariance S_c. State: z and c (7 numbers), a quarter of the operations. The propagated
    filter converges to it between moves (its covariance does not depend on the
    measurements; tests/test_observer.py), but not after one: its gain in the ~20 samples
    after a move is neither configuration's, and the re-armed estimator does worse on the
    steady one (docs/laws.md, "Observers": chirp_down), hence the default.
  The steady state per configuration gives the error dynamics (I - K_c H) Ad_c and the
  white-equivalent noise of y_hat at f_tr (`y_noise`), the estimator's noise floor.

Between moves the map y -> y_hat is (after the covariance settles) linear and time invariant,
so a tone in y is a tone of the same frequency in y_hat, and the free response of the plant is
an error the filter's own dynamics remove. y_hat (in metres, the LVDT's units) feeds the
windowed algebraic estimator through `estimators.excitation.MoveAwareEstimator` (re-armed at
moves), whose validity flag is the estimate's; `control.board` composes them.

The step is CasADi SX (two pieces: the measurement update before the estimator, the prediction
once the acting configuration is known); every matrix comes from the model file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla

from ..config.estimator import EstimatorConfig
from ..model import numeric as N
from ..model.rigfile import Rig
from typing import NamedTuple

from .kalman import (P0, SCALE, W_SCALE, YD_SCALE, measurement_update, measurement_variances,
                     propagate, riccati, steady_update)
from . import schedule as SC
from .remainder import Remainder, config_line_laws, hold_integral
from .select import _sel_mat

NZO = 6  # observer state: xi (4, scaled) + y (mm) + ydot (cm/s)
DESIGN_SHIFT = 1e-3  # 1/s: the Riccati equation is solved for Aa - shift I (marginal modes)


@dataclass(frozen=True)
class ObserverDesign:
    """Every number of the base-motion observer, computed from the model file."""

    restrictions: tuple  # C_r per configuration (the law's configuration indices)
    dt: float
    Ad: tuple  # per configuration, 6x6 (scaled)
    Qd: tuple  # per configuration, 6x6 process noise per sample
    Rm: np.ndarray  # measurement noise variances (2): x (mm^2), p_s (kPa^2)
    move_uncertainty: float  # std of p_r after a move, per kPa of p_s - p_r
    y_noise: tuple  # per configuration: white-equivalent variance of y_hat's error (m^2)
    x_limit: float  # plausible |LVDT deviation| (m)
    p_limit: float  # plausible |pressure deviation| (Pa)
    gain: str = "steady"  # [estimator] observer_gain
    K: tuple = ()  # per configuration: the steady-state gain (6x2)
    S_inv: tuple = ()  # per configuration: the steady innovation covariance's inverse (2x2)
    P_post: tuple = ()  # per configuration: the steady covariance after the update (6x6)
    schedule: "LineSchedule | None" = None  # the lines' describing-function restrictions
    prediction: str = "linear"  # [estimator] observer_prediction
    Gamma: tuple = ()  # "nonlinear": per configuration, int_0^dt e^(Aa s) ds, columns v, p_s, p_r


@dataclass(frozen=True)
class LineSchedule:
    """`[estimator] observer_line_model = "describing"` on a rig with a nonlinear (physical)
    line: the restriction of configuration k's line is its describing-function equivalent
    C_eq(dp_hat) (`model.describing`, the line law dp = R_l Q + R_q Q|Q| at the static
    pressure) at the estimated amplitude dp_hat of p_s - p_r, and Ad, Qd follow it.

    dp_hat = (pi / 2) times the low-pass (time constant `observer_describing_time`) of
    |p_s - p_r| of the updated state (over several periods the tone's amplitude, the mean of
    |sin| being 2 / pi; with the short default, within the cycle: `control.schedule`); the
    matrices are tabulated per configuration on a grid uniform in u = (dp_hat / dp_max)^(1/4)
    (C_eq changes fastest at small dp_hat; two square roots on the target) and interpolated
    linearly, configuration c's
    segment after c - 1's on one axis x = u + c (1 + h) (one table, as the law's gain table).
    A configuration without a nonlinear line (all shut, a laminar pipe) has constant rows."""

    laws: tuple  # per configuration: model.describing.LineLaw, or None (no line / laminar)
    dp_max: float  # Pa: the pressure difference of u = 1 (the static absolute pressure)
    alpha: float  # low-pass coefficient per sample
    points: int
    entries: tuple  # (i, j) of the Ad entries that vary, then of Qd's (upper triangle)
    n_ad: int  # how many of `entries` are Ad's
    values: np.ndarray  # (len(entries), points x configurations)

    def restriction(self, k: int, u: float) -> float:
        law = self.laws[k]
        return float(law.C_eq(SC.dp_at(u, self.dp_max))) if law is not None else math.nan


def augmented(rig: Rig, C_r: float) -> np.ndarray:
    """Aa (6x6, scaled): the linearised rig driven by (y, ydot), y integrated white noise."""
    A, B = N.linear_matrices(rig, C_r)
    T = np.diag(SCALE)
    Ti = np.diag(1.0 / SCALE)
    Aa = np.zeros((NZO, NZO))
    Aa[:4, :4] = Ti @ A @ T
    Aa[:4, 4:] = Ti @ B @ np.diag([W_SCALE, YD_SCALE])
    Aa[4, 5] = YD_SCALE / W_SCALE  # d/dt y (mm) = ydot (cm/s) * 10
    return Aa


VAN_LOAN_MAX = 20.0  # ||Aa||_1 dt above which van_loan halves its step (a stiff line)


def van_loan(Aa: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Qd) of d/dt z = Aa z + white noise of intensity Qc, sampled every dt (Van Loan's
    block exponential). Its block holds e^(-Aa dt), which overflows for a stiff line (a
    laminar C_r of 1e-2: a pressure mode of -6.5e6 1/s); past VAN_LOAN_MAX it is taken at
    h = dt / 2^m with ||Aa|| h <= 1 and doubled m times, Ad(2h) = Ad(h)^2, Qd(2h) = Qd(h) +
    Ad(h) Qd(h) Ad(h)^T (exact)."""
    nrm = float(np.linalg.norm(Aa, 1)) * dt
    m = int(math.ceil(math.log2(nrm))) if nrm > VAN_LOAN_MAX else 0
    h = dt / 2**m
    n = Aa.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -Aa
    M[:n, n:] = Qc
    M[n:, n:] = Aa.T
    E = sla.expm(M * h)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    for _ in range(m):
        Qd = Qd + Ad @ Qd @ Ad.T
        Ad = Ad @ Ad
    return Ad, Qd


def _schedule(rig: Rig, restrictions, cfg: EstimatorConfig, Qc: np.ndarray, dt: float
              ) -> tuple[LineSchedule | None, list]:
    """(the schedule or None, the restriction of each configuration at dp_hat = 0: a
    nonlinear line's 1 / R_l). No schedule with `observer_line_model = "small_signal"` or the
    steady gain (a gain per configuration)."""
    laws = config_line_laws(rig, restrictions)
    if laws is None:
        return None, [float(c) for c in restrictions]
    small = [laws[k].small_signal if laws[k] else float(c) for k, c in enumerate(restrictions)]
    if cfg.observer_line_model != "describing" or cfg.observer_gain != "propagated":
        return None, small
    u, dp_max = SC.grid(), SC.dp_max(rig)
    mats = []
    for k, c in enumerate(restrictions):
        cs = [float(laws[k].C_eq(SC.dp_at(v, dp_max))) if laws[k] else float(c) for v in u]
        mats.append([van_loan(augmented(rig, ck), Qc, dt) for ck in cs])
    flat = [(Ad, Qd) for per in mats for Ad, Qd in per]
    ad = [(i, j) for i in range(NZO) for j in range(NZO)
          if np.ptp([A[i, j] for A, _ in flat]) > 0]
    qd = [(i, j) for i, j in _tri() if np.ptp([Q[i, j] for _, Q in flat]) > 0]
    vals = np.array([[A[i, j] for i, j in ad] + [Q[i, j] for i, j in qd] for A, Q in flat]).T
    sch = LineSchedule(laws, dp_max, SC.alpha(dt, cfg.observer_describing_time), len(u),
                       tuple(ad + qd), len(ad), vals)
    return sch, small


def design(rig: Rig, restrictions, cfg: EstimatorConfig | None = None,
           sample_rate: float | None = None) -> ObserverDesign:
    """The observer of `rig` for the configurations with restrictions C_r (one per index); a
    nonlinear line is modelled by its describing function (`LineSchedule`), its steady
    numbers (gain, noise floor) at dp_hat = 0."""
    cfg = cfg or rig.file.estimator
    fs = float(sample_rate or cfg.sample_rate)
    dt = 1.0 / fs
    sens = rig.file.sensors
    qm = cfg.observer_model_noise
    Qc = np.diag([qm, qm, qm, qm, 0.0, cfg.observer_base_noise / YD_SCALE**2])
    schedule, restrictions = _schedule(rig, restrictions, cfg, Qc, dt)
    Ads, Qds = zip(*(van_loan(augmented(rig, float(c)), Qc, dt) for c in restrictions))
    d = ObserverDesign(tuple(float(c) for c in restrictions), dt, Ads, Qds,
                       np.array(measurement_variances(sens)), cfg.observer_move_uncertainty,
                       (), sens.lvdt_range, sens.pressure_range, cfg.observer_gain)
    w_tr = math.sqrt(N.value(rig, "omega_tr_sq"))  # where the valve decision is made
    K, S_inv, P_post = zip(*(steady_filter(d, k)[0:3] for k in range(len(Ads))))
    d = dataclasses.replace(d, K=K, S_inv=S_inv, P_post=P_post, schedule=schedule,
                            prediction=cfg.observer_prediction,
                            Gamma=tuple(hold_integral(augmented(rig, float(c)), dt)[:, 1:4]
                                        for c in restrictions))
    return dataclasses.replace(d, y_noise=tuple(y_noise(d, k, w_tr) for k in range(len(Ads))))


def y_noise(d: ObserverDesign, k: int, omega: float) -> float:
    """The white-equivalent variance (m^2 per sample) of y_hat's error in configuration k at
    the angular frequency omega: its spectral density there,
    S = [(e^{i omega dt} I - F)^-1 Sigma (e^{i omega dt} I - F)^-H]_yy, with the steady-state
    filter's error dynamics F = (I - K H) Ad and its driving covariance
    Sigma = (I - K H) Qd (I - K H)^T + K R K^T. The windowed estimator's kernels are narrow-band
    around the tone, so this, not the per-sample variance, is the noise its SNR test must see."""
    H = np.zeros((2, NZO))
    H[0, 0] = H[1, 2] = 1.0
    K = steady_gain(d, k)
    G = np.eye(NZO) - K @ H
    F = G @ d.Ad[k]
    Sig = G @ d.Qd[k] @ G.T + K @ np.diag(d.Rm) @ K.T
    M = np.linalg.inv(np.exp(1j * omega * d.dt) * np.eye(NZO) - F)
    return float(np.real(M @ Sig @ M.conj().T)[4, 4]) * W_SCALE**2


def steady_filter(d: ObserverDesign, k: int):
    """(K (6x2), S^-1 (2x2), P_post (6x6), P_prior (6x6)): the steady state of the Kalman
    filter of configuration k, propagated under Ad_k: the discrete Riccati equation (solved for
    Aa - DESIGN_SHIFT I: the all-shut configuration's p_r is unobservable)."""
    H = np.zeros((2, NZO))
    H[0, 0] = H[1, 2] = 1.0
    Ad = d.Ad[k] * math.exp(-DESIGN_SHIFT * d.dt)
    R = np.diag(d.Rm)
    P = riccati(Ad, H, d.Qd[k], R)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    Pu = (np.eye(NZO) - K @ H) @ P
    return K, np.linalg.inv(S), 0.5 * (Pu + Pu.T), P


def steady_gain(d: ObserverDesign, k: int) -> np.ndarray:
    """The steady-state Kalman gain (6x2) of configuration k (`steady_filter`)."""
    return steady_filter(d, k)[0]


def _tri():
    return [(i, j) for i in range(NZO) for j in range(i, NZO)]


def unpack_cov(flat) -> ca.SX:
    """The symmetric 6x6 covariance from its upper triangle (row by row)."""
    P = ca.SX(NZO, NZO)
    for k, (i, j) in enumerate(_tri()):
        P[i, j] = flat[k]
        P[j, i] = flat[k]
    return P


class ObserverUpdate(NamedTuple):
    """What the measurement update hands on (to `predict`, and to a law that shares the
    observer, `transient.shared_update`)."""

    z: object  # z_u (SX, 6): xi (scaled), y (mm), ydot (cm/s) after the update
    P: object  # its covariance (SX 6x6; "propagated"), or None ("steady": `P_steady`)
    last: object  # the configuration the state was last propagated under (SX)
    nis: object  # normalised innovation squared of this sample (SX; 0 if implausible)
    plausible: object  # the sample was used (SX)
    P_steady: tuple = ()  # "steady": per configuration, the constant covariance after the update
    dpa: object = None  # with a LineSchedule: the low-passed |p_s - p_r| (Pa) after the update


class BaseMotionObserver:
    """The observer for one rig and one set of configurations (the law's): a Kalman filter of
    z = (xi, y, ydot), with the steady-state gain of the configuration acting (state: z, the
    configuration last propagated: 7 numbers) or its covariance propagated (21 more), per
    `[estimator] observer_gain`."""

    def __init__(self, rig: Rig, restrictions, cfg: EstimatorConfig | None = None,
                 sample_rate: float | None = None, initial_config: int = 0):
        self.d = design(rig, restrictions, cfg, sample_rate)
        self.initial_config = int(initial_config)
        cfg = cfg or rig.file.estimator
        self._rem = (Remainder(rig, self.d.restrictions, self.d.Gamma, cfg.f_max,
                               self.d.p_limit, self.d.schedule is not None)
                     if self.d.prediction == "nonlinear" else None)

    @property
    def steady(self) -> bool:
        return self.d.gain == "steady"

    @property
    def size(self) -> int:
        # z, (its covariance,) (the low-passed |p_s - p_r|,) the configuration last propagated
        return (NZO + (0 if self.steady else len(_tri())) + (self.d.schedule is not None)
                + 1)

    def initial_state(self) -> list[float]:
        cov = [] if self.steady else [float(P0[i]) if i == j else 0.0 for i, j in _tri()]
        dpa = [] if self.d.schedule is None else [0.0]
        return [0.0] * NZO + cov + dpa + [float(self.initial_config)]

    def update(self, X, x_meas, p_meas, ref):
        """Measurement update (SX): (ObserverUpdate, y_hat (m), ydot_hat (m/s)). x_meas: LVDT
        (m), p_meas: spring gauge pressure (Pa), ref: (x, p) of the start-up reading."""
        d = self.d
        last = X[-1]
        if self.steady:
            K = _sel_mat(last, d.K)
            S_inv = _sel_mat(last, d.S_inv, symmetric=True)
            zu, nis, plaus = steady_update(X[0:NZO], x_meas, p_meas, ref, K, S_inv, d.x_limit,
                                           d.p_limit)
            upd = ObserverUpdate(zu, None, last, nis, plaus, d.P_post)
        else:
            z, P = X[0:NZO], unpack_cov(X[NZO:NZO + len(_tri())])
            zu, Pu, nis, plaus = measurement_update(z, P, x_meas, p_meas, ref, d.Rm, d.x_limit,
                                                    d.p_limit)
            upd = ObserverUpdate(zu, Pu, last, nis, plaus)
            sch = d.schedule
            if sch is not None:
                dpa = X[NZO + len(_tri())]
                dpa_n = SC.low_pass(dpa, zu[2] * SCALE[2], zu[3] * SCALE[2], sch.alpha)
                upd = upd._replace(dpa=ca.if_else(plaus, dpa_n, dpa))
        return upd, zu[4] * W_SCALE, zu[5] * YD_SCALE

    def scheduled(self, config, dpa):
        """(Ad, Qd) of `config` (SX) at the low-passed |p_s - p_r| dpa (Pa): the
        LineSchedule's tables interpolated at u = (dp_hat / dp_max)^(1/4), dp_hat =
        (pi / 2) dpa; the entries that do not vary are the constants of configuration 0."""
        d, sch = self.d, self.d.schedule
        if getattr(self, "_table", None) is None:
            self._table = SC.table("pneugen_line_schedule", sch.values, sch.points, len(d.Ad))
        v = self._table(SC.at(SC.coordinate(dpa, sch.dp_max), config, sch.points))
        Ad, Qd = ca.SX(ca.DM(d.Ad[0])), ca.SX(ca.DM(d.Qd[0]))
        for n, (i, j) in enumerate(sch.entries):
            if n < sch.n_ad:
                Ad[i, j] = v[n]
            else:
                Qd[i, j] = Qd[j, i] = v[n]
        return Ad, Qd

    def predict(self, upd, config):
        """The next state (SX): z (and P) propagated one sample under `config` (the acting one).
        "propagated": at a move the linearised pressure equalisation is not trusted: p_r's
        variance grows by (move_uncertainty (p_s - p_r))^2."""
        zu, Pu, last = upd[:3]
        if self.d.schedule is not None:
            F, Qd = self.scheduled(config, upd.dpa)
        else:
            F = _sel_mat(config, self.d.Ad)
        zp = ca.mtimes(F, zu) + self.remainder_step(zu, config, upd.dpa)
        if Pu is None:
            return ca.vertcat(zp, config)
        if self.d.schedule is None:
            Qd = _sel_mat(config, self.d.Qd, symmetric=True)
        moved = config != last
        dp = self.d.move_uncertainty * (zu[2] - zu[3])
        Pm = ca.SX(Pu)
        Pm[3, 3] = Pu[3, 3] + ca.if_else(moved, dp * dp, 0.0)
        Pp = propagate(F, Pm, Qd)
        dpa = [] if self.d.schedule is None else [upd.dpa]
        return ca.vertcat(zp, *[Pp[i, j] for i, j in _tri()], *dpa, config)

    def remainder_step(self, zu, config, dpa=None):
        """"nonlinear" prediction: Gamma_c g(zu) (SX, scaled), what Eq. (1) adds over one
        sample to the linear step F zu (`control.remainder.Remainder`, with the observer's own
        (y_hat, ydot_hat)); the prediction is z+ = F z_u + Gamma_c g(z_u), the covariance
        staying the linear one (F P F^T + Q).
        - A laminar configuration: `model.plant.remainder_function` at its C_r.
        - A physical line's: `line_remainder_function`, the line's own quasi-static flow q =
          p_mean Q(dp) (the line law's secant, `model.describing.line_secant`, times
          `remainder.secant_ratio`) beyond the linear model the filter's F has: the
          describing-function restriction at dpa (the schedule's low-passed |p_s - p_r|), or
          the small-signal one without a schedule. The prediction is then the line's law
          whatever the schedule's amplitude (which sets the gain); near the wide line's
          resonance, where y_hat is a small difference of large terms, the fit's few per cent
          had left y_hat 72 % off (docs/laws.md).
        "linear": 0."""
        if self._rem is None:
            return ca.SX.zeros(NZO)
        u = ca.vertcat(zu[4] * W_SCALE, zu[5] * YD_SCALE)
        return self._rem.step(zu[0:4], u, config, dpa)

    def step_function(self, name: str = "pneugen_observer_step") -> ca.Function:
        """(state, x_meas, p_meas, ref, config) -> (state_next, y_hat, ydot_hat)."""
        X = ca.SX.sym("state", self.size)
        xm, pm, c = ca.SX.sym("x_meas"), ca.SX.sym("p_meas"), ca.SX.sym("config")
        ref = ca.SX.sym("ref", 2)
        upd, yh, ydh = self.update(X, xm, pm, ref)
        return ca.Function(name, [X, xm, pm, ref, c], [self.predict(upd, c), yh, ydh],
                           ["state", "x_meas", "p_meas", "ref", "config"],
                           ["state_next", "y_hat", "ydot_hat"])

    def run(self, x_meas, p_meas, ref, config) -> tuple[np.ndarray, np.ndarray]:
        """(y_hat, ydot_hat) over recorded samples (numpy arrays; config per sample: the
        configuration acting from that sample on)."""
        f = self.step_function().mapaccum(len(x_meas))
        _, yh, ydh = f(self.initial_state(), np.asarray(x_meas)[None, :],
                       np.asarray(p_meas)[None, :], ca.repmat(ca.DM(list(ref)), 1, len(x_meas)),
                       np.asarray(config, float)[None, :])
        return np.array(yh).ravel(), np.array(ydh).ravel()
