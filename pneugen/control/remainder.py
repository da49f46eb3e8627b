"""Eq. (1)'s remainder beyond a filter's linear model, held over one sample: the "nonlinear"
prediction both Kalman filters of the board can make (the base-motion observer's,
`[estimator] observer_prediction`; the transient law's own, `[controller] observer_prediction`).

A filter predicts z+ = F z_u with the linearised rig. The rig is Eq. (1): the gas law, the
effective area and volume at the spring's deflection, and a line whose flow is Eq. (2) (laminar)
or a physical line's own law. What Eq. (1) adds over one sample is Gamma_c g(xi_u), with g the
remainder beyond the linear model (`model.plant.remainder_function`, or through a physical line
`model.plant.line_remainder_function` with the line's quasi-static flow) and Gamma_c =
int_0^dt e^(A_c s) ds (`hold_integral`: exponential Euler, exact for the linear part, a stiff
line included; first order in the remainder, which is second order in the deviation).
`Remainder.step` is that increment for a filter's scaled state and its estimate of the base
motion (y, ydot); the filters differ only in where their (y, ydot) comes from and in the rows of
their Gamma. At the bottom of `control` with `kalman` and `select`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.linalg as sla

from ..model import numeric as N
from ..model.describing import line_laws, line_volume_flow
from ..model.plant import line_remainder_function, remainder_function
from ..model.rigfile import Rig
from . import schedule as SC
from .kalman import SCALE
from .select import _pick, _sel_mat

SECANT_POINTS = 48  # the grid of `secant_ratio` (uniform in (|dp| / dp_max)^(1/4))
SECANT_DP_MIN = 0.01  # Pa: the grid's first point (the laminar limit)


def hold_integral(Aa: np.ndarray, dt: float) -> np.ndarray:
    """Gamma = int_0^dt e^(Aa s) ds: a constant input's effect over one sample (the block
    exponential of [[Aa, I], [0, 0]]; exact for a stiff line, whose e^(Aa dt) is small)."""
    n = Aa.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = Aa
    M[:n, n:] = np.eye(n)
    return sla.expm(M * dt)[:n, n:]


def rig_gamma(rig: Rig, C_r: float, dt: float) -> np.ndarray:
    """Gamma (4x3, scaled: `kalman.SCALE`) of the rig's own states xi = (x, v, p_s, p_r) at the
    restriction C_r, columns the remainder's rows v, p_s, p_r (x' has none)."""
    A, _ = N.linear_matrices(rig, C_r)
    As = np.diag(1.0 / SCALE) @ A @ np.diag(SCALE)
    return hold_integral(As, dt)[:, 1:4]


def config_line_laws(rig: Rig, restrictions) -> tuple | None:
    """Per configuration the nonlinear line's LineLaw (configuration k < number of pipes is
    pipe k alone), None elsewhere; None overall when every line is laminar."""
    laws = line_laws(rig)
    out = [laws[k] if k < len(laws) and laws[k].nonlinear and c > 0 else None
           for k, c in enumerate(restrictions)]
    return tuple(out) if any(out) else None


def secant_ratio(rig: Rig, k: int, law) -> ca.Function:
    """u -> the physical line k's own secant Q / dp (`model.flow`, through the valve and the
    pipe, at the laws' mean pressure) over the line law's (`LineLaw.secant`), tabulated at
    |dp| = u^4 dp_max on a uniform grid of u (as `control.schedule`'s; the first point at
    SECANT_DP_MIN, the laminar limit) and interpolated linearly. The two-parameter fit alone
    is off by up to 22.5 % (narrow) and 19.5 % (wide) on the physical rig; the law times
    this ratio is the line's own flow within 0.9 / 2.3 % from 1 Pa to 300 kPa (tested)."""
    f = rig.file.rig
    u = SC.grid(SECANT_POINTS)
    dp = np.maximum(SC.dp_at(u, SC.dp_max(rig)), SECANT_DP_MIN)
    q = line_volume_flow(rig.pipes[k].connection, SC.dp_max(rig), f.air_viscosity,
                         f.temperature, dp)
    d = ca.SX.sym("dp")
    law_q = ca.Function("law", [d], [law.secant(d) * d]).map(len(dp))
    ratio = q / np.array(law_q(dp)).ravel()
    return ca.interpolant(f"pneugen_secant_ratio_{k}", "linear", [u], ratio,
                          {"lookup_mode": ["exact"]})


def _clamp(v, lo: float, hi: float):
    return ca.fmin(ca.fmax(v, lo), hi)


class Remainder:
    """Gamma_c g over one sample for one filter (module doc). restrictions: the filter's
    restriction per configuration (a physical line's small-signal 1 / R_l); gammas: its Gamma
    per configuration (n x 3, scaled; n = the filter's state rows the increment adds to);
    f_max: the estimator's highest frequency (Hz); p_limit: the pressure sensor's range (Pa);
    scheduled: the filter's linear model of a physical line is the describing function at the
    low-passed |p_s - p_r| (`control.schedule`; else its small-signal restriction);
    lines_only: the physical lines' remainder alone (a laminar configuration adds nothing)."""

    def __init__(self, rig: Rig, restrictions, gammas, f_max: float, p_limit: float,
                 scheduled: bool, lines_only: bool = False):
        self.restrictions = tuple(float(c) for c in restrictions)
        self._gammas = tuple(gammas)
        laws = config_line_laws(rig, self.restrictions) or ()
        # per configuration the physical line's law (its remainder: `line_remainder_function`)
        self._laws = tuple(laws[k] if k < len(laws) else None
                           for k in range(len(self.restrictions)))
        self._g = None if lines_only else remainder_function(rig)
        self._g_line = line_remainder_function(rig) if any(self._laws) else None
        self._p_line = SC.dp_max(rig)  # the line laws' mean pressure (`line_laws`)
        self._ratio = {k: secant_ratio(rig, k, law) for k, law in enumerate(self._laws)
                       if law is not None}
        # Eq. (2)'s remainder: a physical line's configuration has its own instead
        self.remainder_C = tuple(0.0 if law is not None else c
                                 for law, c in zip(self._laws, self.restrictions))
        self._scheduled = bool(scheduled)
        ch = rig.characteristic
        self._deflection = (ch.z_min - rig.z0, ch.z_max - rig.z0)
        self._rate = 2.0 * math.pi * f_max * (ch.z_max - ch.z_min)
        self._p_limit = float(p_limit)

    @property
    def active(self) -> bool:
        """Whether the increment can be nonzero (lines_only on an all-laminar rig: never)."""
        return self._g is not None or self._g_line is not None

    def step(self, xi_s, u, config, dpa=None):
        """Gamma_config g (SX, scaled rows of the filter's Gamma). xi_s: the updated estimate
        of (x, v, p_s, p_r), scaled; u: the filter's (y, ydot) (m, m/s); dpa: the low-passed
        |p_s - p_r| of a scheduled filter (Pa). The deflection x - y is taken within the
        characteristic's valid range (beyond it the rig is on a stop, which the remainder does
        not model, and a polynomial characteristic's remainder grows without bound), its rate
        within what a tone at f_max over that range has, the pressure deviations within the
        sensor's range: a quadratic remainder of unbounded states would grow each sample until
        float32 overflows (the fuzzer's hostile input found it); bounded, the step is the
        stable linear one plus a bounded input."""
        (lo, hi), rate, p = self._deflection, self._rate, self._p_limit
        dz = _clamp(xi_s[0] * SCALE[0] - u[0], lo, hi)  # on the valid range's ends
        dzd = _clamp(xi_s[1] * SCALE[1] - u[1], -rate, rate)
        dxi = ca.vertcat(u[0] + dz, u[1] + dzd, _clamp(xi_s[2] * SCALE[2], -p, p),
                         _clamp(xi_s[3] * SCALE[3], -p, p))
        g = (self._g(dxi, u, _pick(config, self.remainder_C)) if self._g is not None
             else ca.SX.zeros(4))
        for k, law in enumerate(self._laws):
            if law is not None:
                g = ca.if_else(config == k, self._line_step(k, law, dxi, u, dpa), g)
        gs = ca.vertcat(*[g[i] / SCALE[i] for i in range(1, 4)])
        return ca.mtimes(_sel_mat(config, self._gammas), gs)

    def _line_step(self, k: int, law, dxi, u, dpa):
        """The remainder of configuration k's physical line: its flow q = p_mean Q(p_r - p_s)
        (the law's secant times `secant_ratio`), against the restriction of the filter's
        model (the describing function at dpa, or the small-signal one)."""
        dp = dxi[3] - dxi[2]  # reservoir to spring
        at = SC.coordinate(ca.fabs(dp) / (0.5 * math.pi), self._p_line)  # of |dp| itself
        q = self._p_line * law.secant(ca.fabs(dp)) * self._ratio[k](at) * dp
        if self._scheduled and dpa is not None:
            C = law.C_eq(ca.fmin(0.5 * math.pi * dpa, self._p_line))
        else:
            C = self.restrictions[k]  # the small-signal restriction
        return self._g_line(dxi, u, q, C)
