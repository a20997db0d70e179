"""The plain-Python path: a compiled function's own source run uncompiled.

:func:`uncompiled` returns the Python function behind a numba dispatcher (its ``py_func``) rebound so that every
dispatcher it calls — the event functions, the helpers they call, down to :func:`imu.rotations.quat_dcm_into` —
is itself the uncompiled twin: the same source, run by the interpreter on numpy arrays. Tests compare it with the
compiled run (``FilterParams.kernel = 'python'``); it is a few hundred times slower (~0.3 ms per gyro sample).
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

from numba.core.dispatcher import Dispatcher

_TWINS: dict[int, Callable[..., Any]] = {}


def uncompiled(fn: Any) -> Callable[..., Any]:
    """The uncompiled twin of the numba dispatcher ``fn`` (a plain function is returned as it is)."""
    if not isinstance(fn, Dispatcher):
        return fn
    key = id(fn)
    if key in _TWINS:
        return _TWINS[key]
    py = fn.py_func
    glb: dict[str, Any] = {}
    twin = types.FunctionType(py.__code__, glb, py.__name__, py.__defaults__, py.__closure__)
    _TWINS[key] = twin  # before the globals: recursive and mutually recursive calls find it
    for name, value in py.__globals__.items():
        glb[name] = uncompiled(value) if isinstance(value, Dispatcher) else value
    return twin
