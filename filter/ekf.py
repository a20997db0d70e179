"""The streaming EKF: one sample at a time, in time order.

:class:`GyroCalibrationEKF` holds the filter's state container (:class:`filter.kstate.KState`) and calls, one per
sample, the same compiled event functions (:mod:`filter.events`) as the batch event loop (:mod:`filter.kernel`):
fed the same samples it gives the same numbers. What it adds is the streaming side: its own causal detectors
for samples given without a flag (quasi-static, QSMF: :mod:`imu.detect`), the sustained-clipping rule sample by
sample, and the sample rates measured from the data when not given.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from filter.coeffs import INIT_S, Coefficients, check, coefficients
from filter.errors import FilterError
from filter.events import on_accel, on_gyro, on_mag
from filter.health import COUNT_KEYS, UPDATE_KINDS
from filter.kstate import F_GRATE, F_MSYNC, F_SFAC, F_T, I_FLAGS, I_INIT, NE, initial_variances, new_state
from filter.params import DEFAULT_PARAMS, FilterParams
from filter.state import BG, DBG, MG, P, Q, V

__all__ = ["FLAG_ACCEL", "FLAG_GATE", "FLAG_GUARD", "FLAG_MAG", "FLAG_POS", "FLAG_ZERO_RATE", "INIT_S", "KINDS",
           "GyroCalibrationEKF", "Sample", "Snapshot", "state_parts"]

# update-flag bits (the Track's upd_* columns)
FLAG_POS = 1
FLAG_ACCEL = 2
FLAG_MAG = 4
FLAG_ZERO_RATE = 8
FLAG_GATE = 16
FLAG_GUARD = 32

KINDS = UPDATE_KINDS


@dataclass(frozen=True, eq=False)
class Sample:
    """One sensor sample: ``kind`` 'gyro' (rad/s) | 'accel' (m/s²) | 'mag' (µT, hard iron removed), ``t_ns``,
    ``values`` (3,), frame b. ``flag``: a detector output computed elsewhere (gyro: quasi-static bool; mag: QSMF
    period id, −1 outside; unused for accel) or None to use the filter's own streaming detector.
    ``saturated``: accelerometer sample clipped."""

    kind: Literal["gyro", "accel", "mag"]
    t_ns: int
    values: np.ndarray
    flag: int | None = None
    saturated: bool = False


@dataclass(frozen=True, eq=False)
class Snapshot:
    """The filter at one instant: ``t_ns``, nominal ``x`` (28,), covariance ``P`` (27, 27) of the error state,
    ``flags`` (bits FLAG_* OR-ed since the previous snapshot), ``initialised``; ``sigma_factor``: the factor on
    the reported gyro-bias σ (correlated magnetometer innovations; ``P`` is the filter's own covariance without
    it)."""

    t_ns: int
    x: np.ndarray
    P: np.ndarray
    flags: int
    initialised: bool
    sigma_factor: float = 1.0

    @property
    def bias_g(self) -> np.ndarray:
        """Gyro bias estimate (3,), rad/s, frame b."""
        return self.x[BG].copy()

    @property
    def sigma_g(self) -> np.ndarray:
        """Its reported 1-sigma (3,), rad/s: √diag P × ``sigma_factor``."""
        return np.sqrt(np.diag(self.P)[DBG]) * self.sigma_factor


class _Rate:
    """A stream's sample rate measured from its samples so far (Hz; nan before two): (n − 1) / (t_last − t_first)."""

    def __init__(self, given: float | None) -> None:
        if given is not None and not (math.isfinite(given) and given > 0):
            raise FilterError(f"sample rate {given!r} Hz: must be a positive finite number, or None to measure it "
                              "from the samples")
        self.given = given
        self.first_ns = 0
        self.last_ns = 0
        self.n = 0

    def add(self, t_ns: int) -> None:
        if self.n == 0:
            self.first_ns = t_ns
        self.last_ns = t_ns
        self.n += 1

    @property
    def hz(self) -> float:
        if self.given is not None:
            return self.given
        span = (self.last_ns - self.first_ns) * 1e-9
        return (self.n - 1) / span if self.n >= 2 and span > 0 else math.nan


class GyroCalibrationEKF:
    """Streaming error-state EKF (METHOD.md sections 1–4; 27 error states with the gyro misalignment terms, plus
    the relative magnetometer update's clone, hard-iron and lag states); feed samples in time order.

    ``t0_ns``: time origin (float seconds inside are relative to it). ``gravity``: |g| m/s² (default from
    ``params.gravity``, nan → 9.80665). ``gyro_rate_hz``/``mag_rate_hz``: the sample rates (Hz) for the
    streaming detectors (used only for samples given without a ``flag``); ``gyro_rate_hz`` also sets the
    zero-rate update's noise. None (default): measured from the samples (the mean rate so far; the zero-rate
    noise takes the gyro rate over the start-up window). ``coeffs``: the record of every number the filter uses
    (default :func:`filter.coeffs.coefficients` of ``params``; tests pass others).
    """

    def __init__(self, params: FilterParams = DEFAULT_PARAMS, t0_ns: int = 0, gravity: float | None = None,
                 gyro_rate_hz: float | None = None, mag_rate_hz: float | None = None,
                 coeffs: Coefficients | None = None) -> None:
        self.params = params
        self.c = check(coefficients(params) if coeffs is None else coeffs)
        self.t0_ns = int(t0_ns)
        g = params.gravity if gravity is None else gravity
        self.g = 9.80665 if math.isnan(g) else float(g)
        self._rates = (_Rate(gyro_rate_hz), _Rate(mag_rate_hz))
        self._detectors: dict[str, Any] = {}
        self.ne = NE
        self._S = new_state(self.c, self.g, math.nan if gyro_rate_hz is None else float(gyro_rate_hz),
                            initial_variances(self.c))
        self._gyro_prev: np.ndarray | None = None
        self._accel = np.array([0.0, 0.0, self.g])
        self._sat_hist: deque[tuple[int, bool]] = deque()  # (t_ns, clipped) over the last accel_sat_window_s
        self._sat_n = 0

    # --- public API -----------------------------------------------------------------------------------------
    def step(self, sample: Sample) -> None:
        """Process one sample (dispatch on ``sample.kind``)."""
        if sample.kind == "gyro":
            self.step_gyro(sample.t_ns, sample.values, None if sample.flag is None else bool(sample.flag))
        elif sample.kind == "accel":
            self.step_accel(sample.t_ns, sample.values, sample.saturated)
        elif sample.kind == "mag":
            self.step_mag(sample.t_ns, sample.values, sample.flag)
        else:
            raise FilterError(f"Sample.kind = {sample.kind!r}: use 'gyro', 'accel' or 'mag'")

    @property
    def x(self) -> np.ndarray:
        """The nominal state (28,) (a copy; layout :mod:`filter.state`)."""
        return self._S.x[:NE + 1].copy()

    @property
    def P(self) -> np.ndarray:
        """The error state's covariance (27, 27) (a copy; without the magnetometer update's extra states)."""
        return self._S.P[:NE, :NE].copy()

    @property
    def initialised(self) -> bool:
        """Whether the start-up window is over (the state is estimated from then on)."""
        return bool(self._S.iv[I_INIT])

    @property
    def t_s(self) -> float:
        """Time of the state (the last gyro sample), s since ``t0_ns`` (−inf before the first)."""
        return float(self._S.fs[F_T])

    @property
    def counts(self) -> dict[str, int]:
        """Updates by kind, rejections, recaptures and joins (:data:`filter.health.COUNT_KEYS`)."""
        return {k: int(v) for k, v in zip(COUNT_KEYS, self._S.counts)}

    @property
    def nis_sum(self) -> dict[str, float]:
        """Σ NIS of the accepted updates per kind (their mean is a consistency check: ≈ dimension when honest)."""
        return {k: float(v) for k, v in zip(KINDS, self._S.nis_sum)}

    @property
    def alpha_sum(self) -> dict[str, float]:
        """Σ of the adaptive R factor α over the accepted accelerometer and magnetometer updates."""
        return {"accel": float(self._S.nis_sum[5]), "mag": float(self._S.nis_sum[6])}

    @property
    def bias_drive(self) -> float:
        """The gyro-bias drive in force (rad/s/√s), adapted to the long magnetometer window's whiteness."""
        return float(self._S.drive_out[0])

    @property
    def whiteness(self) -> float:
        """The long magnetometer window's last whiteness weight (0..1; nan until it has enough updates)."""
        return float(self._S.drive_out[1])

    @property
    def mag_sync(self) -> float:
        """The magnetometer sync term's σ_t in force (s)."""
        return float(self._S.fs[F_MSYNC])

    @property
    def sigma_factor(self) -> float:
        """The factor on the reported gyro-bias σ (correlated magnetometer innovations; 1 until enough updates)."""
        return float(self._S.fs[F_SFAC])

    @property
    def bias_g(self) -> np.ndarray:
        """Current gyro bias estimate (3,), rad/s, b."""
        return self._S.x[BG].copy()

    @property
    def sigma_g(self) -> np.ndarray:
        """Its reported 1-sigma (3,), rad/s: √diag P × :attr:`sigma_factor` (correlated magnetometer innovations)."""
        return np.sqrt(np.diag(self._S.P)[DBG]) * self.sigma_factor

    def snapshot(self, reset_flags: bool = True) -> Snapshot:
        """The current state, covariance and the update flags since the previous snapshot."""
        iv = self._S.iv
        s = Snapshot(self.t0_ns + round(self.t_s * 1e9) if self.initialised else self.t0_ns,
                     self.x, self.P, int(iv[I_FLAGS]), self.initialised, self.sigma_factor)
        if reset_flags:
            iv[I_FLAGS] = 0
        return s

    # --- samples -------------------------------------------------------------------------------------------
    def _time(self, t_ns: int) -> float:
        return (int(t_ns) - self.t0_ns) * 1e-9

    def step_gyro(self, t_ns: int, gyro_rad_s: np.ndarray, quasi_static: bool | None = None) -> None:
        """A gyro sample (rad/s, b). ``quasi_static``: causal detector output (None → own detector)."""
        w = _vector(gyro_rad_s)
        rate = self._rates[0]
        rate.add(int(t_ns))
        if quasi_static is None:
            quasi_static = self._detect_qs(w)
        S = self._S
        started = S.iv[I_INIT]
        if on_gyro(S, self.c, self._time(t_ns), w, bool(quasi_static)) < 0:
            raise FilterError(f"gyro sample at t={int(t_ns)} ns is not after the previous one "
                              f"({self.t0_ns + round(self.t_s * 1e9)} ns): feed samples in time order")
        self._gyro_prev = w
        if not started and S.iv[I_INIT] and math.isnan(S.fs[F_GRATE]):
            S.fs[F_GRATE] = rate.hz  # the zero-rate noise: the gyro rate over the start-up window

    def step_accel(self, t_ns: int, accel_m_s2: np.ndarray, saturated: bool = False) -> None:
        """An accelerometer sample (m/s², b; ``saturated``: clipped). It is held for the mechanisation and the
        accelerometer window (the update runs from the gyro steps)."""
        f = _vector(accel_m_s2)
        self._accel = f
        on_accel(self._S, self.c, f, bool(saturated), self._sustained_clipping(int(t_ns), bool(saturated)))

    def step_mag(self, t_ns: int, mag_uT: np.ndarray, period_id: int | None = None) -> None:
        """A magnetometer sample (µT, b, hard iron removed). ``period_id``: causal QSMF period (−1 outside;
        None → own detector)."""
        m = _vector(mag_uT)
        self._rates[1].add(int(t_ns))
        if period_id is None:
            period_id = self._detect_qsmf(m)
        on_mag(self._S, self.c, self._time(t_ns), m, int(period_id))

    # --- streaming detectors (only for samples without a flag) ----------------------------------------------
    def _detector(self, name: str) -> Any:
        """The streaming detector ``name`` ('qs' | 'qsmf'), made once its stream's rate is known (None before)."""
        if name not in self._detectors:
            from imu import detect

            rate = self._rates[0 if name == "qs" else 1].hz
            if math.isnan(rate):
                return None
            if name == "qs":
                self._detectors[name] = detect.QuasiStaticDetector(detect.QuasiStaticParams(), rate)
            else:
                self._detectors[name] = detect.QsmfDetector(detect.QsmfParams(), rate, np.zeros(3))
        return self._detectors[name]

    def _detect_qs(self, w: np.ndarray) -> bool:
        det = self._detector("qs")
        return False if det is None else bool(det.update(w, self._accel))

    def _detect_qsmf(self, m: np.ndarray) -> int:
        det = self._detector("qsmf")
        return -1 if det is None else int(det.update(m, self._gyro_prev))

    def _sustained_clipping(self, t_ns: int, saturated: bool) -> bool:
        """Whether this sample is clipped within sustained clipping (same rule as
        :func:`filter.model.sustained_clipping`, streaming)."""
        p = self.c
        hist = self._sat_hist
        hist.append((t_ns, saturated))
        self._sat_n += saturated
        w_ns = round(p.accel_sat_window_s * 1e9)
        while hist[0][0] <= t_ns - w_ns:
            self._sat_n -= hist.popleft()[1]
        return saturated and self._sat_n >= p.accel_sat_min_fraction * len(hist)


def _vector(v: np.ndarray) -> np.ndarray:
    """A read-only float64 (3,) copy of ``v``: the one array type the compiled event functions are specialised
    for (the batch loop passes read-only rows)."""
    a = np.array(v, dtype=np.float64).reshape(3)
    a.flags.writeable = False
    return a


def state_parts(x: np.ndarray) -> dict[str, np.ndarray]:
    """Named parts of a nominal state (copies): p_n_m, v_n_m_s, q_nb, bias_g, bias_a, scale_g, scale_a (and
    mis_g with the misalignment states)."""
    out = {"p_n_m": x[P].copy(), "v_n_m_s": x[V].copy(), "q_nb": x[Q].copy(), "bias_g": x[BG].copy(),
           "bias_a": x[13:16].copy(), "scale_g": x[16:19].copy(), "scale_a": x[19:22].copy()}
    if x.shape[0] > 22:
        out["mis_g"] = x[MG].copy()
    return out
