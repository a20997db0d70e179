"""A bulk MCAP writer for fixed-size messages: chunks are assembled with numpy (no per-message Python call).

The ``mcap`` library's Writer costs ~30 µs per message (an hour of 200 Hz IMU + 50 Hz mag would take a
minute); this writer lays out each chunk's Message records with one scatter per channel. It writes a
standard file: magic, Header, Schema/Channel records, zstd Chunks each followed by its MessageIndex
records, Metadata, DataEnd, a summary section (Schemas, Channels, Statistics, ChunkIndexes,
MetadataIndexes), Footer, magic — readable by every MCAP reader (tests read it back with ``mcap.reader``).
"""

from __future__ import annotations

import itertools
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

MAGIC = b"\x89MCAP0\r\n"
CHUNK_BYTES = 1 << 20


def _s(x: str) -> bytes:
    b = x.encode()
    return struct.pack("<I", len(b)) + b


def _map(d: Mapping[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def _rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


@dataclass(frozen=True)
class ChannelData:
    """One channel's messages: ``log_ns`` (N,) uint64-able int64, ``rows`` (N, L) uint8 serialised payloads."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    log_ns: np.ndarray
    rows: np.ndarray


def write(fh: BinaryIO, channels: Sequence[ChannelData], metadata: Mapping[str, Mapping[str, str]],
          profile: str = "ros2", library: str = "gyroref", chunk_bytes: int = CHUNK_BYTES) -> None:
    """Write a complete MCAP to ``fh``; messages ordered by log time (stable across channels in given order)."""
    import zstandard

    comp = zstandard.ZstdCompressor(level=3)
    out = bytearray()
    out += MAGIC
    out += _rec(0x01, _s(profile) + _s(library))
    schema_ids: dict[tuple[str, str, bytes], int] = {}
    schema_recs: list[bytes] = []
    chan_recs: list[bytes] = []
    for ch in channels:
        key = (ch.schema_name, ch.schema_encoding, ch.schema_data)
        if key not in schema_ids:
            schema_ids[key] = len(schema_ids) + 1
            schema_recs.append(_rec(0x03, struct.pack("<H", schema_ids[key]) + _s(ch.schema_name)
                                    + _s(ch.schema_encoding) + struct.pack("<I", len(ch.schema_data))
                                    + ch.schema_data))
    for cid, ch in enumerate(channels, start=1):
        sid = schema_ids[(ch.schema_name, ch.schema_encoding, ch.schema_data)]
        chan_recs.append(_rec(0x04, struct.pack("<HH", cid, sid) + _s(ch.topic) + _s(ch.message_encoding)
                              + _map({})))
    for r in schema_recs + chan_recs:
        out += r
    fh.write(out)
    pos = len(out)
    out = bytearray()

    # global order of all messages
    lt = np.concatenate([np.asarray(c.log_ns, np.int64) for c in channels]) if channels else np.zeros(0, np.int64)
    cidx = np.concatenate([np.full(len(c.log_ns), i, np.int64) for i, c in enumerate(channels)]) if channels else lt
    midx = np.concatenate([np.arange(len(c.log_ns), dtype=np.int64) for c in channels]) if channels else lt
    order = np.lexsort((cidx, lt))
    lt, cidx, midx = lt[order], cidx[order], midx[order]
    rec_size = np.array([31 + c.rows.shape[1] for c in channels], np.int64)[cidx] if channels else lt
    csum = np.cumsum(rec_size)
    bounds = [0]
    while bounds[-1] < len(lt):
        start_bytes = csum[bounds[-1] - 1] if bounds[-1] else 0
        nxt = int(np.searchsorted(csum, start_bytes + chunk_bytes, side="left")) + 1
        bounds.append(min(max(nxt, bounds[-1] + 1), len(lt)))
    chunk_index: list[bytes] = []
    counts = np.zeros(len(channels), np.int64)
    for a, b in itertools.pairwise(bounds):
        sizes = rec_size[a:b]
        offs = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        buf = np.zeros(int(sizes.sum()), np.uint8)
        present = np.unique(cidx[a:b])
        idx_recs: list[tuple[int, bytes]] = []
        for c in present.tolist():
            sel = np.flatnonzero(cidx[a:b] == c)
            ch = channels[c]
            L = ch.rows.shape[1]
            dt = np.dtype([("op", "u1"), ("len", "<u8"), ("cid", "<u2"), ("seq", "<u4"), ("lt", "<u8"),
                           ("pt", "<u8"), ("data", "u1", (L,))])
            recs = np.zeros(sel.size, dt)
            recs["op"] = 0x05
            recs["len"] = 22 + L
            recs["cid"] = c + 1
            recs["seq"] = (midx[a:b][sel] & 0xFFFFFFFF).astype(np.uint32)
            t = np.maximum(lt[a:b][sel], 0).astype(np.uint64)
            recs["lt"] = t
            recs["pt"] = t
            recs["data"] = ch.rows[midx[a:b][sel]]
            rows = recs.view(np.uint8).reshape(sel.size, 31 + L)
            buf[offs[sel][:, None] + np.arange(31 + L)] = rows
            ent = np.zeros(sel.size, [("t", "<u8"), ("o", "<u8")])
            ent["t"] = t
            ent["o"] = offs[sel]
            idx_recs.append((c + 1, _rec(0x07, struct.pack("<HI", c + 1, ent.nbytes) + ent.tobytes())))
            counts[c] += sel.size
        raw = buf.tobytes()
        data = comp.compress(raw)
        t0, t1 = int(max(lt[a], 0)), int(max(lt[b - 1], 0))
        chunk = _rec(0x06, struct.pack("<QQQI", t0, t1, len(raw), zlib.crc32(raw)) + _s("zstd")
                     + struct.pack("<Q", len(data)) + data)
        chunk_start = pos
        fh.write(chunk)
        pos += len(chunk)
        mi_offsets: dict[int, int] = {}
        mi_len = 0
        for cid, r in idx_recs:
            mi_offsets[cid] = pos + mi_len
            mi_len += len(r)
        fh.write(b"".join(r for _, r in idx_recs))
        pos += mi_len
        mi_map = b"".join(struct.pack("<HQ", k, v) for k, v in mi_offsets.items())
        chunk_index.append(_rec(0x08, struct.pack("<QQQQ", t0, t1, chunk_start, len(chunk))
                                + struct.pack("<I", len(mi_map)) + mi_map + struct.pack("<Q", mi_len) + _s("zstd")
                                + struct.pack("<QQ", len(data), len(raw))))
    md_index: list[bytes] = []
    for name, md in metadata.items():
        r = _rec(0x0C, _s(name) + _map(md))
        md_index.append(_rec(0x0D, struct.pack("<QQ", pos, len(r)) + _s(name)))
        fh.write(r)
        pos += len(r)
    de = _rec(0x0F, struct.pack("<I", 0))
    fh.write(de)
    pos += len(de)
    summary_start = pos
    cmc = b"".join(struct.pack("<HQ", i + 1, int(n)) for i, n in enumerate(counts))
    t_start = int(max(lt[0], 0)) if len(lt) else 0
    t_end = int(max(lt[-1], 0)) if len(lt) else 0
    stats = _rec(0x0B, struct.pack("<QHIIIIQQ", len(lt), len(schema_recs), len(chan_recs), 0, len(metadata),
                                   len(chunk_index), t_start, t_end) + struct.pack("<I", len(cmc)) + cmc)
    summary = b"".join(schema_recs + chan_recs + [stats] + chunk_index + md_index)
    fh.write(summary)
    fh.write(_rec(0x02, struct.pack("<QQI", summary_start, 0, 0)))
    fh.write(MAGIC)
