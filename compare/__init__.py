"""gyroref compare: score real-time bias estimates against the smoothed reference; studies; CLI.

Public API (imported lazily so ``gyroref --help`` stays instant):

- metrics: :class:`MetricParams`, :func:`score` -> :class:`Score` (pure functions over bias tables; each score
  states its resolution and a verdict pass / fail / undecided, :func:`judge`).
- targets: :class:`Target` (an independent truth), :func:`static_target` (still periods, :class:`StaticParams`).
- estimators: the :class:`Estimator` protocol, :class:`EkfEstimator`, :class:`DeviceEstimator`,
  :class:`FileEstimator`, peers :class:`VqfEstimator`, :class:`OfflineVqfEstimator`, :class:`FusionEstimator`;
  :func:`get_estimator`, :func:`register_estimator`.
- one log: :func:`compare_log` -> :class:`Comparison` (``table``, ``format_table()``, ``write(outdir)``).
- studies: :class:`LogSpec`, :class:`StudyParams`, :func:`run_study` -> :class:`StudyResult`,
  :func:`write_report`.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "MetricParams": "compare.metrics", "Score": "compare.metrics", "score": "compare.metrics",
    "judge": "compare.metrics", "Target": "compare.reference", "StaticParams": "compare.static",
    "static_target": "compare.static",
    "Estimator": "compare.estimators", "EkfEstimator": "compare.estimators",
    "DeviceEstimator": "compare.estimators", "FileEstimator": "compare.estimators",
    "get_estimator": "compare.estimators", "register_estimator": "compare.estimators",
    "VqfEstimator": "compare.peers", "OfflineVqfEstimator": "compare.peers", "FusionEstimator": "compare.peers",
    "CompareParams": "compare.comparison", "Comparison": "compare.comparison", "compare_log": "compare.comparison",
    "LogSpec": "compare.study", "StudyParams": "compare.study", "StudyResult": "compare.study",
    "run_study": "compare.study", "write_report": "compare.report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'compare' has no attribute '{name}'")
