"""Small helpers shared by the pipeline stages."""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import PneugenError


def _file_mode(path: Path) -> int:
    """The permission bits a written file gets: those of the file it replaces, else what
    open() would give a new one (0666 less the umask). mkstemp's own 0600 would leave a
    report, a CSV or a model file unreadable to the rest of the lab's group."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except OSError:
        mask = os.umask(0o022)  # read the umask (there is no call that only reads it)
        os.umask(mask)
        return 0o666 & ~mask


def atomic_write(path: Path, write: Callable, text: bool = False) -> Path:
    """Write a file through a temporary sibling and rename it: a crash never leaves half a file;
    the file keeps the mode of the one it replaces (`_file_mode`)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PneugenError(f"cannot create output folder {path.parent}: {e.strerror}") from None
    mode = _file_mode(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "w" if text else "wb", **({"newline": ""} if text else {})) as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def read_input(path: str | Path, limit: int, what: str,
               error: type[PneugenError] = PneugenError) -> bytes:
    """The bytes of an input file, read only if it is a regular file of at most `limit` bytes
    (a device such as /dev/zero, a FIFO or a huge file is refused before anything is read).
    Errors are one line of class `error`, naming the file."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise error(f"{what} not found: {p}") from None
    except OSError as e:
        raise error(f"{what} {p}: cannot be read ({e.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{what} is a directory: {p}")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{what} {p}: not a regular file")
    if st.st_size > limit:
        raise error(f"{what} {p}: {st.st_size} bytes, more than the {limit} a {what} may have")
    try:
        with open(p, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as e:
        raise error(f"{what} {p}: cannot be read ({e.strerror})") from None
    if len(data) > limit:
        raise error(f"{what} {p}: more than the {limit} bytes a {what} may have")
    return data


def same_file(a: str | Path, b: str | Path) -> bool:
    """True when the two paths name the same file (resolved, or the same inode)."""
    pa, pb = Path(a), Path(b)
    try:
        return pa.resolve() == pb.resolve() or (pa.exists() and pb.exists() and pa.samefile(pb))
    except OSError:
        return False


def check_output(path: str | Path, what: str, *inputs: str | Path | None) -> Path:
    """An output path that can be written without destroying anything: not a directory, and not
    one of the command's inputs. Refused in one line (PneugenError, exit 2) before any work."""
    p = Path(path)
    if p.is_dir():
        raise PneugenError(f"{what} {p} is a directory: give a file name")
    if p.parent.exists() and not p.parent.is_dir():
        raise PneugenError(f"{what} {p}: cannot create output folder {p.parent}: not a folder")
    for i in inputs:
        if i is not None and same_file(p, i):
            raise PneugenError(f"{what} {p} is the input file {i}: it would be overwritten")
    return p


def check_folder(path: str | Path, what: str = "--out") -> Path:
    """An output folder: refused in one line (PneugenError, exit 2) before any work when the
    path exists and is no folder (a file, a device), instead of after the work, at writing."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise PneugenError(f"{what} {p} exists and is not a folder")
    return p


def strict(obj):
    """obj with every non-finite number as None (JSON null) and NumPy scalars and arrays as
    Python's: what `dumps` writes (strict JSON has no NaN or Infinity)."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def dumps(obj, **kw) -> str:
    """json.dumps of `strict(obj)`: every JSON the command line writes parses in any reader."""
    return json.dumps(strict(obj), allow_nan=False, **kw)


def write_json(path: Path, obj, indent: int = 2, **kw) -> Path:
    return atomic_write(path, lambda fh: fh.write(dumps(obj, indent=indent, **kw) + "\n"),
                        text=True)


def write_text(path: Path, text: str) -> Path:
    """A text file, written through a temporary sibling (see atomic_write)."""
    return atomic_write(path, lambda fh: fh.write(text), text=True)


def save_figure(fig, path: Path, dpi: int = 110, **kw) -> Path:
    """A matplotlib figure as PNG, written through a temporary sibling (see atomic_write)."""
    return atomic_write(path, lambda fh: fig.savefig(fh, dpi=dpi, format="png", **kw))
