"""Numeric evaluation of the derived expressions for one rig.

The derived sympy expressions are compiled once (lambdify) with the rig parameters as arguments;
`Rig.values()` supplies the numbers. Transfer functions are evaluated on complex frequency grids.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from . import symbols as S
from .derivation import derive
from .rigfile import Rig, symbols_used

if TYPE_CHECKING:  # python-control is imported where it is used (it is slow to import)
    import control

PARAMS = (*symbols_used(), S.C_r)


def _args(rig: Rig, C_r: float | None) -> list:
    vals = rig.values(C_r if C_r is not None else 1.0)
    return [vals[p] for p in PARAMS]


@functools.cache
def _compiled(name: str, with_s: bool):
    expr = _lookup(name)
    args = (S.s, *PARAMS) if with_s else PARAMS
    return sp.lambdify(args, expr, "numpy")


def _lookup(name: str) -> sp.Expr:
    d = derive()
    if name.startswith("groups."):
        return getattr(d.groups, name.split(".", 1)[1])
    return getattr(d, name)


def value(rig: Rig, name: str, C_r: float | None = None) -> float:
    """Evaluate a derived scalar (`omega_tr_sq`, `Cr_opt`, `groups.K_VS`, ...) for the rig."""
    return float(_compiled(name, False)(*_args(rig, C_r)))


def frequency_response(rig: Rig, name: str, C_r: float, omega) -> np.ndarray:
    """A derived transfer function (`transmissibility`, `stiffness`) at s = j omega."""
    w = np.asarray(omega, float)
    out = _compiled(name, True)(1j * w, *_args(rig, C_r))
    return np.broadcast_to(np.asarray(out, complex), w.shape).copy()


def transmissibility(rig: Rig, C_r: float, omega) -> np.ndarray:
    """|X/Y|(omega) for restriction C_r (Eq. 8, with the rig's structural damping)."""
    return np.abs(frequency_response(rig, "transmissibility", C_r, omega))


@functools.cache
def _matrices():
    lin = derive().linear
    A, B1, C, D1 = lin.input_free_realization()
    return tuple(sp.lambdify(PARAMS, m, "numpy") for m in (A, B1, C, D1))


@functools.cache
def _ab_functions():
    lin = derive().linear
    return sp.lambdify(PARAMS, lin.A, "numpy"), sp.lambdify(PARAMS, lin.B, "numpy")


def linear_matrices(rig: Rig, C_r: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the linearisation, d/dt xi = A xi + B (y, ydot), xi = (x, v, p_s, p_r)."""
    fa, fb = _ab_functions()
    args = _args(rig, C_r)
    return np.array(fa(*args), float), np.array(fb(*args), float)


def state_space(rig: Rig, C_r: float) -> control.StateSpace:
    """The linearised rig as a python-control system, input y, output x (derivative input removed)."""
    import control  # python-control (with scipy.signal) is heavy: loaded on first use

    mats = [np.array(f(*_args(rig, C_r)), float) for f in _matrices()]

    return control.ss(*mats)


@functools.cache
def _peak_functions():
    """Coefficients (in Omega, highest first) of d|X/Y|^2/dOmega's numerator, and |X/Y|^2."""
    d = derive()
    coeffs = sp.Poly(d.peak_poly, S.Omega).all_coeffs()
    f_coeffs = sp.lambdify(PARAMS, coeffs, "numpy")
    f_mod2 = sp.lambdify((S.Omega, *PARAMS), d.mod2[0] / d.mod2[1], "numpy")
    return f_coeffs, f_mod2


def peak(rig: Rig, C_r: float) -> tuple[float, float]:
    """(omega_peak, |X/Y|_peak): the largest maximum of |X/Y|, from the roots of d|X/Y|^2/dOmega."""
    f_coeffs, f_mod2 = _peak_functions()
    args = _args(rig, C_r)
    scale = value(rig, "omega_tr_sq")  # Omega = scale * u keeps the coefficients near 1
    raw = np.array([float(c) for c in f_coeffs(*args)])
    deg = len(raw) - 1
    coeffs = raw * scale ** np.arange(deg, -1, -1)
    coeffs = coeffs / np.max(np.abs(coeffs))
    dpoly = np.polyder(coeffs)
    cands = []
    for r in np.roots(coeffs):
        if abs(r.imag) > 1e-6 * abs(r) or r.real <= 0:
            continue
        u = r.real
        for _ in range(3):  # polish on the real polynomial
            dp = np.polyval(dpoly, u)
            if dp != 0:
                u -= np.polyval(coeffs, u) / dp
        cands.append(scale * u)
    if not cands:
        return 0.0, 1.0
    best = max(cands, key=lambda W2: f_mod2(W2, *args))
    return float(np.sqrt(best)), float(np.sqrt(f_mod2(best, *args)))


@functools.cache
def _mod2_coefficient_functions():
    """N and D of |X/Y|^2 = N(Omega)/D(Omega) as coefficient lists (highest power first) with the
    degrees of the symbolic polynomials (structural damping included), so the layout is fixed."""
    d = derive()
    polys = [sp.Poly(sp.expand(e), S.Omega).all_coeffs() for e in d.mod2]
    return tuple(sp.lambdify(PARAMS, c, "numpy") for c in polys), tuple(len(c) for c in polys)


def mod2_coefficients(rig: Rig, C_r: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, D) coefficients in Omega, highest first, of |X/Y|^2 for restriction C_r (fixed layout:
    leading coefficients that vanish without structural damping are kept as zeros)."""
    fns, _ = _mod2_coefficient_functions()
    args = _args(rig, C_r)
    return tuple(np.array([float(c) for c in f(*args)]) for f in fns)


def mod2_layout_sizes() -> tuple[int, int]:
    """Number of coefficients of N and of D in the fixed layout."""
    return _mod2_coefficient_functions()[1]
