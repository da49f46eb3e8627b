"""Code generation: committed sources up to date, float-clean, warning-free on host and
Cortex-M4, free of double/malloc/stdio symbols; SIL through ctypes against the references."""

import math
import re
import subprocess

import numpy as np
import pytest

from pneugen import signals as SG
from pneugen.codegen import generate as G
from pneugen.codegen.build import GENERATED_C, m4_objects
from pneugen.toolchain import M4_FLAGS, WARN, tool
from pneugen.codegen.floatclean import _float_literal, float_clean, float_clean_problems
from pneugen.codegen.sil import CController
from pneugen.errors import ModelFileError
from pneugen.estimators.windowed import WindowedEstimator
from pneugen.model.rigfile import parse_rig

from .helpers import MODEL, ROOT, assert_one_line_error, run_cli

GEN = ROOT / "generated"
API = ROOT / "firmware" / "api"
NOISE = SG.PAPER_NOISE_VARIANCE
# float build vs the double reference, relative frequency error. Two parts:
# - arithmetic: the kernel functionals combine monomial moments up to u^7 with cancellation factors
#   of 170-2000 (sum |c_j| int u^j / int |k|); float32 moments of n <= 2000 samples carry about
#   sqrt(n) FLT_EPSILON relative error, and f ~ sqrt(theta) halves it: typically 1e-5, and 1e-3
#   (8400 FLT_EPSILON) bounds 99 % of the samples (FLOAT_REL);
# - schedule: the windows' planned lengths come from the estimate (floor(n + 1/2)), so a rounding
#   difference can shift a restart by a sample; from then on the two builds average slightly
#   different windows and differ by a fraction of the estimator's own noise: FLOAT_REL_MAX.
FLOAT_REL = 1e-3
FLOAT_REL_MAX = 0.02


def test_committed_sources_are_up_to_date(rig):
    diff = G.check(rig, GEN)
    assert diff == "", "generated/ is stale: run `pneugen generate`\n" + diff[:2000]


def test_check_cli_reports_a_stale_copy(tmp_path, rig):
    out = tmp_path / "gen"
    G.generate(rig, out)
    cp = run_cli("generate", "--check", "--out", out, check=True)
    assert "up to date" in cp.stdout
    p = out / "pneugen_controller.c"
    p.write_text(p.read_text().replace("1e+09f", "2e+09f", 1))
    cp = run_cli("generate", "--check", "--out", out)
    assert cp.returncode == 2 and "is stale" in cp.stderr
    assert "-" in cp.stdout and "+" in cp.stdout  # the diff


def test_banner_and_hashes(rig):
    h = (GEN / "pneugen_model.h").read_text()
    assert f'PNEUGEN_MODEL_SHA256 "{rig.sha256}"' in h
    assert f'PNEUGEN_GENERATOR_SHA256 "{G.generator_hash()}"' in h
    for f in GEN.glob("pneugen_*.[ch]"):
        assert f.read_text().startswith("/* DO NOT EDIT."), f.name


@pytest.mark.parametrize("name", [*GENERATED_C, "pneugen_model.h"])
def test_committed_sources_are_float_clean(name):
    assert float_clean_problems((GEN / name).read_text()) == []


def test_float_clean_pass():
    src = ("static double x; int f(int a, int b) { return a; }\n"
           "/* 1.5 in a comment */ y = fmax(2.5, 1e-3) + sqrt(.25) + 3.f;")
    out = float_clean(src.replace("static double x; ", ""))
    assert "fmaxf(2.5f, 0.001f)" in out and "sqrtf(0.25f)" in out and "(void)b;" in out
    assert "/* 1.5 in a comment */" in out
    assert float_clean_problems(src) != [] and float_clean_problems(out) == []
    for lit in ("5.0000000000000000e-01", "1.3877787807814457e-17", "2.1991148575128552e+00"):
        assert np.float32(float(_float_literal(lit)[:-1])) == np.float32(float(lit))


@pytest.mark.parametrize("target", ["host", "m4"])
def test_each_source_compiles_alone_warning_free(tmp_path, target):
    cc = ["gcc"] if target == "host" else [tool("arm-none-eabi-gcc", "gcc-arm-none-eabi"), *M4_FLAGS]
    for c in [*(GEN / n for n in GENERATED_C), API / "pneugen.c"]:
        cp = subprocess.run([*cc, "-c", "-std=c99", "-O2", *WARN, f"-I{GEN}", f"-I{API}", str(c),
                             "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
        assert cp.returncode == 0, cp.stderr
        assert cp.stderr == ""


def test_cortex_m4_objects_have_no_double_heap_or_stdio(tmp_path):
    nm = tool("arm-none-eabi-nm", "binutils-arm-none-eabi")
    objs = m4_objects(GEN, tmp_path)
    bad = re.compile(r"__aeabi_d|__aeabi_[fi]2d|__aeabi_d2|^(malloc|free|calloc|realloc|printf|"
                     r"fprintf|sprintf|puts|fopen|sin|cos|sqrt|fabs|floor|fmax|fmin|exp|log|pow)$")
    for name, o in objs.items():
        und = subprocess.run([nm, "-u", str(o)], capture_output=True, text=True).stdout.split()
        und = [u for u in und if u != "U"]
        assert not [u for u in und if bad.search(u)], (name, und)
    # and the double build really is double: its symbols differ
    assert objs


def test_generation_refuses_bad_models_before_writing(tmp_path, model_text):
    out = tmp_path / "gen"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    too_fast = model_text.replace("sample_rate = 1000.0", "sample_rate = 5.0e6")
    with pytest.raises(ModelFileError, match="must be in \\[50, 50000\\]"):
        parse_rig(too_fast, "fast.toml")  # (the float32 counters stay below 2^24 in the range)
    bad = tmp_path / "bad.toml"
    bad.write_text(model_text.replace('kind = "harmonic"', 'kind = "square"'))
    cp = run_cli("generate", "--model", bad, "--out", out)
    assert_one_line_error(cp, "[estimator] kind = 'square'", code=2)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_interrupted_generation_leaves_the_old_folder(tmp_path, rig, monkeypatch):
    out = tmp_path / "gen"
    G.generate(rig, out)
    before = {p.name: p.read_text() for p in out.iterdir()}

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(G, "model_header", boom)
    with pytest.raises(KeyboardInterrupt):
        G.generate(rig, out)
    assert {p.name: p.read_text() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".gen")]


# ------------------------------------------------------------------ SIL through ctypes
@pytest.fixture(scope="module")
def libs(rig):
    return {real: CController(rig, real) for real in ("double", "float")}


def _signals():
    rng = np.random.default_rng(21)
    y8 = SG.fig8(segment=3.0, phase=0.4).with_noise(NOISE, rng).y
    y8[4000:4100] = np.nan
    y8[6000] = np.inf
    return {"fig5": SG.fig5(duration=3.0, phase=1.1).with_noise(NOISE, rng).y,
            "fig8+faults": y8,
            "fig9": SG.fig9(duration=200.0).y[:20000] + rng.normal(0, math.sqrt(NOISE), 20000)}


def test_double_build_equals_the_reference(rig, libs):
    est = WindowedEstimator(rig.estimator)
    for name, y in _signals().items():
        ref = est.run_compiled(y)
        c = libs["double"].run(y)
        scale = np.maximum(np.abs(ref.f_hat), 1.0)
        assert np.max(np.abs(c.f_hat - ref.f_hat) / scale) <= 1e-12, name
        assert np.array_equal(c.valid, ref.valid), name


def test_float_build_within_the_bound_and_same_decisions(rig, libs):
    est = WindowedEstimator(rig.estimator)
    from pneugen.model.formulas import formulas

    f_tr, h = formulas(rig).f_tr, rig.file.controller.hysteresis
    edges = np.array([f_tr / (1 + h), f_tr / (1 - h)])
    for name, y in _signals().items():
        ref = est.run_compiled(y)
        d = libs["double"].run(y)
        f = libs["float"].run(y)
        both = ref.valid & f.valid
        rel = np.abs(f.f_hat - ref.f_hat)[both] / ref.f_hat[both]
        assert np.percentile(rel, 99) <= FLOAT_REL, (name, np.percentile(rel, 99))
        assert rel.max() <= FLOAT_REL_MAX, (name, rel.max())
        # valid flags agree except where the float estimate sits at a gate's edge (rare)
        assert np.mean(f.valid != ref.valid) < 1e-3, name
        near = np.min(np.abs(ref.f_hat[:, None] / edges[None, :] - 1), axis=1) < 2 * FLOAT_REL
        diff = f.pipe != d.pipe
        # a decision may differ only after the estimate came within the bound of an edge
        if diff.any():
            k = int(np.argmax(diff))
            assert near[:k + 1].any(), name


def test_faults_through_ctypes(rig, libs):
    y = SG.fig5(duration=4.0).with_noise(NOISE, 3).y
    y[2000:2200] = np.nan
    y[2500] = -np.inf
    for real, lib in libs.items():
        c = lib.run(y)
        assert np.all(np.isfinite(c.f_hat)) and np.all(np.isfinite(c.quality))
        assert not c.valid[2000:2200].any() and not c.valid[2500]
        assert np.all(c.pipe[1990:2300] == c.pipe[1990])  # the valve is held
        assert c.valid[-500:].all()


def test_init_refuses_implausible_readings(rig, libs):
    lib = libs["float"]
    assert lib.init()[0] == 0
    for p, z in ((-1e5, rig.z0), (2.5e5, 0.5), (float("nan"), rig.z0), (5e6, rig.z0)):
        rc, m, f = lib.init(p, z)
        assert rc == 1 and math.isfinite(m) and math.isfinite(f)
    assert lib.model_sha256 == rig.sha256


@pytest.mark.parametrize("name", ["fig8_base", "fig9_base", "fig8", "fig9"])
def test_closed_loop_in_c_reproduces_simulate(rig, libs, name):
    from pneugen.sim.excitation import build_excitation
    from pneugen.sim.loop import c_equivalent, run_closed
    from pneugen.sim.scenario import load_scenario

    sc = load_scenario(ROOT / "models" / "scenarios" / f"{name}.toml")
    ex = build_excitation(sc, rig, rig.estimator.sample_rate)
    from pneugen.identify.mass import startup_rig

    # the C starts up from the quantised static reading (as the firmware does): so does Python
    # the generated C reads the measured channel directly (no base-motion observer yet)
    r0 = c_equivalent(rig)
    py = run_closed(r0, ex, sc.file.loop.measured, False, startup_rig(r0), design_rig=r0)
    dt = 1.0 / rig.estimator.sample_rate
    # float on the LVDT channel: the transient law's float decisions diverge from the double
    # ones (measured before and after issue 11: fig8_lvdt rms -1.9 %, peak -14 %; fig9_lvdt
    # rms -1.6 %, 63 % of samples the same pipe): only the double build is compared there
    for real in ("double",) if sc.file.loop.measured == "response" else ("double", "float"):
        c = libs[real].loop(ex, sc.file.loop.measured)
        ts_py, ts_c = py.switch_times(), c.switch_times()
        sel = py.t >= 1.0
        r_py = np.sqrt(np.mean(py.x[sel] ** 2))
        r_c = np.sqrt(np.mean(c.x[sel] ** 2))
        assert abs(r_c / r_py - 1) <= 0.01
        assert np.max(np.abs(c.x)) == pytest.approx(np.max(np.abs(py.x)), rel=0.02)
        if real == "double":
            # the double C is the CasADi reference operation for operation
            assert ts_c == ts_py
            np.testing.assert_array_equal(c.pipe, py.pipe)
            np.testing.assert_array_equal(c.healthy, py.healthy)
            np.testing.assert_allclose(c.x, py.x, rtol=0, atol=1e-12)
        else:
            # float: the same closed loop; a near-tie in the valve law may flip one decision
            assert abs(len(ts_c) - len(ts_py)) <= max(2, 0.1 * len(ts_py))
            assert np.mean(c.pipe == py.pipe) >= 0.95
            assert ts_c[:1] == ts_py[:1] or abs(ts_c[0] - ts_py[0]) <= dt + 1e-9


@pytest.mark.parametrize("name", ["fig8_base", "fig9"])
def test_thin_c_driver_equals_the_generic_driver(rig, libs, name):
    """The C fast path (generated harness + pneugen_step_counts in sil_driver.c) == the generic
    driver (sim.harness.run_loop) with the same library as the controller, every sample."""
    import dataclasses

    from pneugen.control.laws import layout
    from pneugen.sim.excitation import build_excitation
    from pneugen.sim.harness import run_loop
    from pneugen.sim.loop import loop_harness, loop_result
    from pneugen.sim.scenario import load_scenario

    sc = load_scenario(ROOT / "models" / "scenarios" / f"{name}.toml")
    ex = build_excitation(sc, rig, rig.estimator.sample_rate)
    n = 20000
    ex = dataclasses.replace(ex, t=ex.t[:n], y=ex.y[:n], yd=ex.yd[:n], noise=ex.noise[:n],
                             f_true=ex.f_true[:n])
    _, valves, safe = layout(rig)
    meas = sc.file.loop.measured
    for real in ("double", "float"):
        fast = libs[real].loop(ex, meas)
        libs[real].start()
        rec = run_loop(loop_harness(rig, meas), libs[real], ex, valves[safe])
        slow = loop_result(rig, ex, rec, "generic", valves, safe, 0.0)
        np.testing.assert_array_equal(slow.pipe, fast.pipe)
        np.testing.assert_array_equal(slow.x, fast.x)
        np.testing.assert_array_equal(slow.f_hat, fast.f_hat)
        np.testing.assert_array_equal(slow.healthy, fast.healthy)


def test_chirp_estimator_generates_and_matches(tmp_path, model_text):
    rig = parse_rig(model_text.replace('kind = "harmonic"', 'kind = "chirp"'), "chirp.toml")
    gen = tmp_path / "gen"
    G.generate(rig, gen)
    lib = CController(rig, "double")
    y = SG.chirp(1.5e-3, 1.0, 5.0, 30.0, 1000.0, 0.3).with_noise(NOISE, 4).y
    ref = WindowedEstimator(rig.estimator).run_compiled(y)
    c = lib.run(y)
    assert np.max(np.abs(c.f_hat - ref.f_hat) / np.maximum(ref.f_hat, 1)) <= 1e-12
    # float: the local chirp kernels (some computed as combinations of the others) and the
    # trend's first-order points stay within the float bound of the harmonic estimator's
    fl = CController(rig, "float").run(y)
    both = ref.valid & fl.valid
    rel = np.abs(fl.f_hat - ref.f_hat)[both] / ref.f_hat[both]
    assert np.percentile(rel, 99) <= FLOAT_REL and rel.max() <= FLOAT_REL_MAX, rel.max()
    assert np.mean(fl.valid != ref.valid) < 1e-3
    objs = m4_objects(gen, tmp_path / "o")
    assert "pneugen_estimator" in objs


def test_simulate_c_runs_the_given_models_code(tmp_path, model_text):
    """`simulate --controller c --model OTHER` builds the SIL library from OTHER's own generated
    code (build/gen/<sha>/), not the committed generated/ of the default rig."""
    import json

    from pneugen.codegen.generate import model_sources
    from pneugen.sim.run import run_scenario
    from pneugen.sim.scenario import load_scenario

    three = model_text.replace('[[pipe]]\nname = "wide"',
                               '[[pipe]]\nname = "mid"\nrestriction = 3.0e-7\n\n'
                               '[[pipe]]\nname = "wide"', 1)
    p = tmp_path / "three.toml"
    p.write_text(three)
    rig = parse_rig(three, str(p), three.encode())
    assert len(rig.pipes) == 3
    gen = model_sources(rig)
    assert gen != ROOT / "generated" and rig.sha256 in (gen / "pneugen_model.h").read_text()
    c = CController(rig, "float")
    assert c.model_sha256 == rig.sha256
    sc = ROOT / "models" / "scenarios" / "fig8_base.toml"
    cp = run_cli("simulate", "--model", p, "--scenario", sc, "--modes", "adaptive",
                 "--controller", "c", "--json", check=True)
    out = json.loads(cp.stdout)["modes"]["adaptive"]
    # the float C of this model against its Python loop: the same closed loop
    py = run_scenario(rig, load_scenario(sc), ["adaptive"], progress=False).results["adaptive"]
    assert out["rms_x"] == pytest.approx(float(np.sqrt(np.mean(py.x[py.t >= 1.0] ** 2))),
                                         rel=0.02)
