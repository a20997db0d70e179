"""Hostile files (issue 18 item 4): bounded decompression, broken clocks, text in number cells — each one line
naming the file, exit 1, through the CLI. The bad files are built here from simulated or synthetic data."""

from __future__ import annotations

import gzip
import io
import struct
import zipfile

import numpy as np
import pandas as pd
import pytest
from io_helpers import imu_floats, raw_mcap, simulated_walk, walk_arrays, write_ros1_bag

import imu
from compare.cli import main
from imu.io import RepairWarning, read_mcap
from imu.io import _ros2 as r2
from imu.io._limits import MAX_MB_ENV, RATIO_ENV
from imu.io._mcapwrite import MAGIC, _rec, _s

LIMIT_HINT = f"raise {RATIO_ENV} (default 64) or {MAX_MB_ENV} (default 4096 MiB)"


def _info(capsys, path, *opts):
    rc = main(["info", str(path), *opts])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _one_line_error(rc, out, err, start):
    assert rc == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"gyroref: error: {start}"), err
    assert "Traceback" not in err


def _chunk_mcap(path, compression: str, payload: bytes, declared: int):
    """An MCAP holding one chunk whose header declares ``declared`` uncompressed bytes."""
    chunk = (struct.pack("<QQQI", 1_000_000_000, 2_000_000_000, declared, 0) + _s(compression)
             + struct.pack("<Q", len(payload)) + payload)
    path.write_bytes(MAGIC + _rec(0x01, _s("ros2") + _s("test")) + _rec(0x06, chunk) + _rec(0x0F, struct.pack("<I", 0))
                     + _rec(0x02, struct.pack("<QQI", 0, 0, 0)) + MAGIC)
    return path


# --- decompression bombs -----------------------------------------------------------------------------------
@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_chunk_declaring_a_huge_size_is_refused_before_allocating(tmp_path, capsys, compression):
    """The issue's case: a small MCAP whose chunk declares 2.2 GB; nothing is allocated, one line."""
    import lz4.frame
    import zstandard

    raw = np.random.default_rng(1).bytes(60_000)
    payload = zstandard.compress(raw) if compression == "zstd" else lz4.frame.compress(raw)
    p = _chunk_mcap(tmp_path / "bomb.mcap", compression, payload, 2_200_000_000)
    size = p.stat().st_size
    assert 60_000 < size < 70_000
    rc, out, err = _info(capsys, p)
    _one_line_error(rc, out, err, f"{p}: the {compression} chunk at byte 33 declares 2200000000 bytes, beyond the "
                                  f"decompression limit of {64 * size + (64 << 20)} bytes for this {size}-byte file")
    assert LIMIT_HINT in err


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_chunk_expanding_beyond_its_declared_size_is_corrupt(tmp_path, compression):
    import lz4.frame
    import zstandard

    zeros = bytes(1 << 20)
    payload = zstandard.compress(zeros) if compression == "zstd" else lz4.frame.compress(zeros)
    p = _chunk_mcap(tmp_path / "liar.mcap", compression, payload, 1000)
    why = ("zstd frame declares 1048576 bytes, the chunk header 1000" if compression == "zstd"
           else "lz4 frame decompresses to more than the chunk header's 1000 bytes")
    with pytest.raises(imu.ImuError, match=rf"liar.mcap: corrupt chunk at byte 33 .*{why}; read with repair=True"):
        read_mcap(p, repair=False)
    with pytest.warns(RepairWarning, match="corrupt chunk"), pytest.raises(imu.ImuError, match="no gyro topic"):
        read_mcap(p)


def test_decompressed_total_over_the_file_is_bounded_and_the_limit_can_be_raised(tmp_path, capsys, monkeypatch):
    """Many honest chunks add up: with a 1 MiB maximum the 3rd chunk of a real log is refused; raising the
    documented setting reads it."""
    from imu.io import write_mcap
    from imu.sim import simulate_scenario

    p = write_mcap(simulate_scenario("handheld-indoor", seed=3, duration_s=60.0), tmp_path / "walk.mcap",
                   chunk_size=1 << 19)
    monkeypatch.setenv(MAX_MB_ENV, "1")
    rc, out, err = _info(capsys, p)
    _one_line_error(rc, out, err, f"{p}: the zstd chunk at byte")
    assert f"beyond the decompression limit of {1 << 20} bytes" in err and "already used" in err
    monkeypatch.setenv(MAX_MB_ENV, "64")
    rc, out, err = _info(capsys, p)
    assert rc == 0 and "11999 samples" in out
    monkeypatch.setenv(RATIO_ENV, "lots")
    rc, out, err = _info(capsys, p)
    _one_line_error(rc, out, err, f"environment variable {RATIO_ENV}='lots' is not a number")


def _text_bomb(n_bytes: int) -> bytes:
    line = b"0.005 0.01 0.02 0.03\n"
    return line * (n_bytes // len(line))


def test_gzipped_tyrex_stream_is_bounded(tmp_path, capsys, monkeypatch):
    seq = tmp_path / "android" / "Thibaud_Nexus5_NoDist_Texting"
    seq.mkdir(parents=True)
    for name in ("gyroscope", "accelerometer"):
        with gzip.open(seq / f"{name}.txt.gz", "wb") as fh:
            fh.write(_text_bomb(3 << 20))
    monkeypatch.setenv(MAX_MB_ENV, "1")
    rc, out, err = _info(capsys, seq)
    _one_line_error(rc, out, err, f"{seq / 'gyroscope.txt.gz'}: decompresses to more than {1 << 20} bytes, beyond "
                                  f"the decompression limit of {1 << 20} bytes")


def test_sensor_logger_zip_is_bounded(tmp_path, capsys, monkeypatch):
    p = tmp_path / "export.zip"
    rows = b"time,seconds_elapsed,z,y,x\n" + b"1000000000,0.0,0.01,0.02,0.03\n" * 120_000
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("Gyroscope.csv", rows)
        z.writestr("TotalAcceleration.csv", rows)
    monkeypatch.setenv(MAX_MB_ENV, "1")
    rc, out, err = _info(capsys, p)
    _one_line_error(rc, out, err, f"{p}: Gyroscope.csv declares {len(rows)} bytes, beyond the decompression limit")


def test_gzipped_csv_is_bounded(tmp_path, monkeypatch):
    p = tmp_path / "walk.csv"
    p.write_bytes(gzip.compress(b"t,gx,gy,gz,ax,ay,az\n" + b"0.0,0,0,0,0,0,9.8\n" * 200_000))
    monkeypatch.setenv(MAX_MB_ENV, "1")
    with pytest.raises(imu.ImuError, match=r"walk.csv: decompresses to more than 1048576 bytes"):
        imu.read(p, layout="generic", time_column="t", gyro_columns=["gx", "gy", "gz"],
                 accel_columns=["ax", "ay", "az"])


# --- clocks ------------------------------------------------------------------------------------------------
def test_reversed_time_column_is_an_error_not_a_repair(tmp_path, capsys):
    t, g, a, _, _ = walk_arrays()
    p = raw_mcap(tmp_path / "reversed.mcap", {"/imu": (r2.IMU, t[::-1].copy(), imu_floats(g, a))})
    rc, out, err = _info(capsys, p)
    _one_line_error(rc, out, err, f"{p}:/imu: stream 'gyro': time column is not a clock: 1999 of 1999 steps go back "
                                  f"(first at sample 1, t={t[-2]} ns after {t[-1]} ns), beyond the 1% a sorting "
                                  "repair accepts; fix the file's timestamps")


def test_mostly_non_monotonic_is_an_error_a_few_swaps_a_repair(tmp_path):
    t, g, a, _, _ = walk_arrays()
    rng = np.random.default_rng(4)

    def swapped(n_swaps):
        tt = t.copy()
        idx = rng.choice(np.arange(0, len(t) - 1, 3), n_swaps, replace=False)  # disjoint neighbour swaps
        tt[idx], tt[idx + 1] = t[idx + 1], t[idx]
        return raw_mcap(tmp_path / f"swap{n_swaps}.mcap", {"/imu": (r2.IMU, tt, imu_floats(g, a))})

    with pytest.raises(imu.ImuError, match=r"stream 'gyro': time column is not a clock: 100 of 1999 steps go back"):
        read_mcap(swapped(100))  # 5 % of the steps
    with pytest.warns(RepairWarning, match=r"19 steps back, 0 repeats"):
        rec = read_mcap(swapped(19))  # just under 1 %: the documented repair
    assert len(rec.gyro) == 2000 and (np.diff(rec.gyro.t_ns) > 0).all()
    np.testing.assert_array_equal(rec.gyro.t_ns, t)


# --- CSV cells ---------------------------------------------------------------------------------------------
def test_text_in_a_csv_number_cell_names_file_line_and_column(tmp_path, capsys):
    t, g, a, _, _ = walk_arrays(n=50)
    df = pd.DataFrame({"t": t / 1e9, "gx": g[:, 0], "gy": g[:, 1], "gz": g[:, 2],
                       "ax": a[:, 0], "ay": a[:, 1], "az": a[:, 2]}).astype(object)
    df.loc[5, "gy"] = "abc"
    p = tmp_path / "walk.csv"
    df.to_csv(p, index=False)
    opts = ["--layout", "generic", "--time-column", "t", "--gyro-columns", "gx,gy,gz", "--accel-columns", "ax,ay,az"]
    rc, out, err = _info(capsys, p, *opts)
    _one_line_error(rc, out, err, f"{p}: line 7, column 3 ('gy'): 'abc' is not a number; fix the cell")
    df.loc[5, "gy"] = 0.0
    df.loc[9, "t"] = "12:00:01"
    df.to_csv(p, index=False)
    rc, out, err = _info(capsys, p, *opts)
    _one_line_error(rc, out, err, f"{p}: line 11, column 't': '12:00:01' is not a number")


def test_text_in_an_xio_csv_cell(tmp_path):
    buf = io.StringIO()
    buf.write("Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),"
              "Accelerometer Y (g),Accelerometer Z (g)\n")
    for i in range(20):
        buf.write(f"{i * 0.01},0.1,{'oops' if i == 12 else 0.2},0.3,0,0,1\n")
    p = tmp_path / "xio.csv"
    p.write_text(buf.getvalue())
    with pytest.raises(imu.ImuError, match=r"xio.csv: line 14, column 3 \('Gyroscope Y \(deg/s\)'\): 'oops' is not"):
        imu.read(p)


# --- ROS 1 bag chunks, BROAD HDF5 datasets -------------------------------------------------------------------
def _first_chunk_size_field(bag) -> tuple[int, int]:
    """(byte of the first chunk record, byte of its header's declared uncompressed size)."""
    from rosbags.rosbag1 import Reader

    with Reader(bag) as r:
        pos = r.chunk_infos[0].pos
    data = bag.read_bytes()
    (header_len,) = struct.unpack_from("<I", data, pos)
    return pos, data.index(b"size=", pos, pos + 4 + header_len) + 5


@pytest.mark.parametrize("compression", ["bz2", "lz4"])
def test_ros1_bag_chunks_are_bounded_by_their_declared_size(tmp_path, capsys, monkeypatch, compression):
    good = write_ros1_bag(simulated_walk(duration_s=12.0), tmp_path / "walk.bag", 2000, compression)
    rc, out, err = _info(capsys, good)
    assert rc == 0 and "[rosbag]" in out and err == ""
    pos, at = _first_chunk_size_field(good)
    data = good.read_bytes()
    size = len(data)
    declared = struct.unpack_from("<I", data, at)[0]
    assert 400_000 < declared < 2_000_000  # 2000 Imu + 500 MagneticField messages
    bomb, liar = tmp_path / "bomb.bag", tmp_path / "liar.bag"
    bomb.write_bytes(data[:at] + struct.pack("<I", 4_000_000_000) + data[at + 4:])
    liar.write_bytes(data[:at] + struct.pack("<I", 1000) + data[at + 4:])
    rc, out, err = _info(capsys, bomb)  # refused before any chunk is decompressed
    _one_line_error(rc, out, err, f"{bomb}: the {compression} chunk at byte {pos} declares 4000000000 bytes, beyond "
                                  f"the decompression limit of {64 * size + (64 << 20)} bytes for this {size}-byte "
                                  "file (0 already used)")
    assert LIMIT_HINT in err
    rc, out, err = _info(capsys, liar)  # the data expands beyond what the header declared
    _one_line_error(rc, out, err, f"{liar}: corrupt chunk at byte {pos}: {compression} data decompresses to more "
                                  "than the chunk header's 1000 bytes")
    monkeypatch.setenv(MAX_MB_ENV, "0.25")  # the absolute maximum binds a genuine file too
    rc, out, err = _info(capsys, good)
    _one_line_error(rc, out, err, f"{good}: the {compression} chunk at byte {pos} declares {declared} bytes, beyond "
                                  f"the decompression limit of {1 << 18} bytes")


def test_hdf5_dataset_declaring_more_than_the_limit_is_refused_before_reading(tmp_path, capsys):
    import h5py

    p = tmp_path / "bomb.hdf5"
    with h5py.File(p, "w") as h:  # a chunked gzip dataset never written: a few KB declaring 9.6 GB
        h.attrs["sampling_rate"] = 100.0
        h.create_dataset("imu_gyr", shape=(400_000_000, 3), dtype="f8", chunks=(100_000, 3), compression="gzip")
        h.create_dataset("imu_acc", data=np.zeros((10, 3)))
    size = p.stat().st_size
    assert size < 10_000
    rc, out, err = _info(capsys, p)
    _one_line_error(rc, out, err, f"{p}: HDF5 dataset 'imu_gyr' (shape (400000000, 3) float64, gzip) declares "
                                  f"9600000000 bytes, beyond the decompression limit of {64 * size + (64 << 20)} "
                                  f"bytes for this {size}-byte file")
    assert LIMIT_HINT in err
