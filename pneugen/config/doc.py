"""The reference of every model-file and scenario-file key, written from the tables themselves
(unit, plausible range, default, meaning), so the documentation cannot drift from the checks.

    python -m pneugen.config.doc > docs/model-file.md      (tests/test_validation.py compares)
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import MISSING

from .rig import MAX_PIPES, RigFile
from .scenario import MAX_DURATION, ScenarioFile

HEADER = """# Model-file and scenario-file keys

Written by `python -m pneugen.config.doc` from the typed tables in `pneugen/config/` (do not
edit by hand; `tests/test_validation.py` fails when this file is stale). Every value is checked
on loading: an unknown key, a wrong type or a value outside its range is refused with one line
naming the file, the key, the value and the rule (exit 2). SI units throughout. At most
{max_pipes} `[[pipe]]` tables (the board's valve outputs); a scenario lasts at most
{max_duration:g} s. Names that reach C (pipes, the rig, `safe_pipe`) are 1-32 letters, digits and
`_`, starting with a letter.
"""


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin is not None:
        args = [a for a in typing.get_args(tp) if a is not type(None) and a is not Ellipsis]
        inner = " or ".join(_type_name(a) for a in args)
        return f"array of {inner}" if origin in (tuple, list) else inner
    return {float: "number", int: "integer", str: "string", bool: "boolean"}.get(
        tp, getattr(tp, "__name__", str(tp)))


def _default(f: dataclasses.Field) -> str:
    if f.default is MISSING and f.default_factory is MISSING:
        return "required"
    v = f.default if f.default is not MISSING else f.default_factory()
    if v is None:
        return "-"
    if isinstance(v, str):
        return f'`"{v}"`' if v else '`""`'
    if isinstance(v, bool):
        return "`true`" if v else "`false`"
    if isinstance(v, float):
        return f"`{v:g}`"
    return f"`{v}`" if not isinstance(v, tuple) else ("`[]`" if not v else f"`{list(v)}`")


def _rows(cls: type, where: str) -> tuple[list[str], list[tuple[type, str]]]:
    hints = typing.get_type_hints(cls)
    rows, nested = [], []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        args = [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
        sub = tp if dataclasses.is_dataclass(tp) else (args[0] if args else None)
        if sub is not None:
            many = typing.get_origin(tp) in (tuple, list)
            nested.append((sub, f"[[{where.strip('[]')}.{f.name}]]" if many and where
                           else (f"[[{f.name}]]" if many else
                                 (f"[{where.strip('[]')}.{f.name}]" if where else f"[{f.name}]"))))
            continue
        rules = "; ".join(getattr(r, "text", "checked") for r in f.metadata.get("rules", ()))
        unit = f.metadata.get("unit", "") or "-"
        doc = f.metadata.get("doc", "").replace("|", "\\|")
        rows.append(f"| `{f.name}` | {_type_name(tp)} | {unit} | {rules or '-'} | "
                    f"{_default(f)} | {doc} |")
    return rows, nested


def _section(cls: type, where: str, out: list[str]) -> None:
    rows, nested = _rows(cls, where)
    if rows:
        out += [f"### `{where}`" if where else "### top level", "", "| key | type | unit | range | default | meaning |",
                "|---|---|---|---|---|---|", *rows, ""]
    for sub, name in nested:
        _section(sub, name, out)


def reference_markdown() -> str:
    out = [HEADER.format(max_pipes=MAX_PIPES, max_duration=MAX_DURATION), "## Model file", ""]
    _section(RigFile, "", out)
    out += ["## Scenario file", ""]
    _section(ScenarioFile, "", out)
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":
    print(reference_markdown(), end="")
