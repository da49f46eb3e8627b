"""The paper's static test (Sec. 3): charge the suspension, move the height slowly over
z0 +- 25 mm, record pressure, height and force with the sensors' noise.

Sensor model (assumptions; the paper names the instruments only): the pressure gauge reads gauge
pressure p + N(0, pressure_accuracy^2), clipped to 0..pressure_range and quantised to
pressure_bits; the LVDT is centred at z0 and reads z - z0 + N(0, lvdt_accuracy^2), clipped to
+-lvdt_range and quantised to lvdt_bits (`pneugen.model.sensors.quantize`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..errors import PneugenError
from ..model.rigfile import Rig
from ..model.sensors import quantize
from .common import as_array, exact_float, is_finite

DEFAULT_CHARGE_MASSES = (70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0)  # kg at z0 (Sec. 3: 70-130)


def sensor_readings(rig: Rig, p_true: np.ndarray, z_true: np.ndarray, rng: np.random.Generator):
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
    A0 = float(rig.characteristic.area()(exact_float(rig.z0)))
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
        charges = as_array(charge_pressures, "charge_pressures").ravel()
        if charges.size == 0:
            raise PneugenError("static test: charge_pressures is empty (give at least one charge)")
        if not np.all(np.isfinite(charges)) or np.any(charges <= 0):
            raise PneugenError(f"static test: charge_pressures = {charges.tolist()}: each must be a "
                               f"finite gauge pressure > 0 Pa")
    if not is_finite(z_span) or z_span <= 0:
        raise PneugenError(f"static test: z_span = {z_span}: must be a finite height > 0 m")
    tol = 1e-12
    if rig.z0 - z_span < ch.z_min - tol or rig.z0 + z_span > ch.z_max + tol:
        raise PneugenError(f"static test: z0 +- z_span = {rig.z0 - z_span:.4g}..{rig.z0 + z_span:.4g}"
                           f" m leaves the characteristic's range {ch.z_min:.4g}..{ch.z_max:.4g} m")
    if not isinstance(points, (int, np.integer)) or isinstance(points, bool) or points < 2:
        raise PneugenError(f"static test: points = {points!r}: must be an integer >= 2")
    if not is_finite(exponent) or not 1.0 <= exponent <= 1.67:
        raise PneugenError(f"static test: exponent = {exponent}: must lie in 1..1.67")
    if not is_finite(force_accuracy) or force_accuracy < 0:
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
        pm, zm = sensor_readings(rig, p, zpath, rng)
        Fm = F + force_accuracy * rng.standard_normal(F.shape) if force_accuracy > 0 else F.copy()
        for k, v in (("charge", np.full(zpath.shape, i)), ("charge_pressure", np.full(zpath.shape, pc)),
                     ("sweep", sweep), ("z", zpath), ("p", p), ("force", F), ("z_meas", zm),
                     ("p_meas", pm), ("force_meas", Fm)):
            cols[k].append(np.asarray(v, float))
    arr = {k: np.concatenate(v) for k, v in cols.items()}
    arr["charge"] = arr["charge"].astype(int)
    return StaticTest(**arr, gravity=float(r.gravity), z0=float(rig.z0), exponent=float(exponent),
                      seed=seed)
