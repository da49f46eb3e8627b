"""The nonlinear rig model as a CasADi Function, and a reference integration for harmonic input.

`plant_function(rig)` is Eq. (1), corrected, with the rig's characteristic curves and parameters
substituted: f(xi, u, C_r) -> dxi/dt, xi = (x, v, p_s, p_r) with absolute pressures, u = (y, ydot),
C_r the open restriction (0 = all valves closed; pipes in parallel add).

A rig with a physical connection law on any pipe (`Rig.physical`, `model.flow`) takes instead of
C_r the vector w = (opening of each pipe in [0, 1], an extra laminar C_r): Q = sum_j w_j R T
mdot_j(p_r, p_s) + w_extra/2 (p_r^2 - p_s^2) (the extra term carries C_r,opt).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..symbolic import sympy_to_casadi
from . import symbols as S
from .bellows import bellows_force_ca, has_bellows
from .derivation import derive
from .flow import R_AIR
from .nonlinear import flow_term, nonlinear_model
from .rigfile import Rig


def plant_expressions(rig: Rig):
    """(xi, u, C_r, rhs, force) as CasADi SX for the rig."""
    ch = rig.characteristic
    nl = derive().nonlinear.with_characteristic(ch.area(), ch.volume())
    xi, u, cr = ca.SX.sym("xi", 4), ca.SX.sym("u", 2), ca.SX.sym("C_r")
    vals = rig.values()
    mapping = {sym: float(val) for sym, val in vals.items() if sym != S.C_r}
    mapping.update({S.x: xi[0], S.v: xi[1], S.p_s: xi[2], S.p_r: xi[3], S.y: u[0], S.ydot: u[1],
                    S.C_r: cr})
    memo: dict = {}
    rhs = ca.vertcat(*[sympy_to_casadi(e, mapping, memo) for e in nl.rhs])
    force = sympy_to_casadi(nl.force, mapping, memo)
    return (xi, u, cr, *_with_bellows(rig, xi, u, rhs, force))


def connection_flows(rig: Rig, p_r, p_s, theta: dict | None = None) -> list:
    """R T mdot of each pipe from reservoir to spring, fully open (CasADi; Eq. 2 for laminar).
    theta: values (or CasADi symbols) replacing "<pipe>.restriction" (laminar), "<pipe>.<key>"
    of a physical pipe (e.g. valve_C, length), for calibration."""
    r = rig.file.rig
    RT = R_AIR * r.temperature
    p0 = rig.gas_datum
    theta = theta or {}
    out = []
    for p in rig.pipes:
        mine = {k.split(".", 1)[1]: v for k, v in theta.items() if k.startswith(p.name + ".")}
        if p.connection is None:
            C_r = mine.get("restriction", p.restriction)
            out.append(C_r / 2 * ((p_r - p0) ** 2 - (p_s - p0) ** 2))
        else:
            conn = dataclasses.replace(p.connection, **mine)
            out.append(RT * conn.mass_flow(p_r, p_s, RT, r.air_viscosity))
    return out


PLANT_KEYS = {"damping": S.c_s, "polytropic_exponent": S.n}  # theta keys of the symbolic model


def physical_plant_expressions(rig: Rig, theta: dict | None = None):
    """(xi, u, w, rhs, force): Eq. (1) with Q = sum_j w_j Q_j + w_extra Eq. (2) (module doc).
    theta: overrides for calibration (`connection_flows`, PLANT_KEYS, "friction")."""
    theta = theta or {}
    ch = rig.characteristic
    nl = nonlinear_model(flow=S.Q).with_characteristic(ch.area(), ch.volume())
    npipe = len(rig.pipes)
    xi, u, w = ca.SX.sym("xi", 4), ca.SX.sym("u", 2), ca.SX.sym("w", npipe + 1)
    flows = connection_flows(rig, xi[3], xi[2], theta)
    Q = sum(w[j] * flows[j] for j in range(npipe))
    Q = Q + flow_term(w[npipe], xi[3], xi[2], rig.gas_datum)
    mapping = {sym: float(val) for sym, val in rig.values().items() if sym != S.C_r}
    mapping.update({sym: theta[k] for k, sym in PLANT_KEYS.items() if k in theta})
    mapping.update({S.x: xi[0], S.v: xi[1], S.p_s: xi[2], S.p_r: xi[3], S.y: u[0], S.ydot: u[1],
                    S.Q: Q})
    memo: dict = {}
    rhs = ca.vertcat(*[sympy_to_casadi(e, mapping, memo) for e in nl.rhs])
    force = sympy_to_casadi(nl.force, mapping, memo)
    return (xi, u, w, *_with_bellows(rig, xi, u, rhs, force, theta.get("friction")))


def _with_bellows(rig: Rig, xi, u, rhs, force, friction=None):
    """(rhs, force) with the friction and end-stop force f_b (`model.bellows`) added when the
    rig has any or a friction is given (else unchanged: the paper's model, bit for bit)."""
    if not has_bellows(rig) and friction is None:
        return rhs, force
    fb = bellows_force_ca(rig, rig.z0 + xi[0] - u[0], xi[1] - u[1], friction)
    return ca.vertcat(rhs[0], rhs[1] + fb / rig.M, rhs[2], rhs[3]), force + fb


def plant_function(rig: Rig) -> ca.Function:
    xi, u, cr, rhs, _ = plant_expressions(rig)
    return ca.Function("pneugen_plant", [xi, u, cr], [rhs], ["xi", "u", "C_r"], ["dxi"])


def equilibrium(rig: Rig) -> np.ndarray:
    """Static state: x = v = 0, p_s = p_r = p_atm + M g / A_s(z0)."""
    p = rig.file.rig.atmospheric_pressure + rig.static_gauge_pressure
    return np.array([0.0, 0.0, p, p])


def harmonic_response(rig: Rig, C_r: float, amplitude: float, omega: float, xi0: np.ndarray,
                      t_end: float, n_out: int, rtol: float = 1e-10, atol: float | None = None):
    """Integrate the nonlinear model for y = amplitude sin(omega t) with CVODES (BDF, variable
    step, Jacobian by CasADi): the reference solver. Returns (t, states[n_out, 4])."""
    xi, u, cr, rhs, _ = plant_expressions(rig)
    t = ca.SX.sym("t")
    y = amplitude * ca.sin(omega * t)
    yd = amplitude * omega * ca.cos(omega * t)
    ode = ca.substitute(rhs, ca.vertcat(u, cr), ca.vertcat(y, yd, C_r))
    ts = np.linspace(0.0, t_end, n_out)
    # scale the state so that tolerances mean the same for metres and pascals
    p_scale = float(equilibrium(rig)[2])
    x_scale = max(amplitude, 1e-9)
    scale = np.array([x_scale, x_scale * omega, p_scale, p_scale])
    xs = ca.SX.sym("xs", 4)
    ode_s = ca.substitute(ode, xi, xs * scale) / scale
    opts = {"reltol": rtol, "abstol": atol if atol is not None else rtol, "max_num_steps": 10**6}
    F = ca.integrator("ref", "cvodes", {"x": xs, "t": t, "ode": ode_s}, 0.0, ts, opts)
    res = F(x0=np.asarray(xi0, float) / scale)
    return ts, (np.array(res["xf"]).T * scale)
