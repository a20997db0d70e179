"""Turn a :class:`Scenario` and a seed into a :class:`~imu.recording.Recording` with full truth."""

from __future__ import annotations

import dataclasses
import math
import zlib

import numpy as np
import pandas as pd

from imu.columns import END_NS, START_NS
from imu.errors import ImuError
from imu.recording import Metadata, Recording, Stream, Truth
from imu.rotations import dcm_to_quat
from imu.sensor import SensorModel
from imu.sim.catalogue import get_scenario
from imu.sim.magnetic import MagneticField, draw_field
from imu.sim.motion import Plan, make_plan
from imu.sim.profiles import DEG, get_profile
from imu.sim.scenario import Scenario
from imu.sim.sensors import apply_sensor, draw_errors, lowpass, quantise, random_walk, temperature_c, white
from imu.sim.trajectory import MARGIN_S, Kinematics, Trajectory

#: Timestamp of the log start (ns): 2023-11-14T22:13:20Z, a unix-epoch clock like ROS logs.
T0_NS = 1_700_000_000_000_000_000
#: Samples evaluated per block (bounds memory for long logs).
CHUNK = 20_000


def _grid(duration_s: float, rate_hz: float, phase_s: float, jitter_s: float,
          rng: np.random.Generator) -> np.ndarray:
    """Sample stamps (int64 ns) on [0, duration]: phase + k/rate + jitter (clipped to ±0.3 period)."""
    n = math.floor((duration_s - phase_s) * rate_hz + 1e-9) + 1
    t = phase_s + np.arange(n) / rate_hz
    if jitter_s > 0:
        t = t + np.clip(rng.normal(0.0, jitter_s, n), -0.3 / rate_hz, 0.3 / rate_hz)
    t = t[(t >= 0.0) & (t <= duration_s)]
    return T0_NS + np.round(t * 1e9).astype(np.int64)


def _secs(t_ns: np.ndarray) -> np.ndarray:
    return (t_ns - T0_NS).astype(np.float64) * 1e-9


def _ns(t_s: float) -> int:
    return T0_NS + round(t_s * 1e9)


def _runs(mask: np.ndarray, t_ns: np.ndarray) -> pd.DataFrame:
    """Intervals [t at run start, t after run end) of True runs of ``mask`` over samples ``t_ns``."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    i0, i1 = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    ends = np.where(i1 < len(t_ns), t_ns[np.minimum(i1, len(t_ns) - 1)], t_ns[-1] + 1)
    return pd.DataFrame({START_NS: t_ns[i0].astype(np.int64), END_NS: ends.astype(np.int64)})


def _evaluate(traj: Trajectory, t_s: np.ndarray, gravity: float, want: str,
              field: MagneticField | None = None) -> dict[str, np.ndarray]:
    """Evaluate in blocks; ``want`` is 'gyro' (rate, q, p, v, s), 'accel' (f_b) or 'mag' (field in b)."""
    out: dict[str, list[np.ndarray]] = {}
    for i in range(0, len(t_s), CHUNK):
        k: Kinematics = traj.evaluate(t_s[i:i + CHUNK])
        parts: dict[str, np.ndarray]
        if want == "gyro":
            parts = {"rate": k.omega_b, "q": dcm_to_quat(k.R_nb), "p": k.p_n, "v": k.v_n, "s": k.s_m}
        elif want == "accel":
            parts = {"f": k.specific_force(gravity)}
        elif field is not None:
            parts = {"m": np.einsum("nji,nj->ni", k.R_nb, field.at(k.s_m))}
        else:
            raise ImuError("internal: the magnetometer needs a field")
        for name, arr in parts.items():
            out.setdefault(name, []).append(arr)
    return {name: np.concatenate(v) for name, v in out.items()}


def plan_for(scenario: Scenario, seed: int, duration_s: float) -> tuple[Plan, np.random.SeedSequence]:
    """The drawn walk of (scenario, seed, duration) and the seed sequence for the remaining draws."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(scenario.name.encode())])
    plan_seed, rest = ss.spawn(2)
    s = scenario
    plan = make_plan(s.modes, duration_s, still_start_s=s.still_start_s, still_end_s=s.still_end_s,
                     stops=s.stops, stop_s=s.stop_s, no_still=s.no_still, mode_change_s=s.mode_change_s,
                     stop_at_s=s.stop_at_s, standing_sway_deg=s.standing_sway_deg,
                     speed_m_s=s.speed_m_s, step_hz=s.step_hz, turn_every_s=s.turn_every_s,
                     turn_deg=s.turn_deg, rng=np.random.default_rng(plan_seed))
    return plan, rest


def simulate(scenario: Scenario, seed: int = 0, duration_s: float | None = None,
             rate_hz: float | None = None, *, truth_rate_hz: float | None = None,
             sensor: SensorModel | None = None) -> Recording:
    """Simulate ``scenario`` (see :mod:`imu.sim` for the measurement model); ``duration_s`` / ``rate_hz``
    override the scenario's duration and IMU rate. Deterministic in (scenario, seed, duration, rate).

    ``truth_rate_hz``: keep the truth streams only at every k-th gyro (accel) stamp, k = round(rate /
    truth_rate_hz), to make small files (the sample logs in ``data/``); None keeps every stamp. The sensor
    streams do not depend on it.
    """
    dur = float(duration_s if duration_s is not None else scenario.duration_s)
    if not (dur > 0 and math.isfinite(dur)):
        raise ImuError(f"scenario '{scenario.name}': duration {dur} s must be positive (--duration)")
    profile = get_profile(scenario.device)
    if sensor is not None:
        profile = dataclasses.replace(profile, sensor=sensor)
    sensor = profile.sensor
    rate = float(rate_hz or scenario.rate_hz or sensor.imu_rate_hz)
    if not (rate > 0 and math.isfinite(rate)):
        raise ImuError(f"scenario '{scenario.name}': rate {rate} Hz must be positive (--rate)")
    mag_rate = min(sensor.mag_rate_hz, rate)
    lag = profile.mag_lag_s if scenario.mag_lag_s is None else scenario.mag_lag_s
    acc_range = sensor.accel_range_m_s2 if scenario.accel_range_m_s2 is None else scenario.accel_range_m_s2
    g = scenario.gravity_m_s2

    plan, rest = plan_for(scenario, seed, dur)
    r_field, r_err, r_time, r_gyro, r_acc, r_mag, r_temp, r_drop = (np.random.default_rng(x) for x in rest.spawn(8))
    traj = Trajectory(plan)
    path_m = float(traj._integral(np.array([dur + MARGIN_S]))[0, 2])
    field = draw_field(scenario.environment, path_m, scenario.magnetic, r_field)
    extra = np.array(scenario.extra_gyro_bias_deg_s) * DEG
    err = draw_errors(profile, r_err, extra, scenario.mag_hard_iron_uT)

    tg_ns = _grid(dur, rate, 0.0, profile.jitter_s, r_time)
    ta_ns = _grid(dur, rate, profile.accel_phase_s % (1.0 / rate), profile.jitter_s, r_time)
    tg, ta = _secs(tg_ns), _secs(ta_ns)

    kin = _evaluate(traj, tg, g, "gyro")
    temp_g = temperature_c(tg, profile, err.temp_start_c)
    bias_g = (err.gyro_bias0 + random_walk(tg, sensor.gyro_bias_rw, dur, r_gyro)
              + err.gyro_temp_coeff * (temp_g - err.temp_start_c)[:, None])
    noise_g = lowpass(white(len(tg), sensor.gyro_noise_density, rate, r_gyro), profile.gyro_noise_lowpass)
    gyro, gsat = apply_sensor(kin["rate"], err.gyro_scale, err.gyro_M, bias_g, noise_g, profile.gyro_lsb,
                              sensor.gyro_range_rad_s)

    f_b = _evaluate(traj, ta, g, "accel")["f"]
    temp_a = temperature_c(ta, profile, err.temp_start_c)
    bias_a = (err.accel_bias0 + random_walk(ta, sensor.accel_bias_rw, dur, r_acc)
              + err.accel_temp_coeff * (temp_a - err.temp_start_c)[:, None])
    accel, asat = apply_sensor(f_b, err.accel_scale, err.accel_M, bias_a,
                               white(len(ta), sensor.accel_noise_density, rate, r_acc), profile.accel_lsb,
                               acc_range)

    src = f"sim:{scenario.name}:seed={seed}"
    mag_stream = None
    if scenario.with_mag:
        tm_ns = _grid(dur, mag_rate, 0.5 / mag_rate, profile.jitter_s, r_time)
        m_b = _evaluate(traj, _secs(tm_ns) - lag, g, "mag", field)["m"]
        noise = white(len(tm_ns), 1.0, 1.0, r_mag) * sensor.mag_noise_uT
        mag = quantise(m_b + err.hard_iron_uT + noise, profile.mag_lsb)
        mag_stream = Stream("mag", tm_ns, mag, f"{src}:mag")
    temp_stream = None
    if scenario.with_temperature and profile.temperature_rate_hz > 0:
        tt_ns = _grid(dur, profile.temperature_rate_hz, 0.0, 0.0, r_temp)
        tt = temperature_c(_secs(tt_ns), profile, err.temp_start_c)
        tt = quantise(tt + white(len(tt_ns), 1.0, 1.0, r_temp, 1)[:, 0] * profile.temp_noise_c, profile.temp_lsb_c)
        temp_stream = Stream("temperature", tt_ns, tt, f"{src}:temperature")

    k = 1
    if truth_rate_hz is not None:
        if not (truth_rate_hz > 0 and math.isfinite(truth_rate_hz)):
            raise ImuError(f"scenario '{scenario.name}': truth_rate_hz={truth_rate_hz} must be positive")
        k = max(1, round(rate / truth_rate_hz))
    tk, tak = tg_ns[::k], ta_ns[::k]
    truth = Truth(
        gyro_bias=Stream("gyro_bias", tk, bias_g[::k], f"{src}:truth"),
        accel_bias=Stream("accel_bias", tak, bias_a[::k], f"{src}:truth"),
        attitude=Stream("attitude", tk, kin["q"][::k], f"{src}:truth"),
        position=Stream("position", tk, kin["p"][::k], f"{src}:truth"),
        velocity=Stream("velocity", tk, kin["v"][::k], f"{src}:truth"),
        rate=Stream("rate", tk, kin["rate"][::k], f"{src}:truth"),
        gyro_scale=err.gyro_scale.copy(),
        intervals=_intervals(plan, scenario, field, tg_ns, kin["s"]),
    )
    drops = _dropouts(scenario, dur, r_drop)
    if len(drops):
        truth = dataclasses.replace(truth, intervals={**truth.intervals, "dropout": drops})
    meta = Metadata(
        device=profile.name, carry_mode=scenario.mode_label, environment=scenario.environment, source=src,
        format="sim", gyro_range_rad_s=sensor.gyro_range_rad_s, accel_range_m_s2=acc_range,
        extra={
            "scenario": scenario.name, "seed": int(seed), "duration_s": dur, "rate_hz": rate,
            "mag_rate_hz": mag_rate, "modes": list(scenario.modes), "mag_lag_s": lag,
            "gyro_misalignment": err.gyro_M.ravel().tolist(), "accel_scale": err.accel_scale.tolist(),
            "accel_misalignment": err.accel_M.ravel().tolist(), "true_hard_iron_uT": err.hard_iron_uT.tolist(),
            "extra_gyro_bias_rad_s": extra.tolist(), "gravity_m_s2": g, "step_hz": plan.step_hz,
            "speed_m_s": plan.speed_m_s, "gyro_noise_density": sensor.gyro_noise_density,
            "accel_noise_density": sensor.accel_noise_density, "mag_noise_uT": sensor.mag_noise_uT,
            "field_n_uT": field.fields_uT[0].tolist() if field.environment == "outdoor" else [],
        },
    )
    gyro_stream = Stream("gyro", tg_ns, gyro, f"{src}:gyro", gsat)
    accel_stream = Stream("accel", ta_ns, accel, f"{src}:accel", asat)
    if len(drops):
        gyro_stream, accel_stream = _drop(gyro_stream, drops), _drop(accel_stream, drops)
        mag_stream = None if mag_stream is None else _drop(mag_stream, drops)
    return Recording(gyro=gyro_stream, accel=accel_stream, mag=mag_stream, temperature=temp_stream, truth=truth,
                     meta=meta)


def _dropouts(scenario: Scenario, dur: float, rng: np.random.Generator) -> pd.DataFrame:
    """Logging dropouts: ``scenario.dropouts`` windows of ``dropout_s`` in the middle 80 % of the log."""
    if scenario.dropouts == 0:
        return pd.DataFrame({START_NS: np.array([], np.int64), END_NS: np.array([], np.int64)})
    starts = np.sort(rng.uniform(0.1 * dur, 0.9 * dur - scenario.dropout_s, scenario.dropouts))
    return pd.DataFrame({START_NS: np.array([_ns(a) for a in starts], np.int64),
                         END_NS: np.array([_ns(a + scenario.dropout_s) for a in starts], np.int64)})


def _drop(stream: Stream, drops: pd.DataFrame) -> Stream:
    keep = np.ones(len(stream), bool)
    for a, b in zip(drops[START_NS], drops[END_NS]):
        keep &= ~((stream.t_ns >= a) & (stream.t_ns < b))
    sat = None if stream.saturated is None else stream.saturated[keep]
    return Stream(stream.name, stream.t_ns[keep], stream.values[keep], stream.source, sat)


def _intervals(plan: Plan, scenario: Scenario, field: MagneticField, tg_ns: np.ndarray,
               s_m: np.ndarray) -> dict[str, pd.DataFrame]:
    t_end = int(tg_ns[-1]) + 1
    qs = plan.quasi_static()
    t_start = int(tg_ns[0])
    quasi = pd.DataFrame({START_NS: np.array([max(_ns(a), t_start) for a, _ in qs], np.int64),
                          END_NS: np.array([min(_ns(b), t_end) for _, b in qs], np.int64)})
    quasi = quasi[quasi[END_NS] > quasi[START_NS]].reset_index(drop=True)
    stable = field.stable(s_m)
    standing = plan.envelope(_secs(tg_ns)).v == 0.0  # the field is constant in n while standing anywhere
    qsmf = _runs(stable | standing, tg_ns)
    trans = _runs(~stable & ~standing, tg_ns)
    bounds = [int(tg_ns[0])] + [_ns(c + plan.mode_change_s / 2) for c in plan.slot_changes] + [t_end]
    modes = pd.DataFrame({START_NS: np.array(bounds[:-1], np.int64), END_NS: np.array(bounds[1:], np.int64),
                          "mode": [s.mode for s in plan.slots]})
    changes = pd.DataFrame({START_NS: np.array([_ns(c) for c in plan.slot_changes], np.int64),
                            END_NS: np.array([_ns(c + plan.mode_change_s) for c in plan.slot_changes], np.int64)})
    return {"quasi_static": quasi, "qsmf": qsmf, "field_transition": trans, "carry_mode": modes,
            "mode_transition": changes}


def with_gyro_scale(rec: Recording, scale: np.ndarray) -> Recording:
    """A simulated ``rec`` as a gyro whose scale-factor error is ``scale`` (3,) would have recorded it (the drawn
    ``truth.gyro_scale`` replaced): the bias-free part of every gyro sample rescaled by (1 + s) / (1 + s_drawn),
    quantisation and clipping left as drawn. Many logs of *one* simulated device (the same scale on every seed),
    e.g. for device profiles (:mod:`smoother.device`). Needs the truth bias at every gyro sample (simulate without
    ``truth_rate_hz``); :class:`ImuError` otherwise."""
    tr = rec.truth
    if tr is None or tr.gyro_bias is None or tr.gyro_scale is None or len(tr.gyro_bias) < len(rec.gyro):
        raise ImuError(f"{rec.meta.source}: with_gyro_scale needs a simulated log with the truth bias at every gyro "
                       "sample (simulate without truth_rate_hz)")
    s = np.asarray(scale, dtype=np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.abs(s).max() >= 0.5:
        raise ImuError(f"with_gyro_scale: scale={scale!r} must be 3 finite scale-factor errors (e.g. 0.01 = 1 %)")
    g = rec.gyro
    b = tr.gyro_bias.interp(g.t_ns)  # (the truth's own samples: every gyro stamp, also around a dropout)
    vals = (g.values - b) * ((1.0 + s) / (1.0 + tr.gyro_scale)) + b
    return rec.replace(gyro=Stream(g.name, g.t_ns, vals, g.source, g.saturated),
                       truth=dataclasses.replace(tr, gyro_scale=s.copy()))


def simulate_scenario(name: str, seed: int = 0, duration_s: float | None = None,
                      rate_hz: float | None = None, *, truth_rate_hz: float | None = None,
                      sensor: SensorModel | None = None) -> Recording:
    """Simulate the catalogued scenario ``name`` (see :func:`imu.sim.list_scenarios`) with full truth."""
    return simulate(get_scenario(name), seed=seed, duration_s=duration_s, rate_hz=rate_hz,
                    truth_rate_hz=truth_rate_hz, sensor=sensor)
