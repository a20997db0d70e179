"""The compiled reading path of large MCAPs (imu.io._cdrkernel) gives exactly what the numpy path gives.

Files of at least ``imu.io._mcapscan.KERNEL_MIN_BYTES`` are read with the compiled chunk-index check and the
in-place CDR decoder; the tests lower the threshold to 0 and compare with the numpy path (threshold above the
file size): the same Recording bit for bit, the same repairs and warnings, the same errors — on clean files,
foreign layouts and corrupt indexes (where the kernel declines and the numpy path names the fault).
"""

from __future__ import annotations

import struct
import warnings
import zlib

import numpy as np
import pytest
from io_helpers import assert_recordings_identical, synthetic_recording

import imu
import imu.io._cdrkernel as ck
import imu.io._mcapscan as ms
from imu.io import _ros2 as r2
from imu.io import read_mcap, write_mcap
from imu.io._clean import _sum_sq


def _read(path, threshold: int, **kw):
    """(Recording or None, error text or None, warning texts) with the kernel threshold set to ``threshold``."""
    old = ms.KERNEL_MIN_BYTES
    ms.KERNEL_MIN_BYTES = threshold
    try:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            try:
                rec, err = read_mcap(path, **kw), None
            except imu.ImuError as e:
                rec, err = None, str(e)
    finally:
        ms.KERNEL_MIN_BYTES = old
    return rec, err, [str(x.message) for x in w]


def _foreign(path, n: int = 1200) -> None:
    """An uncompressed mcap_ros2 file whose frame id changes (messages of two sizes in one chunk)."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    rng = np.random.default_rng(21)
    g_vec = np.array([0.0, 0.0, 9.8])
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 14, compression=CompressionType.NONE)
        s_imu = w.register_msgdef(r2.IMU.name, r2.IMU.definition)
        for i in range(n):
            t = 10_000_000_000 + i * 5_000_000
            msg = {"header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9},
                              "frame_id": "imu" if i % 300 else "imu_other_frame"},
                   "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                   "orientation_covariance": [-1.0] + [0.0] * 8,
                   "angular_velocity": dict(zip("xyz", rng.normal(0, 0.3, 3).tolist())),
                   "angular_velocity_covariance": [0.0] * 9,
                   "linear_acceleration": dict(zip("xyz", (rng.normal(0, 0.2, 3) + g_vec).tolist())),
                   "linear_acceleration_covariance": [0.0] * 9}
            w.write_message("/imu", s_imu, msg, log_time=t + 123, publish_time=t)
        w.finish()


def _message_index(data: bytes) -> int:
    """Byte position of the body of the first MessageIndex record with at least two entries."""
    pos = 8
    while pos + 9 <= len(data):
        op = data[pos]
        (n,) = struct.unpack_from("<Q", data, pos + 1)
        if op == 0x07 and struct.unpack_from("<I", data, pos + 9 + 2)[0] >= 32:
            return pos + 9
        pos += 9 + n
    raise AssertionError("no message index")


def _corrupt_index(src, dst, how: str) -> None:
    data = bytearray(src.read_bytes())
    body = _message_index(bytes(data))
    e0 = body + 2 + 4  # first entry: log_time u64, offset u64
    (o0,) = struct.unpack_from("<Q", data, e0 + 8)
    if how == "past-the-chunk":
        struct.pack_into("<Q", data, e0 + 8, 1 << 40)
    elif how == "not-a-message":
        struct.pack_into("<Q", data, e0 + 8, o0 + 3)
    elif how == "overlap":
        struct.pack_into("<Q", data, e0 + 16 + 8, o0)
    elif how == "huge-offset":
        struct.pack_into("<Q", data, e0 + 8, (1 << 64) - 5)
    dst.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("kernels")
    out = {
        "split": write_mcap(synthetic_recording(seed=31, duration_s=6.0), d / "split.mcap", chunk_size=1 << 15),
        "combined": write_mcap(synthetic_recording(seed=32, duration_s=4.0, split=False), d / "comb.mcap",
                               chunk_size=1 << 15),
    }
    _foreign(d / "foreign.mcap")
    out["foreign"] = d / "foreign.mcap"
    for how in ("past-the-chunk", "not-a-message", "overlap", "huge-offset"):
        _corrupt_index(out["split"], d / f"{how}.mcap", how)
        out[how] = d / f"{how}.mcap"
    cut = d / "cut.mcap"
    cut.write_bytes(out["split"].read_bytes()[: int(out["split"].stat().st_size * 0.55)])
    out["truncated"] = cut
    return out


@pytest.mark.parametrize("name, repair", [(n, True) for n in ("split", "combined", "foreign", "past-the-chunk",
                                                               "not-a-message", "overlap", "huge-offset", "truncated")]
                         + [(n, False) for n in ("split", "not-a-message", "truncated")])
def test_compiled_path_matches_numpy_path(files, name, repair, monkeypatch):
    calls = {"layout": 0, "declined": 0, "decoded": 0}
    layout, decode = ck.chunk_layout, r2.decode_at

    def count_layout(*a):
        k = layout(*a)
        calls["layout" if k >= 0 else "declined"] += 1
        return k

    def count_decode(*a):
        out = decode(*a)
        calls["decoded"] += out is not None
        return out

    monkeypatch.setattr(ck, "chunk_layout", count_layout)
    monkeypatch.setattr(r2, "decode_at", count_decode)
    slow, slow_err, slow_w = _read(files[name], 1 << 62, repair=repair)
    assert calls == {"layout": 0, "declined": 0, "decoded": 0}  # the numpy path alone
    fast, fast_err, fast_w = _read(files[name], 0, repair=repair)
    assert calls["layout"] + calls["declined"] > 0  # the compiled path was taken
    if fast is not None:
        assert calls["decoded"] > 0
    assert fast_err == slow_err
    assert fast_w == slow_w
    if slow is None:
        assert fast is None
    else:
        assert fast is not None
        assert_recordings_identical(slow, fast)
    if name in ("past-the-chunk", "not-a-message", "overlap", "huge-offset"):
        assert calls["declined"] == 1  # the kernel declined the bad chunk; the numpy path named the fault
        text = slow_err if slow_err is not None else " ".join(slow_w)
        assert "corrupt chunk" in text
    else:
        assert calls["declined"] == 0


def test_decode_at_matches_decode_rows():
    rng = np.random.default_rng(22)
    for mt, frame in ((r2.IMU, "imu"), (r2.MAG, "a_longer_frame_id"), (r2.VECTOR3, ""), (r2.TEMPERATURE, "t")):
        n = 257
        t = rng.integers(-(2**31) * 10**9, (2**31 - 1) * 10**9, n)  # any int32-seconds stamp
        vals = rng.normal(0, 1, (n, mt.n_floats)) * rng.lognormal(0, 20, (n, mt.n_floats))
        blob, size = r2.encode(t, vals, frame)
        rows = np.frombuffer(blob, np.uint8).reshape(n, size)
        # the messages scattered in a larger buffer, in a shuffled order
        gap = rng.integers(0, 40, n)
        starts = np.cumsum(gap + size) - size
        buf = np.zeros(int(starts[-1]) + size + 17, np.uint8)
        order = rng.permutation(n)
        for i, j in enumerate(order):
            buf[starts[i] : starts[i] + size] = rows[j]
        want_t, want_f = r2.decode_rows(rows[order], mt.n_floats)
        got = r2.decode_at(buf, starts, size, mt.name)
        assert got is not None
        np.testing.assert_array_equal(got[0], want_t)
        assert got[1].tobytes() == r2.compact(mt.name, want_f).tobytes()
        assert got[1].flags["C_CONTIGUOUS"]
        # what decode_rows rejects, decode_at rejects too
        for bad in ("encapsulation", "frame", "size"):
            b2, s2 = buf.copy(), size
            if bad == "encapsulation":
                b2[starts[5] + 1] = 0  # big-endian CDR
            elif bad == "frame":
                b2[starts[7] + 12] += 1  # another frame-id length
            else:
                s2 = size - 8
            assert r2.decode_at(b2, starts, s2, mt.name) is None
            rows2 = np.stack([b2[s : s + s2] for s in starts])
            assert r2.decode_rows(rows2, mt.n_floats) is None


def test_chunk_crc_matches_zlib():
    rng = np.random.default_rng(23)
    for n in (0, 1, 63, 4096, (1 << 20) + 5):
        d = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert ms._crc32(d) == zlib.crc32(d)


def test_sum_of_squares_is_numpys():
    rng = np.random.default_rng(24)
    for k in (1, 3, 4):
        v = rng.normal(0, 1, (20_000, k)) * rng.lognormal(0, 30, (20_000, k))
        # relative 1e-15 (a few ulps: the summation order is the compiler's)
        np.testing.assert_allclose(np.sqrt(_sum_sq(v)), np.linalg.norm(v, axis=1), rtol=1e-15, atol=0)
        np.testing.assert_allclose(np.sqrt(_sum_sq(v[::3])), np.linalg.norm(v[::3], axis=1), rtol=1e-15,
                                   atol=0)  # strided
