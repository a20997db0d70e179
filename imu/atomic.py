"""Atomic output files: write to a temporary sibling, then rename; never overwrite unless asked."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from imu.errors import ImuError


def check_writable(path: str | Path, overwrite: bool = False) -> Path:
    """Raise :class:`ImuError` if ``path`` exists and ``overwrite`` is False (the CLI's ``--force``)."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise ImuError(f"{p}: output exists; pass overwrite=True (CLI: --force) to replace it")
    return p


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
