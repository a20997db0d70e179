"""The data model validates on construction, and the shared helpers (rotations, atomic outputs) are exact."""

from __future__ import annotations

import numpy as np
import pytest

from imu import ImuError, Metadata, Recording, Stream
from imu.align import imu_samples
from imu.atomic import atomic_path, atomic_write
from imu.rotations import dcm_to_quat, exp_so3, log_so3, quat_to_dcm, skew, triad


def _t(n: int, dt_ns: int = 5_000_000, t0: int = 1_000_000_000) -> np.ndarray:
    return t0 + np.arange(n, dtype=np.int64) * dt_ns


def test_stream_rejects_duplicate_timestamp_naming_sample_and_time() -> None:
    t = _t(5)
    t[3] = t[2]
    with pytest.raises(ImuError, match=r"duplicate timestamp at sample 3.*1\.010000 s") as e:
        Stream("gyro", t, np.zeros((5, 3)), source="walk.mcap:/imu")
    assert "walk.mcap:/imu" in str(e.value)


def test_stream_rejects_non_monotonic_and_nan() -> None:
    t = _t(5)
    t[[1, 2]] = t[[2, 1]]
    with pytest.raises(ImuError, match="non-monotonic timestamp at sample 2"):
        Stream("accel", t, np.zeros((5, 3)))
    v = np.zeros((5, 3))
    v[4, 1] = np.nan
    with pytest.raises(ImuError, match=r"non-finite value .* at sample 4"):
        Stream("accel", _t(5), v)


def test_stream_rejects_empty_and_float_times() -> None:
    with pytest.raises(ImuError, match="empty"):
        Stream("mag", np.array([], np.int64), np.zeros((0, 3)))
    with pytest.raises(ImuError, match="integer"):
        Stream("mag", np.arange(3) * 0.1, np.zeros((3, 3)))


def test_stream_is_read_only_and_copies_nothing_it_should_not() -> None:
    v = np.ones((4, 3))
    s = Stream("gyro", _t(4), v)
    with pytest.raises(ValueError):
        s.values[0, 0] = 2.0
    assert s.rate_hz == pytest.approx(200.0)


def test_recording_needs_gyro_and_accel_with_three_axes() -> None:
    g = Stream("gyro", _t(4), np.zeros((4, 3)))
    with pytest.raises(ImuError, match="expected 3 columns"):
        Recording(g, Stream("accel", _t(4), np.zeros((4, 2))))


def test_gaps_found_and_slice_keeps_times() -> None:
    t = np.concatenate([_t(100), _t(100, t0=2_000_000_000)])
    rec = Recording(Stream("gyro", t, np.zeros((200, 3))), Stream("accel", t, np.zeros((200, 3))),
                    meta=Metadata(source="x"))
    gaps = rec.gaps()
    assert len(gaps) == 2  # gyro and accel
    assert gaps["duration_s"].iloc[0] == pytest.approx(1.0 - 0.495, abs=1e-9)
    part = rec.slice(int(t[10]), int(t[20]))
    assert len(part.gyro) == 10 and part.gyro.t_ns[0] == t[10]


def test_imu_samples_interpolates_accel_to_gyro_times() -> None:
    tg = _t(50)
    ta = tg + 2_500_000  # half a sample later
    acc = np.column_stack([np.arange(50.0), np.zeros(50), np.full(50, 9.8)])
    rec = Recording(Stream("gyro", tg, np.zeros((50, 3))), Stream("accel", ta, acc))
    s = imu_samples(rec)
    np.testing.assert_allclose(s.accel_m_s2[1:, 0], np.arange(49) + 0.5)


def test_rotation_helpers_round_trip() -> None:
    rng = np.random.default_rng(1)
    phi = rng.uniform(-1.5, 1.5, size=(50, 3))
    R = exp_so3(phi)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(log_so3(R), phi, atol=1e-10)
    np.testing.assert_allclose(quat_to_dcm(dcm_to_quat(R)), R, atol=1e-12)
    v = rng.normal(size=3)
    np.testing.assert_allclose(skew(v) @ v, 0.0, atol=1e-15)
    # near pi
    p = np.array([np.pi - 1e-6, 0.0, 0.0])
    np.testing.assert_allclose(exp_so3(log_so3(exp_so3(p))), exp_so3(p), atol=1e-6)


def test_triad_recovers_attitude_and_zero_heading_without_field() -> None:
    R_nb = exp_so3(np.array([0.4, -0.3, 2.0]))
    f_b = R_nb.T @ np.array([0.0, 0.0, 9.81])
    m_b = R_nb.T @ np.array([0.0, 22.0, -40.0])
    np.testing.assert_allclose(triad(f_b, m_b), R_nb, atol=1e-12)
    R0 = triad(f_b)
    np.testing.assert_allclose(R0 @ f_b, [0, 0, 9.81], atol=1e-9)  # levelled
    y_n = R0 @ np.array([0.0, 1.0, 0.0])
    assert abs(y_n[0]) < 1e-9 and y_n[1] > 0  # body y points north in the horizontal


def test_atomic_write_refuses_overwrite_and_cleans_up(tmp_path) -> None:
    p = tmp_path / "out.txt"
    atomic_write(p, lambda tmp: tmp.write_text("one"))
    with pytest.raises(ImuError, match="--force"):
        atomic_write(p, lambda tmp: tmp.write_text("two"))
    assert p.read_text() == "one"
    with pytest.raises(RuntimeError), atomic_path(p, overwrite=True) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert p.read_text() == "one"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.txt"]
