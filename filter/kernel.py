"""The batch event loop of the EKF, compiled with numba: :func:`_kernel` merges the three sample streams in the
order of ``kind``/``index``, calls the event functions of :mod:`filter.events` (the predict and update math,
written once) and writes the output epochs. :func:`run_numba` runs it over prepared inputs; :func:`run_python`
runs the same source uncompiled (:mod:`filter.plain`).

What the event functions do per sample is described in :mod:`filter.events`; the transition is hand-written
sparse — the non-identity blocks of Φ = I + Σ F_k dt (``Σ f_n dt``, ``Σ C D⁻¹ dt``, …) are accumulated per gyro
sample and Φ P Φᵀ is applied as row operations on those blocks only (:mod:`filter.kernel_linalg`) — and the
small matrices are plain loops. The error state is 27 (28 nominal, with the gyro misalignment states); with the
magnetometer, P and x gain the relative magnetometer update's extra rows (:mod:`filter.kstate`); the outputs are
the leading 27 states. All numbers come in one typed record (:class:`filter.coeffs.Coefficients`).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from filter.coeffs import Coefficients, check, coefficients
from filter.errors import FilterError
from filter.events import on_accel, on_gyro, on_mag, write_epoch
from filter.health import COUNT_KEYS
from filter.kstate import I_INIT, I_N_OUT, NE, KState, borrowed, initial_variances, new_state
from filter.model import sustained_clipping
from filter.params import FilterParams
from filter.run import FilterInputs, KernelOutput

COUNT_NAMES = COUNT_KEYS


@numba.njit(cache=True, nogil=True)
def _kernel(kind, index, t_gyro, t_gyro_ns, gyro, qs, t_accel, accel, asat, asus, t_mag, mag, pid, cf, S,
            out_t, out_x, out_sig, out_flags, out_cum):  # pragma: no cover - numba
    """The event loop over the merged streams (``kind`` 0 gyro, 1 accelerometer, 2 magnetometer; ``index`` the
    sample within its stream); fills the out_* arrays (``out_cum`` (K, 16): :data:`filter.health.CUM_COLUMNS`)
    and returns the number of output epochs (−1: gyro time not increasing). ``cf``: the coefficient record,
    ``S``: the state (:func:`filter.kstate.new_state`), updated in place."""
    S = borrowed(S)  # unmanaged views: no reference counting per call (the caller holds S)
    for e in range(kind.shape[0]):
        k = kind[e]
        i = index[e]
        if k == 0:
            if on_gyro(S, cf, t_gyro[i], gyro[i], qs[i]) < 0:
                return -1
            if S.i[I_INIT]:
                write_epoch(S, cf, t_gyro[i], t_gyro_ns[i], out_t, out_x, out_sig, out_flags, out_cum)
        elif k == 1:
            on_accel(S, cf, accel[i], asat[i], asus[i])
        else:
            on_mag(S, cf, t_mag[i], mag[i], pid[i])
    return S.i[I_N_OUT]


def _readonly(a: np.ndarray, dtype: type) -> np.ndarray:
    """A read-only C-contiguous view of ``a`` as ``dtype`` (a copy only when the layout or type differs): numba
    compiles :func:`_kernel` once per combination of argument types, writable or not included, so every input
    reaches it as one type whatever the reader or the caller made."""
    v: np.ndarray = np.ascontiguousarray(a, dtype).view()
    v.flags.writeable = False
    return v


def run_numba(inp: FilterInputs, params: FilterParams, coeffs: Coefficients | None = None) -> KernelOutput:
    """The compiled event loop over prepared inputs (``coeffs``: the record of every number, default
    :func:`filter.coeffs.coefficients` of ``params``)."""
    return _run(_kernel, inp, params, coeffs)


def run_python(inp: FilterInputs, params: FilterParams, coeffs: Coefficients | None = None) -> KernelOutput:
    """The same event loop uncompiled (:func:`filter.plain.uncompiled`: every event function's Python source, the
    helpers it calls too): the plain-Python path for tests, a few hundred times slower than :func:`run_numba`."""
    from filter.plain import uncompiled

    return _run(uncompiled(_kernel), inp, params, coeffs)


def _run(kernel: Any, inp: FilterInputs, params: FilterParams, coeffs: Coefficients | None) -> KernelOutput:
    cf = check(coefficients(params) if coeffs is None else coeffs)
    S: KState = new_state(cf, float(inp.gravity), float(inp.gyro_rate_hz), initial_variances(cf))
    duration = float(inp.t_gyro[-1] - inp.t_gyro[0]) if len(inp.t_gyro) else 0.0
    n_max = int(duration * cf.output_hz) + 16
    out_t = np.zeros(n_max, np.int64)
    out_x = np.zeros((n_max, NE + 1))
    out_sig = np.zeros((n_max, NE))
    out_flags = np.zeros(n_max, np.int64)
    out_cum = np.zeros((n_max, 7 + len(COUNT_NAMES)))
    asus = sustained_clipping(inp.t_accel_ns, inp.accel_saturated, cf.accel_sat_window_s, cf.accel_sat_min_fraction)
    ro = _readonly
    n = kernel(ro(inp.kind, np.int64), ro(inp.index, np.int64), ro(inp.t_gyro, np.float64),
               ro(inp.t_gyro_ns, np.int64), ro(inp.gyro, np.float64), ro(inp.quasi_static, np.bool_),
               ro(inp.t_accel, np.float64), ro(inp.accel, np.float64), ro(inp.accel_saturated, np.bool_),
               ro(asus, np.bool_), ro(inp.t_mag, np.float64), ro(inp.mag, np.float64), ro(inp.qsmf_id, np.int64),
               cf, S, out_t, out_x, out_sig, out_flags, out_cum)
    if n < 0:
        raise FilterError("gyro timestamps are not strictly increasing; read the log with repair=True")
    n = int(n)
    d = S.drive_out
    return KernelOutput(out_t[:n].copy(), out_x[:n].copy(), out_sig[:n].copy(), out_flags[:n].copy(),
                        {name: int(c) for name, c in zip(COUNT_NAMES, S.counts)},
                        {name: float(v) for name, v in zip(COUNT_NAMES[:5], S.nis_sum)},
                        float(d[0]), float(d[1]), float(d[2]), out_cum[:n].copy())
