"""Why the smoother's sigma misses on some tyrex walks (issue 16 item 4, the diagnosis step).

    nice .venv/bin/python bench/diagnose_sigma.py run [--workers 2] [--out /tmp/gyroref-diagnose-sigma.json]
    .venv/bin/python bench/diagnose_sigma.py table [--json PATH]

``run``: every tyrex walk with mocap truth solved with the defaults and once more without each constraint family
and estimated state in turn (``SmootherParams.model_parts`` less 'mag', 'gravity', 'velocity',
'pseudo_position', 'gyro_scale'); stores per walk the mean bias and sigma of every solve (deg/s), the default
solve's sigma diagnostics (split-half z and factor, χ²/dof, residual correlation, unit weight, the model-error
term where there is one), the clipped fraction and the walk's motion (``bench/validate.py motion_features``).

``table``: per walk, error e = default − mocap beside σ_total = √(σ² + h²) (h the reference's half-spread), the
split-half z, and the leave-one-family-out shifts Δ_f = b(without f) − b(default) in units of the default σ;
then the rank correlation of |e|/σ_total with each quantity over the walks.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from validate import DEFAULT_TYREX, _init_worker, motion_features, read_reference  # noqa: E402

#: the families and states left out in turn (smoother.params.MODEL_PARTS)
DROPS = ("mag", "gravity", "velocity", "pseudo_position", "gyro_scale")


def _means(ref: Any) -> dict[str, Any]:
    return {"bias_deg_s": np.degrees(ref.bias.mean(axis=0)).tolist(),
            "sigma_deg_s": np.degrees(np.nanmean(ref.sigma, axis=0)).tolist(), "status": ref.status}


def run_walk(source: str) -> dict[str, Any]:
    import imu
    from smoother import SmootherParams, smooth
    from smoother.params import MODEL_PARTS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = imu.read(source)
        t0 = time.perf_counter()
        ref = smooth(rec)
        el = time.perf_counter() - t0
        d = ref.diagnostics
        out: dict[str, Any] = {
            "sequence": Path(source).name, "walker": str(rec.meta.extra.get("walker", "")),
            "device": rec.meta.device, "carry_mode": rec.meta.carry_mode, "time_s": el, "default": _means(ref),
            "sigma_split": d.get("sigma_split"), "chi2_per_dof": d.get("chi2_per_dof"),
            "residual_correlation": d.get("residual_correlation"),
            "unit_weight": d.get("sigma_unit_weight_factor"), "model_error": d.get("sigma_model_error"),
            "gyro_scale": None if ref.gyro_scale is None else ref.gyro_scale.tolist(),
            "gyro_scale_sigma": d.get("gyro_scale_sigma"), "motion": motion_features(rec), "drop": {},
        }
        for part in DROPS:
            t0 = time.perf_counter()
            try:
                r = smooth(rec, SmootherParams(model_parts=MODEL_PARTS - {part}))
                out["drop"][part] = {**_means(r), "time_s": time.perf_counter() - t0}
            except Exception as e:  # a solve without a family may be unusable: say so, go on
                out["drop"][part] = {"status": "error", "message": f"{type(e).__name__}: {e}"}
    return out


def run(workers: int, path: Path, tyrex: Path) -> None:
    from compare.examples import tyrex_walks

    specs = list(tyrex_walks(tyrex))
    rows = []
    with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker) as pool:
        futs = [pool.submit(run_walk, s.source) for s in specs]
        for i, f in enumerate(as_completed(futs), 1):
            r = f.result()
            rows.append(r)
            print(f"  [{i}/{len(futs)}] {r['sequence']} {r['time_s']:.1f} s", file=sys.stderr, flush=True)
    path.write_text(json.dumps(sorted(rows, key=lambda r: r["sequence"]), indent=1, default=float))


def _f3(v: Any, f: str = "+.2f") -> str:
    return "/".join(format(float(a), f) for a in v)


def table(path: Path, tyrex: Path) -> None:
    refs = read_reference(tyrex)
    rows = json.loads(path.read_text())
    print("| walk | e x/y/z | σ x/y/z | h | abs(e)/σ_tot max | split z x/y/z, f | "
          + " | ".join(f"Δ no {p} / σ x/y/z" for p in DROPS) + " | χ²/dof | clipped |")
    print("|---|---|---|---|---|---|" + "---|" * len(DROPS) + "---|---|")
    feats: dict[str, list[float]] = {}
    zs: list[float] = []
    for r in rows:
        b_ref, h = refs[r["sequence"]]
        b, s = np.asarray(r["default"]["bias_deg_s"]), np.asarray(r["default"]["sigma_deg_s"])
        e = b - b_ref
        z = np.abs(e) / np.hypot(s, h)
        sp = r["sigma_split"] or {}
        spz = sp.get("z") or [np.nan] * 3
        cells = []
        for p in DROPS:
            dr = r["drop"][p]
            dl = (np.asarray(dr["bias_deg_s"]) - b) / s if "bias_deg_s" in dr else np.full(3, np.nan)
            cells.append(_f3(dl, "+.1f"))
            for i in range(3):
                feats.setdefault(f"|Δ {p}|/σ", []).append(abs(float(dl[i])))
        for i in range(3):
            zs.append(float(z[i]))
            feats.setdefault("|split z|", []).append(abs(float(spz[i])))
            feats.setdefault("σ", []).append(float(s[i]))
            feats.setdefault("clipped", []).append(float(r["motion"]["accel_clipped"]))
            feats.setdefault("rms rate", []).append(float(r["motion"]["rms_rate_deg_s"][i]))
        print(f"| {r['sequence']} | {_f3(e)} | {_f3(s, '.2f')} | {h:.2f} | {z.max():.1f} | "
              f"{_f3(spz, '+.1f')}, {sp.get('factor', float('nan')):.2f} | " + " | ".join(cells)
              + f" | {r['chi2_per_dof']:.2f} | {r['motion']['accel_clipped']:.2f} |")
    from scipy.stats import spearmanr

    print("\nSpearman rank correlation of abs(e)/σ_total (per axis, all walks) with:")
    for k, v in feats.items():
        ok = np.isfinite(v)
        rho = spearmanr(np.asarray(zs)[ok], np.asarray(v)[ok])[0]
        print(f"- {k}: {rho:+.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cmd", choices=["run", "table"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path, default=Path("/tmp/gyroref-diagnose-sigma.json"))
    ap.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    a = ap.parse_args()
    if a.cmd == "run":
        run(a.workers, a.json, a.tyrex)
    else:
        table(a.json, a.tyrex)


if __name__ == "__main__":
    main()
