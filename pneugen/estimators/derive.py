"""Symbolic derivation of algebraic estimators from an annihilating ODE (Sec. 4, Eqs. 12-19).

Input: a linear ODE in y(t) whose coefficients are polynomials in t and depend on unknown
parameters, satisfied exactly by the noise-free signal (`Annihilator`). The machinery:

1. Laplace transform with symbolic initial conditions: t^m y^(k)(t) <-> (-1)^m d^m/ds^m
   [s^k Y - sum_i s^(k-1-i) y^(i)(0)]                                     (`laplace`, Eq. 17)
2. either eliminate the initial conditions by differentiating the s-domain equation `m` times
   (m > degree of the IC polynomial), or keep them as extra unknowns (Eq. 18-19);
3. multiply by s^-nu so that every term is a strictly proper (integral) operator on y;
4. invert: s^-a d^b Y/ds^b <-> (-1)^b I^a[t^b y], I^a the a-fold integral from 0, and
   s^-a (IC polynomial) <-> polynomials in t.                              (`relation`)

Each result is a `Relation`: sum_i theta_i F_i = F_0 with F linear functionals of y over [0, T]:
F = sum c_ab I^a[t^b y](T) + (t-polynomials for kept ICs). It is realised two equivalent ways:
- a nested chain of integrators fed with t^b y (`filter_chain`; Eq. 13 is one), a linear
  time-varying state space;
- a modulating kernel over the window, F = int_0^T k(tau; T) y(tau) dtau (`Functional.kernel`),
  using I^a[g](T) = int_0^T (T - tau)^(a-1)/(a-1)! g(tau) dtau.
The practical estimators (`windowed.py`) evaluate the kernels through moments of y over finite
windows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

t = sp.Symbol("t", real=True)
s = sp.Symbol("s")
tau = sp.Symbol("tau", real=True)
T = sp.Symbol("T", positive=True)
u = sp.Symbol("u", real=True)  # tau / T in [0, 1]
y = sp.Function("y")
Y = sp.Function("Y")


# ---------------------------------------------------------------------------------- annihilators
@dataclass(frozen=True)
class Annihilator:
    """A linear ODE sum_k c_k(t, params) y^(k)(t) = 0 satisfied by the noise-free signal."""

    name: str
    ode: sp.Expr  # in y(t) and its derivatives, polynomial in t
    unknowns: tuple  # the parameters the relations are linear in (e.g. w^2)
    order: int
    known: tuple = ()  # parameters given from outside (not estimated from the window)
    centred: bool = False  # t counts from the window's centre (modulating kernels only)

    def coefficients(self) -> dict[int, sp.Expr]:
        """{k: c_k(t)}: the coefficient polynomial of y^(k)."""
        e = sp.expand(self.ode)
        out = {}
        for k in range(self.order + 1):
            d = y(t) if k == 0 else sp.Derivative(y(t), (t, k))
            out[k] = sp.expand(e.coeff(d))
        rest = sp.simplify(e - sum(c * (y(t) if k == 0 else sp.Derivative(y(t), (t, k)))
                                   for k, c in out.items()))
        if rest != 0:
            raise ValueError(f"{self.name}: not linear in y and its derivatives: {rest}")
        return out


def harmonic_annihilator() -> Annihilator:
    """y'' + w^2 y = 0 for y = A sin(w t + phi) (Eq. 11); unknown theta = w^2."""
    w2 = sp.Symbol("w2", positive=True)
    return Annihilator("harmonic", sp.Derivative(y(t), (t, 2)) + w2 * y(t), (w2,), 2)


phi0, phi1, phi2 = sp.symbols("varphi_0 varphi_1 varphi_2", real=True)


def chirp_annihilator() -> Annihilator:
    """y''' + phi'(t)^2 y' + 3 phi'(t) phi''(t) y = 0, phi = phi0 + phi1 t + phi2 t^2 (ERRATA 3).

    Unknowns: p1 = phi1^2, p2 = phi1 phi2, p3 = phi2^2 (the paper's theta4 = -p1, theta5 = 2 p2,
    theta6 = -4 p3); the relations are linear in them.
    """
    dphi = phi1 + 2 * phi2 * t
    ode = (sp.Derivative(y(t), (t, 3)) + dphi**2 * sp.Derivative(y(t), t)
           + 3 * dphi * sp.diff(dphi, t) * y(t))
    p1, p2, p3 = sp.symbols("p1 p2 p3", real=True)
    ode = sp.expand(ode).subs({phi1**2: p1, phi1 * phi2: p2, phi2**2: p3})
    return Annihilator("chirp", ode, (p1, p2, p3), 3)


w, beta, r = sp.symbols("w beta r", real=True)


def chirp_second_order() -> sp.Expr:
    """The exact second-order ODE of y = A sin(phi(t)) with phi' = w + 2 beta t:
    phi' y'' - phi'' y' + phi'^3 y = 0 (y' = A phi' cos phi, so y'' = (phi''/phi') y' - phi'^2 y;
    multiplied by phi' its coefficients are polynomials in t)."""
    dphi = w + 2 * beta * t
    return sp.expand(dphi * sp.Derivative(y(t), (t, 2)) - sp.diff(dphi, t) * sp.Derivative(y(t), t)
                     + dphi**3 * y(t))


def local_chirp_annihilator() -> Annihilator:
    """The linear chirp in a window, to first order in its relative rate (t from the window's
    centre, w the centre frequency, r = 2 beta / w):

        y'' + w2 y + r (t y'' - y' + 3 w2 t y) = 0,    w2 = w^2 unknown, r known.

    Derived from `chirp_second_order`: beta = r w / 2, divided by w, which gives
    (1 + r t) y'' - r y' + w^2 (1 + r t)^3 y = 0, expanded to first order in r. The equation is
    unchanged by a change of time unit t -> t / L with w -> w L, r -> r L: over a window of length L
    it holds in window units with w2 = (w L)^2 and r L. With r = 0 it is the harmonic
    annihilator (Eq. 11); with the window's rate it removes the harmonic kernels' bias on a chirp
    (a window spanning about a period at 0.5 Hz of the Fig. 9 chirp is off by up to +-2 %,
    depending on the phase).
    """
    eps = sp.Symbol("epsilon")
    exact = sp.expand(chirp_second_order().subs(beta, r * w / 2) / w)
    first = sp.expand(sp.series(exact.subs(r, eps * r), eps, 0, 2).removeO().subs(eps, 1))
    w2 = sp.Symbol("w2", positive=True)
    ode = sp.expand(first.subs(w, sp.sqrt(w2)))
    return Annihilator("local chirp", ode, (w2,), 2, known=(r,), centred=True)


def constant_blind(ann: Annihilator) -> Annihilator:
    """An annihilator of y + c for every constant c, from `ann`'s of y (one unknown theta):
    with ann's coefficient of y written theta b(t), M y = d/dt [(ann y) / b(t)], so that
    M c = d/dt (theta c) = 0. b = 1 for the harmonic (Eq. 11 becomes y''' + w2 y' = 0); for the
    local chirp b = 1 + 3 r t, 1 / b is expanded to ann's first order in its known parameter
    and M truncated there (M c is then second order in r, as ann's own error). The window
    kernels of M are the derivatives of ann's (by parts: int phi (ann y)' = -int phi' ann y),
    so they integrate a constant to zero: an offset in the signal (a sensor's, or the
    observer's y_hat's from the start-up reading) does not bias the estimate."""
    if len(ann.unknowns) != 1:
        raise ValueError(f"{ann.name}: one unknown expected")
    (th,) = ann.unknowns
    b = sp.cancel(ann.coefficients()[0] / th)
    if b.has(th) or b == 0:
        raise ValueError(f"{ann.name}: the coefficient of y must be the unknown times b(t)")
    if not b.has(t):
        ode = sp.diff(ann.ode, t)
    elif ann.known:
        eps = sp.Symbol("epsilon")
        small = {k: eps * k for k in ann.known}

        def first(e):
            return sp.expand(sp.series(sp.expand(e).subs(small), eps, 0, 2).removeO()
                             .subs(eps, 1))
        ode = first(sp.diff(first(ann.ode / b), t))
    else:
        raise ValueError(f"{ann.name}: b(t) without a known parameter to expand in")
    return Annihilator(f"{ann.name}, constant-blind", sp.expand(ode), ann.unknowns,
                       ann.order + 1, ann.known, ann.centred)


# ---------------------------------------------------------------------------------- Laplace
def ic_symbols(order: int) -> tuple:
    """y(0), y'(0), ..., y^(order-1)(0)."""
    return sp.symbols(f"y0:{order}", real=True)


def laplace(ann: Annihilator) -> tuple[sp.Expr, sp.Expr]:
    """(L, IC): the transformed ODE as L(s, Y, Y', ...) = IC(s), IC polynomial in s (Eq. 17)."""
    if ann.centred:
        raise ValueError(f"{ann.name}: t counts from the window centre; use modulated_kernels")
    ics = ic_symbols(ann.order)
    lhs, rhs = sp.Integer(0), sp.Integer(0)
    for k, c in ann.coefficients().items():
        poly = sp.Poly(c, t)
        for (m,), cm in poly.terms():
            # L{t^m y^(k)} = (-1)^m d^m/ds^m (s^k Y - sum s^(k-1-i) y_i)
            lhs += cm * (-1) ** m * sp.diff(s**k * Y(s), s, m)
            rhs += cm * (-1) ** m * sp.diff(sum(s ** (k - 1 - i) * ics[i] for i in range(k)), s, m)
    return sp.expand(lhs), sp.expand(rhs)


# ---------------------------------------------------------------------------------- functionals
@dataclass(frozen=True)
class Functional:
    """F = sum c_ab I^a[t^b y](T) + sum d_p T^p: a linear functional of y on [0, T].

    `terms` maps (a, b) -> coefficient; a >= 1 are integrals, a = 0 a point value T^b y(T) (what
    the paper's Eq. 13 has before its low-pass G(s) = 1/s^2; a larger nu removes it). `poly` maps
    p -> coefficient of T^p (from kept initial conditions; no y in it).
    """

    terms: dict = field(default_factory=dict)
    poly: dict = field(default_factory=dict)

    def kernel(self) -> sp.Expr:
        """k(tau; T) with F = int_0^T k y dtau + point part + T-polynomial part."""
        return sp.expand(sum(c * (T - tau) ** (a - 1) / sp.factorial(a - 1) * tau**b
                             for (a, b), c in self.terms.items() if a >= 1))

    def point(self) -> sp.Expr:
        """Coefficient of y(T) (terms with a = 0)."""
        return sp.expand(sum(c * T**b for (a, b), c in self.terms.items() if a == 0))

    @property
    def strictly_proper(self) -> bool:
        return all(a >= 1 for a, _ in self.terms)

    def t_polynomial(self) -> sp.Expr:
        return sum((c * T**p for p, c in self.poly.items()), sp.Integer(0))

    def evaluate(self, y_expr) -> sp.Expr:
        """F for y(tau) = y_expr (a sympy expression of tau), symbolically."""
        val = sp.integrate(sp.expand(self.kernel() * y_expr), (tau, 0, T))
        return sp.simplify(val + self.point() * y_expr.subs(tau, T) + self.t_polynomial())

    def is_zero(self) -> bool:
        return all(c == 0 for c in self.terms.values()) and all(c == 0 for c in self.poly.values())


@dataclass(frozen=True)
class Relation:
    """sum_i unknowns[i] * lhs[i] = rhs, every side a Functional of y over [0, T]."""

    unknowns: tuple
    lhs: tuple  # Functional per unknown
    rhs: Functional
    m: int  # number of s-derivatives
    nu: int  # power of s^-1

    def residual(self, values: dict, y_expr) -> sp.Expr:
        """sum theta_i F_i - F_0 for given unknowns and signal (0 if the relation holds)."""
        out = sum(values[th] * F.evaluate(y_expr) for th, F in zip(self.unknowns, self.lhs))
        return sp.simplify(out - self.rhs.evaluate(y_expr))


def _split(term: sp.Expr) -> tuple[sp.Expr, int, int | None]:
    """coeff * s^k * Y^(b)(s) -> (coeff, k, b); b is None for a pure power of s."""
    coeff, k, b = sp.Integer(1), 0, None
    for f in sp.Mul.make_args(term):
        if f == Y(s):
            b = 0
        elif isinstance(f, sp.Derivative) and f.expr == Y(s):
            b = f.derivative_count
        elif f == s:
            k += 1
        elif f.is_Pow and f.base == s and f.exp.is_Integer:
            k += int(f.exp)
        elif f.has(s):
            raise ValueError(f"unexpected factor {f} in {term}")
        else:
            coeff *= f
    return coeff, k, b


def _inverse(expr: sp.Expr) -> Functional:
    """Inverse Laplace of a strictly proper combination of s^-a d^b Y/ds^b and s^-a."""
    terms, poly = {}, {}
    for term in sp.Add.make_args(sp.expand(expr)):
        if term == 0:
            continue
        coeff, k, b = _split(term)
        a = -k
        if a < 0 or (a == 0 and b is None):
            raise ValueError(f"term {term} is improper (a time derivative of y): raise nu")
        if b is None:  # s^-a <-> t^(a-1)/(a-1)!   (kept initial conditions)
            poly[a - 1] = poly.get(a - 1, 0) + coeff / sp.factorial(a - 1)
        else:  # s^-a Y^(b) <-> (-1)^b I^a[t^b y]
            terms[(a, b)] = terms.get((a, b), 0) + coeff * (-1) ** b
    return Functional({key: v for key, v in terms.items() if v != 0},
                      {key: v for key, v in poly.items() if v != 0})


def relation(ann: Annihilator, m: int, nu: int, keep_ics: bool = False) -> Relation:
    """Derive one time-domain relation: d^m/ds^m of the transformed ODE, times s^-nu, inverted.

    keep_ics=False requires m > degree of the IC polynomial (they vanish); keep_ics=True keeps
    the IC combinations as extra unknowns (the paper's theta_1..theta_3 for the chirp).
    """
    L, IC = laplace(ann)
    dL, dIC = sp.expand(sp.diff(L, s, m)), sp.expand(sp.diff(IC, s, m))
    unknowns = list(ann.unknowns)
    if not keep_ics and dIC != 0:
        raise ValueError(f"{ann.name}: m = {m} does not eliminate the initial conditions")
    if keep_ics:
        # IC(s) = sum_j theta_ic_j s^j: the IC combinations are unknowns of their own
        deg = sp.Poly(IC, s).degree() if IC != 0 else -1
        th_ic = sp.symbols(f"theta_ic0:{deg + 1}", real=True)
        ic_poly = sum(th_ic[j] * s**j for j in range(deg + 1))
        dIC = sp.expand(sp.diff(ic_poly, s, m))
        unknowns += list(th_ic)
    total = sp.expand(s ** (-nu) * (dL - dIC))
    # split by unknown: total = sum_i theta_i X_i + X_0 (all linear in the unknowns)
    lhs = []
    rest = total
    for th in unknowns:
        part = sp.expand(total).coeff(th)
        lhs.append(_inverse(part))
        rest = sp.expand(rest - th * part)
    # sum theta_i X_i + X_0 = 0  ->  sum theta_i F_i = -F_0
    F0 = _inverse(-rest)
    rel = Relation(tuple(unknowns), tuple(lhs), F0, m, nu)
    return rel


def ic_definitions(ann: Annihilator) -> dict:
    """The kept-IC unknowns in terms of y(0), y'(0), ... and the parameters (Eq. 18)."""
    _, IC = laplace(ann)
    deg = sp.Poly(IC, s).degree()
    th_ic = sp.symbols(f"theta_ic0:{deg + 1}", real=True)
    return {th_ic[j]: sp.Poly(IC, s).coeff_monomial(s**j) for j in range(deg + 1)}


# ---------------------------------------------------------------------------------- realisations
@dataclass(frozen=True)
class FilterChain:
    """F(T) = g_0(T) y(T) + x_1(T): nested integrators, x_a' = g_a(t) y + x_(a+1), x_(A+1) = 0.

    stage_inputs[a] is the polynomial g_a(t) multiplying y at depth a (a = 1 is the outermost
    integrator, a = 0 the direct feed-through). This is the linear time-varying state space of
    Eq. (13).
    """

    stage_inputs: dict  # depth a -> polynomial in t

    def states(self) -> int:
        return max(self.stage_inputs, default=0)


def filter_chain(F: Functional) -> FilterChain:
    """Group I^a[t^b y] terms by depth: F = I(g_1 y + I(g_2 y + ...))."""
    stages: dict = {}
    for (a, b), c in F.terms.items():
        stages[a] = sp.expand(stages.get(a, 0) + c * t**b)
    return FilterChain(stages)


def chain_value(chain: FilterChain, y_expr, T_val=T) -> sp.Expr:
    """Evaluate a filter chain symbolically for y(t) = y_expr(t) (integrating stage by stage)."""
    A = chain.states()
    x = sp.Integer(0)
    for a in range(A, 0, -1):
        integrand = chain.stage_inputs.get(a, 0) * y_expr + x
        x = sp.integrate(integrand, (t, 0, t))
    return (x + chain.stage_inputs.get(0, 0) * y_expr).subs(t, T_val)


def kernel_in_u(F: Functional) -> sp.Expr:
    """Kernel over the unit window: k(u) = k(tau = u, T = 1). F(T) scales as T^deg+1 int k(u)y du."""
    return sp.expand(F.kernel().subs({tau: u, T: 1}))


def modulated_kernels(ann: Annihilator, phi: sp.Expr) -> tuple[sp.Expr, ...]:
    """The modulating-function identity over the unit window, by parts: for phi(u) vanishing to
    order >= ann.order at u = 0 and u = 1,

        int_0^1 phi sum_k c_k y^(k) du = int_0^1 [sum_k (-1)^k (c_k phi)^(k)] y du = 0,

    (t = u, or u - 1/2 for a centred annihilator). Returns the kernels (k_1, ..., k_n, k_0) of
    sum_i theta_i int k_i y du = int k_0 y du, polynomials in u (and in the known parameters).
    For phi = (-tau)^m (T - tau)^(nu-1) / (nu-1)! this is the relation R(m, nu) of `relation`.
    """
    tt = u - sp.Rational(1, 2) if ann.centred else u
    for end in (0, 1):
        for k in range(ann.order):
            if sp.simplify(sp.diff(phi, u, k).subs(u, end)) != 0:
                raise ValueError(f"phi must vanish to order {ann.order} at u = {end}")
    total = sp.expand(sum((-1) ** k * sp.diff(c.subs(t, tt) * phi, u, k)
                          for k, c in ann.coefficients().items()))
    cols = [sp.expand(total.coeff(th)) for th in ann.unknowns]
    rest = sp.expand(total - sum(th * c for th, c in zip(ann.unknowns, cols)))
    if any(rest.has(th) or c.has(th) for th in ann.unknowns for c in cols):
        raise ValueError(f"{ann.name}: not linear in the unknowns")
    return (*cols, sp.expand(-rest))
