"""Hostile input (issue 12): every refusal clean (exit 2, one line), nothing destroyed."""

import json
import random
import shutil

import pytest

from .helpers import MODEL, assert_one_line_error, run_cli


@pytest.fixture(scope="module")
def rig_elf(tmp_path_factory):
    """A board image of the model file, built for these tests (with its build digest)."""
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("needs arm-none-eabi-gcc")
    from pneugen.firmware.build import build_image
    from pneugen.model.rigfile import load_rig
    from pneugen.toolchain import GENERATED

    return build_image(load_rig(MODEL), "rig", GENERATED, tmp_path_factory.mktemp("fw")).elf


def test_corrupt_and_truncated_images_are_refused_never_crash(tmp_path, rig_elf):
    from pneugen.firmware.flash import ImageError, read_image

    elf = rig_elf.read_bytes()
    rng = random.Random(7)
    refused = 0
    for i in range(150):
        d = bytearray(elf)
        if i % 2:
            d = d[:rng.randrange(0, len(d))]
        else:
            for _ in range(rng.randrange(1, 40)):
                d[rng.randrange(0, 2048)] = rng.randrange(256)
        p = tmp_path / "x.elf"
        p.write_bytes(bytes(d))
        try:
            read_image(p)
        except ImageError as e:
            assert "\n" not in str(e)
            refused += 1
    assert refused >= 75  # every truncation is refused (a header bit flip may be harmless)


@pytest.mark.parametrize("content", [b"", b"\x7fELF", b"\x7fELF\x01\x01\x01" + b"\0" * 40,
                                     b"not an elf at all" * 10])
def test_flash_refuses_garbage_in_one_line(tmp_path, content):
    p = tmp_path / "bad.elf"
    p.write_bytes(content)
    cp = run_cli("flash", "--elf", p)
    assert_one_line_error(cp, str(p), code=2)


def test_flash_refuses_a_device(tmp_path):
    cp = run_cli("flash", "--elf", "/dev/zero")
    assert_one_line_error(cp, "/dev/zero", code=2)


@pytest.mark.parametrize("path, fragment", [("/dev/zero", "not a regular file"),
                                            ("/tmp", "is a directory")])
def test_model_file_that_is_not_a_file(path, fragment):
    assert_one_line_error(run_cli("formulas", "--model", path), fragment, code=2)


def test_estimate_never_overwrites_its_input(tmp_path):
    sig = tmp_path / "s.csv"
    text = "t,y\n" + "".join(f"{k / 1000:.3f},0.0\n" for k in range(10))
    sig.write_text(text)
    cp = run_cli("estimate", "--kind", "harmonic", "--input", sig, "--output", sig)
    assert_one_line_error(cp, "is the input file", code=2)
    assert sig.read_text() == text
    cp = run_cli("estimate", "--kind", "harmonic", "--input", sig, "--output", tmp_path)
    assert_one_line_error(cp, "is a directory", code=2)


def test_csv_with_a_repeated_column_is_refused(tmp_path):
    sig = tmp_path / "s.csv"
    sig.write_text("t,t,y\n0,0,0\n0.001,0.001,0\n")
    cp = run_cli("estimate", "--kind", "harmonic", "--input", sig, "--output", tmp_path / "o.csv")
    assert_one_line_error(cp, "column t appears more than once", code=2)


def test_huge_integer_in_a_model_file(write_model, model_text):
    p = write_model(model_text.replace("sprung_mass = 115.0", "sprung_mass = " + "9" * 400, 1))
    assert_one_line_error(run_cli("formulas", "--model", p), "sprung_mass", "finite", code=2)


HOSTILE_NAMES = ["na*/rrow", 'na"rrow', "nar\nrow", "narrow\x00", "", "1narrow", "n" * 33,
                 "nar row", "nar-row", "na\\rrow", "\u00e9", "narrow\u202e"]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_pipe_names_that_could_reach_c_are_refused(model_text, name):
    from pneugen.errors import ModelFileError
    from pneugen.model.rigfile import parse_rig

    text = model_text.replace('name = "narrow"', f"name = {json.dumps(name)}", 1)
    with pytest.raises(ModelFileError) as e:
        parse_rig(text, "h.toml")
    assert "[[pipe]] #1 name" in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("key, value", [("name", "nieto */ int x;"), ("name", 'a"b'),
                                        ("description", "two\nlines"), ("description", "x" * 300),
                                        ("description", "tab\there")])
def test_rig_text_that_could_reach_c_is_refused(model_text, key, value):
    from pneugen.errors import ModelFileError
    from pneugen.model.rigfile import parse_rig

    import re

    text = re.sub(rf'(?m)^{key} = "[^"\n]*"', lambda m: f"{key} = {json.dumps(value)}",
                  model_text, count=1)
    with pytest.raises(ModelFileError) as e:
        parse_rig(text, "h.toml")
    assert f"[rig] {key}" in str(e.value)


def test_safe_pipe_must_name_a_pipe(model_text):
    from pneugen.errors import ModelFileError
    from pneugen.model.rigfile import parse_rig

    text = model_text.replace('safe_pipe = "narrow"', 'safe_pipe = "wide */"', 1)
    with pytest.raises(ModelFileError, match="safe_pipe"):
        parse_rig(text, "h.toml")


def test_generate_replaces_only_a_folder_it_generated(tmp_path):
    mine = tmp_path / "models"
    mine.mkdir()
    (mine / "rig.toml").write_text(MODEL.read_text())
    cp = run_cli("generate", "--out", mine)
    assert_one_line_error(cp, "was not generated by pneugen", code=2)
    assert [p.name for p in mine.iterdir()] == ["rig.toml"]
    gen = tmp_path / "gen"
    run_cli("generate", "--out", gen, check=True)
    run_cli("generate", "--out", gen, check=True)  # its own folder: replaced
    (gen / "notes.txt").write_text("mine")
    cp = run_cli("generate", "--out", gen)
    assert_one_line_error(cp, "notes.txt", code=2)
    assert (gen / "notes.txt").read_text() == "mine"


def test_a_hostile_file_name_reaches_c_escaped_and_the_firmware_builds(tmp_path, model_text):
    """The model file's name goes into the generated header (MODEL_NAME, banners): quotes,
    backslashes, '?', a comment end and a newline are escaped, and the firmware still builds."""
    from pneugen.codegen.generate import generate
    from pneugen.firmware.build import build_image
    from pneugen.model.rigfile import load_rig

    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("needs arm-none-eabi-gcc")
    evil = tmp_path / 'ev"il\\*?\n??=.toml'
    evil.write_text(model_text.replace('name = "nieto2011"', 'name = ""', 1))
    rig = load_rig(evil)
    gen = tmp_path / "gen"
    generate(rig, gen)
    header = (gen / "pneugen_model.h").read_text()
    assert '#define PNEUGEN_MODEL_NAME "ev\\"il\\\\*\\077\\012\\077\\077=' in header
    img = build_image(rig, "pil", gen, tmp_path / "fw", check_generated=False)
    assert img.elf.is_file()


def test_an_image_changed_after_its_build_is_refused(tmp_path, rig_elf):
    """A flipped byte in the code passes every structural check; the build's digest catches it."""
    from pneugen.firmware.flash import ImageError, check_digest

    src = rig_elf
    elf = tmp_path / src.name
    data = bytearray(src.read_bytes())
    shutil.copy(src.parent / (src.name + ".sha256"), tmp_path / (src.name + ".sha256"))
    elf.write_bytes(bytes(data))
    assert check_digest(elf)
    data[len(data) // 2] ^= 0x01
    elf.write_bytes(bytes(data))
    with pytest.raises(ImageError, match="changed since"):
        check_digest(elf)


@pytest.mark.parametrize("argv", [
    ["simulate", "--scenario", "models/scenarios/fig10a.toml", "--modes", "passive:narrow"],
    ["bench", "laws"], ["bench", "codegen"], ["report"]])
def test_an_output_folder_that_is_a_file_is_refused_before_any_work(tmp_path, argv):
    """Refused in one line at once (no progress line, no run), the file left as it was."""
    f = tmp_path / "notes.txt"
    f.write_text("mine\n")
    cp = run_cli(*argv, "--out", str(f), timeout=60)
    assert_one_line_error(cp, "exists and is not a folder", code=2)
    assert cp.stderr.count("\n") <= 1 and f.read_text() == "mine\n"
