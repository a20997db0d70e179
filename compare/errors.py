"""The one exception type of :mod:`compare`."""

from __future__ import annotations


class CompareError(RuntimeError):
    """A scoring, study or report problem: the message names the log/estimator and the setting to change."""
