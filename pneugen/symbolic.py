"""sympy -> CasADi: one expression object feeds the tests (sympy), the simulation and the C code.

`sympy_to_casadi(expr, {symbol: casadi_expr})` walks the sympy tree and rebuilds it with CasADi
operations (SX or MX), sharing repeated sub-expressions. Unknown symbols are an error, never a
silent zero.
"""

from __future__ import annotations

import functools
import operator

import casadi as ca
import sympy as sp
from sympy.logic.boolalg import BooleanFalse, BooleanTrue

_FUNCS = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.asin: ca.asin, sp.acos: ca.acos,
    sp.atan: ca.atan, sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh, sp.exp: ca.exp,
    sp.log: ca.log, sp.Abs: ca.fabs, sp.sign: ca.sign, sp.floor: ca.floor, sp.ceiling: ca.ceil,
    sp.erf: ca.erf,
}


def sympy_to_casadi(expr: sp.Basic, mapping: dict, memo: dict | None = None):
    """Rebuild `expr` with CasADi operations; `mapping` gives a CasADi value for every symbol."""
    memo = {} if memo is None else memo
    return _conv(sp.sympify(expr), mapping, memo)


def _conv(e, mapping, memo):
    if e in memo:
        return memo[e]
    out = _conv1(e, mapping, memo)
    memo[e] = out
    return out


def _conv1(e, mapping, memo):
    """One node: a symbol from `mapping`, else the handler of the node's sympy type (the first
    class of its MRO in _HANDLERS), whose children are converted by `c`."""
    if e.is_Symbol:
        if e not in mapping:
            raise KeyError(f"sympy_to_casadi: no CasADi value for symbol {e}")
        return mapping[e]
    for cls in type(e).__mro__:
        handler = _HANDLERS.get(cls)
        if handler is not None:
            return handler(e, lambda a: _conv(a, mapping, memo))
    raise NotImplementedError(f"sympy_to_casadi: unsupported {type(e).__name__}: {e}")


# ------------------------------------------------------------------------- handlers by node type
def _fold(op):
    """An n-ary node (Add, Mul, Min, Max, And, Or) as a left fold of the binary CasADi `op`."""
    def handler(e, c):
        return functools.reduce(op, [c(a) for a in e.args])

    return handler


def _relation(op):
    """A relational node lhs (op) rhs."""
    def handler(e, c):
        return op(c(e.lhs), c(e.rhs))

    return handler


def _pow(e, c):
    """b**x with the square root, its inverse and small integer powers spelled out."""
    base, ex = e.args
    b = c(base)
    if ex == sp.Rational(1, 2):
        return ca.sqrt(b)
    if ex == -sp.Rational(1, 2):
        return 1 / ca.sqrt(b)
    if ex.is_Integer:
        k = int(ex)
        if k == -1:
            return 1 / b
        if k == 2:
            return b * b
        return b ** k if k > 0 else 1 / (b ** (-k))
    return b ** c(ex)


def _piecewise(e, c):
    """Piecewise((e1, c1), (e2, c2), ..., (en, True)) -> nested if_else, last branch default."""
    *branches, (last_expr, last_cond) = e.args
    out = c(last_expr)
    for expr_i, cond_i in reversed(branches):
        out = ca.if_else(c(cond_i), c(expr_i), out)
    return out


def _function(e, c):
    """An elementary function of _FUNCS applied to its converted arguments."""
    return _FUNCS[e.func](*[c(a) for a in e.args])


_HANDLERS = {
    sp.Integer: lambda e, c: int(e),
    sp.Rational: lambda e, c: float(e.p) / float(e.q),
    sp.Float: lambda e, c: float(e),
    sp.NumberSymbol: lambda e, c: float(e),
    BooleanTrue: lambda e, c: 1,
    BooleanFalse: lambda e, c: 0,
    sp.Add: _fold(operator.add),
    sp.Mul: _fold(operator.mul),
    sp.Pow: _pow,
    sp.Min: _fold(ca.fmin),
    sp.Max: _fold(ca.fmax),
    sp.Piecewise: _piecewise,
    sp.atan2: lambda e, c: ca.atan2(c(e.args[0]), c(e.args[1])),
    sp.StrictLessThan: _relation(operator.lt),
    sp.LessThan: _relation(operator.le),
    sp.StrictGreaterThan: _relation(operator.gt),
    sp.GreaterThan: _relation(operator.ge),
    sp.Equality: _relation(operator.eq),
    sp.Unequality: _relation(operator.ne),
    sp.And: _fold(ca.logic_and),
    sp.Or: _fold(ca.logic_or),
    sp.Not: lambda e, c: ca.logic_not(c(e.args[0])),
    **{f: _function for f in _FUNCS},
}
