"""Compile kernel groups in a background process on a cold first run, so that compilation uses both cores.

A command that will run several kernel groups one after the other (``gyroref compare``: the smoother, then the EKF)
calls :func:`warm_in_background` at its start with the groups it will need later and the warm-up function of each
(``"module:function"``, e.g. ``"filter.warmup:warm_kernel"``, a function that calls the group's public entry point on
a tiny synthetic input of exactly the real call's argument types). A child process per group (``python -c``, same
interpreter, same ``NUMBA_CACHE_DIR``) runs it and fills numba's cache folder while this process reads the log and
compiles the first group; before it needs a group the caller joins it (:func:`wait_for`), and numba then loads the
group's kernels from the cache instead of compiling them.

Only when the cache is cold for the group (no numba index file ``*.nbi`` for any module of the group's package in
the cache folder, see :func:`is_cold`) and the cache folder is writable; never on a warm cache;
``GYROREF_NO_BACKGROUND_JIT=1`` turns it off. If the child fails or is killed nothing is lost: the main process
compiles what it finds missing, as without it. Study workers never start one (only the ``compare`` command does).
One notice line says it: ``gyroref: compiling the detectors' kernels and the EKF's kernels in the background ...``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from imu import _jit

#: environment variable that turns the background compilation off (any value but "" and "0").
OFF_ENV = "GYROREF_NO_BACKGROUND_JIT"


def _package_dir(group: str) -> Path | None:
    """The source folder of a group's package (``'filter'`` -> ``.../filter``), None if it cannot be found."""
    try:
        spec = importlib.util.find_spec(group)
    except (ImportError, ValueError):
        return None
    if spec is None or spec.origin is None:
        return None
    return Path(spec.origin).resolve().parent


def group_cache_dir(group: str) -> Path | None:
    """Where numba caches the kernels of ``group``'s package folder: numba's user-cache-folder layout,
    ``<cache>/<folder name>_<sha1 of the folder's absolute path>`` (``numba.core.caching``)."""
    src = _package_dir(group)
    if src is None:
        return None
    sub = "_".join([src.name, hashlib.sha1(str(src).encode()).hexdigest()])
    return _jit.cache_dir() / sub


def is_cold(group: str) -> bool:
    """True when the cache holds no index file for any module of ``group``'s package folder (nothing compiled
    yet). A cache made by another source version still counts as warm (numba recompiles what changed)."""
    d = group_cache_dir(group)
    return d is not None and not any(d.glob("*.nbi"))


def _writable(path: Path) -> bool:
    """The cache folder exists (or can be made) and can be written to."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK)


@dataclass
class WarmHandle:
    """Background warm-up processes, one per group (``processes``: group -> process); :meth:`join` waits for them
    (returns the exit codes of those it waited for)."""

    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(self.processes)

    def join(self, group: str | None = None) -> dict[str, int]:
        """Wait for ``group``'s process (None: all of them); their exit codes."""
        names = list(self.processes) if group is None else [group] if group in self.processes else []
        return {g: self.processes[g].wait() for g in names}

    def stop(self) -> None:
        """Kill the processes still running (the command ended early: an error or Ctrl-C); nothing is pending
        for their groups afterwards (a next command in this process checks the cache again)."""
        for g, proc in self.processes.items():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            if _pending.get(g) is self:
                del _pending[g]


_pending: dict[str, WarmHandle] = {}


def background_notice(groups: Sequence[str]) -> str:
    """One line for the groups compiled in the background; the time is the longest one's (they run in parallel)."""
    whats = [_jit.GROUPS[g][0] for g in groups]
    what = whats[0] if len(whats) == 1 else ", ".join(whats[:-1]) + " and " + whats[-1]
    seconds = max(_jit.GROUPS[g][1] for g in groups)
    return f"gyroref: compiling {what} in the background (first run only, ~{seconds:.0f} s)..."


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(_jit.cache_dir())
    env["GYROREF_QUIET_JIT"] = "1"
    env[OFF_ENV] = "1"  # the child never starts one itself
    root = str(Path(__file__).resolve().parents[1])  # the folder holding imu/ (a source tree or site-packages)
    env["PYTHONPATH"] = os.pathsep.join([root, env["PYTHONPATH"]]) if env.get("PYTHONPATH") else root
    return env


def warm_in_background(warmers: Mapping[str, str], *, quiet: bool | None = None) -> WarmHandle:
    """Start one process per cold group of ``warmers`` (group -> a key of :data:`imu._jit.GROUPS`, value the group's
    warm-up function ``"module:function"``); returns their handle (with no process when every group is warm or the
    feature is off). Prints one notice line for the groups started unless ``GYROREF_QUIET_JIT`` is set."""
    if os.environ.get(OFF_ENV, "") not in ("", "0"):
        return WarmHandle()
    cold = {g: w for g, w in warmers.items() if g not in _pending and is_cold(g)}
    if not cold or not _writable(_jit.cache_dir()):  # (numba cannot cache: every run would compile twice)
        return WarmHandle()
    code = "import sys\nfrom imu._warm import run_warmer\nrun_warmer(sys.argv[1])\n"
    env = _child_env()
    handle = WarmHandle({g: subprocess.Popen([sys.executable, "-c", code, spec], env=env, stdin=subprocess.DEVNULL,
                                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                         for g, spec in cold.items()})
    for g in cold:
        _pending[g] = handle
    if quiet is None:
        quiet = os.environ.get("GYROREF_QUIET_JIT", "") not in ("", "0")
    if not quiet:
        _jit.say(background_notice(list(cold)))
    return handle


def wait_for(group: str) -> int | None:
    """Before running ``group``'s kernels: wait for its background warm-up, if one was started in this process
    (returns its exit code; None when there was none). A no-op on a warm cache and in study workers."""
    handle = _pending.pop(group, None)
    if handle is None:
        return None
    return handle.join(group).get(group)


def run_warmer(spec: str) -> None:
    """Run one ``"module:function"`` warm-up in this process (what the background process does)."""
    mod, fn = spec.split(":")
    getattr(importlib.import_module(mod), fn)()
