"""Files pneugen writes (`util.atomic_write`: reports, CSVs, model files, generated C) get the
mode a plain open() would give them, or keep the mode of the file they replace; mkstemp's own
0600 would leave them unreadable to the rest of the lab's group."""

from __future__ import annotations

import os
import stat

import pytest

from pneugen.util import atomic_write, write_json


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield lambda m: os.umask(m)
    os.umask(old)


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_a_new_file_gets_the_mode_open_would_give_it(tmp_path, umask, mask, mode):
    umask(mask)
    p = atomic_write(tmp_path / "out.csv", lambda fh: fh.write("t,y\n"), text=True)
    assert stat.S_IMODE(p.stat().st_mode) == mode
    assert p.read_text() == "t,y\n"
    assert os.umask(mask) == mask  # the umask read is given back


def test_a_replaced_file_keeps_its_mode(tmp_path, umask):
    p = tmp_path / "rig.json"
    p.write_text("{}")
    p.chmod(0o640)
    umask(0o077)
    write_json(p, {"a": 1})
    assert stat.S_IMODE(p.stat().st_mode) == 0o640
    assert '"a": 1' in p.read_text()
    assert [q.name for q in tmp_path.iterdir()] == ["rig.json"]  # no temporary left behind


def test_an_output_under_a_file_is_refused_before_the_work(tmp_path):
    """`check_output`: a path whose folder is a file or a device can never be written; the
    command refuses it in one line before it computes anything."""
    from pneugen.errors import PneugenError
    from pneugen.util import check_output

    f = tmp_path / "report.md"
    f.write_text("mine")
    for bad in (f / "rows.json", "/dev/null/rows.json"):
        with pytest.raises(PneugenError, match="not a folder"):
            check_output(bad, "--json")
    assert check_output(tmp_path / "new" / "rows.json", "--json")  # a folder to be made is fine
    assert f.read_text() == "mine"
