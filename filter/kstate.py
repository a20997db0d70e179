"""The EKF's whole state as one container of arrays: :class:`KState`, built by :func:`new_state`.

The compiled event functions (:mod:`filter.events`) take it as one argument; the batch event loop
(:mod:`filter.kernel`) and the streaming class (:class:`filter.GyroCalibrationEKF`) each hold one. A NamedTuple
of a few arrays (numba passes it as one struct, no jitclass): the arrays are mutated in place; the scalars and the
small parts live in them at the named indices below (views: ``S.b33[B_ACC:B_ACC + 6]``, ``S.f[F_T]``, …).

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
from numba.core import cgutils, types
from numba.core.typing import signature
from numba.extending import intrinsic, overload

from filter.coeffs import Coefficients
from filter.health import COUNT_KEYS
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
I_MAG_HOLD = 22  # the drift guard holds the magnetometer updates for the rest of the QSMF period
N_IV = 23

# --- the (3, 3) blocks (KState.b33, rows) -----------------------------------------------------------------------
#: the transition blocks (6 rows): 0 Σ dt (and [0, 0, 2] the clipped velocity variance), 1 Σ f_n dt (row 0),
#: 2 Σ Ca dt, 3 Σ Caf dt, 4 Σ Cg dt, 5 Σ Cgw dt
B_ACC = 0
#: the accelerometer window's (3, 3) sums (6 rows, A_* within): Σ Ca dt, Σ Caf dt, G, G_s, ∫[f_n×]G dt,
#: ∫[f_n×]G_s dt
B_AW = 6
A_CA, A_CAF, A_G, A_GS, A_SG, A_SGS = range(6)
#: the start-up window's gyro attitude (first body frame), Σ C̃ of the capture samples, the measurement noise R
B_INIT_R = 12
B_CSUM = 13
B_R = 14
#: scratch matrices (M_* rows from B_M)
B_M = 15
M_A, M_AI, M_CG, M_C0, M_E, M_CM, M_C1, M_MX, M_L, M_SG, M_SGI = range(B_M, B_M + 11)
N_B33 = B_M + 11
# --- the (3, 6) blocks (KState.b36): Σ C_g W(ω̂) dt (the misalignment columns of ψ̇), the window's G_m and
# ∫[f_n×]G_m dt
B_ACCM, B_GM, B_SGM = 0, 1, 2
N_B36 = 3
# --- rows of the state's length (KState.bn): inverse time constants (0: random walks), process-noise densities
# (the gyro-bias entries follow the adapted drive), the measurement rows H (3), the clone scratch (3)
N_TAU, N_QD, N_H, N_TC = 0, 1, 2, 5
N_BN = 8
# --- 3-vectors (KState.v, rows) ---------------------------------------------------------------------------------
V_GPREV = 0  # the previous raw gyro sample (rad/s)
V_ALAST = 1  # the last accelerometer sample (m/s²)
V_W = 2  # the last corrected rate ω̂ (rad/s, b)
V_F = 3  # the last corrected specific force
V_ZR = 4  # Σ gyro of the quasi-static samples
V_ANCHOR = 5  # the position at the last pseudo-position update
V_MREF = 6  # the reference field (µT, n)
V_MSUM = 7  # Σ C̃ (m − ĥ) of the capture samples
V_AVZ = 8  # the sample averaging's Σ C̃ (m − ĥ) and Σ C̃ ω̂
V_AVW = 9
V_INITF = 10  # Σ of the start-up window's specific force and field in the first body frame
V_INITM = 11
V_AWFN = 12  # the accelerometer window's Σ f_n dt
V_UG, V_TMP, V_FNV, V_YM, V_WM, V_NU = range(13, 19)  # scratch
N_V = 19
# --- float arrays after the scalars (KState.f) -------------------------------------------------------------------
O_P0 = N_FS  # diag P0 (NE)
O_SP = O_P0 + NE  # the |m| spread (4): last time, first time, EW mean, EW variance
O_ST = O_SP + 4  # the last update's NIS, νᵀν, tr(H P Hᵀ), standardised innovation (6)
O_DRIVE = O_ST + 6  # the gyro-bias drive in force, the last whiteness weight, the σ factor (3)
O_NIS = O_DRIVE + 3  # Σ NIS by kind, Σ α of the accelerometer and magnetometer updates (7)
O_GD = O_NIS + 7  # the drift guard's two anchors (28, filter.kernel_adapt._guard_anchor)
N_F = O_GD + 28
# --- int arrays after the scalars (KState.i) ---------------------------------------------------------------------
O_ADN = N_IV  # rows pushed into each adaptation ring (3)
O_COUNTS = O_ADN + 3  # update counts (N_COUNTS, filter.health.COUNT_KEYS)
N_COUNTS = len(COUNT_KEYS)
O_MISR = O_COUNTS + N_COUNTS  # row and column of each misalignment term (6 each, filter.state.MIS_PAIRS)
O_MISC = O_MISR + 6
N_I = O_MISC + 6


class KState(NamedTuple):
    """Every array the EKF's event functions read and write, in few arrays (numba copies and reference-counts
    each array of a tuple at every call: few arrays keep the calls and their compile cheap); the named parts are
    views at the indices above (``nea``: the error state's size, 27 or 34). The properties name them for Python."""

    x: np.ndarray  # (nea + 1,) nominal state
    P: np.ndarray  # (nea, nea) error covariance
    T: np.ndarray  # (2, NE, NE) propagation scratch
    b33: np.ndarray  # (N_B33, 3, 3) the (3, 3) blocks (B_*)
    b36: np.ndarray  # (N_B36, 3, 6) the (3, 6) blocks
    bn: np.ndarray  # (N_BN, nea) rows of the state's length
    v: np.ndarray  # (N_V, 3) 3-vectors (V_*)
    f: np.ndarray  # (N_F,) float scalars (F_*) and small float arrays (O_*)
    i: np.ndarray  # (N_I,) int64 scalars (I_*) and small int arrays (O_*)
    ad: np.ndarray  # (3, n, 6) the adaptation rings (accelerometer, magnetometer, long magnetometer)
    ls: np.ndarray  # the long ring's running sums
    ls2: np.ndarray  # its block sums over sigma_corr_block
    pp_hist: np.ndarray  # (pseudo_tune_periods,) the last pseudo periods' position changes

    @property
    def fs(self) -> np.ndarray:
        return self.f[:N_FS]

    @property
    def iv(self) -> np.ndarray:
        return self.i[:N_IV]

    @property
    def acc(self) -> np.ndarray:
        return self.b33[B_ACC:B_ACC + 6]

    @property
    def aw3(self) -> np.ndarray:
        return self.b33[B_AW:B_AW + 6]

    @property
    def accm(self) -> np.ndarray:
        return self.b36[B_ACCM]

    @property
    def awm(self) -> np.ndarray:
        return self.b36[B_GM:B_SGM + 1]

    @property
    def counts(self) -> np.ndarray:
        return self.i[O_COUNTS:O_COUNTS + N_COUNTS]

    @property
    def nis_sum(self) -> np.ndarray:
        return self.f[O_NIS:O_NIS + 7]

    @property
    def drive_out(self) -> np.ndarray:
        return self.f[O_DRIVE:O_DRIVE + 3]

    @property
    def mis_r(self) -> np.ndarray:
        return self.i[O_MISR:O_MISR + 6]

    @property
    def mis_c(self) -> np.ndarray:
        return self.i[O_MISC:O_MISC + 6]


def new_state(cf: Coefficients, gravity_m_s2: float, gyro_rate_hz: float, p0diag: np.ndarray) -> KState:
    """The state before the first sample: P = diag(``p0diag``) (27,) until start-up, rings and sums empty.
    ``gyro_rate_hz``: the nominal gyro rate (the zero-rate update's noise; nan: set later, before start-up ends)."""
    from filter.kernel_steps import _process_noise_diag

    rel = bool(cf.use_mag)
    nea = NEA_MAG if rel else NE
    x = np.zeros(nea + 1)
    x[6] = 1.0
    nr = max(1, max(cf.accel_nis_window, cf.mag_nis_window, cf.mag_shrink_window))
    b33 = np.zeros((N_B33, 3, 3))
    b33[B_INIT_R] = np.eye(3)
    bn = np.zeros((N_BN, nea))
    bn[N_QD] = _process_noise_diag(cf, np.int64(nea), np.int64(IL), np.int64(IH), rel)
    v = np.zeros((N_V, 3))
    v[V_ALAST, 2] = gravity_m_s2
    f = np.zeros(N_F)
    f[F_T] = -math.inf
    f[F_INIT_T0] = math.nan
    f[F_MAG_T] = -math.inf
    f[F_MAG_LAST_T] = -math.inf
    f[F_AV_WW] = -1.0
    f[F_MSYNC] = cf.mag_sync_sigma_s
    f[F_SFAC] = 1.0
    f[F_NEXT_OUT] = math.nan
    f[F_G] = gravity_m_s2
    f[F_GRATE] = gyro_rate_hz
    f[F_CAP_VAR] = (cf.mag_noise_uT ** 2 + cf.mag_sigma_floor_uT ** 2) / cf.mag_capture_samples
    f[O_P0:O_P0 + NE] = p0diag
    f[O_SP] = -math.inf
    f[O_DRIVE:O_DRIVE + 3] = (cf.gyro_bias_drive, math.nan, 1.0)
    i = np.zeros(N_I, np.int64)
    i[I_MAG_PID] = -1
    i[I_REL] = int(rel)
    i[O_MISR:O_MISR + 6] = (0, 0, 1, 1, 2, 2)
    i[O_MISC:O_MISC + 6] = (1, 2, 0, 2, 0, 1)
    P = np.zeros((nea, nea))
    P[np.arange(NE), np.arange(NE)] = p0diag
    return KState(x=x, P=P, T=np.zeros((2, NE, NE)), b33=b33, b36=np.zeros((N_B36, 3, 6)), bn=bn, v=v, f=f, i=i,
                  ad=np.zeros((3, nr, 6)), ls=np.zeros(8 + max(1, cf.mag_shrink_window)),
                  ls2=np.zeros(4 + max(1, cf.mag_shrink_window)), pp_hist=np.zeros(cf.pseudo_tune_periods))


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


def borrowed(S: KState) -> KState:
    """``S`` with its arrays as unmanaged views (no reference counting) for the batch loop; in plain Python (the
    uncompiled path) ``S`` itself. Compiled (:func:`_ol_borrowed`), every array of the copy keeps the data pointer,
    shape and strides but has no NRT meminfo: numba increfs and decrefs each array of a tuple argument at every
    call and assignment, and every view taken of them (atomic operations: on a first 46-array layout of the state
    the loop measured 4.1 µs per gyro sample managed, 1.9 borrowed); unmanaged views need none. Valid while ``S``
    is alive: the loop that borrows holds ``S`` for its whole run."""
    return S


@intrinsic
def _unmanaged(typingctx, S):  # pragma: no cover - numba
    """The tuple ``S`` with every array's meminfo and parent set to NULL (see :func:`borrowed`)."""

    def codegen(context, builder, sig, args):
        tup = args[0]
        for i, ty in enumerate(sig.args[0].types):
            if isinstance(ty, types.Array):
                ary = context.make_array(ty)(context, builder, value=builder.extract_value(tup, i))
                ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
                ary.parent = cgutils.get_null_value(ary.parent.type)
                tup = builder.insert_value(tup, ary._getvalue(), i)
        return tup

    return signature(S, S), codegen


@overload(borrowed)
def _ol_borrowed(S):  # pragma: no cover - numba
    def impl(S):
        return _unmanaged(S)  # type: ignore[call-arg]

    return impl
