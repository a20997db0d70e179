"""Helpers for the smoother tests: the smoother's pipeline in one of its internal modes."""

from __future__ import annotations

from imu.recording import Recording
from smoother import Reference, SmootherParams
from smoother.inputs import Mode
from smoother.smooth import _apply_time_offsets, _smooth_window


def solve(rec: Recording, mode: Mode | None = None, params: SmootherParams | None = None) -> Reference:
    """:func:`smoother.smooth` on a log within one window without the final split-half check (the sigma then
    carries the unit weight and residual correlation only), in the internal ``mode`` (default: as ``smooth``
    decides it for a log it does not split: the misalignment from the log, the walk unscaled)."""
    p = SmootherParams() if params is None else params
    m = Mode(rw_unscaled=True) if mode is None else mode
    return _smooth_window(_apply_time_offsets(rec, p, {}), p, m, False, {})
