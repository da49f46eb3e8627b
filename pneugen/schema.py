"""Typed TOML tables: dataclasses whose fields carry a unit, rules and a docstring.

One loader (`build`) turns a parsed TOML table into a frozen dataclass, rejecting unknown keys,
missing keys, wrong types and values that break a rule, each with a one-line message naming the
file, the key, the value and the rule. Rig files, scenario files and every later table use it.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from dataclasses import MISSING
from typing import Any, Callable

from .errors import ModelFileError

Rule = Callable[[Any], "str | None"]


# ---------------------------------------------------------------------------------------- rules
def positive(v: Any) -> str | None:
    return None if v > 0 else "must be > 0"


def nonnegative(v: Any) -> str | None:
    return None if v >= 0 else "must be >= 0"


def one_of(*choices: str) -> Rule:
    def rule(v: Any) -> str | None:
        return None if v in choices else "must be one of " + ", ".join(repr(c) for c in choices)

    return rule


def in_range(lo: float, hi: float) -> Rule:
    def rule(v: Any) -> str | None:
        return None if lo <= v <= hi else f"must be in [{lo:g}, {hi:g}]"

    return rule


def below(limit: float) -> Rule:
    def rule(v: Any) -> str | None:
        return None if v < limit else f"must be < {limit:g}"

    return rule


def nonempty(v: Any) -> str | None:
    return None if len(v) > 0 else "must not be empty"


def strictly_increasing(v: Any) -> str | None:
    ok = all(b > a for a, b in zip(v, v[1:]))
    return None if ok else "must be strictly increasing"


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
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ctx.fail(where, value, f"must be a number (got {_typename(value)})")
        if not math.isfinite(value):
            raise ctx.fail(where, value, "must be finite")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ctx.fail(where, value, f"must be an integer (got {_typename(value)})")
        return value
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
    for key in table:
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ctx.fail(_key(where, key), table[key], f"unknown key (known keys: {known})")
    kwargs = {}
    for name, f in fields.items():
        key_where = _key(where, name)
        if name not in table:
            if f.default is MISSING and f.default_factory is MISSING:
                raise ctx.fail(key_where, MISSING, "missing (required)")
            continue
        value = _convert(hints[name], table[name], key_where, ctx)
        for rule in f.metadata.get("rules", ()):
            if value is None:
                break
            msg = rule(value)
            if msg:
                unit = f.metadata.get("unit")
                raise ctx.fail(key_where, table[name], msg + (f" ({unit})" if unit else ""))
        kwargs[name] = value
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        msg = check()
        if msg:
            raise ctx.fail(where or "(file)", MISSING, msg)
    return obj


def check_fields(obj: Any) -> str | None:
    """The first rule an existing dataclass instance breaks ("name = value: why"), or None."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        for rule in f.metadata.get("rules", ()):
            if value is None:
                break
            msg = rule(value)
            if msg:
                return f"{f.name} = {_fmt(value)}: {msg}"
    check = getattr(obj, "check", None)
    return check() if check is not None else None


def _key(where: str, key: str) -> str:
    """'' + 'rig' -> '[rig]'; '[rig]' + 'height' -> '[rig] height'; deeper keys join with '.'."""
    if not where:
        return f"[{key}]"
    if re.fullmatch(r"\[[\w.]+\]|\[\[\w+\]\] #\d+", where):
        return f"{where} {key}"
    return f"{where}.{key}"


def build(cls: type, table: dict, source: str = "", where: str = "") -> Any:
    """Validate `table` against dataclass `cls`; raise ModelFileError naming source, key, value, rule.

    A dataclass may define `check(self) -> str | None` for rules that involve several keys.
    """
    return _build(cls, table, where, _Ctx(source))
