"""The tables of a rig model file (TOML, SI units), as typed dataclasses.

    [rig]         M, z0, g, p_atm, n, mu, gas-pressure reading, optional stated static pressure
    [air_spring]  A_s, lambda, V_s, kappa at z0 (or a measured curve), structural damping, range
    [reservoir]   V_r
    [[pipe]]      name, C_r (or diameter + length, Eq. 2)
    [estimator]   the windowed algebraic frequency estimator (`config.estimator`)
    [controller]  the valve law (`config.controller`)
    [sensors]     LVDT and pressure sensor ranges, ADC bits, static accuracy (`config.sensors`)
    [firmware]    the rig controller's start-up, recovery and watchdog times (`config.firmware`)

Loading and the derived operating point are in `model.rigfile`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .controller import ControllerConfig
from .estimator import EstimatorConfig
from .firmware import FirmwareConfig
from .schema import (at_most, each, identifier, optional_identifier, in_range, nonempty, one_of, param,
                     strictly_increasing, text_line)
from .sensors import SensorsConfig
from .valves import ValvesConfig

FLOW_LAWS = ("laminar", "pipe", "valve", "valve+pipe")
MAX_PIPES = 8  # the board's valve outputs (firmware/src/hal_stm32f4.c, README "Lab")


@dataclass(frozen=True)
class RigTable:
    sprung_mass: float = param("kg", in_range(0.1, 5000), doc="M, sprung mass")
    height: float = param("m", in_range(0.005, 2), doc="z0, static air-spring height")
    gravity: float = param("m/s^2", in_range(1, 30), default=9.81, doc="g")
    atmospheric_pressure: float = param("Pa", in_range(5e4, 1.2e5), default=101325.0,
                                       doc="p_atm")
    temperature: float = param("K", in_range(200, 400), default=293.15, doc="air temperature")
    polytropic_exponent: float = param("", in_range(1.0, 1.67), default=1.0,
                                       doc="n: 1 = isothermal (the paper's gamma, ERRATA 5)")
    air_viscosity: float = param("Pa s", in_range(1e-6, 1e-4), default=1.81e-5, doc="mu")
    gas_pressure: str = param("", one_of("absolute", "gauge"), default="absolute",
                              doc="pressure in gas law and pipe flow (ERRATA 4)")
    static_gauge_pressure: float | None = param("Pa", in_range(1e3, 2e6), default=None,
                                                doc="optional stated p_g; checked against M g / A_s")
    name: str = param("", optional_identifier, default="", doc="short rig name (in C: a name)")
    description: str = param("", text_line(200), default="", doc="free text")


@dataclass(frozen=True)
class MeasuredCurve:
    height: tuple[float, ...] = param("m", nonempty, strictly_increasing, each(in_range(1e-3, 2)),
                                      doc="z of each point")
    area: tuple[float, ...] = param("m^2", nonempty, each(in_range(1e-5, 1)),
                                    doc="A_s at each height")
    volume: tuple[float, ...] = param("m^3", nonempty, each(in_range(1e-6, 1)),
                                      doc="V_s at each height")
    degree: int = param("", in_range(1, 5), default=3, doc="degree of the least-squares fit")

    def check(self) -> str | None:
        if not len(self.height) == len(self.area) == len(self.volume):
            return "height, area and volume must have the same length"
        if len(self.height) <= self.degree:
            return f"needs more than degree = {self.degree} points (got {len(self.height)})"
        return None


@dataclass(frozen=True)
class AirSpringTable:
    effective_area: float | None = param("m^2", in_range(1e-5, 1), default=None, doc="A_s at z0")
    effective_area_slope: float | None = param("m", in_range(-1, 1), default=None,
                                               doc="lambda = dA_s/dz at z0")
    volume: float | None = param("m^3", in_range(1e-6, 1), default=None, doc="V_s at z0")
    volume_slope: float | None = param("m^2", in_range(1e-5, 10), default=None,
                                       doc="kappa = dV_s/dz at z0")
    damping: float = param("N s/m", in_range(0, 1e5), default=0.0,
                           doc="structural damping of the bellows (0 = the paper's model)")
    friction: float = param("N", in_range(0, 1e4), default=0.0,
                            doc="F_c: Coulomb friction of bellows and guides, F_c tanh(z'/v_eps)")
    friction_velocity: float = param("m/s", in_range(1e-5, 1), default=1e-3,
                                     doc="v_eps: velocity over which the friction turns over")
    stop_stiffness: float = param("N/m", in_range(0, 1e8), default=0.0,
                                  doc="bump stops at height_min/height_max (0: none, a run stops "
                                      "when the height leaves the range)")
    stop_damping: float = param("N s/m", in_range(0, 1e5), default=0.0,
                                doc="damping of the bump stops while in contact")
    height_min: float | None = param("m", in_range(1e-3, 2), default=None,
                                     doc="lowest valid z (z0 - 25 mm)")
    height_max: float | None = param("m", in_range(1e-3, 2), default=None,
                                     doc="highest valid z (z0 + 25 mm)")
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
    volume: float = param("m^3", in_range(1e-5, 1), doc="V_r")


@dataclass(frozen=True)
class PipeTable:
    name: str = param("", identifier, doc="pipe name: in modes (passive:<name>) and in C")
    restriction: float | None = param("m^5/(N s)", in_range(1e-13, 1e-2), default=None, doc="C_r")
    diameter: float | None = param("m", in_range(1e-4, 0.1), default=None,
                                   doc="D_p (with length for Eq. 2, or with restriction for the "
                                       "Reynolds/Mach checks)")
    length: float | None = param("m", in_range(1e-3, 100), default=None,
                                 doc="l_p (with diameter, Eq. 2)")
    flow: str = param("", one_of(*FLOW_LAWS), default="laminar",
                      doc="connection law: laminar (Eq. 2), pipe (Churchill friction, choking), "
                          "valve (ISO 6358-1), valve+pipe (in series); docs/model.md")
    roughness: float = param("m", in_range(0, 1e-3), default=1.5e-6,
                             doc="wall roughness (pipe laws; 1.5 um: drawn tube)")
    K_in: float = param("", in_range(0, 5), default=0.5, doc="entry loss coefficient (pipe laws)")
    K_out: float = param("", in_range(0, 5), default=1.0, doc="exit loss coefficient (pipe laws)")
    valve_C: float | None = param("m^3/(s Pa)", in_range(1e-12, 1e-5), default=None,
                                  doc="ISO 6358 sonic conductance C (1 dm^3/(s bar) = 1e-8)")
    valve_b: float = param("", in_range(0.05, 0.95), default=0.35,
                           doc="ISO 6358 critical pressure ratio b")
    valve_m: float = param("", in_range(0.2, 1.0), default=0.5, doc="ISO 6358 subsonic index m")
    inertance: bool = param("", default=False,
                            doc="air-column inertance I = rho L / A (valve+pipe only): the tube's "
                                "mass flow and the pressure of its volume A L become states "
                                "(false: quasi-steady, today's numbers); docs/model.md")

    def check(self) -> str | None:
        if self.inertance and self.flow != "valve+pipe":
            return (f"pipe {self.name!r}: inertance = true needs flow = \"valve+pipe\" (the "
                    f"valve in series closes the air column; got flow = {self.flow!r})")
        if self.flow != "laminar":
            return self._check_physical()
        given = (self.restriction is not None, self.diameter is not None, self.length is not None)
        if all(given):
            return (f"pipe {self.name!r}: restriction, diameter and length over-determine it "
                    f"(Eq. 2): give two of them at most")
        if self.restriction is None and not (given[1] and given[2]):
            return f"pipe {self.name!r}: give restriction, or both diameter and length"
        if self.restriction is not None and given[2]:
            return f"pipe {self.name!r}: give restriction or diameter + length, not both"
        return None

    def _check_physical(self) -> str | None:
        if self.diameter is None or self.length is None:
            return f"pipe {self.name!r}: flow = {self.flow!r} needs diameter and length"
        if self.restriction is not None:
            return (f"pipe {self.name!r}: flow = {self.flow!r} takes no restriction (its "
                    f"laminar C_r follows from diameter and length, Eq. 2)")
        if "valve" in self.flow and self.valve_C is None:
            return f"pipe {self.name!r}: flow = {self.flow!r} needs valve_C"
        return None


@dataclass(frozen=True)
class RigFile:
    rig: RigTable = param("")
    air_spring: AirSpringTable = param("")
    reservoir: ReservoirTable = param("")
    pipe: tuple[PipeTable, ...] = param("", nonempty, at_most(MAX_PIPES),
                                        doc="one [[pipe]] table per pipe (one valve output each)")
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
