"""The smoother's result: :class:`Reference` (bias track with marginal sigma, constraint intervals, status)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imu.columns import ACCEL_BIAS, ACCEL_SIGMA, BIAS, END_NS, SIGMA, START_NS, T_NS
from imu.tables import write_table

#: Columns of :attr:`Reference.table`, in order.
TABLE_COLUMNS: tuple[str, ...] = (T_NS, *BIAS, *SIGMA, *ACCEL_BIAS, *ACCEL_SIGMA)
#: Kinds in :attr:`Reference.constraints`.
CONSTRAINT_KINDS: tuple[str, ...] = ("pseudo_position", "gravity", "mag", "zero_rate", "gap", "clipped")
STATUSES: tuple[str, ...] = ("ok", "not_converged", "failed")


def empty_table() -> pd.DataFrame:
    """A :attr:`Reference.table` with no rows."""
    cols: dict[str, Any] = {T_NS: np.array([], np.int64)}
    for c in TABLE_COLUMNS[1:]:
        cols[c] = np.array([], np.float64)
    return pd.DataFrame(cols)


def empty_constraints() -> pd.DataFrame:
    return pd.DataFrame(
        {START_NS: np.array([], np.int64), END_NS: np.array([], np.int64), "kind": np.array([], dtype=object)}
    )


@dataclass(frozen=True, eq=False)
class Reference:
    """Smoothed gyro bias at every keyframe with honest marginal sigma.

    - ``table``: columns :data:`TABLE_COLUMNS` — ``t_ns`` int64 keyframe times; ``bias_*`` gyro bias (rad/s,
      frame b); ``sigma_*`` its marginal 1-sigma (rad/s); ``accel_bias_*`` / ``accel_sigma_*`` (m/s², b).
    - ``gyro_scale``: (3,) estimated gyro scale-factor error s (measured = (1 + s) ω + b) or None.
    - ``gyro_misalignment``: (3, 3) estimated off-diagonal terms of the gyro matrix (zero diagonal;
      measured = (I + diag(s) + gyro_misalignment) ω + b, dimensionless) when the misalignment test
      (:func:`smoother.gyro_model.misalignment_test`) kept the symmetric model, else None. Their sigmas (and the
      scale's) are in ``diagnostics['gyro_misalignment_sigma']`` / ``['gyro_scale_sigma']``, the whole matrix in
      ``diagnostics['gyro_matrix']``.
    - ``constraints``: (start_ns, end_ns, kind) — when each constraint kind was active (plus gaps, clipping).
    - ``status``: 'ok' | 'not_converged' | 'failed'; ``message`` says why; ``diagnostics``: iterations,
      errors, factor counts by kind, timings per stage (s), time offsets applied, tuned settings.
    """

    table: pd.DataFrame
    status: str
    message: str = ""
    gyro_scale: np.ndarray | None = None
    constraints: pd.DataFrame = field(default_factory=empty_constraints)
    diagnostics: dict[str, Any] = field(default_factory=dict)
    gyro_misalignment: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"Reference.status must be one of {STATUSES}, got {self.status!r}")
        missing = [c for c in TABLE_COLUMNS if c not in self.table.columns]
        if missing:
            raise ValueError(f"Reference.table lacks columns {missing}")

    @property
    def t_ns(self) -> np.ndarray:
        return self.table[T_NS].to_numpy(np.int64)

    @property
    def bias(self) -> np.ndarray:
        """(N, 3) gyro bias, rad/s."""
        return self.table[list(BIAS)].to_numpy(np.float64)

    @property
    def sigma(self) -> np.ndarray:
        """(N, 3) marginal 1-sigma of the gyro bias, rad/s."""
        return self.table[list(SIGMA)].to_numpy(np.float64)

    def bias_at(self, t_ns: np.ndarray) -> np.ndarray:
        """Gyro bias (M, 3) rad/s linearly interpolated at ``t_ns`` (held constant beyond the ends)."""
        return self._at(self.bias, t_ns)

    def sigma_at(self, t_ns: np.ndarray) -> np.ndarray:
        """Marginal sigma (M, 3) rad/s interpolated at ``t_ns``."""
        return self._at(self.sigma, t_ns)

    def _at(self, v: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
        """Keyframe values ``v`` (N, 3) linearly interpolated at ``t_ns`` (M,); nan when there is no keyframe."""
        t = np.asarray(t_ns, dtype=np.int64)
        if len(self.table) == 0:
            return np.full((t.shape[0], 3), np.nan)
        tk = self.t_ns
        x = (t - tk[0]).astype(np.float64)
        xk = (tk - tk[0]).astype(np.float64)
        return np.column_stack([np.interp(x, xk, v[:, j]) for j in range(3)])

    def write(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write :attr:`table` (.parquet / .csv / .mcap sidecar) atomically; refuses to overwrite unless asked."""
        return write_table(self.table, path, overwrite=overwrite)

    def describe(self) -> str:
        """Short human summary: status, mean bias ± sigma per axis (deg/s), iterations, time."""
        d = self.diagnostics
        lines = [f"smoother: {self.status}" + (f" ({self.message})" if self.message else "")]
        if len(self.table):
            b = np.degrees(self.bias.mean(axis=0))
            s = np.degrees(np.nanmean(self.sigma, axis=0))
            axes = ", ".join(f"{a} {bi:+.3f} ± {si:.3f}" for a, bi, si in zip("xyz", b, s))
            lines.append(f"  gyro bias (deg/s, mean over {len(self.table)} keyframes): {axes}")
        if self.gyro_scale is not None:
            lines.append("  gyro scale error (%): " + ", ".join(f"{100 * v:+.2f}" for v in self.gyro_scale))
            if d.get("gyro_scale_converged") is False:
                last = d.get("gyro_scale_steps", [[float("nan")]])[-1]
                lines.append(
                    f"  (scale loop not converged: last step {100 * max(abs(v) for v in last):.2f} %; that axis's "
                    "scale is poorly determined by this log — more outer iterations do not help)"
                )
        if self.gyro_misalignment is not None:
            m = self.gyro_misalignment
            lines.append(
                "  gyro misalignment (%): "
                + ", ".join(
                    f"{a}{b} {100 * m[i, j]:+.2f}" for i, a in enumerate("xyz") for j, b in enumerate("xyz") if i != j
                )
            )
        mt = d.get("gyro_misalignment_test")
        if mt:
            stat = mt.get("statistic", float("nan"))
            lines.append(
                f"  misalignment test ('auto'): {mt.get('chosen')} (Wald / f² {stat:.1f} vs {mt.get('threshold')}"
                + (f"; {mt['reason']}" if mt.get("reason") else "")
                + ")"
            )
        me = d.get("sigma_model_error") or {}
        if me.get("applied") and max(me["sigma_rad_s"]) > 0:
            term = "/".join(f"{v:.3f}" for v in np.degrees(me["sigma_rad_s"]))
            fams = ", ".join(
                f"without {f} {'/'.join(f'{v:+.2f}' for v in np.degrees(x['shift_rad_s']))}"
                for f, x in me["families"].items() if x.get("used")
            )  # fmt: skip
            lines.append(
                f"  model error: the constraint families disagree (bias shift {fams} deg/s); sigma includes "
                f"{term} deg/s x/y/z for it"
            )
        mj = d.get("mag_period_join")
        if mj and mj.get("n_before", 0) > 1:
            lines.append(
                f"  magnetic field: {mj['n_before']} QSMF periods -> {mj['n_after']} field(s) (adjacent periods that "
                f"agree within {mj['tol_uT']:.1f} µT joined)"
            )
        it = d.get("iterations")
        tt = d.get("timings_s", {}).get("total")
        if it is not None or tt is not None:
            lines.append(f"  iterations {it}, time {tt:.2f} s" if tt is not None else f"  iterations {it}")
        return "\n".join(lines)
