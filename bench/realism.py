"""Realism of the simulator: simulated vs real Nexus 5 walks (tyrex) per carry mode.

Prints a markdown table, real vs simulated (median over seeds of the ``tyrex-<mode>`` scenario): mean specific
force (the holding orientation), per-axis gyro RMS (deg/s) and accel RMS (m/s²) with the mean removed, the
dominant gyro frequency (Hz, peak of the summed gyro PSD in 0.5-6 Hz: gait, not the walked path's turns) and the
peak of the |accel| PSD, and the ratio sim/real (the goal: within a factor of 1.5).
Real data: ``$GYROREF_SHARED/data/real/tyrex-smartphone-attitude`` (default ``<repo>/../shared``).
Usage: ``python bench/realism.py [--seeds 3]``.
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
    return {"mean": accel.mean(axis=0), "gyro": np.sqrt(np.mean(g**2, axis=0)),
            "accel": np.sqrt(np.mean(a**2, axis=0)),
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
    return " / ".join(f"{x:.2f}" if abs(x) < 10 else f"{x:.0f}" for x in np.atleast_1d(v))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    print("| mode (tyrex seq) | | mean accel x/y/z m/s² | gyro RMS x/y/z deg/s | accel RMS x/y/z m/s² | f gyro Hz "
          "| f |accel| Hz |")
    print("|---|---|---|---|---|---|---|")
    worst = 1.0
    for mode, seq in PAIRS.items():
        r, s = real_stats(seq), sim_stats(mode, args.seeds)
        ratio = {k: np.asarray(s[k]) / np.asarray(r[k]) for k in r if k != "mean"}
        worst = max(worst, *[float(np.max(np.maximum(v, 1 / v))) for v in ratio.values()])
        for label, d in ((f"{mode} ({seq}) | real", r), ("| sim", s)):
            print(f"| {label} | {fmt(d['mean'])} | {fmt(d['gyro'])} | {fmt(d['accel'])} | {d['f_gyro']:.2f} | "
                  f"{d['f_accel']:.2f} |")
        print(f"| | sim/real | | {fmt(ratio['gyro'])} | {fmt(ratio['accel'])} | {ratio['f_gyro']:.2f} | "
              f"{ratio['f_accel']:.2f} |")
    print(f"\nworst factor between simulated and real: {worst:.2f}")


if __name__ == "__main__":
    main()
