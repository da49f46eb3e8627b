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


def slowest_mode(rig: Rig, C_r: float) -> tuple[float, float]:
    """(zeta, omega_n) of the linear model's least damped oscillating mode with C_r open."""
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
    zeta, wn = slowest_mode(rig, C_new)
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


# ------------------------------------------------------- delays measured on the simulation alone
# For a plant without a linear model of its own (a physical connection: the damping depends on
# the amplitude), the new configuration's steady response x_ss comes from the simulation itself:
# for a tone, the periodic least-squares fit of x at the end of the segment (`periodic_fit`);
# for a chirp, the run kept in the new configuration from the start (`delay_after`'s x_ss).

FIT_HARMONICS = 3  # harmonics of the tone in the periodic fit (the connection distorts x)
QUIET = 2.0  # s: the deviation must stay below the threshold this long to count as settled


@dataclass(frozen=True)
class PeriodicFit:
    """x(t) ~ c_0 + sum_k a_k sin(k w t) + b_k cos(k w t), fitted over [t0, t1]."""
    omega: float  # rad/s
    coef: np.ndarray
    t0: float
    t1: float
    residual_rms: float  # m, of the fit over its window

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return _periodic_basis(np.asarray(t, float), self.omega, (len(self.coef) - 1) // 2) @ self.coef

    @property
    def amplitude(self) -> float:
        """Amplitude of the fundamental (as |T| A of the linear quasi-steady response)."""
        return float(math.hypot(self.coef[1], self.coef[2]))


def _periodic_basis(t: np.ndarray, omega: float, harmonics: int) -> np.ndarray:
    cols = [np.ones_like(t)]
    for k in range(1, harmonics + 1):
        cols += [np.sin(k * omega * t), np.cos(k * omega * t)]
    return np.column_stack(cols)


def periodic_fit(t: np.ndarray, x: np.ndarray, frequency: float, t0: float, t1: float,
                 harmonics: int = FIT_HARMONICS) -> PeriodicFit:
    """Least-squares periodic fit of x over [t0, t1] at the tone's frequency (Hz)."""
    om = 2 * math.pi * frequency
    sel = (t >= t0) & (t <= t1)
    B = _periodic_basis(t[sel], om, harmonics)
    c = np.linalg.lstsq(B, x[sel], rcond=None)[0]
    res = float(np.sqrt(np.mean((B @ c - x[sel]) ** 2)))
    return PeriodicFit(om, c, float(t0), float(t1), res)


@dataclass
class SwitchDelay:
    """Table 2's delay of one switch, measured against a simulated steady response."""
    label: str
    t_switch: float
    delay: float  # s, nan when the deviation does not settle within the window
    within: bool
    estimate: float  # s: the delay, or the decay of the deviation's envelope extrapolated
    amplitude: float  # m, the new steady amplitude
    reference: str  # how x_ss was obtained
    t: np.ndarray  # s after the switch
    x: np.ndarray
    x_ss: np.ndarray


def _envelope_estimate(tt: np.ndarray, dev: np.ndarray, thr: float, window: float) -> float:
    """Extrapolated time for the deviation's peak envelope (peaks per `window` s, a log-linear
    fit over the second half) to fall below thr; inf when it does not decay."""
    dt = tt[1] - tt[0]
    m = max(2, int(round(window / dt)))
    nwin = len(dev) // m
    if nwin < 4:
        return math.inf
    peaks = dev[:nwin * m].reshape(nwin, m).max(axis=1)
    tc = tt[:nwin * m].reshape(nwin, m).mean(axis=1)
    h = nwin // 2
    slope, icpt = np.polyfit(tc[h:], np.log(np.maximum(peaks[h:], 1e-15)), 1)
    if slope >= 0:
        return math.inf
    return float(max((math.log(thr) - icpt) / slope, tt[-1]))


def delay_after(label: str, t: np.ndarray, x: np.ndarray, x_ss: np.ndarray, amplitude: float,
                t_switch: float, t_end: float, reference: str, window: float = 0.5,
                quiet: float = QUIET) -> SwitchDelay:
    """Delay of the switch at t_switch: the time until |x - x_ss| stays below THRESHOLD x
    amplitude up to t_end, settled when that happens at least `quiet` s before t_end (else the
    envelope's extrapolation, `estimate`)."""
    k0 = min(int(np.searchsorted(t, t_switch)), len(t) - 2)
    k1 = int(np.searchsorted(t, t_end, side="right"))
    tt = t[k0:k1] - t[k0]
    dev = np.abs(x[k0:k1] - x_ss[k0:k1])
    thr = THRESHOLD * amplitude
    bad = np.flatnonzero(dev > thr)
    if bad.size == 0:
        delay, within = 0.0, True
    else:
        within = bool(tt[bad[-1]] < tt[-1] - quiet)
        delay = float(tt[min(bad[-1] + 1, len(tt) - 1)]) if within else math.nan
    est = delay if within else _envelope_estimate(tt, dev, thr, window)
    return SwitchDelay(label, float(t[k0]), delay, within, est, float(amplitude), reference, tt,
                       x[k0:k1], x_ss[k0:k1])


def delay_periodic(label: str, t: np.ndarray, x: np.ndarray, frequency: float, t_switch: float,
                   t_end: float, fit_window: float = 3.0) -> SwitchDelay:
    """`delay_after` against the periodic fit of x over the last `fit_window` s before t_end
    (the tone's steady response, when the run has settled by then: the fit's residual is then
    below the threshold, else the delay is not within the window)."""
    fit = periodic_fit(t, x, frequency, t_end - fit_window, t_end)
    d = delay_after(label, t, x, fit(t), fit.amplitude, t_switch, t_end,
                    f"periodic fit over [{fit.t0:g}, {fit.t1:g}] s")
    if d.within and fit.residual_rms > 0.5 * THRESHOLD * fit.amplitude:
        d.within, d.delay = False, math.nan
    return d
