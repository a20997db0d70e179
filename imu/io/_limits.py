"""Bounds on every decompression a reader does (MCAP zstd/lz4 chunks, gzip'd text, Sensor Logger zips).

A hostile or broken file can declare, or expand to, far more bytes than it holds (a "zip bomb"); a reader
never allocates more than the file's budget::

    budget = min(GYROREF_DECOMPRESS_RATIO × file size + 64 MiB, GYROREF_DECOMPRESS_MAX_MB MiB)

for all the decompressed bytes of one file together. Defaults: ratio 64 (IMU logs compress 3–10×; a
higher ratio is a bomb or a file of constants), maximum 4096 MiB. Raise either environment variable for a
legitimate file beyond them; :class:`imu.ImuError` names the file, what it declared and both settings.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from imu.errors import ImuError

RATIO_ENV = "GYROREF_DECOMPRESS_RATIO"
MAX_MB_ENV = "GYROREF_DECOMPRESS_MAX_MB"
#: Default decompressed/compressed size ratio allowed per file (see the module docstring).
DEFAULT_RATIO = 64.0
#: Default absolute maximum of decompressed bytes per file, MiB.
DEFAULT_MAX_MB = 4096.0
#: Allowance on top of the ratio so that small files are never refused, bytes.
FLOOR_BYTES = 64 << 20


def _env_float(name: str, default: float) -> float:
    raw = os.environ.get(name, "")
    if not raw:
        return default
    try:
        v = float(raw)
    except ValueError:
        raise ImuError(f"environment variable {name}={raw!r} is not a number; unset it or give e.g. "
                       f"{name}={default:g}") from None
    if not v > 0:
        raise ImuError(f"environment variable {name}={raw!r} must be > 0")
    return v


class _Readable(Protocol):
    def read(self, n: int = -1, /) -> bytes: ...


@dataclass
class Budget:
    """The decompression budget of one file (``where`` names it in errors); :meth:`take` spends from it."""

    where: str
    file_bytes: int
    limit: int
    used: int = 0

    @classmethod
    def for_file(cls, path: str | Path, where: str | None = None) -> Budget:
        p = Path(path)
        size = sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) if p.is_dir() else p.stat().st_size
        ratio = _env_float(RATIO_ENV, DEFAULT_RATIO)
        max_b = int(_env_float(MAX_MB_ENV, DEFAULT_MAX_MB) * (1 << 20))
        return cls(where or str(p), size, min(int(ratio * size) + FLOOR_BYTES, max_b))

    @property
    def left(self) -> int:
        return self.limit - self.used

    def _error(self, what: str, n: int) -> ImuError:
        return ImuError(f"{self.where}: {what} {n} bytes, beyond the decompression limit of {self.limit} bytes "
                        f"for this {self.file_bytes}-byte file ({self.used} already used); if the file is "
                        f"genuine, raise {RATIO_ENV} (default {DEFAULT_RATIO:g}) or {MAX_MB_ENV} "
                        f"(default {DEFAULT_MAX_MB:g} MiB)")

    def take(self, n: int, what: str = "decompresses to") -> None:
        """Spend ``n`` bytes; :class:`ImuError` when they exceed what is left."""
        if n > self.left:
            raise self._error(what, n)
        self.used += n

    def read(self, fh: _Readable, what: str = "decompresses to more than") -> bytes:
        """Read a decompressing stream to its end, never more than what is left (+1 byte to tell)."""
        data = fh.read(self.left + 1)
        if len(data) > self.left:
            raise self._error(what, self.left)
        self.used += len(data)
        return data


def gunzip_file(path: str | Path, budget: Budget | None = None) -> bytes:
    """The decompressed bytes of a gzip file, bounded by its :class:`Budget`; ImuError for a corrupt file."""
    import gzip
    import zlib

    b = budget or Budget.for_file(path)
    try:
        with gzip.open(path, "rb") as fh:
            return b.read(fh)
    except (OSError, EOFError, zlib.error) as err:
        raise ImuError(f"{path}: corrupt gzip file: {err}") from err


def is_gzip(path: str | Path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(2) == b"\x1f\x8b"
