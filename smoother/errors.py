"""The one exception type of :mod:`smoother`."""

from __future__ import annotations


class SmootherError(RuntimeError):
    """The smoother cannot produce a reference: the message names the cause and the parameter to change."""
