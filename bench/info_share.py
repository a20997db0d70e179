"""Where the EKF's gyro-bias information comes from on the real tyrex walks, and whether it is real (issue 17
item 3).

    nice .venv/bin/python bench/info_share.py [--walks TEXT] [--workers 2] [--skip 20] [--tyrex DIR] [--json PATH]
                                              [--candidate field=value,coeff.FIELD=value]

Per walk the streaming class (:class:`filter.GyroCalibrationEKF`, the plain-Python path, same math as the kernel)
is fed every event with its ``_apply`` wrapped, so that every accepted update records, by kind (pos, vel, accel,
mag, zero_rate): the time, the shrink of the gyro-bias covariance ``tr P_bb(before) − tr P_bb(after)``
((deg/s)²), its information ``log det P_bb(before) − log det P_bb(after)`` (nats; scale-free, so the start-up
updates do not swamp the later ones), the information it adds on the bias along the body's up direction
(the heading-rate axis: ``uᵀ P_bb⁻¹ u`` after − before, (deg/s)⁻²; only the magnetometer observes it directly)
and the standardised innovation ``ν / √diag S``.

Printed per group (pooled over its walks), for the updates after ``--skip`` s (the start-up transient is then
left out) and for all of them: the share of each kind in the information and in the trace shrink, the NIS per
degree of freedom, and the innovations' **correlation factor** — the batch-means variance ratio
``k(T) = n_T · var(block mean of u over T s) / var(u)`` for blocks of T = 1, 5 and 20 s (1 for white errors;
k ≈ 1 + 2 Σ ρ_lag for correlated ones: a kind whose k(T) grows with T has errors correlated over T, and its N updates
carry only about N / k(T) updates' worth of information; the filter, assuming white errors, takes all N).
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
from nis_walks import _f
from validate import GROUP_ORDER, _init_worker, parse_candidate, read_reference, split_overrides, walk_args

KINDS = ("pos", "vel", "accel", "mag", "zero_rate")
#: the batch-means block lengths (s) of the correlation factor
BLOCKS_S = (1.0, 5.0, 20.0)
DEG = math.pi / 180.0


def _logdet(P: np.ndarray) -> float:
    sign, ld = np.linalg.slogdet(P)
    return float(ld) if sign > 0 else math.nan


def run_one(source: str, overrides: dict[str, object]) -> dict[str, Any]:
    """The per-update records of one walk (lists per kind: t s, Δtr (deg/s)², Δlogdet, u (3,))."""
    import imu
    from filter import FilterParams
    from filter.coeffs import coefficients
    from filter.ekf import GyroCalibrationEKF
    from filter.run import prepare, run_python
    from filter.state import BG, DBG, Q
    from imu.rotations import quat_to_dcm

    pov, cov = split_overrides(overrides)
    params = FilterParams(kernel="python", **pov)  # type: ignore[arg-type]
    coeffs = coefficients(params)._replace(**cov) if cov else None
    rec: dict[str, list[Any]] = {k: [] for k in KINDS}
    orig = GyroCalibrationEKF._apply

    def apply(self: GyroCalibrationEKF, innovation: np.ndarray, H: np.ndarray, R: np.ndarray, kind: str,
              flag: int, *args: Any, **kw: Any) -> bool:
        before = self.P[DBG, DBG].copy()
        ok = orig(self, innovation, H, R, kind, flag, *args, **kw)
        if ok and self.last_update is not None:
            after = self.P[DBG, DBG]
            u = np.zeros(3)
            s = self.last_update.standardised
            u[:len(s)] = s
            up = quat_to_dcm(self.x[Q]).T[:, 2]  # the body frame's up direction (the heading-rate axis)
            iv = float(up @ np.linalg.solve(after, up) - up @ np.linalg.solve(before, up)) * DEG**2
            rec[kind].append((self.t_s, float(np.trace(before) - np.trace(after)) / DEG**2,
                              _logdet(before) - _logdet(after), u.tolist(), iv))
        return ok

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = imu.read(source)
        inp = prepare(r, params)
        GyroCalibrationEKF._apply = apply  # type: ignore[method-assign]
        try:
            out = run_python(inp, params, coeffs)
        finally:
            GyroCalibrationEKF._apply = orig  # type: ignore[method-assign]
    t = (out.t_ns - r.t0_ns) * 1e-9
    tail = t >= t[-1] - 10.0
    return {"sequence": Path(source).name, "walker": str(r.meta.extra.get("walker", "")), "device": r.meta.device,
            "records": rec, "final_bias_deg_s": np.degrees(out.x[tail][:, BG].mean(axis=0)).tolist(),
            "final_sigma_deg_s": np.degrees(out.sig[tail][:, DBG].mean(axis=0)).tolist(),
            "duration_s": float(t[-1]) if len(t) else 0.0}


def corr_factor(t: np.ndarray, u: np.ndarray, block_s: float) -> float:
    """Batch-means variance ratio of the standardised innovations ``u`` (n, 3) at times ``t`` over blocks of
    ``block_s`` seconds (per axis, pooled): n_T · var(block means) / var(u); 1 when white."""
    if len(t) < 4:
        return math.nan
    idx = np.floor((t - t[0]) / block_s).astype(np.int64)
    num = den = 0.0
    for a in range(u.shape[1]):
        x = u[:, a] - u[:, a].mean()
        v = float((x * x).mean())
        if v <= 0:
            continue
        counts = np.bincount(idx)
        sums = np.bincount(idx, weights=x)
        full = counts > 0
        # Σ over blocks of (Σ x)² / N = n_T var(mean) weighted by block size
        num += float((sums[full] ** 2).sum()) / len(x)
        den += v
    return num / den if den > 0 else math.nan


def group_figures(walks: list[dict[str, Any]], skip_s: float) -> dict[str, Any]:
    """Shares and correlation factors pooled over ``walks`` (after ``skip_s`` and over everything)."""
    out: dict[str, Any] = {}
    for label, t_min in (("late", skip_s), ("all", -math.inf)):
        info = dict.fromkeys(KINDS, 0.0)
        trace = dict.fromkeys(KINDS, 0.0)
        n = dict.fromkeys(KINDS, 0)
        nis = dict.fromkeys(KINDS, 0.0)
        vert = dict.fromkeys(KINDS, 0.0)
        for w in walks:
            for k in KINDS:
                rows = [r for r in w["records"][k] if r[0] >= t_min]
                n[k] += len(rows)
                info[k] += sum(r[2] for r in rows if math.isfinite(r[2]))
                vert[k] += sum(r[4] for r in rows)
                trace[k] += sum(r[1] for r in rows)
                nis[k] += sum(float(np.dot(r[3], r[3])) for r in rows)
        ti, tt, tv = sum(info.values()), sum(trace.values()), sum(vert.values())
        out[label] = {k: {"n": n[k], "info_share": info[k] / ti if ti else math.nan,
                          "info_nats": info[k], "trace_share": trace[k] / tt if tt else math.nan,
                          "vert_share": vert[k] / tv if tv else math.nan,
                          "vert_info_per_walk": vert[k] / len(walks),
                          "nis_per_dof": nis[k] / (3 * n[k]) if n[k] else math.nan} for k in KINDS}
    # correlation factors over the late updates, averaged over walks weighted by their update count
    for k in KINDS:
        for b in BLOCKS_S:
            num = den = 0.0
            for w in walks:
                rows = [r for r in w["records"][k] if r[0] >= skip_s]
                if len(rows) < 8:
                    continue
                f = corr_factor(np.array([r[0] for r in rows]), np.array([r[3] for r in rows]), b)
                if math.isfinite(f):
                    num += f * len(rows)
                    den += len(rows)
            out["late"][k][f"corr_{b:g}s"] = num / den if den else math.nan
    return out


def print_table(groups: dict[str, dict[str, Any]], skip_s: float) -> None:
    print(f"\n### Gyro-bias information by update kind (after {skip_s:g} s; in brackets: over the whole walk)\n")
    print("| group | kind | updates | info share (all) | trace-shrink share (all) | vertical-axis info share (all) | "
          "vertical info per walk (deg/s)⁻² | NIS/dof | corr. factor k(1 s)/k(5 s)/k(20 s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for g, s in groups.items():
        for k in KINDS:
            late, al = s["late"][k], s["all"][k]
            if not al["n"]:
                continue
            kk = "/".join(_f(late[f"corr_{b:g}s"], ".1f") for b in BLOCKS_S)
            print(f"| {g} | {k} | {late['n']} | {100 * late['info_share']:.0f} % ({100 * al['info_share']:.0f} %) | "
                  f"{100 * late['trace_share']:.0f} % ({100 * al['trace_share']:.0f} %) | "
                  f"{100 * late['vert_share']:.0f} % ({100 * al['vert_share']:.0f} %) | "
                  f"{late['vert_info_per_walk']:.0f} | "
                  f"{_f(late['nis_per_dof'])} | {kk} |")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    walk_args(ap)
    ap.add_argument("--skip", type=float, default=20.0, help="start-up seconds left out of the 'late' figures")
    ap.add_argument("--candidate", default="", help="field=value,coeff.FIELD=value (as bench/validate.py)")
    a = ap.parse_args(argv)
    from compare.examples import tyrex_walks

    overrides = parse_candidate("filter", f"c={a.candidate}")[1] if a.candidate else {}
    refs = read_reference(a.tyrex)
    specs = [s for s in tyrex_walks(a.tyrex) if a.walks in Path(s.source).name and Path(s.source).name in refs]
    with ProcessPoolExecutor(max_workers=a.workers, initializer=_init_worker) as pool:
        rows = []
        for r in pool.map(run_one, [s.source for s in specs], [overrides] * len(specs)):
            rows.append(r)
            print(f"  [{len(rows)}/{len(specs)}] {r['sequence']}", file=sys.stderr, flush=True)
    groups: dict[str, dict[str, Any]] = {}
    for g in (*GROUP_ORDER, "all"):
        gr = [r for r in rows if g == "all" or f"{r['walker']} / {r['device']}" == g]
        if gr:
            groups[g] = group_figures(gr, a.skip)
    print_table(groups, a.skip)
    print("\n| walk | final error x/y/z (deg/s) | final σ |")
    print("|---|---|---|")
    for r in rows:
        e = np.asarray(r["final_bias_deg_s"]) - refs[r["sequence"]][0]
        print(f"| {r['sequence']} | " + "/".join(f"{v:+.2f}" for v in e) + " | "
              + "/".join(f"{v:.2f}" for v in r["final_sigma_deg_s"]) + " |")
    if a.json:
        a.json.write_text(json.dumps({"groups": groups, "walks": rows}, default=float))


if __name__ == "__main__":
    main()
