"""Smoother accuracy tables: the 12 paper-protocol scenarios (default settings) and the ablation (each
constraint kind removed) on simulated and real (tyrex Nexus 5) walks. Prints markdown tables.

    .venv/bin/python bench/ablation.py sweep [--seeds 0] [--params JSON]   # 12 scenarios, RMS per axis + coverage
    .venv/bin/python bench/ablation.py real [--tyrex DIR] [--params JSON]  # tyrex walks vs the mocap bias
    .venv/bin/python bench/ablation.py ablation [--tyrex DIR]              # constraint kinds removed, sim + real

``--params`` is a JSON object of SmootherParams changes, e.g. '{"estimate_gyro_scale": false}'.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

MODES = ("handheld", "phoning", "dangling", "pocket", "belt", "backpack")
ENVS = ("outdoor", "indoor")
ABLATION_SCENARIOS = (
    "handheld-outdoor",
    "phoning-indoor",
    "pocket-outdoor",
    "belt-indoor",
    "backpack-outdoor",
    "dangling-indoor",
)
CONFIGS: dict[str, dict[str, object]] = {
    "default": {},
    "no gravity": {"gravity": False},
    "no mag": {"mag": False},
    "no pseudo-position": {"pseudo_position": False},
    "no velocity prior": {"velocity_prior": False},
    "no zero-rate": {"zero_rate": False},
    "mag Gaussian (no Cauchy stage)": {"mag_loss": "none"},
}
DEFAULT_TYREX = Path(__file__).resolve().parents[1].parent / "shared/data/real/tyrex-smartphone-attitude"


def _sim_errors(name: str, seed: int, params: object) -> tuple[np.ndarray, np.ndarray, str, float]:
    from imu.sim import simulate_scenario
    from smoother import smooth

    rec = simulate_scenario(name, seed=seed)
    t0 = time.perf_counter()
    ref = smooth(rec, params)  # type: ignore[arg-type]
    el = time.perf_counter() - t0
    err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)  # type: ignore[union-attr]
    rms = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
    cov = np.mean(np.abs(err) <= 2 * ref.sigma, axis=0)
    return rms, cov, ref.status, el


def _tyrex_errors(seq: Path, params: object) -> np.ndarray:
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias
    from smoother import smooth

    rec = read_tyrex(seq)
    b, _ = mocap_bias(seq)
    ref = smooth(rec, params)  # type: ignore[arg-type]
    return np.degrees(ref.bias.mean(axis=0) - b)


def sweep(seeds: list[int], changes: dict[str, object]) -> None:
    from smoother import SmootherParams

    p = dataclasses.replace(SmootherParams(), **changes)  # type: ignore[arg-type]
    print("| scenario | seed | RMS x | RMS y | RMS z (deg/s) | abs err <= 2σ: x | y | z | status | time (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    allr = []
    covs = []
    for env in ENVS:
        for mode in MODES:
            for seed in seeds:
                name = f"{mode}-{env}"
                rms, cov, st, el = _sim_errors(name, seed, p)
                allr.append(rms)
                covs.append(cov)
                print(
                    f"| {name} | {seed} | {rms[0]:.4f} | {rms[1]:.4f} | {rms[2]:.4f} | {cov[0]:.2f} | {cov[1]:.2f} "
                    f"| {cov[2]:.2f} | {st} | {el:.1f} |",
                    flush=True,
                )
    a = np.array(allr)
    c = np.array(covs)
    print(
        f"| **median** | | {np.median(a[:, 0]):.4f} | {np.median(a[:, 1]):.4f} | {np.median(a[:, 2]):.4f} | "
        f"{c[:, 0].mean():.2f} (mean) | {c[:, 1].mean():.2f} | {c[:, 2].mean():.2f} | | |"
    )
    print(f"\n{int((a.max(axis=1) <= 0.02).sum())} of {len(a)} meet 0.02 deg/s on every axis; worst {a.max():.4f}")


def real(tyrex: Path, changes: dict[str, object]) -> None:
    """Mean-bias error vs the mocap-derived bias on every tyrex walk."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias
    from smoother import SmootherParams, smooth

    p = dataclasses.replace(SmootherParams(), **changes)  # type: ignore[arg-type]
    seqs = sorted(d for d in (tyrex / "android").iterdir() if d.name.startswith("Thibaud"))
    print("| walk | status | err x | err y | err z (deg/s) | mean σ x, y, z | gyro scale (%) | time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    walk: list[np.ndarray] = []
    run: list[np.ndarray] = []
    for seq in seqs:
        rec = read_tyrex(seq)
        b, _ = mocap_bias(seq)
        t0 = time.perf_counter()
        ref = smooth(rec, p)
        el = time.perf_counter() - t0
        e = np.degrees(ref.bias.mean(axis=0) - b)
        sg = np.degrees(ref.sigma.mean(axis=0))
        (run if "Running" in seq.name else walk).append(e)
        sc = "—" if ref.gyro_scale is None else ", ".join(f"{100 * v:.1f}" for v in ref.gyro_scale)
        print(
            f"| {seq.name.replace('Thibaud_Nexus5_', '')} | {ref.status} | {e[0]:.3f} | {e[1]:.3f} | {e[2]:.3f} | "
            f"{sg[0]:.3f}, {sg[1]:.3f}, {sg[2]:.3f} | {sc} | {el:.1f} |",
            flush=True,
        )
    w = np.array(walk)
    r = np.array(run)
    print(
        f"\nnon-running: {int((np.abs(w).max(axis=1) <= 0.3).sum())} of {len(w)} within 0.3; RMS "
        + ", ".join(f"{v:.3f}" for v in np.sqrt(np.mean(w**2, axis=0)))
        + f". running: {int((np.abs(r).max(axis=1) <= 0.6).sum())} of {len(r)} within 0.6; RMS "
        + ", ".join(f"{v:.3f}" for v in np.sqrt(np.mean(r**2, axis=0)))
    )


def ablation(tyrex: Path | None) -> None:
    from smoother import SmootherParams

    seqs = []
    if tyrex is not None and (tyrex / "android").exists():
        seqs = sorted(d for d in (tyrex / "android").iterdir() if d.name.startswith("Thibaud"))
    print(
        "| configuration | sim: mean RMS x, y, z (deg/s) | sim: worst axis RMS | real non-running: RMS of mean "
        "error x, y, z (deg/s) | real running: x, y, z |"
    )
    print("|---|---|---|---|---|")
    for label, changes in CONFIGS.items():
        p = dataclasses.replace(SmootherParams(), **changes)  # type: ignore[arg-type]
        sim = np.array([_sim_errors(n, 0, p)[0] for n in ABLATION_SCENARIOS])
        real_txt = run_txt = "—"
        if seqs:
            errs = {s.name: _tyrex_errors(s, p) for s in seqs}
            walk = np.array([e for n, e in errs.items() if "Running" not in n])
            run = np.array([e for n, e in errs.items() if "Running" in n])
            real_txt = ", ".join(f"{v:.3f}" for v in np.sqrt(np.mean(walk**2, axis=0)))
            run_txt = ", ".join(f"{v:.3f}" for v in np.sqrt(np.mean(run**2, axis=0)))
        m = sim.mean(axis=0)
        print(
            f"| {label} | {m[0]:.4f}, {m[1]:.4f}, {m[2]:.4f} | {sim.max():.4f} | {real_txt} | {run_txt} |", flush=True
        )


def main() -> None:
    warnings.simplefilter("ignore")
    ap = argparse.ArgumentParser(description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("sweep")
    s.add_argument("--seeds", type=int, nargs="+", default=[0])
    s.add_argument("--params", type=json.loads, default={})
    r = sub.add_parser("real")
    r.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    r.add_argument("--params", type=json.loads, default={})
    a = sub.add_parser("ablation")
    a.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    args = ap.parse_args()
    if args.cmd == "sweep":
        sweep(args.seeds, args.params)
    elif args.cmd == "real":
        real(args.tyrex, args.params)
    else:
        ablation(args.tyrex)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
