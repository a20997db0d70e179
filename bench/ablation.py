"""Smoother accuracy tables: the 12 paper-protocol scenarios (default settings) and the ablation (each
constraint kind removed) on simulated and real (tyrex Nexus 5) walks. Prints markdown tables.

    .venv/bin/python bench/ablation.py sweep [--seeds 0] [--params JSON]   # 12 scenarios, RMS per axis + coverage
    .venv/bin/python bench/ablation.py real [--tyrex DIR] [--params JSON]  # tyrex walks vs the mocap bias
    .venv/bin/python bench/ablation.py ablation [--tyrex DIR]              # constraint kinds removed, sim + real
    .venv/bin/python bench/ablation.py mocap [--tyrex DIR]                 # how rate-dependent the mocap bias is
    .venv/bin/python bench/ablation.py oracle NAME:SEED ... [--params JSON] # one simulator error removed at a time
    .venv/bin/python bench/ablation.py samples [--params JSON]              # the bundled data/*.mcap vs truth
    .venv/bin/python bench/ablation.py velstat [--seeds 0] [--tyrex DIR]    # travel-direction correlation vs truth
    .venv/bin/python bench/ablation.py mistest [--seeds 0] [--tyrex DIR] [--params JSON]  # misalignment test stats
    .venv/bin/python bench/ablation.py profile [--seeds 0] [--train 1 2]     # 12 scenarios with a device profile

``--params`` is a JSON object of SmootherParams changes, e.g. '{"keyframe_hz": 2.0}'; the key "without" takes a
list of model parts to leave out (``smoother.params.MODEL_PARTS``), e.g. '{"without": ["gyro_scale"]}'.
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

from imu.sim.profiles import DeviceProfile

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
    "no gravity": {"without": ["gravity"]},
    "no mag": {"without": ["mag"]},
    "no pseudo-position": {"without": ["pseudo_position"]},
    "no velocity prior": {"without": ["velocity"]},
    "no zero-rate": {"without": ["zero_rate"]},
}
DEFAULT_TYREX = Path(__file__).resolve().parents[1].parent / "shared/data/real/tyrex-smartphone-attitude"


def _params(changes: dict[str, object]) -> object:
    """SmootherParams with ``changes`` (JSON values; "without": model parts to leave out, "model_parts": a list)."""
    from smoother import SmootherParams
    from smoother.params import MODEL_PARTS

    ch = dict(changes)
    if "without" in ch:
        ch["model_parts"] = MODEL_PARTS - set(ch.pop("without"))  # type: ignore[call-overload]
    elif isinstance(ch.get("model_parts"), list):
        ch["model_parts"] = frozenset(ch["model_parts"])  # type: ignore[arg-type]
    return dataclasses.replace(SmootherParams(), **ch)  # type: ignore[arg-type]


def _sim_run(name: str, seed: int, params: object) -> dict[str, object]:
    """One simulated scenario: RMS error (3,) deg/s, 2σ coverage (3,), rms(err/σ) (3,), gyro-matrix error
    (max |E_est − E_true| over the diagonal and over the off-diagonals, %), status, time."""
    from imu.sim import simulate_scenario
    from smoother import smooth

    rec = simulate_scenario(name, seed=seed)
    t0 = time.perf_counter()
    ref = smooth(rec, params)  # type: ignore[arg-type]
    el = time.perf_counter() - t0
    err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)  # type: ignore[union-attr]
    rms = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
    cov = np.mean(np.abs(err) <= 2 * ref.sigma, axis=0)
    zr = np.sqrt(np.mean((err / ref.sigma) ** 2, axis=0))
    c2 = float(ref.diagnostics.get("chi2_per_dof", np.nan))
    assert rec.truth is not None and rec.truth.gyro_scale is not None
    m_true = np.diag(1.0 + rec.truth.gyro_scale) @ np.reshape(rec.meta.extra["gyro_misalignment"], (3, 3))
    m_est = np.asarray(ref.diagnostics.get("gyro_matrix", np.eye(3)))
    dm = 100 * np.abs(m_est - m_true)
    off = ~np.eye(3, dtype=bool)
    s_est = np.diag(m_est) - 1.0
    return {
        "dS": ", ".join(f"{100 * v:+.2f}" for v in s_est - np.diag(m_true) + 1.0),
        "rms": rms,
        "cov": cov,
        "z": zr,
        "status": ref.status,
        "time": el,
        "dE": (dm[~off].max(), dm[off].max()),
        "chi2": c2,
        # what the coverage would be with the sigma scaled by the variance of unit weight sqrt(chi2/dof)
        "cov_s0": np.mean(np.abs(err) <= 2 * ref.sigma * np.sqrt(c2), axis=0),
        "travel": _travel_txt(ref),
    }


def _travel_txt(ref: object) -> str:
    """The travel-direction correlation time (s) and the horizontal velocity factor used."""
    d = ref.diagnostics  # type: ignore[attr-defined]
    t = d.get("travel_direction", {}).get("integral_s", float("nan"))
    return f"{t:.1f}, {d.get('velocity_horizontal_factor', float('nan')):g}"


def _sim_errors(name: str, seed: int, params: object) -> tuple[np.ndarray, np.ndarray, str, float]:
    r = _sim_run(name, seed, params)
    return r["rms"], r["cov"], r["status"], r["time"]  # type: ignore[return-value]


def _tyrex_errors(seq: Path, params: object) -> np.ndarray:
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias
    from smoother import smooth

    rec = read_tyrex(seq)
    b, _ = mocap_bias(seq)
    ref = smooth(rec, params)  # type: ignore[arg-type]
    return np.degrees(ref.bias.mean(axis=0) - b)


def sweep(seeds: list[int], changes: dict[str, object]) -> None:
    p = _params(changes)
    print(
        "| scenario | seed | RMS x | RMS y | RMS z (deg/s) | abs err <= 2σ: x | y | z | rms(err/σ) x, y, z "
        "| max matrix error diag, off (%) | χ²/dof | 2σ cover with σ·√(χ²/dof) | status | time (s) "
        "| travel-direction time (s), horizontal factor |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    allr = []
    covs = []
    zs = []
    c0s: list[np.ndarray] = []
    for env in ENVS:
        for mode in MODES:
            for seed in seeds:
                name = f"{mode}-{env}"
                r = _sim_run(name, seed, p)
                rms, cov, z, dE = r["rms"], r["cov"], r["z"], r["dE"]
                allr.append(rms)
                covs.append(cov)
                zs.append(z)
                c0 = np.asarray(r["cov_s0"])
                c0s.append(c0)
                print(
                    f"| {name} | {seed} | {rms[0]:.4f} | {rms[1]:.4f} | {rms[2]:.4f} | {cov[0]:.2f} | {cov[1]:.2f} "  # type: ignore[index]
                    f"| {cov[2]:.2f} | {z[0]:.2f}, {z[1]:.2f}, {z[2]:.2f} | {dE[0]:.2f}, {dE[1]:.2f} "  # type: ignore[index]
                    f"| {r['chi2']:.3f} | {c0[0]:.2f}, {c0[1]:.2f}, {c0[2]:.2f} "
                    f"| {r['status']} | {r['time']:.1f} | {r['travel']} |",
                    flush=True,
                )
    a = np.array(allr)
    c = np.array(covs)
    zz = np.array(zs)
    print(
        f"| **median** | | {np.median(a[:, 0]):.4f} | {np.median(a[:, 1]):.4f} | {np.median(a[:, 2]):.4f} | "
        f"{c[:, 0].mean():.2f} (mean) | {c[:, 1].mean():.2f} | {c[:, 2].mean():.2f} | "
        f"{np.median(zz[:, 0]):.2f}, {np.median(zz[:, 1]):.2f}, {np.median(zz[:, 2]):.2f} | | | "
        f"{', '.join(f'{v:.2f}' for v in np.mean(c0s, axis=0))} (mean) | | |"
    )
    print(
        f"\n{int((a.max(axis=1) <= 0.02).sum())} of {len(a)} meet 0.02 deg/s on every axis; worst {a.max():.4f}; "
        f"mean RMS {a.mean():.4f}; 2σ coverage over all epochs and axes {c.mean():.3f}"
    )


def real(tyrex: Path, changes: dict[str, object]) -> None:
    """Mean-bias error vs the mocap-derived bias on every tyrex walk."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias
    from smoother import smooth

    p = _params(changes)
    seqs = sorted(d for d in (tyrex / "android").iterdir() if d.name.startswith("Thibaud"))
    print(
        "| walk | status | err x | err y | err z (deg/s) | mean σ x, y, z | gyro scale (%) | off-diagonals "
        "xy, xz, yx, yz, zx, zy (%) | χ²/dof | time (s) | travel-direction time (s), horizontal factor |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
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
        mis = ref.gyro_misalignment
        mt = "—" if mis is None else ", ".join(f"{100 * mis[i, j]:.2f}" for i in range(3) for j in range(3) if i != j)
        c2 = float(ref.diagnostics.get("chi2_per_dof", np.nan))
        print(
            f"| {seq.name.replace('Thibaud_Nexus5_', '')} | {ref.status} | {e[0]:.3f} | {e[1]:.3f} | {e[2]:.3f} | "
            f"{sg[0]:.3f}, {sg[1]:.3f}, {sg[2]:.3f} | {sc} | {mt} | {c2:.3f} | {el:.1f} | {_travel_txt(ref)} |",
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


def mocap(tyrex: Path) -> None:
    """Sensitivity of the mocap-derived reference bias to the phone's rate errors: per mocap interval
    r_k = mean raw gyro − ω_mocap (frame b); the reference is median(r); a robust least-squares fit
    r = G ω + b with a full G (scale, cross-axis, mocap-to-IMU frame rotation) gives a bias free of the
    rate-correlated part. Large differences mean the median reference carries G × the walk's rates."""
    from imu.io import read_tyrex
    from imu.io.tyrex import MOCAP_HZ, mocap_bias, mocap_truth
    from imu.rotations import log_so3

    seqs = sorted(d for d in (tyrex / "android").iterdir() if d.name.startswith("Thibaud"))
    print(
        "| walk | median reference x, y, z (deg/s) | LS fit r = G ω + b: b − median x, y, z | G − I (%) row-major "
        "| mean ω x, y, z (deg/s) |"
    )
    print("|---|---|---|---|---|")
    for seq in seqs:
        mt = mocap_truth(seq)
        if mt is None:
            continue
        rec = read_tyrex(seq, truth=False)
        t = mt.t_ns
        step = np.diff(t)
        k = np.flatnonzero(np.abs(step - 1e9 / MOCAP_HZ) < 0.25e9 / MOCAP_HZ)  # consecutive valid frames
        w = log_so3(np.einsum("kji,kjl->kil", mt.R_nb[k], mt.R_nb[k + 1])) * (1e9 / step[k])[:, None]
        keep = np.linalg.norm(w, axis=1) <= 15.0
        k, w = k[keep], w[keep]
        tg = rec.gyro.t_ns
        a = np.searchsorted(tg, t[k], side="left")
        b = np.searchsorted(tg, t[k + 1], side="left")
        use = b > a
        cs = np.vstack([np.zeros((1, 3)), np.cumsum(rec.gyro.values, axis=0)])
        avg = (cs[b[use]] - cs[a[use]]) / (b - a)[use, None]
        w = w[use]
        r = avg - w
        med, _ = mocap_bias(seq)
        X = np.c_[w, np.ones(len(w))]
        ok = np.ones(len(r), bool)
        for _ in range(5):
            sol, *_ = np.linalg.lstsq(X[ok], r[ok], rcond=None)
            res = r - X @ sol
            mad = 1.4826 * np.median(np.abs(res - np.median(res, axis=0)), axis=0)
            ok = (np.abs(res) <= 3 * mad).all(axis=1)
        d = np.degrees(sol[3] - med)
        G = 100 * sol[:3].T
        print(
            f"| {seq.name.replace('Thibaud_Nexus5_', '')} | "
            + ", ".join(f"{v:.3f}" for v in np.degrees(med))
            + " | "
            + ", ".join(f"{v:+.3f}" for v in d)
            + " | "
            + ", ".join(f"{v:.1f}" for v in G.ravel())
            + " | "
            + ", ".join(f"{v:.1f}" for v in np.degrees(w.mean(axis=0)))
            + " |",
            flush=True,
        )


# Simulator error sources removed one at a time (DeviceProfile or its SensorModel fields set to "none"; every random
# draw of the simulator is kept, so only that error changes). "perfect gyro" removes scale + misalignment together.
ORACLES: dict[str, dict[str, object]] = {
    "as simulated": {},
    "no gyro scale": {"gyro_scale_range": (0.0, 0.0)},
    "no gyro misalignment": {"gyro_misalignment": 1e-12},
    "perfect gyro matrix": {"gyro_scale_range": (0.0, 0.0), "gyro_misalignment": 1e-12},
    "no gyro temp drift": {"gyro_temp_coeff_max": 0.0},
    "no gyro noise": {"gyro_noise_density": 0.0, "gyro_lsb": 0.0},
    "no accel errors": {
        "accel_scale_range": (0.0, 0.0),
        "accel_misalignment": 1e-12,
        "accel_bias_rw": 0.0,
        "accel_temp_coeff_max": 0.0,
        "accel_noise_density": 0.0,
        "accel_lsb": 0.0,
    },
    "no mag noise": {"mag_noise_uT": 0.0, "mag_lsb": 0.0},
    "no jitter": {"jitter_s": 1e-15},
}
ORACLES["no sensor errors"] = {k: v for ch in list(ORACLES.values())[1:] for k, v in ch.items()} | {"gyro_bias_rw": 0.0}


def _changed(profile: DeviceProfile, changes: dict[str, object]) -> DeviceProfile:
    """``profile`` with ``changes`` applied to its own fields or to its physical sensor's (``profile.sensor``)."""
    sensor_keys = {f.name for f in dataclasses.fields(profile.sensor)}
    sensor = dataclasses.replace(profile.sensor, **{k: v for k, v in changes.items() if k in sensor_keys})  # type: ignore[arg-type]
    rest = {k: v for k, v in changes.items() if k not in sensor_keys}
    return dataclasses.replace(profile, sensor=sensor, **rest)  # type: ignore[arg-type]


def oracle(cases: list[str], changes: dict[str, object], only: list[str] | None = None) -> None:
    """For each NAME:SEED, the smoother's RMS error with one simulator error source removed (``ORACLES``)."""
    import importlib

    from imu.sim.profiles import get_profile

    simmod = importlib.import_module("imu.sim.simulate")  # the module (imu.sim re-exports a function of that name)
    p = _params(changes)
    print(
        "| case | sim change | RMS x, y, z (deg/s) | 2σ cover x, y, z | rms(err/σ) x, y, z | est. scale − truth (%) "
        "| status | time (s) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for case in cases:
        name, seed = case.rsplit(":", 1)
        for label, ch in ORACLES.items():
            if only and label not in only and label != "as simulated":
                continue
            setattr(simmod, "get_profile", lambda n, ch=ch: _changed(get_profile(n), ch))  # noqa: B010
            try:
                r = _sim_run(name, int(seed), p)
            finally:
                setattr(simmod, "get_profile", get_profile)  # noqa: B010
            rms, cov = np.asarray(r["rms"]), np.asarray(r["cov"])
            print(
                f"| {name} {seed} | {label} | {', '.join(f'{v:.4f}' for v in rms)} | "
                f"{', '.join(f'{v:.2f}' for v in cov)} | {', '.join(f'{v:.2f}' for v in np.asarray(r['z']))} | "
                f"{r['dS']} | {r['status']} | {r['time']:.1f} |",
                flush=True,
            )


def _grid_velocity(t_ns: np.ndarray, p_n: np.ndarray, step_s: float = 0.5) -> np.ndarray:
    """Horizontal velocity (M, 2) m/s on a grid of ``step_s`` from positions (central differences)."""
    t = (t_ns - t_ns[0]) * 1e-9
    g = np.arange(0.5 * step_s, t[-1] - 0.5 * step_s, step_s)
    pa = np.column_stack([np.interp(g - 0.5 * step_s, t, p_n[:, j]) for j in range(2)])
    pb = np.column_stack([np.interp(g + 0.5 * step_s, t, p_n[:, j]) for j in range(2)])
    return (pb - pa) / step_s


def velstat(tyrex: Path, seeds: list[int]) -> None:
    """The travel-direction correlation time (smoother.velocity) from the truth attitude and from the smoother's
    stage 1, against the truth velocity's non-centred autocorrelation times (horizontal), sims and tyrex walks."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_truth
    from imu.rotations import quat_to_dcm
    from imu.sim import simulate_scenario
    from smoother import smooth
    from smoother.kinematics import stride_period
    from smoother.velocity import autocorrelation_times, travel_direction_correlation

    print(
        "| log | truth velocity: mean speed, abs(mean v) (m/s) | 1/e, integral (s) | direction from truth attitude:"
        " 1/e, integral (s) | from stage 1: 1/e, integral (s), axis, straightness |"
    )
    print("|---|---|---|---|---|")

    def row(name: str, rec: object, t_ns: np.ndarray, p_n: np.ndarray, R_true: np.ndarray) -> None:
        v = _grid_velocity(t_ns, p_n)
        vs = autocorrelation_times(v, 0.5)
        t_s = (rec.gyro.t_ns - rec.gyro.t_ns[0]) * 1e-9  # type: ignore[attr-defined]
        stride, _ = stride_period(t_s, rec.accel.interp(rec.gyro.t_ns))  # type: ignore[attr-defined]
        tt = (t_ns - t_ns[0]) * 1e-9
        ds = travel_direction_correlation(tt, R_true, stride)
        ref = smooth(rec)  # type: ignore[arg-type]
        e = ref.diagnostics["travel_direction"]
        print(
            f"| {name} | {np.mean(np.linalg.norm(v, axis=1)):.2f}, {np.linalg.norm(v.mean(axis=0)):.2f} | "
            f"{vs.efold_s:.1f}, {vs.integral_s:.1f} | {ds.efold_s:.1f}, {ds.integral_s:.1f} | "
            f"{e['efold_s']:.1f}, {e['integral_s']:.1f}, {e['axis']}, {e['straightness']:.2f} |",
            flush=True,
        )

    for env in ENVS:
        for mode in MODES:
            for seed in seeds:
                rec = simulate_scenario(f"{mode}-{env}", seed=seed)
                tr = rec.truth
                assert tr is not None and tr.position is not None and tr.attitude is not None
                row(f"{mode}-{env} {seed}", rec, tr.position.t_ns, tr.position.values, quat_to_dcm(tr.attitude.values))
    seqs = sorted(d for d in (tyrex / "android").iterdir() if d.name.startswith("Thibaud"))
    for seq in seqs:
        mt = mocap_truth(seq)
        if mt is None:
            continue
        rec = read_tyrex(seq)
        row(seq.name.replace("Thibaud_Nexus5_", ""), rec, mt.t_ns, mt.p_n_m, mt.R_nb)


def mistest(tyrex: Path, seeds: list[int], changes: dict[str, object], threshold: float | None = None) -> None:
    """The misalignment test on every simulated and tyrex walk: the Wald statistic W (scaled by the symmetric
    model's χ²/dof), the split-half factor f (computed only where W passes the threshold; ``--threshold 1e-9``
    gets it on every log), W / f², the estimate and its sigma, and the error of both models (sims: RMS vs truth
    per axis; tyrex: mean-bias error vs the mocap bias, deg/s), so any threshold can be read off (the one-step
    screen, ``smoother.gyro_model.WALD_SCREEN``, is off here)."""
    import smoother.gyro_model as gyro_model
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias
    from imu.sim import simulate_scenario
    from smoother import smooth

    # the loop on every log (no one-step screen): both models' errors and W are then always there
    gyro_model.WALD_SCREEN = 0.0  # type: ignore[misc]
    if threshold is not None:
        gyro_model.WALD_THRESHOLD = threshold  # type: ignore[misc]
    p = _params(changes)
    print(
        "| log | Wald W | split f | W / f² | χ²/dof off, sym | m̂ xy, xz, yz (%) | σ (%) | off: err x, y, z (deg/s) "
        "| symmetric: err x, y, z | chosen | time (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")

    def row(name: str, ref: object, err_of: object) -> None:
        t = ref.diagnostics["gyro_misalignment_test"]  # type: ignore[attr-defined]
        alt = np.asarray(t.get("unchosen_bias_rad_s", ref.bias))  # type: ignore[attr-defined]
        e_ch, e_alt = err_of(ref.bias), err_of(alt)  # type: ignore[attr-defined, operator]
        e_off, e_sym = (e_ch, e_alt) if t["chosen"] == "off" else (e_alt, e_ch)
        print(
            f"| {name} | {t.get('wald', float('nan')):.1f} | {t.get('split_factor', float('nan')):.2f} | "
            f"{t.get('statistic', float('nan')):.1f} | "
            f"{t.get('chi2_per_dof_off', float('nan')):.3f}, {t.get('chi2_per_dof_symmetric', float('nan')):.3f} | "
            + ", ".join(f"{100 * v:+.2f}" for v in t.get("misalignment", [np.nan] * 3))
            + " | "
            + ", ".join(f"{100 * v:.2f}" for v in t.get("misalignment_sigma", [np.nan] * 3))
            + " | "
            + ", ".join(f"{v:.4f}" for v in e_off)
            + " | "
            + ", ".join(f"{v:.4f}" for v in e_sym)
            + f" | {t['chosen']} | {ref.diagnostics['timings_s']['total']:.1f} |",  # type: ignore[attr-defined]
            flush=True,
        )

    for env in ENVS:
        for mode in MODES:
            for seed in seeds:
                rec = simulate_scenario(f"{mode}-{env}", seed=seed)
                ref = smooth(rec, p)
                tb = rec.truth.gyro_bias.interp(ref.t_ns)  # type: ignore[union-attr]
                row(f"{mode}-{env} {seed}", ref, lambda b, tb=tb: np.degrees(np.sqrt(np.mean((b - tb) ** 2, axis=0))))
    if tyrex is not None and (tyrex / "android").exists():
        for seq in sorted(d for d in (tyrex / "android").iterdir() if d.name.startswith("Thibaud")):
            rec = read_tyrex(seq)
            mb, _ = mocap_bias(seq)
            ref = smooth(rec, p)
            row(seq.name.replace("Thibaud_Nexus5_", ""), ref, lambda b, mb=mb: np.degrees(b.mean(axis=0) - mb))


def samples(changes: dict[str, object]) -> None:
    """The bundled sample logs (``data/*.mcap``, simulated with truth): RMS error per axis (deg/s)."""
    from imu.io import read
    from smoother import smooth

    p = _params(changes)
    print(
        "| sample | RMS x, y, z (deg/s) | 2σ cover x, y, z | median σ x, y, z (deg/s) | rms(err/σ) x, y, z | status "
        "| travel-direction time (s), horizontal factor |"
    )
    print("|---|---|---|---|---|---|---|")
    for f in sorted((Path(__file__).resolve().parents[1] / "data").glob("*.mcap")):
        rec = read(f)
        ref = smooth(rec, p)
        assert rec.truth is not None and rec.truth.gyro_bias is not None
        err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)
        rms = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
        cov = np.mean(np.abs(err) <= 2 * ref.sigma, axis=0)
        med = np.degrees(np.median(ref.sigma, axis=0))
        zr = np.sqrt(np.mean((err / ref.sigma) ** 2, axis=0))
        print(
            f"| {f.name} | {', '.join(f'{v:.4f}' for v in rms)} | {', '.join(f'{v:.2f}' for v in cov)} | "
            f"{', '.join(f'{v:.4f}' for v in med)} | {', '.join(f'{v:.2f}' for v in zr)} | "
            f"{ref.status} | {_travel_txt(ref)} |",
            flush=True,
        )


def ablation(tyrex: Path | None) -> None:
    seqs = []
    if tyrex is not None and (tyrex / "android").exists():
        seqs = sorted(d for d in (tyrex / "android").iterdir() if d.name.startswith("Thibaud"))
    print(
        "| configuration | sim: mean RMS x, y, z (deg/s) | sim: worst axis RMS | real non-running: RMS of mean "
        "error x, y, z (deg/s) | real running: x, y, z |"
    )
    print("|---|---|---|---|---|")
    for label, changes in CONFIGS.items():
        p = _params(changes)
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


#: The simulated device of ``profile``: its gyro scale-factor error, the same on every log (dimensionless).
PROFILE_SCALE = (0.02, -0.015, 0.01)


def profile(seeds: list[int], train: list[int]) -> None:
    """Device profiles on the 12 scenarios: every log recorded by one simulated device (gyro scale error
    :data:`PROFILE_SCALE` on every seed, :func:`imu.sim.with_gyro_scale`); per scenario a profile estimated
    (:func:`smoother.device.estimate_profile`) from the ``train`` seeds' default runs, and each of ``seeds``
    smoothed with the defaults and with ``SmootherParams(device=profile)``: RMS bias error, 2σ coverage, the
    log's scale error."""
    from imu.sim import simulate_scenario, with_gyro_scale
    from smoother import SmootherParams, smooth
    from smoother.device import estimate_profile

    s_dev = np.array(PROFILE_SCALE)
    print("| scenario | seed | profile scale error (%) ± 1σ | run | RMS x/y/z (deg/s) | 2σ cover x/y/z | "
          "log's scale error (%) | status |")
    print("|---|---|---|---|---|---|---|---|")
    worst: dict[str, list[float]] = {"defaults": [], "profile": []}
    for env in ENVS:
        for mode in MODES:
            name = f"{mode}-{env}"
            refs = [smooth(with_gyro_scale(simulate_scenario(name, seed=k), s_dev)) for k in train]
            try:
                prof = estimate_profile(refs, name=name)
            except Exception as err:  # a scenario whose training logs do not inform every axis
                print(f"| {name} | | no profile: {err} | | | | | |", flush=True)
                continue
            pe = ", ".join(f"{100 * (a - b):+.2f}" for a, b in zip(prof.gyro_scale, s_dev))
            ps = ", ".join(f"{100 * v:.2f}" for v in prof.gyro_scale_sigma)
            for seed in seeds:
                rec = with_gyro_scale(simulate_scenario(name, seed=seed), s_dev)
                for run, par in (("defaults", SmootherParams()), ("profile", SmootherParams(device=prof))):
                    ref = smooth(rec, par)
                    err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)  # type: ignore[union-attr]
                    rms = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
                    cov = np.mean(np.abs(err) <= 2 * ref.sigma, axis=0)
                    se = "—" if ref.gyro_scale is None else ", ".join(f"{100 * v:+.2f}" for v in ref.gyro_scale - s_dev)
                    worst[run].append(float(rms.max()))
                    print(f"| {name} | {seed} | {pe} ± {ps} | {run} | {'/'.join(f'{v:.4f}' for v in rms)} | "
                          f"{'/'.join(f'{v:.2f}' for v in cov)} | {se} | {ref.status} |", flush=True)
    for run, w in worst.items():
        a = np.array(w)
        print(f"\n{run}: {int((a <= 0.02).sum())} of {len(a)} within 0.02 deg/s on every axis; "
              f"mean of the worst axis {a.mean():.4f} deg/s")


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
    mo = sub.add_parser("mocap")
    mo.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    o = sub.add_parser("oracle")
    o.add_argument("cases", nargs="+", help="NAME:SEED, e.g. dangling-indoor:1")
    o.add_argument("--params", type=json.loads, default={})
    o.add_argument("--only", nargs="*", default=None, help="oracle labels to run (plus 'as simulated')")
    sa = sub.add_parser("samples")
    sa.add_argument("--params", type=json.loads, default={})
    mt = sub.add_parser("mistest")
    mt.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    mt.add_argument("--seeds", type=int, nargs="+", default=[0])
    mt.add_argument("--params", type=json.loads, default={})
    mt.add_argument("--threshold", type=float, default=None, help="Wald threshold (default: the smoother's)")
    pr = sub.add_parser("profile")
    pr.add_argument("--seeds", type=int, nargs="+", default=[0])
    pr.add_argument("--train", type=int, nargs="+", default=[1, 2])
    vs = sub.add_parser("velstat")
    vs.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    vs.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = ap.parse_args()
    if args.cmd == "sweep":
        sweep(args.seeds, args.params)
    elif args.cmd == "real":
        real(args.tyrex, args.params)
    elif args.cmd == "oracle":
        oracle(args.cases, args.params, args.only)
    elif args.cmd == "samples":
        samples(args.params)
    elif args.cmd == "mistest":
        mistest(args.tyrex, args.seeds, args.params, args.threshold)
    elif args.cmd == "profile":
        profile(args.seeds, args.train)
    elif args.cmd == "velstat":
        velstat(args.tyrex, args.seeds)
    elif args.cmd == "mocap":
        mocap(args.tyrex)
    else:
        ablation(args.tyrex)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
