"""The rig plant for simulation: fixed-step SDIRK3 steps (loop) and CVODES (reference).

States xi = (x, v, p_s, p_r): sprung-mass displacement from static equilibrium and velocity,
absolute spring and reservoir pressures. The open restriction C_r is a parameter (sum of the
open pipes; 0 = all valves closed), ramped linearly over a step when a valve moves.

Assumption checks of Sec. 2.1, evaluated along a run (`assumption_monitor`): the pipe's Reynolds
number Re = 4 mdot / (pi D mu) < 2300 and Mach number < 0.3 (only for pipes whose diameter is
known), and the height z inside [height_min, height_max] where A_s(z), V_s(z) are valid.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.flow import R_AIR
from ..model.plant import (connection_flows, equilibrium, physical_plant_expressions,
                           inertive_pipes, physical_plant_jacobian, plant_expressions, state_size)
from ..model.rigfile import Rig
from .integrator import hermite, sdirk3_step
from .native import native

NATIVE_MIN_WORK = 1e9  # VM instructions of a run above which the step is compiled (~5 s of VM)


@dataclass(frozen=True)
class Plant:
    rig: Rig
    rhs: ca.Function  # (xi, u, C_r) -> dxi; physical rig: (xi, u, w) (`valve_inputs`)
    force: ca.Function  # (xi, u) -> spring force on the mass, N
    dt: float
    substeps: int
    step: ca.Function  # one sample: (xi, y0, yd0, y1, yd1, C0, C1) -> xi (C0, C1: w if physical)
    fJ: ca.Function | None = None  # (xi, u, w) -> (rhs, Jacobian) of a physical rig
    newton: int = 2

    @property
    def x0(self) -> np.ndarray:
        return equilibrium(self.rig)

    @property
    def nx(self) -> int:
        """State size: 4, plus 2 per inertive pipe (`model.plant.state_size`)."""
        return state_size(self.rig)

    def runner(self, n_steps: int) -> ca.Function:
        """The step to evaluate `n_steps` times numerically: compiled to C (`sim.native`, the
        same operations, bit for bit) when the run is long enough to repay the compilation,
        else `step` in CasADi's virtual machine."""
        if n_steps * self.step.n_instructions() < NATIVE_MIN_WORK:
            return self.step
        return _native_step(self) or self.step


def _sample_step(f: ca.Function, fJ: ca.Function | None, dt: float, substeps: int, newton: int,
                 sym=ca.SX) -> ca.Function:
    """One sample of dt made of `substeps` SDIRK steps, inputs interpolated inside the sample."""
    npar, nx = f.size1_in(2), f.size1_in(0)
    sub = sdirk3_step(f, dt / substeps, newton, "rig_substep", fJ, sym)
    x0 = sym.sym("x0", nx)
    y0, yd0, y1, yd1 = (sym.sym(n) for n in ("y0", "yd0", "y1", "yd1"))
    c0, c1 = sym.sym("C0", npar), sym.sym("C1", npar)
    x = x0
    for k in range(substeps):
        sa, sb = k / substeps, (k + 1) / substeps
        ya, yda = hermite(sa, dt, y0, yd0, y1, yd1)
        yb, ydb = hermite(sb, dt, y0, yd0, y1, yd1)
        x = sub(x, ya, yda, yb, ydb, c0 + sa * (c1 - c0), c0 + sb * (c1 - c0))
    return ca.Function("rig_step", [x0, y0, yd0, y1, yd1, c0, c1], [x],
                       ["xi", "y0", "yd0", "y1", "yd1", "C0", "C1"], ["xi_next"])


@functools.lru_cache(maxsize=16)
def _build(rig: Rig, dt: float, substeps: int, newton: int) -> Plant:
    xi, u, cr, rhs, force = (physical_plant_expressions if rig.physical else plant_expressions)(rig)
    f = ca.Function("rig_rhs", [xi, u, cr], [rhs], ["xi", "u", "C_r"], ["dxi"])
    fo = ca.Function("rig_force", [xi, u], [force])
    fJ = None
    if rig.physical:  # the flows' derivatives by the implicit function theorem
        xj, uj, wj, rj, Jj = physical_plant_jacobian(rig)
        fJ = ca.Function("rig_fJ", [xj, uj, wj], [rj, Jj])
    step = _sample_step(f, fJ, dt, substeps, newton)
    return Plant(rig, f, fo, dt, substeps, step, fJ, newton)


@functools.lru_cache(maxsize=16)
def _native_step(pl: Plant) -> ca.Function | None:
    """The sample step built with MX calls of rhs and fJ (compact C), compiled (`sim.native`)."""
    return native(_sample_step(pl.rhs, pl.fJ, pl.dt, pl.substeps, pl.newton, ca.MX))


def plant(rig: Rig, dt: float, substeps: int = 1, newton: int = 2) -> Plant:
    """The plant of `rig` stepped at `dt` (s) with `substeps` SDIRK3 steps per sample."""
    return _build(rig, float(dt), int(substeps), int(newton))


def valve_inputs(rig: Rig, C_r: np.ndarray, pipe: np.ndarray) -> np.ndarray:
    """The plant's parameter per sample, (n, n_par): C_r (laminar rig), or for a physical rig
    w = (one-hot opening of `pipe`, an extra laminar C_r where pipe < 0, e.g. C_r,opt)."""
    C_r = np.asarray(C_r, float)
    if not rig.physical:
        return C_r[:, None]
    pipe = np.asarray(pipe)
    w = np.zeros((len(pipe), len(rig.pipes) + 1))
    for j in range(len(rig.pipes)):
        w[:, j] = pipe == j
    w[:, -1] = np.where(pipe < 0, C_r, 0.0)
    return w


def simulate_fixed(pl: Plant, y: np.ndarray, yd: np.ndarray, C_r: np.ndarray,
                   xi0: np.ndarray | None = None) -> np.ndarray:
    """Open-loop run: excitation samples y, yd (n,), restriction C_r per sample (n,), or the
    plant's parameter per sample (n, n_par) (`valve_inputs`). -> (n, n_x): x, v, p_s, p_r
    (and an inertive pipe's mdot, p_m, `model.plant.state_size`)."""
    n = len(y)
    F = pl.runner(n - 1).mapaccum(n - 1)
    x0 = pl.x0 if xi0 is None else np.asarray(xi0, float)
    W = np.asarray(C_r, float).reshape(n, -1).T
    res = F(x0, y[None, :-1], yd[None, :-1], y[None, 1:], yd[None, 1:], W[:, :-1], W[:, 1:])
    return np.vstack([x0, np.array(res).T])


def simulate_reference(rig: Rig, excitation, t: np.ndarray, C_r: np.ndarray,
                       xi0: np.ndarray | None = None, rtol: float = 1e-9) -> np.ndarray:
    """CVODES (BDF, variable step) with the excitation as a function of time, restarted at every
    change of C_r (piecewise constant per sample interval, as the loop applies it).

    excitation: callable(t_sym: casadi SX) -> (y, ydot) expressions. C_r: (n,), or the plant's
    parameter per sample (n, n_par) (`valve_inputs`, a physical rig).
    """
    xi, u, cr, rhs, _ = (physical_plant_expressions if rig.physical else plant_expressions)(rig)
    ts = ca.SX.sym("t")
    y_e, yd_e = excitation(ts)
    p = ca.SX.sym("p", cr.numel())
    W = np.asarray(C_r, float).reshape(len(t), -1)
    scale = np.array([1e-3, 1e-2, 1e5, 1e5] + [1e-3, 1e5] * ((xi.numel() - 4) // 2))
    xs = ca.SX.sym("xs", xi.numel())
    ode = ca.substitute(rhs, ca.vertcat(xi, u, cr), ca.vertcat(xs * scale, y_e, yd_e, p)) / scale
    x = (equilibrium(rig) if xi0 is None else np.asarray(xi0, float)) / scale
    out = np.empty((len(t), xi.numel()))
    out[0] = x * scale
    # segments of constant C_r
    change = np.flatnonzero(np.any(np.diff(W, axis=0) != 0, axis=1)) + 1
    bounds = [0, *change.tolist(), len(t) - 1]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b <= a:
            continue
        grid = t[a:b + 1]
        F = ca.integrator("ref", "cvodes", {"x": xs, "t": ts, "p": p, "ode": ode}, grid[0],
                          grid[1:], {"reltol": rtol, "abstol": rtol, "max_num_steps": 10**6})
        res = np.array(F(x0=x, p=W[a])["xf"]).T
        out[a + 1:b + 1] = res * scale
        x = res[-1]
    return out


# ------------------------------------------------------------------ assumption monitor
@dataclass(frozen=True)
class AssumptionReport:
    max_reynolds: float | None  # None: no pipe diameter known
    max_mach: float | None
    z_min: float
    z_max: float
    height_ok: bool
    laminar_ok: bool | None
    mach_ok: bool | None
    first_violation_time: float | None

    def messages(self) -> list[str]:
        out = []
        if not self.height_ok:
            out.append(f"height left the valid range of A_s(z), V_s(z): z in "
                       f"[{self.z_min * 1e3:.1f}, {self.z_max * 1e3:.1f}] mm")
        if self.laminar_ok is False:
            out.append(f"pipe flow not laminar: Reynolds number up to {self.max_reynolds:.0f} "
                       f"(> 2300; Hagen-Poiseuille, Eq. 2, does not hold)")
        if self.mach_ok is False:
            out.append(f"pipe flow compressible: Mach number up to {self.max_mach:.2f} (> 0.3)")
        return out


@functools.lru_cache(maxsize=16)
def _flows_function(rig: Rig) -> ca.Function:
    """(p_r, p_s) -> R T mdot of every pipe, fully open (model.plant.connection_flows)."""
    pr, ps = ca.SX.sym("p_r"), ca.SX.sym("p_s")
    return ca.Function("rig_flows", [pr, ps], [ca.vertcat(*connection_flows(rig, pr, ps))])


@functools.lru_cache(maxsize=16)
def _flows_native(rig: Rig) -> ca.Function | None:
    return native(_flows_function(rig))


def open_pipe_mass_flow(rig: Rig, xi: np.ndarray, pipe: np.ndarray) -> np.ndarray:
    """|mdot| (kg/s) through the open pipe per sample of a physical rig (0 where pipe < 0);
    an inertive pipe's is its state (the column's flow), the others' their law's."""
    if len(xi) == 0:  # a run stopped at its first sample
        return np.zeros(0)
    f = _flows_function(rig)
    if len(xi) * f.n_instructions() >= NATIVE_MIN_WORK / 4:  # compiles in ~3 s (the step ~7)
        f = _flows_native(rig) or f
    q = np.array(f.map(len(xi))(xi[None, :, 3], xi[None, :, 2]))
    for k, j in enumerate(inertive_pipes(rig)):
        q[j] = xi[:, 4 + 2 * k] * R_AIR * rig.file.rig.temperature
    k = np.clip(pipe, 0, len(rig.pipes) - 1)
    mdot = np.abs(q[k, np.arange(len(xi))]) / (R_AIR * rig.file.rig.temperature)
    return np.where(pipe >= 0, mdot, 0.0)


def assumption_monitor(rig: Rig, t: np.ndarray, xi: np.ndarray, y: np.ndarray,
                       C_r: np.ndarray, diameters: np.ndarray | None,
                       pipe: np.ndarray | None = None) -> AssumptionReport:
    """Reynolds and Mach numbers of the pipe flow and the height range along a run.

    diameters: the open pipe's diameter per sample (NaN where unknown or closed), or None.
    pipe: the open pipe per sample; with a physical rig the flow is its law's (then only the
    Mach number at the exit, held at the choke pressure, is checked: the law holds turbulent).
    """
    r = rig.file.rig
    ch = rig.characteristic
    z = rig.z0 + xi[:, 0] - y
    height_ok = bool(np.all((z >= ch.z_min) & (z <= ch.z_max)))
    RT = R_AIR * r.temperature
    p0 = rig.gas_datum
    q = C_r / 2 * ((xi[:, 3] - p0) ** 2 - (xi[:, 2] - p0) ** 2)  # R T mdot
    physical = rig.physical and pipe is not None
    mdot = open_pipe_mass_flow(rig, xi, pipe) if physical else np.abs(q) / RT
    re = mach = None
    lam_ok = mach_ok = None
    first = None
    if diameters is not None and np.any(np.isfinite(diameters)):
        D = diameters
        re_t = 4 * mdot / (math.pi * D * r.air_viscosity)
        flux = mdot / (math.pi * D**2 / 4)
        p_exit = np.minimum(xi[:, 2], xi[:, 3])
        if physical:
            p_exit = np.maximum(p_exit, flux * math.sqrt(RT))
        mach_t = flux * RT / p_exit / math.sqrt(1.4 * RT)
        re = float(np.nanmax(re_t))
        mach = float(np.nanmax(mach_t))
        lam_ok, mach_ok = (None if physical else re <= 2300.0), mach <= 0.3
        bad = (mach_t > 0.3) if physical else (re_t > 2300.0) | (mach_t > 0.3)
        if np.any(bad):
            first = float(t[int(np.argmax(bad))])
    if not height_ok:
        tb = float(t[int(np.argmax((z < ch.z_min) | (z > ch.z_max)))])
        first = tb if first is None else min(first, tb)
    return AssumptionReport(re, mach, ch.z_min, ch.z_max, height_ok, lam_ok, mach_ok, first)
