"""Strict JSON for every file and printout gyroref writes: NaN and ±inf become ``null`` (RFC 8259 has no
NaN), numpy scalars/arrays become plain numbers/lists, paths and other objects their text."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any


def to_strict(obj: Any) -> Any:
    """A copy of ``obj`` made of dict/list/str/int/float/bool/None only, with non-finite floats as None."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): to_strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_strict(v) for v in obj]
    if isinstance(obj, PurePath):
        return str(obj)
    if hasattr(obj, "tolist"):  # numpy scalars and arrays, pandas NA-free arrays
        return to_strict(obj.tolist())
    if hasattr(obj, "item"):
        return to_strict(obj.item())
    try:  # pandas.NA / NaT and friends
        import pandas as pd

        if pd.isna(obj):
            return None
    except (TypeError, ValueError, ImportError):
        pass
    return str(obj)


def dumps(obj: Any, indent: int | None = 2, **kw: Any) -> str:
    """``json.dumps`` of :func:`to_strict` ``(obj)`` with ``allow_nan=False`` (the output is strict JSON)."""
    return json.dumps(to_strict(obj), indent=indent, allow_nan=False, **kw)
