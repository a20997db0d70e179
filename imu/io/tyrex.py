"""The tyrex "attitude estimation with smartphones" benchmark (Nexus 5 and iPhone 4S walks, Qualisys truth).

Two layouts of a sequence folder of space-separated ``*.txt(.gz)`` streams (column 1 = time, seconds):

- **Android** (``android/<seq>/``; time = seconds since the recording started): ``gyroscope`` =
  ``TYPE_GYROSCOPE_UNCALIBRATED`` (rad/s; columns 5–7 = Android's own drift estimate ->
  ``Recording.device_bias``), ``accelerometer`` (m/s², gravity included), ``magnetometer`` =
  ``TYPE_MAGNETIC_FIELD_UNCALIBRATED`` (µT, kept *uncalibrated*: the Nexus 5 raw z offset is ~400 µT; the OS
  hard-iron estimate, columns 5–7, goes to ``meta.extra['mag_hard_iron_uT']``), ``record.properties`` (device).
- **iOS** (``ios/<seq>/``, Core Motion; recognised by ``description.txt`` or ``magnetometer-calibrated``; time =
  seconds since the phone booted, ``description.txt`` ``BootTime = <s>`` is subtracted — without it, the gyro's
  first sample): ``gyroscope`` raw rate (rad/s; iOS writes no drift estimate), ``accelerometer`` in **g
  with the opposite sign** (lying face up reads z ≈ −1: specific force ``f = −9.80665 · a`` m/s²),
  ``magnetometer`` raw field (µT, kept uncalibrated), optional ``magnetometer-calibrated`` (Core Motion's
  calibrated field + accuracy enum): the median of raw − calibrated (nearest raw sample to each new calibrated
  value) is the OS hard-iron estimate ``meta.extra['mag_hard_iron_uT']``, the median accuracy
  ``meta.extra['mag_calibration_accuracy']`` (2 = high). Any Core Motion export with these files reads the same.

Both: ``timeAlignment.txt`` (``t_mocap = t_phone + offset``, seconds). The sequence name follows the layout's
own convention ``<walker>_<device>_<NoDist|Dist>_<motion>`` (or ``calib_<gyr|acc>_<device>_<day>``):
:func:`sequence_info` turns it into ``meta.device`` (Android: ``record.properties`` first), ``meta.carry_mode``
(:data:`CARRY_MODES`), ``meta.environment`` (``indoor`` / ``indoor-disturbed``) and ``meta.extra`` (``walker``,
``sequence``, ``tyrex_motion``, ``magnetic_disturbance``).

Truth (from ``../../qualisys/<seq>.mat.gz`` when present; the name is matched without regard to case): the mocap
attitude R (body -> lab; the mocap body frame is the phone's sensor frame, the lab is ≈ ENU with y toward
magnetic north) as ``truth.attitude`` (q_nb) on the phone clock, the mocap position (m), and the
**mocap-derived gyro bias** (method of the dataset's PROVENANCE.md, :func:`mocap_bias`) as ``truth.gyro_bias``,
a constant stream at the gyro times. The file's clock offset is refined against the gyro (grid ±0.3 s, 2 ms
steps, robust L1 residual after the per-axis median) before anything uses it. A folder without ``qualisys/``
beside it (a user's own export) has no truth.

Licence: CeCILL 2.1 — the data stays a test fixture (never copied into the package or ``data/``).
"""

from __future__ import annotations

import functools
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imu.errors import ImuError
from imu.io._clean import check_units as _check_units
from imu.io._clean import make_stream
from imu.io._limits import gunzip_file
from imu.recording import Metadata, Recording, Stream, Truth
from imu.rotations import dcm_to_quat, log_so3

MOCAP_HZ = 60.0
MAX_RATE_RAD_S = 15.0
#: Manually marked bad mocap windows (mocap-clock seconds, from the benchmark code).
BAD_WINDOWS: dict[str, list[tuple[float, float]]] = {
    "Thibaud_Nexus5_NoDist_Swinging": [(36.8, 37.2)],
    "Thibaud_Nexus5_Dist_Swinging": [(105.45, 105.5)],
}
#: tyrex motion name (the sequence name's last part) -> ``meta.carry_mode``; the one table of these labels
#: (``compare.examples`` uses it too). Running keeps its own labels: its accuracy goal differs.
CARRY_MODES = {"Texting": "handheld", "AR": "handheld", "Phoning": "phoning", "FrontPocket": "pocket",
               "BackPocket": "pocket", "Swinging": "dangling", "RunningHand": "running-hand",
               "RunningPocket": "running-pocket"}
#: The sequence name's device part -> (manufacturer, model) (``record.properties`` wins where present).
DEVICE_NAMES = {"Nexus5": ("LGE", "Nexus 5"), "iPhone4S": ("Apple", "iPhone 4S"), "iPhone5": ("Apple", "iPhone 5")}
#: Known full-scale ranges by model: (gyro rad/s, accel m/s²); nan = unknown (the plateau detector of
#: :mod:`imu.io._clean` finds clipping from the data).
#: - Nexus 5 (InvenSense MPU-6515): ±2000 deg/s, ±2 g (REAL-DATA-NOTES: clipping at ±19.55 m/s²).
#: - iPhone 4S: gyro STMicro L3G4200D-class (iFixit/Chipworks 2010: the iPhone 4's gyro is "nearly identical to
#:   an off-the-shelf L3G4200D"; the 4S keeps an ST part of that family), full scales 250/500/2000 deg/s (ST
#:   datasheet); the tyrex walks reach 10.5 rad/s = 600 deg/s, beyond ±500, so ±2000. Accelerometer
#:   LIS331DLH-class (±2/4/8 g): the running walks saturate near 2 g but at per-axis levels 1.95–2.10 g
#:   (calibration after the ADC), so no single range is right: nan, the plateau detector flags it.
DEVICE_RANGES = {"Nexus 5": (2000.0 * math.pi / 180.0, 2.0 * 9.80665),
                 "iPhone 4S": (2000.0 * math.pi / 180.0, math.nan)}
G_M_S2 = 9.80665
REFINE_HALF_WIDTH_S = 0.3
REFINE_STEP_S = 0.002


def _stream_file(seq: Path, name: str) -> Path | None:
    for cand in (seq / f"{name}.txt.gz", seq / f"{name}.txt"):
        if cand.is_file():
            return cand
    return None


def _load(seq: Path, name: str, ncols: int, required: bool = True) -> np.ndarray | None:
    f = _stream_file(seq, name)
    if f is None:
        if required:
            raise ImuError(f"{seq}: no {name}.txt(.gz) — not a tyrex sequence folder")
        return None
    text = _text_bytes(f)
    try:
        a = np.loadtxt(text, ndmin=2)
    except (ValueError, OSError, EOFError) as err:
        raise ImuError(f"{f}: cannot parse as space-separated numbers: {err}") from err
    if a.shape[0] == 0:
        raise ImuError(f"{f}: stream is empty (no samples)")
    if a.shape[1] < ncols:
        raise ImuError(f"{f}: expected {ncols} columns, found {a.shape[1]}")
    return a


def _text_bytes(f: Path) -> io.BytesIO:
    """The file's bytes (text or .mat) (gunzipped within the decompression budget of :mod:`imu.io._limits`)."""
    return io.BytesIO(gunzip_file(f) if f.suffix == ".gz" else f.read_bytes())


def _t_ns(t_s: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(t_s) * 1e9).astype(np.int64)


def _properties(seq: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    f = seq / "record.properties"
    if f.is_file():
        for line in f.read_text(errors="replace").splitlines():
            if "=" in line:
                k, v = line.split("=", 1)
                out[k.strip()] = v.strip()
    return out


def qualisys_file(seq: Path) -> Path | None:
    """``../../qualisys/<seq>.mat(.gz)``, the name matched without regard to case (the source has a folder
    ``Jakob_iPhone4S_NoDist_Backpocket`` whose truth is ``..._BackPocket.mat.gz``)."""
    q = seq.parent.parent / "qualisys"
    for cand in (q / f"{seq.name}.mat.gz", q / f"{seq.name}.mat"):
        if cand.is_file():
            return cand
    if not q.is_dir():
        return None
    want = {f"{seq.name}.mat.gz".lower(), f"{seq.name}.mat".lower()}
    hits = sorted(f for f in q.iterdir() if f.name.lower() in want and f.is_file())
    return hits[0] if hits else None


def is_ios(seq: str | Path) -> bool:
    """True for the iOS (Core Motion) layout: ``description.txt`` or ``magnetometer-calibrated.txt(.gz)``."""
    d = Path(seq)
    return (d / "description.txt").is_file() or _stream_file(d, "magnetometer-calibrated") is not None


def _boot_time_s(seq: Path) -> float | None:
    """``BootTime`` of an iOS ``description.txt`` (boot-clock seconds at the recording's start), else None."""
    f = seq / "description.txt"
    if not f.is_file():
        return None
    for line in f.read_text(errors="replace").splitlines():
        k, sep, v = line.partition("=")
        if sep and k.strip().lower() == "boottime":
            try:
                return float(v.split()[0])
            except (IndexError, ValueError) as err:
                raise ImuError(f"{f}: BootTime {v.strip()!r} is not a number of seconds") from err
    return None


def _time_origin_s(seq: Path, gyro: np.ndarray) -> float:
    """Seconds to subtract from the file times: 0 (Android: already since the start); iOS: ``BootTime``, or
    the gyro's first sample when ``description.txt`` gives none."""
    if not is_ios(seq):
        return 0.0
    boot = _boot_time_s(seq)
    return float(gyro[0, 0]) if boot is None else boot


def sequence_info(seq: str | Path) -> dict[str, object]:
    """What the tyrex sequence name says (the layout's own naming convention), without reading any data.

    ``<walker>_<device>_<NoDist|Dist>_<motion>`` -> keys ``sequence``, ``walker``, ``device`` and ``model``
    (from :data:`DEVICE_NAMES`, else the name's part), ``motion`` (the :data:`CARRY_MODES` key matched without regard
    to case, else the part as written), ``carry_mode``, ``magnetic_disturbance`` (bool), ``environment``
    (``indoor`` / ``indoor-disturbed``); ``calib_<kind>_<device>_<day>`` -> ``sequence``, ``device``,
    ``calibration`` (kind), ``day``. Other names: ``sequence`` only.
    """
    name = Path(seq).name
    parts = name.split("_")
    out: dict[str, object] = {"sequence": name}

    def dev(token: str) -> dict[str, str]:
        maker, model = DEVICE_NAMES.get(token, ("", token))
        return {"device": f"{maker} {model}".strip(), "model": model}

    if len(parts) == 4 and parts[0].lower() == "calib":
        out.update(dev(parts[2]), calibration=parts[1], day=parts[3])
    elif len(parts) == 4 and parts[2] in ("NoDist", "Dist"):
        motion = next((k for k in CARRY_MODES if k.lower() == parts[3].lower()), parts[3])
        dist = parts[2] == "Dist"
        out.update(dev(parts[1]), walker=parts[0], motion=motion,
                   carry_mode=CARRY_MODES.get(motion, motion.lower()), magnetic_disturbance=dist,
                   environment="indoor-disturbed" if dist else "indoor")
    return out


@dataclass(frozen=True, eq=False)
class MocapTruth:
    """Mocap ground truth of one sequence, on the phone clock.

    ``t_ns`` (M,) phone-clock frame times of valid frames; ``R_nb`` (M, 3, 3) body -> lab; ``p_n_m`` (M, 3);
    ``offset_file_s`` / ``offset_s`` (refined) with ``t_mocap = t_phone + offset``; ``bias_rad_s`` (3,) and
    ``half_spread_rad_s`` (3,) per PROVENANCE; ``n_intervals`` used for the bias.
    """

    t_ns: np.ndarray
    R_nb: np.ndarray
    p_n_m: np.ndarray
    offset_file_s: float
    offset_s: float
    bias_rad_s: np.ndarray
    half_spread_rad_s: np.ndarray
    n_intervals: int


def _load_mat(f: Path, seq_name: str) -> tuple[np.ndarray, np.ndarray]:
    import scipy.io as sio

    raw = _text_bytes(f)
    try:
        m = sio.loadmat(raw, squeeze_me=True, struct_as_record=False)
    except (OSError, ValueError, EOFError) as err:
        raise ImuError(f"{f}: cannot read the Qualisys .mat: {err}") from err
    keys = [k for k in m if not k.startswith("__")]
    named = [k for k in keys if k.lower() == seq_name.lower()]
    key = seq_name if seq_name in m else (named[0] if named else (keys[0] if len(keys) == 1 else None))
    if key is None:
        raise ImuError(f"{f}: no variable named {seq_name!r} (found {keys})")
    rb = m[key].RigidBodies
    rot = np.asarray(rb.Rotations, dtype=np.float64)
    pos = np.asarray(rb.Positions, dtype=np.float64)
    if rot.ndim == 3:  # several rigid bodies: the first one
        rot, pos = rot[0], pos[0]
    R = rot.T.reshape(-1, 3, 3).transpose(0, 2, 1)  # MATLAB column-major reshape of each 9-vector
    return R, pos.T * 1e-3


def _interval_rates(R: np.ndarray, seq_name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(k (K,), t_mid_mocap_s (K,), ω_b (K, 3)) of usable mocap intervals [k, k+1]."""
    ok = np.isfinite(R).all(axis=(1, 2))
    good = ok[:-1] & ok[1:]
    k = np.flatnonzero(good)
    w = log_so3(np.einsum("kji,kjl->kil", R[k], R[k + 1])) * MOCAP_HZ
    t0, t1 = k / MOCAP_HZ, (k + 1) / MOCAP_HZ
    keep = np.linalg.norm(w, axis=1) <= MAX_RATE_RAD_S
    for a, b in BAD_WINDOWS.get(seq_name, []):
        keep &= (t1 <= a) | (t0 >= b)
    return k[keep], ((k + 0.5) / MOCAP_HZ)[keep], w[keep]


def _offset_cost(t_g_s: np.ndarray, gyro: np.ndarray, t_mid: np.ndarray, w: np.ndarray, d: float) -> float:
    tq = t_mid - d
    inside = (tq >= t_g_s[0]) & (tq <= t_g_s[-1])
    if inside.sum() < 100:
        return np.inf
    r = np.column_stack([np.interp(tq[inside], t_g_s, gyro[:, j]) for j in range(3)]) - w[inside]
    return float(np.mean(np.abs(r - np.median(r, axis=0))))


def _refine_offset(t_g_s: np.ndarray, gyro: np.ndarray, t_mid: np.ndarray, w: np.ndarray, off0: float) -> float:
    """Grid search of the clock offset: ±REFINE_HALF_WIDTH_S at 5 steps, then REFINE_STEP_S around the best."""
    coarse = 5 * REFINE_STEP_S
    n = round(REFINE_HALF_WIDTH_S / coarse)
    grid = off0 + coarse * np.arange(-n, n + 1)
    costs = [_offset_cost(t_g_s, gyro, t_mid, w, float(d)) for d in grid]
    c0 = float(grid[int(np.argmin(costs))])
    fine = c0 + REFINE_STEP_S * np.arange(-5, 6)
    fine = fine[np.abs(fine - off0) <= REFINE_HALF_WIDTH_S + 1e-9]
    costs = [_offset_cost(t_g_s, gyro, t_mid, w, float(d)) for d in fine]
    return float(fine[int(np.argmin(costs))])


def _read_offset(seq: Path) -> float:
    f = seq / "timeAlignment.txt"
    try:
        return float(f.read_text().split()[0])
    except (OSError, IndexError, ValueError) as err:
        raise ImuError(f"{f}: cannot read the phone-to-mocap clock offset: {err}") from err


@functools.lru_cache(maxsize=32)
def _mocap_cached(seq_s: str, mat_s: str, mtimes: tuple[float, float]) -> MocapTruth:
    seq, f = Path(seq_s), Path(mat_s)
    g = _load(seq, "gyroscope", 4)
    assert g is not None
    t_g = g[:, 0] - _time_origin_s(seq, g)
    gyro = g[:, 1:4]
    R, pos = _load_mat(f, seq.name)
    off_file = _read_offset(seq)
    k, t_mid, w = _interval_rates(R, seq.name)
    if k.size < 100:
        raise ImuError(f"{f}: only {k.size} usable mocap intervals; cannot derive the mocap bias")
    off = _refine_offset(t_g, gyro, t_mid, w, off_file)
    # average the raw gyro samples inside each interval (phone clock)
    a = np.searchsorted(t_g, k / MOCAP_HZ - off, side="left")
    b = np.searchsorted(t_g, (k + 1) / MOCAP_HZ - off, side="left")
    cnt = b - a
    use = cnt > 0
    cs = np.vstack([np.zeros((1, 3)), np.cumsum(gyro, axis=0)])
    avg = (cs[b[use]] - cs[a[use]]) / cnt[use, None]
    r = avg - w[use]
    if r.shape[0] < 100:
        raise ImuError(f"{f}: only {r.shape[0]} mocap intervals overlap the gyro; check timeAlignment.txt")
    bias = np.median(r, axis=0)
    h = r.shape[0] // 2
    half = np.abs(np.median(r[:h], axis=0) - np.median(r[h:], axis=0)) / 2.0
    # valid frames for the attitude truth
    n = R.shape[0]
    t_frame = np.arange(n) / MOCAP_HZ
    ok = np.isfinite(R).all(axis=(1, 2)) & np.isfinite(pos).all(axis=1)
    for a0, b0 in BAD_WINDOWS.get(seq.name, []):
        ok &= (t_frame < a0) | (t_frame > b0)
    return MocapTruth(_t_ns(t_frame[ok] - off), R[ok], pos[ok], off_file, off, bias, half, int(r.shape[0]))


def mocap_truth(seq_dir: str | Path) -> MocapTruth | None:
    """The mocap truth of a tyrex sequence (None when it has no Qualisys file); cached per folder and files."""
    seq = Path(seq_dir)
    g = _stream_file(seq, "gyroscope")
    if g is None:
        raise ImuError(f"{seq}: no gyroscope.txt(.gz) — not a tyrex sequence folder")
    f = qualisys_file(seq)
    if f is None:
        return None
    return _mocap_cached(str(seq.resolve()), str(f), (g.stat().st_mtime, f.stat().st_mtime))


def mocap_bias(seq_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Mocap-derived gyro bias of a tyrex walk -> (bias_rad_s (3,), half_spread_rad_s (3,)), frame b.

    Method (the dataset's PROVENANCE.md): phone on the mocap clock with the refined offset; for each mocap
    interval ω_k = vee(log(R_kᵀ R_{k+1})) · 60 (NaN frames, |ω| > 15 rad/s and marked bad windows skipped);
    the raw gyro samples in the interval averaged; bias = per-axis median of (gyro_avg − ω_k). Half-spread =
    |median(first half) − median(second half)| / 2: the reference's own accuracy (≈ 0.003 rad/s walking,
    ≈ 0.01 running).
    """
    mt = mocap_truth(seq_dir)
    if mt is None:
        raise ImuError(f"{seq_dir}: no Qualisys ground truth (expected ../../qualisys/<seq>.mat.gz)")
    return mt.bias_rad_s.copy(), mt.half_spread_rad_s.copy()


def _os_hard_iron(raw: np.ndarray, cal: np.ndarray) -> tuple[np.ndarray, float] | None:
    """iOS: (median of raw − calibrated field (3,) µT, median accuracy enum) from ``magnetometer-calibrated``
    (t, m (3), accuracy) against the raw ``magnetometer`` (t, m (3)); each new calibrated value (they repeat at
    the device-motion rate between magnetometer updates) is paired with the nearest raw sample."""
    ok = np.isfinite(cal[:, :4]).all(axis=1)
    cal = cal[ok]
    if cal.shape[0] == 0:
        return None
    new = np.concatenate([[True], (np.diff(cal[:, 1:4], axis=0) != 0).any(axis=1)])
    c = cal[new]
    j = np.clip(np.searchsorted(raw[:, 0], c[:, 0]), 1, max(raw.shape[0] - 1, 1))
    j = np.where(np.abs(raw[j - 1, 0] - c[:, 0]) < np.abs(raw[np.minimum(j, raw.shape[0] - 1), 0] - c[:, 0]),
                 j - 1, np.minimum(j, raw.shape[0] - 1))
    acc = float(np.median(cal[:, 4])) if cal.shape[1] >= 5 else math.nan
    return np.median(raw[j, 1:4] - c[:, 1:4], axis=0), acc


def read_tyrex(path: str | Path, repair: bool = True, truth: bool = True, check_units: bool = True) -> Recording:
    """Read a tyrex sequence folder (``android/<seq>`` or ``ios/<seq>``, or any Core Motion export of the iOS
    columns) -> :class:`Recording` (see the module docstring). ``truth=False`` skips the Qualisys ground truth
    (faster).
    """
    seq = Path(path)
    if not seq.is_dir():
        raise ImuError(f"{seq}: not a folder (a tyrex sequence is a folder android/<seq> or ios/<seq>)")
    ios = is_ios(seq)
    g = _load(seq, "gyroscope", 4)
    a = _load(seq, "accelerometer", 4)
    m = _load(seq, "magnetometer", 4, required=False)
    assert g is not None and a is not None
    info = sequence_info(seq)
    props = _properties(seq)
    model = props.get("Model", "") or str(info.get("model", ""))
    device = " ".join(x for x in (props.get("Manufacturer", ""), props.get("Model", "")) if x) or str(
        info.get("device", ""))
    g_rng, a_rng = DEVICE_RANGES.get(model, (math.nan, math.nan))
    name = seq.name
    motion = str(info.get("motion", ""))
    extra: dict[str, object] = {"sequence": name, "licence": "CeCILL-2.1",
                                "tyrex_layout": "ios" if ios else "android"}
    if "walker" in info:
        extra["walker"] = info["walker"]
    if motion:
        extra["tyrex_motion"] = motion
        extra["magnetic_disturbance"] = info["magnetic_disturbance"]
    if "StartTime" in props:
        extra["start_time_unix_s"] = props["StartTime"]
    t_origin = _time_origin_s(seq, g)
    if ios:
        extra["boot_time_s"] = t_origin
        a = a.copy()
        a[:, 1:4] *= -G_M_S2  # Core Motion: g, opposite sign -> specific force m/s²
    repairs: list[str] = []
    src = str(seq)
    if check_units:
        _check_units("gyro", g[:, 1:4], f"{src}/gyroscope", "gyro_unit")
        _check_units("accel", a[:, 1:4], f"{src}/accelerometer", "accel_unit")
    gyro = make_stream("gyro", _t_ns(g[:, 0] - t_origin), g[:, 1:4], f"{src}/gyroscope", repairs, repair, g_rng)
    accel = make_stream("accel", _t_ns(a[:, 0] - t_origin), a[:, 1:4], f"{src}/accelerometer", repairs, repair,
                        a_rng)
    dev_bias = None
    if g.shape[1] >= 7:
        dev_bias = make_stream("device_bias", _t_ns(g[:, 0] - t_origin), g[:, 4:7], f"{src}/gyroscope[5:7]", repairs,
                               repair)
    mag = None
    if m is not None:
        if check_units:
            _check_units("mag", m[:, 1:4], f"{src}/magnetometer", "mag_unit")
        mag = make_stream("mag", _t_ns(m[:, 0] - t_origin), m[:, 1:4], f"{src}/magnetometer", repairs, repair)
        if m.shape[1] >= 7:
            h = m[:, 4:7]
            h = h[np.isfinite(h).all(axis=1)]
            if h.size:
                extra["mag_hard_iron_uT"] = np.median(h, axis=0).tolist()
                extra["mag_hard_iron_varies"] = bool((h != h[0]).any())
                extra["mag_calibrated"] = False
        cal = _load(seq, "magnetometer-calibrated", 4, required=False) if ios else None
        hi = None if cal is None else _os_hard_iron(m, cal)
        if hi is not None:
            extra["mag_hard_iron_uT"] = hi[0].tolist()
            extra["mag_calibration_accuracy"] = hi[1]
            extra["mag_calibrated"] = False
    tr = None
    if truth:
        mt = mocap_truth(seq)
        if mt is not None:
            extra.update(time_alignment_file_s=mt.offset_file_s, time_alignment_refined_s=mt.offset_s,
                         mocap_bias_rad_s=mt.bias_rad_s.tolist(),
                         mocap_bias_half_spread_rad_s=mt.half_spread_rad_s.tolist(),
                         truth_frame="Qualisys lab: z up, y toward magnetic north (≈ ENU)")
            q = dcm_to_quat(mt.R_nb)
            tsrc = str(qualisys_file(seq))
            tr = Truth(
                gyro_bias=Stream("gyro_bias", gyro.t_ns, np.tile(mt.bias_rad_s, (len(gyro), 1)),
                                 f"{tsrc} (mocap-derived bias)"),
                attitude=Stream("attitude", mt.t_ns, q, tsrc),
                position=Stream("position", mt.t_ns, mt.p_n_m, tsrc),
            )
    meta = Metadata(device=device, carry_mode=str(info.get("carry_mode", "")),
                    environment=str(info.get("environment", "")), source=src, format="tyrex",
                    gyro_range_rad_s=g_rng, accel_range_m_s2=a_rng, extra=extra)
    return Recording(gyro=gyro, accel=accel, mag=mag, device_bias=dev_bias, truth=tr, meta=meta,
                     repairs=tuple(repairs))
