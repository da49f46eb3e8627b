"""Recordings a rig cannot have made are refused before any simulation (calibration/recording.py
module doc): one line, exit 2; keys a recording cannot fit are not fitted (calibration/fit.py
`unexcited`)."""

import json
import math

import pytest

from pneugen.model.rigfile import load_rig

from .helpers import ROOT, assert_one_line_error, run_cli

PHYS = ROOT / "models" / "nieto2011_physical.toml"


def recording(path, n=2000, dt=1e-3, y=1e-3, x=0.5e-3, p=1000.0, p0=0.0, valves=None,
              prefix=""):
    rows = [f"{k * dt!r},{y * math.sin(k / 50):.6g},{x * math.sin(k / 50):.6g},"
            f"{p0 + p * math.sin(k / 50):.6g},{valves(k) if valves else (1 if k < n // 2 else 2)}"
            for k in range(n)]
    path.write_text(prefix + "t,y,x,p_s,valves\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


@pytest.mark.parametrize("label,kw,words", [
    ("x beyond the LVDT", {"x": 1.0}, ["x = ", "lvdt_range"]),
    ("y of 1e300", {"y": 1e300}, ["y = ", "1 m"]),
    ("p_s below vacuum", {"p": 0.0, "p0": -2e5}, ["p_s = ", "vacuum"]),
    ("p_s beyond the sensor", {"p0": 1e7}, ["p_s = ", "full scale"]),
    ("1 s samples", {"dt": 1.0, "n": 50}, ["sample interval"]),
    ("1 ns samples", {"dt": 1e-9}, ["sample interval"]),
    ("x constant", {"x": 0.0}, ["column x is constant"]),
    ("p_s constant", {"p": 0.0}, ["column p_s is constant"]),
])
def test_a_recording_no_rig_can_make_is_one_line(tmp_path, label, kw, words):
    rec = recording(tmp_path / "r.csv", **kw)
    r = run_cli(*["replay", "--model", str(PHYS), "--recording", str(rec), "--json"])
    assert_one_line_error(r, *words, code=2)


def test_a_spreadsheet_byte_order_mark_is_read(tmp_path):
    rec = recording(tmp_path / "r.csv", prefix="\ufeff")
    r = run_cli(*["replay", "--model", str(PHYS), "--recording", str(rec), "--json"])
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rms_x"] > 0


def test_keys_of_a_pipe_the_recording_never_opens_are_not_fitted(tmp_path):
    """Only the narrow pipe open: by default its valve and the damping are fitted and the wide
    valve is named as not fitted; asked for explicitly, it is refused."""
    p_g = load_rig(PHYS).static_gauge_pressure
    rec = recording(tmp_path / "r.csv", n=1500, p0=p_g, valves=lambda k: 1)
    out = tmp_path / "m2.toml"
    r = run_cli(*["calibrate", "--model", str(PHYS), "--recording", str(rec), "--out", str(out),
                 "--json"], timeout=600)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d["parameters"]) == {"narrow.valve_C", "damping", "friction",
                                    "polytropic_exponent", "valve_delay", "sprung_mass",
                                    "air_spring.volume", "air_spring.effective_area_slope"}
    assert "wide.valve_C" in d["not_fitted"] and "never opens pipe wide" in d["not_fitted"]["wide.valve_C"]
    assert out.is_file()
    r = run_cli(*["calibrate", "--model", str(PHYS), "--recording", str(rec), "--out",
                 str(tmp_path / "m3.toml"), "--fit", "wide.valve_C"])
    assert r.returncode == 2 and "never opens pipe wide" in r.stderr
    assert not (tmp_path / "m3.toml").exists()


def test_a_recording_at_another_load_is_refused_before_the_fit(tmp_path):
    """Its mean spring pressure (here 0 Pa gauge, the spring empty) is not the model's static
    pressure: one line, instead of a fit that meets NaN."""
    rec = recording(tmp_path / "r.csv", n=1500)
    r = run_cli(*["calibrate", "--model", str(PHYS), "--recording", str(rec), "--out",
                  str(tmp_path / "m2.toml")])
    assert_one_line_error(r, "static pressure", code=2)


def _write(path, header, rows, sep=","):
    path.write_text(sep.join(header) + "\n" + "\n".join(sep.join(r) for r in rows) + "\n",
                    encoding="utf-8")
    return path


def _columns(n=400, dt=1e-3):
    t = [k * dt for k in range(n)]
    return {"t": t, "y": [1e-3 * math.sin(k / 50) for k in range(n)],
            "x": [5e-4 * math.sin(k / 50 - 0.3) for k in range(n)],
            "p_s": [2.5e5 + 1e3 * math.sin(k / 50) for k in range(n)],
            "valves": [1 if k < n // 2 else 2 for k in range(n)]}


@pytest.mark.parametrize("stamp", ["float32", "jitter"])
def test_time_stamps_off_the_clock_by_rounding_or_jitter_are_read_on_the_uniform_clock(tmp_path, stamp):
    """A logger's float32 time stamps (60 s: 4 us steps) or a DAQ's 2 us jitter at 1 kHz were
    refused as not uniform; they are read on their least-squares clock. 10 % of an interval
    off is still refused."""
    import numpy as np

    from pneugen.calibration.recording import read_recording
    rig, c = load_rig(PHYS), _columns()
    t = np.array(c["t"]) + 60.0
    off = {"float32": t.astype(np.float32).astype(float) - t,
           "jitter": np.random.default_rng(1).uniform(-2e-6, 2e-6, len(t))}[stamp]
    assert np.ptp(np.diff(t + off)) > 1e-6  # what the old check refused
    names = list(c)
    rows = [[repr(float(v)) for v in (t + off)]] + [[repr(float(v)) for v in c[k]] for k in names[1:]]
    rec = read_recording(_write(tmp_path / "r.csv", names, list(zip(*rows))), rig)
    assert np.allclose(rec.t, t, rtol=0, atol=np.abs(off).max()) and abs(rec.dt - 1e-3) < 1e-8
    assert np.ptp(np.diff(rec.t)) < 1e-9
    rows[0] = [repr(float(v)) for v in t + np.where(np.arange(len(t)) == 123, 1e-4, 0.0)]
    r = run_cli("replay", "--model", str(PHYS), "--recording",
                str(_write(tmp_path / "bad.csv", names, list(zip(*rows)))))
    assert_one_line_error(r, "line 125", "off a uniform clock", code=2)


def test_a_header_quoted_padded_reordered_or_with_more_columns_is_read(tmp_path):
    import numpy as np

    from pneugen.calibration.recording import read_recording
    rig, c = load_rig(PHYS), _columns()
    order = ["valves", "p_s", "T_air", "x", "y", "t"]
    c["T_air"] = [293.15] * len(c["t"])
    rows = list(zip(*[[repr(float(v)) for v in c[k]] for k in order]))
    rec = read_recording(_write(tmp_path / "r.csv", [f' "{k}" ' for k in order], rows, sep=", "), rig)
    for k in ("t", "y", "x", "p_s", "valves"):
        assert np.allclose(getattr(rec, k), c[k], rtol=0, atol=1e-12), k
    semi = _write(tmp_path / "s.csv", list(c), list(zip(*[[repr(float(v)) for v in c[k]] for k in c])),
                  sep=";")
    r = run_cli("replay", "--model", str(PHYS), "--recording", str(semi))
    assert_one_line_error(r, "missing column", "not comma-separated", code=2)
    c["t"][200] = c["t"][199]
    back = _write(tmp_path / "b.csv", list(c), list(zip(*[[repr(float(v)) for v in c[k]] for k in c])))
    assert_one_line_error(run_cli("replay", "--model", str(PHYS), "--recording", str(back)),
                          "line 202", "does not increase", code=2)
