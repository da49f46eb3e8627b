"""The sympy symbols of the model, named after the paper's nomenclature (SI units).

Static (operating point) quantities carry the paper's superscript "st" as `_st`. Two static
pressures are kept apart on purpose (ERRATA 4): `P_g` is the gauge pressure that pushes on the
piston (force), `P_gas` the pressure that enters the gas law and the pipe flow (absolute pressure
p_atm + P_g in the physical reading, P_g in the paper's literal "gauge" reading).
"""

import sympy as sp

# independent variables
t = sp.Symbol("t", real=True)  # time, s
s = sp.Symbol("s")  # Laplace variable, 1/s
omega = sp.Symbol("omega", positive=True)  # angular frequency, rad/s
Omega = sp.Symbol("Omega", positive=True)  # omega**2, (rad/s)**2
z = sp.Symbol("z", real=True)  # air-spring height, m (the argument of A_s(z), V_s(z))

# rig parameters
M = sp.Symbol("M", positive=True)  # sprung mass, kg
g = sp.Symbol("g", positive=True)  # gravity, m/s^2
p_atm = sp.Symbol("p_atm", positive=True)  # atmospheric pressure, Pa
p_0 = sp.Symbol("p_0", nonnegative=True)  # gas-law pressure datum: 0 (absolute) or p_atm (gauge)
n = sp.Symbol("n", positive=True)  # polytropic exponent (1 = isothermal; the paper's gamma)
mu = sp.Symbol("mu", positive=True)  # dynamic viscosity of air, Pa s
z_0 = sp.Symbol("z_0", positive=True)  # static air-spring height, m
V_r = sp.Symbol("V_r", positive=True)  # reservoir volume, m^3
C_r = sp.Symbol("C_r", positive=True)  # pipe restriction coefficient, m^5/(N s)
c_s = sp.Symbol("c_s", nonnegative=True)  # structural damping of the air spring, N s/m
Q = sp.Symbol("Q", real=True)  # R T mdot into the spring of a physical connection law, Pa m^3/s
D_p = sp.Symbol("D_p", positive=True)  # pipe diameter, m
l_p = sp.Symbol("l_p", positive=True)  # pipe length, m

# static operating point (paper: superscript st)
P_g = sp.Symbol("P_g", positive=True)  # static gauge pressure in the spring, Pa (force)
P_gas = sp.Symbol("P_gas", positive=True)  # static gas-law pressure, Pa (ERRATA 4)
A_st = sp.Symbol("A_s_st", positive=True)  # effective area A_s(z0), m^2
V_st = sp.Symbol("V_s_st", positive=True)  # spring volume V_s(z0), m^3
lam = sp.Symbol("lambda", real=True)  # lambda = dA_s/dz at z0, m
kappa = sp.Symbol("kappa", positive=True)  # kappa = dV_s/dz at z0, m^2

# state and input of the nonlinear model (time functions are plain symbols: the model is an ODE
# right-hand side, states -> derivatives)
x = sp.Symbol("x", real=True)  # sprung-mass displacement from static equilibrium, m
v = sp.Symbol("v", real=True)  # sprung-mass velocity, m/s
p_s = sp.Symbol("p_s", positive=True)  # absolute spring pressure, Pa
p_r = sp.Symbol("p_r", positive=True)  # absolute reservoir pressure, Pa
y = sp.Symbol("y", real=True)  # base excitation, m
ydot = sp.Symbol("ydot", real=True)  # base velocity, m/s

# air-spring characteristic curves: undefined functions until a rig file supplies them
A_s = sp.Function("A_s", positive=True)  # effective area A_s(z), m^2
V_s = sp.Function("V_s", positive=True)  # spring volume V_s(z), m^3

# stiffness groups of Eqs. (4)-(10)
K_AS = sp.Symbol("K_AS", real=True)
K_VS = sp.Symbol("K_VS", positive=True)
K_VSR = sp.Symbol("K_VSR", positive=True)
W = sp.Symbol("W", positive=True)
K_S = sp.Symbol("K_S", positive=True)
K = sp.Symbol("K", positive=True)

STATES = (x, v, p_s, p_r)
INPUTS = (y, ydot)
