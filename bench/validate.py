"""The validation protocol (issues 16 and 17): every tyrex walk against the mocap reference, three groups,
leave one group out.

    nice .venv/bin/python bench/validate.py smoother [--candidate NAME=field=value,field=value ...] [--json PATH]
    nice .venv/bin/python bench/validate.py smoother --device-profile   # + each left-out group with a profile
    nice .venv/bin/python bench/validate.py filter   [--candidate ...] [--workers 2] [--cache DIR] [--tyrex DIR]

**Walks and groups.** Every walk of ``tyrex-smartphone-attitude`` with Qualisys truth
(:func:`compare.examples.tyrex_walks`), grouped by (walker, device) from the recording metadata the reader
fills (``meta.extra['walker']``, ``meta.device``): Thibaud / Nexus 5, Guillaume / iPhone 4S, Jakob / iPhone 4S.

**Reference.** ``reference_mocap.csv`` beside the data: the per-walk mocap bias and its half-spread ``h``
(deg/s; the reference's own accuracy).

**What is scored.** smoother: the smoothed bias averaged over the walk (as ``bench/ablation.py real``), its σ the
mean of the smoothed σ over the walk; filter: the mean of the last 10 s of the estimate and of its reported σ
(``FILTER_TAIL_S``). Per walk: error e = estimate − reference per axis (deg/s); **within goal** when
``|e| <= tol + h`` on every axis, tol = 0.25 (smoother) / 0.3 (filter) for non-running walks, 0.6 for running
(carry mode ``running-*``); **2σ coverage** = fraction of axes with ``|e| <= 2 σ_total``, ``σ_total =
sqrt(σ_est² + h²)``; ``max |e|/σ_total`` and the axes beyond 4σ; and, so that an over-wide σ shows as well as
an over-confident one, the median σ_est over the group's axes and the median and rms of ``|e|/σ_total`` (a σ
that fits its errors has rms ≈ 1; a σ several times the error, median ≪ 0.5); the filter's **convergence
time** = the first time from which the estimate stays within the walk's goal on every axis to the end (inf:
never).

**Leave one group out.** Candidates = the defaults plus every ``--candidate NAME=field=value,...`` (fields of
SmootherParams / FilterParams; a value is parsed by the default's type, ``none`` for None; for the filter also
``coeff.FIELD=value``, a field of :class:`filter.coeffs.Coefficients` replaced in the record built from the
candidate's FilterParams, e.g. ``--candidate magx2=coeff.mag_noise_uT=0.8,mag_sigma_floor_uT=2.08``).
For each of the three rotations the candidate with the best *training score* on the other two groups is
chosen — the score is, in order: walks within goal (more is better), then 2σ coverage (higher), then all-axis
RMS (lower) — and the left-out group's figures for it are printed. Runs are cached per walk × candidate ×
code (a hash of the ``imu/``, ``smoother/`` or ``filter/`` sources and the settings) in ``--cache`` (default
``/tmp/gyroref-validate``), run in a process pool of ``--workers`` (2).

**Device profile** (``--device-profile``, smoother): for each left-out group, a
:class:`smoother.device.DeviceProfile` estimated (:func:`smoother.device.estimate_profile`) from the default runs
of the *training* groups' walks of the same device, and the left-out group's walks smoothed with
``SmootherParams(device=profile)``; printed before/after. A group whose device no other group has: leave one walk
out within the group (each walk smoothed with the profile of the group's other walks; the row says so).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DEFAULT_TYREX = ROOT.parent / "shared/data/real/tyrex-smartphone-attitude"
DEFAULT_CACHE = Path("/tmp/gyroref-validate")
#: goal tolerance (deg/s, on every axis, plus the walk's half-spread): non-running per estimator, running
TOL_DEG_S = {"smoother": 0.25, "filter": 0.3}
TOL_RUNNING_DEG_S = 0.6
#: the filter's final bias: the mean of its last FILTER_TAIL_S seconds (bench/bench_filter.py's convention)
FILTER_TAIL_S = 10.0
GROUP_ORDER = ("Thibaud / LGE Nexus 5", "Guillaume / Apple iPhone 4S", "Jakob / Apple iPhone 4S")
#: a candidate's override of a :class:`filter.coeffs.Coefficients` field: ``coeff.FIELD=value``
COEFF_PREFIX = "coeff."


def params_class(estimator: str) -> type:
    if estimator == "smoother":
        from smoother import SmootherParams

        return SmootherParams
    from filter import FilterParams

    return FilterParams


def parse_value(default: object, text: str) -> object:
    """``text`` as the type of a field's ``default`` (bool/int/float/str; 'none' -> None)."""
    if text.lower() == "none":
        return None
    if isinstance(default, bool):
        if text.lower() not in ("1", "0", "true", "false", "yes", "no", "on", "off"):
            raise SystemExit(f"--candidate: {text!r} is not a bool (true/false)")
        return text.lower() in ("1", "true", "yes", "on")
    if isinstance(default, int):
        return int(text)
    if isinstance(default, float) or default is None:
        try:
            return int(text) if text.lstrip("-").isdigit() and default is None else float(text)
        except ValueError:
            return text
    return text


def parse_candidate(estimator: str, spec: str) -> tuple[str, dict[str, object]]:
    """``NAME=field=value,field=value`` -> (NAME, overrides) checked against the estimator's parameters."""
    name, sep, rest = spec.partition("=")
    if not sep or not name or not rest:
        raise SystemExit(f"--candidate {spec!r}: expected NAME=field=value[,field=value ...]")
    cls = params_class(estimator)
    defaults = cls()
    fields = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, object] = {}
    coeff: dict[str, str] = {}
    for item in rest.split(","):
        field, sep, val = item.partition("=")
        if sep and field.startswith(COEFF_PREFIX) and estimator == "filter":
            from filter.coeffs import Coefficients

            cname = field[len(COEFF_PREFIX):]
            if cname not in Coefficients._fields:
                raise SystemExit(f"--candidate {spec!r}: {cname!r} is not a filter.coeffs.Coefficients field")
            coeff[cname] = val
            continue
        if not sep or field not in fields:
            raise SystemExit(f"--candidate {spec!r}: {field!r} is not a {cls.__name__} field (field=value"
                             + (", or coeff.FIELD=value)" if estimator == "filter" else ")"))
        out[field] = parse_value(getattr(defaults, field), val)
    params = cls(**out)  # validates now, not in a worker
    if coeff:
        from filter.coeffs import check, coefficients

        base = coefficients(params)
        typed = {k: parse_value(getattr(base, k), v) for k, v in coeff.items()}
        check(base._replace(**typed))  # type: ignore[arg-type]
        out.update({COEFF_PREFIX + k: v for k, v in typed.items()})
    return name, out


def split_overrides(overrides: dict[str, object]) -> tuple[dict[str, object], dict[str, object]]:
    """(FilterParams / SmootherParams fields, Coefficients fields without the ``coeff.`` prefix)."""
    params = {k: v for k, v in overrides.items() if not k.startswith(COEFF_PREFIX)}
    coeff = {k[len(COEFF_PREFIX):]: v for k, v in overrides.items() if k.startswith(COEFF_PREFIX)}
    return params, coeff


def walk_args(ap: argparse.ArgumentParser) -> None:
    """The options the per-walk bench scripts share: --tyrex, --workers, --walks, --json."""
    ap.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--walks", default="", help="only walks whose name contains this")
    ap.add_argument("--json", type=Path, default=None, help="also write every figure as JSON here")


def code_hash(estimator: str) -> str:
    """Hash of the sources the result depends on (imu/ and the estimator's package)."""
    h = hashlib.sha256()
    for pkg in ("imu", estimator):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            h.update(str(f.relative_to(ROOT)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def read_reference(tyrex: Path) -> dict[str, tuple[np.ndarray, float]]:
    """``reference_mocap.csv`` -> sequence -> (bias deg/s (3,), half-spread deg/s)."""
    with open(tyrex / "reference_mocap.csv") as fh:
        return {r["sequence"]: (np.array([float(r[f"bias_{a}_deg_s"]) for a in "xyz"]),
                                float(r["half_spread_deg_s"])) for r in csv.DictReader(fh)}


def _init_worker() -> None:
    """Workers run at niceness 10 (as ``nice`` gives), not more when the command was already niced."""
    try:
        os.nice(max(0, 10 - os.nice(0)))
    except OSError:
        pass


def run_walk(estimator: str, source: str, overrides: dict[str, object], ref_deg_s: list[float],
             tol_deg_s: float) -> dict[str, Any]:
    """One estimator run on one walk -> the figures the protocol needs (degrees/s, seconds)."""
    import imu

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = imu.read(source)
        t0 = time.perf_counter()
        if estimator == "smoother":
            from smoother import SmootherParams, smooth

            res = smooth(rec, SmootherParams(**overrides))  # type: ignore[arg-type]
            est, sig = res.bias.mean(axis=0), res.sigma.mean(axis=0)
            status, conv = res.status, math.nan
            extra = smoother_extra(res)
        else:
            from filter import FilterParams, run
            from filter.coeffs import coefficients
            from imu.columns import BIAS, SIGMA, T_NS

            pov, cov = split_overrides(overrides)
            fp = FilterParams(**pov)  # type: ignore[arg-type]
            cf = coefficients(fp)._replace(**cov) if cov else None  # type: ignore[arg-type]
            tr = run(rec, fp, coeffs=cf)
            tb = tr.table
            t = (tb[T_NS].to_numpy() - rec.t0_ns) * 1e-9
            b, s = tb[list(BIAS)].to_numpy(), tb[list(SIGMA)].to_numpy()
            tail = t >= t[-1] - FILTER_TAIL_S if len(t) else np.zeros(0, bool)
            est, sig = b[tail].mean(axis=0), s[tail].mean(axis=0)
            out = (np.abs(np.degrees(b) - np.asarray(ref_deg_s)) > tol_deg_s).any(axis=1)
            bad = np.flatnonzero(out)
            conv = 0.0 if bad.size == 0 else (math.inf if bad[-1] + 1 >= len(t) else float(t[bad[-1] + 1]))
            status = tr.status
            extra = {}
        elapsed = time.perf_counter() - t0
        extra["motion"] = motion_features(rec)
    return {"estimate_deg_s": np.degrees(est).tolist(), "sigma_deg_s": np.degrees(sig).tolist(), "status": status,
            "convergence_s": conv, "time_s": elapsed, "walker": str(rec.meta.extra.get("walker", "")),
            "device": rec.meta.device, "carry_mode": rec.meta.carry_mode, "sequence": Path(source).name,
            "extra": extra}


def motion_features(rec: Any) -> dict[str, Any]:
    """What the walk's motion was (for the diagnosis of the errors, issue 16 item 3): per axis the mean and RMS
    of the measured rate (deg/s), the mean specific-force direction (unit vector, body frame) and magnitude
    (m/s²), and the fraction of clipped accelerometer / gyro samples."""
    w = np.degrees(rec.gyro.values)
    f = rec.accel.values
    fm = f.mean(axis=0)

    def clipped(s: Any) -> float:
        return float(np.mean(s.saturated.any(axis=1) if s.saturated.ndim > 1 else s.saturated)) \
            if s.saturated is not None else 0.0

    return {"mean_rate_deg_s": w.mean(axis=0).tolist(), "rms_rate_deg_s": np.sqrt((w**2).mean(axis=0)).tolist(),
            "mean_abs_rate_deg_s": np.abs(w).mean(axis=0).tolist(),
            "mean_f_dir": (fm / np.linalg.norm(fm)).tolist(), "mean_f_m_s2": float(np.linalg.norm(fm)),
            "accel_clipped": clipped(rec.accel), "gyro_clipped": clipped(rec.gyro)}


def smoother_extra(res: Any) -> dict[str, Any]:
    """The smoother's own model estimates of one walk: gyro scale / misalignment (and sigmas), the split-half
    check, the bias over the first and second half of the track (deg/s), time offsets, sigma factors."""
    d = res.diagnostics
    b = np.degrees(res.bias)
    k = len(b) // 2

    def lst(x: Any) -> Any:
        return None if x is None else np.asarray(x, dtype=float).tolist()

    return {"gyro_scale": lst(res.gyro_scale), "gyro_misalignment": lst(res.gyro_misalignment),
            "gyro_scale_sigma": lst(d.get("gyro_scale_sigma")), "gyro_matrix": lst(d.get("gyro_matrix")),
            "sigma_split": d.get("sigma_split"), "time_offsets_ns": d.get("time_offsets_applied_ns"),
            "track_half_deg_s": [b[:k].mean(axis=0).tolist(), b[k:].mean(axis=0).tolist()],
            "sigma_unit_weight_factor": d.get("sigma_unit_weight_factor"),
            "misalignment_test": d.get("gyro_misalignment_test"), "sigma_model_error": d.get("sigma_model_error"),
            "gyro_matrix_prior": d.get("gyro_matrix_prior")}


def score_walk(r: dict[str, Any], ref: tuple[np.ndarray, float], tol: float) -> dict[str, Any]:
    """Add error, goal, coverage and z to one cached run."""
    bias, h = ref
    e = np.asarray(r["estimate_deg_s"]) - bias
    s_tot = np.sqrt(np.asarray(r["sigma_deg_s"]) ** 2 + h**2)
    z = np.abs(e) / s_tot
    return {**r, "error_deg_s": e.tolist(), "half_spread_deg_s": h, "tol_deg_s": tol,
            "within_goal": bool(np.all(np.abs(e) <= tol + h)), "z": z.tolist(),
            "covered_2sigma": (z <= 2.0).tolist()}


def summarize(walks: list[dict[str, Any]]) -> dict[str, Any]:
    """Figures of a set of scored walks."""
    if not walks:
        return {"n": 0}
    e = np.array([w["error_deg_s"] for w in walks])
    z = np.array([w["z"] for w in walks])
    conv = np.array([w["convergence_s"] for w in walks], dtype=float)
    worst = sorted(walks, key=lambda w: -max(abs(x) - w["tol_deg_s"] - w["half_spread_deg_s"]
                                            for x in w["error_deg_s"]))[:3]
    return {
        "n": len(walks), "within_goal": int(sum(w["within_goal"] for w in walks)),
        "rms_deg_s": np.sqrt((e**2).mean(axis=0)).tolist(), "rms_all_deg_s": float(np.sqrt((e**2).mean())),
        "coverage_2sigma": float((z <= 2.0).mean()), "max_z": float(z.max()),
        "median_sigma_deg_s": float(np.median([w["sigma_deg_s"] for w in walks])),
        "median_z": float(np.median(z)), "rms_z": float(np.sqrt((z**2).mean())),
        "axes_beyond_4sigma": int((z > 4.0).sum()),
        "convergence_median_s": None if np.isnan(conv).all() else float(np.median(conv)),
        "never_converged": int(np.isinf(conv).sum()),
        "worst": [{"sequence": w["sequence"], "error_deg_s": w["error_deg_s"], "z_max": max(w["z"])} for w in worst],
        "not_ok": [w["sequence"] for w in walks if w["status"] != "ok"],
    }


def training_score(s: dict[str, Any]) -> tuple[float, float, float]:
    """Larger is better: (walks within goal, 2σ coverage, −all-axis RMS)."""
    return (float(s["within_goal"]), float(s["coverage_2sigma"]), -float(s["rms_all_deg_s"]))


def group_of(w: dict[str, Any]) -> str:
    return f"{w['walker']} / {w['device']}"


def _fmt3(v: list[float], f: str = ".2f") -> str:
    return "/".join(format(x, f) for x in v)


def _conv_txt(med: float | None) -> str:
    return "inf" if med is None or not math.isfinite(med) else f"{med:.0f}"


def _short(seq: str) -> str:
    return seq.replace("_iPhone4S_", " ").replace("_Nexus5_", " ").replace("_", " ")


def print_groups(estimator: str, name: str, groups: dict[str, dict[str, Any]]) -> None:
    conv = estimator == "filter"
    print(f"\n### {estimator}: candidate `{name}`, per group\n")
    print("| group | walks within goal | RMS x/y/z (deg/s) | 2σ coverage (axes) | max abs(e)/σ_total | axes > 4σ | "
          "median σ_est (deg/s) | median, rms abs(e)/σ_total |"
          + (" convergence median (s), never |" if conv else "") + " worst walks (error x/y/z deg/s) |")
    print("|---|---|---|---|---|---|---|---|" + ("---|" if conv else "") + "---|")
    for g, s in groups.items():
        worst = "; ".join(f"{_short(w['sequence'])} {_fmt3(w['error_deg_s'], '+.2f')}" for w in s["worst"])
        cv = f" {_conv_txt(s['convergence_median_s'])}, {s['never_converged']} |" if conv else ""
        print(f"| {g} | {s['within_goal']} of {s['n']} | {_fmt3(s['rms_deg_s'])} | {s['coverage_2sigma']:.2f} | "
              f"{s['max_z']:.1f} | {s['axes_beyond_4sigma']} | {s['median_sigma_deg_s']:.3f} | "
              f"{s['median_z']:.2f}, {s['rms_z']:.2f} |{cv} {worst} |")


def print_walks(estimator: str, name: str, walks: list[dict[str, Any]]) -> None:
    print(f"\n### {estimator}: candidate `{name}`, every walk (deg/s)\n")
    print("| walk | mode | error x/y/z | σ_est x/y/z | half-spread | goal | max z | status | "
          + ("conv. (s) | " if estimator == "filter" else "") + "time (s) |")
    print("|---|---|---|---|---|---|---|---|---|" + ("---|" if estimator == "filter" else ""))
    for w in walks:
        cv = f"{w['convergence_s']:.0f} | " if estimator == "filter" else ""
        print(f"| {w['sequence']} | {w['carry_mode']} | {_fmt3(w['error_deg_s'], '+.2f')} | "
              f"{_fmt3(w['sigma_deg_s'])} | {w['half_spread_deg_s']:.2f} | {'yes' if w['within_goal'] else 'no'} | "
              f"{max(w['z']):.1f} | {w['status']} | {cv}{w['time_s']:.1f} |")


def run_jobs(est: str, todo: list[tuple[str, str, str, dict[str, object], Path]],
             refs: dict[str, tuple[np.ndarray, float]], tol_of: dict[str, float], workers: int) -> None:
    """Run the (candidate, walk, source, overrides, cache file) jobs in a process pool; each result is cached
    in its file (a failing walk is reported and written as ``.error``)."""
    if not todo:
        return
    with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker) as pool:
        futs = {pool.submit(run_walk, est, src, ov, refs[seq][0].tolist(), tol_of[seq]): (n, seq, f)
                for n, seq, src, ov, f in todo}
        for i, fut in enumerate(as_completed(futs), 1):
            n, seq, f = futs[fut]
            try:
                r = fut.result()
            except Exception as err:  # a walk that fails is reported, the others go on
                r = {"estimate_deg_s": [math.nan] * 3, "sigma_deg_s": [math.nan] * 3, "status": "error",
                     "message": f"{type(err).__name__}: {err}", "convergence_s": math.inf, "time_s": math.nan,
                     "walker": "", "device": "", "carry_mode": "", "sequence": seq}
                print(f"  {seq} [{n}] failed: {r['message']}", file=sys.stderr, flush=True)
            else:
                f.write_text(json.dumps(r))
            print(f"  [{i}/{len(todo)}] {seq} [{n}] {r['time_s']:.1f} s", file=sys.stderr, flush=True)
            if r["status"] == "error":
                f.with_suffix(".error").write_text(r["message"])


def walk_estimate(w: dict[str, Any]) -> Any:
    """A cached smoother run's gyro-matrix estimate (:class:`smoother.device.GyroMatrixEstimate`), or None."""
    from smoother.device import GyroMatrixEstimate
    from smoother.errors import SmootherError

    x = w.get("extra") or {}
    if w.get("status") != "ok" or x.get("gyro_scale") is None:
        return None
    try:
        return GyroMatrixEstimate.from_diagnostics(
            x["gyro_scale"], {"gyro_scale_sigma": x.get("gyro_scale_sigma"),
                              "gyro_misalignment_test": x.get("misalignment_test"),
                              "gyro_matrix_prior": x.get("gyro_matrix_prior")}, w["sequence"])
    except SmootherError:
        return None


def device_profile_rotations(defaults: list[dict[str, Any]], specs: list[Any], refs: dict[str, Any],
                             tol_of: dict[str, float], cache: Path, chash: str, workers: int
                             ) -> list[dict[str, Any]]:
    """Issue 16 item 3: per left-out group, a device profile estimated from the training groups' walks of the
    same device (their default runs), and the left-out group's walks smoothed with it. A group with no other
    group of its device: leave one walk out within the group (each walk's profile from the group's other walks;
    the row says so)."""
    from smoother.device import estimate_profile

    by_seq = {w["sequence"]: w for w in defaults}
    groups = sorted({group_of(w) for w in defaults},
                    key=lambda g: (GROUP_ORDER.index(g) if g in GROUP_ORDER else 9, g))
    rows: list[dict[str, Any]] = []
    jobs: list[tuple[str, str, str, dict[str, object], Path]] = []
    for g in groups:
        dev = next(w["device"] for w in defaults if group_of(w) == g)
        train = [w for w in defaults if group_of(w) != g and w["device"] == dev]
        ests = [e for e in (walk_estimate(w) for w in train) if e is not None]
        row: dict[str, Any] = {"left_out": g, "device": dev, "train_groups": sorted({group_of(w) for w in train}),
                               "n_train": len(ests), "profile": None, "lowo": False, "sequences": []}
        if len(ests) >= 2:
            row["profile"] = estimate_profile(ests, name=f"{dev} from {', '.join(row['train_groups'])}")
        else:  # no other group of the device: each walk's profile from the group's other walks
            row["lowo"] = True
            row["train_groups"] = [g]
        own = {w["sequence"]: walk_estimate(w) for w in defaults if group_of(w) == g}
        profiles = []
        for sp in specs:
            seq = Path(sp.source).name
            if seq not in by_seq or group_of(by_seq[seq]) != g:
                continue
            prof = row["profile"]
            if row["lowo"]:
                others = [e for q, e in own.items() if q != seq and e is not None]
                if len(others) < 2:
                    continue
                prof = estimate_profile(others, name=f"{dev} from {g} without {seq}")
            profiles.append(prof)
            key_ov = json.dumps({"device": prof.to_dict()}, sort_keys=True)
            key = hashlib.sha256(f"smoother|{chash}|{key_ov}|{seq}".encode()).hexdigest()[:20]
            f = cache / f"{seq}-{key}.json"
            row["sequences"].append((seq, f))
            if not f.is_file():
                jobs.append((f"profile-{g}", seq, sp.source, {"device": prof}, f))
        row["profiles"] = profiles
        rows.append(row)
    print(f"device profile: {len(jobs)} walks to run with their group's profile", file=sys.stderr, flush=True)
    run_jobs("smoother", jobs, refs, tol_of, workers)
    for row in rows:
        row["walks"] = [score_walk(json.loads(f.read_text()), refs[seq], tol_of[seq])
                        for seq, f in row.pop("sequences") if f.is_file()]
    return rows


def print_profile_rotations(rows: list[dict[str, Any]], defaults: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The before/after table of :func:`device_profile_rotations`; returns its figures as plain data."""
    print("\n### smoother: device profile from the training groups' walks of the same device (left out)\n")
    print("| left-out group | profile (from; scale % x/y/z ± 1σ for a new log) | run | walks within goal | "
          "RMS x/y/z (deg/s) | 2σ coverage | max abs(e)/σ_total | axes > 4σ |")
    print("|---|---|---|---|---|---|---|---|")
    out: dict[str, Any] = {}
    for row in rows:
        g = row["left_out"]
        base = defaults[g]
        prof = row["profile"]
        profs = row["profiles"]
        if profs:
            sc = "/".join(f"{100 * v:+.1f}" for v in np.mean([q.gyro_scale for q in profs], axis=0))
            sg = "/".join(f"{100 * v:.1f}" for v in np.mean([q.gyro_scale_sigma for q in profs], axis=0))
        if prof is not None:
            txt = f"{prof.n_logs} walks of {', '.join(row['train_groups'])}; {sc} ± {sg}"
        elif profs:
            txt = (f"no other group of {row['device']}: leave one walk out within the group ({profs[0].n_logs} "
                   f"walks each; mean of the {len(profs)} profiles {sc} ± {sg})")
        else:
            txt = f"none: no other group of {row['device']} and too few walks of it"
        figs = {"defaults": base}
        if profs:
            figs["profile"] = summarize(row["walks"])
        for run, f in figs.items():
            print(f"| {g} | {txt} | {run} | {f['within_goal']} of {f['n']} | {_fmt3(f['rms_deg_s'])} | "
                  f"{f['coverage_2sigma']:.2f} | {f['max_z']:.1f} | {f['axes_beyond_4sigma']} |")
        out[g] = {"profile": None if prof is None else prof.to_dict(), "leave_one_walk_out": row["lowo"],
                  "profiles": [q.to_dict() for q in profs], "figures": figs, "walks": row.get("walks", [])}
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("estimator", choices=["smoother", "filter"])
    ap.add_argument("--candidate", action="append", default=[], metavar="NAME=field=value,...")
    ap.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--walks", default="", help="only walks whose name contains this (a quick look; no LOGO)")
    ap.add_argument("--json", type=Path, default=None, help="also write every figure as JSON here")
    ap.add_argument("--quiet-walks", action="store_true", help="omit the per-walk tables")
    ap.add_argument("--device-profile", action="store_true",
                    help="smoother: also smooth each left-out group with a device profile estimated from the "
                         "training groups' walks of the same device (issue 16 item 3)")
    a = ap.parse_args(argv)

    from compare.examples import tyrex_walks

    est = a.estimator
    cands: dict[str, dict[str, object]] = {"defaults": {}}
    for spec in a.candidate:
        n, ov = parse_candidate(est, spec)
        if n in cands:
            raise SystemExit(f"--candidate: the name {n!r} is used twice")
        cands[n] = ov
    refs = read_reference(a.tyrex)
    specs = [s for s in tyrex_walks(a.tyrex) if a.walks in Path(s.source).name]
    missing = [Path(s.source).name for s in specs if Path(s.source).name not in refs]
    if missing:
        raise SystemExit(f"{a.tyrex}/reference_mocap.csv has no row for {missing}")
    chash, commit = code_hash(est), _commit()  # what runs: the code as it is now, not when the runs end
    cache = a.cache / est
    cache.mkdir(parents=True, exist_ok=True)
    tol_of = {Path(s.source).name: TOL_RUNNING_DEG_S if s.mode.startswith("running") else TOL_DEG_S[est]
              for s in specs}
    t_start = time.perf_counter()
    results: dict[str, list[dict[str, Any]]] = {n: [] for n in cands}
    jobs = []
    for n, ov in cands.items():
        key_ov = json.dumps(ov, sort_keys=True, default=str)
        for s in specs:
            seq = Path(s.source).name
            key = hashlib.sha256(f"{est}|{chash}|{key_ov}|{seq}".encode()).hexdigest()[:20]
            f = cache / f"{seq}-{key}.json"
            jobs.append((n, seq, s.source, ov, f))
    todo = [j for j in jobs if not j[4].is_file()]
    print(f"{est}: {len(specs)} walks x {len(cands)} candidates; {len(jobs) - len(todo)} cached in {cache}, "
          f"{len(todo)} to run (code {chash}, {a.workers} workers)", file=sys.stderr, flush=True)
    run_jobs(est, todo, refs, tol_of, a.workers)
    for n, seq, _, _, f in jobs:
        if f.is_file():
            results[n].append(score_walk(json.loads(f.read_text()), refs[seq], tol_of[seq]))
    wall = time.perf_counter() - t_start

    out: dict[str, Any] = {"estimator": est, "code_hash": chash, "commit": commit, "wall_s": wall,
                           "candidates": cands, "groups": {}, "rotations": [], "walks": results}
    per_group: dict[str, dict[str, dict[str, Any]]] = {}
    for n, walks in results.items():
        names = sorted({group_of(w) for w in walks}, key=lambda g: (GROUP_ORDER.index(g) if g in GROUP_ORDER else 9, g))
        per_group[n] = {g: summarize([w for w in walks if group_of(w) == g]) for g in names}
        per_group[n]["all"] = summarize(walks)
        out["groups"][n] = per_group[n]
    cpu = sum(w["time_s"] for ws in results.values() for w in ws if math.isfinite(w["time_s"]))
    print(f"commit {commit}, code {chash}; {len(specs)} walks; wall {wall:.0f} s ({len(todo)} runs now, "
          f"{a.workers} workers); estimator time summed over the cached runs {cpu:.0f} s (a worker's first run "
          "includes the numba compilation)")
    for n in cands:
        if not a.quiet_walks:
            print_walks(est, n, results[n])
        print_groups(est, n, per_group[n])
    groups = [g for g in per_group["defaults"] if g != "all"]
    if len(groups) >= 2 and not a.walks:
        print(f"\n### {est}: leave one group out (training score: walks within goal, then 2σ coverage, "
              "then all-axis RMS)\n")
        print("| left-out group | chosen candidate (training: within goal, coverage, RMS) | walks within goal | "
              "RMS x/y/z (deg/s) | 2σ coverage | max abs(e)/σ_total | axes > 4σ | median σ_est (deg/s) | "
              "median, rms abs(e)/σ_total |" + (" convergence median (s) |" if est == "filter" else "")
              + " worst walk |")
        print("|---|---|---|---|---|---|---|---|---|" + ("---|" if est == "filter" else "") + "---|")
        for g in groups:
            train = {n: summarize([w for w in results[n] if group_of(w) != g]) for n in cands}
            chosen = max(cands, key=lambda n: training_score(train[n]))
            fig = per_group[chosen][g]
            w0 = fig["worst"][0]
            cv = f" {_conv_txt(fig['convergence_median_s'])} |" if est == "filter" else ""
            tr = train[chosen]
            tr_txt = f"{tr['within_goal']} of {tr['n']}, {tr['coverage_2sigma']:.2f}, {tr['rms_all_deg_s']:.2f}"
            print(f"| {g} | {chosen} ({tr_txt}) | {fig['within_goal']} of {fig['n']} | {_fmt3(fig['rms_deg_s'])} | "
                  f"{fig['coverage_2sigma']:.2f} | {fig['max_z']:.1f} | {fig['axes_beyond_4sigma']} | "
                  f"{fig['median_sigma_deg_s']:.3f} | {fig['median_z']:.2f}, {fig['rms_z']:.2f} |{cv} "
                  f"{_short(w0['sequence'])} {_fmt3(w0['error_deg_s'], '+.2f')} |")
            out["rotations"].append({"left_out": g, "chosen": chosen,
                                     "training": {n: train[n] for n in cands}, "left_out_figures": fig})
    if a.device_profile and est == "smoother" and not a.walks:
        rows = device_profile_rotations(results["defaults"], specs, refs, tol_of, cache, chash, a.workers)
        out["device_profile"] = print_profile_rotations(rows, per_group["defaults"])
    if a.json:
        a.json.write_text(json.dumps(out, indent=1, default=float))


def _commit() -> str:
    import subprocess

    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"
    return sha + ("+dirty" if dirty else "")


if __name__ == "__main__":
    main()
