"""Rig model files (TOML, SI units): schema, loading, validation, and the loaded `Rig`.

    [rig]         M, z0, g, p_atm, n, mu, gas-pressure reading, optional stated static pressure
    [air_spring]  A_s, lambda, V_s, kappa at z0 (or a measured curve), structural damping, range
    [reservoir]   V_r
    [[pipe]]      name, C_r (or diameter + length, Eq. 2)
    [estimator]   the windowed algebraic frequency estimator (optional; defaults)
    [controller]  the pipe-switching controller (optional; defaults)
    [sensors]     LVDT and pressure sensor ranges, ADC bits, static accuracy (optional)
    [firmware]    the rig controller's start-up, recovery and watchdog times (optional)

Every value is checked on loading; a problem is one line naming the file, key, value and rule.
The static operating point comes from equilibrium: p_g = M g / A_s(z0).
"""

from __future__ import annotations

import hashlib
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

from ..errors import ModelFileError
from ..config.valves import ValvesConfig, moved_key_problem
from ..control.config import ControllerConfig
from ..estimators.config import EstimatorConfig
from ..firmware.config import FirmwareConfig
from ..sim.sensors import SensorsConfig
from ..schema import build, check_fields, in_range, nonempty, nonnegative, one_of, param, positive, strictly_increasing
from . import symbols as S
from .characteristic import LinearCharacteristic, PolynomialCharacteristic
from .pipe import restriction_from_size

DEFAULT_MODEL = Path(__file__).resolve().parents[2] / "models" / "nieto2011.toml"
PRESSURE_TOLERANCE = 0.02  # a stated static pressure may differ from M g / A_s by this much
DEFAULT_HALF_RANGE = 0.025  # m: the paper's static test moves z0 +- 25 mm


class RigFileWarning(UserWarning):
    """A rig file that loads but states something inconsistent (e.g. mass vs pressure)."""


# ------------------------------------------------------------------------------------ the tables
@dataclass(frozen=True)
class RigTable:
    sprung_mass: float = param("kg", positive, doc="M, sprung mass")
    height: float = param("m", positive, doc="z0, static air-spring height")
    gravity: float = param("m/s^2", positive, default=9.81, doc="g")
    atmospheric_pressure: float = param("Pa", positive, default=101325.0, doc="p_atm")
    temperature: float = param("K", positive, default=293.15, doc="air temperature")
    polytropic_exponent: float = param("", in_range(1.0, 1.67), default=1.0,
                                       doc="n: 1 = isothermal (the paper's gamma, ERRATA 5)")
    air_viscosity: float = param("Pa s", positive, default=1.81e-5, doc="mu")
    gas_pressure: str = param("", one_of("absolute", "gauge"), default="absolute",
                              doc="pressure in gas law and pipe flow (ERRATA 4)")
    static_gauge_pressure: float | None = param("Pa", positive, default=None,
                                                doc="optional stated p_g; checked against M g / A_s")
    name: str = param("", default="", doc="short rig name")
    description: str = param("", default="", doc="free text")


@dataclass(frozen=True)
class MeasuredCurve:
    height: tuple[float, ...] = param("m", nonempty, strictly_increasing, doc="z of each point")
    area: tuple[float, ...] = param("m^2", nonempty, doc="A_s at each height")
    volume: tuple[float, ...] = param("m^3", nonempty, doc="V_s at each height")
    degree: int = param("", in_range(1, 5), default=3, doc="degree of the least-squares fit")

    def check(self) -> str | None:
        if not len(self.height) == len(self.area) == len(self.volume):
            return "height, area and volume must have the same length"
        if len(self.height) <= self.degree:
            return f"needs more than degree = {self.degree} points (got {len(self.height)})"
        return None


@dataclass(frozen=True)
class AirSpringTable:
    effective_area: float | None = param("m^2", positive, default=None, doc="A_s at z0")
    effective_area_slope: float | None = param("m", default=None, doc="lambda = dA_s/dz at z0")
    volume: float | None = param("m^3", positive, default=None, doc="V_s at z0")
    volume_slope: float | None = param("m^2", positive, default=None, doc="kappa = dV_s/dz at z0")
    damping: float = param("N s/m", nonnegative, default=0.0,
                           doc="structural damping of the bellows (0 = the paper's model)")
    height_min: float | None = param("m", positive, default=None, doc="lowest valid z (z0 - 25 mm)")
    height_max: float | None = param("m", positive, default=None, doc="highest valid z (z0 + 25 mm)")
    measured: MeasuredCurve | None = param("", default=None, doc="measured A_s(z), V_s(z) table")

    _LINEAR = ("effective_area", "effective_area_slope", "volume", "volume_slope")

    def check(self) -> str | None:
        given = [k for k in self._LINEAR if getattr(self, k) is not None]
        if self.measured is None and len(given) != 4:
            missing = [k for k in self._LINEAR if k not in given]
            return "missing " + ", ".join(missing) + " (or give a [air_spring.measured] curve)"
        if self.measured is not None and given:
            return "give either " + ", ".join(given) + " or [air_spring.measured], not both"
        return None


@dataclass(frozen=True)
class ReservoirTable:
    volume: float = param("m^3", positive, doc="V_r")


@dataclass(frozen=True)
class PipeTable:
    name: str = param("", nonempty, doc="pipe name, used in modes (passive:<name>)")
    restriction: float | None = param("m^5/(N s)", positive, default=None, doc="C_r")
    diameter: float | None = param("m", positive, default=None,
                                   doc="D_p (with length for Eq. 2, or with restriction for the "
                                       "Reynolds/Mach checks)")
    length: float | None = param("m", positive, default=None, doc="l_p (with diameter, Eq. 2)")

    def check(self) -> str | None:
        given = (self.restriction is not None, self.diameter is not None, self.length is not None)
        if all(given):
            return (f"pipe {self.name!r}: restriction, diameter and length over-determine it "
                    f"(Eq. 2): give two of them at most")
        if self.restriction is None and not (given[1] and given[2]):
            return f"pipe {self.name!r}: give restriction, or both diameter and length"
        if self.restriction is not None and given[2]:
            return f"pipe {self.name!r}: give restriction or diameter + length, not both"
        return None


@dataclass(frozen=True)
class RigFile:
    rig: RigTable = param("")
    air_spring: AirSpringTable = param("")
    reservoir: ReservoirTable = param("")
    pipe: tuple[PipeTable, ...] = param("", nonempty, doc="one [[pipe]] table per pipe")
    estimator: EstimatorConfig = param("", default=EstimatorConfig(),
                                       doc="the frequency estimator (defaults if absent)")
    controller: ControllerConfig = param("", default=ControllerConfig(),
                                         doc="the switching controller (defaults if absent)")
    firmware: FirmwareConfig = param("", default=FirmwareConfig(),
                                     doc="the rig firmware (defaults if absent)")
    sensors: SensorsConfig = param("", default=SensorsConfig(),
                                   doc="LVDT and pressure sensor (defaults if absent)")
    valves: ValvesConfig = param("", default=ValvesConfig(),
                                 doc="the valves: delay, travel, all shut allowed (defaults)")

    def check(self) -> str | None:
        names = [p.name for p in self.pipe]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            return "pipe names must be unique (repeated: " + ", ".join(dup) + ")"
        if self.controller.safe_pipe and self.controller.safe_pipe not in names:
            return (f"[controller] safe_pipe = {self.controller.safe_pipe!r}: no such pipe "
                    f"(pipes: {', '.join(names)})")
        return None


# --------------------------------------------------------------------------------- the loaded rig
@dataclass(frozen=True)
class Pipe:
    name: str
    restriction: float  # C_r, m^5/(N s)
    diameter: float | None = None  # m, if known (Reynolds and Mach checks)


@dataclass(frozen=True)
class Rig:
    """A validated rig: parameters in SI units and the operating point from static equilibrium."""

    file: RigFile
    source: str
    sha256: str
    characteristic: LinearCharacteristic | PolynomialCharacteristic
    pipes: tuple[Pipe, ...]

    # ---- parameters with the paper's names
    @property
    def M(self) -> float:
        return self.file.rig.sprung_mass

    @property
    def z0(self) -> float:
        return self.file.rig.height

    @property
    def estimator(self) -> EstimatorConfig:
        return self.file.estimator

    @property
    def static_gauge_pressure(self) -> float:
        """p_g = M g / A_s(z0): the gauge pressure that holds the mass at z0 (Pa)."""
        return self.M * self.file.rig.gravity / self.characteristic.operating_values()[S.A_st]

    @property
    def gas_datum(self) -> float:
        """p_0: 0 for absolute pressure in the gas law, p_atm for the paper's literal reading."""
        return 0.0 if self.file.rig.gas_pressure == "absolute" else self.file.rig.atmospheric_pressure

    def pipe(self, name: str) -> Pipe:
        for p in self.pipes:
            if p.name == name:
                return p
        known = ", ".join(p.name for p in self.pipes)
        raise ModelFileError(f"{self.source}: no pipe named {name!r} (pipes: {known})")

    def values(self, C_r: float | None = None, **override) -> dict:
        """Numeric values of the model symbols, for substitution into derived expressions."""
        r = self.file.rig
        P_g = self.static_gauge_pressure
        vals = {S.M: r.sprung_mass, S.g: r.gravity, S.p_atm: r.atmospheric_pressure,
                S.p_0: self.gas_datum, S.n: r.polytropic_exponent, S.mu: r.air_viscosity,
                S.z_0: r.height, S.V_r: self.file.reservoir.volume,
                S.c_s: self.file.air_spring.damping, S.P_g: P_g,
                S.P_gas: P_g + r.atmospheric_pressure - self.gas_datum}
        vals.update(self.characteristic.operating_values())
        if C_r is not None:
            vals[S.C_r] = C_r
        for k, v in override.items():
            vals[getattr(S, k)] = v
        return vals

    def with_mass(self, mass: float) -> "Rig":
        """The same rig carrying another sprung mass (operating point recomputed)."""
        import dataclasses

        rig = dataclasses.replace(self.file.rig, sprung_mass=mass, static_gauge_pressure=None)
        return dataclasses.replace(self, file=dataclasses.replace(self.file, rig=rig))

    def with_controller(self, **changes) -> "Rig":
        """The same rig with other [controller] settings (e.g. law="paper"), checked."""
        return self._with_table("controller", changes)

    def with_valves(self, **changes) -> "Rig":
        """The same rig with other [valves] settings (e.g. delay=0.02), checked."""
        return self._with_table("valves", changes)

    def _with_table(self, name: str, changes: dict) -> "Rig":
        import dataclasses

        t = dataclasses.replace(getattr(self.file, name), **changes)
        problem = check_fields(t)
        if problem:
            raise ModelFileError(f"{self.source}: [{name}] {problem}")
        return dataclasses.replace(self, file=dataclasses.replace(self.file, **{name: t}))

    def with_estimator(self, **changes) -> "Rig":
        """The same rig with other [estimator] settings (e.g. kind="chirp"), checked."""
        import dataclasses

        est = dataclasses.replace(self.file.estimator, **changes)
        problem = est.check()
        if problem:
            raise ModelFileError(f"{self.source}: [estimator] {problem}")
        return dataclasses.replace(self, file=dataclasses.replace(self.file, estimator=est))


def _characteristic(f: RigFile, source: str):
    a, z0 = f.air_spring, f.rig.height
    z_min = a.height_min if a.height_min is not None else max(z0 - DEFAULT_HALF_RANGE, 1e-3)
    z_max = a.height_max if a.height_max is not None else z0 + DEFAULT_HALF_RANGE
    if not z_min < z0 < z_max:
        raise ModelFileError(f"{source}: [rig] height = {z0}: must lie inside the valid range "
                             f"[air_spring] height_min..height_max = {z_min}..{z_max} m")
    if a.measured is None:
        ch = LinearCharacteristic(z0=z0, z_min=z_min, z_max=z_max, area0=a.effective_area,
                                  area_slope=a.effective_area_slope, volume0=a.volume,
                                  volume_slope=a.volume_slope)
    else:
        m = a.measured
        if not (m.height[0] <= z_min and z_max <= m.height[-1]):
            raise ModelFileError(f"{source}: [air_spring.measured] height covers {m.height[0]}.."
                                 f"{m.height[-1]} m: must cover the valid range {z_min}..{z_max} m")
        ch = PolynomialCharacteristic.fit(z0, m.height, m.area, m.volume, m.degree, z_min, z_max)
    zz = np.linspace(z_min, z_max, 201)
    area, vol = ch.sample(zz)
    for label, arr in (("effective area A_s(z)", area), ("volume V_s(z)", vol)):
        if np.any(arr <= 0):
            zbad = zz[np.argmax(arr <= 0)]
            raise ModelFileError(f"{source}: [air_spring] {label} = {arr[np.argmax(arr <= 0)]:.4g} "
                                 f"at z = {zbad:.4f} m: must stay > 0 over the valid height range")
    return ch


def parse_rig(text: str, source: str = "<string>", raw: bytes | None = None) -> Rig:
    """Validate a rig file's text and return the Rig (warnings through RigFileWarning)."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ModelFileError(f"{source}: not valid TOML: {e}") from None
    moved = moved_key_problem(table.get("controller", {}) if isinstance(table, dict) else {})
    if moved:
        raise ModelFileError(f"{source}: {moved}")
    f: RigFile = build(RigFile, table, source)
    ch = _characteristic(f, source)
    pipes = []
    for p in f.pipe:
        C_r = p.restriction
        if C_r is None:
            C_r = restriction_from_size(p.diameter, p.length, f.rig.air_viscosity)
        pipes.append(Pipe(p.name, C_r, p.diameter))
    digest = hashlib.sha256(raw if raw is not None else text.encode()).hexdigest()
    rig = Rig(file=f, source=source, sha256=digest, characteristic=ch, pipes=tuple(pipes))
    stated = f.rig.static_gauge_pressure
    if stated is not None:
        p_eq = rig.static_gauge_pressure
        rel = abs(stated - p_eq) / p_eq
        if rel > PRESSURE_TOLERANCE:
            A0 = ch.operating_values()[S.A_st]
            warnings.warn(
                f"{source}: [rig] static_gauge_pressure = {stated:.6g} Pa disagrees with "
                f"M g / A_s = {f.rig.sprung_mass:g} kg x {f.rig.gravity:g} m/s^2 / {A0:.4g} m^2 = "
                f"{p_eq:.6g} Pa by {100 * rel:.1f} % (> {100 * PRESSURE_TOLERANCE:g} %); "
                f"using the equilibrium value", RigFileWarning, stacklevel=2)
    return rig


def load_rig(path: str | Path | None = None) -> Rig:
    """Load and validate a rig model file (default: models/nieto2011.toml)."""
    p = Path(path) if path is not None else DEFAULT_MODEL
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ModelFileError(f"model file not found: {p}") from None
    except IsADirectoryError:
        raise ModelFileError(f"model file is a directory: {p}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelFileError(f"{p}: not a UTF-8 text file") from None
    return parse_rig(text, str(p), raw)


def symbols_used() -> tuple[sp.Symbol, ...]:
    """The parameter symbols `Rig.values` provides (for checks that nothing is left free)."""
    return (S.M, S.g, S.p_atm, S.p_0, S.n, S.mu, S.z_0, S.V_r, S.c_s, S.P_g, S.P_gas,
            S.A_st, S.lam, S.V_st, S.kappa)
