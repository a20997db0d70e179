"""``gyroref info``: what a log contains — streams, rates, duration, gaps, saturation, repairs, detected periods."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from imu.columns import END_NS, START_NS
from imu.io import detect_format, read
from imu.recording import Recording

#: How many intervals of each kind are listed in full (the rest are counted).
MAX_LISTED = 10


def _periods(rec: Recording, name: str) -> dict[str, Any]:
    """Detected periods (quasi_static or qsmf) as plain data; a detector error is reported, not raised."""
    try:
        from imu import detect

        df = detect.quasi_static(rec) if name == "quasi_static" else detect.qsmf(rec)
    except Exception as err:  # a detector that cannot run on this log must not hide the rest of the report
        return {"error": f"{type(err).__name__}: {' '.join(str(err).split())}"}
    dur = ((df[END_NS] - df[START_NS]) * 1e-9).to_numpy() if len(df) else np.zeros(0)
    items = [{"start_s": round((int(a) - rec.t0_ns) * 1e-9, 3), "end_s": round((int(b) - rec.t0_ns) * 1e-9, 3),
              "duration_s": round(float(d), 3)}
             for a, b, d in zip(df[START_NS].tolist()[:MAX_LISTED], df[END_NS].tolist()[:MAX_LISTED], dur)]
    return {"count": len(df), "total_s": round(float(dur.sum()), 3),
            "fraction": round(float(dur.sum()) / rec.duration_s, 4) if rec.duration_s > 0 else 0.0,
            "periods": items}


def describe(path: str | Path, **options: Any) -> dict[str, Any]:
    """Read ``path`` (any supported format, ``options`` forwarded) and describe it as plain data (JSON-able).

    Keys: path, format, source, device, carry_mode, environment, duration_s, t0_ns, streams (per stream:
    samples, rate_hz, unit, saturated, source, first/last time), gaps (count, total_s, longest, list),
    repairs, truth (which parts), device_bias_mean_deg_s, extra, quasi_static and qsmf (detected periods:
    count, total_s, fraction, first periods; times in s from t0).
    """
    p = Path(path)
    fmt = detect_format(p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # repairs are reported below
        rec = read(p, **options)
    streams: dict[str, Any] = {}
    for n, s in rec.streams.items():
        streams[n] = {"samples": len(s), "rate_hz": round(s.rate_hz, 3) if math.isfinite(s.rate_hz) else None,
                      "unit": s.unit, "saturated": s.n_saturated, "source": s.source,
                      "start_s": round((int(s.t_ns[0]) - rec.t0_ns) * 1e-9, 4),
                      "end_s": round((int(s.t_ns[-1]) - rec.t0_ns) * 1e-9, 4)}
    gaps = rec.gaps()
    gap_list = [{"stream": str(r["stream"]), "start_s": round((int(r[START_NS]) - rec.t0_ns) * 1e-9, 3),
                 "duration_s": round(float(r["duration_s"]), 4)} for _, r in gaps.head(MAX_LISTED).iterrows()]
    truth: dict[str, Any] | None = None
    if rec.truth is not None:
        tr = rec.truth
        truth = {k: len(getattr(tr, k)) for k in ("gyro_bias", "accel_bias", "attitude", "position", "velocity",
                                                   "rate") if getattr(tr, k) is not None}
        if tr.gyro_bias is not None:
            truth["gyro_bias_mean_deg_s"] = np.round(np.rad2deg(tr.gyro_bias.values.mean(axis=0)), 3).tolist()
        if tr.intervals:
            truth["intervals"] = {k: len(v) for k, v in tr.intervals.items()}
    d: dict[str, Any] = {
        "path": str(p), "format": fmt, "recording_format": rec.meta.format, "source": rec.meta.source,
        "device": rec.meta.device, "carry_mode": rec.meta.carry_mode, "environment": rec.meta.environment,
        "duration_s": round(rec.duration_s, 3), "t0_ns": rec.t0_ns, "streams": streams,
        "gaps": {"count": len(gaps), "total_s": round(float(gaps["duration_s"].sum()), 3) if len(gaps) else 0.0,
                 "longest_s": round(float(gaps["duration_s"].max()), 3) if len(gaps) else 0.0, "list": gap_list},
        "repairs": list(rec.repairs), "truth": truth,
        "device_bias_mean_deg_s": (np.round(np.rad2deg(rec.device_bias.values.mean(axis=0)), 3).tolist()
                                   if rec.device_bias is not None else None),
        "extra": {k: v for k, v in rec.meta.extra.items() if isinstance(v, str | int | float | bool | list)},
    }
    det_rec, d["mag_lag_ms"] = _aligned_for_detection(rec)
    d["quasi_static"] = _periods(det_rec, "quasi_static")
    d["qsmf"] = _periods(det_rec, "qsmf") if rec.mag is not None else {"error": "no magnetometer"}
    return d


def _aligned_for_detection(rec: Recording) -> tuple[Recording, float | None]:
    """The magnetometer put on the gyro clock (estimated lag, REAL-DATA-NOTES pitfall 1) before detecting QSMF
    periods, as the estimators do; returns the recording to detect on and the lag in ms (None: not estimated)."""
    if rec.mag is None:
        return rec, None
    try:
        from imu import detect

        off = detect.estimate_time_offsets(rec)
        return detect.apply_time_offsets(rec, off), round(float(off.mag_lag_ms), 2)
    except Exception:  # an estimate that cannot be made leaves the log as recorded
        return rec, None


def _fmt_periods(name: str, p: dict[str, Any]) -> list[str]:
    if "error" in p:
        return [f"{name}: not available ({p['error']})"]
    lines = [f"{name}: {p['count']} periods, {p['total_s']:.1f} s ({100 * p['fraction']:.1f} % of the log)"]
    for it in p["periods"]:
        lines.append(f"  {it['start_s']:9.2f} – {it['end_s']:9.2f} s  ({it['duration_s']:.2f} s)")
    if p["count"] > len(p["periods"]):
        lines.append(f"  ... {p['count'] - len(p['periods'])} more")
    return lines


def format_info(d: dict[str, Any]) -> str:
    """Human-readable text of :func:`describe`'s dict."""
    lines = [f"{d['path']}  [{d['format']}]"]
    if d.get("recording_format") and d["recording_format"] != d["format"]:
        lines.append(f"recorded as: {d['recording_format']} ({d['source']})")
    for k in ("device", "carry_mode", "environment"):
        if d.get(k):
            lines.append(f"{k.replace('_', ' ')}: {d[k]}")
    lines.append(f"duration: {d['duration_s']:.2f} s")
    lines.append("streams:")
    for n, s in d["streams"].items():
        rate = f"{s['rate_hz']:8.2f} Hz" if s["rate_hz"] is not None else "       – Hz"
        sat = f", {s['saturated']} saturated" if s["saturated"] else ""
        lines.append(f"  {n:12s} {s['samples']:9d} samples {rate}  [{s['unit']}]{sat}")
    g = d["gaps"]
    lines.append(f"gaps: {g['count']}" + (f" (total {g['total_s']:.2f} s, longest {g['longest_s']:.2f} s)"
                                          if g["count"] else ""))
    for it in g["list"]:
        lines.append(f"  {it['stream']:6s} at {it['start_s']:9.2f} s for {it['duration_s']:.3f} s")
    if d["device_bias_mean_deg_s"] is not None:
        lines.append(f"device gyro-bias estimate (mean): {d['device_bias_mean_deg_s']} deg/s")
    if d["truth"]:
        lines.append("truth: " + ", ".join(f"{k}={v}" for k, v in d["truth"].items()))
    lines.append(f"repairs: {len(d['repairs'])}")
    lines.extend(f"  - {r}" for r in d["repairs"])
    if d.get("mag_lag_ms") is not None:
        lines.append(f"magnetometer lag vs gyro: {d['mag_lag_ms']:.1f} ms (estimated; corrected before detection)")
    lines.extend(_fmt_periods("quasi-static", d["quasi_static"]))
    lines.extend(_fmt_periods("QSMF", d["qsmf"]))
    return "\n".join(lines)
