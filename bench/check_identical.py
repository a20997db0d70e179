"""Is the smoother's output unchanged? Smooths a fixed set of logs and compares bias tracks and sigmas with a
saved baseline (``.npz``), printing max |Δ| in deg/s per log.

Logs: the ``data/sample-*.mcap`` files, two short simulated scenarios (fixed seeds) and three Android tyrex walks
(``../shared/data/real/tyrex-smartphone-attitude/android/Thibaud_Nexus5_NoDist_{Texting,FrontPocket,Swinging}``,
skipped with a note where the folder is absent).

    # once, on the commit to compare against:
    PYTHONPATH=$PWD .venv/bin/python bench/check_identical.py --save /tmp/smoother_baseline.npz
    # after a change:
    PYTHONPATH=$PWD .venv/bin/python bench/check_identical.py --compare /tmp/smoother_baseline.npz [--tol 1e-9]

``--only NAME ...`` restricts to some logs (names as printed). Exit status 1 when a log's max |Δ| is above
``--tol`` (deg/s) or a log's keyframe times differ.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TYREX = REPO.parent / "shared" / "data" / "real" / "tyrex-smartphone-attitude" / "android"
if not TYREX.exists():
    TYREX = Path("/work/shared/data/real/tyrex-smartphone-attitude/android")
TYREX_WALKS = ("Thibaud_Nexus5_NoDist_Texting", "Thibaud_Nexus5_NoDist_FrontPocket", "Thibaud_Nexus5_NoDist_Swinging")
SIMS = (("handheld-indoor", 0, 120.0), ("pocket-outdoor", 1, 120.0))


def logs() -> dict[str, Callable[[], object]]:
    """Name -> loader of each log to smooth."""
    from imu.io import read
    from imu.sim import simulate_scenario

    out: dict[str, Callable[[], object]] = {}
    for p in sorted((REPO / "data").glob("sample-*.mcap")):
        out[p.stem] = lambda p=p: read(p)
    for name, seed, dur in SIMS:
        out[f"sim-{name}-s{seed}"] = lambda n=name, s=seed, d=dur: simulate_scenario(n, seed=s, duration_s=d)
    for w in TYREX_WALKS:
        if (TYREX / w).is_dir():
            out[w] = lambda w=w: read(TYREX / w)
        else:
            print(f"note: {TYREX / w} absent, skipped", file=sys.stderr)
    return out


def run(names: list[str] | None) -> dict[str, np.ndarray]:
    import smoother

    arrays: dict[str, np.ndarray] = {}
    for name, load in logs().items():
        if names and name not in names:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = smoother.smooth(load(), smoother.SmootherParams())
        arrays[f"{name}/t_ns"] = ref.t_ns
        arrays[f"{name}/bias"] = ref.bias
        arrays[f"{name}/sigma"] = ref.sigma
        print(f"{name}: {len(ref.t_ns)} keyframes, status {ref.status}", file=sys.stderr)
    return arrays


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path, help="write the baseline here")
    g.add_argument("--compare", type=Path, help="compare with this baseline")
    ap.add_argument("--only", nargs="*", default=None, help="log names to run")
    ap.add_argument("--tol", type=float, default=1e-9, help="largest accepted |Δ| (deg/s)")
    a = ap.parse_args()
    arrays = run(a.only)
    if a.save:
        np.savez(a.save, **arrays)
        print(f"saved {len(arrays) // 3} logs to {a.save}")
        return
    base = np.load(a.compare)
    bad = False
    print("| log | keyframes | max abs d bias (deg/s) | max abs d sigma (deg/s) |")
    print("|---|---:|---:|---:|")
    for key in sorted(k for k in arrays if k.endswith("/t_ns")):
        name = key[: -len("/t_ns")]
        if key not in base:
            print(f"| {name} | – | not in baseline | |")
            continue
        if not np.array_equal(base[key], arrays[key]):
            print(f"| {name} | {len(arrays[key])} vs {len(base[key])} | keyframe times differ | |")
            bad = True
            continue
        db = float(np.degrees(np.max(np.abs(arrays[f'{name}/bias'] - base[f'{name}/bias']), initial=0.0)))
        ds = float(np.degrees(np.max(np.abs(arrays[f'{name}/sigma'] - base[f'{name}/sigma']), initial=0.0)))
        bad |= max(db, ds) > a.tol
        print(f"| {name} | {len(arrays[key])} | {db:.3g} | {ds:.3g} |")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
