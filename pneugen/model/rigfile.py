"""Rig model files (TOML, SI units): loading, validation, and the loaded `Rig`.

The tables and their rules are `config.rig.RigFile` (the configuration floor). Every value is checked on loading; a problem is one line naming the file, key, value and rule.
The static operating point comes from equilibrium: p_g = M g / A_s(z0).
"""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

from ..config.estimator import EstimatorConfig
from ..config.rig import RigFile
from ..config.schema import build, replace_checked
from ..errors import ModelFileError
from ..config.valves import moved_key_problem
from ..util import read_input
from . import symbols as S
from .characteristic import LinearCharacteristic, PolynomialCharacteristic
from .flow import Connection
from .pipe import restriction_from_size

DEFAULT_MODEL = Path(__file__).resolve().parents[2] / "models" / "nieto2011.toml"
PRESSURE_TOLERANCE = 0.02  # a stated static pressure may differ from M g / A_s by this much
DEFAULT_HALF_RANGE = 0.025  # m: the paper's static test moves z0 +- 25 mm
MAX_MODEL_BYTES = 2**20  # a model file larger than this is refused unread


class RigFileWarning(UserWarning):
    """A rig file that loads but states something inconsistent (e.g. mass vs pressure)."""


# --------------------------------------------------------------------------------- the loaded rig
@dataclass(frozen=True)
class Pipe:
    name: str
    restriction: float  # C_r, m^5/(N s)
    diameter: float | None = None  # m, if known (Reynolds and Mach checks)
    connection: Connection | None = None  # a physical law (flow != "laminar"), else Eq. 2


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
        """[estimator], its sample_limit defaulting to the LVDT's range ([sensors])."""
        est = self.file.estimator
        if est.sample_limit is None:
            est = dataclasses.replace(est, sample_limit=self.file.sensors.lvdt_range)
        return est

    @property
    def static_gauge_pressure(self) -> float:
        """p_g = M g / A_s(z0): the gauge pressure that holds the mass at z0 (Pa)."""
        return self.M * self.file.rig.gravity / self.characteristic.operating_values()[S.A_st]

    @property
    def gas_datum(self) -> float:
        """p_0: 0 for absolute pressure in the gas law, p_atm for the paper's literal reading."""
        return 0.0 if self.file.rig.gas_pressure == "absolute" else self.file.rig.atmospheric_pressure

    @property
    def physical(self) -> bool:
        """True when any pipe has a physical flow law (the plant then takes valve openings)."""
        return any(p.connection is not None for p in self.pipes)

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
        """The same rig carrying another sprung mass (operating point recomputed), checked."""
        rig = replace_checked(self.file.rig, "[rig]", self.source, sprung_mass=mass,
                              static_gauge_pressure=None)
        return dataclasses.replace(self, file=dataclasses.replace(self.file, rig=rig))

    def with_controller(self, **changes) -> "Rig":
        """The same rig with other [controller] settings (e.g. law="paper"), checked."""
        return self._with_table("controller", changes)

    def with_valves(self, **changes) -> "Rig":
        """The same rig with other [valves] settings (e.g. delay=0.02), checked."""
        return self._with_table("valves", changes)

    def _with_table(self, name: str, changes: dict) -> "Rig":
        t = replace_checked(getattr(self.file, name), f"[{name}]", self.source, **changes)
        return dataclasses.replace(self, file=dataclasses.replace(self.file, **{name: t}))

    def with_estimator(self, **changes) -> "Rig":
        """The same rig with other [estimator] settings (e.g. kind="chirp"), checked."""
        return self._with_table("estimator", changes)

    def with_damping(self, damping: float) -> "Rig":
        """The same rig with another structural damping of the air spring (N s/m), checked."""
        a = replace_checked(self.file.air_spring, "[air_spring]", self.source, damping=damping)
        return dataclasses.replace(self, file=dataclasses.replace(self.file, air_spring=a))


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


def check_static_reading(rig: Rig) -> None:
    """The static gauge pressure M g / A_s(z0) within the pressure sensor's full scale: the
    board reads the sprung mass from it at power-on (Sec. 3), and its firmware refuses to start
    on a sensor at its rail (`init_implausible`, `pressure_range`); one line otherwise. Checked
    where the board is in the loop (the closed loops, the generated C), not on loading: the
    physics of a heavier rig (formulas, transmissibility) does not need its sensor."""
    source = rig.source
    p_g, top = rig.static_gauge_pressure, rig.file.sensors.pressure_range
    if p_g >= top:
        f = rig.file.rig
        raise ModelFileError(
            f"{source}: [rig] sprung_mass = {f.sprung_mass:g} kg needs a static gauge pressure "
            f"M g / A_s = {p_g:.4g} Pa, at or above the pressure sensor's full scale [sensors] "
            f"pressure_range = {top:g} Pa: the board's start-up reading (Sec. 3) saturates "
            f"(a lighter mass, a larger effective_area or a sensor of a wider range)")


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
        conn = None
        if p.flow != "laminar":
            conn = Connection(p.flow, p.diameter, p.length, p.roughness, p.K_in, p.K_out,
                              p.valve_C, p.valve_b, p.valve_m, p.inertance)
        pipes.append(Pipe(p.name, C_r, p.diameter, conn))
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
    raw = read_input(p, MAX_MODEL_BYTES, "model file", ModelFileError)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelFileError(f"{p}: not a UTF-8 text file") from None
    return parse_rig(text, str(p), raw)


def symbols_used() -> tuple[sp.Symbol, ...]:
    """The parameter symbols `Rig.values` provides (for checks that nothing is left free)."""
    return (S.M, S.g, S.p_atm, S.p_0, S.n, S.mu, S.z_0, S.V_r, S.c_s, S.P_g, S.P_gas,
            S.A_st, S.lam, S.V_st, S.kappa)
