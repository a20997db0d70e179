"""Writing result tables (bias tracks, metrics) atomically as parquet, CSV or an MCAP sidecar."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from imu.atomic import atomic_write
from imu.errors import ImuError

TABLE_SUFFIXES = (".parquet", ".csv", ".mcap")


def write_table(df: pd.DataFrame, path: str | Path, overwrite: bool = False, topic: str = "/gyroref/bias") -> Path:
    """Write ``df`` to ``path`` by its suffix (.parquet, .csv, .mcap), atomically; refuses to overwrite.

    For .mcap the table must be a bias track (``t_ns`` + ``bias_*`` [+ ``sigma_*``]); it is written as a
    sidecar on ``topic`` (see :func:`imu.io.sidecar.write_bias_mcap`).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".parquet":
        return atomic_write(p, lambda tmp: df.to_parquet(tmp, index=False), overwrite)
    if suffix == ".csv":
        return atomic_write(p, lambda tmp: df.to_csv(tmp, index=False), overwrite)
    if suffix == ".mcap":
        from imu.io.sidecar import write_bias_mcap

        return write_bias_mcap(df, p, topic=topic, overwrite=overwrite)
    raise ImuError(f"{p}: unknown output type '{suffix}'; use one of {', '.join(TABLE_SUFFIXES)}")


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a table written by :func:`write_table` (.parquet or .csv)."""
    p = Path(path)
    if not p.exists():
        raise ImuError(f"{p}: no such file")
    if p.suffix.lower() == ".parquet":
        return pd.read_parquet(p)
    if p.suffix.lower() == ".csv":
        return pd.read_csv(p)
    raise ImuError(f"{p}: unknown table type '{p.suffix}'; use .parquet or .csv")
