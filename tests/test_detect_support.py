"""Shared loaders for the detector tests (cached per session; no tests here).

Real recordings come from the ``real_dir`` / ``tyrex_dir`` fixtures (tests/conftest.py). BROAD and the x-io CSV are
read with ``imu.io.read_broad`` / ``imu.io.read_csv`` when those readers exist, else with a small stand-in here.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd

from imu import Metadata, Recording, Stream, Truth
from imu.columns import END_NS, START_NS
from imu.detect.intervals import overlap_ns, total_ns

NODIST = ("Texting", "Phoning", "FrontPocket", "BackPocket", "Swinging", "AR", "RunningHand", "RunningPocket")
DIST = ("Texting", "Swinging")


@functools.lru_cache(maxsize=16)
def tyrex(path: str) -> Recording:
    from imu.io import read_tyrex

    return read_tyrex(path, truth=False)


@functools.lru_cache(maxsize=16)
def aligned(path: str) -> Recording:
    """A tyrex walk with its magnetometer put on the gyro clock (estimated offset)."""
    from imu.detect import apply_time_offsets, estimate_time_offsets

    rec = tyrex(path)
    return apply_time_offsets(rec, estimate_time_offsets(rec))


@functools.lru_cache(maxsize=4)
def broad(path: str) -> tuple[Recording, np.ndarray]:
    """A BROAD trial and its ``movement`` flags (N,) bool."""
    import h5py

    with h5py.File(path, "r") as f:
        mov = f["movement"][:].astype(bool)
    try:
        from imu.io import read_broad

        rec = read_broad(path)
        if len(rec.gyro) == mov.size:
            return rec, mov
    except (ImportError, ModuleNotFoundError):
        pass
    with h5py.File(path, "r") as f:
        fs = float(f.attrs["sampling_rate"])
        g, a, m = f["imu_gyr"][:], f["imu_acc"][:], f["imu_mag"][:]
    t = np.round(np.arange(len(g)) / fs * 1e9).astype(np.int64)
    rec = Recording(Stream("gyro", t, g), Stream("accel", t, a), mag=Stream("mag", t, m),
                    meta=Metadata(source=path, format="broad"))
    return rec, mov


@functools.lru_cache(maxsize=2)
def xio(path: str) -> Recording:
    try:
        from imu.io import read_csv

        return read_csv(path, layout="xio")
    except (ImportError, ModuleNotFoundError, TypeError):
        pass
    d = pd.read_csv(path)
    t = np.round(d.iloc[:, 0].to_numpy() * 1e9).astype(np.int64)
    g = np.radians(d.iloc[:, 1:4].to_numpy())
    a = d.iloc[:, 4:7].to_numpy() * 9.80665
    return Recording(Stream("gyro", t, g), Stream("accel", t, a), meta=Metadata(source=path, format="csv"))


@functools.lru_cache(maxsize=8)
def sim(name: str, seed: int = 0) -> Recording:
    from imu.sim import simulate_scenario

    return simulate_scenario(name, seed=seed)


def truth_of(rec: Recording) -> Truth:
    """The truth of a simulated log (which always has one)."""
    assert rec.truth is not None
    return rec.truth


def windows(t0_ns: int, spans_s: list[tuple[float, float]]) -> pd.DataFrame:
    """Interval table of (start, end) seconds after ``t0_ns``."""
    return pd.DataFrame({START_NS: np.array([t0_ns + round(a * 1e9) for a, _ in spans_s], np.int64),
                         END_NS: np.array([t0_ns + round(b * 1e9) for _, b in spans_s], np.int64)})


def recall(detected: pd.DataFrame, truth: pd.DataFrame) -> float:
    """Fraction of the truth intervals' length covered by detected ones."""
    return overlap_ns(detected, truth) / max(total_ns(truth), 1)


def precision(detected: pd.DataFrame, truth: pd.DataFrame) -> float:
    """Fraction of the detected intervals' length inside truth ones."""
    return overlap_ns(detected, truth) / max(total_ns(detected), 1)


def tyrex_seq(tyrex_dir: Path, dist: bool, motion: str) -> str:
    return str(tyrex_dir / "android" / f"Thibaud_Nexus5_{'Dist' if dist else 'NoDist'}_{motion}")
