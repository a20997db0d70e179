"""EuRoC / ASL dataset folders: ``mav0/imu0/data.csv`` and, when present, the ground-truth estimate.

``imu0/data.csv``: ``#timestamp [ns], w_RS_S_x/y/z [rad s^-1], a_RS_S_x/y/z [m s^-2]`` (gyro and accel share
timestamps). ``state_groundtruth_estimate0/data.csv``: ``#timestamp, p_RS_R (m), q_RS_w/x/y/z, v_RS_R (m/s),
b_w_RS_S (rad/s), b_a_RS_S (m/s²)`` -> ``truth.position``, ``attitude`` (q_RS, body S -> world R; R is
gravity-aligned z up but its heading is arbitrary, not ENU — noted in ``meta.extra['truth_frame']``),
``velocity``, ``gyro_bias``, ``accel_bias``. No magnetometer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imu.errors import ImuError
from imu.io._clean import make_stream
from imu.io._tabular import build, columns, read_frame
from imu.recording import Recording, Truth


def _root(path: Path) -> Path:
    for cand in (path / "mav0", path):
        if (cand / "imu0" / "data.csv").is_file():
            return cand
    raise ImuError(f"{path}: not a EuRoC folder (no mav0/imu0/data.csv)")


def read_euroc(path: str | Path, repair: bool = True, check_units: bool = True) -> Recording:
    """Read a EuRoC/ASL folder (the dataset root or its ``mav0``) -> :class:`Recording`."""
    p = Path(path)
    mav = _root(p)
    f = mav / "imu0" / "data.csv"
    df = read_frame(f, str(f))
    if df.shape[1] < 7:
        raise ImuError(f"{f}: expected 7 columns (timestamp, w_RS_S xyz, a_RS_S xyz), found {df.shape[1]}")
    t = df.iloc[:, 0].to_numpy()
    if not np.issubdtype(t.dtype, np.integer):
        raise ImuError(f"{f}: the timestamp column must be integer nanoseconds, got {t.dtype}")
    t = t.astype(np.int64)
    vals = columns(df, list(df.columns[1:7]), str(f), "the data.csv columns")
    repairs: list[str] = []
    truth = None
    extra: dict[str, object] = {}
    gt = mav / "state_groundtruth_estimate0" / "data.csv"
    if gt.is_file():
        g = read_frame(gt, str(gt))
        if g.shape[1] < 17:
            raise ImuError(f"{gt}: expected 17 columns (timestamp, p, q, v, b_w, b_a), found {g.shape[1]}")
        tg = g.iloc[:, 0].to_numpy().astype(np.int64)
        a = columns(g, list(g.columns[1:17]), str(gt), "the ground-truth columns")
        src = str(gt)
        q = a[:, 3:7] / np.linalg.norm(a[:, 3:7], axis=1, keepdims=True)

        def mk(name: str, v: np.ndarray):
            return make_stream(name, tg, v, src, repairs, repair=repair, detect_saturation=False)

        truth = Truth(position=mk("position", a[:, 0:3]), attitude=mk("attitude", q),
                      velocity=mk("velocity", a[:, 7:10]),
                      gyro_bias=mk("gyro_bias", a[:, 10:13]), accel_bias=mk("accel_bias", a[:, 13:16]))
        extra["truth_frame"] = "EuRoC world R: gravity-aligned z up, heading arbitrary (not ENU)"
    raw = {"gyro": (t, vals[:, 0:3], f"{f}:w_RS_S"), "accel": (t, vals[:, 3:6], f"{f}:a_RS_S")}
    units = {"gyro": ("rad/s", "gyro_unit"), "accel": ("m/s^2", "accel_unit")}
    return build(str(p), "euroc", raw, units, repair, check_units, repairs, {"extra": extra}, truth)
