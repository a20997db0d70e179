"""Built-in studies: ``paper-sim`` (the paper's protocol on the simulator) and ``real`` (the real recordings).

``real`` looks in ``real_dir`` (default: ``$GYROREF_REAL_DIR`` or ``<repo>/../shared/data/real``) for the tyrex
walks (Android and iOS) that have Qualisys truth (device, walker, carry mode and environment from the tyrex
reader's :func:`imu.io.tyrex.sequence_info`) and the other real recordings listed in :data:`REAL_LOGS`.
"""

from __future__ import annotations

import os
from pathlib import Path

from compare.errors import CompareError
from compare.study import LogSpec
from imu.io.tyrex import qualisys_file, sequence_info

MODES = ("handheld", "phoning", "dangling", "pocket", "belt", "backpack")
ENVIRONMENTS = ("outdoor", "indoor")

#: Other real recordings (relative path, name, device, mode, environment).
REAL_LOGS = (
    ("xio-fusion-handheld/sensor_data.csv", "xio-fusion-handheld", "x-io", "handheld-rotations", "lab"),
    ("broad/05_undisturbed_slow_rotation_with_breaks_B.hdf5", "broad-05-slow", "myon", "handheld-rotations", "lab"),
    ("broad/09_undisturbed_fast_rotation_with_breaks_B.hdf5", "broad-09-fast", "myon", "handheld-rotations", "lab"),
)


def paper_sim(seed: int = 0, duration_s: float | None = None) -> list[LogSpec]:
    """The 12 paper-protocol scenarios ``<mode>-<environment>`` (one seed each)."""
    tail = f":seed={seed}" + (f":duration={duration_s:g}" if duration_s else "")
    return [LogSpec(f"sim:{m}-{e}{tail}", name=f"{m}-{e}", mode=m, environment=e)
            for e in ENVIRONMENTS for m in MODES]


def default_real_dir() -> Path:
    env = os.environ.get("GYROREF_REAL_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"


def tyrex_walks(tyrex_dir: str | Path) -> list[LogSpec]:
    """The tyrex walks with Qualisys truth in ``tyrex_dir`` (``android/*``, ``ios/*``; not the static
    ``calib_*`` recordings), sorted by sequence name; labels from the sequence name (the reader's convention):
    ``device`` = the model name, ``mode`` = the carry mode, ``environment`` = indoor / indoor-disturbed."""
    d = Path(tyrex_dir)
    seqs = [p for sub in ("android", "ios") if (d / sub).is_dir() for p in (d / sub).iterdir() if p.is_dir()]
    out = []
    for seq in sorted(seqs, key=lambda p: p.name):
        info = sequence_info(seq)
        if "walker" not in info or qualisys_file(seq) is None:
            continue
        out.append(LogSpec(str(seq), name=f"tyrex-{seq.name}", device=str(info["device"]),
                           mode=str(info["carry_mode"]), environment=str(info["environment"])))
    return out


def real(real_dir: str | Path | None = None) -> list[LogSpec]:
    """The real recordings found in ``real_dir`` (see the module docstring)."""
    d = Path(real_dir) if real_dir is not None else default_real_dir()
    if not d.is_dir():
        raise CompareError(f"real recordings folder {d} not found; pass --real-dir or set GYROREF_REAL_DIR")
    specs = []
    specs.extend(tyrex_walks(d / "tyrex-smartphone-attitude"))
    for rel, name, device, mode, env in REAL_LOGS:
        if (d / rel).exists():
            specs.append(LogSpec(str(d / rel), name=name, device=device, mode=mode, environment=env))
    if not specs:
        raise CompareError(f"no real recordings found in {d}")
    return specs


EXAMPLES = {"paper-sim": "the paper's protocol on the simulator: 6 modes x outdoor/indoor",
            "real": "the real recordings in ../shared/data/real (tyrex Nexus 5 and iPhone 4S walks, x-io, BROAD)"}
