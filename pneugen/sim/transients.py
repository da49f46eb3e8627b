"""Switching transients (Sec. 6): Eq. (20)-(21) against the nonlinear simulation, and Table 2.

After a switch at t_s to the configuration with transmissibility G = N/D, the linear response is
x(t) = x_ss(t) + x_t(t - t_s) (Eq. 21): x_ss the new configuration's (quasi-)steady response to
the excitation, x_t the free response of D(d/dt) x_t = 0 from the deviations at the switch,
e0 = x - x_ss, e0', e0'' (Eq. 20 with the third initial condition; the print keeps two, which
assumes no pressure difference across the pipe at the switch).

Delay (Table 2): the time from the switch until the deviation from the new steady response,
|x - x_ss|, stays below 5 % of the new steady amplitude for the rest of the run. When it does
not within the run, the linear model's slowest free mode gives the estimate
t = ln(|e|_0 / (0.05 A_ss)) / (zeta omega_n).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..model import numeric as N
from ..model import symbols as S
from ..model import transient as TR
from ..model.derivation import derive
from ..model.rigfile import Rig
from .excitation import ExcitationSeries
from .loop import LoopResult
from .plant import plant

THRESHOLD = 0.05


def quasi_steady(rig: Rig, C_r: float, ex: ExcitationSeries, n: int | None = None):
    """x_ss, v_ss, a_ss: the steady response of restriction C_r to the excitation, sample by
    sample at its instantaneous frequency and amplitude (exact for tones, quasi-static for a
    slow chirp): y = A sin(phi) -> x_ss = |T| A sin(phi + arg T)."""
    n = n or len(ex.t)
    f = ex.f_true[:n]
    w = 2 * math.pi * f
    y, yd = ex.y[:n], ex.yd[:n]
    A = np.sqrt(y**2 + (yd / w) ** 2)
    phi = np.arctan2(y, yd / w)
    T = N.frequency_response(rig, "transmissibility", C_r, w)
    ph = phi + np.angle(T)
    x = np.abs(T) * A * np.sin(ph)
    v = np.abs(T) * A * w * np.cos(ph)
    a = -np.abs(T) * A * w**2 * np.sin(ph)
    return x, v, a, np.abs(T) * A


def acceleration(rig: Rig, states: np.ndarray, y: np.ndarray, yd: np.ndarray, C_r: np.ndarray):
    """x'' from the state (the pressures carry it), by the plant's right-hand side."""
    f = plant(rig, 1e-3).rhs
    out = np.array(f.map(len(y))(states.T, np.vstack([y, yd]), C_r[None, :]))
    return out[1]


@dataclass
class Transient:
    label: str
    t_switch: float
    C_new: float
    delay: float  # s (nan: not within the run; see delay_model)
    delay_model: float  # s, from the slowest free mode of the linear model
    within_run: bool
    amplitude_ss: float  # m, new steady amplitude at the switch
    t: np.ndarray
    x_sim: np.ndarray
    x_eq20: np.ndarray  # linear prediction, three initial conditions
    x_eq20_printed: np.ndarray  # linear prediction with the print's two
    x_ss: np.ndarray


def _slowest_mode(rig: Rig, C_r: float) -> tuple[float, float]:
    poles = N.state_space(rig, C_r).poles()
    osc = [p for p in poles if abs(p.imag) > 1e-6]
    p = max(osc, key=lambda q: q.real) if osc else max(poles, key=lambda q: q.real)
    wn = abs(p)
    return -p.real / wn if wn > 0 else 0.0, wn


def _free_response(G: sp.Expr, rig: Rig, C_r: float, e0, e1, e2, t: np.ndarray,
                   printed: bool = False) -> np.ndarray:
    """x_t(t) from Eq. (20) (inverse Laplace by python-control's impulse response)."""
    import control  # heavy (scipy.signal): loaded on first use

    vals = rig.values(C_r)
    Gn = G.subs(vals)
    a, _ = TR.ode_coefficients(Gn)
    a = [float(c) for c in a]
    if printed:  # the print keeps x0, x0' and implies x0'' = -(K_S/M) x0 (y0 = 0)
        e2 = -a[1] * e0
    num = TR.laplace_ic_terms(a, [e0, e1, e2])
    num_c = [float(c) for c in sp.Poly(sp.expand(num), S.s).all_coeffs()]
    den_c = list(reversed(a))

    sys = control.tf(num_c, den_c)
    _, yout = control.impulse_response(sys, T=t)
    return np.asarray(yout).ravel()


def analyse_switch(rig: Rig, ex: ExcitationSeries, run: LoopResult, t_switch: float,
                   label: str) -> Transient:
    """Simulated response vs Eq. (20)-(21) after the switch at t_switch (nearest sample)."""
    k = int(np.searchsorted(run.t, t_switch))
    k = min(k, len(run.t) - 2)
    C_new = float(run.C_r[k + 1])
    n = len(run.t)
    x_ss, v_ss, a_ss, amp = quasi_steady(rig, C_new, ex, n)
    st = run.states()
    acc = acceleration(rig, st[k:k + 1], run.y[k:k + 1], ex.yd[k:k + 1], np.array([C_new]))[0]
    e0, e1, e2 = st[k, 0] - x_ss[k], st[k, 1] - v_ss[k], acc - a_ss[k]
    tt = run.t[k:] - run.t[k]
    G = derive().transmissibility
    xt = _free_response(G, rig, C_new, e0, e1, e2, tt)
    xt_p = _free_response(G, rig, C_new, e0, e1, e2, tt, printed=True)
    dev = np.abs(run.x[k:] - x_ss[k:])
    thr = THRESHOLD * amp[k]
    bad = np.flatnonzero(dev > thr)
    within = bad.size == 0 or bad[-1] < len(dev) - 1 - int(2.0 / (run.t[1] - run.t[0]))
    delay = float(tt[bad[-1] + 1]) if bad.size and within else (0.0 if not bad.size else math.nan)
    zeta, wn = _slowest_mode(rig, C_new)
    e_amp = math.hypot(e0, e1 / wn) if wn > 0 else abs(e0)
    delay_model = (math.log(max(e_amp / thr, 1.0)) / (zeta * wn)) if zeta * wn > 0 else math.inf
    return Transient(label, float(run.t[k]), C_new, delay, delay_model, within, float(amp[k]),
                     tt, run.x[k:], x_ss[k:] + xt, x_ss[k:] + xt_p, x_ss[k:])


# the paper's Table 2: (transient, method) -> delay in s
PAPER_TABLE2 = [
    ("narrow -> wide, harmonic at f_n of narrow (Fig. 10a)", 0.98, 0.87),
    ("wide -> narrow, harmonic at f_n of wide (Fig. 10b)", 0.89, 0.82),
    ("narrow -> wide, chirp (Fig. 9)", 1.14, 1.07),
    ("narrow -> wide, piecewise (Fig. 8)", 0.67, 0.75),
    ("wide -> narrow, piecewise (Fig. 8)", 0.48, 0.43),
]
