"""Real-walk test helpers: a walk that misses the protocol's tolerance is a strict xfail naming the measured miss."""

from __future__ import annotations

import pytest


def known_miss(seq: str, measured: str):  # -> a pytest ParameterSet
    """``seq`` as a parameter marked ``xfail(strict=True)``: the test must keep failing on it (a pass is reported
    as a failure, so the mark is removed when the walk is fixed); ``measured`` names the miss."""
    return pytest.param(seq, marks=pytest.mark.xfail(strict=True, reason=f"known miss, measured {measured}"))
