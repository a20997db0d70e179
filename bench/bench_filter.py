"""Filter bench: speed of the compiled event loop, of the same loop uncompiled and of the streaming class; accuracy
on simulated walks and real Nexus 5 walks. Prints markdown tables (recorded in bench/RESULTS.md, section
"Filter (filter/)").

    .venv/bin/python bench/bench_filter.py [speed|sim|tyrex|all] [--seeds 0,1] [--set name=value ...]
    .venv/bin/python bench/bench_filter.py windows [--walk Dist_Swinging] [--windows 0.9,1,1.1,1.2,1.3]

``--set`` overrides a FilterParams field, or a value of the coefficient record (:mod:`filter.coeffs`, e.g.
``--set mag_shrink_min_fill=300``), for every run; the sim and
tyrex tables end with a summary line (runs meeting the brief's convergence/RMS targets, σ honesty).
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

from filter import FilterParams, GyroCalibrationEKF, run
from filter.coeffs import Coefficients, coefficients
from filter.kernel import run_python
from filter.run import FilterInputs, prepare
from imu.columns import BIAS, SIGMA, T_NS

#: FilterParams overrides from ``--set`` (the bench's settings for every run)
PARAMS: dict[str, object] = {}
#: coefficient-record overrides from ``--set`` (names of :class:`filter.coeffs.Coefficients` only)
COEFFS: dict[str, object] = {}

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

    print("| log | gyro samples | events | prepare s | kernel s (wall) | kernel CPU s | CPU us / gyro sample | "
          "CPU us / event | peak RSS MB |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, dur in (("handheld-outdoor", 600.0), ("pocket-indoor", 3600.0)):
        rec = simulate_scenario(name, seed=0, duration_s=dur)
        p = params()
        t0 = time.perf_counter()
        inp = prepare(rec, p)
        t_prep = time.perf_counter() - t0
        from filter.kernel import run_numba

        run_numba(inp, p, coeffs())  # warm (compiled/cached)
        t0, c0 = time.perf_counter(), time.process_time()
        out = run_numba(inp, p, coeffs())
        t_k, c_k = time.perf_counter() - t0, time.process_time() - c0  # CPU time: robust to a shared core
        n_g = len(rec.gyro)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"| {name} {dur / 60:.0f} min @200 Hz | {n_g} | {len(inp.kind)} | {t_prep:.2f} | {t_k:.3f} | "
              f"{c_k:.3f} | {1e6 * c_k / n_g:.2f} | {1e6 * c_k / len(inp.kind):.2f} | {rss:.0f} |")
        assert len(out.t_ns) > 0
    rec = simulate_scenario("handheld-outdoor", seed=0, duration_s=20.0)
    inp = prepare(rec, params())
    t0, c0 = time.perf_counter(), time.process_time()
    run_python(inp, FilterParams(**{**PARAMS, "kernel": "python"}), coeffs())  # type: ignore[arg-type]
    t_py, c_py = time.perf_counter() - t0, time.process_time() - c0
    print(f"| uncompiled event loop (kernel='python'), 20 s | {len(rec.gyro)} | {len(inp.kind)} | – | {t_py:.2f} | "
          f"{c_py:.2f} | {1e6 * c_py / len(rec.gyro):.0f} | {1e6 * c_py / len(inp.kind):.0f} | – |")
    for _ in range(2):  # the first pass compiles (or loads) the event functions' Python entry points
        t0, c0 = time.perf_counter(), time.process_time()
        streaming(inp)
        t_s, c_s = time.perf_counter() - t0, time.process_time() - c0
    print(f"| streaming class, one call per sample, 20 s | {len(rec.gyro)} | {len(inp.kind)} | – | {t_s:.2f} | "
          f"{c_s:.2f} | {1e6 * c_s / len(rec.gyro):.1f} | {1e6 * c_s / len(inp.kind):.1f} | – |")


def streaming(inp: FilterInputs) -> GyroCalibrationEKF:
    """Feed the prepared samples to the streaming class one by one (the detectors' flags given)."""
    ekf = GyroCalibrationEKF(params(), inp.t0_ns, gravity=inp.gravity, gyro_rate_hz=inp.gyro_rate_hz,
                             coeffs=coeffs())
    for k, i in zip(inp.kind.tolist(), inp.index.tolist()):
        if k == 0:
            ekf.step_gyro(int(inp.t_gyro_ns[i]), inp.gyro[i], bool(inp.quasi_static[i]))
        elif k == 1:
            ekf.step_accel(int(inp.t_accel_ns[i]), inp.accel[i], bool(inp.accel_saturated[i]))
        else:
            ekf.step_mag(int(inp.t_mag_ns[i]), inp.mag[i], int(inp.qsmf_id[i]))
    return ekf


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


def tau_int(z: np.ndarray) -> float:
    """Integrated autocorrelation time (samples) of a series: 1 + 2 Σ ρ(k) up to the first ρ(k) ≤ 0."""
    n = len(z)
    f = np.fft.rfft(z, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    if not ac[0] > 0:
        return 1.0
    ac = ac / ac[0]
    nonpos = np.flatnonzero(ac[1:] <= 0)
    k = n - 1 if nonpos.size == 0 else int(nonpos[0])
    return float(1.0 + 2.0 * ac[1:k + 1].sum())


def honesty_stats(rec, tr, t_conv: float) -> tuple[np.ndarray, np.ndarray, int, float]:
    """z = err/σ per axis after convergence -> (Σ z² (3,), count of |z| < 2 (3,), epochs, probability that a
    calibrated filter with the same error correlation lands all three axes' rms(err/σ) in 0.5–1.5). The last
    uses N_eff = epochs / integrated autocorrelation time of z and rms² ~ χ²(N_eff) / N_eff per axis."""
    from scipy import stats

    tb = tr.table
    t = (tb[T_NS].to_numpy() - rec.t0_ns) * 1e-9
    err = tb[list(BIAS)].to_numpy() - rec.truth.gyro_bias.interp(tb[T_NS].to_numpy())
    z = (err / tb[list(SIGMA)].to_numpy())[t >= t_conv]
    p = 1.0
    for a in range(3):
        za = z[:, a]
        n_eff = len(za) / tau_int(za / np.sqrt(np.mean(za**2)))
        p *= float(stats.chi2.cdf(2.25 * n_eff, n_eff) - stats.chi2.cdf(0.25 * n_eff, n_eff))
    return (z**2).sum(0), (np.abs(z) < 2).sum(0), len(z), p


def params() -> FilterParams:
    return FilterParams(**PARAMS)  # type: ignore[arg-type]


def coeffs(**extra: object) -> Coefficients | None:
    """The coefficient record with the ``--set`` overrides (and ``extra``); None when there are none."""
    over = {**COEFFS, **extra}
    return coefficients(params())._replace(**over) if over else None  # type: ignore[arg-type]


def parse_set(items: list[str]) -> tuple[dict[str, object], dict[str, object]]:
    """``name=value`` strings -> (FilterParams overrides, coefficient-record overrides), each value typed by the
    default (bool/int/float/str)."""
    defaults = FilterParams()
    record = coefficients(defaults)
    out: dict[str, object] = {}
    rec_out: dict[str, object] = {}
    for item in items:
        name, _, val = item.partition("=")
        if hasattr(defaults, name):
            cur, dest = getattr(defaults, name), out
        elif name in record._fields:
            cur, dest = getattr(record, name), rec_out
        else:
            raise SystemExit(f"--set {item!r}: {name!r} is neither a FilterParams field nor a filter.coeffs value")
        if isinstance(cur, bool):
            dest[name] = val.lower() in ("1", "true", "yes", "on")
        elif isinstance(cur, int):
            dest[name] = int(val)
        elif isinstance(cur, float):
            dest[name] = float(val)
        else:
            dest[name] = val
    return out, rec_out


def sim_table(seeds: list[int]) -> None:
    from imu.sim import simulate_scenario

    print("| scenario | seed | converged s | RMS after conv x/y/z deg/s | rms(err/σ) x/y/z | RMS after 50 s x/y/z |")
    print("|---|---|---|---|---|---|")
    met = honest = 0
    hons, worst50 = [], []
    z2, in2, n_z, p_cal = np.zeros(3), np.zeros(3), 0, 0.0
    nis: dict[str, list[float]] = {"accel": [], "mag": []}
    for env in ("outdoor", "indoor"):
        for mode in MODES:
            for seed in seeds:
                name = f"{mode}-{env}"
                rec = simulate_scenario(name, seed=seed)
                tr = run(rec, params(), coeffs=coeffs())
                conv, rms, hon, rms50 = score(rec, tr)
                f = lambda v: "/".join(f"{x:.3f}" for x in v)  # noqa: E731
                g = lambda v: "/".join(f"{x:.2f}" for x in v)  # noqa: E731
                print(f"| {name} | {seed} | {conv:.0f} | {f(rms)} | {g(hon)} | {f(rms50)} |", flush=True)
                lim_t, lim_r = (50.0, 0.1) if env == "outdoor" else (100.0, 0.15)
                ok = conv <= lim_t and bool(np.all(rms <= lim_r))
                met += ok
                honest += ok and bool(np.all((hon >= 0.5) & (hon <= 1.5)))
                if ok:
                    a2, a_in, a_n, a_p = honesty_stats(rec, tr, conv)
                    z2, in2, n_z, p_cal = z2 + a2, in2 + a_in, n_z + a_n, p_cal + a_p
                if np.all(np.isfinite(hon)):
                    hons.extend(hon.tolist())
                worst50.append(float(np.max(rms50)))
                for k, v in tr.diagnostics.get("nis_mean", {}).items():
                    if k in nis:
                        nis[k].append(v)
    n = len(worst50)
    print(f"\nsims: {met} of {n} meet convergence + RMS after conv, {honest} of them with rms(err/σ) in 0.5–1.5 "
          f"on every axis; rms(err/σ) range {min(hons):.2f}–{max(hons):.2f}, median {np.median(hons):.2f}; "
          f"worst-axis RMS after 50 s: mean {np.mean(worst50):.3f}, max {np.max(worst50):.3f} deg/s; "
          f"median mean-NIS accel {np.median(nis['accel']):.2f} (3-D), mag {np.median(nis['mag']):.2f} "
          "(3-D)")
    print(f"σ honesty pooled over the {met} meeting runs' epochs after convergence: rms(err/σ) "
          f"{'/'.join(f'{x:.2f}' for x in np.sqrt(z2 / max(n_z, 1)))}, within 2σ "
          f"{'/'.join(f'{x:.3f}' for x in in2 / max(n_z, 1))} (calibrated: 1, 0.954); a calibrated filter with the "
          f"same error correlation would have {p_cal:.1f} of the {met} in 0.5–1.5 on every axis")


def tyrex_table() -> None:
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    print("| walk | final error x/y/z deg/s | final σ x/y/z | mocap half-spread | mag updates (joins/recaptures) "
          "| mean NIS accel/mag "
          "| notes |")
    print("|---|---|---|---|---|---|---|")
    errs, hons = [], []
    for seq in sorted(TYREX.glob("Thibaud_*")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = read_tyrex(seq)
        ref, half = mocap_bias(seq)
        tr = run(rec, params(), coeffs=coeffs())
        e = np.degrees(tr.final_bias - ref)
        if "Running" not in seq.name:
            errs.append(e)
            hons.append(e / np.degrees(tr.final_sigma))
        f = lambda v: "/".join(f"{x:+.2f}" for x in v)  # noqa: E731
        nis = tr.diagnostics.get("nis_mean", {})
        print(f"| {seq.name.replace('Thibaud_Nexus5_', '')} | {f(e)} | {f(np.degrees(tr.final_sigma))} | "
              f"{f(np.degrees(half))} | {tr.diagnostics['updates']['mag']} ({tr.diagnostics.get('mag_joins', 0)}/"
              f"{tr.diagnostics.get('mag_recaptures', 0)}) | "
              f"{nis.get('accel', math.nan):.2f}/{nis.get('mag', math.nan):.2f} | "
              f"{'; '.join(n for n in tr.diagnostics['notes'] if 'time offsets' in n)} |", flush=True)
    a = np.array(errs)
    print(f"\nnon-running walks: RMS {'/'.join(f'{x:.2f}' for x in np.sqrt((a**2).mean(0)))} deg/s, "
          f"max |err| {'/'.join(f'{x:.2f}' for x in np.abs(a).max(0))}, "
          f"within 0.3 deg/s on all axes: {int((np.abs(a) <= 0.3).all(axis=1).sum())} of {len(a)}, "
          f"all-axis RMS {np.sqrt((a**2).mean()):.2f}, "
          f"rms(err/σ) {'/'.join(f'{x:.1f}' for x in np.sqrt((np.array(hons)**2).mean(0)))}")


def window_table(walk: str, windows: list[float]) -> None:
    """How much one tyrex walk's result hinges on ``accel_window_s`` (bench/RESULTS.md Filter "Session 6b"): the
    bias error against the mocap reference at 40 / 60 / 90 s and at the end for each window (on top of ``--set``),
    then the range of the final error per axis over the windows."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    seq = next((s for s in sorted(TYREX.glob("Thibaud_*")) if s.name.endswith(walk)), None)
    if seq is None:
        raise SystemExit(f"--walk {walk!r}: no tyrex walk {TYREX}/Thibaud_*{walk}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = read_tyrex(seq)
    ref, _ = mocap_bias(seq)
    print(f"{seq.name}: error vs the mocap reference, deg/s\n")
    print("| accel_window_s | x at 40 / 60 / 90 s | final x/y/z | final σ x/y/z | accel updates |")
    print("|---|---|---|---|---|")
    finals = []
    for w in windows:
        tr = run(rec, params(), coeffs=coeffs(accel_window_s=w))
        tb = tr.table
        t = (tb[T_NS].to_numpy() - rec.t0_ns) * 1e-9
        err = np.degrees(tb[list(BIAS)].to_numpy() - ref)
        at = [min(int(np.searchsorted(t, k)), len(t) - 1) for k in (40.0, 60.0, 90.0)]
        e = np.degrees(tr.final_bias - ref)
        finals.append(e)
        f = lambda v: "/".join(f"{x:+.2f}" for x in v)  # noqa: E731
        print(f"| {w:g} | {' / '.join(f'{err[i, 0]:+.2f}' for i in at)} | {f(e)} | "
              f"{f(np.degrees(tr.final_sigma))} | {tr.diagnostics['updates']['accel']} |", flush=True)
    a = np.array(finals)
    print(f"\nfinal error range over the {len(a)} windows x/y/z: "
          f"{'/'.join(f'{lo:+.2f}…{hi:+.2f}' for lo, hi in zip(a.min(0), a.max(0)))} deg/s; "
          f"within 0.3 on every axis: {int((np.abs(a) <= 0.3).all(axis=1).sum())} of {len(a)}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", nargs="?", default="all", choices=["speed", "sim", "tyrex", "windows", "all"])
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--set", action="append", default=[], help="FilterParams override name=value")
    ap.add_argument("--walk", default="Dist_Swinging", help="windows: the tyrex walk (name suffix)")
    ap.add_argument("--windows", default="0.9,1,1.1,1.2,1.3", help="windows: accel_window_s values, s")
    a = ap.parse_args()
    over, rec_over = parse_set(a.set)
    PARAMS.update(over)
    COEFFS.update(rec_over)
    print(f"machine: {machine()}; overrides: {({**PARAMS, **COEFFS}) or 'none'}\n")
    if a.what in ("speed", "all"):
        speed()
        print()
    if a.what in ("sim", "all"):
        sim_table([int(s) for s in a.seeds.split(",")])
        print()
    if a.what in ("tyrex", "all"):
        tyrex_table()
    if a.what == "windows":
        window_table(a.walk, [float(w) for w in a.windows.split(",")])


if __name__ == "__main__":
    main()
