"""Fuzzing the generated C and the C API (issue 12, item 6): built with
-fsanitize=address,undefined -fno-sanitize-recover=all, driven with hostile inputs, every step
checked (finite outputs, a valid configuration and valve mask, valid implies f in range)."""

import shutil

import pytest

from pneugen.codegen.fuzz import fuzz, variants

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def test_hostile_inputs_through_the_c_api_quick(rig):
    res = fuzz(rig, 200_000, seed=3)
    assert res.steps == 200_000
    assert 0 < res.valid_steps < res.steps  # clean stretches are tracked, garbage is not
    assert res.faults > 0


@pytest.mark.slow
@pytest.mark.parametrize("kind, law", [("harmonic", "paper"), ("harmonic", "transient"),
                                       ("chirp", "paper"), ("chirp", "transient")])
def test_ten_million_hostile_steps_per_kind_and_law(rig, kind, law):
    r = next(v for k, lw, v in variants(rig) if (k, lw) == (kind, law))
    res = fuzz(r, 10_000_000, seed=11)
    assert res.steps == 10_000_000 and res.valid_steps > 0
