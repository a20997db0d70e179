"""The smoother's custom factors, linearised in bulk.

A ``gtsam.CustomFactor`` costs ~100 µs per linearisation in pybind11 overhead alone, and an hour has ~30 k of
them; the solver therefore keeps the gravity, magnetometer and displacement factors as arrays
(:class:`CustomBatch`) and linearises them with vectorised numpy into ``gtsam.JacobianFactor`` s (the readings of
one keyframe and QSMF period stacked into one factor). The arithmetic is that of the CustomFactors in
:mod:`smoother.factors` / :func:`smoother.graph.gravity_error_func`, including gtsam's robust reweighting
(``Robust::WhitenSystem``: rows × √w(‖whitened e‖)) and loss, and :meth:`CustomBatch.factors` materialises the
same factors as CustomFactors: ``tests/test_smoother_batch.py`` checks both linearisations and errors agree.

The scale-aware bias link (:func:`smoother.factors.scale_bias_between_error_func`) is linear in its variables,
so it enters the graph once as a ``gtsam.LinearContainerFactor`` (C++ relinearises it exactly).

Shapes: K keyframes, G gravity rows, L magnetometer readings, D displacement bounds. Keys as in
:mod:`smoother.graph`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, H, M, S, X

from smoother.factors import displacement_factor, gravity_error_func, gravity_scale_error_func, mag_factor


def robust_weights(r: np.ndarray, kind: str, k: float) -> tuple[np.ndarray, np.ndarray]:
    """gtsam's m-estimators on whitened error norms ``r`` (n,): (√weight (n,), loss (n,)).

    'huber': w = 1 (r <= k) else k/r, ρ = r²/2 or k(r − k/2); 'cauchy': w = k²/(k² + r²), ρ = k²/2 log(1 + r²/k²);
    'none': w = 1, ρ = r²/2."""
    if kind == "huber":
        big = r > k
        w = np.where(big, k / np.maximum(r, 1e-300), 1.0)
        rho = np.where(big, k * (r - 0.5 * k), 0.5 * r * r)
    elif kind == "cauchy":
        k2 = k * k
        w = k2 / (k2 + r * r)
        rho = 0.5 * k2 * np.log1p(r * r / k2)
    else:
        w = np.ones_like(r)
        rho = 0.5 * r * r
    return np.sqrt(w), rho


def _skew(u: np.ndarray) -> np.ndarray:
    """[u×] (n, 3, 3) of (n, 3)."""
    out = np.zeros((*u.shape[:-1], 3, 3))
    out[..., 0, 1] = -u[..., 2]
    out[..., 0, 2] = u[..., 1]
    out[..., 1, 0] = u[..., 2]
    out[..., 1, 2] = -u[..., 0]
    out[..., 2, 0] = -u[..., 1]
    out[..., 2, 1] = u[..., 0]
    return out


_UNIT: dict[int, Any] = {}


def _unit(m: int) -> Any:
    if m not in _UNIT:
        _UNIT[m] = gtsam.noiseModel.Unit.Create(m)
    return _UNIT[m]


@dataclass
class CustomBatch:
    """The custom (Python-arithmetic) factors of one graph as arrays.

    gravity: ``grav_kf`` (G,) keyframe, ``grav_f`` (G, 3) stride-mean specific force (m/s², b), ``grav_sigma``
    (G,) m/s², Huber ``grav_k``; e = R_nbᵀ [0, 0, g] − (f − b_a); with a joint gyro-matrix estimate ``grav_C``
    (G, 3, n_s): e = R_nbᵀ [0, 0, g] − (f − (b_a − C S)), keys [X, B, S] (:func:`gravity_scale_error_func`).
    magnetometer: ``mag_kf`` (L,), ``mag_period`` (L,), ``mag_z`` (L, 3) µT, ``mag_dRt`` (L, 3, 3) (ΔRᵀ, keyframe
    body → reading body, transposed), ``mag_sigma`` µT, loss ``mag_loss`` / ``mag_k``, ``with_h``;
    e = ΔRᵀ R_nbᵀ m_n + h_b − z.
    displacement: ``disp_i``, ``disp_j`` (D,), ``disp_sigma`` (D,) m; e = p_j − p_i.
    """

    g: float
    grav_kf: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    grav_f: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    grav_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    grav_k: float = 1.0
    mag_kf: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    mag_period: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    mag_z: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    mag_dRt: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    mag_sigma: float = 1.0
    mag_loss: str = "none"
    mag_k: float = 1.0
    with_h: bool = False
    disp_i: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    disp_j: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    disp_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    grav_C: np.ndarray | None = None

    def __post_init__(self) -> None:
        # readings of one (keyframe, period) run are stacked into one JacobianFactor: group boundaries
        L = len(self.mag_kf)
        if L:
            new = np.r_[True, (np.diff(self.mag_kf) != 0) | (np.diff(self.mag_period) != 0)]
            self._mag_starts = np.r_[np.flatnonzero(new), L]
        else:
            self._mag_starts = np.zeros(1, np.int64)
        self._up = np.array([0.0, 0.0, self.g])

    # -- state ------------------------------------------------------------------------------------------
    def _poses(self, values: gtsam.Values, n_kf: int) -> tuple[np.ndarray, np.ndarray]:
        P = gtsam.utilities.extractPose3(values)
        if P.shape[0] < n_kf:
            raise ValueError("values hold fewer poses than keyframes")
        return P[:n_kf, :9].reshape(n_kf, 3, 3), P[:n_kf, 9:]

    def _n_kf(self) -> int:
        n = 0
        for a in (self.grav_kf, self.mag_kf, self.disp_j):
            if len(a):
                n = max(n, int(a.max()) + 1)
        return n

    def _gravity(self, values: gtsam.Values, R: np.ndarray, jac: bool) -> tuple[Any, ...]:
        i = self.grav_kf
        ba = np.array([values.atConstantBias(B(int(k))).accelerometer() for k in i]).reshape(-1, 3)
        u = np.einsum("nji,j->ni", R[i], self._up)  # R_nbᵀ up
        e = u - (self.grav_f - ba)
        if self.grav_C is not None:
            e -= np.einsum("nij,j->ni", self.grav_C, values.atVector(S(0)))
        e /= self.grav_sigma[:, None]
        sw, rho = robust_weights(np.linalg.norm(e, axis=1), "huber", self.grav_k)
        if not jac:
            return (rho,)
        s = (sw / self.grav_sigma)[:, None, None]
        AX = np.zeros((len(i), 3, 6))
        AX[:, :, :3] = _skew(u) * s
        AB = np.zeros((len(i), 3, 6))
        AB[:, :, :3] = np.eye(3) * s
        AS = None if self.grav_C is None else -self.grav_C * s
        return rho, AX, AB, -e * sw[:, None], AS

    def _mag(self, values: gtsam.Values, R: np.ndarray, jac: bool) -> tuple[np.ndarray, ...]:
        kf = self.mag_kf
        periods = np.unique(self.mag_period)
        m_of = {int(k): values.atPoint3(M(int(k))) for k in periods}
        m = np.array([m_of[int(k)] for k in self.mag_period]).reshape(-1, 3)
        Rk = R[kf]
        u = np.einsum("nji,nj->ni", Rk, m)  # R_nbᵀ m_n
        pred = np.einsum("nij,nj->ni", self.mag_dRt, u)
        if self.with_h:
            pred = pred + values.atPoint3(H(0))
        e = (pred - self.mag_z) / self.mag_sigma
        sw, rho = robust_weights(np.linalg.norm(e, axis=1), self.mag_loss, self.mag_k)
        if not jac:
            return (rho,)
        s = (sw / self.mag_sigma)[:, None, None]
        AX = np.zeros((len(kf), 3, 6))
        AX[:, :, :3] = np.einsum("nij,njk->nik", self.mag_dRt, _skew(u)) * s
        AM = np.einsum("nij,nkj->nik", self.mag_dRt, Rk) * s  # ΔRᵀ R_nbᵀ
        AH = np.eye(3) * s
        return rho, AX, AM, AH, -e * sw[:, None]

    def _disp(self, R: np.ndarray, p: np.ndarray, jac: bool) -> tuple[np.ndarray, ...]:
        i, j = self.disp_i, self.disp_j
        e = (p[j] - p[i]) / self.disp_sigma[:, None]
        rho = 0.5 * np.sum(e * e, axis=1)
        if not jac:
            return (rho,)
        s = (1.0 / self.disp_sigma)[:, None, None]
        Ai = np.zeros((len(i), 3, 6))
        Ai[:, :, 3:] = -R[i] * s
        Aj = np.zeros((len(i), 3, 6))
        Aj[:, :, 3:] = R[j] * s
        return rho, Ai, Aj, -e

    # -- the two things a solver needs ----------------------------------------------------------------------
    def error(self, values: gtsam.Values) -> float:
        """Sum of the factors' errors at ``values`` (gtsam's 0.5‖e‖² or robust loss)."""
        n = self._n_kf()
        if n == 0:
            return 0.0
        R, p = self._poses(values, n)
        tot = 0.0
        if len(self.grav_kf):
            tot += float(np.sum(self._gravity(values, R, False)[0]))
        if len(self.mag_kf):
            tot += float(np.sum(self._mag(values, R, False)[0]))
        if len(self.disp_i):
            tot += float(np.sum(self._disp(R, p, False)[0]))
        return tot

    def linearize_into(self, values: gtsam.Values, lin: gtsam.GaussianFactorGraph) -> None:
        """Append the whitened JacobianFactors of every factor at ``values`` to ``lin``."""
        n = self._n_kf()
        if n == 0:
            return
        R, p = self._poses(values, n)
        add = lin.add
        if len(self.grav_kf):
            _, AX, AB, b, AS = self._gravity(values, R, True)
            u3 = _unit(3)
            if AS is None:
                for r, k in enumerate(self.grav_kf.tolist()):
                    add(X(k), AX[r], B(k), AB[r], b[r], u3)
            else:
                ks = S(0)
                for r, k in enumerate(self.grav_kf.tolist()):
                    add(X(k), AX[r], B(k), AB[r], ks, AS[r], b[r], u3)
        if len(self.mag_kf):
            _, AX, AM, AH, b = self._mag(values, R, True)
            st = self._mag_starts.tolist()
            kfs = self.mag_kf
            per = self.mag_period
            for a, z in itertools.pairwise(st):
                m = 3 * (z - a)
                k = int(kfs[a])
                if self.with_h:
                    add(
                        X(k), AX[a:z].reshape(m, 6), M(int(per[a])), AM[a:z].reshape(m, 3),
                        H(0), AH[a:z].reshape(m, 3), b[a:z].reshape(m), _unit(m),
                    )  # fmt: skip
                else:
                    add(X(k), AX[a:z].reshape(m, 6), M(int(per[a])), AM[a:z].reshape(m, 3), b[a:z].reshape(m), _unit(m))
        if len(self.disp_i):
            _, Ai, Aj, b = self._disp(R, p, True)
            u3 = _unit(3)
            for r, (i, j) in enumerate(zip(self.disp_i.tolist(), self.disp_j.tolist())):
                add(X(i), Ai[r], X(j), Aj[r], b[r], u3)

    def factors(self) -> list[gtsam.CustomFactor]:
        """The same factors as ``gtsam.CustomFactor`` s (the reference the bulk path is tested against)."""
        out: list[gtsam.CustomFactor] = []
        for r, k in enumerate(self.grav_kf.tolist()):
            g_noise = robust_noise(gtsam.noiseModel.Isotropic.Sigma(3, float(self.grav_sigma[r])), "huber", self.grav_k)
            if self.grav_C is None:
                out.append(gtsam.CustomFactor(g_noise, [X(k), B(k)], gravity_error_func(self.grav_f[r], self.g)))
            else:
                fn = gravity_scale_error_func(self.grav_f[r], self.g, self.grav_C[r])
                out.append(gtsam.CustomFactor(g_noise, [X(k), B(k), S(0)], fn))
        noise = robust_noise(gtsam.noiseModel.Isotropic.Sigma(3, self.mag_sigma), self.mag_loss, self.mag_k)
        for L in range(len(self.mag_kf)):
            keys = [X(int(self.mag_kf[L])), M(int(self.mag_period[L]))] + ([H(0)] if self.with_h else [])
            out.append(mag_factor(keys, self.mag_z[L], noise, self.mag_dRt[L].T))
        for i, j, s in zip(self.disp_i.tolist(), self.disp_j.tolist(), self.disp_sigma.tolist()):
            out.append(displacement_factor(X(i), X(j), gtsam.noiseModel.Isotropic.Sigma(3, s)))
        return out


def robust_noise(base: gtsam.noiseModel.Base, kind: str, k: float) -> gtsam.noiseModel.Base:
    """``base`` wrapped in gtsam's Huber or Cauchy m-estimator (``kind`` 'none' = ``base``)."""
    if kind == "none":
        return base
    est = (
        gtsam.noiseModel.mEstimator.Cauchy.Create(k)
        if kind == "cauchy"
        else gtsam.noiseModel.mEstimator.Huber.Create(k)
    )
    return gtsam.noiseModel.Robust.Create(est, base)


def linear_scale_bias_links(
    dA: np.ndarray, sigmas: np.ndarray, values: gtsam.Values
) -> list[gtsam.LinearContainerFactor]:
    """The scale-aware bias links B(i)–B(i+1) with S(0) (:func:`smoother.factors.scale_bias_between_error_func`)
    as ``LinearContainerFactor`` s linearised at ``values`` (exact: the error is linear in B(i), B(i+1), S).
    ``dA`` (K−1, 6, n_s) = [C; A]_{i+1} − [C; A]_i (or (K−1, 3, n_s), the gyro part alone), ``sigmas`` (K−1, 6)
    [accel, gyro]."""
    dA = np.asarray(dA, dtype=np.float64)
    n = len(dA)
    w = 1.0 / np.asarray(sigmas, dtype=np.float64)
    bias = np.array([values.atConstantBias(B(i)).vector() for i in range(n + 1)]).reshape(n + 1, 6)
    s = values.atVector(S(0))
    if dA.shape[1] == 3:
        dA = np.concatenate([np.zeros_like(dA), dA], axis=1)
    err = bias[1:] - bias[:-1] - np.einsum("nij,j->ni", dA, s)
    As = -dA
    As *= w[:, :, None]
    Ai = np.zeros((n, 6, 6))
    Ai[:, np.arange(6), np.arange(6)] = w
    b = -err * w
    u6 = _unit(6)
    ks = S(0)
    return [
        gtsam.LinearContainerFactor(gtsam.JacobianFactor(B(i), -Ai[i], B(i + 1), Ai[i], ks, As[i], b[i], u6), values)
        for i in range(n)
    ]
