"""Every number the EKF uses, as one typed record: :class:`Coefficients`.

It holds the physical inputs of :class:`filter.FilterParams` and the filter's own tuning constants below. The
streaming class (:class:`filter.GyroCalibrationEKF`) and the compiled event loop (:mod:`filter.kernel`) both
read this record (numba takes a NamedTuple of floats, ints and bools as one argument). The constants are not
settings: they are numerical choices and general properties of walking with a phone, each with its rationale.
Tests may build a record with other values (``coefficients(params)._replace(...)``) to reach corners of the
code on short logs.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from filter.params import DEG, FilterParams

#: start-up window (s): gyro, accelerometer and magnetometer data averaged in the first body frame for the initial
#: attitude (METHOD.md eq. 12): long enough to average a stride's accelerations down, short for a quick start
INIT_S = 1.0

# --- initial uncertainty (1σ of P0) and the drives of the other sensor-error states ---------------------------
#: accelerometer bias 1σ (m/s²): 60 mg, the zero-g offset class of consumer MEMS accelerometers (±40–80 mg)
ACCEL_BIAS_SIGMA0_M_S2 = 0.06 * 9.80665
#: gyro scale-factor 1σ (dimensionless) and its random-walk drive (1/√s): phone gyros have 1–3 % scale errors
GYRO_SCALE_SIGMA0 = 0.03
GYRO_SCALE_DRIVE = 1e-6
#: accelerometer scale-factor 1σ and drive: consumer accelerometers' sensitivity tolerance ±2 %
ACCEL_SCALE_SIGMA0 = 0.02
ACCEL_SCALE_DRIVE = 1e-6
#: gyro axis misalignment / cross-axis terms 1σ and drive: cross-axis sensitivity of a few 0.1 %
GYRO_MIS_SIGMA0 = 0.005
GYRO_MIS_DRIVE = 1e-6
#: roll/pitch 1σ (rad): the start-up window integrates the gyro with its bias unknown (bias × 0.5 s of tilt)
#: plus walking accelerations in the gravity estimate
ATT_SIGMA0_RAD = 3.0 * DEG
#: heading 1σ (rad): the start-up field is a single, possibly disturbed, capture
HEADING_SIGMA0_RAD = 10.0 * DEG
#: velocity (m/s) and position (m) 1σ at start-up: a walker, not a vehicle
VEL_SIGMA0_M_S = 1.0
POS_SIGMA0_M = 1.0

# --- pseudo-position (METHOD.md eq. 5) -------------------------------------------------------------------------
#: period (s) of the pseudo-position update: the position change over it is observed as zero
PSEUDO_PERIOD_S = 1.0
#: its 1σ: the largest INS position change over the previous PSEUDO_TUNE_PERIODS periods × PSEUDO_SIGMA_FACTOR,
#: clipped to [PSEUDO_SIGMA_MIN_M, PSEUDO_SIGMA_MAX_M] m — a walker's displacement is persistent, not white, so
#: the factor is several times the observed change
PSEUDO_TUNE_PERIODS = 3
PSEUDO_SIGMA_FACTOR = 5.0
PSEUDO_SIGMA_MIN_M = 0.05
PSEUDO_SIGMA_MAX_M = 10.0

# --- accelerometer window update (METHOD.md eqs. 6-8, the window form) ------------------------------------------
#: window length (s): about one stride, over which walking accelerations average out
ACCEL_WINDOW_S = 1.0
#: windows whose rms bias-corrected rate exceeds this (rad/s) are skipped: a swinging device's centripetal and
#: tangential force would read as tilt
ACCEL_MAX_RATE_RAD_S = 2.0
#: sustained clipping: a clipped sample counts when at least ACCEL_SAT_MIN_FRACTION of the samples of the last
#: ACCEL_SAT_WINDOW_S s are clipped; every gyro step then adds ACCEL_SAT_VEL_NOISE² dt ((m/s)², m/s/√s) to the
#: velocity variance, so that the unknown force beyond the range decouples the velocity instead of tilting the
#: attitude (the force lost is one-signed every stride, so the noise is large; sporadic clipping is left alone)
ACCEL_SAT_MIN_FRACTION = 0.05
ACCEL_SAT_WINDOW_S = 2.0
ACCEL_SAT_VEL_NOISE = 20.0

# --- magnetometer (METHOD.md eqs. 9-10, relative-attitude form with stochastic cloning) -------------------------
#: update rate (Hz) inside QSMF periods: the field errors of a walking body are correlated over ~0.1 s
MAG_UPDATE_HZ = 10.0
#: samples averaged for each period's reference field capture
MAG_CAPTURE_SAMPLES = 5
#: NIS gate of the 3-D relative update: χ²₃ 99.9 %
MAG_GATE_NIS = 16.27
#: consecutive NIS rejections after which the reference field is captured again
MAG_RECAPTURE_AFTER = 10
#: residual hard iron (after the one removed before the filter): 1σ (µT) and drive (µT/√s)
MAG_HARD_IRON_SIGMA0_UT = 3.0
MAG_HARD_IRON_DRIVE = 0.01
#: residual magnetometer lag (after the time-offset estimate): 1σ (s) and drive (s/√s)
MAG_LAG_SIGMA0_S = 0.02
MAG_LAG_DRIVE = 1e-4
#: joining falsely split QSMF periods: a new period within MAG_JOIN_GAP_S s of the last in-period sample keeps
#: the held reference when its capture agrees within max(MAG_JOIN_TOL_UT, MAG_JOIN_SCATTER_K × the running rms
#: innovation), capped at MAG_JOIN_TOL_MAX_UT (the offline QSMF detector's join tolerance and gap)
MAG_JOIN_GAP_S = 2.5
MAG_JOIN_TOL_UT = 3.0
MAG_JOIN_SCATTER_K = 3.0
MAG_JOIN_TOL_MAX_UT = 8.0
#: forgetting length (accepted updates) of the running mean |ν|² that scales the period-join tolerance
JOIN_N = 100
#: no join while the exponentially weighted SD of |m| (time constant MAG_JOIN_SPREAD_TAU_S s) is at or above
#: MAG_JOIN_SPREAD_MAX_UT µT: a field whose magnitude moves by that much is no uniform field
MAG_JOIN_SPREAD_MAX_UT = 6.0
MAG_JOIN_SPREAD_TAU_S = 5.0

# --- R from the innovations (covariance matching) and their whiteness --------------------------------------------
#: window (accepted updates) of the covariance-matching R factor, accelerometer and magnetometer
NIS_WINDOW = 20
#: upper clip of that factor
NIS_ADAPT_MAX = 100.0
#: block (updates) of the innovations' batch-means correlation factor (time-correlated errors count less)
NIS_CORR_BLOCK = 5
#: long magnetometer window (accepted updates): the whiteness of its innovations sets the R floor, the bias drive,
#: the sync σ, the sample averaging and the reported σ; its rules start once MAG_SHRINK_MIN_FILL are in
MAG_SHRINK_WINDOW = 300
MAG_SHRINK_MIN_FILL = 60
#: smallest R factor white innovations can earn
MAG_SHRINK_MIN = 0.1
#: correlation factor at and above which the innovations count as fully correlated (whiteness weight 0)
WHITE_MAX_CORR = 2.0
#: block (updates) of the long window's block NIS that scales the reported gyro-bias σ (2 s at 10 Hz; 0 in a
#: coefficient record: no factor, for studies)
SIGMA_CORR_BLOCK = 20

# --- the drift guard (the filter acts when its bias moves faster than its model allows) --------------------------
#: χ²₃ quantile (99.9 %) of the bias-motion statistic, tested after every accepted magnetometer update: a
#: consistent filter's estimate moves from an earlier anchor by Δb with covariance S = P_bb(anchor) + q² Δt −
#: P_bb(now) (the information gained plus the bias drive q in force; filter.model.bias_motion_stat); Δbᵀ S⁻¹ Δb
#: beyond this means the updates pulled the bias further than the model allows — a slowly rotating field the held
#: reference absorbs into the bias, invisible to the innovations. The filter then acts
#: (filter.model.guard_moments: b̂ −= Δb/2, P_bb += Δb Δbᵀ/4), holds the magnetometer updates for the rest of the
#: QSMF period, flags the epoch (Track ``guard``) and counts it (health 'drifting').
GUARD_NIS = 16.27
#: the guard's anchors (b̂_g, P_bb, t) are taken this many seconds apart and it tests against the older one: a
#: baseline of GUARD_WINDOW_S to twice that (the QSMF detector's two-anchor drift test), long against the
#: stride-scale scatter of the estimate and short against a two-minute walk. Over 20 s the default drive lets
#: the bias move by 1e-4 × √20 rad/s = 0.026 deg/s (1σ).
GUARD_WINDOW_S = 20.0

# --- zero rate, sanity gate, numerics ---------------------------------------------------------------------------
#: gyro samples averaged per zero-rate update
ZERO_RATE_SAMPLES = 20
#: an update that would put a gyro-bias axis beyond this (rad/s) is rejected (consumer gyro turn-on bias range)
GATE_BIAS_MAX_RAD_S = 20.0 * DEG
#: an update that would move a gyro-bias axis by more than this many prior σ is rejected (zero rate exempt)
GATE_STEP_SIGMA = 6.0
#: the covariance is propagated every this many gyro samples (and before every update)
COV_EVERY = 8

# --- health (filter.health: what the Track's health column says; the estimates do not read these) -------------
#: time constant (s) of the exponential averages of the innovation statistics: a few strides, ~100 magnetometer
#: updates (a χ²₃ mean over 100 updates scatters by ±0.1 per degree of freedom)
HEALTH_TAU_S = 10.0
#: mean NIS per degree of freedom above which the updates disagree with the filter's S ('inconsistent'): 3 is
#: far outside the scatter of a consistent filter's χ² mean over HEALTH_TAU_S (±0.1 magnetometer, ±0.3 accel)
HEALTH_NIS_MAX = 3.0
#: mean adaptive R factor α above which the filter agrees with its updates only by inflating R ('inflated'):
#: errors ~3x the modelled σ the noise model leaves out
HEALTH_ALPHA_MAX = 10.0
#: fraction of magnetometer updates refused by the NIS gate above which the field is not the reference's
HEALTH_REJECT_MAX = 0.5
#: the exponentially averaged count of drift-guard actions (GUARD_NIS) at and above which the health is
#: 'drifting': e⁻¹, one action within the last HEALTH_TAU_S
HEALTH_GUARD_MIN = math.exp(-1.0)


class Coefficients(NamedTuple):
    """Every number the EKF reads (units as in :class:`filter.FilterParams` and the constants above). The noise
    terms are totals: ``gyro_noise`` (rad/s/√Hz), ``accel_noise`` (m/s²/√Hz), ``gyro_bias_drive`` (rad/s/√s,
    correlated innovations) / ``gyro_bias_drive_white`` (white), ``accel_bias_drive`` (m/s²/√s), ``mag_noise_uT``
    (the sensor's, µT)."""

    gyro_noise: float
    accel_noise: float
    mag_noise_uT: float
    gyro_bias_sigma0: float
    gyro_bias_drive: float
    gyro_bias_drive_white: float
    accel_bias_sigma0: float
    accel_bias_drive: float
    gyro_scale_sigma0: float
    gyro_scale_drive: float
    accel_scale_sigma0: float
    accel_scale_drive: float
    gyro_mis_sigma0: float
    gyro_mis_drive: float
    att_sigma0_rad: float
    heading_sigma0_rad: float
    vel_sigma0_m_s: float
    pos_sigma0_m: float
    pseudo_period_s: float
    pseudo_tune_periods: int
    pseudo_sigma_factor: float
    pseudo_sigma_min_m: float
    pseudo_sigma_max_m: float
    pseudo_vel_sigma_m_s: float
    accel_window_s: float
    accel_window_sigma: float
    accel_max_rate: float
    accel_sat_min_fraction: float
    accel_sat_window_s: float
    sat_vel_noise: float
    use_mag: bool
    mag_update_hz: float
    mag_capture_samples: int
    mag_sigma_floor_uT: float
    mag_sync_sigma_s: float
    mag_sync_sigma_white_s: float
    mag_rel_gate_nis: float
    mag_recapture_after: int
    guard_nis: float
    guard_window_s: float
    mag_hard_iron_sigma0_uT: float
    mag_hard_iron_drive: float
    mag_lag_sigma0_s: float
    mag_lag_drive: float
    mag_join_gap_s: float
    mag_join_tol_uT: float
    mag_join_scatter_k: float
    mag_join_tol_max_uT: float
    mag_join_spread_max_uT: float
    mag_join_spread_tau_s: float
    mag_nis_window: int
    accel_nis_window: int
    nis_adapt_max: float
    nis_corr_block: int
    mag_shrink_window: int
    mag_shrink_min_fill: int
    mag_shrink_min: float
    mag_shrink_white_max: float
    sigma_corr_block: int
    zero_rate_samples: int
    zero_rate_floor: float
    gate_bias_max: float
    gate_step_sigma: float
    cov_every: int
    output_hz: float


def coefficients(params: FilterParams) -> Coefficients:
    """The record for ``params`` with the module's constants: the sensor's physics and the filter's own terms
    combined in quadrature (``gyro_noise`` = √(sensor gyro noise² + ``gyro_motion_noise``²), etc.)."""
    p = params
    s = p.sensor
    return Coefficients(
        gyro_noise=math.hypot(s.gyro_noise_density, p.gyro_motion_noise),
        accel_noise=math.hypot(s.accel_noise_density, p.accel_motion_noise), mag_noise_uT=s.mag_noise_uT,
        gyro_bias_sigma0=p.gyro_bias_sigma0, gyro_bias_drive=math.hypot(s.gyro_bias_rw, p.gyro_bias_motion_drive),
        gyro_bias_drive_white=math.hypot(s.gyro_bias_rw, p.gyro_bias_motion_drive_white),
        accel_bias_sigma0=ACCEL_BIAS_SIGMA0_M_S2, accel_bias_drive=s.accel_bias_rw, gyro_scale_sigma0=GYRO_SCALE_SIGMA0,
        gyro_scale_drive=GYRO_SCALE_DRIVE,
        accel_scale_sigma0=ACCEL_SCALE_SIGMA0, accel_scale_drive=ACCEL_SCALE_DRIVE, gyro_mis_sigma0=GYRO_MIS_SIGMA0,
        gyro_mis_drive=GYRO_MIS_DRIVE, att_sigma0_rad=ATT_SIGMA0_RAD, heading_sigma0_rad=HEADING_SIGMA0_RAD,
        vel_sigma0_m_s=VEL_SIGMA0_M_S, pos_sigma0_m=POS_SIGMA0_M, pseudo_period_s=PSEUDO_PERIOD_S,
        pseudo_tune_periods=PSEUDO_TUNE_PERIODS, pseudo_sigma_factor=PSEUDO_SIGMA_FACTOR,
        pseudo_sigma_min_m=PSEUDO_SIGMA_MIN_M, pseudo_sigma_max_m=PSEUDO_SIGMA_MAX_M,
        pseudo_vel_sigma_m_s=p.pseudo_vel_sigma_m_s, accel_window_s=ACCEL_WINDOW_S,
        accel_window_sigma=p.accel_window_sigma, accel_max_rate=ACCEL_MAX_RATE_RAD_S,
        accel_sat_min_fraction=ACCEL_SAT_MIN_FRACTION, accel_sat_window_s=ACCEL_SAT_WINDOW_S,
        sat_vel_noise=ACCEL_SAT_VEL_NOISE, use_mag=bool(p.use_mag), mag_update_hz=MAG_UPDATE_HZ,
        mag_capture_samples=MAG_CAPTURE_SAMPLES, mag_sigma_floor_uT=p.mag_sigma_floor_uT,
        mag_sync_sigma_s=p.mag_sync_sigma_s, mag_sync_sigma_white_s=p.mag_sync_sigma_white_s,
        mag_rel_gate_nis=MAG_GATE_NIS, mag_recapture_after=MAG_RECAPTURE_AFTER,
        guard_nis=GUARD_NIS, guard_window_s=GUARD_WINDOW_S,
        mag_hard_iron_sigma0_uT=MAG_HARD_IRON_SIGMA0_UT, mag_hard_iron_drive=MAG_HARD_IRON_DRIVE,
        mag_lag_sigma0_s=MAG_LAG_SIGMA0_S, mag_lag_drive=MAG_LAG_DRIVE, mag_join_gap_s=MAG_JOIN_GAP_S,
        mag_join_tol_uT=MAG_JOIN_TOL_UT, mag_join_scatter_k=MAG_JOIN_SCATTER_K,
        mag_join_tol_max_uT=MAG_JOIN_TOL_MAX_UT, mag_join_spread_max_uT=MAG_JOIN_SPREAD_MAX_UT,
        mag_join_spread_tau_s=MAG_JOIN_SPREAD_TAU_S, mag_nis_window=NIS_WINDOW, accel_nis_window=NIS_WINDOW,
        nis_adapt_max=NIS_ADAPT_MAX, nis_corr_block=NIS_CORR_BLOCK, mag_shrink_window=MAG_SHRINK_WINDOW,
        mag_shrink_min_fill=MAG_SHRINK_MIN_FILL, mag_shrink_min=MAG_SHRINK_MIN, mag_shrink_white_max=WHITE_MAX_CORR,
        sigma_corr_block=SIGMA_CORR_BLOCK, zero_rate_samples=ZERO_RATE_SAMPLES, zero_rate_floor=p.zero_rate_floor,
        gate_bias_max=GATE_BIAS_MAX_RAD_S, gate_step_sigma=GATE_STEP_SIGMA, cov_every=COV_EVERY,
        output_hz=float(p.output_hz),
    )


def check(c: Coefficients) -> Coefficients:
    """``c`` when its values are usable (windows > blocks > 1, positive rates), else a FilterError naming the value."""
    from filter.errors import FilterError

    if not ((c.sigma_corr_block == 0 or c.mag_shrink_window > c.sigma_corr_block > 1)
            and c.mag_nis_window >= c.nis_corr_block > 1 and c.accel_nis_window >= 1
            and 1 <= c.mag_shrink_min_fill <= c.mag_shrink_window):
        raise FilterError(f"Coefficients: windows {c.mag_nis_window}/{c.accel_nis_window}/{c.mag_shrink_window} "
                          f"(fill {c.mag_shrink_min_fill}) and blocks {c.nis_corr_block}/{c.sigma_corr_block} "
                          "must satisfy window > block > 1 (sigma_corr_block 0: no σ factor)")
    for name in ("cov_every", "mag_capture_samples", "mag_recapture_after", "zero_rate_samples",
                 "pseudo_tune_periods"):
        if int(getattr(c, name)) < 1:
            raise FilterError(f"Coefficients.{name} = {getattr(c, name)}: must be an integer >= 1")
    if not (0 < c.pseudo_period_s < math.inf and 0 < c.accel_window_s < math.inf and c.mag_update_hz > 0):
        raise FilterError("Coefficients: pseudo_period_s, accel_window_s and mag_update_hz must be positive")
    return c
