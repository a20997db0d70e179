"""What the smoother's misses on the tyrex walks have in common (issue 16 item 3, the diagnosis step).

    nice .venv/bin/python bench/validate.py smoother --json /tmp/v.json
    .venv/bin/python bench/diagnose_walks.py /tmp/v.json [--candidate defaults]

Reads the per-walk figures ``bench/validate.py`` stores (error e = smoother − mocap reference, deg/s; the walk's
motion from ``motion_features``; the smoother's own estimates from ``smoother_extra``) and prints, per walk, the
error beside: the mean measured rate per axis (the rate the mocap median's scale share s·ω̄ would scale), the RMS
rate, the mean specific-force direction (g-sensitivity), the clipped fraction, the smoother's gyro scale estimate
and −s·ω̄ (the error a correct scale estimate would show against a reference that contains s·ω̄), the split-half z;
then per device the largest correlations of each axis's error with these quantities (all walks, and without the
running walks) and the 2σ coverage per group of the reported sigma.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np


def _f3(v: Any, f: str = "+.2f") -> str:
    return "/".join(format(float(a), f) for a in v)


def features(w: dict[str, Any]) -> dict[str, float]:
    m, x = w["extra"]["motion"], w["extra"]
    rate = np.asarray(m["mean_rate_deg_s"]) - np.asarray(w["estimate_deg_s"])
    s = np.asarray(x["gyro_scale"]) if x.get("gyro_scale") else np.zeros(3)
    z = (x.get("sigma_split") or {}).get("z") or [np.nan] * 3
    out: dict[str, float] = {"clip": float(m["accel_clipped"])}
    for i, a in enumerate("xyz"):
        out |= {f"rate_{a}": rate[i], f"rms_{a}": m["rms_rate_deg_s"][i], f"f_{a}": m["mean_f_dir"][i],
                f"s_{a}": s[i], f"-s*rate_{a}": -s[i] * rate[i], f"split_z_{a}": float(z[i])}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("json", type=Path)
    ap.add_argument("--candidate", default="defaults")
    a = ap.parse_args()
    walks = json.loads(a.json.read_text())["walks"][a.candidate]
    print("| walk | error x/y/z | mean rate x/y/z | RMS rate x/y/z | mean f dir x/y/z | accel clipped | "
          "gyro scale x/y/z (%) | −s·ω̄ x/y/z | split z x/y/z |")
    print("|---|---|---|---|---|---|---|---|---|")
    for w in walks:
        F = features(w)
        print(f"| {w['sequence']} | {_f3(w['error_deg_s'])} | {_f3([F['rate_' + c] for c in 'xyz'], '+.1f')} | "
              f"{_f3([F['rms_' + c] for c in 'xyz'], '.0f')} | {_f3([F['f_' + c] for c in 'xyz'])} | "
              f"{F['clip']:.2f} | {_f3([100 * F['s_' + c] for c in 'xyz'], '+.1f')} | "
              f"{_f3([F['-s*rate_' + c] for c in 'xyz'])} | {_f3([F['split_z_' + c] for c in 'xyz'], '+.1f')} |")
    for dev in sorted({w["device"] for w in walks}):
        for running in (True, False):
            ws = [w for w in walks if w["device"] == dev and (running or not w["carry_mode"].startswith("running"))]
            E = np.array([w["error_deg_s"] for w in ws])
            Fs = [features(w) for w in ws]
            names = [n for n in Fs[0] if np.nanstd([f[n] for f in Fs]) > 0]
            X = np.array([[f[n] for n in names] for f in Fs])
            print(f"\n{dev}, {'all' if running else 'non-running'} walks (n={len(ws)}), RMS error "
                  f"{_f3(np.sqrt((E**2).mean(axis=0)), '.2f')} deg/s; largest |corr| of each axis's error:")
            for i, ax in enumerate("xyz"):
                c = sorted(((float(np.corrcoef(X[:, j], E[:, i])[0, 1]), n) for j, n in enumerate(names)),
                           key=lambda t: -abs(t[0]))
                print(f"  e_{ax}: " + ", ".join(f"{n} {v:+.2f}" for v, n in c[:5]))
    print("\n| group | 2σ coverage | max abs(e)/σ_tot | rms(e/σ_tot) x/y/z | mean σ x/y/z (deg/s) |")
    print("|---|---|---|---|---|")
    for g in sorted({f"{w['walker']} / {w['device']}" for w in walks}):
        ws = [w for w in walks if f"{w['walker']} / {w['device']}" == g]
        e = np.array([w["error_deg_s"] for w in ws])
        s = np.array([w["sigma_deg_s"] for w in ws])
        h = np.array([w["half_spread_deg_s"] for w in ws])[:, None]
        z = np.abs(e) / np.sqrt(s**2 + h**2)
        print(f"| {g} | {(z <= 2).mean():.2f} | {z.max():.1f} | {_f3(np.sqrt((z**2).mean(axis=0)), '.2f')} | "
              f"{_f3(s.mean(axis=0), '.2f')} |")


if __name__ == "__main__":
    main()
