"""Background compilation on a cold kernel cache (imu/_warm.py) and the EKF's warm-up (filter/warmup.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import filter as ekf
from filter.warmup import warm, warm_detectors, warm_kernel, warmup_log
from imu import _warm
from imu.columns import BIAS

ROOT = Path(__file__).resolve().parents[1]


def test_cold_means_no_index_file_in_the_groups_cache_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv(_warm.OFF_ENV, raising=False)
    d = _warm.group_cache_dir("filter")
    assert d is not None and d.parent == tmp_path
    assert d.name.startswith("filter_") and len(d.name) == len("filter_") + 40  # folder name + sha1 (numba's layout)
    assert _warm.is_cold("filter")
    d.mkdir()
    (d / "kernel._kernel-1.py311.nbc").write_bytes(b"")  # a data file without its index is still cold
    assert _warm.is_cold("filter")
    (d / "kernel._kernel-1.py311.nbi").write_bytes(b"")
    assert not _warm.is_cold("filter")
    assert _warm.is_cold("smoother")  # another package's folder
    # warm cache: no process, nothing pending
    h = _warm.warm_in_background({"filter": "filter.warmup:warm_kernel"}, quiet=True)
    assert h.groups == () and h.join() == {}
    assert _warm.wait_for("filter") is None


def test_off_switch_starts_no_process(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv(_warm.OFF_ENV, "1")
    assert _warm.is_cold("filter")
    h = _warm.warm_in_background({"filter": "filter.warmup:warm_kernel"}, quiet=True)
    assert h.groups == () and _warm.wait_for("filter") is None


def test_unwritable_cache_starts_no_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/proc/gyroref-numba")  # cannot be created, even by root
    monkeypatch.delenv(_warm.OFF_ENV, raising=False)
    assert _warm.is_cold("filter")
    h = _warm.warm_in_background({"filter": "filter.warmup:warm_kernel"}, quiet=True)
    assert h.groups == () and _warm.wait_for("filter") is None


def test_a_stopped_warmup_leaves_nothing_pending(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An error in the command: run_compare stops the process; a later command checks the cache afresh."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv(_warm.OFF_ENV, raising=False)
    h = _warm.warm_in_background({"filter": "time:sleep"}, quiet=True)  # a stand-in that fails (no argument)
    assert h.groups == ("filter",)
    h.stop()
    assert h.processes["filter"].poll() is not None and _warm.wait_for("filter") is None
    h = _warm.warm_in_background({"filter": "time:time", "smoother": "time:sleep"}, quiet=True)  # started again
    assert h.groups == ("filter", "smoother")
    assert _warm.wait_for("filter") == 0 and _warm.wait_for("filter") is None  # joined once
    assert _warm.wait_for("smoother") == 1  # a failed warm-up: its exit code (the main process compiles instead)


def test_background_notice_names_the_group_and_time() -> None:
    from imu._jit import GROUPS

    ekf_s = GROUPS["filter"][1]
    assert GROUPS["imu.detect"][1] < ekf_s  # the notice gives the slowest group's time
    assert _warm.background_notice(["filter"]) == (
        f"gyroref: compiling the EKF's kernels in the background (first run only, ~{ekf_s:.0f} s)...")
    assert _warm.background_notice(["imu.detect", "filter"]) == (
        "gyroref: compiling the detectors' kernels and the EKF's kernels in the background "
        f"(first run only, ~{ekf_s:.0f} s)...")


_CHILD = """
import json, sys
import numba.core.event as ev
from imu import _warm
compiled = []
class L(ev.Listener):
    def on_start(self, e): pass
    def on_end(self, e): compiled.append(e.data["dispatcher"].py_func.__module__)
from compare.commands import EKF_WARMUPS
h = _warm.warm_in_background(EKF_WARMUPS, quiet=True)
rc = [_warm.wait_for(g) for g in EKF_WARMUPS]
ev.register("numba:compile", L())
import filter as ekf
from filter.warmup import warmup_log
from imu.columns import BIAS
tr = ekf.run(warmup_log(), ekf.FilterParams())
print(json.dumps({"started": list(h.groups), "rc": rc, "compiled": sorted(set(compiled)),
                  "bias": tr.table[list(BIAS)].to_numpy().tolist()}))
"""


@pytest.mark.slow
def test_background_warmup_fills_the_cache_and_the_real_run_loads_it(tmp_path: Path) -> None:
    """A fresh cache: the two background processes of ``gyroref compare`` compile the causal detectors and the EKF
    (one cold compile, ~1 min CPU); the following real run (detectors included) in the main process compiles none
    of the filter's or the detectors' kernels and gives the same track as a run in this (test) process, bit for bit
    (the same compiled code, loaded from the cache)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT), GYROREF_QUIET_JIT="1")
    env.pop(_warm.OFF_ENV, None)
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, cwd=tmp_path,
                         timeout=1800)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["started"] == ["imu.detect", "filter"] and res["rc"] == [0, 0]
    assert [m for m in res["compiled"] if m.startswith(("filter", "imu"))] == []
    src = tmp_path / next(p.name for p in tmp_path.iterdir() if p.name.startswith("filter_"))
    assert any(p.name.startswith("kernel.") for p in src.glob("*.nbi"))
    tr = ekf.run(warmup_log(), ekf.FilterParams())
    bias = tr.table[list(BIAS)].to_numpy()
    assert bias.shape[1] == 3 and len(bias) > 10
    np.testing.assert_array_equal(np.asarray(res["bias"]), bias)  # exact: identical code and inputs


def test_warm_returns_an_ok_track_on_the_seeded_log() -> None:
    tr = warm()
    assert tr.status == "ok"
    assert warm_kernel().status == "ok"
    inp = warm_detectors()
    assert inp.quasi_static.dtype == bool and inp.qsmf_id.dtype == np.int64
    rec = warmup_log()
    assert rec.accel.saturated is not None and not rec.accel.saturated.any()
    assert not rec.accel.saturated.flags.writeable  # read-only like a reader's, so the same kernel specialisation
    bias = tr.table[list(BIAS)].to_numpy()
    # 4 s of a hand-turned log with true bias (0.05, -0.05, 0.05) rad/s: the estimate moves from 0 towards it
    assert np.all(np.isfinite(bias))
    assert float(np.abs(bias[-1] - np.array([0.05, -0.05, 0.05])).max()) < 0.05


def test_cache_folder_is_keyed_on_the_kernel_sources(tmp_path, monkeypatch) -> None:
    """numba checks only the cached function's own file: the folder's key changes with any kernel package's source,
    so a changed helper in another module can never be served from a stale cache."""
    from imu import _jit

    for pkg in _jit.KERNEL_PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "k.py").write_text("x = 1\n")
    k0 = _jit.source_key(tmp_path)
    assert k0 == _jit.source_key(tmp_path) and len(k0) == 16
    (tmp_path / "filter" / "k.py").write_text("x = 2\n")
    assert _jit.source_key(tmp_path) != k0
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert _jit.cache_dir() == tmp_path / "cache" / "gyroref" / "numba" / _jit.source_key()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert _jit.cache_dir() == tmp_path / "mine"  # the user's choice, as given
