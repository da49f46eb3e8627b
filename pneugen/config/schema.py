"""Typed TOML tables: dataclasses whose fields carry a unit, rules and a docstring.

One loader (`build`) turns a parsed TOML table into a frozen dataclass, rejecting unknown keys,
missing keys, wrong types and values that break a rule, each with a one-line message naming the
file, the key, the value and the rule. Rig files, scenario files and every later table use it.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
import types
import typing
from dataclasses import MISSING
from typing import Any, Callable

from ..errors import ModelFileError

Rule = Callable[[Any], "str | None"]


# ---------------------------------------------------------------------------------------- rules
# A rule is a callable value -> None (fine) or the reason it is refused ("must be ..."); its
# `text` states the rule for the documentation of the tables (`config.doc`).
IDENTIFIER = r"[A-Za-z][A-Za-z0-9_]{0,31}"  # every name that reaches C, a linker script or a mode


def _rule(text: str, ok: Callable[[Any], bool], why: str | None = None) -> Rule:
    def rule(v: Any) -> str | None:
        return None if ok(v) else (why or f"must be {text}")

    rule.text = text
    return rule


positive = _rule("> 0", lambda v: v > 0)
nonnegative = _rule(">= 0", lambda v: v >= 0)
nonempty = _rule("not empty", lambda v: len(v) > 0, "must not be empty")
strictly_increasing = _rule("strictly increasing", lambda v: all(b > a for a, b in zip(v, v[1:])))
identifier = _rule(f"a name matching {IDENTIFIER}", lambda v: re.fullmatch(IDENTIFIER, v) is not None,
                   f"must be a name of 1-32 letters, digits and _ starting with a letter "
                   f"({IDENTIFIER})")

optional_identifier = _rule(f"empty or a name matching {IDENTIFIER}",
                            lambda v: v == "" or re.fullmatch(IDENTIFIER, v) is not None,
                            f"must be empty or a name of 1-32 letters, digits and _ starting "
                            f"with a letter ({IDENTIFIER})")


def one_of(*choices: str) -> Rule:
    return _rule("one of " + ", ".join(repr(c) for c in choices), lambda v: v in choices)


def in_range(lo: float, hi: float) -> Rule:
    """lo <= v <= hi (the rule's `bounds`: (lo, hi))."""
    rule = _rule(f"in [{lo:g}, {hi:g}]", lambda v: lo <= v <= hi)
    rule.bounds = (lo, hi)
    return rule


def above(lo: float, hi: float) -> Rule:
    """lo < v <= hi (a positive quantity with a plausible top; `bounds`: (lo, hi))."""
    rule = _rule(f"in ({lo:g}, {hi:g}]", lambda v: lo < v <= hi)
    rule.bounds = (lo, hi)
    return rule


def field_bounds(table: type, name: str) -> tuple[float, float]:
    """(lo, hi) of a numeric key of a table (its range rules; (-inf, inf) without one): what a
    value computed for the key (a calibration's) must stay within to be written back."""
    f = {f.name: f for f in dataclasses.fields(table)}[name]
    lo, hi = -float("inf"), float("inf")
    for rule in f.metadata.get("rules", ()):
        b = getattr(rule, "bounds", None)
        if b is not None:
            lo, hi = max(lo, b[0]), min(hi, b[1])
    return lo, hi


def at_most(n: int) -> Rule:
    def rule(v: Any) -> str | None:
        return None if len(v) <= n else f"at most {n} entries (got {len(v)})"

    rule.text = f"at most {n} entries"
    return rule


def each(inner: Rule) -> Rule:
    """`inner` for every element of an array."""
    def rule(v: Any) -> str | None:
        for i, x in enumerate(v):
            msg = inner(x)
            if msg:
                return f"element {i} = {x!r}: {msg}"
        return None

    rule.text = f"each {inner.text}"
    return rule


def text_line(max_len: int) -> Rule:
    """Free text on one line: printable, no control characters, at most max_len characters."""
    return _rule(f"one printable line of at most {max_len} characters",
                 lambda v: len(v) <= max_len and v.isprintable())


# ---------------------------------------------------------------------------------------- fields
def param(unit: str = "", *rules: Rule, default: Any = MISSING, doc: str = "") -> Any:
    """A dataclass field with a unit, validation rules and a one-line description."""
    meta = {"unit": unit, "rules": rules, "doc": doc}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _fmt(v: Any) -> str:
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, dict):
        return "{...}"
    if isinstance(v, (list, tuple)) and (len(v) > 4 or any(isinstance(i, dict) for i in v)):
        return f"[{len(v)} entries]"
    return str(v)


def _typename(v: Any) -> str:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, str):
        return "string"
    if isinstance(v, dict):
        return "table"
    if isinstance(v, list):
        return "array"
    if isinstance(v, (int, float)):
        return "number"
    return type(v).__name__


class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, value: Any, rule: str) -> ModelFileError:
        loc = f"{self.source}: " if self.source else ""
        if value is MISSING:
            return ModelFileError(f"{loc}{where}: {rule}")
        return ModelFileError(f"{loc}{where} = {_fmt(value)}: {rule}")


def _convert(tp: Any, value: Any, where: str, ctx: _Ctx) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        if str in args and isinstance(value, str):
            return value
        return _convert(args[0], value, where, ctx)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ctx.fail(where, value, f"must be a number (got {_typename(value)})")
        try:
            f = float(value)
        except OverflowError:
            raise ctx.fail(where, "<a number of " + str(len(str(value))) + " digits>",
                           "must be finite") from None
        if not math.isfinite(f):
            raise ctx.fail(where, value, "must be finite")
        return f
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ctx.fail(where, value, f"must be an integer (got {_typename(value)})")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ctx.fail(where, value, f"must be true or false (got {_typename(value)})")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ctx.fail(where, value, f"must be a string (got {_typename(value)})")
        return value
    if origin in (list, tuple):
        (item_tp, *_) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ctx.fail(where, value, f"must be an array (got {_typename(value)})")
        top = re.fullmatch(r"\[(\w+)\]", where)
        if top and dataclasses.is_dataclass(item_tp):
            names = [f"[[{top.group(1)}]] #{i + 1}" for i in range(len(value))]
        else:
            names = [f"{where}[{i}]" for i in range(len(value))]
        items = [_convert(item_tp, v, n, ctx) for n, v in zip(names, value)]
        return tuple(items)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ctx.fail(where, value, f"must be a table (got {_typename(value)})")
        return _build(tp, value, where, ctx)
    raise TypeError(f"schema: unsupported field type {tp!r} at {where}")  # programming error


def _build(cls: type, table: dict, where: str, ctx: _Ctx) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    _unknown(cls, where, table, ctx)
    kwargs = {}
    for name, f in fields.items():
        key_where = _key(where, name)
        if name not in table:
            if f.default is MISSING and f.default_factory is MISSING:
                raise ctx.fail(key_where, MISSING, "missing (required)")
            continue
        kwargs[name] = _field_value(f, hints[name], table[name], key_where, ctx)
    return _checked(cls(**kwargs), where, ctx)


def _unknown(cls: type, where: str, table: dict, ctx: _Ctx) -> None:
    fields = {f.name for f in dataclasses.fields(cls) if f.init}
    for key in table:
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ctx.fail(_key(where, key), table[key], f"unknown key (known keys: {known})")


def _field_value(f: dataclasses.Field, tp: Any, raw: Any, where: str, ctx: _Ctx) -> Any:
    """`raw` converted to the field's type and checked against its rules."""
    value = _convert(tp, raw, where, ctx)
    for rule in f.metadata.get("rules", ()):
        if value is None:
            break
        msg = rule(value)
        if msg:
            unit = f.metadata.get("unit")
            raise ctx.fail(where, raw, msg + (f" ({unit})" if unit else ""))
    return value


def _checked(obj: Any, where: str, ctx: _Ctx) -> Any:
    check = getattr(obj, "check", None)
    if check is not None:
        msg = check()
        if msg:
            raise ctx.fail(where or "(file)", MISSING, msg)
    return obj


def _key(where: str, key: str) -> str:
    """'' + 'rig' -> '[rig]'; '[rig]' + 'height' -> '[rig] height'; deeper keys join with '.'."""
    if not where:
        return f"[{key}]"
    if re.fullmatch(r"\[[\w.]+\]|\[\[\w+\]\] #\d+", where):
        return f"{where} {key}"
    return f"{where}.{key}"


def replace_checked(obj: Any, where: str, source: str = "", /, **changes: Any) -> Any:
    """A copy of the table `obj` with `changes`, each checked as if it had been read from the
    file `source` at `where` (e.g. "[controller]"): an unknown key, a wrong type or a broken
    rule raises the same one-line ModelFileError as loading would."""
    ctx = _Ctx(source)
    cls = type(obj)
    _unknown(cls, where, changes, ctx)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    values = {k: _field_value(fields[k], hints[k], v, _key(where, k), ctx) for k, v in changes.items()}
    return _checked(dataclasses.replace(obj, **values), where, ctx)


def build(cls: type, table: dict, source: str = "", where: str = "") -> Any:
    """Validate `table` against dataclass `cls`; raise ModelFileError naming source, key, value, rule.

    A dataclass may define `check(self) -> str | None` for rules that involve several keys.
    """
    return _build(cls, table, where, _Ctx(source))
