"""numba for gyroref's kernels: compiled kernels cached in a user cache folder, and a one-line notice when compiling.

Every kernel module imports numba through this module (``from imu._jit import numba``). Importing it (``import imu``
does) sets where numba caches compiled kernels, before numba is first imported: ``NUMBA_CACHE_DIR`` if the user
set it, else ``$XDG_CACHE_HOME/gyroref/numba/<key>`` (``~/.cache`` without ``XDG_CACHE_HOME``; ``<key>`` a hash of
the kernel packages' sources, :func:`source_key`, so that no stale compiled helper survives a change) — a user
folder, never inside the source tree or site-packages (which may be read-only, and which numba would otherwise fill
with ``__pycache__`` files). The variable is set in ``os.environ`` so that study workers (Dask processes) use the
same folder; if numba was already imported without it, numba's config is set instead (caches are located when a
kernel is decorated).

The first time a process compiles a kernel group (the cache is cold or the source changed — numba compiles only
then, so this costs nothing on a warm cache), one line goes to stderr with the expected time, e.g.
``gyroref: compiling the smoother's kernels (first run only, ~25 s)...``. ``GYROREF_QUIET_JIT=1`` silences it.
"""

from __future__ import annotations

import hashlib
import os
import sys
import threading
from pathlib import Path
from typing import Any

#: the kernel groups that announce their compilation: module prefix -> (what, expected seconds on a cold cache on
#: 2 free cores, numba 0.68; issue 15 and ``bench/bench_first_run.py``, which gives 1.5–3× these on a loaded machine).
#: The EKF's figure is the CPU time of ``filter.warmup.warm_kernel`` on a fresh cache measured on a loaded machine
#: (39 s user+sys for the one-EKF kernel, 2026-12-25), which overstates the time on free cores.
GROUPS: dict[str, tuple[str, float]] = {
    "imu.io": ("the log reader's kernels", 3.0),
    "imu.detect": ("the detectors' kernels", 15.0),
    "smoother": ("the smoother's kernels", 30.0),
    "filter": ("the EKF's kernels", 40.0),
}


#: the packages whose sources key the cache folder (every kernel module lives in one of them).
KERNEL_PACKAGES = ("imu", "smoother", "filter")


def source_key(root: Path | None = None) -> str:
    """16 hex digits of a SHA-256 over every ``.py`` file of :data:`KERNEL_PACKAGES` (path and bytes) under ``root``
    (default: the folder these packages are installed in).

    numba's cache checks only the source file of the function it caches: a kernel that calls a compiled helper
    from another module keeps running the old helper after that module changes. Keying the folder on all the
    kernel packages' sources makes any change (an upgrade, an edit in a checkout) start from a cold cache."""
    root = Path(__file__).resolve().parents[1] if root is None else root
    h = hashlib.sha256()
    for pkg in KERNEL_PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where compiled kernels are cached: ``NUMBA_CACHE_DIR`` if set, else
    ``$XDG_CACHE_HOME/gyroref/numba/<source_key()>`` (``XDG_CACHE_HOME`` defaulting to ``~/.cache``)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gyroref" / "numba" / source_key()


def configure_cache() -> Path:
    """Point numba's cache at :func:`cache_dir` unless the user chose a folder; idempotent, imports nothing."""
    path = cache_dir()
    os.environ.setdefault("NUMBA_CACHE_DIR", str(path))
    nb = sys.modules.get("numba")
    if nb is not None and not nb.config.CACHE_DIR:  # numba imported before us, without NUMBA_CACHE_DIR
        nb.config.CACHE_DIR = str(path)
    return path


def group_of(module: str) -> str | None:
    """The kernel group (a key of :data:`GROUPS`) of a module name, or None for a module not gyroref's."""
    for prefix in GROUPS:
        if module == prefix or module.startswith(prefix + "."):
            return prefix
    return None


def say(line: str) -> None:
    """One line on stderr, above a running progress bar (tqdm's ``write``) when there is one."""
    tq = sys.modules.get("tqdm")
    if tq is not None and hasattr(tq, "tqdm"):
        tq.tqdm.write(line, file=sys.stderr)
    else:
        print(line, file=sys.stderr, flush=True)


def notice(group: str) -> str:
    what, seconds = GROUPS[group]
    return f"gyroref: compiling {what} (first run only, ~{seconds:.0f} s)..."


_announced: set[str] = set()
_lock = threading.Lock()
_depth = threading.local()
_installed = False


def _install_notice() -> None:
    """Register a listener on numba's compile event: the first top-level compilation of a group prints its notice."""
    global _installed
    import numba.core.event as ev

    class _Notice(ev.Listener):
        def on_start(self, event: ev.Event) -> None:
            depth = getattr(_depth, "n", 0)
            _depth.n = depth + 1
            if depth or os.environ.get("GYROREF_QUIET_JIT", "") not in ("", "0"):
                return
            group = group_of(getattr(event.data["dispatcher"].py_func, "__module__", "") or "")
            if group is None:
                return
            with _lock:
                if group in _announced:
                    return
                _announced.add(group)
            say(notice(group))

        def on_end(self, event: ev.Event) -> None:
            _depth.n = getattr(_depth, "n", 1) - 1

    with _lock:
        if _installed:
            return
        _installed = True
    ev.register("numba:compile", _Notice())


def __getattr__(name: str) -> Any:
    """``from imu._jit import numba``: numba, imported on first use with the cache configured and the notice on."""
    if name != "numba":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    configure_cache()
    import numba

    _install_notice()
    return numba


configure_cache()
