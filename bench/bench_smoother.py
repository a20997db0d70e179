"""Smoother speed and memory: 1, 10, 60 min of 200 Hz IMU + 50 Hz mag, read from MCAP and smoothed.

Each length is simulated in one subprocess and read + smoothed in another (clean peak RSS). The MCAP holds what
a user's log holds (IMU + magnetometer, no truth streams; the true bias goes to a side file for the error
column). Prints a markdown table: wall time including reading, peak RSS, keyframes, iterations, where the
time goes (diagnostics; "preintegration" is each solve's preparation), the RMS error and the fraction of keyframes
whose error is within 2σ per axis (the sigma's honesty on a long log).

    .venv/bin/python bench/bench_smoother.py [--minutes 1 10 60] [--scenario handheld-outdoor] [--params JSON]

``--params`` is a JSON object of SmootherParams changes, e.g. '{"keyframe_hz": 1.0}'. "CPU" is the process CPU
time of read + smooth (``time.process_time``; comparable on a shared machine where the wall time is not).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

SIM = r"""
import dataclasses, sys, warnings
warnings.simplefilter("ignore")
import numpy as np
from imu.io import write_mcap
from imu.sim import simulate_scenario

scenario, minutes, path = sys.argv[1], float(sys.argv[2]), sys.argv[3]
rec = simulate_scenario(scenario, seed=0, duration_s=minutes * 60.0, rate_hz=200.0)
# the log a user has: IMU + magnetometer only; the true bias goes beside it for the error column
np.savez(path + ".truth.npz", t_ns=rec.truth.gyro_bias.t_ns, bias=rec.truth.gyro_bias.values)
write_mcap(dataclasses.replace(rec, truth=None), path, overwrite=True)
"""

CHILD = r"""
import dataclasses, json, resource, sys, time, warnings
warnings.simplefilter("ignore")
import numpy as np
from imu.io import read
import smoother

scenario, minutes, path = sys.argv[1], float(sys.argv[2]), sys.argv[3]
params = dataclasses.replace(smoother.SmootherParams(), **json.loads(sys.argv[4]))
rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
c0 = time.process_time()
r = read(path)
t_read = time.perf_counter() - t0
ref = smoother.smooth(r, params)
t_all = time.perf_counter() - t0
cpu_all = time.process_time() - c0
d = ref.diagnostics
tims = [w["timings_s"] for w in d["windows"]] if "windows" in d else [d["timings_s"]]
def tot(prefix):
    s = 0.0
    for tim in tims:
        for k, v in tim.items():
            if k.startswith(prefix):
                s += sum(v) if isinstance(v, list) else float(v)
    return s
peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
tr = np.load(path + ".truth.npz")
err = ref.bias - np.stack([np.interp(ref.t_ns, tr["t_ns"], tr["bias"][:, j]) for j in range(3)], axis=1)
print(json.dumps({
    "minutes": minutes, "wall_s": t_all, "cpu_s": cpu_all, "read_s": t_read,
    "peak_rss_mb": peak_mb,
    "rss_before_mb": rss_before / 1024.0,
    "keyframes": len(ref.table), "iterations": ref.diagnostics["iterations"], "status": ref.status,
    "time_offsets_s": ref.diagnostics.get("time_offsets_s", 0.0),
    "prepare_s": tot("prepare"), "preintegration_s": tot("preintegration"), "graph_build_s": tot("graph_build"),
    "iterations_s": tot("iterations"), "marginals_s": tot("marginals"),
    "linearize_s": tot("gn_linearize"), "eliminate_s": tot("gn_eliminate"), "line_search_s": tot("gn_line_search"),
    "rms_err_deg_s": np.degrees(np.sqrt(np.mean(err ** 2, axis=0))).round(4).tolist(),
    "cover_2s": np.mean(np.abs(err) <= 2 * ref.sigma, axis=0).round(3).tolist(),
}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, nargs="+", default=[1.0, 10.0, 60.0])
    ap.add_argument("--scenario", default="handheld-outdoor")
    ap.add_argument("--params", default="{}", help="JSON object of SmootherParams changes")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for m in args.minutes:
            path = str(Path(tmp) / f"bench-{m:g}min.mcap")
            subprocess.run([sys.executable, "-c", SIM, args.scenario, str(m), path], check=True)
            out = subprocess.run(
                [sys.executable, "-c", CHILD, args.scenario, str(m), path, args.params],
                check=True,
                capture_output=True,
                text=True,
            )
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(f"done {m:g} min: {rows[-1]['wall_s']:.1f} s", file=sys.stderr, flush=True)
    print(
        "| minutes | wall incl. read (s) | CPU incl. read (s) | read | time offsets | prepare | preintegration | "
        "graph build | "
        "GN iterations (linearize / eliminate / line search) | marginals | peak RSS (MB) | keyframes | iterations | "
        "status | RMS err (deg/s) | 2σ coverage x, y, z |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['minutes']:g} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['read_s']:.1f} | "
            f"{r['time_offsets_s']:.1f} | "
            f"{r['prepare_s']:.1f} | {r['preintegration_s']:.1f} | {r['graph_build_s']:.1f} | "
            f"{r['iterations_s']:.1f} ({r['linearize_s']:.1f} / {r['eliminate_s']:.1f} / {r['line_search_s']:.1f}) | "
            f"{r['marginals_s']:.1f} | {r['peak_rss_mb']:.0f} | {r['keyframes']} | "
            f"{r['iterations']} | {r['status']} | {r['rms_err_deg_s']} | {r['cover_2s']} |"
        )


if __name__ == "__main__":
    main()
