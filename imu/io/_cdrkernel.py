"""Compiled (numba) reading of large MCAPs: a chunk's index checks, fixed-layout CDR decoding in place.

:func:`imu.io._ros2.decode_rows` first copies every message into an ``(N, L)`` row block and then slices it;
this kernel reads only the bytes it keeps (stamp, the compact float columns) from the chunk buffer, in one
pass. It accepts exactly what ``decode_rows`` accepts (else it returns False and the caller takes the numpy
path) and its output is bit-identical (the floats are byte copies; tests compare both paths). Imported lazily:
numba's import (~0.5 s) only pays off on large files (see :data:`imu.io._mcapscan.KERNEL_MIN_BYTES`).
"""

from __future__ import annotations

import numpy as np

from imu._jit import numba


@numba.njit(cache=True, inline="always")
def _u32(b, p):  # pragma: no cover - numba
    return np.int64(b[p]) | (np.int64(b[p + 1]) << 8) | (np.int64(b[p + 2]) << 16) | (np.int64(b[p + 3]) << 24)


@numba.njit(cache=True)
def decode_fixed(buf, starts, size, n_floats, keep, t_out, f_bytes):  # pragma: no cover - numba
    """Decode messages of ``size`` bytes at ``starts`` (M,) int64 in ``buf`` (uint8) -> ``t_out`` (M,) int64
    header stamps (ns) and ``f_bytes`` (M, 8·K) uint8 (a view of the (M, K) float64 output) holding the float64
    fields ``keep`` (K,) int64. False (outputs partly written) when any message is not the plain layout of
    :mod:`imu.io._ros2` with ``n_floats`` floats — the same test as ``decode_rows``."""
    n = starts.shape[0]
    if n == 0 or size < 16:
        return False
    sl0 = _u32(buf, starts[0] + 12)
    off = 4 + ((12 + sl0 + 7) // 8) * 8
    if off + 8 * n_floats != size:
        return False
    for i in range(n):
        s = starts[i]
        if buf[s] != 0 or buf[s + 1] != 1 or _u32(buf, s + 12) != sl0:
            return False
    for i in range(n):
        s = starts[i]
        sec = _u32(buf, s + 4)
        if sec >= 2147483648:  # int32 seconds
            sec -= 4294967296
        t_out[i] = sec * 1_000_000_000 + _u32(buf, s + 8)
        for j in range(keep.shape[0]):
            src = s + off + 8 * keep[j]
            for b in range(8):
                f_bytes[i, 8 * j + b] = buf[src + b]
    return True


@numba.njit(cache=True)
def chunk_layout(buf, off_u64, order, lens, regions):  # pragma: no cover - numba
    """The indexed Message records of a chunk ``buf`` (uint8) at offsets ``off_u64`` (M,) uint64 (its
    MessageIndex entries; ``order`` (M,) their ascending order): their record lengths into ``lens`` (M,) int64
    and the byte ranges no index covers into ``regions`` (2·(M+1),) int64 as start, stop pairs; returns the
    number of ranges, or -1 when anything is off (an offset or length past the chunk, not a Message opcode,
    overlapping records) — the caller then takes the numpy path, which names the fault. Same lengths and
    ranges as that path."""
    size = buf.shape[0]
    m = off_u64.shape[0]
    ends = np.empty(m, np.int64)
    offs = np.empty(m, np.int64)
    for i in range(m):
        o = off_u64[i]
        if o > np.uint64(size) or size - np.int64(o) < 9:
            return -1
        p = np.int64(o)
        if buf[p] != 5:  # OP_MESSAGE
            return -1
        if buf[p + 8] >= 128:  # length >= 2**63
            return -1
        ln = np.int64(0)
        for b in range(7, -1, -1):
            ln = (ln << 8) | np.int64(buf[p + 1 + b])
        if ln > size - p - 9:
            return -1
        offs[i] = p
        lens[i] = ln
        ends[i] = p + 9 + ln
    prev = np.int64(0)
    k = 0
    for i in range(m):
        j = order[i]
        if offs[j] < prev:  # overlapping (or repeated) records
            return -1
        if offs[j] > prev:
            regions[2 * k] = prev
            regions[2 * k + 1] = offs[j]
            k += 1
        prev = ends[j]
    if size > prev:
        regions[2 * k] = prev
        regions[2 * k + 1] = size
        k += 1
    return k
