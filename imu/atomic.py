"""Atomic output files: write to a temporary sibling, then rename; never overwrite unless asked.

:data:`INTERRUPTED` is set by the CLI's SIGINT handler: after a Ctrl-C no output is committed, even where the
interrupted code swallowed the ``KeyboardInterrupt`` (a C++ library that calls back into Python can turn it into
its own error and carry on).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from imu.errors import ImuError

#: Set once the user interrupted the run (Ctrl-C): :func:`atomic_path` then commits nothing.
INTERRUPTED = threading.Event()


def check_writable(path: str | Path, overwrite: bool = False) -> Path:
    """Fail before the work, not after it: raise :class:`ImuError` if ``path`` exists and ``overwrite`` is
    False (the CLI's ``--force``), if it is a folder, or if its folder cannot be written (probed by creating
    and removing a temporary file in the nearest existing folder — as the atomic write will)."""
    p = Path(path)
    if p.is_dir():
        raise ImuError(f"{p}: is a folder; give a file path for this output")
    if p.exists() and not overwrite:
        raise ImuError(f"{p}: output exists; pass overwrite=True (CLI: --force) to replace it")
    folder = p.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ImuError(f"{p}: cannot write here: {folder} is a file, not a folder; choose another output path")
    try:
        fd, probe = tempfile.mkstemp(prefix=".gyroref-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ImuError(f"{p}: cannot write into {folder} ({err.strerror}); choose another output path") from err
    return p


def check_not_input(out: str | Path, inputs: Iterable[str | Path]) -> Path:
    """Raise :class:`ImuError` if writing ``out`` would replace or alter an input: the same file (also through
    a link), or a path inside an input folder. ``overwrite`` does not matter: an input is never replaced."""
    o = Path(out)
    ro = o.resolve()
    for inp in inputs:
        ri = Path(inp).resolve()
        same = ro == ri or (o.exists() and Path(inp).exists() and os.path.samefile(o, inp))
        if same or (ri.is_dir() and ri in ro.parents):
            what = "is" if same else "is inside"
            raise ImuError(f"{o}: the output {what} the input {inp}; choose another output path (--force never "
                           "replaces an input)")
    return o


@contextlib.contextmanager
def atomic_path(path: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success it is renamed onto ``path``.

    On an exception the temporary file is removed and ``path`` is untouched.
    """
    p = check_writable(path, overwrite)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the user's usual permissions
    try:
        yield tmp_path
        if INTERRUPTED.is_set():
            raise KeyboardInterrupt
        if not overwrite and p.exists():
            raise ImuError(f"{p}: output appeared while writing; pass overwrite=True (CLI: --force)")
        os.replace(tmp_path, p)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write(path: str | Path, write: Callable[[Path], None], overwrite: bool = False) -> Path:
    """Call ``write(tmp_path)`` and move the result onto ``path`` atomically; returns ``path``."""
    with atomic_path(path, overwrite) as tmp:
        write(tmp)
    return Path(path)
