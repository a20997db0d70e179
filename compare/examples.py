"""Built-in studies: ``paper-sim`` (the paper's protocol on the simulator) and ``real`` (the real recordings).

``real`` looks in ``real_dir`` (default: ``$GYROREF_REAL_DIR`` or ``<repo>/../shared/data/real``) for the tyrex
Nexus 5 walks that have Qualisys truth (labels from the sequence names) and the other real recordings listed in
:data:`REAL_LOGS`.
"""

from __future__ import annotations

import os
from pathlib import Path

from compare.errors import CompareError
from compare.study import LogSpec

MODES = ("handheld", "phoning", "dangling", "pocket", "belt", "backpack")
ENVIRONMENTS = ("outdoor", "indoor")

#: tyrex sequence-name part -> carry mode (running walks keep their own mode names).
TYREX_MODES = {"Texting": "handheld", "AR": "handheld", "Phoning": "phoning", "Swinging": "dangling",
               "FrontPocket": "pocket", "BackPocket": "pocket", "RunningHand": "running-hand",
               "RunningPocket": "running-pocket"}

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


def real(real_dir: str | Path | None = None) -> list[LogSpec]:
    """The real recordings found in ``real_dir`` (see the module docstring)."""
    d = Path(real_dir) if real_dir is not None else default_real_dir()
    if not d.is_dir():
        raise CompareError(f"real recordings folder {d} not found; pass --real-dir or set GYROREF_REAL_DIR")
    specs = []
    tyrex = d / "tyrex-smartphone-attitude" / "android"
    if tyrex.is_dir():
        qualisys = tyrex.parent / "qualisys"
        walks = [p for p in tyrex.iterdir() if p.is_dir() and (qualisys / f"{p.name}.mat.gz").exists()]
        for seq in sorted(walks):  # the walks (with mocap truth); not the static calib_* recordings
            parts = seq.name.split("_")  # e.g. Thibaud_Nexus5_NoDist_Phoning
            kind = parts[-1]
            env = "indoor-disturbed" if "Dist" in parts and "NoDist" not in parts else "indoor"
            specs.append(LogSpec(str(seq), name=f"tyrex-{'-'.join(parts[2:])}", device="nexus5",
                                 mode=TYREX_MODES.get(kind, kind.lower()), environment=env))
    for rel, name, device, mode, env in REAL_LOGS:
        if (d / rel).exists():
            specs.append(LogSpec(str(d / rel), name=name, device=device, mode=mode, environment=env))
    if not specs:
        raise CompareError(f"no real recordings found in {d}")
    return specs


EXAMPLES = {"paper-sim": "the paper's protocol on the simulator: 6 modes x outdoor/indoor",
            "real": "the real recordings in ../shared/data/real (tyrex Nexus 5 walks, x-io, BROAD)"}
