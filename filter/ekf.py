"""The streaming EKF (readable reference path): one sample at a time, in time order.

:class:`GyroCalibrationEKF` wraps the pure functions of :mod:`filter.model` and :mod:`filter.update`; the numba
kernel (:mod:`filter.kernel`) runs the same sequence of operations over a whole log and is tested against it.

Sequence per sample (the contract both paths follow):

- before start-up: gyro samples are integrated (bias unknown, taken as zero) over ``INIT_S`` to rotate every
  accelerometer and magnetometer sample into the first body frame; their means give the initial attitude by
  TRIAD (METHOD.md eq. 12; heading from the field, or 0 without a magnetometer), which is then rotated to the
  current sample. x0 = 0 error, v0 = 0, P0 from the parameters.
- gyro sample: mechanisation over the interval since the previous gyro sample with the latest accelerometer
  sample (zero-order hold); F·dt accumulated, covariance propagated every ``cov_every`` samples and before any
  update; the step's share of the accelerometer window sums is added (before the mechanisation,
  :func:`filter.model.accel_window_terms`) and a full window triggers the window accelerometer update; then the
  zero-rate update (quasi-static samples, mean of ``zero_rate_samples``), then the pseudo-position/velocity
  update when a pseudo period has elapsed.
- accelerometer sample: stored (zero-order hold for the mechanisation and the window sums).
- magnetometer sample (hard iron removed): inside a QSMF period, the first samples capture the reference field in
  n, later ones update at most every 1/``mag_update_hz`` s (NIS-gated, relative-attitude model). The
  capture also clones the reference field's error (and its cross-covariance) into extra states held beside P
  (``_Pxe``, ``_Pee``: [δm, δh, dτ]; δm rows zero while no clone is held); every update then runs on the
  augmented covariance and feeds the extra corrections back into the reference field, the residual hard iron
  and the residual lag (the numba kernel holds the same extra rows inside its P).
- the R of the accelerometer and magnetometer updates is scaled by
  :meth:`GyroCalibrationEKF.adapt_factor` (covariance matching over the previous accepted updates of the kind).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from filter import model
from filter.coeffs import Coefficients, check, coefficients
from filter.errors import FilterError
from filter.params import DEFAULT_PARAMS, FilterParams
from filter.so3 import dcm2quat as dcm_to_quat
from filter.so3 import exp3 as exp_so3
from filter.so3 import quat2dcm as quat_to_dcm
from filter.state import BG, DBG, MG, NE_MIS, P, Q, V, make_state
from filter.update import UpdateResult, kalman_update
from imu.rotations import triad

#: Start-up window: seconds of data averaged (in the first body frame) for the initial attitude.
INIT_S = 1.0

# update-flag bits (the Track's upd_* columns)
FLAG_POS = 1
FLAG_ACCEL = 2
FLAG_MAG = 4
FLAG_ZERO_RATE = 8
FLAG_GATE = 16

KINDS = ("pos", "vel", "accel", "mag", "zero_rate")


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
    """The filter at one instant: ``t_ns``, nominal ``x`` (22,), covariance ``P`` (21, 21) ((28,) / (27, 27)
    with the gyro misalignment states), ``flags`` (bits
    FLAG_* OR-ed since the previous snapshot), ``initialised``; ``sigma_factor``: the factor on the reported
    gyro-bias σ (correlated magnetometer innovations; ``P`` is the filter's own covariance without it)."""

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


class GyroCalibrationEKF:
    """Streaming 21-state error-state EKF (METHOD.md sections 1–4; 27 states with the optional gyro
    misalignment terms); feed samples in time order.

    ``t0_ns``: time origin (float seconds inside are relative to it). ``gravity``: |g| m/s² (default from
    ``params.gravity``, nan → 9.80665). ``gyro_rate_hz``/``mag_rate_hz``: nominal rates for the streaming
    detectors (used only for samples given without a ``flag``); ``gyro_rate_hz`` also sets the zero-rate
    update's noise. ``coeffs``: the record of every number the filter uses (default
    :func:`filter.coeffs.coefficients` of ``params``; tests pass others).
    """

    # the accelerometer window's running sums (set by _reset_accel_window)
    _aw_fn: np.ndarray
    _aw_ca: np.ndarray
    _aw_caf: np.ndarray
    _aw_t: float
    _aw_w2: float
    _aw_bad: bool
    _aw_g: np.ndarray
    _aw_gs: np.ndarray
    _aw_sg: np.ndarray
    _aw_sgs: np.ndarray
    _aw_gm: np.ndarray
    _aw_sgm: np.ndarray

    def __init__(self, params: FilterParams = DEFAULT_PARAMS, t0_ns: int = 0, gravity: float | None = None,
                 gyro_rate_hz: float = 200.0, mag_rate_hz: float = 50.0, coeffs: Coefficients | None = None) -> None:
        self.params = params
        self.c = check(coefficients(params) if coeffs is None else coeffs)
        self.t0_ns = int(t0_ns)
        g = params.gravity if gravity is None else gravity
        self.g = 9.80665 if math.isnan(g) else float(g)
        self._rates = (gyro_rate_hz, mag_rate_hz)
        self._detectors: dict[str, Any] = {}
        self.ne = NE_MIS
        self.x = self._initial_state(np.array([1.0, 0, 0, 0]))
        self.P = model.initial_covariance(self.c)
        self.initialised = False
        self.t_s = -math.inf  # time of the state (last gyro sample), s since t0
        self._gyro_prev: np.ndarray | None = None
        self._accel = np.array([0.0, 0.0, self.g])
        self._have_accel = False
        # start-up accumulators (first body frame)
        self._init_t0 = math.nan
        self._init_R = np.eye(3)
        self._init_f = np.zeros(3)
        self._init_nf = 0
        self._init_m = np.zeros(3)
        self._init_nm = 0
        # covariance propagation
        self._Fdt = np.zeros((self.ne, self.ne))
        self._dt_acc = 0.0
        self._n_acc = 0
        self._sat_q = 0.0  # velocity variance (m/s)² accumulated over clipped accelerometer steps
        # update bookkeeping
        self._zr_sum = np.zeros(3)
        self._zr_n = 0
        self._pp_t = 0.0
        self._pp_anchor = np.zeros(3)
        self._pp_hist: list[float] = []
        self._w_hat = np.zeros(3)
        self._reset_accel_window()
        self._accel_sat = False
        self._accel_sat_sustained = False  # clipped within sustained clipping (accel_sat_min_fraction)
        self._sat_hist: deque[tuple[int, bool]] = deque()  # (t_ns, clipped) over the last accel_sat_window_s
        self._sat_n = 0
        self._mag_t = -math.inf
        # the sample averaging where the innovations are white: Σ C̃ (m − ĥ) and Σ C̃ ω̂ (n) of the samples since
        # the last update, their count, and the other updates' count at the first of them
        self._av_z = np.zeros(3)
        self._av_w = np.zeros(3)
        self._av_n = 0
        self._av_c = 0
        self._av_white = math.nan  # the whiteness the averaging uses: the full long window's only
        self._mag_pid = -1
        self._mag_ref = np.zeros(3)
        self._mag_sum = np.zeros(3)
        self._mag_n = 0
        self._flags = 0
        self._mag_rej = 0
        # relative magnetometer update: extra error states e = [δm (3, µT, n): the cloned reference field's error;
        # δh (3, µT, b): the residual hard iron; dτ (s): the residual magnetometer lag], held beside P as
        # cov(dx, e) and cov(e); the δm rows are zero while no clone is held (they then take part in nothing)
        c = self.c
        self._k = 7 if c.use_mag else 0
        self._ih = 3  # index of δh within e
        self._il = 6  # index of dτ within e
        self._clone = False
        # one field across falsely split QSMF periods: time of the last in-period magnetometer
        # sample, a pending comparison of the next capture with the held reference, the running mean |ν|² (µT²)
        self._mag_last_t = -math.inf
        self._join_pending = False
        self._join_sc2 = 0.0
        self._join_n = 0
        # causal spread of |m| (mag_join_spread_max_uT): time of the last sample, EW mean and variance
        self._sp_t = -math.inf
        self._sp_t0 = 0.0
        self._sp_mean = 0.0
        self._sp_var = 0.0
        self._Pxe = np.zeros((self.ne, self._k))
        self._Pee = np.zeros((self._k, self._k))
        if self._k:
            self._Pee[3:6, 3:6] = np.eye(3) * c.mag_hard_iron_sigma0_uT**2
            self._Pee[self._il, self._il] = c.mag_lag_sigma0_s**2
        self._lag = 0.0  # residual magnetometer lag estimate, s
        self._hard = np.zeros(3)  # residual hard-iron estimate, µT, b
        self._mag_csum = np.zeros((3, 3))  # Σ C̃ over the capture samples
        self.counts = dict.fromkeys((*KINDS, "gate_rejected", "nis_rejected", "mag_recaptures", "mag_joins"), 0)
        #: Σ NIS of the accepted updates per kind (their mean is a consistency check: ≈ dimension when honest)
        self.nis_sum = dict.fromkeys(KINDS, 0.0)
        #: Σ of the adaptive R factor α over the accepted updates of the adaptive kinds (mean α: :mod:`filter.health`)
        self.alpha_sum = {"accel": 0.0, "mag": 0.0}
        # innovation statistics for the NIS-adaptive R: per kind, rows (νᵀν, tr(H P Hᵀ), tr(R0), u (3,)) with u
        # the standardised innovation ν / √diag S (zero-padded to 3)
        # ("mag_long": the same rows over mag_shrink_window updates)
        self._adapt: dict[str, list[tuple[float, float, float, np.ndarray]]] = {"accel": [], "mag": [],
                                                                                 "mag_long": []}
        #: the gyro-bias drive in force (rad/s/√s): ``gyro_bias_drive``, or with ``gyro_bias_drive_white`` set by
        #: the long magnetometer window's whiteness once it is full (:func:`filter.model.white_drive`)
        self.bias_drive = float(c.gyro_bias_drive)
        #: the long magnetometer window's last whiteness weight (:func:`filter.model.whiteness_weight`; nan until
        #: the window is full; tracked only with ``gyro_bias_drive_white``)
        self.whiteness = math.nan
        #: the magnetometer sync term's σ_t in force (s): ``mag_sync_sigma_s``, or with ``mag_sync_sigma_white_s``
        #: set by the long window's whiteness like the drive (:func:`filter.model.white_drive`)
        self.mag_sync = float(c.mag_sync_sigma_s)
        #: the factor on the reported gyro-bias σ (blocks of ``sigma_corr_block``,
        #: :func:`filter.model.correlation_sigma_factor`; 1 until ``mag_shrink_min_fill`` updates are in)
        self.sigma_factor = 1.0
        self.last_update: UpdateResult | None = None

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
    def bias_g(self) -> np.ndarray:
        """Current gyro bias estimate (3,), rad/s, b."""
        return self.x[BG].copy()

    @property
    def sigma_g(self) -> np.ndarray:
        """Its reported 1-sigma (3,), rad/s: √diag P × :attr:`sigma_factor` (correlated magnetometer innovations)."""
        return np.sqrt(np.diag(self.P)[DBG]) * self.sigma_factor

    def snapshot(self, reset_flags: bool = True) -> Snapshot:
        """The current state, covariance and the update flags since the previous snapshot."""
        s = Snapshot(self.t0_ns + round(self.t_s * 1e9) if self.initialised else self.t0_ns,
                     self.x.copy(), self.P.copy(), self._flags, self.initialised, self.sigma_factor)
        if reset_flags:
            self._flags = 0
        return s

    # --- samples -------------------------------------------------------------------------------------------
    def _time(self, t_ns: int) -> float:
        return (int(t_ns) - self.t0_ns) * 1e-9

    def step_gyro(self, t_ns: int, gyro_rad_s: np.ndarray, quasi_static: bool | None = None) -> None:
        """A gyro sample (rad/s, b). ``quasi_static``: causal detector output (None → own detector)."""
        w = np.asarray(gyro_rad_s, dtype=np.float64).reshape(3)
        if quasi_static is None:
            quasi_static = self._detect_qs(w)
        t = self._time(t_ns)
        prev = self._gyro_prev
        self._gyro_prev = w
        if prev is None:
            self.t_s = t
            return
        dt = t - self.t_s
        if not dt > 0:
            raise FilterError(f"gyro sample at t={int(t_ns)} ns is not after the previous one "
                              f"({self.t0_ns + round(self.t_s * 1e9)} ns): feed samples in time order")
        if not self.initialised:
            self._init_gyro(prev, w, dt, t)
            return
        p = self.c
        self._w_hat = model.corrected_rate(self.x, prev, w)
        self._Fdt = self._Fdt + model.error_dynamics(self.x, prev, w, self._accel, dt) * dt
        self._dt_acc += dt
        self._n_acc += 1
        if self._accel_sat_sustained:
            # clipped specific force: its unknown excess goes into the velocity, not the tilt (ACCEL_SAT_VEL_NOISE)
            self._sat_q += p.sat_vel_noise**2 * dt
        fn, ca, caf, w2 = model.accel_window_terms(self.x, prev, w, self._accel, dt)
        self._aw_fn = self._aw_fn + fn
        self._aw_ca = self._aw_ca + ca
        self._aw_caf = self._aw_caf + caf
        self._aw_t += dt
        self._aw_w2 += w2
        self._aw_bad = self._aw_bad or self._accel_sat
        dg, dgs, dsg, dsgs = model.accel_window_gyro_terms(self.x, prev, w, self._accel, dt, self._aw_g, self._aw_gs)
        self._aw_g = self._aw_g + dg
        self._aw_gs = self._aw_gs + dgs
        self._aw_sg = self._aw_sg + dsg
        self._aw_sgs = self._aw_sgs + dsgs
        dgm, dsgm = model.accel_window_mis_terms(self.x, prev, w, self._accel, dt, self._aw_gm)
        self._aw_gm = self._aw_gm + dgm
        self._aw_sgm = self._aw_sgm + dsgm
        self.x = model.mechanise(self.x, prev, w, self._accel, dt, self.g)
        self.t_s = t
        if self._n_acc >= p.cov_every:
            self._flush()
        if self._aw_t >= p.accel_window_s:
            self._accel_window_update()
        if quasi_static:
            self._zr_sum = self._zr_sum + w
            self._zr_n += 1
            if self._zr_n >= p.zero_rate_samples:
                self._zero_rate_update()
        else:
            self._zr_sum = np.zeros(3)
            self._zr_n = 0
        if t - self._pp_t >= p.pseudo_period_s:
            self._pseudo_update()

    def step_accel(self, t_ns: int, accel_m_s2: np.ndarray, saturated: bool = False) -> None:
        """An accelerometer sample (m/s², b; ``saturated``: clipped). It is held for the mechanisation and the
        accelerometer window (the update runs from the gyro steps)."""
        f = np.asarray(accel_m_s2, dtype=np.float64).reshape(3)
        self._accel = f
        self._accel_sat = bool(saturated)
        self._accel_sat_sustained = self._sustained_clipping(int(t_ns), bool(saturated))
        self._have_accel = True
        if not self.initialised and not math.isnan(self._init_t0):
            self._init_f = self._init_f + self._init_R @ f
            self._init_nf += 1

    def step_mag(self, t_ns: int, mag_uT: np.ndarray, period_id: int | None = None) -> None:
        """A magnetometer sample (µT, b, hard iron removed). ``period_id``: causal QSMF period (−1 outside;
        None → own detector)."""
        m = np.asarray(mag_uT, dtype=np.float64).reshape(3)
        if period_id is None:
            period_id = self._detect_qsmf(m)
        t = self._time(t_ns)
        if not self.initialised:
            if not math.isnan(self._init_t0):
                self._init_m = self._init_m + self._init_R @ m
                self._init_nm += 1
            return
        p = self.c
        if not p.use_mag:
            return
        self._spread_step(t, float(np.sqrt(m @ m)))
        if period_id < 0:
            self._mag_pid = -1
            self._av_n = 0
            return  # the clone is held over the gap (no update uses it there) for a join
        if period_id != self._mag_pid:
            self._mag_pid = int(period_id)
            self._mag_sum = np.zeros(3)
            self._mag_n = 0
            self._join_pending = False
            if (self._clone and t - self._mag_last_t <= p.mag_join_gap_s
                    and model.spread_ok(self._sp_var, t - self._sp_t0, p.mag_join_spread_tau_s,
                                        p.mag_join_spread_max_uT)):
                self._join_pending = True  # keep the clone until this period's capture is compared with it
            else:
                self._drop_clone()
        self._mag_last_t = t
        if self._mag_n < p.mag_capture_samples:
            self._av_n = 0
            if self._mag_n == 0:
                self._mag_csum = np.zeros((3, 3))
            C = quat_to_dcm(self.x[Q])
            self._mag_sum = self._mag_sum + C @ (m - self._hard)
            self._mag_csum = self._mag_csum + C
            self._mag_n += 1
            if self._mag_n == p.mag_capture_samples:
                m_new = self._mag_sum / self._mag_n
                if self._join_pending:
                    self._join_pending = False
                    if model.join_field(m_new, self._mag_ref, p.mag_join_tol_uT, p.mag_join_scatter_k,
                                        self._join_sc2, p.mag_join_tol_max_uT):
                        # one field across the split: keep the held clone and its reference
                        self.counts["mag_joins"] += 1
                        return
                    self._drop_clone()
                self._mag_ref = m_new
                self._flush()
                self._capture_clone()
            return
        if self._av_white > 0.0:
            self._mag_accumulate(m)
        if t - self._mag_t < 1.0 / p.mag_update_hz:
            return
        self._mag_t = t
        self._flush()
        var = p.mag_noise_uT**2 + p.mag_sigma_floor_uT**2
        C = quat_to_dcm(self.x[Q])
        w_hat = self._w_hat
        if self._av_n > 1:
            # the sample averaging: the mean of the samples since the last update in this epoch's body frame (each
            # rotated by the attitude increment), the white part of R / n^w
            m = C.T @ self._av_z / self._av_n + self._hard
            w_hat = C.T @ self._av_w / self._av_n
            var *= self._av_n ** (-self._av_white)
        self._av_n = 0
        # rotation × residual mag/gyro time-sync error (the kernel's R)
        m_b = C.T @ self._mag_ref
        var += float(np.sum(np.cross(w_hat, m_b) ** 2)) * self.mag_sync**2
        y_pred, H, Hm, Hl = model.h_mag_relative(self.x, self._mag_ref, w_hat, self._lag, self._hard)
        He = np.zeros((3, self._k))
        He[:, :3] = Hm
        He[:, 3:6] = -np.eye(3)  # y = … + h: the residual hard iron does not rotate
        He[:, self._il] = Hl
        nu = m - y_pred
        ok = self._apply(nu, H, np.eye(3) * var, "mag", FLAG_MAG, nis_max=p.mag_rel_gate_nis, He=He)
        if ok:
            self._join_n += 1
            self._join_sc2 += (float(nu @ nu) - self._join_sc2) / min(self._join_n, model.JOIN_N)
        if ok or self.last_update is None or self.last_update.reason != "nis":
            self._mag_rej = 0
            return
        self._mag_rej += 1
        if self._mag_rej >= p.mag_recapture_after:
            # the field or the heading moved away from the reference: capture a new one in this period
            self._mag_rej = 0
            self._mag_n = 0
            self._mag_sum = np.zeros(3)
            self._join_pending = False
            self._drop_clone()
            self.counts["mag_recaptures"] += 1

    def _mag_accumulate(self, m: np.ndarray) -> None:
        """Add a magnetometer sample (µT, b) and the rate ω̂ to the sums Σ C̃ (m − ĥ), Σ C̃ ω̂ (n) of
        the sample averaging; they restart when another update (pos, vel, accel, zero rate) moved the state since
        the first of them (so each sample is rotated by the gyro's attitude increment only)."""
        c = self.counts
        n_other = c["pos"] + c["vel"] + c["accel"] + c["zero_rate"]
        if self._av_n > 0 and n_other != self._av_c:
            self._av_n = 0
        if self._av_n == 0:
            self._av_z = np.zeros(3)
            self._av_w = np.zeros(3)
            self._av_c = n_other
        C = quat_to_dcm(self.x[Q])
        self._av_z = self._av_z + C @ (m - self._hard)
        self._av_w = self._av_w + C @ self._w_hat
        self._av_n += 1

    def _spread_step(self, t: float, nm: float) -> None:
        """Exponentially weighted mean and variance of |m| (µT; time constant ``mag_join_spread_tau_s``)."""
        if math.isinf(self._sp_t):
            self._sp_mean = nm
            self._sp_t0 = t
        else:
            al = 1.0 - math.exp(-(t - self._sp_t) / self.c.mag_join_spread_tau_s)
            dm = nm - self._sp_mean
            self._sp_mean += al * dm
            self._sp_var = (1.0 - al) * (self._sp_var + al * dm * dm)
        self._sp_t = t

    def _capture_clone(self) -> None:
        """Stochastic clone of the just-captured reference field: its error
        δm = m̂_ref − m_n = [m̂_ref×] ψ(t0) + mean capture noise (µT, n) joins the state with its covariance and
        cross-covariances (:func:`filter.model.clone_reference`; with the lag state, cov(δm, dτ) = [m×] cov(ψ, dτ))."""
        ne = self.ne
        Pa = self._augmented()
        # the reference was captured with the hard-iron estimate removed: δm gains −C̄ δh
        h_cols = (slice(ne + 3, ne + 6), self._mag_csum / self.c.mag_capture_samples)
        rows, block = model.clone_reference(Pa, self._mag_ref, self._capture_var(), h_cols)
        self._Pxe[:, :3] = rows[:, :ne].T
        self._Pee[:3, :] = rows[:, ne:]
        self._Pee[:, :3] = rows[:, ne:].T
        self._Pee[:3, :3] = block
        self._clone = True

    def _drop_clone(self) -> None:
        """Forget the reference-field clone (its rows of the extra covariance become zero)."""
        self._clone = False
        self._join_pending = False
        if self._k:
            self._Pxe[:, :3] = 0.0
            self._Pee[:3, :] = 0.0
            self._Pee[:, :3] = 0.0

    def _augmented(self) -> np.ndarray:
        """The covariance of [dx; e] ((ne + k) square; P itself without extra states)."""
        if not self._k:
            return self.P
        return np.block([[self.P, self._Pxe], [self._Pxe.T, self._Pee]])

    def _capture_var(self) -> float:
        """Variance (µT² per axis) of the mean of the capture samples: (noise² + floor²) / n."""
        p = self.c
        return (p.mag_noise_uT**2 + p.mag_sigma_floor_uT**2) / p.mag_capture_samples

    # --- internals -----------------------------------------------------------------------------------------
    def _init_gyro(self, prev: np.ndarray, w: np.ndarray, dt: float, t: float) -> None:
        """Start-up: integrate the raw gyro into the first body frame until INIT_S have passed."""
        if math.isnan(self._init_t0):
            if not self._have_accel:
                self.t_s = t
                return
            self._init_t0 = self.t_s
            self._init_R = np.eye(3)
            self._init_f = self._init_R @ self._accel
            self._init_nf = 1
        self._init_R = self._init_R @ exp_so3(0.5 * (prev + w) * dt)
        self.t_s = t
        if t - self._init_t0 >= INIT_S:
            f0 = self._init_f / self._init_nf
            m0 = self._init_m / self._init_nm if self._init_nm > 0 else None
            C0 = triad(f0, m0)  # R_nb at the first sample of the window
            q = dcm_to_quat(C0 @ self._init_R)
            self.x = self._initial_state(q)
            self.P = model.initial_covariance(self.c)
            self.initialised = True
            self._pp_t = t
            self._pp_anchor = self.x[P].copy()

    def _initial_state(self, q: np.ndarray) -> np.ndarray:
        return make_state(q, mis_g=np.zeros(6))

    def _flush(self) -> None:
        """Propagate the covariance over the steps accumulated since the last propagation."""
        if self._n_acc == 0:
            return
        self.P = model.propagate_covariance(self.P, self._Fdt, self._dt_acc, self.c, self.bias_drive)
        if self._sat_q:
            self.P[3:6, 3:6] += np.eye(3) * self._sat_q
            self._sat_q = 0.0
        if self._k:
            # the extra states are static: their cross-covariance follows the transition; the lag's drive
            self._Pxe = self._Pxe + self._Fdt @ self._Pxe
            self._Pee[3:6, 3:6] += np.eye(3) * self.c.mag_hard_iron_drive**2 * self._dt_acc
            self._Pee[self._il, self._il] += self.c.mag_lag_drive**2 * self._dt_acc
        self._Fdt = np.zeros((self.ne, self.ne))
        self._dt_acc = 0.0
        self._n_acc = 0

    def _adapt_window(self, kind: str) -> int:
        p = self.c
        return int(p.mag_nis_window if kind == "mag" else p.accel_nis_window if kind == "accel" else 0)

    def adapt_factor(self, kind: str) -> float:
        """The NIS-adaptive R factor α the next ``kind`` update ('accel' | 'mag') would use: covariance matching
        over the last N accepted updates of the kind, times their innovations'
        correlation factor (:func:`filter.model.innovation_correlation_factor`), clipped to
        [:meth:`shrink_floor`, ``nis_adapt_max``]; 1 until N updates have been seen."""
        n = self._adapt_window(kind)
        rows = self._adapt.get(kind, [])
        if n == 0 or len(rows) < n:
            return 1.0
        e = h = r = 0.0
        for row in rows:
            e += row[0]
            h += row[1]
            r += row[2]
        a = (e - h) / r
        blk = self.c.nis_corr_block
        if n >= blk:
            a *= model.innovation_correlation_factor(np.array([row[3] for row in rows]), blk)
        return min(max(a, self.shrink_floor(kind)), self.c.nis_adapt_max)

    def shrink_floor(self, kind: str) -> float:
        """The lower clip of α: 1 (R is only ever inflated), or for 'mag' :func:`filter.model.white_shrink_floor`
        over the long magnetometer window (``mag_shrink_window`` accepted updates; 1 until
        ``mag_shrink_min_fill`` have been seen)."""
        p = self.c
        stats = self._long_stats() if kind == "mag" else None
        if stats is None:
            return 1.0
        return min(1.0, model.white_shrink_floor(stats[0], stats[1], p.mag_shrink_min, p.mag_shrink_white_max))

    def _long_stats(self) -> tuple[float, float] | None:
        """(covariance-matching α, correlation factor c) over the long magnetometer window
        (``mag_shrink_window`` accepted updates); None until ``mag_shrink_min_fill`` are in."""
        p = self.c
        rows = self._adapt["mag_long"]
        if len(rows) < p.mag_shrink_min_fill:
            return None
        e = h = r = 0.0
        for row in rows:
            e += row[0]
            h += row[1]
            r += row[2]
        blk = p.nis_corr_block
        c = model.innovation_correlation_factor(np.array([row[3] for row in rows]), blk)
        return (e - h) / r, c

    def _sigma_factor(self) -> float:
        """The factor on the reported gyro-bias σ from the long magnetometer window (blocks of B =
        ``sigma_corr_block`` updates): :func:`filter.model.correlation_sigma_factor` of its block NIS
        (:func:`filter.model.block_nis`, blocks of B) and its whiteness weight; 1 until ``mag_shrink_min_fill`` updates
        are in (the window so far until it is full)."""
        p = self.c
        b = p.sigma_corr_block
        stats = self._long_stats()
        if b == 0 or stats is None or len(self._adapt["mag_long"]) < b:
            return 1.0
        u = np.array([row[3] for row in self._adapt["mag_long"]])
        return model.correlation_sigma_factor(model.block_nis(u, b, 3),
                                              model.whiteness_weight(stats[1], p.mag_shrink_white_max))

    def _apply(self, innovation: np.ndarray, H: np.ndarray, R: np.ndarray, kind: str, flag: int,
               nis_max: float = math.inf, step_gate: bool = True, He: np.ndarray | None = None) -> bool:
        """One Kalman update with R = α R0 (``R`` is R0; α from :meth:`adapt_factor`, 1 when not adaptive).

        With the magnetometer the update runs on the augmented state [dx; e] (``He`` (m, k): the measurement's
        columns on the extra states e = [δm, δh, dτ], zero when None) and the corrections of e are fed back into
        the reference field, the residual hard iron and the lag estimate."""
        p = self.c
        n_adapt = self._adapt_window(kind)
        alpha = self.adapt_factor(kind)
        ne = self.ne
        Pm = self._augmented()
        if self._k:
            H = np.hstack([H, np.zeros((H.shape[0], self._k)) if He is None else He])
        hph = float(np.trace(H @ Pm @ H.T)) if n_adapt else 0.0
        res = kalman_update(self.x, Pm, innovation, H, R * alpha if alpha != 1.0 else R, nis_max=nis_max,
                            bias_max=p.gate_bias_max, step_sigma=p.gate_step_sigma if step_gate else math.inf)
        self.last_update = res
        if res.accepted:
            self.x = res.x
            if self._k:
                self.P = res.P[:ne, :ne].copy()
                self._Pxe = res.P[:ne, ne:].copy()
                self._Pee = res.P[ne:, ne:].copy()
                self._mag_ref = self._mag_ref - res.dx[ne:ne + 3]
                self._hard = self._hard - res.dx[ne + 3:ne + 6]
                self._lag -= float(res.dx[ne + self._il])
            else:
                self.P = res.P
            self.counts[kind] += 1
            self.nis_sum[kind] += res.nis
            if kind in self.alpha_sum:
                self.alpha_sum[kind] += alpha
            if n_adapt:
                rows = self._adapt[kind]
                u = np.zeros(3)
                u[:len(res.standardised)] = res.standardised
                rows.append((float(innovation @ innovation), hph, float(np.trace(R)), u))
                if len(rows) > n_adapt:
                    rows.pop(0)
                n_l = p.mag_shrink_window if kind == "mag" else 0
                if n_l:
                    rows = self._adapt["mag_long"]
                    rows.append((float(innovation @ innovation), hph, float(np.trace(R)), u))
                    if len(rows) > n_l:
                        rows.pop(0)
                    self.sigma_factor = self._sigma_factor()
                    stats = self._long_stats()
                    if stats is not None:
                        # the gyro-bias drive and the sync σ_t by the long window's whiteness
                        self.whiteness = model.whiteness_weight(stats[1], p.mag_shrink_white_max)
                        if len(rows) >= n_l:
                            self._av_white = self.whiteness  # the averaging waits for the full window
                        self.bias_drive = model.white_drive(p.gyro_bias_drive, p.gyro_bias_drive_white,
                                                            self.whiteness)
                        self.mag_sync = model.white_drive(p.mag_sync_sigma_s, p.mag_sync_sigma_white_s,
                                                          self.whiteness)
            self._flags |= flag
            return True
        if res.reason == "nis":
            self.counts["nis_rejected"] += 1
        else:
            self.counts["gate_rejected"] += 1
            self._flags |= FLAG_GATE
        return False

    def _accel_window_update(self) -> None:
        """The window accelerometer update (:func:`filter.model.h_accel_window`); windows holding a saturated
        sample, or whose rms corrected rate exceeds ``accel_max_rate``, are skipped."""
        p = self.c
        if not self._aw_bad and self._aw_w2 <= p.accel_max_rate**2 * self._aw_t:
            self._flush()
            terms = (self._aw_g, self._aw_gs, self._aw_sg, self._aw_sgs)
            mis = (self._aw_gm, self._aw_sgm)
            y_pred, H = model.h_accel_window(self._aw_fn, self._aw_ca, self._aw_caf, self._aw_t, terms, mis,
                                             ne=self.ne)
            R = np.eye(3) * p.accel_window_sigma**2
            self._apply(np.array([0.0, 0.0, self.g]) - y_pred, H, R, "accel", FLAG_ACCEL)
        self._reset_accel_window()

    def _reset_accel_window(self) -> None:
        """Empty the accelerometer window's running sums (mean specific force, attitude integrals, and the
        in-window dynamics terms on bias, scale and misalignment)."""
        self._aw_fn = np.zeros(3)
        self._aw_ca = np.zeros((3, 3))
        self._aw_caf = np.zeros((3, 3))
        self._aw_t = 0.0
        self._aw_w2 = 0.0
        self._aw_bad = False
        self._aw_g = np.zeros((3, 3))
        self._aw_gs = np.zeros((3, 3))
        self._aw_sg = np.zeros((3, 3))
        self._aw_sgs = np.zeros((3, 3))
        self._aw_gm = np.zeros((3, 6))
        self._aw_sgm = np.zeros((3, 6))

    def _zero_rate_update(self) -> None:
        p = self.c
        n = self._zr_n
        mean = self._zr_sum / n
        self._zr_sum = np.zeros(3)
        self._zr_n = 0
        self._flush()
        y_pred, H = model.h_zero_rate(self.x)
        # white gyro noise of the mean of n samples at the nominal rate, plus the residual-sway floor
        var = p.gyro_noise**2 * self._rates[0] / n + p.zero_rate_floor**2
        # the zero-rate update observes the bias itself: exempt from the step gate (it is what recovers a filter
        # that drifted while walking); the absolute plausibility limit still applies
        self._apply(mean - y_pred, H, np.eye(3) * var, "zero_rate", FLAG_ZERO_RATE, step_gate=False)

    def _pseudo_update(self) -> None:
        p = self.c
        self._flush()
        d = float(np.linalg.norm(self.x[P] - self._pp_anchor))
        hist = self._pp_hist
        sig = p.pseudo_sigma_max_m if not hist else p.pseudo_sigma_factor * max(hist)
        sig = min(max(sig, p.pseudo_sigma_min_m), p.pseudo_sigma_max_m)
        hist.append(d)
        if len(hist) > p.pseudo_tune_periods:
            hist.pop(0)
        y_pred, H = model.h_position(self.x)
        self._apply(self._pp_anchor - y_pred, H, np.eye(3) * sig**2, "pos", FLAG_POS)
        if p.pseudo_vel_sigma_m_s > 0:
            y_pred, H = model.h_velocity(self.x)
            self._apply(-y_pred, H, np.eye(3) * p.pseudo_vel_sigma_m_s**2, "vel", FLAG_POS)
        self._pp_t = self.t_s
        self._pp_anchor = self.x[P].copy()

    # --- streaming detectors (only for samples without a flag) ----------------------------------------------
    def _detector(self, name: str) -> Any:
        if name not in self._detectors:
            from imu import detect

            if name == "qs":
                self._detectors[name] = detect.QuasiStaticDetector(detect.QuasiStaticParams(), self._rates[0])
            else:
                self._detectors[name] = detect.QsmfDetector(detect.QsmfParams(), self._rates[1], np.zeros(3))
        return self._detectors[name]

    def _detect_qs(self, w: np.ndarray) -> bool:
        return bool(self._detector("qs").update(w, self._accel))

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

    def _detect_qsmf(self, m: np.ndarray) -> int:
        return int(self._detector("qsmf").update(m, self._gyro_prev))


def state_parts(x: np.ndarray) -> dict[str, np.ndarray]:
    """Named parts of a nominal state (copies): p_n_m, v_n_m_s, q_nb, bias_g, bias_a, scale_g, scale_a (and
    mis_g with the misalignment states)."""
    out = {"p_n_m": x[P].copy(), "v_n_m_s": x[V].copy(), "q_nb": x[Q].copy(), "bias_g": x[BG].copy(),
           "bias_a": x[13:16].copy(), "scale_g": x[16:19].copy(), "scale_a": x[19:22].copy()}
    if x.shape[0] > 22:
        out["mis_g"] = x[MG].copy()
    return out
