"""Result sidecars: a bias track as an MCAP that Foxglove shows next to the raw log.

Layout: ``<topic>`` (default ``/gyroref/bias``) ``geometry_msgs/msg/Vector3Stamped`` per epoch with the gyro
bias (rad/s, frame b; header stamp = ``t_ns``); ``<topic>/sigma`` the 1-sigma (rad/s) when the table has
``sigma_*``; ``<topic>/accel`` and ``<topic>/accel/sigma`` likewise for ``accel_bias_*`` / ``accel_sigma_*``
(m/s²). Lossless for ``t_ns`` (int64) and the float64 columns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from imu.atomic import atomic_path
from imu.columns import ACCEL_BIAS, ACCEL_SIGMA, BIAS, SIGMA, T_NS
from imu.errors import ImuError
from imu.io import _ros2 as r2
from imu.io._mcapscan import ChannelRec, scan
from imu.io._mcapwrite import ChannelData
from imu.io._mcapwrite import write as write_chunks


def _groups(topic: str) -> list[tuple[str, tuple[str, str, str]]]:
    return [(topic, BIAS), (f"{topic}/sigma", SIGMA), (f"{topic}/accel", ACCEL_BIAS),
            (f"{topic}/accel/sigma", ACCEL_SIGMA)]


def write_bias_mcap(df: pd.DataFrame, path: str | Path, topic: str = "/gyroref/bias", overwrite: bool = False) -> Path:
    """Write a bias track (``t_ns`` + ``bias_x/y/z`` [+ ``sigma_*``, ``accel_bias_*``, ``accel_sigma_*``]) as MCAP.

    Atomic; refuses to overwrite unless ``overwrite``. Other columns are not written.
    """
    missing = [c for c in (T_NS, *BIAS) if c not in df.columns]
    if missing:
        raise ImuError(f"{path}: a bias sidecar needs columns {T_NS}, {', '.join(BIAS)}; missing {', '.join(missing)}")
    t = np.asarray(df[T_NS].to_numpy(), dtype=np.int64)
    if t.size and (np.diff(t) <= 0).any():
        raise ImuError(f"{path}: bias track {T_NS} must be strictly increasing")
    groups = [(tp, cols) for tp, cols in _groups(topic) if all(c in df.columns for c in cols)]
    data = []
    for tp, cols in groups:
        blob, size = r2.encode(t, df[list(cols)].to_numpy(dtype=np.float64), "imu")
        data.append(ChannelData(tp, r2.VECTOR3.name, "ros2msg", r2.VECTOR3.definition.encode(), "cdr", t,
                                np.frombuffer(blob, np.uint8).reshape(len(t), size)))
    md = {"gyroref.sidecar": {"topic": topic, "columns": ",".join(c for _, cols in groups for c in cols)}}
    with atomic_path(path, overwrite) as tmp, open(tmp, "wb") as fh:
        write_chunks(fh, data, md)
    return Path(path)


class _Collect:
    def __init__(self) -> None:
        self.rows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        self.blobs: dict[str, list[bytes]] = {}

    def on_rows(self, ch: ChannelRec, log_time: np.ndarray, rows: np.ndarray) -> None:
        out = r2.decode_rows(rows, 3)
        if out is None:
            self.blobs.setdefault(ch.topic, []).extend(r.tobytes() for r in rows)
        else:
            self.rows.setdefault(ch.topic, []).append(out)

    def on_blob(self, ch: ChannelRec, log_time: int, data: bytes) -> None:
        self.blobs.setdefault(ch.topic, []).append(data)


def read_bias_mcap(path: str | Path, topic: str = "/gyroref/bias") -> pd.DataFrame:
    """Read a bias track written by :func:`write_bias_mcap` (or any Vector3Stamped topic) -> DataFrame.

    Columns: ``t_ns`` (int64), ``bias_x/y/z`` and, when their topics exist, ``sigma_*``, ``accel_bias_*``,
    ``accel_sigma_*``.
    """
    p = Path(path)
    if not p.is_file():
        raise ImuError(f"{p}: no such file")
    names = {tp for tp, _ in _groups(topic)}
    col = _Collect()
    res = scan(p, col, lambda ch: ch.topic in names, repair=True)
    found = {c.topic for c in res.channels.values()}
    if topic not in found:
        bias_topics = sorted(t for t in found if not t.endswith(("/sigma", "/accel")))
        raise ImuError(f"{p}: no bias topic {topic!r}; topics: {', '.join(sorted(found)) or 'none'}; "
                       f"pass topic={bias_topics[0] if len(bias_topics) == 1 else ''} (CLI: --estimate-topic)")
    out: dict[str, np.ndarray] = {}
    t_ref: np.ndarray | None = None
    for tp, cols in _groups(topic):
        parts = list(col.rows.get(tp, []))
        if col.blobs.get(tp):
            dec = r2.decode_blobs(col.blobs[tp], 3)
            if dec is None:
                raise ImuError(f"{p}:{tp}: messages are not plain CDR Vector3Stamped")
            parts.append(dec)
        if not parts:
            continue
        t = np.concatenate([q[0] for q in parts])
        v = np.concatenate([q[1] for q in parts])
        o = np.argsort(t, kind="stable")
        t, v = t[o], v[o]
        if t_ref is None:
            t_ref = t
            out[T_NS] = t
        elif not np.array_equal(t, t_ref):
            raise ImuError(f"{p}:{tp}: timestamps differ from {topic}'s; cannot join them into one table")
        for j, c in enumerate(cols):
            out[c] = v[:, j]
    return pd.DataFrame(out)
