"""The README's first command on a cold numba cache: wall time and numba compile time per kernel module.

    nice python bench/bench_first_run.py [-- gyroref compare args]

Runs ``gyroref compare data/sample-handheld-indoor.mcap -o <tmp> --force`` in this process with
``NUMBA_CACHE_DIR`` set to a fresh temporary folder (unless ``--cache DIR`` is given, e.g. to measure a warm
second run), and records every numba compilation through numba's event API (``numba:compile``). Each
compilation's time is exclusive of the kernels it compiled on the way (a jitted function calling another compiles
the callee inside its own compilation); the table sums them per module. On a cold cache the command compiles the
EKF's kernels in a background process (:mod:`imu._warm`); its compilations are not seen here (the process is
another one), but its CPU time is: the "CPU" line gives this process's and its children's user+system time, which
on a loaded machine is the figure to compare (``--serial`` measures the first run without the background process).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=None, help="numba cache folder (default: a fresh temporary one)")
    ap.add_argument("--serial", action="store_true", help="no background compilation (GYROREF_NO_BACKGROUND_JIT=1)")
    ap.add_argument("log", nargs="?", default=str(ROOT / "data" / "sample-handheld-indoor.mcap"))
    args = ap.parse_args()
    cache = args.cache if args.cache is not None else Path(tempfile.mkdtemp(prefix="gyroref-numba-"))
    os.environ["NUMBA_CACHE_DIR"] = str(cache)
    if args.serial:
        os.environ["GYROREF_NO_BACKGROUND_JIT"] = "1"
    out = Path(tempfile.mkdtemp(prefix="gyroref-first-run-"))

    t0 = time.perf_counter()
    import numba.core.event as ev

    per_module: dict[str, float] = defaultdict(float)
    per_function: dict[str, float] = defaultdict(float)
    counts: dict[str, int] = defaultdict(int)
    stack: list[list[float]] = []  # [start, child time]

    class _Compile(ev.Listener):
        def on_start(self, event: ev.Event) -> None:
            stack.append([time.perf_counter(), 0.0])

        def on_end(self, event: ev.Event) -> None:
            start, child = stack.pop()
            total = time.perf_counter() - start
            if stack:
                stack[-1][1] += total
            disp = event.data["dispatcher"]
            func = disp.py_func
            per_module[func.__module__] += total - child
            name = f"{func.__module__}.{func.__qualname__}"
            per_function[name] += total - child
            counts[name] += 1

    ev.register("numba:compile", _Compile())
    t_import = time.perf_counter()
    from compare.cli import main as cli_main

    t_imported = time.perf_counter()
    sys.argv = ["gyroref", "compare", args.log, "-o", str(out / "x"), "--force"]
    try:
        cli_main()
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise
    wall = time.perf_counter() - t0
    compiled = sum(per_module.values())
    print(f"\nnumba cache {cache}")
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"wall {wall:.1f} s (imports {t_imported - t_import:.1f} s), numba compilation {compiled:.1f} s")
    print(f"CPU (user+sys) {own.ru_utime + own.ru_stime:.1f} s in this process, "
          f"{kids.ru_utime + kids.ru_stime:.1f} s in background processes")
    print("| module | compile s | specialisations |\n|---|---|---|")
    mods = sorted(per_module, key=lambda m: -per_module[m])
    for m in mods:
        n = sum(c for f, c in counts.items() if f.startswith(m + "."))
        print(f"| {m} | {per_module[m]:.1f} | {n} |")
    print("\nslowest functions:")
    for f in sorted(per_function, key=lambda f: -per_function[f])[:15]:
        print(f"  {per_function[f]:6.1f} s  x{counts[f]}  {f}")


if __name__ == "__main__":
    main()
