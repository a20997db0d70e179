"""Covariance blocks of a sequential Gaussian Bayes net by the sparse-inverse (Takahashi) recursion, compiled.

The conditionals are read out of gtsam once (keys, whitened R and S) and the recursion runs in numba: from
the last eliminated variable back, with each conditional R x_f + S x_sep = d,

    Σ_fs = −R⁻¹ S Σ_ss,   Σ_ff = R⁻¹ R⁻ᵀ − R⁻¹ S Σ_sf,

which needs only the blocks of pairs that share a clique (each variable with itself and its separator), so the
cost is linear in the number of conditionals. ``smoother.solve.bayes_net_covariances`` wraps it.
"""

from __future__ import annotations

from collections.abc import Iterator

import gtsam
import numpy as np

from imu._jit import numba

_UNIT_TOL = 1e-08 + 1e-05 * 1.0  # np.allclose(x, 1.0)


@numba.njit(cache=True)
def _pair(
    a: int, b: int, cond_of: np.ndarray, pair_at: np.ndarray, sep_ptr: np.ndarray, sep_var: np.ndarray
) -> int:  # pragma: no cover - numba
    """Index of the output pair (a, b) (a's conditional holds it: b is a or in a's separator), or −1."""
    c = cond_of[a]
    if c < 0:
        return -1
    if a == b:
        return pair_at[c]
    for j in range(sep_ptr[c], sep_ptr[c + 1]):
        if sep_var[j] == b:
            return pair_at[c] + 1 + j - sep_ptr[c]
    return -1


@numba.njit(cache=True)
def _takahashi(
    frontal: np.ndarray,
    sep_ptr: np.ndarray,
    sep_var: np.ndarray,
    dims: np.ndarray,
    R_ptr: np.ndarray,
    R_flat: np.ndarray,
    S_ptr: np.ndarray,
    S_flat: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - numba
    n_c = len(frontal)
    n_v = len(dims)
    # output pairs: (f, f) and (f, s) for every separator variable s
    n_pairs = n_c + len(sep_var)
    codes = np.empty(n_pairs, np.int64)
    offs = np.empty(n_pairs + 1, np.int64)
    size = 0
    p = 0
    for c in range(n_c):
        f = frontal[c]
        codes[p] = f * n_v + f
        offs[p] = size
        size += dims[f] * dims[f]
        p += 1
        for q in range(sep_ptr[c], sep_ptr[c + 1]):
            s = sep_var[q]
            codes[p] = f * n_v + s
            offs[p] = size
            size += dims[f] * dims[s]
            p += 1
    offs[n_pairs] = size
    buf = np.zeros(size)
    # pair (f, f) of conditional c is pair_at[c]; (f, s_j) follows it (j-th separator variable). One frontal per
    # conditional, in elimination order: the block of two separator variables (a, b) is held by the one
    # eliminated first, with the other in its separator (a linear scan of ≤ ~10 entries, no hash map)
    pair_at = np.empty(n_c, np.int64)
    cond_of = np.full(n_v, -1, np.int64)
    p = 0
    for c in range(n_c):
        pair_at[c] = p
        cond_of[frontal[c]] = c
        p += 1 + sep_ptr[c + 1] - sep_ptr[c]

    for c in range(n_c - 1, -1, -1):
        f = frontal[c]
        nf = dims[f]
        R = R_flat[R_ptr[c] : R_ptr[c] + nf * nf].reshape(nf, nf)
        Rinv = np.linalg.inv(R)
        a0 = sep_ptr[c]
        a1 = sep_ptr[c + 1]
        nsep = a1 - a0
        p_ff = pair_at[c]
        if nsep == 0:
            Sff = Rinv @ Rinv.T
        else:
            so = np.zeros(nsep + 1, np.int64)
            for j in range(nsep):
                so[j + 1] = so[j] + dims[sep_var[a0 + j]]
            n = so[nsep]
            Sss = np.empty((n, n))
            for a in range(nsep):
                ka = sep_var[a0 + a]
                da = dims[ka]
                for b in range(a, nsep):
                    kb = sep_var[a0 + b]
                    db = dims[kb]
                    pab = _pair(ka, kb, cond_of, pair_at, sep_ptr, sep_var)
                    if pab >= 0:
                        o = offs[pab]
                        blk = buf[o : o + da * db].reshape(da, db)
                    else:
                        o = offs[_pair(kb, ka, cond_of, pair_at, sep_ptr, sep_var)]
                        blk = buf[o : o + db * da].reshape(db, da).T
                    Sss[so[a] : so[a + 1], so[b] : so[b + 1]] = blk
                    if b != a:
                        Sss[so[b] : so[b + 1], so[a] : so[a + 1]] = blk.T
            S = S_flat[S_ptr[c] : S_ptr[c] + nf * n].reshape(nf, n)
            G = -(Rinv @ S)
            Sfs = G @ Sss
            Sff = Rinv @ Rinv.T + Sfs @ G.T
            for j in range(nsep):
                s = sep_var[a0 + j]
                o = offs[pair_at[c] + 1 + j]
                ds = dims[s]
                buf[o : o + nf * ds] = np.ascontiguousarray(Sfs[:, so[j] : so[j + 1]]).ravel()
        o = offs[p_ff]
        buf[o : o + nf * nf] = (0.5 * (Sff + Sff.T)).ravel()
    return codes, offs, buf


class Covariances:
    """Covariance blocks by (key_a, key_b) (gtsam keys): ``cov[(a, b)]`` (d_a, d_b); ``(a, b) in cov``.

    Holds (f, f) and (f, s) for every conditional's frontal f and separator variable s; ``cov[(s, f)]`` is the
    transpose."""

    def __init__(self, keys: np.ndarray, dims: np.ndarray, codes: np.ndarray, offs: np.ndarray, buf: np.ndarray):
        self._index = {int(k): i for i, k in enumerate(keys.tolist())}
        self._dims = dims
        self._n = len(dims)
        order = np.argsort(codes)
        self._codes = codes[order]
        self._offs = offs[:-1][order]
        self._buf = buf
        self._keys = keys

    def _find(self, ia: int, ib: int) -> int:
        code = ia * self._n + ib
        j = int(np.searchsorted(self._codes, code))
        if j < len(self._codes) and self._codes[j] == code:
            return j
        return -1

    def __contains__(self, pair: object) -> bool:
        if not isinstance(pair, tuple) or len(pair) != 2:
            return False
        ia, ib = self._index.get(int(pair[0]), -1), self._index.get(int(pair[1]), -1)
        return ia >= 0 and ib >= 0 and (self._find(ia, ib) >= 0 or self._find(ib, ia) >= 0)

    def __getitem__(self, pair: tuple[int, int]) -> np.ndarray:
        ia, ib = self._index[int(pair[0])], self._index[int(pair[1])]
        j = self._find(ia, ib)
        if j >= 0:
            o = int(self._offs[j])
            da, db = int(self._dims[ia]), int(self._dims[ib])
            return self._buf[o : o + da * db].reshape(da, db)
        j = self._find(ib, ia)
        if j < 0:
            raise KeyError(pair)
        o = int(self._offs[j])
        da, db = int(self._dims[ia]), int(self._dims[ib])
        return self._buf[o : o + db * da].reshape(db, da).T

    def stack(self, keys_a: list[int], keys_b: list[int], da: int, db: int) -> np.ndarray:
        """The blocks (keys_a[n], keys_b[n]) (n, da, db) at once (every key of dimension da / db); zeros for a
        pair that shares no clique (as ``cov[(a, b)]`` would raise)."""
        n = len(keys_a)
        ia = np.array([self._index.get(int(k), -1) for k in keys_a], np.int64)
        ib = np.array([self._index.get(int(k), -1) for k in keys_b], np.int64)
        out = np.zeros((n, da, db))
        if n == 0 or len(self._codes) == 0:
            return out
        ok = (ia >= 0) & (ib >= 0)
        for a, b, tr in ((ia, ib, False), (ib, ia, True)):
            code = a * self._n + b
            j = np.minimum(np.searchsorted(self._codes, code), len(self._codes) - 1)
            hit = ok & (self._codes[j] == code)
            if not hit.any():
                continue
            size = da * db
            idx = self._offs[j[hit]][:, None] + np.arange(size)[None, :]
            blk = self._buf[idx]
            out[hit] = blk.reshape(-1, db, da).transpose(0, 2, 1) if tr else blk.reshape(-1, da, db)
            ok = ok & ~hit
        return out

    def __iter__(self) -> Iterator[tuple[int, int]]:
        n = self._n
        for c in self._codes.tolist():
            yield int(self._keys[c // n]), int(self._keys[c % n])

    def __len__(self) -> int:
        return len(self._codes)


def bayes_net_covariances(bn: gtsam.GaussianBayesNet) -> Covariances:
    """Covariance blocks of a sequential Bayes net (one frontal per conditional) for every pair of variables
    that share a clique (each variable with itself and with its separator), in time linear in its size."""
    n_c = bn.size()
    index: dict[int, int] = {}
    keys_l: list[int] = []
    dims_l: list[int] = []
    frontal = np.empty(n_c, np.int64)
    sep_ptr = np.zeros(n_c + 1, np.int64)
    sep_l: list[int] = []
    R_parts: list[np.ndarray] = []
    S_parts: list[np.ndarray] = []
    R_ptr = np.zeros(n_c + 1, np.int64)
    S_ptr = np.zeros(n_c + 1, np.int64)
    for ci in range(n_c):
        c = bn.at(ci)
        ks = [int(k) for k in c.keys()]
        R = np.asarray(c.R())
        model = c.get_model()
        if model is not None:
            sig = np.asarray(model.sigmas())
            if not bool(np.all(np.abs(sig - 1.0) <= _UNIT_TOL)):
                w = 1.0 / sig
                R = R * w[:, None]
            else:
                w = None
        else:
            w = None
        f = ks[0]
        index[f] = len(keys_l)
        keys_l.append(f)
        dims_l.append(R.shape[1])
        frontal[ci] = index[f]
        R_parts.append(np.ascontiguousarray(R).ravel())
        R_ptr[ci + 1] = R_ptr[ci] + R.size
        if len(ks) > 1:
            S = np.asarray(c.S())
            if w is not None:
                S = S * w[:, None]
            S_parts.append(np.ascontiguousarray(S).ravel())
            S_ptr[ci + 1] = S_ptr[ci] + S.size
            sep_l.extend(ks[1:])
        else:
            S_ptr[ci + 1] = S_ptr[ci]
        sep_ptr[ci + 1] = sep_ptr[ci] + len(ks) - 1
    # separator keys are eliminated later, so every one has an index now
    sep_var = np.array([index[k] for k in sep_l], np.int64)
    dims = np.array(dims_l, np.int64)
    R_flat = np.concatenate(R_parts) if R_parts else np.zeros(0)
    S_flat = np.concatenate(S_parts) if S_parts else np.zeros(0)
    codes, offs, buf = _takahashi(frontal, sep_ptr, sep_var, dims, R_ptr, R_flat, S_ptr, S_flat)
    return Covariances(np.array(keys_l, np.int64), dims, codes, offs, buf)
