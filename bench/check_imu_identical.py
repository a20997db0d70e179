"""Are the simulator's streams and the detectors' outputs unchanged? Saves or compares them (``.npz``), exact.

What it covers: six simulated scenarios (every device profile, clipping, hard iron, lag, no bias; 60 s each:
gyro/accel/mag/temperature stamps, values and saturation flags, truth gyro bias) and, on the ``data/sample-*.mcap``
logs and the 14 Android tyrex walks (``../shared/data/real/tyrex-smartphone-attitude/android/Thibaud_Nexus5_*``,
skipped with a note where absent), the QSMF periods, the gyro-integrated attitude and the field-model hard iron.

    # once, on the commit to compare against:
    PYTHONPATH=$PWD .venv/bin/python bench/check_imu_identical.py --save /tmp/imu_baseline.npz
    # after a change:
    PYTHONPATH=$PWD .venv/bin/python bench/check_imu_identical.py --compare /tmp/imu_baseline.npz

Exit status 1 when any array differs (``np.array_equal``, NaN == NaN).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ANDROID = REPO.parent / "shared" / "data" / "real" / "tyrex-smartphone-attitude" / "android"
SIMS = (("handheld-outdoor", 1), ("pocket-indoor+nexus5", 2), ("tyrex-handheld", 3), ("pocket-indoor+ideal", 4),
        ("mixed-indoor+clip+hardiron+lag", 5), ("dangling-outdoor+nobias", 6))


def sim_arrays() -> dict[str, np.ndarray]:
    from imu.sim import simulate_scenario

    out: dict[str, np.ndarray] = {}
    for name, seed in SIMS:
        rec = simulate_scenario(name, seed=seed, duration_s=60.0)
        for s in ("gyro", "accel", "mag", "temperature"):
            st = getattr(rec, s)
            if st is None:
                continue
            out[f"sim/{name}/{s}/t_ns"] = np.asarray(st.t_ns)
            out[f"sim/{name}/{s}/values"] = np.asarray(st.values)
            if st.saturated is not None:
                out[f"sim/{name}/{s}/saturated"] = np.asarray(st.saturated)
        if rec.truth is not None and rec.truth.gyro_bias is not None:
            out[f"sim/{name}/truth_gyro_bias"] = np.asarray(rec.truth.gyro_bias.values)
    return out


def detector_arrays() -> dict[str, np.ndarray]:
    import imu
    from imu import detect
    from imu.detect.field import integrate_gyro

    logs = sorted((REPO / "data").glob("sample-*.mcap"))
    if ANDROID.is_dir():
        logs += sorted(p for p in ANDROID.iterdir() if p.name.startswith("Thibaud_Nexus5_"))
    else:
        print(f"note: {ANDROID} absent, tyrex walks skipped", file=sys.stderr)
    out: dict[str, np.ndarray] = {}
    for p in logs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = imu.read(str(p))
            out[f"det/{p.name}/qsmf"] = detect.qsmf(rec)[["start_ns", "end_ns"]].to_numpy()
            out[f"det/{p.name}/attitude"] = integrate_gyro(rec.gyro.t_ns, rec.gyro.values)
            out[f"det/{p.name}/hard_iron_uT"] = detect.fit_field_model(rec).hard_iron_uT
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", type=Path, help="write the baseline here")
    g.add_argument("--compare", type=Path, help="compare with this baseline")
    a = ap.parse_args()
    arrays = sim_arrays() | detector_arrays()
    if a.save:
        np.savez(a.save, **arrays)
        print(f"saved {len(arrays)} arrays to {a.save}")
        return
    base = np.load(a.compare)
    missing = sorted(set(base.files) ^ set(arrays))
    bad = sorted(k for k in arrays if k in base.files and not np.array_equal(arrays[k], base[k], equal_nan=True))
    print(f"{len(arrays)} arrays compared; not identical: {bad or 'none'}; only on one side: {missing or 'none'}")
    sys.exit(1 if bad or missing else 0)


if __name__ == "__main__":
    main()
