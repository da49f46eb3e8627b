"""The nonlinear rig model as a CasADi Function, and a reference integration for harmonic input.

`plant_function(rig)` is Eq. (1), corrected, with the rig's characteristic curves and parameters
substituted: f(xi, u, C_r) -> dxi/dt, xi = (x, v, p_s, p_r) with absolute pressures, u = (y, ydot),
C_r the open restriction (0 = all valves closed; pipes in parallel add).

A rig with a physical connection law on any pipe (`Rig.physical`, `model.flow`) takes instead of
C_r the vector w = (opening of each pipe in [0, 1], an extra laminar C_r): Q = sum_j w_j R T
mdot_j(p_r, p_s) + w_extra/2 (p_r^2 - p_s^2) (the extra term carries C_r,opt). A pipe with
air-column inertance adds two states after the four, (mdot_j, p_m,j): its column's flow enters
the spring, its valve's flow w_j mdot_valve(p_r, p_m) leaves the reservoir (`model.flow`).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import sympy as sp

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


_D = sp.symbols("d_x d_v d_s d_r", real=True)  # the deviations of `_deviation_rhs`
_P_STAR = S.p_atm + S.P_g  # absolute static pressure in spring and reservoir


def _deviation_rhs(rig: Rig, flow: sp.Expr, inputs: dict, extra=()) -> tuple:
    """(f, dxi, u, extra): Eq. (1), corrected, with the rig's characteristic and parameters, as
    CasADi SX of dxi = (x, v, p_s - p*, p_r - p*) and u = (y, ydot) (SI), the flow `flow`
    (sympy, in the deviations `_D`, or the symbol S.Q), the symbols of `inputs` ({sympy
    symbol: SX}) taken as inputs; `extra`: more sympy expressions in the same symbols,
    converted alike. An Eq. (2) flow is expanded in the deviations before p* is a number, so
    its (p* - p_0)^2 terms cancel exactly and float32 keeps the remainder of a small dp.
    Without the bellows' friction and stops (`model.bellows`: a smoothed step and a stop are
    no smooth remainder)."""
    ch = rig.characteristic
    nl = nonlinear_model(flow).with_characteristic(ch.area(), ch.volume())
    dev = {S.x: _D[0], S.v: _D[1], S.p_s: _P_STAR + _D[2], S.p_r: _P_STAR + _D[3]}
    dxi, u = ca.SX.sym("dxi", 4), ca.SX.sym("u", 2)
    mapping = {sym: float(val) for sym, val in rig.values().items() if sym not in inputs}
    mapping.update({_D[0]: dxi[0], _D[1]: dxi[1], _D[2]: dxi[2], _D[3]: dxi[3], S.y: u[0],
                    S.ydot: u[1], **inputs})
    memo: dict = {}
    f = ca.vertcat(*[sympy_to_casadi(e.subs(dev), mapping, memo) for e in nl.rhs])
    return f, dxi, u, [sympy_to_casadi(e.subs(dev), mapping, memo) for e in extra]


def _beyond_linear(f, w):
    """(f - f(0) - J(0) w, J(0)): what f adds beyond its value at w = 0 and its
    linearisation there."""
    zero = ca.DM.zeros(w.shape[0])
    J = ca.substitute(ca.jacobian(f, w), w, zero)
    return f - ca.substitute(f, w, zero) - ca.mtimes(J, w), J


def _eq2_deviation(C) -> sp.Expr:
    """Eq. (2)'s flow R T mdot into the spring with restriction C, in the deviations, expanded."""
    return sp.expand(flow_term(C, _P_STAR + _D[3], _P_STAR + _D[2]))


def remainder_function(rig: Rig) -> ca.Function:
    """g(dxi, u, C_r): Eq. (1), corrected, beyond its linearisation at the static state,
    g = f(xi* + dxi, u, C_r) - f(xi*, 0, C_r) - A(C_r) dxi - B u, with the rig's characteristic
    and parameters, without the bellows' friction and stops; dxi = (x, v, p_s - p*, p_r - p*)
    and u = (y, ydot) in SI (`_deviation_rhs`; `control.observer`'s nonlinear prediction)."""
    cr = ca.SX.sym("C_r")
    f, dxi, u, _ = _deviation_rhs(rig, _eq2_deviation(S.C_r), {S.C_r: cr})
    g, _ = _beyond_linear(f, ca.vertcat(dxi, u))
    return ca.Function("pneugen_remainder", [dxi, u, cr], [g], ["dxi", "u", "C_r"], ["g"])


def line_remainder_function(rig: Rig) -> ca.Function:
    """g(dxi, u, q, C): Eq. (1), corrected, through a line whose flow is not Eq. (2)'s, beyond
    the linear model of a laminar restriction C (a physical line's describing-function
    equivalent, `model.describing`): g = f(xi* + dxi, u; Q = q) - f(xi*, 0; 0) - A(C) dxi -
    B u, q = R T mdot into the spring (Pa m^3/s) by the line's own law at the state. As
    `remainder_function`, in deviations, without the bellows' friction and stops."""
    q, C = ca.SX.sym("q"), ca.SX.sym("C")
    # A(C) dxi's flow part: J_Q times Eq. (2)'s flow linearised, C (p* - p_0)(d_r - d_s)
    eq2 = _eq2_deviation(S.C_r)
    lin = sum(sp.diff(eq2, d).subs({e: 0 for e in _D}) * d for d in _D).subs(S.C_r, 1)
    f, dxi, u, (unit,) = _deviation_rhs(rig, S.Q, {S.Q: q}, [lin])
    g, J = _beyond_linear(f, ca.vertcat(dxi, u, q))
    g = g + J[:, 6] * (q - C * unit)
    return ca.Function("pneugen_line_remainder", [dxi, u, q, C], [g], ["dxi", "u", "q", "C"],
                       ["g"])


def _pipe_theta(p, theta: dict) -> dict:
    return {k.split(".", 1)[1]: v for k, v in theta.items() if k.startswith(p.name + ".")}


def connection_flows(rig: Rig, p_r, p_s, theta: dict | None = None, grad: bool = False) -> list:
    """R T mdot of each pipe from reservoir to spring, fully open (CasADi; Eq. 2 for laminar),
    the quasi-steady law also for an inertive pipe. theta: values (or CasADi symbols) replacing
    "<pipe>.restriction" (laminar), "<pipe>.<key>" of a physical pipe (e.g. valve_C, length), for
    calibration. grad: (q, dq/dp_r, dq/dp_s) per pipe (implicit function theorem, `model.flow`)."""
    r = rig.file.rig
    RT = R_AIR * r.temperature
    p0 = rig.gas_datum
    theta = theta or {}
    out = []
    for p in rig.pipes:
        mine = _pipe_theta(p, theta)
        if p.connection is None:
            C_r = mine.get("restriction", p.restriction)
            q = C_r / 2 * ((p_r - p0) ** 2 - (p_s - p0) ** 2)
            out.append((q, C_r * (p_r - p0), -C_r * (p_s - p0)) if grad else q)
        else:
            conn = dataclasses.replace(p.connection, **mine)
            f = conn.mass_flow(p_r, p_s, RT, r.air_viscosity, grad)
            out.append(tuple(RT * v for v in f) if grad else RT * f)
    return out


def inertive_pipes(rig: Rig) -> list[int]:
    """Indices of the pipes whose air column is a state ([[pipe]] inertance = true)."""
    return [j for j, p in enumerate(rig.pipes) if p.connection is not None and p.connection.inertance]


def state_size(rig: Rig) -> int:
    """4 (x, v, p_s, p_r), plus (mdot, p_m) per inertive pipe (`model.flow`)."""
    return 4 + 2 * len(inertive_pipes(rig))


def _newton_law(p) -> bool:
    """A pipe whose flow is solved by Newton (its Jacobian by the implicit function theorem)."""
    c = p.connection
    return c is not None and not c.inertance and c.law in ("pipe", "valve+pipe")


PLANT_KEYS = {"damping": S.c_s, "polytropic_exponent": S.n}  # theta keys of the symbolic model
# theta keys of a linear characteristic (`LinearCharacteristic.symbolic`): the spring's volume
# and the slope of its effective area at z0 (the area itself is the static reading's, Sec. 3)
SPRING_KEYS = {"air_spring.volume": S.V_st, "air_spring.effective_area_slope": S.lam}


def _connections(rig: Rig, xi, w, theta: dict, held):
    """(Q into the spring, Q out of the reservoir, the inertive pipes' d state/dt, Newton flows):
    held: a symbol per Newton-law pipe standing for its flow (None: the flow itself)."""
    RT = R_AIR * rig.file.rig.temperature
    mu_ = rig.file.rig.air_viscosity
    flows = connection_flows(rig, xi[3], xi[2], theta, grad=held is not None)
    Qs = Qr = flow_term(w[len(rig.pipes)], xi[3], xi[2], rig.gas_datum)
    extra, k, newton = [], 4, []
    for j, p in enumerate(rig.pipes):
        if p.connection is not None and p.connection.inertance:
            conn = dataclasses.replace(p.connection, **_pipe_theta(p, theta))
            md, qv, d = conn.inertive(xi[3], xi[2], xi[k:k + 2], w[j], RT, mu_)
            Qs, Qr, k = Qs + RT * md, Qr + RT * qv, k + 2
            extra.append(d)
            continue
        if held is None:
            q = flows[j]
        elif _newton_law(p):
            q = held[len(newton)]
            newton.append(flows[j])
        else:
            q = flows[j][0]
        Qs, Qr = Qs + w[j] * q, Qr + w[j] * q
    return Qs, Qr, extra, newton


def _physical(rig: Rig, theta: dict | None, held_flows: bool):
    theta = theta or {}
    ch = rig.characteristic
    curves = (ch.symbolic() if any(k in theta for k in SPRING_KEYS) else (ch.area(), ch.volume()))
    nl = nonlinear_model(flow=S.Q).with_characteristic(*curves)
    npipe = len(rig.pipes)
    xi, u = ca.SX.sym("xi", state_size(rig)), ca.SX.sym("u", 2)
    w = ca.SX.sym("w", npipe + 1)
    held = ca.SX.sym("q", sum(map(_newton_law, rig.pipes))) if held_flows else None
    Qs, Qr, extra, newton = _connections(rig, xi, w, theta, held)
    mapping = {sym: float(val) for sym, val in rig.values().items() if sym != S.C_r}
    mapping.update({sym: theta[k] for k, sym in {**PLANT_KEYS, **SPRING_KEYS}.items()
                    if k in theta})
    mapping.update({S.x: xi[0], S.v: xi[1], S.p_s: xi[2], S.p_r: xi[3], S.y: u[0], S.ydot: u[1],
                    S.Q: Qs})
    memo: dict = {}
    rows = [sympy_to_casadi(e, mapping, memo) for e in nl.rhs[:3]]
    rows.append(sympy_to_casadi(nl.rhs[3], {**mapping, S.Q: Qr}))  # the reservoir's outflow
    force = sympy_to_casadi(nl.force, mapping, memo)
    rhs, force = _with_bellows(rig, xi, u, ca.vertcat(*rows), force, theta.get("friction"))
    return xi, u, w, ca.vertcat(rhs, *extra), force, held, newton


def physical_plant_expressions(rig: Rig, theta: dict | None = None):
    """(xi, u, w, rhs, force): Eq. (1) with Q = sum_j w_j Q_j + w_extra Eq. (2) (module doc);
    an inertive pipe adds its states (mdot, p_m) after the four. theta: overrides for
    calibration (`connection_flows`, PLANT_KEYS, SPRING_KEYS, "friction")."""
    xi, u, w, rhs, force, _, _ = _physical(rig, theta, False)
    return xi, u, w, rhs, force


def physical_plant_jacobian(rig: Rig):
    """(xi, u, w, rhs, J = d rhs/d xi), the Newton-solved flows differentiated by the implicit
    function theorem (`model.flow`): J = d rhs/d xi at fixed flows + d rhs/d q dq/d(p_r, p_s).
    Equal to differentiating the unrolled iterations at their converged root, far cheaper."""
    xi, u, w, rhs, _, held, newton = _physical(rig, None, True)
    J = ca.jacobian(rhs, xi)
    if newton:
        dq = ca.SX(len(newton), xi.numel())
        for i, (_, d_r, d_s) in enumerate(newton):
            dq[i, 3], dq[i, 2] = d_r, d_s
        J = J + ca.mtimes(ca.jacobian(rhs, held), dq)
    q = ca.vertcat(*[f[0] for f in newton])
    out = ca.substitute([rhs, J], [held], [q]) if newton else [rhs, J]
    return xi, u, w, out[0], out[1]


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
    """Static state: x = v = 0, p_s = p_r = p_atm + M g / A_s(z0); an inertive pipe's
    mdot = 0, p_m = p_s."""
    p = rig.file.rig.atmospheric_pressure + rig.static_gauge_pressure
    return np.array([0.0, 0.0, p, p] + [0.0, p] * len(inertive_pipes(rig)))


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


def small_signal_transmissibility(rig: Rig, w, omega) -> np.ndarray:
    """X/Y(j omega) of the physical plant linearised at the static state with the openings w
    (`physical_plant_expressions`: CasADi's Jacobian, so an inertive pipe's column and node
    are in it). Complex, one value per omega (rad/s)."""
    xi, u, wv, rhs, _ = physical_plant_expressions(rig)
    AB = ca.Function("AB", [xi, u, wv], [ca.jacobian(rhs, xi), ca.jacobian(rhs, u)])
    A, B = (np.array(m) for m in AB(equilibrium(rig), [0.0, 0.0], np.asarray(w, float)))
    out = []
    for om in np.atleast_1d(np.asarray(omega, float)):
        s = 1j * om
        out.append(np.linalg.solve(s * np.eye(len(A)) - A, B[:, 0] + s * B[:, 1])[0])
    return np.array(out)
