"""Check that a filter change keeps the estimates: the bias track and its reported sigma on a fixed set of logs,
compared against a baseline saved from an earlier commit (issue 17 items 4-5: refactors must not move them).

    PYTHONPATH=$PWD .venv/bin/python bench/check_filter_identical.py --save bench/baselines/filter_46324b0.npz
    PYTHONPATH=$PWD .venv/bin/python bench/check_filter_identical.py [--baseline FILE] [--python]

Logs: data/sample-*.mcap, two simulated scenarios (fixed seeds, 120 s) and three Android tyrex walks. For each it
prints max |Δ| of the bias and sigma columns (deg/s) against the baseline; ``--python`` also runs the plain-Python
path on the simulated logs and prints its max |Δ| to the numba path (must be <= 1e-9 deg/s).
"""

from __future__ import annotations

import argparse
import math
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from filter import FilterParams, run
from imu.columns import BIAS, SIGMA
from imu.recording import Recording

ROOT = Path(__file__).resolve().parents[1]
TYREX = ROOT.parent / "shared" / "data" / "real" / "tyrex-smartphone-attitude" / "android"
WALKS = ("Thibaud_Nexus5_NoDist_Texting", "Thibaud_Nexus5_NoDist_FrontPocket", "Thibaud_Nexus5_NoDist_RunningPocket")
SIMS = (("handheld-outdoor", 0), ("pocket-indoor", 1))
DEFAULT_BASELINE = ROOT / "bench" / "baselines" / "filter_46324b0.npz"


def logs() -> list[tuple[str, Callable[[], Recording]]]:
    """(name, loader) of every log the check runs, in a fixed order."""
    from imu.io import read, read_tyrex
    from imu.sim import simulate_scenario

    out: list[tuple[str, Callable[[], Recording]]] = []
    for path in sorted((ROOT / "data").glob("sample-*.mcap")):
        out.append((path.stem, lambda path=path: read(path)))
    for name, seed in SIMS:
        out.append((f"sim-{name}-{seed}", lambda name=name, seed=seed: simulate_scenario(name, seed=seed,
                                                                                          duration_s=120.0)))
    for walk in WALKS:
        out.append((walk, lambda walk=walk: read_tyrex(TYREX / walk)))
    return out


def columns(rec: Recording, params: FilterParams) -> np.ndarray:
    """(K, 6) bias and reported sigma columns (rad/s) of the filter's track."""
    tr = run(rec, params)
    return tr.table[[*BIAS, *SIGMA]].to_numpy(np.float64)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", type=Path, help="write a baseline to this file instead of comparing")
    ap.add_argument("--baseline", type=Path, default=DEFAULT_BASELINE)
    ap.add_argument("--python", action="store_true", help="also compare the plain-Python path on the sims")
    a = ap.parse_args()
    params = FilterParams()
    base = None if a.save else dict(np.load(a.baseline))
    saved: dict[str, np.ndarray] = {}
    worst = py_worst = 0.0
    print("| log | epochs | max |Δ bias| deg/s | max |Δ sigma| deg/s | python vs numba deg/s |")
    print("|---|---|---|---|---|")
    for name, load in logs():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = load()
        cols = columns(rec, params)
        saved[name] = cols
        py = "-"
        if a.python and name.startswith("sim-"):
            d = np.degrees(np.abs(columns(rec, replace(params, kernel="python")) - cols)).max()
            py = f"{d:.1e}"
            py_worst = max(py_worst, float(d))
        if base is None:
            print(f"| {name} | {len(cols)} | saved | saved | {py} |", flush=True)
            continue
        ref = base.get(name)
        if ref is None or ref.shape != cols.shape:
            print(f"| {name} | {len(cols)} | shape {None if ref is None else ref.shape} != {cols.shape} | - | {py} |")
            worst = math.inf
            continue
        db = float(np.degrees(np.abs(cols[:, :3] - ref[:, :3])).max())
        ds = float(np.degrees(np.abs(cols[:, 3:] - ref[:, 3:])).max())
        worst = max(worst, db, ds)
        print(f"| {name} | {len(cols)} | {db:.2e} | {ds:.2e} | {py} |", flush=True)
    if a.save:
        a.save.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(a.save, **saved)  # type: ignore[arg-type]
        print(f"\nbaseline written to {a.save}")
    else:
        print(f"\nworst |Δ| over all logs: {worst:.2e} deg/s")
    if a.python:
        print(f"python vs numba on the sims: {py_worst:.2e} deg/s")


if __name__ == "__main__":
    main()
