"""The one exception type of :mod:`imu`."""

from __future__ import annotations


class ImuError(ValueError):
    """Bad or unreadable input: the message names the file, topic/stream, time or index, and what to change."""
