"""A sequential, fault-tolerant MCAP scanner that hands messages to a sink in bulk (numpy rows per chunk).

Why not ``mcap.reader``: it builds one Python object per message (slow for an hour of 200 Hz IMU) and it
gives up on a truncated file. This scanner walks the top-level records from the start, decompresses each
chunk, uses the chunk's MessageIndex records (when present) to gather every channel's messages as an
``(N, L)`` uint8 array in one fancy-index, and walks in Python only the bytes no index covers (Schema and
Channel records, unindexed messages). A file cut short ends the scan at the last complete record; a chunk
that fails to decompress or whose CRC does not match is skipped (both reported, see :class:`ScanResult`).
The CRC is checked where the chunk carries one (MCAP: 0 = not computed), with ISA-L's CRC-32 when installed.
Decompression is bounded (:mod:`imu.io._limits`): a chunk declaring more than the file's budget is an
error, and no chunk expands beyond the size it declares.

Files of at least :data:`KERNEL_MIN_BYTES` check each chunk's index in one compiled pass
(:func:`imu.io._cdrkernel.chunk_layout`) and let a sink with ``on_records`` decode the messages in place
(no ``(N, L)`` row copies); anything the kernel declines goes the numpy way, so results and errors are the
same (``tests/test_io_kernels.py``).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Protocol

import numpy as np

from imu.errors import ImuError
from imu.io._limits import Budget

try:  # ISA-L's CRC-32 (SIMD, ~3x zlib's): the same checksum, zlib when it is not installed
    from isal.isal_zlib import crc32 as _crc32
except ImportError:  # pragma: no cover - isal is a dependency; the fallback keeps reading without it
    from zlib import crc32 as _crc32

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
_MSG_HEAD = 2 + 4 + 8 + 8  # channel_id, sequence, log_time, publish_time
_U64 = struct.Struct("<Q")
_U32 = struct.Struct("<I")
_U16 = struct.Struct("<H")


@dataclass(frozen=True)
class SchemaRec:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRec:
    id: int
    schema_id: int
    topic: str
    message_encoding: str


class Sink(Protocol):
    """Receives messages: equal-size batches from indexed chunks, single blobs otherwise."""

    def on_rows(self, channel: ChannelRec, log_time: np.ndarray, rows: np.ndarray) -> None: ...

    def on_blob(self, channel: ChannelRec, log_time: int, data: bytes) -> None: ...


#: Files of at least this many bytes hand equal-size message batches to a sink's ``on_records`` (when it has
#: one: decoding in place with a compiled kernel, whose ~0.5 s numba import pays off only on large files);
#: smaller files, and batches ``on_records`` declines, go to ``on_rows``. Both give the same result.
KERNEL_MIN_BYTES = 8 << 20


@dataclass
class ScanResult:
    """What the scan found besides the messages.

    ``truncated``: '' for a complete file, else where and how it ended. ``skipped``: one line per corrupt
    chunk skipped (time range, reason). ``counts``: messages per channel id. ``last_complete_ns``: the
    largest message log time read.
    """

    schemas: dict[int, SchemaRec] = field(default_factory=dict)
    channels: dict[int, ChannelRec] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    truncated: str = ""
    skipped: list[str] = field(default_factory=list)
    last_complete_ns: int = -1


def _string(buf: memoryview, off: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, off)
    end = off + 4 + n
    if end > len(buf):
        raise ValueError("string runs past the record")
    return bytes(buf[off + 4 : end]).decode("utf-8", "replace"), end


def _map(buf: memoryview, off: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, off)
    end = off + 4 + n
    pos = off + 4
    out: dict[str, str] = {}
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


def _decompress(compression: str, data: memoryview, size: int) -> bytes:
    """Decompress a chunk to at most ``size`` bytes (its declared size, already checked against the file's
    :class:`~imu.io._limits.Budget`): a frame that declares or yields more is a ValueError (a corrupt chunk),
    never a larger allocation."""
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        raw = bytes(data)
        declared = zstandard.frame_content_size(raw)
        if declared > size:  # (-1: not declared; max_output_size then bounds the allocation)
            raise ValueError(f"zstd frame declares {declared} bytes, the chunk header {size}")
        return zstandard.ZstdDecompressor().decompress(raw, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=size + 1)
        if len(out) > size:
            raise ValueError(f"lz4 frame decompresses to more than the chunk header's {size} bytes")
        return bytes(out)
    raise ValueError(f"unsupported chunk compression '{compression}'")


class _Scanner:
    def __init__(self, path: Path, sink: Sink, wants: Callable[[ChannelRec], bool]) -> None:
        self.path = path
        self.sink = sink
        self.wants = wants
        self.res = ScanResult()
        self.budget = Budget(str(path), 0, 0)  # set by run from the file size
        #: ``sink.on_records(channel, log_time, chunk_bytes, starts, size) -> bool`` (True: consumed), set by run
        self.in_place: Callable[[ChannelRec, np.ndarray, np.ndarray, np.ndarray, int], bool] | None = None

    # --- records --------------------------------------------------------------------------------------
    def _record(self, op: int, body: memoryview) -> None:
        res = self.res
        if op == OP_SCHEMA:
            (sid,) = _U16.unpack_from(body, 0)
            name, p = _string(body, 2)
            enc, p = _string(body, p)
            (n,) = _U32.unpack_from(body, p)
            res.schemas[sid] = SchemaRec(sid, name, enc, bytes(body[p + 4 : p + 4 + n]))
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, p = _string(body, 4)
            enc, p = _string(body, p)
            res.channels.setdefault(cid, ChannelRec(cid, sid, topic, enc))
            res.counts.setdefault(cid, 0)
        elif op == OP_MESSAGE:
            (cid,) = _U16.unpack_from(body, 0)
            (lt,) = _U64.unpack_from(body, 6)
            ch = res.channels.get(cid)
            if ch is None:
                raise ValueError(f"message on unknown channel id {cid}")
            res.counts[cid] = res.counts.get(cid, 0) + 1
            res.last_complete_ns = max(res.last_complete_ns, lt)
            if self.wants(ch):
                self.sink.on_blob(ch, lt, bytes(body[_MSG_HEAD:]))
        elif op == OP_METADATA:
            name, p = _string(body, 0)
            md, _ = _map(body, p)
            res.metadata[name] = md

    def _walk(self, buf: memoryview, start: int, end: int) -> None:
        """Python walk over records in ``buf[start:end]`` (inside a chunk)."""
        pos = start
        while pos < end:
            if pos + 9 > end:
                raise ValueError(f"record header cut at chunk byte {pos}")
            op = buf[pos]
            (n,) = _U64.unpack_from(buf, pos + 1)
            if pos + 9 + n > end:
                raise ValueError(f"record at chunk byte {pos} (opcode {op}, length {n}) runs past its region")
            self._record(op, buf[pos + 9 : pos + 9 + n])
            pos += 9 + n

    def _chunk(self, data: bytes, index: list[tuple[int, np.ndarray]]) -> None:
        arr = np.frombuffer(data, np.uint8)
        size = arr.shape[0]
        buf = memoryview(data)
        if not index:
            self._walk(buf, 0, size)
            return
        if self.in_place is not None and self._chunk_fast(arr, buf, index):
            return
        pieces = []
        for cid, ent in index:
            if ent.shape[0]:
                off = ent["o"].astype(np.int64)
                if off.max() + 9 > size:
                    raise ValueError("message index points past the chunk")
                pieces.append((cid, ent["t"].astype(np.int64), off))
        if not pieces:
            self._walk(buf, 0, size)
            return
        all_off = np.concatenate([p[2] for p in pieces])
        if all_off.max() + 9 > size:
            raise ValueError("message index points past the chunk")
        windows = np.lib.stride_tricks.sliding_window_view
        lens = windows(arr, 8)[all_off + 1].view("<u8")[:, 0].astype(np.int64)
        ends = all_off + 9 + lens
        if (arr[all_off] != OP_MESSAGE).any() or ends.max() > size:
            raise ValueError("message index does not match the chunk's records")
        order = np.argsort(all_off, kind="stable")
        so, se = all_off[order], ends[order]
        # walk the bytes no index covers first (Schema/Channel records, unindexed messages)
        starts = np.concatenate([[0], se])
        stops = np.concatenate([so, [size]])
        if (stops < starts).any():
            raise ValueError("indexed message records overlap")
        open_ = np.flatnonzero(stops > starts)
        for a, b in zip(starts[open_].tolist(), stops[open_].tolist()):
            self._walk(buf, a, b)
        self._deliver(arr, pieces, lens)

    def _chunk_fast(self, arr: np.ndarray, buf: memoryview, index: list[tuple[int, np.ndarray]]) -> bool:
        """Large files: :meth:`_chunk` with the index checks in one compiled pass (False: a check failed or
        nothing is indexed, and nothing was done — :meth:`_chunk`'s numpy path then names the fault)."""
        from imu.io._cdrkernel import chunk_layout

        live = [(cid, ent) for cid, ent in index if ent.shape[0]]
        if not live:
            return False
        off_u = np.concatenate([ent["o"] for _, ent in live])
        lens = np.empty(off_u.shape[0], np.int64)
        regions = np.empty(2 * (off_u.shape[0] + 1), np.int64)
        k = chunk_layout(arr, off_u, np.argsort(off_u, kind="stable"), lens, regions)
        if k < 0:
            return False
        all_off = off_u.astype(np.int64)
        for a, b in zip(regions[0 : 2 * k : 2].tolist(), regions[1 : 2 * k : 2].tolist()):
            self._walk(buf, a, b)
        pieces, i = [], 0
        for cid, ent in live:
            n = ent.shape[0]
            pieces.append((cid, ent["t"].astype(np.int64), all_off[i : i + n]))
            i += n
        self._deliver(arr, pieces, lens)
        return True

    def _deliver(self, arr: np.ndarray, pieces: list[tuple[int, np.ndarray, np.ndarray]], lens: np.ndarray) -> None:
        """Count the indexed messages per channel and hand the wanted ones to the sink (equal-size batches)."""
        windows = np.lib.stride_tricks.sliding_window_view
        k = 0
        for cid, lt, off in pieces:
            n = off.shape[0]
            ln = lens[k : k + n] - _MSG_HEAD
            k += n
            ch = self.res.channels.get(cid)
            if ch is None:
                raise ValueError(f"indexed messages on unknown channel id {cid}")
            self.res.counts[cid] = self.res.counts.get(cid, 0) + n
            self.res.last_complete_ns = max(self.res.last_complete_ns, int(lt.max()))
            if not self.wants(ch):
                continue
            ds = off + 9 + _MSG_HEAD
            first = int(ln[0])
            groups = [first] if (ln == first).all() else np.unique(ln).tolist()
            for L in groups:
                if len(groups) == 1:
                    lt_l, ds_l = lt, ds
                else:
                    sel = ln == L
                    lt_l, ds_l = lt[sel], ds[sel]
                if self.in_place is not None and L > 0 and self.in_place(ch, lt_l, arr, ds_l, L):
                    continue
                rows = np.zeros((ds_l.shape[0], 0), np.uint8) if L == 0 else windows(arr, L)[ds_l]
                self.sink.on_rows(ch, lt_l, rows)

    # --- top level ------------------------------------------------------------------------------------
    def run(self, repair: bool) -> ScanResult:
        res = self.res
        try:
            size = Path(self.path).stat().st_size
            fh = open(self.path, "rb")  # closed below, after the scan
        except OSError as err:
            raise ImuError(f"{self.path}: cannot read: {err}") from err
        self.budget = Budget.for_file(self.path)
        if size >= KERNEL_MIN_BYTES:
            self.in_place = getattr(self.sink, "on_records", None)
        try:
            if size < len(MAGIC):
                raise ImuError(f"{self.path}: not an MCAP file ({size} bytes, too short for the MCAP magic)")
            self._run(fh, size, repair)
        except OSError as err:
            raise ImuError(f"{self.path}: cannot read: {err}") from err
        finally:
            fh.close()
        return res

    def _run(self, fh: BinaryIO, size: int, repair: bool) -> None:
        """Walk the top-level records of the open file ``fh`` (``size`` bytes) from the start, one record in
        memory at a time (the whole file never is: an hour's MCAP is ~90 MB)."""
        res = self.res
        magic = fh.read(len(MAGIC))
        if magic != MAGIC:
            raise ImuError(f"{self.path}: not an MCAP file (first bytes {magic!r}, expected the MCAP "
                           "magic); see imu.io.read for the supported formats")
        pos = len(MAGIC)
        pending: tuple[int, int, int, bytes | None, str] | None = None  # (pos, start, end, data, error)
        index: list[tuple[int, np.ndarray]] = []
        ended = False
        try:
            while pos < size:
                if pos + 9 > size:
                    res.truncated = f"the file ends inside a record header at byte {pos} of {size}"
                    break
                head = fh.read(9)
                op = head[0]
                (n,) = _U64.unpack_from(head, 1)
                if pos + 9 + n > size:
                    res.truncated = (f"the record at byte {pos} (opcode 0x{op:02x}, declared length {n}) runs past "
                                     f"the end of the file ({size} bytes)")
                    break
                body = memoryview(fh.read(n))
                if len(body) != n:  # the file shrank while it was read
                    res.truncated = f"the file ends inside the record at byte {pos} (read {len(body)} of {n} bytes)"
                    break
                if op == OP_MESSAGE_INDEX and pending is not None:
                    (cid,) = _U16.unpack_from(body, 0)
                    (nb,) = _U32.unpack_from(body, 2)
                    ent = np.frombuffer(bytes(body[6 : 6 + nb]), dtype=[("t", "<u8"), ("o", "<u8")])
                    index.append((cid, ent))
                else:
                    if pending is not None:
                        self._finish_chunk(pending, index, repair)
                        pending, index = None, []
                    if op == OP_CHUNK:
                        pending = self._open_chunk(pos, body)
                    elif op in (OP_DATA_END, OP_FOOTER):
                        ended = True
                        break
                    else:
                        try:
                            self._record(op, body)
                        except (ValueError, struct.error, UnicodeDecodeError) as err:
                            raise ImuError(f"{self.path}: corrupt record at byte {pos} (opcode 0x{op:02x}): {err}"
                                           ) from err
                del body
                pos += 9 + n
            if pending is not None:
                self._finish_chunk(pending, index, repair)
        except struct.error as err:
            raise ImuError(f"{self.path}: corrupt MCAP near byte {pos}: {err}") from err
        if not ended and not res.truncated:
            res.truncated = f"the file ends at byte {size} without the MCAP data-end/footer records"

    def _open_chunk(self, pos: int, body: memoryview) -> tuple[int, int, int, bytes | None, str]:
        try:
            t0, t1, usize = struct.unpack_from("<QQQ", body, 0)
            (crc,) = _U32.unpack_from(body, 24)
            comp, p = _string(body, 28)
            (nrec,) = _U64.unpack_from(body, p)
            raw = body[p + 8 : p + 8 + nrec]
            if len(raw) != nrec:
                raise ValueError("chunk records run past the record")
            if comp:  # a declared size beyond the budget is refused before anything is allocated
                self.budget.take(usize, f"the {comp} chunk at byte {pos} declares")
            data = _decompress(comp, raw, usize)
            if len(data) != usize:
                raise ValueError(f"decompressed {len(data)} bytes, header says {usize}")
            if crc and _crc32(data) != crc:
                raise ValueError("CRC mismatch")
        except ImuError:
            raise
        except Exception as err:  # any decompression/parse failure = a corrupt chunk
            t0 = locals().get("t0", 0)
            t1 = locals().get("t1", 0)
            return pos, int(t0), int(t1), None, f"{type(err).__name__}: {err}"
        return pos, int(t0), int(t1), data, ""

    def _finish_chunk(self, pending: tuple[int, int, int, bytes | None, str],
                      index: list[tuple[int, np.ndarray]], repair: bool) -> None:
        pos, t0, t1, data, err = pending
        if data is not None:
            try:
                self._chunk(data, index)
                return
            except (ValueError, struct.error, IndexError) as e:
                err = f"{type(e).__name__}: {e}"
        where = (f"{self.path}: corrupt chunk at byte {pos} (messages {t0 * 1e-9:.3f}–{t1 * 1e-9:.3f} s log time): "
                 f"{err}")
        if not repair:
            raise ImuError(where + "; read with repair=True to skip it (with a warning)")
        self.res.skipped.append(where)


def scan(path: str | Path, sink: Sink, wants: Callable[[ChannelRec], bool], repair: bool = True) -> ScanResult:
    """Scan an MCAP file, feeding the messages of channels ``wants`` accepts to ``sink``.

    Raises :class:`ImuError` for a file that is not an MCAP, a corrupt top-level record, or (with
    ``repair=False``) a corrupt chunk. Truncation is reported in the result, not raised.
    """
    return _Scanner(Path(path), sink, wants).run(repair)
