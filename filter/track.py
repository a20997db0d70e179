"""The filter's result over a log: :class:`Track` (a fixed-column table + status + diagnostics)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from imu.columns import ACCEL_BIAS, ACCEL_SIGMA, BIAS, SIGMA, T_NS
from imu.tables import write_table

GYRO_SCALE = ("gyro_scale_x", "gyro_scale_y", "gyro_scale_z")
ACCEL_SCALE = ("accel_scale_x", "accel_scale_y", "accel_scale_z")
QUAT = ("q_w", "q_x", "q_y", "q_z")
POS = ("p_x", "p_y", "p_z")
VEL = ("v_x", "v_y", "v_z")
#: the gyro misalignment terms N[r, c] (:data:`filter.state.MIS_PAIRS`); nan when not estimated
GYRO_MIS = ("gyro_mis_xy", "gyro_mis_xz", "gyro_mis_yx", "gyro_mis_yz", "gyro_mis_zx", "gyro_mis_zy")
FLAGS = ("upd_pos", "upd_accel", "upd_mag", "upd_zero_rate", "gate_rejected", "guard")
#: the health columns (:mod:`filter.health`)
HEALTH = ("health", "health_nis", "health_alpha", "health_reject", "health_guard")

#: Every column of :attr:`Track.table`, in order.
COLUMNS: tuple[str, ...] = (T_NS, *BIAS, *SIGMA, *ACCEL_BIAS, *ACCEL_SIGMA, *GYRO_SCALE, *ACCEL_SCALE, *QUAT,
                            *POS, *VEL, *GYRO_MIS, *FLAGS, *HEALTH)

STATUS_OK = "ok"
STATUS_NO_OUTPUT = "no_output"


def table_from_arrays(t_ns: np.ndarray, x: np.ndarray, sig: np.ndarray, flags: np.ndarray,
                      health: Mapping[str, np.ndarray] | None = None) -> pd.DataFrame:
    """The Track table from output epochs: ``t_ns`` (K,), nominal states ``x`` (K, 22) or (K, 28), error-state
    sigmas ``sig`` (K, 21) or (K, 27), flag bits (K,) (see :mod:`filter.ekf`), the :data:`HEALTH` columns
    (:func:`filter.health.health_table`; 'ok' and nan when not given)."""
    cols: dict[str, Any] = {T_NS: np.asarray(t_ns, np.int64)}
    for names, arr in ((BIAS, x[:, 10:13]), (SIGMA, sig[:, 9:12]), (ACCEL_BIAS, x[:, 13:16]),
                       (ACCEL_SIGMA, sig[:, 12:15]), (GYRO_SCALE, x[:, 16:19]), (ACCEL_SCALE, x[:, 19:22]),
                       (QUAT, x[:, 6:10]), (POS, x[:, 0:3]), (VEL, x[:, 3:6])):
        for j, name in enumerate(names):
            cols[name] = arr[:, j].astype(np.float64)
    mis = x[:, 22:28] if x.shape[1] >= 28 else np.full((len(x), 6), np.nan)
    for j, name in enumerate(GYRO_MIS):
        cols[name] = mis[:, j].astype(np.float64)
    f = np.asarray(flags, np.int64)
    for bit, name in enumerate(FLAGS):
        cols[name] = (f & (1 << bit)) != 0
    k = len(f)
    h = dict(health) if health is not None else {}
    cols["health"] = np.asarray(h.get("health", np.full(k, "ok", dtype=object)), dtype=object)
    for name in HEALTH[1:]:
        cols[name] = np.asarray(h.get(name, np.full(k, np.nan)), np.float64)
    return pd.DataFrame(cols, columns=list(COLUMNS))


@dataclass(frozen=True, eq=False)
class Track:
    """The EKF's estimates over a log, decimated to ``output_hz``.

    ``table`` columns (:data:`COLUMNS`): ``t_ns`` int64; ``bias_x/y/z`` gyro bias (rad/s, b) and ``sigma_x/y/z``
    its reported 1-sigma (rad/s: √P times the factor for correlated magnetometer innovations,
    ``filter.coeffs.SIGMA_CORR_BLOCK``; ``diagnostics['sigma_correlation_factor']`` gives it at the end);
    ``accel_bias_*`` (m/s²) and ``accel_sigma_*``; ``gyro_scale_*``, ``accel_scale_*``
    (dimensionless); ``q_w..q_z`` attitude q_nb; ``p_*`` (m, n), ``v_*`` (m/s, n); ``gyro_mis_*`` the gyro
    misalignment terms N[r, c] (dimensionless, :data:`GYRO_MIS`); flags (bool, OR-ed over the
    output interval): ``upd_pos`` (pseudo-position/velocity), ``upd_accel``, ``upd_mag``, ``upd_zero_rate``,
    ``gate_rejected`` (the sanity gate refused a bias update), ``guard`` (the drift guard acted: the bias moved
    further than its model allows, ``filter.coeffs.GUARD_NIS``; its estimate and σ were widened to both
    hypotheses and the magnetometer held for the rest of the field period); ``health`` ('ok' | 'inflated' |
    'drifting' | 'inconsistent') with ``health_nis``, ``health_alpha``, ``health_reject``, ``health_guard``:
    whether the updates of the last ~10 s agree with the noise model and whether the guard acted, computed
    causally (meaning and thresholds: :mod:`filter.health`).
    ``status``: 'ok' or 'no_output' (the log ended
    before start-up); ``message`` says why; ``diagnostics``: updates per kind, rejections, timing, settings.
    """

    table: pd.DataFrame
    status: str = STATUS_OK
    message: str = ""
    diagnostics: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "diagnostics", MappingProxyType(dict(self.diagnostics)))

    @property
    def final_bias(self) -> np.ndarray:
        """The last gyro-bias estimate (3,), rad/s (nan when there is no output)."""
        if len(self.table) == 0:
            return np.full(3, np.nan)
        return self.table[list(BIAS)].to_numpy()[-1]

    @property
    def final_sigma(self) -> np.ndarray:
        if len(self.table) == 0:
            return np.full(3, np.nan)
        return self.table[list(SIGMA)].to_numpy()[-1]

    def write(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the table (.parquet, .csv or .mcap sidecar) atomically; refuses to overwrite unless asked."""
        return write_table(self.table, path, overwrite=overwrite)

    def describe(self) -> str:
        """A few human lines: status, final bias ± sigma in deg/s, updates applied."""
        d = self.diagnostics
        lines = [f"filter: {self.status}" + (f" ({self.message})" if self.message else "")]
        if len(self.table):
            b = np.degrees(self.final_bias)
            s = np.degrees(self.final_sigma)
            lines.append("final gyro bias (deg/s): " + ", ".join(
                f"{ax} {bv:+.3f} ± {sv:.3f}" for ax, bv, sv in zip("xyz", b, s)))
        h = d.get("health", {})
        if h.get("fraction"):
            fr = h["fraction"]
            txt = f"health: {h['final']} at the end; ok {100 * fr.get('ok', 0):.0f} % of the time"
            if fr.get("ok", 1.0) < 1.0:
                txt += (f", inflated {100 * fr.get('inflated', 0):.0f} %, drifting {100 * fr.get('drifting', 0):.0f} "
                        f"%, inconsistent {100 * fr.get('inconsistent', 0):.0f} % (first at "
                        f"{h['first_not_ok_s']:.1f} s: the updates disagree with the noise model there; see the "
                        "health column)")
            lines.append(txt)
        upd = d.get("updates", {})
        if upd:
            lines.append("updates: " + ", ".join(f"{k} {v}" for k, v in upd.items()))
        if "samples" in d:
            lines.append(f"{d['samples']} samples in {d.get('elapsed_s', float('nan')):.2f} s "
                         f"({d.get('kernel', '?')} kernel)")
        return "\n".join(lines)
