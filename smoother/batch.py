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

from dataclasses import dataclass, field
from typing import Any

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, H, M, S, X

from smoother.factors import (
    displacement_factor,
    gravity_error_func,
    gravity_scale_error_func,
    mag_factor,
    mag_scale_error_func,
)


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


def _exp_so3(phi: np.ndarray) -> np.ndarray:
    """Exp([φ×]) (n, 3, 3) of rotation vectors ``phi`` (n, 3) (Rodrigues)."""
    th2 = np.sum(phi * phi, axis=1)
    th = np.sqrt(th2)
    small = th2 < 1e-12
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / np.where(small, 1.0, th))
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
    K = _skew(phi)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def _jr_so3(phi: np.ndarray) -> np.ndarray:
    """The right Jacobian of SO(3) (n, 3, 3) at ``phi`` (n, 3): I − (1 − cos θ)/θ² [φ×] + (θ − sin θ)/θ³ [φ×]²."""
    th2 = np.sum(phi * phi, axis=1)
    th = np.sqrt(th2)
    small = th2 < 1e-12
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / np.where(small, 1.0, th2 * th))
    K = _skew(phi)
    return np.eye(3) - a[:, None, None] * K + c[:, None, None] * (K @ K)


_UNIT: dict[int, Any] = {}


def _unit(m: int) -> Any:
    if m not in _UNIT:
        _UNIT[m] = gtsam.noiseModel.Unit.Create(m)
    return _UNIT[m]


_ZERO_BIASES: list[gtsam.Values] = []  # B(0..n−1) = ConstantBias(), grown on demand


def zero_biases(n: int) -> gtsam.Values:
    """A cached Values holding at least B(0..n−1) = ConstantBias() (do not modify; ``extract`` a copy): an insert
    of a ConstantBias costs ~80 µs of pybind11 overload resolution, so the zeros are built once per process."""
    if not _ZERO_BIASES or _ZERO_BIASES[0].size() < n:
        c = gtsam.Values()
        zero = gtsam.imuBias.ConstantBias()
        for i in range(max(n, 2 * _ZERO_BIASES[0].size() if _ZERO_BIASES else n)):
            c.insert(B(i), zero)
        _ZERO_BIASES[:] = [c]
    return _ZERO_BIASES[0]


@dataclass
class CustomBatch:
    """The custom (Python-arithmetic) factors of one graph as arrays.

    gravity: ``grav_kf`` (G,) keyframe, ``grav_f`` (G, 3) stride-mean specific force (m/s², b), ``grav_sigma``
    (G,) m/s², Huber ``grav_k``; e = R_nbᵀ [0, 0, g] − (f − b_a); with a joint gyro-matrix estimate ``grav_C``
    (G, 3, n_s): e = R_nbᵀ [0, 0, g] − (f − (b_a − C S)), keys [X, B, S] (:func:`gravity_scale_error_func`).
    magnetometer: ``mag_kf`` (L,), ``mag_period`` (L,), ``mag_z`` (L, 3) µT, ``mag_dRt`` (L, 3, 3) (ΔRᵀ, keyframe
    body → reading body, transposed), ``mag_sigma`` µT, loss ``mag_loss`` / ``mag_k``, ``with_h``;
    e = ΔRᵀ R_nbᵀ m_n + h_b − z. With a joint gyro-matrix estimate, ``mag_JB`` (L, 3, 3), ``mag_JS`` (L, 3, n_s)
    and ``mag_B0`` (L, 3): ΔR follows the keyframe's gyro bias and S to first order, ΔR Exp(φ) with
    φ = J_B (b_g − b_g0) + J_S S (:func:`smoother.factors.mag_scale_error_func`; keys [X, M, (H), B, S]).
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
    mag_JB: np.ndarray | None = None
    mag_JS: np.ndarray | None = None
    mag_B0: np.ndarray | None = None

    def __post_init__(self) -> None:
        # readings of one (keyframe, period) run are stacked into one JacobianFactor: group boundaries
        L = len(self.mag_kf)
        if L:
            new = np.r_[True, (np.diff(self.mag_kf) != 0) | (np.diff(self.mag_period) != 0)]
            self._mag_starts = np.r_[np.flatnonzero(new), L]
        else:
            self._mag_starts = np.zeros(1, np.int64)
        self._up = np.array([0.0, 0.0, self.g])
        self._plan = self._group_plan()
        self._bias_of: gtsam.Values | None = None
        self._bias_cache = np.zeros((0, 6))
        self._bias_zero: tuple[list[int], gtsam.Values] | None = None  # (keys, zero biases), see _bias

    def _group_plan(self) -> list[dict[str, Any]]:
        """The linearisation's factor layout (fixed for the batch): one JacobianFactor per keyframe holding its
        gravity rows and its magnetometer readings (each QSMF period of the keyframe one M block), grouped by
        layout so that each group's augmented matrices fill in bulk. Per group: keyframes, gravity row, first
        reading of each period run (n, runs), run lengths, column offsets, keys and block dimensions."""
        coupled = self.mag_JS is not None
        n_s = (
            self.mag_JS.shape[2] if self.mag_JS is not None else self.grav_C.shape[2] if self.grav_C is not None else 0
        )
        n_kf = self._n_kf()
        g_row = np.full(n_kf, -1, np.int64)
        g_row[self.grav_kf] = np.arange(len(self.grav_kf))
        # magnetometer runs (readings of one keyframe and period), at most R per keyframe
        if len(self.mag_kf):
            st = self._mag_starts
            o = np.argsort(self.mag_kf[st[:-1]], kind="stable")  # runs keyframe by keyframe
            r_kf, r_per, r_len, r_st = self.mag_kf[st[:-1]][o], self.mag_period[st[:-1]][o], np.diff(st)[o], st[:-1][o]
        else:
            r_kf = r_per = r_len = r_st = np.zeros(0, np.int64)
        nr = np.bincount(r_kf, minlength=n_kf)
        R = int(nr.max()) if len(nr) else 0
        slot = np.arange(len(r_kf)) - np.r_[0, np.cumsum(nr)][r_kf]  # the run's index within its keyframe
        lens = np.zeros((n_kf, R), np.int64)
        starts = np.zeros((n_kf, R), np.int64)
        pers = np.full((n_kf, R), -1, np.int64)
        lens[r_kf, slot] = r_len
        starts[r_kf, slot] = r_st
        pers[r_kf, slot] = r_per
        present = (g_row >= 0) | (nr > 0)
        ks = np.flatnonzero(present)
        # one entry (factor) per keyframe; a keyframe whose readings meet one QSMF period in two runs (periods
        # joined across a third: a key twice in one factor) keeps its first run and gives each other run a factor
        dup = np.zeros(n_kf, bool)
        if R > 1:
            srt = np.sort(np.where(pers < 0, -1 - np.arange(R)[None, :], pers), axis=1)
            dup = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
        e_k, e_g = ks, g_row[ks]
        e_len, e_st, e_per = lens[ks].copy(), starts[ks], pers[ks]
        if dup.any():
            e_len[dup[ks], 1:] = 0
            dk, dj = np.nonzero(dup[:, None] & (lens > 0) & (np.arange(R)[None, :] > 0))
            pad = np.zeros((len(dk), R), np.int64)
            e_k = np.r_[e_k, dk]
            e_g = np.r_[e_g, np.full(len(dk), -1, np.int64)]
            e_len = np.r_[e_len, pad + np.eye(R, dtype=np.int64)[0] * lens[dk, dj][:, None]]
            e_st = np.r_[e_st, pad + np.eye(R, dtype=np.int64)[0] * starts[dk, dj][:, None]]
            e_per = np.r_[e_per, pad - 1 + np.eye(R, dtype=np.int64)[0] * (pers[dk, dj] + 1)[:, None]]
        sig = np.concatenate([(e_g >= 0)[:, None].astype(np.int64), e_len], axis=1)
        uniq, inv = np.unique(sig, axis=0, return_inverse=True)
        tag = {c: np.uint64(ord(c)) << np.uint64(56) for c in "xbmhs"}
        plan = []
        for u_i, row in enumerate(uniq):
            ent = np.flatnonzero(inv.reshape(-1) == u_i)
            sel = e_k[ent]
            has_g = bool(row[0])
            ln = tuple(int(x) for x in row[1:] if x > 0)
            nrun = len(ln)
            use_b = has_g or (coupled and nrun > 0)
            use_s = (has_g and self.grav_C is not None) or (coupled and nrun > 0)
            use_h = self.with_h and nrun > 0
            c = 6
            c_b = c if use_b else -1
            c += 6 if use_b else 0
            c_s = c if use_s else -1
            c += n_s if use_s else 0
            c_m = [c + 3 * j for j in range(nrun)]
            c += 3 * nrun
            c_h = c if use_h else -1
            c += 3 if use_h else 0
            dims = [6] + ([6] if use_b else []) + ([n_s] if use_s else []) + [3] * nrun + ([3] if use_h else [])
            su = sel.astype(np.uint64)
            cols = [tag["x"] | su]
            if use_b:
                cols.append(tag["b"] | su)
            if use_s:
                cols.append(np.full(len(sel), tag["s"]))
            cols += [tag["m"] | e_per[ent, j].astype(np.uint64) for j in range(nrun)]
            if use_h:
                cols.append(np.full(len(sel), tag["h"]))
            plan.append(
                {
                    "kf": sel,
                    "g_row": e_g[ent],
                    "run_start": e_st[ent, :nrun],
                    "lens": ln,
                    "has_g": has_g,
                    "cols": (c_b, c_s, c_m, c_h, c),
                    "rows": 3 * (int(has_g) + sum(ln)),
                    "dims": [*dims, 1],
                    "keys": np.stack(cols, axis=1).tolist(),
                }
            )
        return plan

    # -- state ------------------------------------------------------------------------------------------
    def _bias(self, values: gtsam.Values) -> np.ndarray:
        """B(k) [accel, gyro] (n_kf, 6) of the keyframes the gravity and (coupled) magnetometer rows use (zero
        elsewhere), cached for the last ``values`` object: a Gauss–Newton iteration evaluates the error at a
        candidate and then linearises at it (each ``atConstantBias`` is ~3 µs of pybind11)."""
        if self._bias_of is values:
            return self._bias_cache
        need = self.grav_kf if self.mag_JS is None else np.union1d(self.grav_kf, self.mag_kf)
        out = np.zeros((self._n_kf(), 6))
        if len(need):
            # in bulk: ConstantBias's local coordinates about zero are its vector, exactly (x − 0)
            if self._bias_zero is None:
                keys = [int(B(k)) for k in need.tolist()]
                self._bias_zero = (keys, zero_biases(int(need.max()) + 1).extract(keys))
            keys, zero = self._bias_zero
            out[need] = np.asarray(zero.localCoordinates(values.extract(keys)).vector(keys)).reshape(-1, 6)
        self._bias_of, self._bias_cache = values, out
        return out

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
        ba = self._bias(values)[i, :3]
        u = R[i][:, 2, :] * self.g  # R_nbᵀ up (up = [0, 0, g])
        e = u - (self.grav_f - ba)
        if self.grav_C is not None:
            e -= self.grav_C @ values.atVector(S(0))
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

    def _mag(self, values: gtsam.Values, R: np.ndarray, jac: bool) -> tuple[Any, ...]:
        kf = self.mag_kf
        periods = np.unique(self.mag_period)
        m_of = {int(k): values.atPoint3(M(int(k))) for k in periods}
        m = np.array([m_of[int(k)] for k in self.mag_period]).reshape(-1, 3)
        Rk = R[kf]
        u = (m[:, None, :] @ Rk)[:, 0, :]  # R_nbᵀ m_n
        dRt = self.mag_dRt
        phi = None
        if self.mag_JS is not None:
            # ΔR(φ) = ΔR Exp(φ): ΔR(φ)ᵀ = Exp(−φ) ΔRᵀ
            bg = self._bias(values)[:, 3:]
            phi = (self.mag_JB @ (bg[kf] - self.mag_B0)[:, :, None])[:, :, 0]
            phi += self.mag_JS @ values.atVector(S(0))
            dRt = _exp_so3(-phi) @ dRt
        pred = (dRt @ u[:, :, None])[:, :, 0]
        v = pred
        if self.with_h:
            pred = pred + values.atPoint3(H(0))
        e = (pred - self.mag_z) / self.mag_sigma
        sw, rho = robust_weights(np.linalg.norm(e, axis=1), self.mag_loss, self.mag_k)
        if not jac:
            return (rho,)
        s = (sw / self.mag_sigma)[:, None, None]
        AX = np.zeros((len(kf), 3, 6))
        AX[:, :, :3] = (dRt @ _skew(u)) * s
        AM = (dRt @ Rk.transpose(0, 2, 1)) * s  # ΔRᵀ R_nbᵀ
        AH = np.eye(3) * s
        if phi is None:
            return rho, AX, AM, AH, -e * sw[:, None], None, None
        assert self.mag_JB is not None and self.mag_JS is not None
        Aphi = (_skew(v) @ _jr_so3(phi)) * s  # ∂e/∂φ = [v×] J_r(φ)
        AB = np.zeros((len(kf), 3, 6))
        AB[:, :, 3:] = Aphi @ self.mag_JB
        AS = Aphi @ self.mag_JS
        return rho, AX, AM, AH, -e * sw[:, None], AB, AS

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
        gx = mx = None
        if len(self.grav_kf):
            _, AXg, ABg, bg, ASg = self._gravity(values, R, True)
            gx = (AXg, ABg, ASg, bg)
        if len(self.mag_kf):
            _, AXm, AM, AH, bm, ABm, ASm = self._mag(values, R, True)
            mx = (AXm, AM, AH, bm, ABm, ASm)
        vbm = gtsam.VerticalBlockMatrix
        cond = gtsam.GaussianConditional
        for grp in self._plan:
            c_b, c_s, c_m, c_h, c = grp["cols"]
            n_g = len(grp["kf"])
            Ab = np.zeros((n_g, grp["rows"], c + 1))
            r = 0
            if grp["has_g"] and gx is not None:
                AXg, ABg, ASg, bg = gx
                gi = grp["g_row"]
                Ab[:, 0:3, 0:6] = AXg[gi]
                Ab[:, 0:3, c_b : c_b + 6] = ABg[gi]
                if ASg is not None and c_s >= 0:
                    Ab[:, 0:3, c_s : c_s + ASg.shape[2]] = ASg[gi]
                Ab[:, 0:3, c] = bg[gi]
                r = 3
            if mx is not None:
                AXm, AM, AH, bm, ABm, ASm = mx
                for j, ln in enumerate(grp["lens"]):
                    for t in range(ln):
                        li = grp["run_start"][:, j] + t
                        Ab[:, r : r + 3, 0:6] = AXm[li]
                        Ab[:, r : r + 3, c_m[j] : c_m[j] + 3] = AM[li]
                        if c_h >= 0:
                            Ab[:, r : r + 3, c_h : c_h + 3] = AH[li]
                        if ABm is not None and ASm is not None:
                            Ab[:, r : r + 3, c_b : c_b + 6] = ABm[li]
                            Ab[:, r : r + 3, c_s : c_s + ASm.shape[2]] = ASm[li]
                        Ab[:, r : r + 3, c] = bm[li]
                        r += 3
            dims = grp["dims"]
            for keys, ab in zip(grp["keys"], Ab):
                add(cond(keys, 1, vbm(dims, ab)))
        if len(self.disp_i):
            _, Ai, Aj, b = self._disp(R, p, True)
            u3 = _unit(3)
            for r_, (i, j) in enumerate(zip(self.disp_i.tolist(), self.disp_j.tolist())):
                add(X(i), Ai[r_], X(j), Aj[r_], b[r_], u3)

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
            if self.mag_JS is None:
                out.append(mag_factor(keys, self.mag_z[L], noise, self.mag_dRt[L].T))
            else:
                assert self.mag_JB is not None and self.mag_B0 is not None
                fn = mag_scale_error_func(
                    self.mag_z[L], self.mag_dRt[L].T, self.mag_JB[L], self.mag_JS[L], self.mag_B0[L], self.with_h
                )
                out.append(gtsam.CustomFactor(noise, [*keys, B(int(self.mag_kf[L])), S(0)], fn))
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
    keys = [int(B(i)) for i in range(n + 1)]
    bias = np.asarray(zero_biases(n + 1).extract(keys).localCoordinates(values.extract(keys)).vector(keys))
    bias = bias.reshape(n + 1, 6)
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
