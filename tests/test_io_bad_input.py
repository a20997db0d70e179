"""Bad input: each case raises ImuError naming what is wrong, or repairs with a warning listed in repairs."""

from __future__ import annotations

import numpy as np
import pytest
from io_helpers import imu_floats, raw_mcap, synthetic_recording, walk_arrays

import imu
from imu.io import RepairWarning, read_mcap, write_mcap
from imu.io import _ros2 as r2
from imu.io._clean import saturation_flags
from imu.io.sidecar import write_bias_mcap


def _basic(tmp_path, name="x.mcap", gyro_mod=None, accel_mod=None, mag_mod=None, t_mod=None):
    t, g, a, tm, m = walk_arrays()
    if gyro_mod:
        g = gyro_mod(g)
    if accel_mod:
        a = accel_mod(a)
    if mag_mod:
        m = mag_mod(m)
    if t_mod:
        t = t_mod(t)
    return raw_mcap(tmp_path / name, {"/imu": (r2.IMU, t, imu_floats(g, a)), "/mag": (r2.MAG, tm, np.hstack(
        [m * 1e-6, np.zeros((len(tm), 9))]))})


# --- file level --------------------------------------------------------------------------------------------
def test_truncated_mcap_reads_complete_part_with_warning(tmp_path):
    rec = synthetic_recording(seed=11, duration_s=60.0)
    full = write_mcap(rec, tmp_path / "full.mcap", chunk_size=1 << 16)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.warns(RepairWarning, match="truncated"):
        part = read_mcap(cut)
    assert any("truncated" in r and "runs past the end" in r for r in part.repairs)
    assert 0.3 * len(rec.gyro) < len(part.gyro) < 0.7 * len(rec.gyro)
    n = len(part.gyro)
    np.testing.assert_array_equal(part.gyro.t_ns, rec.gyro.t_ns[:n])  # what is read is exact
    np.testing.assert_array_equal(part.gyro.values, rec.gyro.values[:n])
    with pytest.raises(imu.ImuError, match=r"truncated MCAP .*repair=True"):
        read_mcap(cut, repair=False)
    # cut before the first chunk completes: nothing to read, the error says the file is truncated
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(data[:2000])
    with pytest.raises(imu.ImuError, match=r"no gyro topic .*truncated"):
        read_mcap(tiny)


def test_corrupt_chunk_is_skipped_with_warning(tmp_path):
    rec = synthetic_recording(seed=12, duration_s=30.0)
    p = write_mcap(rec, tmp_path / "c.mcap", chunk_size=1 << 16)
    data = bytearray(p.read_bytes())
    i = data.index(b"zstd", len(data) // 3)  # the compression field of a chunk in the middle
    data[i + 40 : i + 60] = b"\xff" * 20
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.warns(RepairWarning, match="corrupt chunk"):
        r = read_mcap(bad)
    assert any("corrupt chunk at byte" in x and "skipped" in x for x in r.repairs)
    assert len(r.gyro) < len(rec.gyro)
    assert len(r.gaps()) >= 1  # the lost chunk is a gap, kept in the Recording
    with pytest.raises(imu.ImuError, match="corrupt chunk at byte"):
        read_mcap(bad, repair=False)


def test_not_an_mcap(tmp_path):
    p = tmp_path / "fake.mcap"
    p.write_bytes(b"hello, this is not a log at all\n" * 10)
    with pytest.raises(imu.ImuError, match="not an MCAP"):
        imu.read(str(p))
    with pytest.raises(imu.ImuError, match="not an MCAP"):
        read_mcap(p)
    q = tmp_path / "notes.txt"
    q.write_text("nothing")
    with pytest.raises(imu.ImuError, match="unknown format"):
        imu.read(str(q))
    with pytest.raises(imu.ImuError, match="no such file"):
        imu.read(str(tmp_path / "missing.mcap"))


# --- topics ------------------------------------------------------------------------------------------------
def test_no_imu_topic_lists_topics(tmp_path):
    import pandas as pd

    df = pd.DataFrame({"t_ns": np.arange(5, dtype=np.int64), "bias_x": 0.0, "bias_y": 0.0, "bias_z": 0.0})
    p = write_bias_mcap(df, tmp_path / "sidecar.mcap")
    with pytest.raises(imu.ImuError, match=r"no gyro topic .*/gyroref/bias \(geometry_msgs/msg/Vector3Stamped"):
        read_mcap(p)


def test_several_imu_topics_need_a_choice(tmp_path):
    t, g, a, _, _ = walk_arrays()
    p = raw_mcap(tmp_path / "two.mcap", {"/imu/data": (r2.IMU, t, imu_floats(g, a)),
                                         "/imu/data_raw": (r2.IMU, t, imu_floats(g + 0.1, a))})
    with pytest.raises(imu.ImuError, match=r"several gyro topics: /imu/data, /imu/data_raw; pass gyro_topic="):
        read_mcap(p)
    rec = read_mcap(p, gyro_topic="/imu/data_raw", accel_topic="/imu/data")
    np.testing.assert_array_equal(rec.gyro.values, g + 0.1)
    with pytest.raises(imu.ImuError, match=r"gyro_topic='/nope' has no gyro data; topics: /imu/data "):
        read_mcap(p, gyro_topic="/nope", accel_topic="/imu/data")


def test_separate_gyro_and_accel_topics(tmp_path):
    t, g, a, _, _ = walk_arrays()
    p = raw_mcap(tmp_path / "sep.mcap", {"/gyro": (r2.IMU, t, imu_floats(gyro=g)),
                                         "/accel": (r2.IMU, t + 1000, imu_floats(accel=a))})
    rec = read_mcap(p)
    np.testing.assert_array_equal(rec.gyro.values, g)
    np.testing.assert_array_equal(rec.accel.t_ns, t + 1000)


def test_empty_stream(tmp_path):
    z = np.zeros(0, np.int64)
    p = raw_mcap(tmp_path / "empty.mcap", {"/imu": (r2.IMU, z, np.zeros((0, 37)))})
    with pytest.raises(imu.ImuError, match=r"/imu: stream 'gyro' is empty"):
        read_mcap(p)


# --- samples -----------------------------------------------------------------------------------------------
def test_non_monotonic_and_duplicate_timestamps(tmp_path):
    def shuffle(t):
        t = t.copy()
        t[[100, 101]] = t[[101, 100]]  # one swap
        t[500] = t[499]  # one duplicate
        return t

    p = _basic(tmp_path, t_mod=shuffle)
    with pytest.warns(RepairWarning, match="not strictly increasing"):
        rec = read_mcap(p)
    assert len(rec.gyro) == 1999 and (np.diff(rec.gyro.t_ns) > 0).all()
    assert any("1 steps back, 1 repeats" in r and "sorted" in r for r in rec.repairs)
    with pytest.raises(imu.ImuError, match=r"/imu: stream 'gyro': timestamps not strictly increasing .*sample 101"):
        read_mcap(p, repair=False)


def test_nan_and_inf_samples(tmp_path):
    def poison(g):
        g = g.copy()
        g[10, 1] = np.nan
        g[20, 0] = np.inf
        return g

    p = _basic(tmp_path, gyro_mod=poison)
    with pytest.warns(RepairWarning, match="non-finite"):
        rec = read_mcap(p)
    assert len(rec.gyro) == 1998 and len(rec.accel) == 2000
    assert any("2 of 2000 samples non-finite (first at sample 10" in r for r in rec.repairs)
    with pytest.raises(imu.ImuError, match=r"stream 'gyro': 2 of 2000 samples non-finite .*repair=True"):
        read_mcap(p, repair=False)


def test_gaps_are_kept_and_reported(tmp_path):
    def gap(t):
        t = t.copy()
        t[1000:] += 3_000_000_000  # a 3 s dropout
        return t

    rec = read_mcap(_basic(tmp_path, t_mod=gap))
    gaps = rec.gaps()
    assert set(gaps["stream"]) == {"gyro", "accel"}
    assert np.allclose(gaps["duration_s"], 3.005)


def test_saturation_plateau_flagged_and_quantised_rest_not(tmp_path):
    def clip(a):
        a = a.copy()
        a[300:340, 0] = 19.55
        return a

    rec = read_mcap(_basic(tmp_path, accel_mod=clip))
    assert rec.accel.n_saturated == 40 and rec.accel.saturated[300:340].all()
    assert rec.gyro.n_saturated == 0
    # a quantised sensor at rest repeats its extreme value, but far below any range: not saturation
    rng = np.random.default_rng(3)
    rest = np.round((rng.normal(0, 0.01, (5000, 3)) + np.array([0, 0, 9.81])) / 0.0024) * 0.0024
    assert not saturation_flags("accel", rest).any()
    # known range: samples at >= 99.5 % of it are flagged even without a plateau
    v = np.zeros((4, 3))
    v[2, 1] = 34.8
    assert saturation_flags("gyro", v, known_range=34.9).tolist() == [False, False, True, False]


# --- units -------------------------------------------------------------------------------------------------
def test_gyro_in_deg_s(tmp_path):
    p = _basic(tmp_path, gyro_mod=lambda g: np.rad2deg(g) * 2)  # a brisk motion logged in deg/s
    with pytest.raises(imu.ImuError, match=r"x.mcap:/imu: gyro values look like deg/s, not rad/s \(99th percentile .*"
                                           r"gyro_unit='deg/s'"):
        read_mcap(p)
    rec = read_mcap(p, gyro_unit="deg/s")
    assert np.percentile(np.linalg.norm(rec.gyro.values, axis=1), 99) < 40


def test_accel_in_g(tmp_path):
    p = _basic(tmp_path, accel_mod=lambda a: a / 9.80665)
    with pytest.raises(imu.ImuError, match=r"median \|f\| = 1\.0.* accel_unit='g'"):
        read_mcap(p)
    rec = read_mcap(p, accel_unit="g")
    assert abs(np.median(np.linalg.norm(rec.accel.values, axis=1)) - 9.81) < 0.1


def test_mag_microtesla_in_tesla_field(tmp_path):
    p = _basic(tmp_path, mag_mod=lambda m: m * 1e6)  # producer wrote µT into the tesla field
    with pytest.raises(imu.ImuError, match=r"/mag: magnetometer median \|m\| = 4\.\d+e\+07 µT.*mag_unit='uT'"):
        read_mcap(p)
    rec = read_mcap(p, mag_unit="uT")
    assert 30 < np.median(np.linalg.norm(rec.mag.values, axis=1)) < 60
    with pytest.raises(imu.ImuError, match="unknown mag_unit='furlong'"):
        read_mcap(p, mag_unit="furlong")


@pytest.mark.parametrize(("kind", "scale", "hint"), [
    ("mag", 1e-6, "mag_unit='T'"),       # tesla in a µT field
    ("mag", 1e-2, "mag_unit='G'"),       # gauss
    ("mag", 1e3, "mag_unit='nT'"),       # nT
    ("accel", 1 / 9.80665, "accel_unit='g'"),
    ("accel", 1000 / 9.80665, "accel_unit='mg'"),
])
def test_unit_plausibility_hints(kind, scale, hint):
    from imu.io._clean import check_units

    _, _, a, _, m = walk_arrays()
    v = (m if kind == "mag" else a) * scale
    with pytest.raises(imu.ImuError, match=f"file.csv: .*{hint}"):
        check_units(kind, v, "file.csv", f"{kind}_unit")
    check_units(kind, m if kind == "mag" else a, "file.csv", f"{kind}_unit")  # SI values pass


def test_bad_json_message(tmp_path):
    from mcap.writer import Writer

    p = tmp_path / "j.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("gyroref.Sample", "jsonschema", b"{}")
        cid = w.register_channel("/phone", "json", sid)
        w.add_message(cid, 5, b'{"t_ns": 5, "gyro_rad_s": [1, 2]}', 5)
        w.finish()
    with pytest.raises(imu.ImuError, match=r"/phone: 'gyro_rad_s' at t=5 ns must be \[x, y, z\]"):
        read_mcap(p)


def test_empty_csv_stream_and_unknown_folder(tmp_path):
    sl = tmp_path / "export"
    sl.mkdir()
    (sl / "Gyroscope.csv").write_text("time,seconds_elapsed,z,y,x\n")
    (sl / "TotalAcceleration.csv").write_text("time,seconds_elapsed,z,y,x\n1,0.0,9.8,0,0\n")
    with pytest.raises(imu.ImuError, match=r"Gyroscope.csv: no data rows \(empty stream\)"):
        imu.read(str(sl))
    odd = tmp_path / "odd"
    odd.mkdir()
    (odd / "notes.txt").write_text("x")
    with pytest.raises(imu.ImuError, match=r"odd: folder of unknown layout \(contains: notes.txt\)"):
        imu.read(str(odd))
    with pytest.raises(imu.ImuError, match="option not understood by the sensor_logger reader"):
        imu.read(str(sl), gyro_topic="/imu")
