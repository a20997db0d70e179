"""Is a walk's final EKF error memory of its start-up transient, or what its data says? (issue 17 items 2-3)

    nice .venv/bin/python bench/start_transient.py [--walks TEXT] [--sigma0 5,0.5,0.1] [--tyrex DIR]

Per tyrex walk (all, or those whose name contains ``--walks``): the gyro with the walk's mocap bias removed
(``reference_mocap.csv``; the true bias is then ~0 within the reference's half-spread), run with the initial bias
1σ ``gyro_bias_sigma0`` = each of ``--sigma0`` (deg/s; 5 is the default). Printed: the final estimate (mean of the
last 10 s, deg/s, = its error) and the reported σ. When the 0.1-deg/s start stays near 0 while the 5-deg/s start
ends far off with a small σ, the later data fits both: the error is the transient's, and the σ is not what the
data can tell.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate import DEFAULT_TYREX, FILTER_TAIL_S, _short, read_reference


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tyrex", type=Path, default=DEFAULT_TYREX)
    ap.add_argument("--walks", default="")
    ap.add_argument("--sigma0", default="5,0.5,0.1", help="initial bias 1σ values, deg/s")
    a = ap.parse_args(argv)
    import imu
    from compare.examples import tyrex_walks
    from filter import FilterParams, run
    from imu.columns import BIAS, SIGMA, T_NS

    refs = read_reference(a.tyrex)
    s0s = [float(v) for v in a.sigma0.split(",")]
    print("| walk | " + " | ".join(f"σ0 {s:g}: final x/y/z (σ) deg/s" for s in s0s) + " |")
    print("|---|" + "---|" * len(s0s))
    for spec in tyrex_walks(a.tyrex):
        seq = Path(spec.source).name
        if a.walks not in seq or seq not in refs:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = imu.read(spec.source)
            g = rec.gyro
            rec = dataclasses.replace(rec, gyro=dataclasses.replace(g, values=g.values - np.radians(refs[seq][0])))
            cells = []
            for s0 in s0s:
                tb = run(rec, FilterParams(gyro_bias_sigma0=math.radians(s0))).table
                t = (tb[T_NS].to_numpy() - rec.t0_ns) * 1e-9
                tail = t >= t[-1] - FILTER_TAIL_S
                b = np.degrees(tb[list(BIAS)].to_numpy()[tail].mean(axis=0))
                s = np.degrees(tb[list(SIGMA)].to_numpy()[tail].mean(axis=0))
                cells.append("/".join(f"{v:+.2f}" for v in b) + " (" + "/".join(f"{v:.2f}" for v in s) + ")")
        print(f"| {_short(seq)} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
