"""Realism of the simulator: simulated vs real Nexus 5 walks (tyrex) per carry mode.

Prints a markdown table: per axis gyro RMS (deg/s, mean removed) and accel RMS (m/s², mean removed), and the
dominant motion frequency (Hz, peak of the summed gyro PSD in 0.5-6 Hz, i.e. gait, not
the walked path's turns; also the peak of the |accel| PSD), real vs simulated, and the ratio
sim/real (simulated: median over seeds of the tyrex-<mode> scenario) (the goal: within a factor of 1.5). Real data: ``$GYROREF_SHARED/data/real/tyrex-smartphone-attitude``
(default ``<repo>/../shared``). Usage: ``python bench/realism.py [--seeds 3]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from scipy.signal import welch

from imu.sim import simulate_scenario

ROOT = Path(__file__).resolve().parents[1]
TYREX = Path(os.environ.get("GYROREF_SHARED", ROOT.parent / "shared")) / "data/real/tyrex-smartphone-attitude"
PAIRS = {"handheld": "Texting", "phoning": "Phoning", "dangling": "Swinging", "pocket": "FrontPocket"}


def stats(gyro: np.ndarray, accel: np.ndarray, rate_hz: float) -> dict[str, np.ndarray | float]:
    """Per-axis RMS (mean removed) of gyro (deg/s) and accel (m/s²), dominant gyro frequency (Hz)."""
    g = np.degrees(gyro - gyro.mean(axis=0))
    a = accel - accel.mean(axis=0)
    f, p = welch(g, fs=rate_hz, nperseg=int(rate_hz * 16), axis=0)
    band = (f > 0.5) & (f < 6.0)
    fa, pa = welch(np.linalg.norm(accel, axis=1), fs=rate_hz, nperseg=int(rate_hz * 16))
    banda = (fa > 0.5) & (fa < 6.0)
    return {"gyro": np.sqrt(np.mean(g**2, axis=0)), "accel": np.sqrt(np.mean(a**2, axis=0)),
            "f_gyro": float(f[band][np.argmax(p[band].sum(axis=1))]),
            "f_accel": float(fa[banda][np.argmax(pa[banda])])}


def real_stats(seq: str) -> dict[str, np.ndarray | float]:
    d = TYREX / "android" / f"Thibaud_Nexus5_NoDist_{seq}"
    g = np.loadtxt(d / "gyroscope.txt.gz")
    a = np.loadtxt(d / "accelerometer.txt.gz")
    rate = 1.0 / np.median(np.diff(g[:, 0]))
    return stats(g[:, 1:4], a[:, 1:4], rate)


def sim_stats(mode: str, seeds: int) -> dict[str, np.ndarray | float]:
    out = [stats((r := simulate_scenario(f"tyrex-{mode}", seed=s)).gyro.values, r.accel.values, r.gyro.rate_hz)
           for s in range(seeds)]
    return {k: np.median([o[k] for o in out], axis=0) for k in out[0]}


def fmt(v: np.ndarray) -> str:
    return " / ".join(f"{x:.2f}" if x < 10 else f"{x:.0f}" for x in np.atleast_1d(v))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    print("| mode (tyrex seq) | | gyro RMS x/y/z deg/s | accel RMS x/y/z m/s² | f gyro Hz | f |accel| Hz |")
    print("|---|---|---|---|---|---|")
    worst = 1.0
    for mode, seq in PAIRS.items():
        r, s = real_stats(seq), sim_stats(mode, args.seeds)
        ratio = {k: np.asarray(s[k]) / np.asarray(r[k]) for k in r}
        worst = max(worst, *[float(np.max(np.maximum(v, 1 / v))) for v in ratio.values()])
        print(f"| {mode} ({seq}) | real | {fmt(r['gyro'])} | {fmt(r['accel'])} | {r['f_gyro']:.2f} | "
              f"{r['f_accel']:.2f} |")
        print(f"| | sim | {fmt(s['gyro'])} | {fmt(s['accel'])} | {s['f_gyro']:.2f} | {s['f_accel']:.2f} |")
        print(f"| | sim/real | {fmt(ratio['gyro'])} | {fmt(ratio['accel'])} | {ratio['f_gyro']:.2f} | "
              f"{ratio['f_accel']:.2f} |")
    print(f"\nworst factor between simulated and real: {worst:.2f}")


if __name__ == "__main__":
    main()
