"""Selection by a symbolic configuration index, for the laws and the observers (CasADi SX).

The configurations of a rig are few (a pipe alone, or all shut); a choice among per-configuration
numbers or matrices is an exact sum of 0/1 indicators times values (`_pick`, `_blend`, no
branch), or an if_else chain where an unused branch may not be finite (`_sel`). At the bottom
of `control`: the transient law, the base-motion observer and the board front end import it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def applied_config(mask, valves):
    """The configuration whose valve mask is `mask` (SX or a number), or -1: `mask` is none of
    `valves` (e.g. -1: nothing reported, or all shut without `[valves] allow_closed`). What the
    law and the board front end follow as the configuration at the valves (`step`'s `applied`)."""
    out = -1.0
    for k in range(len(valves) - 1, -1, -1):
        out = ca.if_else(mask == float(valves[k]), float(k), out)
    return out


def _onehot(idx, n: int) -> list:
    """[idx == 0, ..., idx == n - 2, none of them] as 0/1 numbers (SX): the indicators of `_sel`'s
    choice (anything but 0 .. n - 2 picks the last)."""
    hot = [idx == float(k) for k in range(n - 1)]
    return hot + [1.0 - sum(hot[1:], hot[0]) if hot else 1.0]


def _pick(idx, values):
    """values[idx] (`_sel`'s choice) of numbers as sum_k [idx == k] v_k: exact (one term is
    1 v_k, the others signed zeros) and a multiply-add per value instead of a branch."""
    vals = [float(v) for v in values]
    if all(v == vals[0] for v in vals):
        return vals[0]
    return sum((h * v for h, v in zip(_onehot(idx, len(vals)), vals) if v != 0.0), 0.0)


def _blend(idx, values):
    """`_sel`'s choice among SX values of one shape as sum_k [idx == k] v_k: the same for finite
    values (the others count as signed zeros), a multiply-add each instead of a compare and
    select; only where every value is finite when the chosen one is (e.g. Pi(omega) of every
    configuration at the same omega)."""
    hot = _onehot(idx, len(values))
    out = hot[0] * values[0]
    for h, v in zip(hot[1:], values[1:]):
        out = out + h * v
    return out


def _sel(idx, values):
    """values[idx] for a symbolic integer idx (numbers: `_pick`; SX of one shape: an if_else
    chain, whose unused branches cannot poison the result)."""
    if all(isinstance(v, (int, float, np.floating)) for v in values):
        return _pick(idx, values)
    out = values[-1]
    for k in range(len(values) - 2, -1, -1):
        out = ca.if_else(idx == k, values[k], out)
    return out


def _sel_mat(idx, mats, symmetric: bool = False):
    """Elementwise selection of constant matrices by a symbolic index (`_pick`); exact zeros
    common to all stay structural zeros. Matrices of SX (a describing-function schedule's,
    finite by construction): `_blend`."""
    r, c = mats[0].shape
    M = ca.SX(r, c)
    for i in range(r):
        for j in range(c):
            if symmetric and j < i:
                M[i, j] = M[j, i]
                continue
            vals = [_num(m[i, j]) for m in mats]
            if any(isinstance(v, ca.SX) for v in vals):
                M[i, j] = _blend(idx, vals)
            elif any(v != 0.0 for v in vals):
                M[i, j] = _pick(idx, vals)
    return M


def _num(v):
    """A matrix entry as a float, or as it is (SX: a scheduled entry)."""
    return v if isinstance(v, ca.SX) else float(v)
