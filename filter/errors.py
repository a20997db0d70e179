"""The one exception type of :mod:`filter`."""

from __future__ import annotations


class FilterError(RuntimeError):
    """The filter cannot run on this input/parameters: the message names the cause and the parameter to change."""
