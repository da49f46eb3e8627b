"""The static reading (Sec. 3): the sprung mass and the controller's numbers from a gauge pressure
and a height reading.

`static_reading_expressions`: M = p A_s(z) / g from the rig's characteristic A_s(z), and Eqs. (9)-(10)
and |X/Y|^2 of every pipe evaluated at the operating point (p, z) that was read. Everything is a
substitution into the expressions of `derive()`; `static_reading_function` turns them into a plain
CasADi SX graph (if_else only), ready for code generation as the firmware's start-up routine;
`identify` evaluates it on numpy readings.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from ..errors import PneugenError
from ..model import symbols as S
from ..model.derivation import derive
from ..model.rigfile import Rig
from ..symbolic import sympy_to_casadi
from .common import as_array, exact_float, is_finite

# the two readings: gauge pressure (Pa) and air-spring height (m)
p_meas = sp.Symbol("p_meas", real=True)
z_meas = sp.Symbol("z_meas", real=True)

_OP_SYMBOLS = (S.M, S.P_g, S.P_gas, S.A_st, S.lam, S.V_st, S.kappa)


# ==================================================================================== expressions
@dataclass(frozen=True)
class StaticReadingExpressions:
    """sympy expressions in `p_meas` (gauge pressure, Pa) and `z_meas` (height, m)."""

    mass: sp.Expr  # M = p A_s(z) / g, kg (static equilibrium)
    omega_tr_sq: sp.Expr  # Eq. (9) squared at the read operating point, (rad/s)^2
    omega_tr: sp.Expr  # Eq. (9), rad/s
    f_tr: sp.Expr  # omega_tr / (2 pi), Hz
    T_tr_sq: sp.Expr  # Eq. (10) squared
    T_tr: sp.Expr  # Eq. (10), |X/Y| at omega_tr
    K: sp.Expr  # K = K_AS + K_VSR (pipe open, Eq. 9), N/m: > 0 for static stability
    K_S: sp.Expr  # K_S = K_AS + K_VS (pipe closed), N/m
    omega_tr_sq_of_M: sp.Expr  # Eq. (9) squared with the mass symbol S.M left free
    operating_point: dict  # {A_s_st, lambda, V_s_st, kappa, P_g, P_gas} as functions of the reading
    mod2: tuple  # per pipe: (name, C_r, N coefficients, D coefficients), in Omega, highest first
    mod2_degrees: tuple  # (deg N, deg D) of the symbolic |X/Y|^2 (fixed layout, c_s included)


@functools.cache
def _mod2_coefficients_symbolic() -> tuple:
    """Coefficients (in Omega, highest first) of N and D of |X/Y|^2 = N/D, from derive().mod2."""
    N, D = derive().mod2
    return tuple(tuple(sp.Poly(sp.expand(e), S.Omega).all_coeffs()) for e in (N, D))


def _constants(rig: Rig) -> dict:
    """The rig's constants as sympy Floats (everything in Rig.values() but the operating point)."""
    return {k: exact_float(v) for k, v in rig.values().items() if k not in _OP_SYMBOLS}


def static_reading_expressions(rig: Rig) -> StaticReadingExpressions:
    """The sprung mass and the controller's numbers as functions of a static reading (p, z).

    Static equilibrium (ERRATA 1, 4): M g = p_g A_s(z), so M = p A_s(z) / g. At that operating
    point A_s_st -> A_s(z), lambda -> dA_s/dz (z), V_s_st -> V_s(z), kappa -> dV_s/dz (z),
    P_g -> p, P_gas -> p + p_atm - p_0 are substituted into `derive().omega_tr_sq` (Eq. 9),
    `T_tr_sq` (Eq. 10), the stiffness groups (Eqs. 5-7) and |X/Y|^2 of each pipe (Eq. 8).
    """
    d = derive()
    r = rig.file.rig
    A = rig.characteristic.area()(z_meas)
    V = rig.characteristic.volume()(z_meas)
    op = {S.A_st: A, S.lam: sp.diff(A, z_meas), S.V_st: V, S.kappa: sp.diff(V, z_meas),
          S.P_g: p_meas, S.P_gas: p_meas + exact_float(r.atmospheric_pressure) - exact_float(rig.gas_datum)}
    const = _constants(rig)
    sub = {**op, **const}
    mass = p_meas * A / exact_float(r.gravity)
    w2_M = d.omega_tr_sq.xreplace(sub)
    w2 = w2_M.xreplace({S.M: mass})
    T2 = d.T_tr_sq.xreplace(sub).xreplace({S.M: mass})
    K = d.groups.K.xreplace(sub)
    K_S = d.groups.K_S.xreplace(sub)
    coeffs = _mod2_coefficients_symbolic()
    pipes = []
    for p in rig.pipes:
        s2 = {**sub, S.M: mass, S.C_r: exact_float(p.restriction)}
        pipes.append((p.name, p.restriction, tuple(c.xreplace(s2) for c in coeffs[0]),
                      tuple(c.xreplace(s2) for c in coeffs[1])))
    return StaticReadingExpressions(
        mass=mass, omega_tr_sq=w2, omega_tr=sp.sqrt(w2), f_tr=sp.sqrt(w2) / (2 * sp.pi),
        T_tr_sq=T2, T_tr=sp.sqrt(T2), K=K, K_S=K_S, omega_tr_sq_of_M=w2_M, operating_point=op,
        mod2=tuple(pipes), mod2_degrees=(len(coeffs[0]) - 1, len(coeffs[1]) - 1))


def mod2_layout(rig: Rig) -> list[str]:
    """Labels of the flattened `mod2` output: for each pipe (rig order) the coefficients of N
    (Omega^degN .. Omega^0) then of D (Omega^degD .. Omega^0), e.g. 'narrow.N2', 'narrow.D0'.
    |X/Y|^2 of that pipe at Omega = omega^2 is N(Omega) / D(Omega)."""
    degN, degD = (len(c) - 1 for c in _mod2_coefficients_symbolic())
    out = []
    for p in rig.pipes:
        out += [f"{p.name}.N{k}" for k in range(degN, -1, -1)]
        out += [f"{p.name}.D{k}" for k in range(degD, -1, -1)]
    return out


# ================================================================================ CasADi function
@dataclass(frozen=True)
class Plausibility:
    """When a static reading is believed (`valid` = 1). Pressures in Pa gauge, masses in kg.

    p_max None: just below the gauge's top ADC code (a saturated reading is not believed)."""

    mass_min: float = 20.0
    mass_max: float = 400.0
    p_max: float | None = None

    def check(self) -> None:
        if not (is_finite(self.mass_min) and is_finite(self.mass_max)) or self.mass_min < 0:
            raise PneugenError(f"plausibility: mass_min = {self.mass_min}, mass_max = "
                               f"{self.mass_max}: must be finite and mass_min >= 0 kg")
        if not self.mass_max > self.mass_min:
            raise PneugenError(f"plausibility: mass_max = {self.mass_max} kg must exceed mass_min "
                               f"= {self.mass_min} kg")
        if self.p_max is not None and not (is_finite(self.p_max) and self.p_max > 0):
            raise PneugenError(f"plausibility: p_max = {self.p_max} Pa: must be finite and > 0")

    def pressure_limit(self, rig: Rig) -> float:
        if self.p_max is not None:
            return float(self.p_max)
        s = rig.file.sensors
        if s.pressure_bits <= 0:
            return float(s.pressure_range)
        lsb = float(s.pressure_range) / 2**s.pressure_bits
        return float(s.pressure_range) - 1.5 * lsb  # the top code (range - lsb) is saturated


def _core(rig: Rig, P, Z):
    """CasADi values of the reading's expressions at (P, Z): M, omega^2, T^2, K, mod2 list."""
    e = static_reading_expressions(rig)
    mp = {p_meas: P, z_meas: Z}
    memo: dict = {}
    conv = lambda x: sympy_to_casadi(x, mp, memo)  # noqa: E731
    mod2 = []
    for _, _, Nc, Dc in e.mod2:
        mod2 += [conv(c) for c in Nc] + [conv(c) for c in Dc]
    return conv(e.mass), conv(e.omega_tr_sq), conv(e.T_tr_sq), conv(e.K), mod2


@functools.lru_cache(maxsize=32)
def _static_function(rig: Rig, name: str, plaus: Plausibility) -> ca.Function:
    plaus.check()
    ch = rig.characteristic
    P = ca.SX.sym("p_gauge")
    Z = ca.SX.sym("z")
    p_max = plaus.pressure_limit(rig)
    # NaN fails every comparison, so a NaN reading is "not in range" (x == x would be simplified
    # away by CasADi and must not be used as a NaN test)
    in_ok = ca.logic_and(ca.logic_and(P > 0, P < p_max), ca.logic_and(Z >= ch.z_min, Z <= ch.z_max))
    p_nom, z_nom = rig.static_gauge_pressure, rig.z0
    Ps = ca.if_else(in_ok, P, p_nom)  # the formulas never see an out-of-range reading
    Zs = ca.if_else(in_ok, Z, z_nom)
    Mx, w2, T2, K, mod2 = _core(rig, Ps, Zs)
    ok = in_ok
    for c in (Mx >= plaus.mass_min, Mx <= plaus.mass_max, K > 0, w2 > 0, w2 < ca.inf,
              T2 > 0, T2 < ca.inf):
        ok = ca.logic_and(ok, c)
    w = ca.sqrt(ca.fmax(w2, 0.0))
    Tt = ca.sqrt(ca.fmax(T2, 0.0))
    # fallbacks: the rig file's nominal operating point (p_g = M g / A_s(z0) at z0)
    pn, zn = ca.SX.sym("pn"), ca.SX.sym("zn")
    Mn, w2n, T2n, _, mod2n = _core(rig, pn, zn)
    fn = ca.Function("nominal", [pn, zn], [Mn, ca.sqrt(w2n), ca.sqrt(T2n), ca.vertcat(*mod2n)])
    Mf, wf, Tf, mf = (np.array(v.full(), float) for v in fn(p_nom, z_nom))
    sel = lambda a, b: ca.if_else(ok, a, float(b))  # noqa: E731
    outs = [sel(Mx, Mf.item()), sel(w, wf.item()), sel(w / (2 * math.pi), wf.item() / (2 * math.pi)),
            sel(Tt, Tf.item()), ca.if_else(ok, 1.0, 0.0),
            ca.vertcat(*[sel(m, mf[i, 0]) for i, m in enumerate(mod2)])]
    return ca.Function(name, [P, Z], outs, ["p_gauge", "z"],
                       ["M", "omega_tr", "f_tr", "T_tr", "valid", "mod2"])


def static_reading_function(rig: Rig, name: str = "pneugen_mass_init",
                            plausibility: Plausibility | None = None) -> ca.Function:
    """CasADi SX Function (p_gauge [Pa], z [m]) -> (M [kg], omega_tr [rad/s], f_tr [Hz], T_tr,
    valid, mod2), the firmware start-up routine: M from static equilibrium M = p A_s(z)/g and
    Eqs. (9), (10), (8) at the read operating point (`static_reading_expressions`).

    valid = 1 when 0 < p_gauge < p_max, z_min <= z <= z_max (the characteristic's range),
    mass_min <= M <= mass_max, K > 0 and omega_tr^2, T_tr^2 finite and > 0; NaN readings fail the
    comparisons. When valid = 0 every other output is the rig file's nominal value (finite).
    mod2 has the layout of `mod2_layout(rig)`: per pipe N then D coefficients in Omega = omega^2,
    highest power first; the degrees are those of the symbolic |X/Y|^2 (leading coefficients that
    vanish for c_s = 0 are kept as zeros, so the layout does not depend on the rig's numbers).
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise PneugenError(f"function name {name!r}: must be a C identifier")
    return _static_function(rig, name, plausibility or Plausibility())


@functools.lru_cache(maxsize=32)
def omega_of_mass_function(rig: Rig) -> ca.Function:
    """(p_gauge, z, M) -> omega_tr of Eq. (9) for a mass that comes from elsewhere (the map)."""
    e = static_reading_expressions(rig)
    P, Z, Mm = ca.SX.sym("p_gauge"), ca.SX.sym("z"), ca.SX.sym("M")
    w2 = sympy_to_casadi(e.omega_tr_sq_of_M, {p_meas: P, z_meas: Z, S.M: Mm})
    return ca.Function("omega_tr_of_M", [P, Z, Mm], [ca.sqrt(ca.fmax(w2, 0.0))])


@dataclass(frozen=True)
class Identification:
    M: np.ndarray
    omega_tr: np.ndarray
    f_tr: np.ndarray
    T_tr: np.ndarray
    valid: np.ndarray  # bool
    mod2: np.ndarray  # (..., len(layout))
    layout: tuple


def call_broadcast(f: ca.Function, *args) -> list[np.ndarray]:
    """Evaluate `f` on numpy arguments broadcast together (one mapped call): one array per output,
    of the broadcast shape (outputs of several rows get a trailing axis)."""
    arrs = np.broadcast_arrays(*args)
    shape = arrs[0].shape
    n = int(np.prod(shape)) if shape else 1
    if n == 0:
        return [np.zeros(shape + ((f.size1_out(i),) if f.size1_out(i) > 1 else ()))
                for i in range(f.n_out())]
    flat = [a.reshape(1, n) for a in arrs]
    res = f.map(n)(*flat)
    res = res if isinstance(res, (list, tuple)) else [res]
    out = []
    for r in res:
        a = np.array(r.full(), float)
        out.append(a.reshape(shape) if a.shape[0] == 1 else a.T.reshape(shape + (a.shape[0],)))
    return out


def identify(rig: Rig, p_gauge, z, plausibility: Plausibility | None = None) -> Identification:
    """Evaluate `static_reading_function` on readings (numpy arrays broadcast together)."""
    p = as_array(p_gauge, "p_gauge")
    zz = as_array(z, "z")
    try:
        np.broadcast_shapes(p.shape, zz.shape)
    except ValueError:
        raise PneugenError(f"p_gauge {p.shape} and z {zz.shape}: shapes do not broadcast") from None
    f = static_reading_function(rig, plausibility=plausibility)
    M, w, fr, T, v, m2 = call_broadcast(f, p, zz)
    return Identification(M=M, omega_tr=w, f_tr=fr, T_tr=T, valid=v > 0.5, mod2=m2,
                          layout=tuple(mod2_layout(rig)))
