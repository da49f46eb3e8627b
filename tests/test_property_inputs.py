"""Property-based hostile input (issue 12, item 6): any model file, scenario file or signal CSV
given to the command line ends in exit 0 or 2 (one line naming the problem) within a time limit,
never in an internal error (exit 70) or a traceback.

The CLI runs in this process (`pneugen.cli.main`), so hypothesis can try many files quickly;
the model files are mutations of the paper's rig (a value replaced by a hostile one, a line
dropped or repeated, a key added), the scenarios are drawn from the scenario tables' keys with
hostile values, and the signals are CSV text with hostile headers and cells.
"""

import contextlib
import io
import math
import re
import signal

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pneugen.cli import main

from .helpers import MODEL

LIMIT_S = 60  # a single command on a hostile file must end within this (wall clock, generous)
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

HOSTILE = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e300", "-1e300", "1e-300", "0.0",
                     "9" * 400, "-" + "9" * 400, "true", '""', '"x"', '"*/ #include"',
                     '"a\\nb"', "[]", "[1, 2]", "{}", "1e30", "3", "-0.0", '"f_tr*1.2.3"',
                     '"f_tr*-1"', '"peak:nope"', "2147483648", "-2147483649"]),
    st.floats(allow_nan=True, allow_infinity=True).map(lambda v: repr(v).replace("nan", "nan")
                                                       .replace("inf", "inf")),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
)


@contextlib.contextmanager
def _time_limit(seconds: int):
    def boom(*_):
        raise TimeoutError(f"a command took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _run(argv) -> tuple[int, str]:
    err = io.StringIO()
    with _time_limit(LIMIT_S), contextlib.redirect_stderr(err), \
            contextlib.redirect_stdout(io.StringIO()):
        rc = main([str(a) for a in argv])
    return rc, err.getvalue()


def _assert_clean(rc: int, err: str, what: str):
    assert rc in (0, 2), f"{what}: exit {rc}: {err}"
    if rc == 2:
        lines = [ln for ln in err.splitlines() if ln.strip() and "warning" not in ln]
        assert len(lines) == 1, f"{what}: {err}"
        assert "Traceback" not in err and "internal error" not in err


_VALUE_LINE = re.compile(r"^(\s*[A-Za-z_]+\s*=\s*)([^#\n]*?)(\s*(#.*)?)$", re.M)


@st.composite
def mutated_model(draw):
    text = MODEL.read_text()
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        value_lines = [i for i, ln in enumerate(lines) if _VALUE_LINE.match(ln)]
        op = draw(st.sampled_from(["value", "value", "value", "drop", "repeat", "key", "table"]))
        i = draw(st.sampled_from(value_lines))
        if op == "value":
            lines[i] = _VALUE_LINE.match(lines[i]).group(1) + draw(HOSTILE)
        elif op == "drop":
            lines[i] = ""
        elif op == "repeat":
            lines.insert(i, lines[i])
        elif op == "key":
            lines.insert(i, draw(st.sampled_from(["wobble", "valve_delay", "allow_closed",
                                                  "name", "restriction"])) + " = "
                         + draw(HOSTILE))
        else:
            lines.append(draw(st.sampled_from(["[[pipe]]\nname = \"x\"\nrestriction = 1e-6",
                                               "[rig]", "[valves]\ndelay = 0.01", "[[pipe]]"])))
    return "\n".join(lines) + "\n"


@SETTINGS
@given(text=mutated_model())
def test_any_model_file_is_refused_cleanly_or_accepted(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("m") / "rig.toml"
    p.write_text(text)
    rc, err = _run(["formulas", "--model", p])
    _assert_clean(rc, err, "formulas")


NEEDS = {"piecewise": [], "harmonic": [], "chirp": ["amplitude", "f_start", "f_end", "duration"],
         "road": ["road_class", "speed", "duration"], "csv": ["path"]}
SANE = {"amplitude": ["1e-3", "3e-3"], "f_start": ["1.0", "0.5"], "f_end": ["5.0", "2.0"],
        "duration": ["0.5", "1.0", "2.0"], "road_class": ['"C"', '"A"'], "speed": ["10.0"],
        "path": ['"/dev/zero"', '"missing.csv"', '"."'], "frequency": ["2.0", '"f_tr"',
                                                                     '"peak:wide"', '"f_tr*1.2"'],
        "noise_variance": ["5e-9", "0.0"], "seed": ["1", "7"], "phase": ["0.5"],
        "f_low": ["0.5"], "f_high": ["10.0"], "measured": ['"response"', '"excitation"'],
        "initial_pipe": ['"narrow"', '"wide"', '"nope"'], "settle_time": ["0.1", "5.0"],
        "sample_rate": ["1000.0", "0.0", "500.0"], "modes": ['["passive:narrow"]', '["scheduled"]'],
        "time": ["0.2", "0.4", "50.0"], "pipe": ['"wide"', '"narrow"', '"x"']}
OPTIONAL = {"excitation": ["noise_variance", "seed", "phase", "f_low", "f_high"],
            "loop": ["measured", "initial_pipe", "settle_time", "sample_rate", "modes"]}


def _value(draw, key):
    """Mostly a sane value for the key, sometimes a hostile one."""
    if draw(st.integers(0, 4)) == 0:
        return draw(HOSTILE)
    return draw(st.sampled_from(SANE.get(key, ["1.0"])))


@st.composite
def scenario_text(draw):
    kind = draw(st.sampled_from(list(NEEDS)))
    out = ["[excitation]", f'kind = "{kind}"' if draw(st.integers(0, 9)) else f"kind = {draw(HOSTILE)}"]
    keys = NEEDS[kind] + draw(st.lists(st.sampled_from(OPTIONAL["excitation"]), unique=True,
                                       max_size=3))
    if draw(st.integers(0, 5)) == 0 and keys:
        keys.remove(draw(st.sampled_from(keys)))  # a required key missing
    out += [f"{k} = {_value(draw, k)}" for k in keys]
    for _ in range(draw(st.integers(1 if kind in ("piecewise", "harmonic") else 0, 3))):
        out += ["[[excitation.segment]]"] + [f"{k} = {_value(draw, k)}"
                                             for k in ("duration", "amplitude", "frequency")]
    out += ["[loop]"] + [f"{k} = {_value(draw, k)}" for k in
                         draw(st.lists(st.sampled_from(OPTIONAL["loop"]), unique=True, max_size=4))]
    for _ in range(draw(st.integers(0, 2))):
        out += ["[[loop.switch]]", f"time = {_value(draw, 'time')}", f"pipe = {_value(draw, 'pipe')}"]
    return "\n".join(out) + "\n"


@SETTINGS
@given(text=scenario_text())
def test_any_scenario_file_is_refused_cleanly_or_runs(tmp_path_factory, text):
    d = tmp_path_factory.mktemp("s")
    p = d / "sc.toml"
    p.write_text(text)
    rc, err = _run(["simulate", "--scenario", p, "--modes", "passive:narrow", "--out", d / "o"])
    _assert_clean(rc, err, "simulate")


CELLS = st.one_of(st.sampled_from(["", "nan", "inf", "-", "1e309", "0x10", " 1 ", "1,2", '"3"',
                                   "\u00e9", "1e-320", "0"]),
                  st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.text(max_size=4))


@st.composite
def csv_text(draw):
    header = draw(st.sampled_from(["t,y", "t,t,y", "y,t", "t", "t,y,y", "time,y", "t,y,x", "",
                                   "t;y", "\ufefft,y"]))
    n = draw(st.sampled_from([0, 1, 5, 700, 1200]))
    f = draw(st.sampled_from([1.5, 4.0, 0.0]))
    amp = draw(st.sampled_from([3e-3, 0.0, 1.0, 1e10]))
    rows = [f"{k / 1000:.3f},{amp * math.sin(2 * math.pi * f * k / 1000):.6g}" for k in range(n)]
    for _ in range(draw(st.integers(0, 3)) if n else 0):  # a few hostile rows
        rows[draw(st.integers(0, n - 1))] = ",".join(draw(st.lists(CELLS, min_size=0, max_size=3)))
    return header + "\n" + "\n".join(rows) + "\n"


@SETTINGS
@given(text=csv_text())
def test_any_signal_file_is_refused_cleanly_or_estimated(tmp_path_factory, text):
    d = tmp_path_factory.mktemp("c")
    p = d / "s.csv"
    p.write_text(text)
    rc, err = _run(["estimate", "--kind", "harmonic", "--input", p, "--output", d / "o.csv"])
    _assert_clean(rc, err, "estimate")


@pytest.mark.parametrize("argv", [
    ["simulate", "--scenario", "models/scenarios/fig10a.toml", "--damping", "nan"],
    ["simulate", "--scenario", "models/scenarios/fig10a.toml", "--damping", "-5"],
    ["simulate", "--scenario", "models/scenarios/fig10a.toml", "--damping-ratio", "1e9"],
    ["transmissibility", "--out", "/tmp/pneugen-t.png", "--f-min", "-1"],
    ["transmissibility", "--out", "/tmp/pneugen-t.png", "--f-min", "10", "--f-max", "1"],
    ["verify-model", "--amplitude", "0"],
    ["bench", "longrun", "--hours", "inf"],
    ["bench", "longrun", "--hours", "-1"],
    ["bench", "estimators", "--runs", "0"],
])
def test_cli_numbers_out_of_range_are_refused(argv):
    rc, err = _run(argv)
    assert rc == 2, (argv, rc, err)
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1, err
