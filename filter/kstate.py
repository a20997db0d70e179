"""The EKF's whole state as one container of arrays: :class:`KState`, built by :func:`new_state`.

The compiled event functions (:mod:`filter.events`) take it as one argument; the batch event loop
(:mod:`filter.kernel`) and the streaming class (:class:`filter.GyroCalibrationEKF`) each hold one. A NamedTuple
of arrays (numba passes it as one struct, no jitclass): the arrays are mutated in place, the scalars live in two
arrays, ``fs`` (float64) and ``iv`` (int64), at the named indices below.

Layout of the nominal state ``x`` and the error state (rows/columns of ``P``): :mod:`filter.state`. With the
magnetometer both are augmented after the 27 error states by the relative magnetometer update's static states:
the reference-field clone δm (3, µT, n; rows ``NE..NE+2``, zero while no clone is held; its nominal, the reference
field, in ``x[NE+1:NE+4]``), the residual hard iron δh (3, µT, b; rows ``IH..IH+2``, nominal ``x[IH+1:IH+4]``)
and the residual lag dτ (s; row ``IL``, nominal ``x[IL+1]``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from filter.coeffs import Coefficients
from filter.state import NE_MIS

#: error-state size (with the six gyro misalignment states); the extra magnetometer states follow it
NE = NE_MIS
#: first error row of the residual hard iron δh and the row of the residual lag dτ (with the magnetometer)
IH = NE + 3
IL = NE + 6
#: the augmented error-state size with the magnetometer
NEA_MAG = IL + 1

# --- float scalars (KState.fs) ----------------------------------------------------------------------------------
#: time of the state (the last gyro sample), s since t0
F_T = 0
#: start of the start-up window (s; nan: not started)
F_INIT_T0 = 1
#: the accelerometer window's length so far (s) and its Σ |ω̂|² dt (rad²/s)
F_AW_T = 2
F_AW_W2 = 3
#: time of the last pseudo-position update (s)
F_PP_T = 4
#: time of the last magnetometer update (s) and of the last magnetometer sample inside a QSMF period (s)
F_MAG_T = 5
F_MAG_LAST_T = 6
#: running mean |ν|² of the accepted relative magnetometer updates (µT², forgetting JOIN_N)
F_JOIN_SC2 = 7
#: the sample averaging's whiteness in force (< 0: not known yet)
F_AV_WW = 8
#: the magnetometer sync term's σ_t in force (s)
F_MSYNC = 9
#: the factor on the reported gyro-bias σ
F_SFAC = 10
#: the next output epoch's time (s; nan: none yet)
F_NEXT_OUT = 11
#: gravity (m/s²) and the nominal gyro rate (Hz, the zero-rate update's noise)
F_G = 12
F_GRATE = 13
#: variance of the reference-field capture's mean (µT² per axis)
F_CAP_VAR = 14
N_FS = 15

# --- int scalars (KState.iv) ------------------------------------------------------------------------------------
I_HAVE_PREV = 0  # a gyro sample has been seen
I_HAVE_ACCEL = 1  # an accelerometer sample has been seen
I_INIT = 2  # the filter has started
I_INIT_NF = 3  # accelerometer / magnetometer samples summed over the start-up window
I_INIT_NM = 4
I_N_ACC = 5  # gyro steps accumulated since the last propagation
I_ZR_N = 6  # quasi-static samples summed for the zero-rate update
I_PP_LEN = 7  # length of the pseudo-position history
I_MAG_PID = 8  # the QSMF period in force (−1: none)
I_MAG_N = 9  # capture samples of the reference field so far
I_MAG_REJ = 10  # consecutive NIS rejections of the magnetometer update
I_CLONE = 11  # a reference-field clone is held
I_JOIN_PENDING = 12  # the new period's capture is to be compared with the held reference
I_JOIN_N = 13  # accepted relative magnetometer updates (for JOIN_N)
I_AV_N = 14  # magnetometer samples in the sample averaging's sums
I_AV_C = 15  # the other updates' count at its first sample
I_AW_BAD = 16  # the accelerometer window holds a clipped sample
I_ASAT = 17  # the last accelerometer sample is clipped / within sustained clipping
I_ASUS = 18
I_FLAGS = 19  # update flags since the last output epoch
I_N_OUT = 20  # output epochs written
I_REL = 21  # the relative magnetometer update's extra states are in use
N_IV = 22

# --- scratch (KState.m33 (N_M33, 3, 3), KState.v3 (N_V3, 3)) ---------------------------------------------------
M_A, M_AI, M_CG, M_C0, M_E, M_CM, M_C1, M_MX, M_L = range(9)
N_M33 = 9
V_UG, V_TMP, V_FNV, V_YM, V_WM, V_NU = range(6)
N_V3 = 6
#: the accelerometer window's (3, 3) sums (KState.aw3): Σ Ca dt, Σ Caf dt, G, G_s, ∫[f_n×]G dt, ∫[f_n×]G_s dt
A_CA, A_CAF, A_G, A_GS, A_SG, A_SGS = range(6)


class KState(NamedTuple):
    """Every array the EKF's event functions read and write (sizes: ``nea`` the error state, 27 or 34)."""

    x: np.ndarray  # (nea + 1,) nominal state
    P: np.ndarray  # (nea, nea) error covariance
    p0: np.ndarray  # (NE,) diag P0 (the variances at start-up)
    acc: np.ndarray  # (6, 3, 3) transition blocks: 0 Σ dt (and [0, 0, 2] the clipped velocity variance),
    # 1 Σ f_n dt (row 0), 2 Σ Ca dt, 3 Σ Caf dt, 4 Σ Cg dt, 5 Σ Cgw dt
    accm: np.ndarray  # (3, 6) Σ C_g W(ω̂) dt (the misalignment columns of ψ̇)
    tau_inv: np.ndarray  # (nea,) inverse time constants (0: random walks)
    qd: np.ndarray  # (nea,) process-noise densities (the gyro-bias entries follow the adapted drive)
    aw_fn: np.ndarray  # (3,) the accelerometer window's Σ f_n dt
    aw3: np.ndarray  # (6, 3, 3) its (3, 3) sums (A_* indices)
    awm: np.ndarray  # (2, 3, 6) G_m and ∫[f_n×]G_m dt (misalignment states)
    init_R: np.ndarray  # (3, 3) the start-up window's gyro attitude (first body frame)
    init_f: np.ndarray  # (3,) Σ of its specific force in the first body frame
    init_m: np.ndarray  # (3,) Σ of its field
    gprev: np.ndarray  # (3,) the previous raw gyro sample (rad/s)
    alast: np.ndarray  # (3,) the last accelerometer sample (m/s²)
    w: np.ndarray  # (3,) the last corrected rate ω̂ (rad/s, b)
    f: np.ndarray  # (3,) the last corrected specific force (scratch)
    zr_sum: np.ndarray  # (3,) Σ gyro of the quasi-static samples
    pp_anchor: np.ndarray  # (3,) the position at the last pseudo-position update
    pp_hist: np.ndarray  # (pseudo_tune_periods,) the last periods' position changes
    mag_ref: np.ndarray  # (3,) the captured reference field (µT, n)
    mag_sum: np.ndarray  # (3,) Σ C̃ (m − ĥ) of the capture samples
    csum: np.ndarray  # (3, 3) Σ C̃ of the capture samples
    sp: np.ndarray  # (4,) the |m| spread: last time, first time, EW mean, EW variance
    av_z: np.ndarray  # (3,) the sample averaging's Σ C̃ (m − ĥ)
    av_w: np.ndarray  # (3,) and Σ C̃ ω̂
    ad: np.ndarray  # (3, n, 6) the adaptation rings (accelerometer, magnetometer, long magnetometer)
    ad_n: np.ndarray  # (3,) int64 rows pushed into each ring
    ls: np.ndarray  # the long ring's running sums
    ls2: np.ndarray  # its block sums over sigma_corr_block
    mis_r: np.ndarray  # (6,) int64 row of each misalignment term (filter.state.MIS_PAIRS)
    mis_c: np.ndarray  # (6,) int64 its column
    counts: np.ndarray  # (9,) int64 update counts (filter.health.COUNT_KEYS)
    nis_sum: np.ndarray  # (7,) Σ NIS by kind, Σ α of the accelerometer and magnetometer updates
    drive_out: np.ndarray  # (3,) the gyro-bias drive in force, the last whiteness weight, the σ factor
    st: np.ndarray  # (6,) the last update's NIS, νᵀν, tr(H P Hᵀ), standardised innovation
    T1: np.ndarray  # (ne, ne) propagation scratch
    T2: np.ndarray  # (ne, ne)
    Tc: np.ndarray  # (3, nea) clone scratch
    H: np.ndarray  # (3, nea) measurement rows
    R: np.ndarray  # (3, 3) measurement noise
    m33: np.ndarray  # (N_M33, 3, 3) scratch matrices (M_* indices)
    v3: np.ndarray  # (N_V3, 3) scratch vectors (V_* indices)
    fs: np.ndarray  # (N_FS,) float scalars (F_* indices)
    iv: np.ndarray  # (N_IV,) int64 scalars (I_* indices)


def new_state(cf: Coefficients, gravity_m_s2: float, gyro_rate_hz: float, p0diag: np.ndarray) -> KState:
    """The state before the first sample: P = diag(``p0diag``) (27,) until start-up, rings and sums empty.
    ``gyro_rate_hz``: the nominal gyro rate (the zero-rate update's noise; nan: set later, before start-up ends)."""
    from filter.kernel_steps import _process_noise_diag

    rel = bool(cf.use_mag)
    nea = NEA_MAG if rel else NE
    x = np.zeros(nea + 1)
    x[6] = 1.0
    nr = max(1, max(cf.accel_nis_window, cf.mag_nis_window, cf.mag_shrink_window))
    mis_r = np.array([0, 0, 1, 1, 2, 2], np.int64)
    mis_c = np.array([1, 2, 0, 2, 0, 1], np.int64)
    init_R = np.eye(3)
    alast = np.zeros(3)
    alast[2] = gravity_m_s2
    sp = np.zeros(4)
    sp[0] = -math.inf
    fs = np.zeros(N_FS)
    fs[F_T] = -math.inf
    fs[F_INIT_T0] = math.nan
    fs[F_MAG_T] = -math.inf
    fs[F_MAG_LAST_T] = -math.inf
    fs[F_AV_WW] = -1.0
    fs[F_MSYNC] = cf.mag_sync_sigma_s
    fs[F_SFAC] = 1.0
    fs[F_NEXT_OUT] = math.nan
    fs[F_G] = gravity_m_s2
    fs[F_GRATE] = gyro_rate_hz
    fs[F_CAP_VAR] = (cf.mag_noise_uT ** 2 + cf.mag_sigma_floor_uT ** 2) / cf.mag_capture_samples
    iv = np.zeros(N_IV, np.int64)
    iv[I_MAG_PID] = -1
    iv[I_REL] = int(rel)
    P = np.zeros((nea, nea))
    P[np.arange(NE), np.arange(NE)] = p0diag
    return KState(
        x=x, P=P, p0=np.asarray(p0diag, np.float64).copy(), acc=np.zeros((6, 3, 3)), accm=np.zeros((3, 6)), tau_inv=np.zeros(nea),
        qd=_process_noise_diag(cf, np.int64(nea), np.int64(IL), np.int64(IH), rel),
        aw_fn=np.zeros(3), aw3=np.zeros((6, 3, 3)), awm=np.zeros((2, 3, 6)), init_R=init_R, init_f=np.zeros(3),
        init_m=np.zeros(3), gprev=np.zeros(3), alast=alast, w=np.zeros(3), f=np.zeros(3), zr_sum=np.zeros(3),
        pp_anchor=np.zeros(3), pp_hist=np.zeros(cf.pseudo_tune_periods), mag_ref=np.zeros(3), mag_sum=np.zeros(3),
        csum=np.zeros((3, 3)), sp=sp, av_z=np.zeros(3), av_w=np.zeros(3), ad=np.zeros((3, nr, 6)),
        ad_n=np.zeros(3, np.int64), ls=np.zeros(8 + max(1, cf.mag_shrink_window)),
        ls2=np.zeros(4 + max(1, cf.mag_shrink_window)), mis_r=mis_r, mis_c=mis_c,
        counts=np.zeros(9, np.int64), nis_sum=np.zeros(7), drive_out=np.array([cf.gyro_bias_drive, math.nan, 1.0]),
        st=np.zeros(6), T1=np.zeros((NE, NE)), T2=np.zeros((NE, NE)), Tc=np.zeros((3, nea)), H=np.zeros((3, nea)),
        R=np.zeros((3, 3)), m33=np.zeros((N_M33, 3, 3)), v3=np.zeros((N_V3, 3)), fs=fs, iv=iv,
    )


def initial_variances(cf: Coefficients) -> np.ndarray:
    """diag P0 (27,): the squares of the initial sigmas (heading: ``heading_sigma0_rad`` on ψ_z)."""
    s = np.zeros(NE)
    s[21:27] = cf.gyro_mis_sigma0
    s[0:3] = cf.pos_sigma0_m
    s[3:6] = cf.vel_sigma0_m_s
    s[6:9] = cf.att_sigma0_rad
    s[8] = cf.heading_sigma0_rad
    s[9:12] = cf.gyro_bias_sigma0
    s[12:15] = cf.accel_bias_sigma0
    s[15:18] = cf.gyro_scale_sigma0
    s[18:21] = cf.accel_scale_sigma0
    return s**2
