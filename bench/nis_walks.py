"""The EKF's innovation consistency per update kind on the real tyrex walks (issue 17 item 3), and its health
column against the walk's final error (item 2).

    nice .venv/bin/python bench/nis_walks.py [--walks TEXT] [--workers 2] [--tyrex DIR] [--json PATH]

Per walk (defaults; the filter's diagnostics, :mod:`filter.health`): the mean NIS per degree of freedom of the
accepted updates of each kind over the walk after the first 20 s (pseudo-position, pseudo-velocity, accelerometer
window, magnetometer QSMF, zero rate; ≈ 1 when the innovations are what the filter's S says), the mean adaptive R
factor α of the accelerometer and magnetometer updates (how far the nominal noise model had to be inflated), the
magnetometer updates refused by the NIS gate, the reference recaptures and the drift guard's actions
(:data:`filter.coeffs.GUARD_NIS`), the fraction of output epochs whose health is not 'ok', and the final error
(mean of the last 10 s − mocap reference, deg/s) with its |e|/σ_total.
Then the same per group (Thibaud / Nexus 5, Guillaume / iPhone 4S, Jakob / iPhone 4S) split into the magnetically
disturbed walks ("Dist" in the sequence name: the benchmark's protocol, not a library setting) and the others.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate import (
    FILTER_TAIL_S,
    GROUP_ORDER,
    _init_worker,
    _short,
    read_reference,
    walk_args,
)

KINDS = ("pos", "vel", "accel", "mag", "zero_rate")
#: start-up transient left out of the per-walk NIS figures (s)
SKIP_S = 20.0


def run_one(source: str, ref: list[float], half: float) -> dict[str, Any]:
    import imu
    from filter import FilterParams
    from filter.health import health_table, innovation_summary
    from filter.kernel import run_numba
    from filter.run import prepare
    from filter.track import table_from_arrays
    from imu.columns import BIAS, SIGMA, T_NS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = imu.read(source)
        p = FilterParams()
        out = run_numba(prepare(rec, p), p)
    assert out.cum is not None
    tb = table_from_arrays(out.t_ns, out.x, out.sig, out.flags, health_table(out.cum, p.output_hz))
    t = (tb[T_NS].to_numpy() - rec.t0_ns) * 1e-9
    tail = t >= t[-1] - FILTER_TAIL_S
    est = np.degrees(tb[list(BIAS)].to_numpy()[tail].mean(axis=0))
    sig = np.degrees(tb[list(SIGMA)].to_numpy()[tail].mean(axis=0))
    e = est - np.asarray(ref)
    z = np.abs(e) / np.sqrt(sig**2 + half**2)
    inn = innovation_summary(out.cum, (out.t_ns - rec.t0_ns) * 1e-9, SKIP_S)
    health = tb["health"].to_numpy()
    return {"sequence": Path(source).name, "walker": str(rec.meta.extra.get("walker", "")),
            "device": rec.meta.device, "carry_mode": rec.meta.carry_mode, "innovations": inn,
            "not_ok": float(np.mean(health != "ok")), "inconsistent": float(np.mean(health == "inconsistent")),
            "inflated": float(np.mean(health == "inflated")), "final_health": str(health[-1]),
            "error_deg_s": e.tolist(), "z": z.tolist(), "sigma_deg_s": sig.tolist()}


def _f(v: float, f: str = ".2f") -> str:
    return "–" if v is None or not math.isfinite(v) else format(v, f)


def print_walks(rows: list[dict[str, Any]]) -> None:
    print("| walk | NIS/dof pos/vel/accel/mag/zr | α accel/mag | mag rej / recapt / guard | not ok % (incons.) | "
          "final | err x/y/z deg/s | max z |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        i = r["innovations"]
        nis = "/".join(_f(i[k]["nis_per_dof"]) for k in KINDS)
        al = "/".join(_f(i[k]["mean_alpha"], ".1f") for k in ("accel", "mag"))
        print(f"| {_short(r['sequence'])} | {nis} | {al} | {i['mag_rejected']:.0f} / {i['mag_recaptures']:.0f} / "
              f"{i['mag_guard']:.0f} | "
              f"{100 * r['not_ok']:.0f} ({100 * r['inconsistent']:.0f}) | {r['final_health']} | "
              + "/".join(f"{x:+.2f}" for x in r["error_deg_s"]) + f" | {max(r['z']):.1f} |")


def pooled(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """NIS/dof pooled over walks (Σ NIS / Σ dof), mean α pooled, health and z figures."""
    out: dict[str, Any] = {"n": len(rows)}
    for k in KINDS:
        n = sum(r["innovations"][k]["updates"] for r in rows)
        s = sum(r["innovations"][k]["nis_per_dof"] * r["innovations"][k]["updates"] for r in rows
                if r["innovations"][k]["updates"])
        out[f"nis_{k}"] = s / n if n else math.nan
        if k in ("accel", "mag"):
            a = sum(r["innovations"][k]["mean_alpha"] * r["innovations"][k]["updates"] for r in rows
                    if r["innovations"][k]["updates"])
            out[f"alpha_{k}"] = a / n if n else math.nan
    nm = sum(r["innovations"]["mag"]["updates"] for r in rows)
    nr = sum(r["innovations"]["mag_rejected"] for r in rows)
    out["mag_reject_frac"] = nr / (nm + nr) if nm + nr else math.nan
    out["not_ok"] = float(np.mean([r["not_ok"] for r in rows])) if rows else math.nan
    z = np.array([r["z"] for r in rows]) if rows else np.zeros((0, 3))
    out["cov2"] = float((z <= 2).mean()) if rows else math.nan
    out["max_z"] = float(z.max()) if rows else math.nan
    return out


def print_pooled(groups: dict[str, dict[str, Any]]) -> None:
    print("| group | walks | NIS/dof pos/vel/accel/mag/zr | α accel/mag | mag rejected | not ok % | 2σ cov | max z |")
    print("|---|---|---|---|---|---|---|---|")
    for g, s in groups.items():
        nis = "/".join(_f(s[f"nis_{k}"]) for k in KINDS)
        print(f"| {g} | {s['n']} | {nis} | {_f(s['alpha_accel'], '.1f')}/{_f(s['alpha_mag'], '.1f')} | "
              f"{100 * s['mag_reject_frac']:.1f} % | {100 * s['not_ok']:.0f} | {s['cov2']:.2f} | {s['max_z']:.1f} |")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    walk_args(ap)
    a = ap.parse_args(argv)
    from compare.examples import tyrex_walks

    refs = read_reference(a.tyrex)
    specs = [s for s in tyrex_walks(a.tyrex) if a.walks in Path(s.source).name]
    with ProcessPoolExecutor(max_workers=a.workers, initializer=_init_worker) as pool:
        futs = [pool.submit(run_one, s.source, refs[Path(s.source).name][0].tolist(), refs[Path(s.source).name][1])
                for s in specs]
        rows = [f.result() for f in futs]
    rows.sort(key=lambda r: (f"{r['walker']} / {r['device']}", r["sequence"]))
    print_walks(rows)
    print()
    groups: dict[str, dict[str, Any]] = {}
    for g in GROUP_ORDER:
        gr = [r for r in rows if f"{r['walker']} / {r['device']}" == g]
        for label, sel in (("Dist", [r for r in gr if "Dist_" in r["sequence"] and "NoDist" not in r["sequence"]]),
                           ("NoDist", [r for r in gr if "NoDist" in r["sequence"]])):
            if sel:
                groups[f"{g} {label}"] = pooled(sel)
    print_pooled(groups)
    if a.json:
        a.json.write_text(json.dumps({"walks": rows, "groups": groups}, indent=1, default=str))


if __name__ == "__main__":
    main()
