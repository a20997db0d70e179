"""Shared fixtures: where the real recordings are (``../shared/data/real`` beside the repo), and the CI rule that
no test may skip.

Without the recordings the tests that need them skip politely (``python -m pytest -n 2 -q`` on a plain checkout).
With ``GYROREF_REQUIRE_ALL=1`` (set by ``.ci/run``) every skip — a missing recording, a missing Chromium, a
``skipif`` — is reported as a failure, so CI cannot pass by not running a test. An ``xfail(strict=True)`` is not a
skip: it is a documented, measured miss and stays as it is.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GYROREF_SHARED", ROOT.parent / "shared"))
REAL = SHARED / "data" / "real"
TYREX = REAL / "tyrex-smartphone-attitude"
DATA = ROOT / "data"
REQUIRE_ALL = os.environ.get("GYROREF_REQUIRE_ALL", "") not in ("", "0")
# The one-line "compiling ... (first run only)" notice (imu/_jit.py) fires in whichever test first compiles a kernel
# group on a cold cache (a fresh CI checkout): off, so that tests asserting a command's exact output do not depend
# on the order the tests run in.
os.environ.setdefault("GYROREF_QUIET_JIT", "1")
# No background compilation of the EKF's kernels from `gyroref compare` tests (imu/_warm.py): on a cold cache every
# xdist worker would start its own; tests/test_warm.py turns it on for its subprocess.
os.environ.setdefault("GYROREF_NO_BACKGROUND_JIT", "1")


def _no_skip(report: pytest.TestReport | pytest.CollectReport) -> None:
    if REQUIRE_ALL and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"skipped, but GYROREF_REQUIRE_ALL=1 forbids skips: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _no_skip(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _no_skip(outcome.get_result())


@pytest.fixture(scope="session")
def real_dir() -> Path:
    if not REAL.exists():
        pytest.skip(f"real recordings not found at {REAL} (set GYROREF_SHARED)")
    return REAL


@pytest.fixture(scope="session")
def tyrex_dir() -> Path:
    if not TYREX.exists():
        pytest.skip(f"tyrex recordings not found at {TYREX} (set GYROREF_SHARED)")
    return TYREX


@pytest.fixture(scope="session")
def protocol_tolerance_deg_s(tyrex_dir: Path) -> Callable[[str], float]:
    """The protocol's goal for a real tyrex walk's bias against the mocap-derived bias, per axis, one rule for every
    walk: 0.25 deg/s plus the walk's half-spread (the reference's own accuracy, ``reference_mocap.csv``); 0.6 deg/s
    on running walks (the Nexus 5's ±2 g clips 12–23 % of their accelerometer samples)."""
    import pandas as pd

    half = pd.read_csv(tyrex_dir / "reference_mocap.csv").set_index("sequence")["half_spread_deg_s"]

    def tolerance(seq: str) -> float:
        return 0.6 if "Running" in seq else 0.25 + float(half[seq])

    return tolerance
