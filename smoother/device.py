"""A device profile: the gyro matrix of one device, estimated once from several of its logs and reused.

The smoother estimates on every log the gyro matrix M = I + E of ``measured = M ω + b`` (per-axis scale s, and
the symmetric misalignment [xy, xz, yz] where the log's Wald test keeps it, :mod:`smoother.gyro_model`) around a
weak datasheet prior (``SmootherParams.gyro_scale_prior`` / ``gyro_misalignment_prior``, centred on 0). Scale
and misalignment are properties of the device, not of the walk: :func:`estimate_profile` combines the per-log
estimates of several logs of one device into a :class:`DeviceProfile`, and ``SmootherParams(device=profile)``
centres the prior on the profile's mean with the profile's 1σ instead.

The combination is a random-effects mean (DerSimonian–Laird), per parameter: the logs' estimates y_i with their
own marginal variances v_i (each with the smoother's prior divided out, :func:`without_prior`: a mean of
estimates shrunk towards 0 would be shrunk too); the between-log variance τ² = max(0, (Q − (k − 1)) / (Σw −
Σw² / Σw)) from the fixed-effect heterogeneity Q = Σ w_i (y_i − ȳ)², w_i = 1 / v_i; the mean μ = Σ w*_i y_i /
Σ w*_i with w*_i = 1 / (v_i + τ²) and its standard error se = (Σ w*_i)^-½, then combined with the datasheet
prior of the device's term (0 ± ``gyro_scale_prior``), which keeps a term the logs barely inform near 0 instead
of at a noisy mean. The profile's 1σ is that of a *new* log of the device, √(τ² + se²): the spread across logs
(what the walk does to the estimate: carry mode, unmodelled motion) plus the uncertainty of the mean. A plain
mean would ignore the logs' own σ; the fixed-effect σ would ignore the spread and make the prior over-confident.

Files: :meth:`DeviceProfile.save` / :meth:`DeviceProfile.load`, ``.toml`` or ``.json`` (:mod:`imu.settings`), the
keys the field names; written atomically, never over an existing file unless asked.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imu.errors import ImuError
from imu.settings import read_settings, write_settings
from smoother.errors import SmootherError

Vec3 = tuple[float, float, float]
#: The off-diagonal index pairs of the symmetric misalignment parameters [xy, xz, yz].
MISALIGNMENT_PAIRS = ((0, 1), (0, 2), (1, 2))
_VECTORS = (
    "gyro_scale",
    "gyro_scale_sigma",
    "gyro_scale_spread",
    "gyro_misalignment",
    "gyro_misalignment_sigma",
    "gyro_misalignment_spread",
)
_SIGMAS = ("gyro_scale_sigma", "gyro_misalignment_sigma")


@dataclass(frozen=True)
class DeviceProfile:
    """The gyro matrix of one device and its 1σ for a new log of it (dimensionless; see the module docstring).

    Attributes:
        gyro_scale: per-axis gyro scale-factor error s (measured = (I + diag(s) + m) ω + b), the random-effects
            mean over the logs.
        gyro_scale_sigma: 1σ of s for a new log of the device, √(τ² + se²) (> 0): the smoother's prior sigma.
        name: the device's name (free text for reports; library code never branches on it).
        gyro_misalignment: the symmetric off-diagonal terms [m_xy, m_xz, m_yz] of the gyro matrix, or None (the
            smoother then keeps its datasheet prior ``gyro_misalignment_prior`` around 0).
        gyro_misalignment_sigma: their 1σ for a new log (with ``gyro_misalignment``).
        gyro_scale_spread / gyro_misalignment_spread: the between-log spread τ of each term (for the report;
            None when unknown, e.g. a profile written by hand from a datasheet).
        n_logs: how many logs the profile was estimated from (0: written by hand).
        sources: where those logs came from (paths or names), for the record.
    """

    gyro_scale: Vec3
    gyro_scale_sigma: Vec3
    name: str = "device"
    gyro_misalignment: Vec3 | None = None
    gyro_misalignment_sigma: Vec3 | None = None
    gyro_scale_spread: Vec3 | None = None
    gyro_misalignment_spread: Vec3 | None = None
    n_logs: int = 0
    sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise SmootherError(f"DeviceProfile.name must be a non-empty string, got {self.name!r}")
        for key in _VECTORS:
            value = getattr(self, key)
            if value is None:
                continue
            vec = _vec3(value, f"device profile '{self.name}': {key}")
            if key in _SIGMAS and not all(v > 0 for v in vec):
                raise SmootherError(f"device profile '{self.name}': {key}={list(vec)} must be > 0 on every axis")
            if not key.endswith("_sigma") and key.endswith("spread") and not all(v >= 0 for v in vec):
                raise SmootherError(f"device profile '{self.name}': {key}={list(vec)} must be >= 0")
            if key in ("gyro_scale", "gyro_misalignment") and max(abs(v) for v in vec) >= 0.5:
                raise SmootherError(
                    f"device profile '{self.name}': {key}={list(vec)} is 50 % or more: not a gyro "
                    "matrix error (dimensionless, e.g. 0.01 = 1 %)"
                )
            object.__setattr__(self, key, vec)
        if (self.gyro_misalignment is None) != (self.gyro_misalignment_sigma is None):
            raise SmootherError(
                f"device profile '{self.name}': give gyro_misalignment and gyro_misalignment_sigma "
                "together (or neither)"
            )
        if isinstance(self.n_logs, bool) or not isinstance(self.n_logs, int) or self.n_logs < 0:
            raise SmootherError(f"device profile '{self.name}': n_logs={self.n_logs!r} must be an integer >= 0")
        if isinstance(self.sources, str) or not all(isinstance(s, str) for s in self.sources):
            raise SmootherError(
                f"device profile '{self.name}': sources must be a list of strings, got {self.sources!r}"
            )
        object.__setattr__(self, "sources", tuple(self.sources))

    # --- the prior the smoother takes -------------------------------------------------------------------------
    def gyro_matrix_error(self) -> np.ndarray:
        """E (3, 3) of the profile's mean matrix M = I + E: diag(s) plus the symmetric misalignment (0 without)."""
        E = np.diag(np.asarray(self.gyro_scale, dtype=np.float64))
        for v, (i, j) in zip(self.gyro_misalignment or (0.0, 0.0, 0.0), MISALIGNMENT_PAIRS):
            E[i, j] = E[j, i] = v
        return E

    # --- files ------------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The fields as plain data (vectors as lists; None where a field is not given)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], source: str = "device profile") -> DeviceProfile:
        """A profile from field-name keys; :class:`SmootherError` naming ``source`` and the key for an unknown or
        missing key or a bad value."""
        known = [f.name for f in dataclasses.fields(cls)]
        for key in values:
            if key not in known:
                raise SmootherError(f"{source}: unknown key '{key}'; known: {', '.join(known)}")
        for key in ("gyro_scale", "gyro_scale_sigma"):
            if key not in values:
                raise SmootherError(f"{source}: missing key '{key}' (3 numbers, dimensionless)")
        kw = dict(values)
        if "sources" in kw and isinstance(kw["sources"], list):
            kw["sources"] = tuple(kw["sources"])
        try:
            return cls(**kw)
        except SmootherError as exc:
            raise SmootherError(f"{source}: {exc}") from None
        except TypeError as exc:  # a wrong type the checks above do not name
            raise SmootherError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | Path) -> DeviceProfile:
        """Read a profile file (``.toml`` or ``.json``); :class:`SmootherError` naming the file and the key."""
        try:
            values = read_settings(path, "device profile")
        except ImuError as exc:
            raise SmootherError(str(exc)) from None
        return cls.from_dict(values, source=f"device profile {Path(path)}")

    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the profile as ``.toml`` or ``.json`` (by the extension), atomically; refuses to replace an
        existing file unless ``overwrite``. Returns the path."""
        try:
            return write_settings(path, self.to_dict(), "device profile", overwrite=overwrite)
        except ImuError as exc:
            raise SmootherError(str(exc)) from None

    def describe(self) -> str:
        """The profile with units and 1σ (percent), as the CLI prints it."""

        def pct(v: Sequence[float] | None) -> str:
            return "-" if v is None else ", ".join(f"{100 * x:+.2f}" for x in v)

        lines = [f"device profile '{self.name}' from {self.n_logs} log(s)"]
        lines.append(
            f"  gyro scale error (%, x, y, z): {pct(self.gyro_scale)}; 1σ for a new log "
            f"{pct(self.gyro_scale_sigma).replace('+', '')}"
            + (
                ""
                if self.gyro_scale_spread is None
                else f" (spread across logs {pct(self.gyro_scale_spread).replace('+', '')})"
            )
        )
        if self.gyro_misalignment is None:
            lines.append("  gyro misalignment: not in the profile (the smoother keeps its datasheet prior)")
        else:
            lines.append(
                f"  gyro misalignment (%, xy, xz, yz): {pct(self.gyro_misalignment)}; 1σ "
                f"{pct(self.gyro_misalignment_sigma).replace('+', '')}"
                + (
                    ""
                    if self.gyro_misalignment_spread is None
                    else f" (spread {pct(self.gyro_misalignment_spread).replace('+', '')})"
                )
            )
        return "\n".join(lines)


def _vec3(value: Any, where: str) -> Vec3:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | np.ndarray) or len(value) != 3:
        raise SmootherError(f"{where}={value!r} must be 3 numbers (x, y, z)")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer) or not math.isfinite(v):
            raise SmootherError(f"{where}={list(value)!r} must be 3 finite numbers")
        out.append(float(v))
    return (out[0], out[1], out[2])


# --- estimation --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GyroMatrixEstimate:
    """One log's gyro-matrix estimate from its data alone (the smoother's prior taken out): the scale s (3,)
    and its 1σ, the symmetric misalignment [xy, xz, yz] and its 1σ (None where the log's symmetric solve did not
    run), and where it came from. A σ of inf: the log says nothing about that term (it weighs 0)."""

    gyro_scale: np.ndarray
    gyro_scale_sigma: np.ndarray
    gyro_misalignment: np.ndarray | None = None
    gyro_misalignment_sigma: np.ndarray | None = None
    source: str = ""

    @classmethod
    def from_diagnostics(cls, gyro_scale: Any, diagnostics: Mapping[str, Any], source: str = "") -> GyroMatrixEstimate:
        """From a smoother result's ``gyro_scale`` and ``diagnostics`` (:class:`smoother.Reference`), with the prior
        the smoother had (``diagnostics['gyro_matrix_prior']``) taken out (:func:`without_prior`).

        The scale's sigma is ``diagnostics['gyro_scale_sigma']`` (a windowed log: the windows' mean and the σ of
        that mean); the misalignment is the log's symmetric solve's (``diagnostics['gyro_misalignment_test']``,
        whichever model the test kept, so that the profile is not a mean over the logs where it happened to be
        significant; None where the solve did not run)."""
        where = f"{source or 'log'}"
        d = diagnostics
        if gyro_scale is None:
            raise SmootherError(
                f"{where}: no gyro scale estimate (the smoother ran without 'gyro_scale' in "
                "SmootherParams.model_parts, or failed)"
            )
        scale = np.asarray(gyro_scale, dtype=float)
        sig = d.get("gyro_scale_sigma")
        test = d.get("gyro_misalignment_test")
        prior = d.get("gyro_matrix_prior")
        if sig is None and d.get("windows"):
            ws = [w.get("gyro_scale_sigma") for w in d["windows"]]
            if all(w is not None for w in ws):
                sig = (np.sqrt(np.sum(np.square(ws), axis=0)) / len(ws)).tolist()
            test = d["windows"][0].get("gyro_misalignment_test")
            prior = d["windows"][0].get("gyro_matrix_prior")
        if sig is None:
            raise SmootherError(f"{where}: the gyro scale has no marginal sigma (its covariance failed)")
        if prior is None:  # a result without the record: the smoother's default prior
            from smoother.params import SmootherParams

            E0, sig0 = SmootherParams().gyro_matrix_prior(6)
            prior = {"mean": E0.tolist(), "sigma": sig0.tolist()}
        E0 = np.asarray(prior["mean"], dtype=float)
        sig0 = np.asarray(prior["sigma"], dtype=float)
        s, s_sig = without_prior(scale, np.asarray(sig, dtype=float), np.diag(E0), sig0[:3])
        mis = mis_sig = None
        m, ms = (test or {}).get("misalignment"), (test or {}).get("misalignment_sigma")
        if m is not None and ms is not None and np.all(np.isfinite(ms)) and np.all(np.asarray(ms) > 0):
            m0 = np.array([E0[i, j] for i, j in MISALIGNMENT_PAIRS])
            mis, mis_sig = without_prior(np.asarray(m, dtype=float), np.asarray(ms, dtype=float), m0, sig0[3:6])
        return cls(s, s_sig, mis, mis_sig, source)

    @classmethod
    def from_reference(cls, ref: Any, source: str = "") -> GyroMatrixEstimate:
        """From a :class:`smoother.Reference` (see :meth:`from_diagnostics`)."""
        return cls.from_diagnostics(ref.gyro_scale, ref.diagnostics, source)


#: A log's estimate whose precision exceeds its prior's by less than this fraction carries no information of
#: its own on that term (its σ without the prior is taken as inf): the marginal σ is the prior's, to rounding.
MIN_INFORMATION = 1e-3


def without_prior(
    est: np.ndarray, sigma: np.ndarray, prior_mean: np.ndarray, prior_sigma: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A Gaussian posterior (``est``, ``sigma``) with its Gaussian prior (``prior_mean``, ``prior_sigma``) divided
    out, per term: the estimate and 1σ of the data alone, precision 1/σ² − 1/σ0², mean (x/σ² − x0/σ0²) / that.
    Each log's smoother estimate is shrunk towards its prior; a mean of shrunk estimates would be shrunk too.
    Terms the data do not inform (precision below :data:`MIN_INFORMATION` of the prior's) get σ = inf."""
    p_post, p0 = 1.0 / sigma**2, 1.0 / prior_sigma**2
    p_data = p_post - p0
    informed = p_data > MIN_INFORMATION * p0
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(informed, (est * p_post - prior_mean * p0) / p_data, est)
        s = np.where(informed, 1.0 / np.sqrt(p_data), np.inf)
    return x, s


def random_effects(y: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """DerSimonian–Laird random-effects mean per column of ``y`` (k, n) with the estimates' 1σ ``sigma`` (k, n):
    (mean (n,), its standard error (n,), between-row spread τ (n,)); see the module docstring."""
    y = np.asarray(y, dtype=np.float64)
    v = np.asarray(sigma, dtype=np.float64) ** 2
    w = 1.0 / v  # 0 where σ = inf: that row says nothing about the column
    y = np.where(w > 0, y, 0.0)
    k = (w > 0).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        fe = (w * y).sum(axis=0) / w.sum(axis=0)
        q = (w * (y - fe) ** 2).sum(axis=0)
        c = w.sum(axis=0) - (w**2).sum(axis=0) / w.sum(axis=0)
        tau2 = np.where(k > 1, np.maximum(0.0, (q - (k - 1)) / c), 0.0)
        ws = np.where(w > 0, 1.0 / (v + tau2), 0.0)
        mean = (ws * y).sum(axis=0) / ws.sum(axis=0)
        se = 1.0 / np.sqrt(ws.sum(axis=0))
    return mean, se, np.sqrt(tau2)


#: Fewest logs a profile is estimated from: with one, the spread across logs is unknown.
MIN_LOGS = 2


def estimate_profile(logs: Sequence[Any], name: str = "device") -> DeviceProfile:
    """The :class:`DeviceProfile` of one device from several of its logs' smoother results.

    ``logs``: :class:`smoother.Reference` s (the smoother's results on logs of the device, with the gyro matrix
    estimated) or :class:`GyroMatrixEstimate` s, at least :data:`MIN_LOGS`, each entering with the smoother's
    prior taken out (:func:`without_prior`). Per term, the random-effects mean μ ± se of the logs
    (:func:`random_effects`) is combined with the datasheet prior of the device's term (the ``SmootherParams``
    defaults: 0 ± ``gyro_scale_prior`` / ``gyro_misalignment_prior``) — so that terms the logs barely inform stay
    near the datasheet's 0 rather than at a noisy mean — and the profile's 1σ for a new log is √(τ² + se'²) with
    that combined se'. Misalignment: when every log has its symmetric solve's estimate and at least
    :data:`MIN_LOGS` inform each term; else the profile leaves it out (the smoother keeps its datasheet prior)."""
    from smoother.params import SmootherParams

    ests = [
        x if isinstance(x, GyroMatrixEstimate) else GyroMatrixEstimate.from_reference(x, f"log {i}")
        for i, x in enumerate(logs)
    ]
    if len(ests) < MIN_LOGS:
        raise SmootherError(
            f"estimate_profile: needs at least {MIN_LOGS} logs of the device with a gyro scale "
            f"estimate, got {len(ests)} (the spread across logs is the profile's sigma)"
        )
    E_ds, sig_ds = SmootherParams().gyro_matrix_prior(6)
    kw: dict[str, Any] = {}
    scale = _combined([e.gyro_scale for e in ests], [e.gyro_scale_sigma for e in ests], np.diag(E_ds), sig_ds[:3])
    if scale is None:
        raise SmootherError(
            f"estimate_profile: fewer than {MIN_LOGS} of the {len(ests)} logs inform the gyro scale of every axis "
            "beyond the smoother's prior (too little rotation about it); add logs with more motion"
        )
    kw.update(gyro_scale=scale[0], gyro_scale_sigma=scale[1], gyro_scale_spread=scale[2])
    mis_sig = [e.gyro_misalignment_sigma for e in ests]
    if all(m is not None for m in mis_sig):
        m0 = np.array([E_ds[i, j] for i, j in MISALIGNMENT_PAIRS])
        mis = _combined([e.gyro_misalignment for e in ests], mis_sig, m0, sig_ds[3:6])
        if mis is not None:
            kw.update(gyro_misalignment=mis[0], gyro_misalignment_sigma=mis[1], gyro_misalignment_spread=mis[2])
    return DeviceProfile(name=name, n_logs=len(ests), sources=tuple(e.source for e in ests), **kw)


def _combined(
    y: Sequence[Any], sigma: Sequence[Any], prior_mean: np.ndarray, prior_sigma: np.ndarray
) -> tuple[list[float], list[float], list[float]] | None:
    """The random-effects mean of the rows ``y`` (1σ ``sigma``) combined with the prior of the device's term:
    (mean, 1σ for a new log, spread τ) per term, or None when fewer than :data:`MIN_LOGS` rows inform a term."""
    Y, S = np.array(y, dtype=float), np.array(sigma, dtype=float)
    if (np.isfinite(S).sum(axis=0) < MIN_LOGS).any():
        return None
    mean, se, tau = random_effects(Y, S)
    p_mean, p0 = 1.0 / se**2, 1.0 / prior_sigma**2
    mu = (mean * p_mean + prior_mean * p0) / (p_mean + p0)
    se_post = 1.0 / np.sqrt(p_mean + p0)
    return mu.tolist(), np.hypot(tau, se_post).tolist(), tau.tolist()
