"""Simulator speed and memory: wall time and peak RSS of simulate_scenario for a few lengths and rates.

Each case runs in a fresh subprocess (so the peak RSS is its own). Prints a markdown table. Usage:
``python bench/bench_sim.py [--quick]`` (quick: skip the 1-hour case).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

CASE = r"""
import json, resource, sys, time
import imu.sim as s
name, dur, rate = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
t, c = time.perf_counter(), time.process_time()
rec = s.simulate_scenario(name, seed=0, duration_s=dur, rate_hz=rate)
wall, cpu = time.perf_counter() - t, time.process_time() - c
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "gyro": len(rec.gyro), "accel": len(rec.accel), "mag": len(rec.mag),
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

CASES = [("handheld-outdoor", 150.0, 200.0), ("dangling-indoor", 600.0, 200.0), ("mixed-indoor", 600.0, 200.0),
         ("pocket-indoor", 600.0, 1000.0), ("mixed-outdoor", 3600.0, 200.0)]


def machine() -> str:
    model = ""
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), "")
    except OSError:
        model = platform.processor()
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    print(f"machine: {machine()}; date {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
          f"load {os.getloadavg()[0]:.2f}")
    print("| scenario | duration s | IMU Hz | samples (gyro+accel+mag) | wall s | CPU s | CPU µs/sample "
          "| peak RSS MB |")
    print("|---|---|---|---|---|---|---|---|")
    for name, dur, rate in CASES:
        if args.quick and dur > 1000:
            continue
        out = subprocess.run([sys.executable, "-c", CASE, name, str(dur), str(rate)], check=True,
                             capture_output=True, text=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        n = r["gyro"] + r["accel"] + r["mag"]
        print(f"| {name} | {dur:.0f} | {rate:.0f} | {n} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | "
              f"{1e6 * r['cpu_s'] / n:.1f} | {r['rss_mb']:.0f} |")


if __name__ == "__main__":
    main()
