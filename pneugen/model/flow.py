"""Physical connection flow laws: isothermal pipe with friction, ISO 6358 valve, both in series.

Every law returns the mass flow mdot (kg/s) from side 1 to side 2 for ABSOLUTE pressures p_1, p_2
(ERRATA 4); the plant uses Q = R T mdot like Eq. (1). The laws are written once, in sympy
(`pipe_residual`, `churchill_fre`, `choke_residual`, `valve_mass_flow`), and evaluated through
`sympy_to_casadi`; the implicit ones are solved by a fixed number of Newton steps, so the result
is a plain smooth CasADi expression graph (CVODES, SDIRK3, code generation).

Pipe ("pipe"), isothermal ideal gas, Darcy-Weisbach with entry/exit losses (Shapiro, ch. 6):

    p_1^2 - p_2^2 = R T [ (f Re) mu L / D^2 G + (K_in + K_out) G |G| + 2 G^2 ln(p_1/p_2) ]

G = mdot / A the mass flux, Re = |G| D / mu, f Churchill's (1977) friction factor, one smooth curve
from 64/Re through transition to Colebrook (the shape of Modelica.Fluid WallFriction.Detailed
without its Hermite patch; LaminarAndQuadraticTurbulent keeps the same laminar slope at 0). In
the laminar limit (f Re = 64, G -> 0) it is Eq. (2): R T mdot = C_r/2 (p_1^2 - p_2^2),
C_r = pi D^4 / (128 mu L). The flow chokes when the exit velocity reaches sqrt(R T) (isothermal
exit Mach 1/sqrt(gamma), dG/dp_2 = 0): the exit pressure is held at p_2* = G* sqrt(R T).

Valve ("valve"), ISO 6358-1:2013 with sonic conductance C, critical ratio b, subsonic index m:

    mdot = C rho_0 sqrt(T_0/T) p_up [1 - ((x - b)/(1 - b))^2]^m,  x = p_down/p_up > b;  choked x <= b

with rho_0 = 1.185 kg/m^3, T_0 = 293.15 K (ANR). As x -> 1 the bracket u ~ 2 (1 - x)/(1 - b) and
u^m has an infinite slope; it is replaced by u / (u^2 + eps^2)^((1 - m)/2), linear below
x = X_LINEAR (the "laminar region" of the standard's Annex), u^m above.

Valve + pipe ("valve+pipe"): valve from side 1 to an intermediate pressure p_m, pipe from p_m to
side 2; p_m solves mdot_valve(p_1, p_m) = mdot_pipe(p_m, p_2) (Newton, started from the
split of the small-signal conductances). Smooth |a| = sqrt(a^2 + d^2) - d etc. keep every law
C-infinity, also at p_1 = p_2 (the static state). The derivatives of the Newton-solved laws
(`*_mass_flow(..., grad=True)`) come from the implicit function theorem at the converged root
(dG/dp = -F_p/F_G), not from differentiating the unrolled iterations: the same values, a small
fraction of the operations (the plant's SDIRK3 Newton matrix, `model.plant.physical_plant_jacobian`).

Air-column inertance (`inertance = true` on a "valve+pipe" line): the tube's air column is a
mass, I = rho L / A (1.4e6 kg/m^4 for the narrow line, resonating with the spring near 3.4 Hz).
Its mass flow mdot (pipe inlet -> spring) becomes a state, and so does the pressure p_m between
valve and tube, the tube's own volume V_m = A L lumped at the valve end (Simscape Fluids
Pipe (G) with fluid inertia, Modelica.Fluid's DynamicPipe with momentum dynamics: a volume node
and a flow element):

    (L/A) dmdot/dt = F(G; p_m, p_2) / (p_m + p_2)        (`pipe_momentum`)
    (V_m/(R T)) dp_m/dt = w mdot_valve(p_1, p_m) - mdot   (isothermal, the tube's wall)

F the pipe law's residual above (friction, entry/exit losses, the expansion term, choking): in
steady flow F = 0, the pipe law; for small signals (L/A) dmdot/dt = dp - R_p mdot, i.e.
I dQ/dt = dp - dp_friction(Q) with Q = mdot/rho. The valve (opening w) stays quasi-steady and
explicit, so nothing is solved by Newton. A closing valve (w -> 0) leaves the column between the
tube's volume and the spring: it rings at sqrt(1/(I C_m)) and its flow decays to zero through the
tube's friction (bounded: the node and the column are a passive network).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import sympy as sp

from ..symbolic import sympy_to_casadi

R_AIR = 287.05  # J/(kg K), specific gas constant of dry air
RHO_0 = 1.185  # kg/m^3, ISO 6358 reference density (ANR: 100 kPa, 293.15 K)
T_0 = 293.15  # K
X_LINEAR = 0.999  # pressure ratio above which the valve law is linear in dp (ISO 6358 laminar)
RE_EPS = 1e-3  # regularisation of Re at zero flow (Churchill's turbulent term only)
P_EPS = 1.0  # Pa: smoothing width of max/min of pressures
SIGN_EPS = 100.0  # Pa: width of the smooth sign that applies the choke correction
NEWTON_PIPE = 5
NEWTON_SERIES = 8

# ------------------------------------------------------------------------ the laws, in sympy
G, D2, lnr, RT, mu, D, L, rough, K = sp.symbols("G D2 lnr RT mu D L rough K", real=True)
Re, r = sp.symbols("Re r", positive=True)
p1, p2, pm, C, b, m, eps = sp.symbols("p1 p2 p_m C b m eps", positive=True)
mdot = sp.Symbol("mdot", real=True)


def smooth_abs(a, d):
    """|a| regularised: sqrt(a^2 + d^2) (>= d > 0, C-infinity)."""
    return sp.sqrt(a**2 + d**2)


def smooth_max(a, c, d=P_EPS):
    return (a + c) / 2 + smooth_abs((a - c) / 2, d)


def smooth_min(a, c, d=P_EPS):
    return (a + c) / 2 - smooth_abs((a - c) / 2, d)


def smooth_clamp1(a, d):
    """min(max(a, -1), 1), smoothed over a width d (odd, C-infinity)."""
    return (sp.sqrt((a + 1) ** 2 + d**2) - sp.sqrt((a - 1) ** 2 + d**2)) / 2


def churchill_fre(re=Re, rr=rough / D):
    """f Re of Churchill (1977): f = 8 [(8/Re)^12 + (A + B)^-1.5]^(1/12); 64 as Re -> 0."""
    A = (sp.Rational(2457, 1000) * sp.log(1 / ((7 / re) ** sp.Rational(9, 10)
                                               + sp.Rational(27, 100) * rr))) ** 16
    B = (37530 / re) ** 16
    return 8 * (8**12 + re**12 * (A + B) ** sp.Rational(-3, 2)) ** sp.Rational(1, 12)


def pipe_residual(fre=None):
    """F(G) = D2 - R T [f Re mu L/D^2 G + K G|G| + 2 G^2 lnr]: zero on the pipe law.

    D2 = p_1^2 - p_2^2 and lnr = ln(p_1/p_2) (exit pressure held at choke), K = K_in + K_out.
    `fre` defaults to Churchill's f Re at Re = |G| D / mu."""
    re = smooth_abs(G, RE_EPS * mu / D) * D / mu
    fre = churchill_fre(re) if fre is None else fre
    return D2 - RT * (fre * mu * L / D**2 * G + K * G * smooth_abs(G, RE_EPS * mu / D)
                      + 2 * G**2 * lnr)


def pipe_residual_pressures(pa=p1, pb=p2, g=G):
    """The pipe law F(G; p_a, p_b) with choking: the exit pressure is p_ex = max(p_down,
    min(|G| sqrt(R T), p_up)) (the min removes a spurious root at exit velocities > p_up/rho). Where p_ex = |G| sqrt(R T) (exit velocity sqrt(R T), exit Mach 1/sqrt(gamma))
    the root of F is the choked flux G* (dG/dp_2 = 0 there); above it p_ex = p_down."""
    p_up, p_dn = smooth_max(pa, pb), smooth_min(pa, pb)
    p_ex = smooth_max(p_dn, smooth_min(smooth_abs(g, RE_EPS * mu / D) * sp.sqrt(RT), p_up))
    sgn = sp.tanh((pa - pb) / SIGN_EPS)
    d2 = pa**2 - pb**2 - sgn * (p_ex**2 - p_dn**2)
    lr = sp.log(pa / pb) - sgn * sp.log(p_ex / p_dn)
    return pipe_residual().subs({D2: d2, lnr: lr}, simultaneous=True).subs(G, g)


def choke_residual():
    """Choked pipe, r = p_up / (G* sqrt(R T)) >= 1 (exit velocity sqrt(R T)):
    r^2 - 1 - 2 ln r - K - f(Re*) L/D = 0, Re* = G* D / mu (for the tests' independent check)."""
    g_star = p1 / (r * sp.sqrt(RT))
    re = g_star * D / mu
    return r**2 - 1 - 2 * sp.log(r) - K - churchill_fre(re) / re * L / D


def valve_mass_flow(pa=p1, pb=p2):
    """ISO 6358-1 mdot(p_a -> p_b), smooth: linear for x > X_LINEAR, choked for x <= b.

    sigma = (p_a - p_b)/(p_up (1 - b)) is 1 at the critical ratio; w = clamp(sigma)(2 - |.|) is
    the signed bracket 1 - ((x - b)/(1 - b))^2; u^m -> w / (w^2 + eps^2)^((1 - m)/2)."""
    p_up = smooth_max(pa, pb)
    sigma = (pa - pb) / (p_up * (1 - b))
    sc = smooth_clamp1(sigma, sp.Rational(1, 100))
    w = sc * (2 - smooth_abs(sc, sp.Rational(1, 10**6)))
    return C * RHO_0 * sp.sqrt(T_0 * R_AIR / RT) * p_up * w / ((w**2 + eps**2) ** ((1 - m) / 2))


def series_residual():
    """Valve p_1 -> p_m, pipe p_m -> p_2: the pipe law at the valve's flux, zero at the p_m
    where both pass the same mass flow."""
    g = valve_mass_flow(p1, pm) / (sp.pi * D**2 / 4)
    return pipe_residual_pressures(pm, p2, g)


def pipe_momentum():
    """d mdot/dt of the tube's air column (module doc): (A/L) F(G; p_1, p_2)/(p_1 + p_2),
    G = mdot/A, mdot the symbol `mdot` (kg/s, inlet -> outlet)."""
    area = sp.pi * D**2 / 4
    return area / L * pipe_residual_pressures(p1, p2, mdot / area) / (p1 + p2)


def linear_eps(b_value: float) -> float:
    """eps: the bracket u at x = X_LINEAR, where the valve law turns linear."""
    s = (1 - X_LINEAR) / (1 - b_value)
    return s * (2 - s)


# ------------------------------------------------------------------------ CasADi builders
_GEO = (RT, mu, D, L, rough, K)
_VALVE = (C, b, m, eps)


@functools.cache
def _fns():
    """CasADi Functions of the sympy laws and their derivatives (built once): each returns the
    law and its derivatives with respect to the Newton unknown (first argument) and p1, p2."""
    syms = {s: ca.SX.sym(s.name) for s in (G, p1, p2, pm, mdot) + _GEO + _VALVE}

    def fn(name, args, expr, wrt):
        """expr, d expr/d wrt[0] (sympy, the Newton step), d expr/d wrt[1:] (CasADi's AD of
        the same expression: the implicit-function derivatives, cheap to derive)."""
        out = [sympy_to_casadi(e, syms) for e in (expr, *(sp.diff(expr, v) for v in wrt[:1]))]
        out += [ca.gradient(out[0], syms[v]) for v in wrt[1:]]
        return ca.Function(name, [syms[a] for a in args], out)

    return (fn("pipe_F", (G, p1, p2) + _GEO, pipe_residual_pressures(), (G, p1, p2)),
            fn("series_R", (pm, p1, p2) + _GEO + _VALVE, series_residual(), (pm, p1, p2)),
            fn("valve_mdot", (p1, p2, RT) + _VALVE, valve_mass_flow(), (p1, p2)),
            fn("pipe_dmdot", (mdot, p1, p2) + _GEO, pipe_momentum(), ()))


def pipe_mass_flow(pa, pb, RTv, geo, grad: bool = False):
    """mdot (kg/s) from pa to pb through a pipe, geo = (mu, D, L, roughness, K_in + K_out).
    Newton on G from the closed-form root of the laminar + quadratic law. grad: also
    (d mdot/d pa, d mdot/d pb) by the implicit function theorem at the root."""
    Fn = _fns()[0]
    mu_, D_, L_, e_, K_ = geo
    a = RTv * 64 * mu_ * L_ / D_**2
    q = RTv * (K_ + 2.0 + 0.02 * L_ / D_)
    d2 = pa**2 - pb**2
    g = 2 * d2 / (a + ca.sqrt(a**2 + 4 * q * ca.sqrt(d2**2 + 1.0)))
    for _ in range(NEWTON_PIPE):
        f, df, _, _ = Fn(g, pa, pb, RTv, mu_, D_, L_, e_, K_)
        g = g - f / df
    area = math.pi * D_**2 / 4
    if not grad:
        return g * area
    _, dg, da, db = Fn(g, pa, pb, RTv, mu_, D_, L_, e_, K_)
    return g * area, -area * da / dg, -area * db / dg


def valve_mass_flow_ca(pa, pb, RTv, valve):
    """mdot (kg/s) from pa to pb through an ISO 6358 valve, valve = (C m^3/(s Pa), b, m)."""
    Cv, bv, mv = valve
    return _fns()[2](pa, pb, RTv, Cv, bv, mv, linear_eps(bv))[0]


def valve_mass_flow_grad(pa, pb, RTv, valve):
    """(mdot, d mdot/d pa, d mdot/d pb) of the ISO 6358 valve (explicit, sympy derivatives)."""
    Cv, bv, mv = valve
    return tuple(_fns()[2](pa, pb, RTv, Cv, bv, mv, linear_eps(bv)))


def series_mass_flow(pa, pb, RTv, geo, valve, grad: bool = False):
    """mdot from pa through the valve to p_m, then the pipe to pb (Newton on p_m, started from
    the split of the small-signal conductances, kept inside [min, max] of pa, pb). grad: also
    (d mdot/d pa, d mdot/d pb), dp_m/dp = -R_p/R_pm at the root (implicit function theorem)."""
    Cv, bv, mv = valve
    mu_, D_, L_, e_, K_ = geo
    e = linear_eps(bv)
    # d mdot / d dp as dp -> 0: valve 2 K / ((1 - b) eps^(1 - m)); pipe C_r p / (R T) (Eq. 2)
    k_v = 2 * Cv * RHO_0 * ca.sqrt(T_0 * R_AIR / RTv) / ((1 - bv) * e ** (1 - mv))
    k_p = math.pi * D_**4 / (128 * mu_ * L_) * (pa + pb) / 2 / RTv
    p = (k_v * pa + k_p * pb) / (k_v + k_p)
    lo, hi = ca.fmin(pa, pb), ca.fmax(pa, pb)
    R = _fns()[1]
    for _ in range(NEWTON_SERIES):
        rr, dr, _, _ = R(p, pa, pb, RTv, mu_, D_, L_, e_, K_, Cv, bv, mv, e)
        p = ca.fmin(ca.fmax(p - rr / dr, lo), hi)
    if not grad:
        return valve_mass_flow_ca(pa, p, RTv, valve)
    _, r_m, r_a, r_b = R(p, pa, pb, RTv, mu_, D_, L_, e_, K_, Cv, bv, mv, e)
    q, v_a, v_m = valve_mass_flow_grad(pa, p, RTv, valve)
    return q, v_a - v_m * r_a / r_m, -v_m * r_b / r_m


def inertive_rhs(pa, pb, state, opening, RTv, geo, valve, volume):
    """A "valve+pipe" line with air-column inertance (module doc): state = (mdot, p_m);
    -> (mdot into side b, valve mass flow out of side a, d state/dt)."""
    md, p_m = state[0], state[1]
    q_v = opening * valve_mass_flow_ca(pa, p_m, RTv, valve)
    acc = _fns()[3](md, p_m, pb, RTv, *geo)[0]
    return md, q_v, ca.vertcat(acc, RTv / volume * (q_v - md))


# ------------------------------------------------------------------------ one pipe of a rig file
@dataclass(frozen=True)
class Connection:
    """A [[pipe]] with a physical law: flow = "pipe" | "valve" | "valve+pipe" (SI units);
    inertance: the tube's air column as a state (only "valve+pipe", module doc)."""

    law: str
    diameter: float  # m
    length: float  # m
    roughness: float = 1.5e-6  # m
    K_in: float = 0.5
    K_out: float = 1.0
    valve_C: float | None = None  # m^3/(s Pa)
    valve_b: float = 0.35
    valve_m: float = 0.5
    inertance: bool = False

    def geometry(self, mu_value: float) -> tuple:
        return (mu_value, self.diameter, self.length, self.roughness, self.K_in + self.K_out)

    @property
    def volume(self):
        """V_m = A L: the tube's volume, the node of an inertive line (m^3)."""
        return math.pi * self.diameter**2 / 4 * self.length

    def mass_flow(self, pa, pb, RTv, mu_value: float, grad: bool = False):
        """mdot (kg/s) from pa to pb (absolute pressures, CasADi expressions); grad: the tuple
        (mdot, d mdot/d pa, d mdot/d pb) (implicit function theorem for the Newton laws)."""
        valve = (self.valve_C, self.valve_b, self.valve_m)
        if self.law == "pipe":
            return pipe_mass_flow(pa, pb, RTv, self.geometry(mu_value), grad)
        if self.law == "valve":
            return valve_mass_flow_grad(pa, pb, RTv, valve) if grad else \
                valve_mass_flow_ca(pa, pb, RTv, valve)
        if self.law == "valve+pipe":
            return series_mass_flow(pa, pb, RTv, self.geometry(mu_value), valve, grad)
        raise ValueError(f"unknown flow law {self.law!r}")

    def inertive(self, pa, pb, state, opening, RTv, mu_value: float):
        """(mdot into side b, valve mass flow out of side a, d(mdot, p_m)/dt) (`inertive_rhs`)."""
        valve = (self.valve_C, self.valve_b, self.valve_m)
        return inertive_rhs(pa, pb, state, opening, RTv, self.geometry(mu_value), valve,
                            self.volume)
