"""Peer estimators: real-time VQF, offlineVQF (package ``vqf``) and x-io Fusion's gyroscope offset
(package ``imufusion``), all as :class:`compare.estimators.Estimator`.

Inputs are put on the gyro's time base: the accelerometer (and magnetometer, when used) are linearly
interpolated to the gyro timestamps (:func:`imu.align.imu_samples`); both VQF variants and Fusion assume a
constant sample time, taken as the median gyro interval. Outputs are thinned to ``output_hz``.

- VQF (Laidig & Seel 2023): its default ``biasClip`` is 2 deg/s, which would cap every estimate below the
  ±5 deg/s (+3 deg/s protocol offsets) phones show; :class:`VqfParams` sets it to 8 deg/s. Other VQF
  parameters stay at the package defaults unless given in ``VqfParams.extra``. ``biasSigma`` (one value for all
  axes, rad/s) becomes ``sigma_x/y/z``. The magnetometer is used when present (``use_mag``); when the reader
  recorded a hard-iron estimate in ``meta.extra`` (:func:`imu.detect.field.device_hard_iron_uT`) it is
  subtracted first.
- Fusion (``imufusion.Bias``, formerly ``Offset``): updates its offset only while the corrected gyro stays
  below ``stationary_threshold`` deg/s for ``stationary_period`` s — with biases of several deg/s and no still
  period it may never move from zero; that is the algorithm, scored as it is. No sigma.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from compare.bias_table import bias_frame, decimate_index
from compare.errors import CompareError
from imu.align import imu_samples
from imu.detect.field import device_hard_iron_uT
from imu.recording import Recording


@dataclass(frozen=True, eq=False)
class Synced:
    """Gyro-timed inputs for the peers: ``t_ns`` (N,), ``gyr`` (N,3) rad/s, ``acc`` (N,3) m/s²,
    ``mag`` (N,3) µT or None, ``ts_s`` the constant sample time assumed (s)."""

    t_ns: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray | None
    ts_s: float


def synced(rec: Recording, use_mag: bool = True) -> Synced:
    """Put accel (and mag) on the gyro timestamps (contiguous float64 arrays, as the peers need)."""
    s = imu_samples(rec)
    if len(s) < 2:
        raise CompareError(f"{rec.meta.source or 'log'}: fewer than 2 gyro samples; peers need a sampled log")
    ts = float(np.median(np.diff(s.t_ns))) * 1e-9
    mag = None
    if use_mag and rec.mag is not None:
        mag = rec.mag.interp(s.t_ns)
        hi = device_hard_iron_uT(rec)
        if hi is not None:
            mag = mag - hi
        mag = np.ascontiguousarray(mag, np.float64)
    return Synced(s.t_ns, np.ascontiguousarray(s.gyro_rad_s, np.float64),
                  np.ascontiguousarray(s.accel_m_s2, np.float64), mag, ts)


@dataclass(frozen=True)
class VqfParams:
    """VQF settings: ``bias_clip_deg_s`` (VQF ``biasClip``, deg/s; default 8), ``use_mag``, ``output_hz``
    (Hz of the returned table), ``extra`` (other VQF parameters by their VQF names)."""

    bias_clip_deg_s: float = 8.0
    use_mag: bool = True
    output_hz: float = 10.0
    extra: Mapping[str, Any] = field(default_factory=dict)

    def vqf_params(self) -> dict[str, Any]:
        return {"biasClip": float(self.bias_clip_deg_s), **dict(self.extra)}


def _vqf_table(t_ns: np.ndarray, out: Mapping[str, np.ndarray], hz: float) -> pd.DataFrame:
    idx = decimate_index(t_ns, hz)
    return bias_frame(t_ns[idx], np.asarray(out["bias"])[idx], np.asarray(out["biasSigma"])[idx])


@dataclass(frozen=True)
class VqfEstimator:
    """Real-time VQF (``vqf.VQF.updateBatch``): causal bias estimate at every gyro sample."""

    params: VqfParams = VqfParams()
    name: str = "vqf"

    def estimate(self, rec: Recording) -> pd.DataFrame:
        from vqf import VQF

        d = synced(rec, self.params.use_mag)
        f = VQF(d.ts_s, **self.params.vqf_params())
        out = f.updateBatch(d.gyr, d.acc, d.mag) if d.mag is not None else f.updateBatch(d.gyr, d.acc)
        return _vqf_table(d.t_ns, out, self.params.output_hz)


@dataclass(frozen=True)
class OfflineVqfEstimator:
    """offlineVQF (``vqf.offlineVQF``): acausal (forward-backward) bias estimate over the whole log."""

    params: VqfParams = VqfParams()
    name: str = "offline_vqf"

    def estimate(self, rec: Recording) -> pd.DataFrame:
        from vqf import offlineVQF

        d = synced(rec, self.params.use_mag)
        out = offlineVQF(d.gyr, d.acc, d.mag, d.ts_s, self.params.vqf_params())
        return _vqf_table(d.t_ns, out, self.params.output_hz)


@dataclass(frozen=True)
class FusionParams:
    """x-io Fusion gyroscope-offset settings: ``stationary_threshold_deg_s`` (Fusion default 3 deg/s),
    ``stationary_period_s`` (default 3 s), ``output_hz`` (Hz of the returned table)."""

    stationary_threshold_deg_s: float = 3.0
    stationary_period_s: float = 3.0
    output_hz: float = 10.0


@dataclass(frozen=True)
class FusionEstimator:
    """x-io Fusion's gyroscope offset (``imufusion.Bias``) fed the gyro in deg/s, sample by sample."""

    params: FusionParams = FusionParams()
    name: str = "fusion"

    def estimate(self, rec: Recording) -> pd.DataFrame:
        import imufusion

        d = synced(rec, use_mag=False)
        settings = imufusion.BiasSettings()
        settings.sample_rate = 1.0 / d.ts_s
        settings.stationary_threshold = float(self.params.stationary_threshold_deg_s)
        settings.stationary_period = float(self.params.stationary_period_s)
        b = imufusion.Bias()
        b.set_settings(settings)
        idx = decimate_index(d.t_ns, self.params.output_hz)
        keep = np.zeros(d.t_ns.size, bool)
        keep[idx] = True
        gyr_deg = np.degrees(d.gyr)
        out = np.empty((idx.size, 3))
        k = 0
        for i in range(d.t_ns.size):
            b.update(gyr_deg[i])
            if keep[i]:
                out[k] = b.get_offset()
                k += 1
        return bias_frame(d.t_ns[idx], out * (math.pi / 180.0))
