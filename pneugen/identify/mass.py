"""Sprung-mass identification from a static pressure and height reading (Sec. 3, Fig. 4(b)).

The paper's argument: omega_tr (Eq. 9) depends on the sprung mass, so the controller must know M;
in static conditions the spring carries the load, M g = p_g A_s(z) (Newton's law at rest, ERRATA 1
and 4: GAUGE pressure times effective area), so a pressure gauge and the LVDT suffice to determine M
and then omega_tr.

Two ways to do that are built here and compared:

- the model function (`static_reading_expressions`, `static_reading_function`): M = p A_s(z) / g
  from the rig's characteristic A_s(z), and Eqs. (9)-(10) and |X/Y|^2 of every pipe evaluated at the
  operating point (p, z) that was read. Everything is a substitution into the expressions of
  `derive()`; the result is a plain CasADi SX graph (if_else only), ready for code generation as
  the firmware's start-up routine;
- the paper's route: a static test (`simulate_static_test`: charge the suspension, move the height
  slowly over z0 +- 25 mm, record pressure, height and force with the sensors' noise) and a
  regression M(p, z) fitted to it (`fit_mass_map`, Fig. 4(b)).

`mass_error_report` puts both through noisy static readings at the equilibrium of 70-130 kg and
reports the mass error and the resulting f_tr error; `report` writes everything to a folder.

Sensor model (assumptions; the paper names the instruments only): the pressure gauge reads gauge
pressure p + N(0, pressure_accuracy^2), clipped to 0..pressure_range and quantised to
pressure_bits; the LVDT is centred at z0 and reads z - z0 + N(0, lvdt_accuracy^2), clipped to
+-lvdt_range and quantised to lvdt_bits (`pneugen.sim.sensors.quantize`).
"""

from __future__ import annotations

import csv
import functools
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp

from ..errors import PneugenError
from ..model import symbols as S
from ..model.derivation import derive
from ..model.formulas import formulas
from ..model.rigfile import Rig
from ..sim.sensors import quantize
from ..symbolic import sympy_to_casadi
from ..util import atomic_write, write_json

# the two readings: gauge pressure (Pa) and air-spring height (m)
p_meas = sp.Symbol("p_meas", real=True)
z_meas = sp.Symbol("z_meas", real=True)

DEFAULT_CHARGE_MASSES = (70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0)  # kg at z0 (Sec. 3: 70-130)
_OP_SYMBOLS = (S.M, S.P_g, S.P_gas, S.A_st, S.lam, S.V_st, S.kappa)


def _F(x: float) -> sp.Float:
    """A sympy Float that converts back to exactly the same double."""
    return sp.Float(float(x), precision=53)


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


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
    return {k: _F(v) for k, v in rig.values().items() if k not in _OP_SYMBOLS}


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
          S.P_g: p_meas, S.P_gas: p_meas + _F(r.atmospheric_pressure) - _F(rig.gas_datum)}
    const = _constants(rig)
    sub = {**op, **const}
    mass = p_meas * A / _F(r.gravity)
    w2_M = d.omega_tr_sq.xreplace(sub)
    w2 = w2_M.xreplace({S.M: mass})
    T2 = d.T_tr_sq.xreplace(sub).xreplace({S.M: mass})
    K = d.groups.K.xreplace(sub)
    K_S = d.groups.K_S.xreplace(sub)
    coeffs = _mod2_coefficients_symbolic()
    pipes = []
    for p in rig.pipes:
        s2 = {**sub, S.M: mass, S.C_r: _F(p.restriction)}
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
        if not (_finite(self.mass_min) and _finite(self.mass_max)) or self.mass_min < 0:
            raise PneugenError(f"plausibility: mass_min = {self.mass_min}, mass_max = "
                               f"{self.mass_max}: must be finite and mass_min >= 0 kg")
        if not self.mass_max > self.mass_min:
            raise PneugenError(f"plausibility: mass_max = {self.mass_max} kg must exceed mass_min "
                               f"= {self.mass_min} kg")
        if self.p_max is not None and not (_finite(self.p_max) and self.p_max > 0):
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
def _omega_of_mass_function(rig: Rig) -> ca.Function:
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


def _as_array(x, what: str) -> np.ndarray:
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise PneugenError(f"{what}: not a number or array of numbers: {x!r}") from None


def _map_call(f: ca.Function, *args) -> list[np.ndarray]:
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
    p = _as_array(p_gauge, "p_gauge")
    zz = _as_array(z, "z")
    try:
        np.broadcast_shapes(p.shape, zz.shape)
    except ValueError:
        raise PneugenError(f"p_gauge {p.shape} and z {zz.shape}: shapes do not broadcast") from None
    f = static_reading_function(rig, plausibility=plausibility)
    M, w, fr, T, v, m2 = _map_call(f, p, zz)
    return Identification(M=M, omega_tr=w, f_tr=fr, T_tr=T, valid=v > 0.5, mod2=m2,
                          layout=tuple(mod2_layout(rig)))


# ================================================================================ the static test
def _readings(rig: Rig, p_true: np.ndarray, z_true: np.ndarray, rng: np.random.Generator):
    """Pressure gauge and LVDT readings of the true (p, z) (see the module docstring)."""
    s = rig.file.sensors
    pm = quantize(p_true + s.pressure_accuracy * rng.standard_normal(p_true.shape),
                  s.pressure_range, s.pressure_bits, lo=0.0)
    dz = quantize(z_true - rig.z0 + s.lvdt_accuracy * rng.standard_normal(z_true.shape),
                  s.lvdt_range, s.lvdt_bits)
    return np.asarray(pm, float), rig.z0 + np.asarray(dz, float)


def reading_std(rig: Rig, p, z) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_p, sigma_z): reading error std of the gauge and the LVDT (noise and LSB^2/12)."""
    s = rig.file.sensors
    lp = s.pressure_range / 2**s.pressure_bits if s.pressure_bits > 0 else 0.0
    lz = 2 * s.lvdt_range / 2**s.lvdt_bits if s.lvdt_bits > 0 else 0.0
    return math.sqrt(s.pressure_accuracy**2 + lp**2 / 12), math.sqrt(s.lvdt_accuracy**2 + lz**2 / 12)


def mass_reading_std(rig: Rig, p, z) -> np.ndarray:
    """Std of M = p A_s(z)/g from the reading errors (first order):
    sigma_M^2 = (A_s(z) sigma_p / g)^2 + (p A_s'(z) sigma_z / g)^2."""
    zz = sp.Dummy("z")
    A = rig.characteristic.area()(zz)
    fA = sp.lambdify(zz, A, "numpy")
    fdA = sp.lambdify(zz, sp.diff(A, zz), "numpy")
    p = np.asarray(p, float)
    z = np.asarray(z, float)
    sp_, sz = reading_std(rig, p, z)
    g = rig.file.rig.gravity
    return np.sqrt((fA(z) * sp_ / g) ** 2 + (p * fdA(z) * sz / g) ** 2)


def default_charges(rig: Rig, masses=DEFAULT_CHARGE_MASSES) -> np.ndarray:
    """Charge pressures (gauge, at z0) whose static force at z0 is m g for each m (70-130 kg)."""
    A0 = float(rig.characteristic.area()(_F(rig.z0)))
    return np.array([m * rig.file.rig.gravity / A0 for m in masses], float)


@dataclass(frozen=True)
class StaticTest:
    """Records of the static test (one row per reading). SI units, pressures gauge."""

    charge: np.ndarray  # index of the charge
    charge_pressure: np.ndarray  # gauge pressure at z0 when charged, Pa
    sweep: np.ndarray  # +1 moving up, -1 moving down
    z: np.ndarray  # true height, m
    p: np.ndarray  # true gauge pressure, Pa
    force: np.ndarray  # true load the spring carries, p A_s(z), N
    z_meas: np.ndarray  # LVDT reading, m
    p_meas: np.ndarray  # gauge reading, Pa
    force_meas: np.ndarray  # force reading (load cell), N
    gravity: float
    z0: float
    exponent: float
    seed: int | None

    @property
    def mass(self) -> np.ndarray:
        """The mass the measured force would balance, F / g (Fig. 4(b)'s ordinate)."""
        return self.force_meas / self.gravity

    def __len__(self) -> int:
        return len(self.z)


def simulate_static_test(rig: Rig, charge_pressures=None, z_span: float = 0.025, points: int = 51,
                         seed: int | None = 2011, exponent: float = 1.0,
                         force_accuracy: float = 0.0) -> StaticTest:
    """The paper's static test (Sec. 3): for each charge the suspension is filled to the given
    gauge pressure at z0 with the pipe open, then the height is moved slowly up over
    z0 - z_span .. z0 + z_span and back down (`points` heights each way, 2 x points readings).

    The air in spring and reservoir follows P (V_s(z) + V_r)^exponent = const with the gas-law
    pressure P = p + p_atm - p_0 (exponent 1: isothermal, right for a slow test; pass
    rig.file.rig.polytropic_exponent for the model's index). The spring carries F = p A_s(z),
    which at rest is M g. Pressure and height are read with the sensors' noise and ADC
    (module docstring); the force reading gets N(0, force_accuracy^2) (the paper gives no load
    cell; default exact). Default charges: `default_charges` (70, 80, ..., 130 kg at z0).
    """
    ch = rig.characteristic
    if charge_pressures is None:
        charges = default_charges(rig)
    else:
        charges = _as_array(charge_pressures, "charge_pressures").ravel()
        if charges.size == 0:
            raise PneugenError("static test: charge_pressures is empty (give at least one charge)")
        if not np.all(np.isfinite(charges)) or np.any(charges <= 0):
            raise PneugenError(f"static test: charge_pressures = {charges.tolist()}: each must be a "
                               f"finite gauge pressure > 0 Pa")
    if not _finite(z_span) or z_span <= 0:
        raise PneugenError(f"static test: z_span = {z_span}: must be a finite height > 0 m")
    tol = 1e-12
    if rig.z0 - z_span < ch.z_min - tol or rig.z0 + z_span > ch.z_max + tol:
        raise PneugenError(f"static test: z0 +- z_span = {rig.z0 - z_span:.4g}..{rig.z0 + z_span:.4g}"
                           f" m leaves the characteristic's range {ch.z_min:.4g}..{ch.z_max:.4g} m")
    if not isinstance(points, (int, np.integer)) or isinstance(points, bool) or points < 2:
        raise PneugenError(f"static test: points = {points!r}: must be an integer >= 2")
    if not _finite(exponent) or not 1.0 <= exponent <= 1.67:
        raise PneugenError(f"static test: exponent = {exponent}: must lie in 1..1.67")
    if not _finite(force_accuracy) or force_accuracy < 0:
        raise PneugenError(f"static test: force_accuracy = {force_accuracy}: must be >= 0 N")
    r = rig.file.rig
    lo, hi = max(rig.z0 - z_span, ch.z_min), min(rig.z0 + z_span, ch.z_max)
    up = np.linspace(lo, hi, points)
    zpath = np.concatenate([up, up[::-1]])
    sweep = np.concatenate([np.ones(points), -np.ones(points)])
    A, Vs = ch.sample(zpath)
    _, Vs0 = ch.sample(np.array([rig.z0]))
    Vt, Vt0 = Vs + rig.file.reservoir.volume, Vs0[0] + rig.file.reservoir.volume
    datum = r.atmospheric_pressure - rig.gas_datum  # P_gas = p + datum
    rng = np.random.default_rng(seed)
    cols = {k: [] for k in ("charge", "charge_pressure", "sweep", "z", "p", "force", "z_meas",
                            "p_meas", "force_meas")}
    s = rig.file.sensors
    for i, pc in enumerate(charges):
        P0 = pc + datum
        if P0 <= 0:
            raise PneugenError(f"static test: charge {pc:.6g} Pa gives a gas-law pressure "
                               f"{P0:.6g} Pa <= 0")
        p = P0 * (Vt0 / Vt) ** exponent - datum
        if np.any(p <= 0) or np.any(p >= s.pressure_range):
            raise PneugenError(f"static test: charge {pc:.6g} Pa reaches {p.min():.6g}..{p.max():.6g}"
                               f" Pa over the sweep: outside the gauge's range 0..{s.pressure_range:g}"
                               f" Pa")
        F = p * A
        pm, zm = _readings(rig, p, zpath, rng)
        Fm = F + force_accuracy * rng.standard_normal(F.shape) if force_accuracy > 0 else F.copy()
        for k, v in (("charge", np.full(zpath.shape, i)), ("charge_pressure", np.full(zpath.shape, pc)),
                     ("sweep", sweep), ("z", zpath), ("p", p), ("force", F), ("z_meas", zm),
                     ("p_meas", pm), ("force_meas", Fm)):
            cols[k].append(np.asarray(v, float))
    arr = {k: np.concatenate(v) for k, v in cols.items()}
    arr["charge"] = arr["charge"].astype(int)
    return StaticTest(**arr, gravity=float(r.gravity), z0=float(rig.z0), exponent=float(exponent),
                      seed=seed)


# ================================================================================ the regression
@dataclass(frozen=True)
class MassMap:
    """A fitted regression M(p, z) (Fig. 4(b)).

    model 'physics': M = p (a_0 + a_1 dz + ... + a_d dz^d) / g, dz = z - z_ref: the form static
        equilibrium M g = p A_s(z) dictates, with A_s(z) a polynomial; M(0, z) = 0 exactly and
        the a_k estimate A_s's Taylor coefficients (a_0 = A_s(z_ref), a_1 = lambda).
    model 'poly': M = sum c_ij (p / p_scale)^i (dz / z_scale)^j over i + j <= d, a plain bivariate
        polynomial (what a regression "of the force as a function of P_s0 and z" would be without
        the physics).
    """

    model: str
    degree: int
    z_ref: float
    gravity: float
    p_scale: float
    z_scale: float
    terms: tuple  # (i, j): power of p and of dz
    coeffs: np.ndarray
    residuals: dict  # statistics of (fitted - measured mass) on the fitting data, kg
    n_points: int

    def predict(self, p, z) -> np.ndarray:
        p = _as_array(p, "p")
        dz = _as_array(z, "z") - self.z_ref
        out = np.zeros(np.broadcast_shapes(p.shape, dz.shape))
        for (i, j), c in zip(self.terms, self.coeffs):
            if self.model == "physics":
                out = out + c * p * dz**j / self.gravity
            else:
                out = out + c * (p / self.p_scale) ** i * (dz / self.z_scale) ** j
        return out

    @property
    def area_coefficients(self) -> np.ndarray | None:
        """Physics model: a_k, the fitted A_s(z) = sum a_k (z - z_ref)^k (m^(2-k))."""
        return np.array(self.coeffs) if self.model == "physics" else None

    def formula(self) -> str:
        if self.model == "physics":
            parts = [f"{c:+.6g}" + (f" dz^{j}" if j > 1 else " dz" if j == 1 else "")
                     for (_, j), c in zip(self.terms, self.coeffs)]
            return f"M = p ({' '.join(parts)}) / {self.gravity:g},  dz = z - {self.z_ref:g} m"
        parts = []
        for (i, j), c in zip(self.terms, self.coeffs):
            f = f"{c:+.6g}"
            if i:
                f += " P" + (f"^{i}" if i > 1 else "")
            if j:
                f += " Z" + (f"^{j}" if j > 1 else "")
            parts.append(f)
        return (f"M = {' '.join(parts)},  P = p / {self.p_scale:.6g} Pa, "
                f"Z = (z - {self.z_ref:g}) / {self.z_scale:g} m")

    def to_dict(self) -> dict:
        return {"model": self.model, "degree": self.degree, "z_ref": self.z_ref,
                "gravity": self.gravity, "p_scale": self.p_scale, "z_scale": self.z_scale,
                "terms": [list(t) for t in self.terms], "coeffs": [float(c) for c in self.coeffs],
                "formula": self.formula(), "residuals": self.residuals, "n_points": self.n_points}


def _stats(err: np.ndarray, ref: np.ndarray | None = None) -> dict:
    err = np.asarray(err, float)
    out = {"n": int(err.size), "mean": float(np.mean(err)), "std": float(np.std(err, ddof=1))
           if err.size > 1 else 0.0, "rms": float(np.sqrt(np.mean(err**2))),
           "max_abs": float(np.max(np.abs(err)))}
    if ref is not None:
        rel = 100 * err / np.asarray(ref, float)
        out.update(mean_pct=float(np.mean(rel)), std_pct=float(np.std(rel, ddof=1))
                   if err.size > 1 else 0.0, max_abs_pct=float(np.max(np.abs(rel))))
    return out


def fit_mass_map(data: StaticTest, model: str = "physics", degree: int | None = None,
                 z_ref: float | None = None) -> MassMap:
    """Least-squares regression of the measured mass F/g on the readings (p_meas, z_meas), Fig. 4(b).

    model 'physics' (default, degree 2): M = p (a0 + a1 dz + a2 dz^2) / g. It has the form of the
    static balance, is exact for any A_s(z) polynomial of that degree, passes through M = 0 at
    p = 0 and has few parameters (3); 'poly' (default degree 2): the plain bivariate polynomial with
    (d+1)(d+2)/2 terms, for comparison. See `MassMap`.
    """
    if not isinstance(data, StaticTest):
        raise PneugenError("fit_mass_map: data must be a StaticTest (from simulate_static_test)")
    if model not in ("physics", "poly"):
        raise PneugenError(f"fit_mass_map: model = {model!r}: must be 'physics' or 'poly'")
    d = 2 if degree is None else degree
    if not isinstance(d, (int, np.integer)) or isinstance(d, bool) or not 0 <= d <= 6:
        raise PneugenError(f"fit_mass_map: degree = {degree!r}: must be an integer 0..6")
    zr = data.z0 if z_ref is None else float(z_ref)
    p = data.p_meas
    dz = data.z_meas - zr
    y = data.mass
    ok = np.isfinite(p) & np.isfinite(dz) & np.isfinite(y)
    p, dz, y = p[ok], dz[ok], y[ok]
    terms = [(1, j) for j in range(d + 1)] if model == "physics" else \
        [(i, j) for i in range(d + 1) for j in range(d + 1 - i)]
    if len(y) <= len(terms):
        raise PneugenError(f"fit_mass_map: {len(y)} usable points for {len(terms)} coefficients")
    p_scale = float(np.max(np.abs(p))) or 1.0
    z_scale = float(np.max(np.abs(dz))) or 1.0
    if model == "physics":
        X = np.column_stack([p * dz**j / data.gravity for _, j in terms])
    else:
        X = np.column_stack([(p / p_scale) ** i * (dz / z_scale) ** j for i, j in terms])
    norms = np.linalg.norm(X, axis=0)
    norms[norms == 0] = 1.0
    sol, *_ = np.linalg.lstsq(X / norms, y, rcond=None)
    coeffs = sol / norms
    m = MassMap(model=model, degree=int(d), z_ref=zr, gravity=data.gravity, p_scale=p_scale,
                z_scale=z_scale, terms=tuple(terms), coeffs=coeffs, residuals={}, n_points=len(y))
    res = _stats(m.predict(p, dz + zr) - y, y)
    object.__setattr__(m, "residuals", res)
    return m


# ============================================================================ mass error report
@dataclass
class MassErrorReport:
    rows: list  # dicts, one per (mass, method)
    readings: int
    seed: int | None
    mass_map: dict
    plausibility: dict
    notes: list = field(default_factory=list)

    def table(self) -> str:
        head = (f"{'M kg':>6} {'method':>6} {'valid':>6} {'dM mean':>8} {'dM std':>7} {'dM max':>7}"
                f" {'std %':>6} {'max %':>6} {'sigma_M':>8} {'f_tr Hz':>8} {'df mean':>9}"
                f" {'df std':>8} {'df max':>8} {'df max %':>8}")
        out = [head, "-" * len(head)]
        for r in self.rows:
            out.append(f"{r['mass']:>6.1f} {r['method']:>6} {r['valid']:>6d} "
                       f"{r['mass_err_mean']:>+8.3f} {r['mass_err_std']:>7.3f} "
                       f"{r['mass_err_max']:>7.3f} {r['mass_err_std_pct']:>6.3f} "
                       f"{r['mass_err_max_pct']:>6.3f} {r['sigma_M_expected']:>8.3f} "
                       f"{r['f_tr_true']:>8.5f} {r['f_err_mean']:>+9.2e} {r['f_err_std']:>8.2e} "
                       f"{r['f_err_max']:>8.2e} {r['f_err_max_pct']:>8.4f}")
        return "\n".join(out)

    def to_dict(self) -> dict:
        return asdict(self)


def mass_error_report(rig: Rig, masses=range(70, 131, 5), readings: int = 200,
                      seed: int | None = 7, mass_map: MassMap | None = None,
                      plausibility: Plausibility | None = None) -> MassErrorReport:
    """Noisy static readings at the equilibrium of each true mass (inflated to p_g = m g / A_s(z0)
    at z0), identified with the model function and with the regression map (fitted to
    `simulate_static_test(rig, seed=seed + 1)` unless given). Errors: mass in kg and %, f_tr in Hz
    and % against formulas(rig.with_mass(m)).f_tr. sigma_M is the std expected from the sensors
    (`mass_reading_std`). The map's f_tr is Eq. (9) at the read (p, z) with the map's mass."""
    try:
        ms = [float(m) for m in masses]
    except (TypeError, ValueError):
        raise PneugenError(f"mass_error_report: masses = {masses!r}: not a list of numbers") from None
    if not ms:
        raise PneugenError("mass_error_report: the mass list is empty")
    if not all(_finite(m) and m > 0 for m in ms):
        raise PneugenError(f"mass_error_report: masses = {ms}: each must be finite and > 0 kg")
    if not isinstance(readings, (int, np.integer)) or isinstance(readings, bool) or readings < 2:
        raise PneugenError(f"mass_error_report: readings = {readings!r}: must be an integer >= 2")
    plaus = plausibility or Plausibility()
    if mass_map is None:
        mass_map = fit_mass_map(simulate_static_test(rig, seed=None if seed is None else seed + 1))
    rng = np.random.default_rng(seed)
    f_map = _omega_of_mass_function(rig)
    rows = []
    for m in ms:
        rm = rig.with_mass(m)
        f_true = formulas(rm).f_tr
        p0 = rm.static_gauge_pressure
        pm, zm = _readings(rig, np.full(readings, p0), np.full(readings, rig.z0), rng)
        ident = identify(rig, pm, zm, plaus)
        sig = float(mass_reading_std(rig, p0, rig.z0))
        M_map = mass_map.predict(pm, zm)
        w_map = _map_call(f_map, pm, zm, M_map)[0]
        for method, Mh, fh, ok in (("model", ident.M, ident.f_tr, ident.valid),
                                   ("map", M_map, w_map / (2 * math.pi), np.isfinite(M_map))):
            sm = _stats(Mh[ok] - m, np.full(int(ok.sum()), m)) if ok.any() else None
            sf = _stats(fh[ok] - f_true, np.full(int(ok.sum()), f_true)) if ok.any() else None
            if sm is None:
                raise PneugenError(f"mass_error_report: no valid reading for {m:g} kg "
                                   f"({method}); check the plausibility limits")
            rows.append({"mass": m, "method": method, "valid": int(ok.sum()), "readings": readings,
                         "p_gauge": p0, "mass_err_mean": sm["mean"], "mass_err_std": sm["std"],
                         "mass_err_max": sm["max_abs"], "mass_err_mean_pct": sm["mean_pct"],
                         "mass_err_std_pct": sm["std_pct"], "mass_err_max_pct": sm["max_abs_pct"],
                         "sigma_M_expected": sig, "f_tr_true": f_true, "f_err_mean": sf["mean"],
                         "f_err_std": sf["std"], "f_err_max": sf["max_abs"],
                         "f_err_mean_pct": sf["mean_pct"], "f_err_std_pct": sf["std_pct"],
                         "f_err_max_pct": sf["max_abs_pct"]})
    return MassErrorReport(rows=rows, readings=int(readings), seed=seed, mass_map=mass_map.to_dict(),
                           plausibility=asdict(plaus))


# ========================================================================================= Fig 4b
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure4b(rig: Rig, out_path, data: StaticTest | None = None, mass_map: MassMap | None = None,
             heights=None) -> tuple[Path, Path]:
    """Fig. 4(b): the regression M(p, z) against pressure for several heights (lines) with the
    static test's points (coloured by height). Writes the PNG and a CSV beside it (same stem):
    kind = point (test readings) or line (map), z_m, p_gauge_Pa, mass_kg, ... Returns both paths."""
    png = Path(out_path)
    if png.suffix.lower() != ".png":
        raise PneugenError(f"figure4b: {png}: the figure is written as PNG (give a .png path)")
    if data is None:
        data = simulate_static_test(rig)
    if mass_map is None:
        mass_map = fit_mass_map(data)
    if heights is None:
        span = float(np.max(np.abs(data.z - data.z0)))
        heights = data.z0 + span * np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    heights = _as_array(heights, "heights").ravel()
    if heights.size == 0 or not np.all(np.isfinite(heights)):
        raise PneugenError("figure4b: heights must be a non-empty list of finite heights (m)")
    plt = _plt()
    from matplotlib import cm, colors

    zlo, zhi = float(np.min(data.z_meas)), float(np.max(data.z_meas))
    norm = colors.Normalize(vmin=min(zlo, heights.min()) * 1e3, vmax=max(zhi, heights.max()) * 1e3)
    cmap = plt.get_cmap("viridis")
    fig, ax = plt.subplots(figsize=(7, 4.8))
    ax.scatter(data.p_meas / 1e5, data.mass, c=data.z_meas * 1e3, cmap=cmap, norm=norm, s=6,
               alpha=0.6, lw=0, label="static test readings (F/g)")
    pg = np.linspace(float(np.min(data.p_meas)), float(np.max(data.p_meas)), 100)
    lines = []
    for h in heights:
        Mh = mass_map.predict(pg, np.full_like(pg, h))
        ax.plot(pg / 1e5, Mh, color=cmap(norm(h * 1e3)), lw=1.8, label=f"z = {h * 1e3:.1f} mm")
        lines.append((h, Mh))
    sm = cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="height z [mm]")
    ax.set_xlabel("gauge pressure $p_s$ [bar]")
    ax.set_ylabel("sprung mass M = F / g [kg]")
    ax.set_title(f"Fig. 4(b): mass regression ({mass_map.model}, degree {mass_map.degree}), "
                 f"{len(set(data.charge.tolist()))} charges")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper left")
    atomic_write(png, lambda fh: fig.savefig(fh, dpi=120, bbox_inches="tight", format="png"))
    plt.close(fig)
    csv_path = png.with_suffix(".csv")
    pred = mass_map.predict(data.p_meas, data.z_meas)

    def write(fh):
        w = csv.writer(fh)
        w.writerow(["kind", "charge", "sweep", "z_m", "p_gauge_Pa", "mass_kg", "z_true_m",
                    "p_true_Pa", "mass_map_kg"])
        for i in range(len(data)):
            w.writerow(["point", int(data.charge[i]), int(data.sweep[i])] +
                       [f"{v:.10g}" for v in (data.z_meas[i], data.p_meas[i], data.mass[i],
                                              data.z[i], data.p[i], pred[i])])
        for h, Mh in lines:
            for pv, mv in zip(pg, Mh):
                w.writerow(["line", -1, 0] + [f"{v:.10g}" for v in (h, pv, mv, h, pv, mv)])

    atomic_write(csv_path, write, text=True)
    return png, csv_path


# ========================================================================================= report
def _with_gas_reading(rig: Rig, reading: str) -> Rig:
    import dataclasses

    r = dataclasses.replace(rig.file.rig, gas_pressure=reading)
    return dataclasses.replace(rig, file=dataclasses.replace(rig.file, rig=r))


def report(rig: Rig, out_dir, seed: int = 2011, readings: int = 200, masses=range(70, 131, 5),
           verbose: bool = True) -> dict:
    """Static test, regression (physics and plain polynomial), Fig. 4(b), the mass-error table,
    and the 2 bar reading of Sec. 5 / ERRATA 6. Writes mass_identification.md / .json and
    figure4b.png / .csv to out_dir; prints the table; returns the JSON content."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise PneugenError(f"report: {out} exists and is not a folder")
    data = simulate_static_test(rig, seed=seed)
    maps = {m: fit_mass_map(data, m) for m in ("physics", "poly")}
    held = simulate_static_test(rig, seed=seed + 1000)
    held_err = {k: _stats(m.predict(held.p_meas, held.z_meas) - held.mass, held.mass)
                for k, m in maps.items()}
    sigma_held = float(np.sqrt(np.mean(mass_reading_std(rig, held.p, held.z) ** 2)))
    table = mass_error_report(rig, masses=masses, readings=readings, seed=seed + 1,
                              mass_map=maps["physics"])
    png, csv_path = figure4b(rig, out / "figure4b.png", data, maps["physics"])
    r = rig.file.rig
    z0 = rig.z0
    two = identify(rig, 2.0e5, z0)
    two_map = float(maps["physics"].predict(2.0e5, z0))
    w_two_map = float(_map_call(_omega_of_mass_function(rig), np.array(2.0e5), np.array(z0),
                                np.array(two_map))[0])
    w_mixed = float(_map_call(_omega_of_mass_function(rig), np.array(2.0e5), np.array(z0),
                              np.array(115.0))[0])
    A0 = float(rig.characteristic.area()(_F(z0)))
    p115 = rig.with_mass(115.0).static_gauge_pressure
    ops = rig.characteristic.operating_values()
    a = maps["physics"].area_coefficients
    f_vs_mass = {}
    for reading in ("absolute", "gauge"):
        rr = _with_gas_reading(rig, reading)
        f_vs_mass[reading] = {f"{m:g}": formulas(rr.with_mass(m)).f_tr for m in (70.0, 115.0, 130.0)}
    seconds = time.perf_counter() - t0
    result = {
        "rig": rig.source, "rig_sha256": rig.sha256, "gas_pressure": r.gas_pressure, "seed": seed,
        "static_test": {"charges_Pa": sorted(set(map(float, data.charge_pressure))),
                        "readings": len(data), "z_span_m": float(np.max(np.abs(data.z - z0))),
                        "exponent": data.exponent},
        "sensors": asdict(rig.file.sensors),
        "regression": {k: m.to_dict() for k, m in maps.items()},
        "regression_held_out": held_err, "sigma_M_expected_held_out_rms": sigma_held,
        "area_fit_vs_rig": {"a0": float(a[0]), "A_s_st": float(ops[S.A_st]),
                            "a1": float(a[1]), "lambda": float(ops[S.lam]), "a2": float(a[2])},
        "error_table": table.rows, "error_table_text": table.table(),
        "two_bar_at_z0": {"p_gauge": 2.0e5, "z": z0, "M_model": float(two.M), "valid": bool(two.valid),
                          "f_tr_model": float(two.f_tr), "omega_tr_model": float(two.omega_tr),
                          "M_map": two_map, "f_tr_map": w_two_map / (2 * math.pi),
                          "p_for_115kg": p115, "A_s_z0": A0,
                          "f_tr_115kg_with_2bar": w_mixed / (2 * math.pi)},
        "f_tr_vs_mass": f_vs_mass,
        "figure": png.name, "figure_csv": csv_path.name, "seconds": seconds,
    }
    md = _markdown(rig, result, maps, table)
    atomic_write(out / "mass_identification.md", lambda fh: fh.write(md), text=True)
    write_json(out / "mass_identification.json", result)
    if verbose:
        print(table.table())
    return result


def _markdown(rig: Rig, res: dict, maps: dict, table: MassErrorReport) -> str:
    two = res["two_bar_at_z0"]
    s = rig.file.sensors
    af = res["area_fit_vs_rig"]
    lines = [
        "# Sprung-mass identification (Sec. 3, Fig. 4(b))", "",
        f"Rig `{res['rig']}` (sha256 {res['rig_sha256'][:12]}), gas pressure: "
        f"{res['gas_pressure']} (ERRATA 4), seed {res['seed']}.", "",
        "Static equilibrium: M g = p_g A_s(z) (gauge pressure times effective area), so a pressure "
        "and a height reading give M, and with it omega_tr (Eq. 9) at that operating point.", "",
        "## Sensors (rig file `[sensors]`)", "",
        f"- pressure gauge: 0..{s.pressure_range:g} Pa, {s.pressure_bits} bits, "
        f"std {s.pressure_accuracy:g} Pa",
        f"- LVDT: +-{s.lvdt_range:g} m about z0, {s.lvdt_bits} bits, std {s.lvdt_accuracy:g} m", "",
        "## Static test and regression (Fig. 4(b))", "",
        f"{len(res['static_test']['charges_Pa'])} charges at z0 "
        f"({', '.join(f'{c / 1e5:.3f}' for c in res['static_test']['charges_Pa'])} bar: "
        f"70..130 kg at z0), height swept z0 +- {res['static_test']['z_span_m'] * 1e3:.1f} mm up "
        f"and down, gas exponent {res['static_test']['exponent']:g}, "
        f"{res['static_test']['readings']} readings.", "",
        "| model | formula | fit rms kg | fit max kg | held-out rms kg | held-out max kg |",
        "|---|---|---|---|---|---|"]
    for k, m in maps.items():
        h = res["regression_held_out"][k]
        lines.append(f"| {k} | `{m.formula()}` | {m.residuals['rms']:.3f} | "
                     f"{m.residuals['max_abs']:.3f} | {h['rms']:.3f} | {h['max_abs']:.3f} |")
    lines += [
        "", f"Expected rms mass error of one reading from the sensors over the held-out test: "
        f"{res['sigma_M_expected_held_out_rms']:.3f} kg. The physics model is used as the map: it "
        f"has the balance's form (exact for a quadratic A_s(z)), 3 parameters, and M(0, z) = 0. "
        f"Its coefficients re-identify the characteristic: a0 = {af['a0']:.6g} m^2 "
        f"(A_s_st = {af['A_s_st']:.6g}), a1 = {af['a1']:.6g} m (lambda = {af['lambda']:.6g}), "
        f"a2 = {af['a2']:.4g} (dimensionless, 0 for the linear Table 1 characteristic).", "",
        f"![Fig. 4(b)]({res['figure']}) (data: [{res['figure_csv']}]({res['figure_csv']}))", "",
        f"## Mass and f_tr error at the static equilibrium ({table.readings} readings per mass)", "",
        "model = `static_reading_function` (M = p A_s(z)/g, Eq. 9 at (p, z)); map = the physics "
        "regression, f_tr from Eq. 9 at (p, z) with the map's mass. dM in kg, df in Hz; sigma_M = "
        "std expected from the sensors.", "", "```", table.table(), "```", "",
        "## The 2 bar reading of Sec. 5 (ERRATA 6)", "",
        f"The paper says 2 bar gauge at z0 = {two['z'] * 1e3:g} mm lifts 115 kg. With Table 1's "
        f"A_s = {two['A_s_z0']:.4g} m^2 that is 2e5 Pa x {two['A_s_z0']:.4g} m^2 = "
        f"{2e5 * two['A_s_z0']:.0f} N, not 115 kg x g = {115 * rig.file.rig.gravity:.0f} N; "
        f"115 kg needs {two['p_for_115kg'] / 1e5:.4f} bar. ERRATA 6: the operating point is computed "
        f"from static equilibrium, and a file stating both numbers gets a warning.", "",
        f"Identification of a 2 bar reading at z0: M = {two['M_model']:.3f} kg (valid = "
        f"{int(two['valid'])}), f_tr = {two['f_tr_model']:.5f} Hz (omega_tr = "
        f"{two['omega_tr_model']:.4f} rad/s); the regression map gives {two['M_map']:.3f} kg, "
        f"f_tr = {two['f_tr_map']:.5f} Hz. The inconsistency matters when the two numbers are "
        f"mixed: Eq. (9) with the stiffnesses of a 2 bar reading and the paper's 115 kg gives "
        f"f_tr = {two['f_tr_115kg_with_2bar']:.4f} Hz "
        f"({100 * (two['f_tr_115kg_with_2bar'] / two['f_tr_model'] - 1):+.1f} % against the "
        f"consistent {two['f_tr_model']:.4f} Hz).", "",
        "## How much the mass matters for f_tr", "",
        "True f_tr (formulas(rig.with_mass(m))) for 70 / 115 / 130 kg:", ""]
    for reading, d in res["f_tr_vs_mass"].items():
        lines.append(f"- {reading} gas pressure: " +
                     ", ".join(f"{m} kg: {f:.5f} Hz" for m, f in d.items()))
    lines += [
        "", "With absolute pressure in the gas law the stiffnesses grow more slowly than M "
        "(K_VS ~ (p_g + p_atm)), so omega_tr falls slightly with mass; in the literal gauge "
        "reading every stiffness is proportional to p_g = M g / A_s and omega_tr does not depend "
        "on M at all at fixed z0.", "",
        f"Runtime: {res['seconds']:.2f} s.", ""]
    return "\n".join(lines)


# ============================================================== the firmware's start-up reading
def startup_counts(rig: Rig, p_gauge: float | None = None, x: float = 0.0,
                   n: int | None = None) -> tuple[int, int, int]:
    """What the firmware sums at power-on (`[firmware] startup_time`): n readings of the
    pressure sensor and the LVDT, as ADC counts, of the rig at rest (default: at its operating
    point, the LVDT at its zero). Returns (pressure_sum, lvdt_sum, n)."""
    from ..config.timing import Timing
    from ..sim.sensors import lvdt_counts, pressure_counts

    s = rig.file.sensors
    n = n or Timing.of(rig).startup
    p = rig.static_gauge_pressure if p_gauge is None else p_gauge
    return int(pressure_counts(p, s)) * n, int(lvdt_counts(x, s)) * n, n


def reading_from_counts(rig: Rig, pressure_sum: int, lvdt_sum: int, n: int) -> tuple[float, float]:
    """(p_gauge, z) from summed counts, as the firmware's `pneugen_init_counts` computes them
    (here in double): height = z0 + the LVDT's displacement."""
    s = rig.file.sensors
    p = pressure_sum / n * (s.pressure_range / 2**s.pressure_bits)
    x = (lvdt_sum - n * 2 ** (s.lvdt_bits - 1)) / n * (2 * s.lvdt_range / 2**s.lvdt_bits)
    return p, rig.z0 + x


def startup_rig(rig: Rig) -> Rig:
    """The rig as the firmware's controller knows it after start-up: the model file with the
    sprung mass of the quantised static reading (the rig itself if that reading is refused)."""
    p, z = reading_from_counts(rig, *startup_counts(rig))
    ident = identify(rig, p, z)
    return rig.with_mass(float(ident.M)) if bool(ident.valid) else rig
