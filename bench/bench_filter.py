"""Filter bench: speed of the numba kernel vs the numpy reference, accuracy on simulated walks and real Nexus 5
walks. Prints markdown tables (recorded in bench/RESULTS.md, section "Filter (filter/)").

    .venv/bin/python bench/bench_filter.py [speed|sim|tyrex|all] [--seeds 0,1]
"""

from __future__ import annotations

import argparse
import math
import platform
import resource
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np

from filter import FilterParams, run
from filter.run import prepare, run_python
from imu.columns import BIAS, SIGMA, T_NS

MODES = ("handheld", "phoning", "dangling", "pocket", "belt", "backpack")
TYREX = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "tyrex-smartphone-attitude" / "android"


def machine() -> str:
    try:
        model = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        name = next((ln.split(":", 1)[1].strip() for ln in model.splitlines() if "Model name" in ln), "?")
    except OSError:
        name = platform.processor() or "?"
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else ["?"]
    nproc = subprocess.run(["nproc"], capture_output=True, text=True, check=False).stdout.strip()
    return f"{name}, nproc {nproc}, load {' '.join(load)}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"


def speed() -> None:
    from imu.sim import simulate_scenario

    print("| log | gyro samples | events | prepare s | kernel s | us / gyro sample | us / event | peak RSS MB |")
    print("|---|---|---|---|---|---|---|---|")
    for name, dur in (("handheld-outdoor", 600.0), ("pocket-indoor", 3600.0)):
        rec = simulate_scenario(name, seed=0, duration_s=dur)
        p = FilterParams()
        t0 = time.perf_counter()
        inp = prepare(rec, p)
        t_prep = time.perf_counter() - t0
        from filter.kernel import run_numba

        run_numba(inp, p)  # warm (compiled/cached)
        t0 = time.perf_counter()
        out = run_numba(inp, p)
        t_k = time.perf_counter() - t0
        n_g = len(rec.gyro)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"| {name} {dur / 60:.0f} min @200 Hz | {n_g} | {len(inp.kind)} | {t_prep:.2f} | {t_k:.3f} | "
              f"{1e6 * t_k / n_g:.2f} | {1e6 * t_k / len(inp.kind):.2f} | {rss:.0f} |")
        assert len(out.t_ns) > 0
    rec = simulate_scenario("handheld-outdoor", seed=0, duration_s=20.0)
    inp = prepare(rec, FilterParams())
    t0 = time.perf_counter()
    run_python(inp, FilterParams(kernel="python"))
    t_py = time.perf_counter() - t0
    print(f"| numpy reference, 20 s | {len(rec.gyro)} | {len(inp.kind)} | – | {t_py:.2f} | "
          f"{1e6 * t_py / len(rec.gyro):.0f} | {1e6 * t_py / len(inp.kind):.0f} | – |")


def score(rec, tr) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Convergence time (s; |error| < 0.1 deg/s on every axis from then on), RMS after it (deg/s), rms(err/sigma)
    after it, RMS over every epoch after 50 s (deg/s)."""
    tb = tr.table
    t = (tb[T_NS].to_numpy() - rec.t0_ns) * 1e-9
    err = tb[list(BIAS)].to_numpy() - rec.truth.gyro_bias.interp(tb[T_NS].to_numpy())
    sig = tb[list(SIGMA)].to_numpy()
    bad = np.flatnonzero((np.abs(err) >= math.radians(0.1)).any(axis=1))
    i0 = 0 if bad.size == 0 else bad[-1] + 1
    m50 = t >= 50.0
    rms50 = np.degrees(np.sqrt((err[m50] ** 2).mean(0)))
    if i0 >= len(t):
        return math.inf, np.full(3, np.nan), np.full(3, np.nan), rms50
    e = err[i0:]
    return float(t[i0]), np.degrees(np.sqrt((e**2).mean(0))), np.sqrt(((e / sig[i0:]) ** 2).mean(0)), rms50


def sim_table(seeds: list[int]) -> None:
    from imu.sim import simulate_scenario

    print("| scenario | seed | converged s | RMS after conv x/y/z deg/s | rms(err/σ) x/y/z | RMS after 50 s x/y/z |")
    print("|---|---|---|---|---|---|")
    for env in ("outdoor", "indoor"):
        for mode in MODES:
            for seed in seeds:
                name = f"{mode}-{env}"
                rec = simulate_scenario(name, seed=seed)
                tr = run(rec)
                conv, rms, hon, rms50 = score(rec, tr)
                f = lambda v: "/".join(f"{x:.3f}" for x in v)  # noqa: E731
                g = lambda v: "/".join(f"{x:.2f}" for x in v)  # noqa: E731
                print(f"| {name} | {seed} | {conv:.0f} | {f(rms)} | {g(hon)} | {f(rms50)} |", flush=True)


def tyrex_table() -> None:
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    print("| walk | final error x/y/z deg/s | final σ x/y/z | mocap half-spread | mag updates | notes |")
    print("|---|---|---|---|---|---|")
    errs = []
    for seq in sorted(TYREX.glob("Thibaud_*")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = read_tyrex(seq)
        ref, half = mocap_bias(seq)
        tr = run(rec)
        e = np.degrees(tr.final_bias - ref)
        if "Running" not in seq.name:
            errs.append(e)
        f = lambda v: "/".join(f"{x:+.2f}" for x in v)  # noqa: E731
        print(f"| {seq.name.replace('Thibaud_Nexus5_', '')} | {f(e)} | {f(np.degrees(tr.final_sigma))} | "
              f"{f(np.degrees(half))} | {tr.diagnostics['updates']['mag']} | "
              f"{'; '.join(n for n in tr.diagnostics['notes'] if 'time offsets' in n)} |", flush=True)
    a = np.array(errs)
    print(f"\nnon-running walks: RMS {'/'.join(f'{x:.2f}' for x in np.sqrt((a**2).mean(0)))} deg/s, "
          f"max |err| {'/'.join(f'{x:.2f}' for x in np.abs(a).max(0))}, "
          f"within 0.3 deg/s on all axes: {int((np.abs(a) <= 0.3).all(axis=1).sum())} of {len(a)}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", nargs="?", default="all", choices=["speed", "sim", "tyrex", "all"])
    ap.add_argument("--seeds", default="0")
    a = ap.parse_args()
    print(f"machine: {machine()}\n")
    if a.what in ("speed", "all"):
        speed()
        print()
    if a.what in ("sim", "all"):
        sim_table([int(s) for s in a.seeds.split(",")])
        print()
    if a.what in ("tyrex", "all"):
        tyrex_table()


if __name__ == "__main__":
    main()
