"""Pedestrian IMU simulator with full ground truth: ``simulate_scenario(name, seed)`` -> :class:`Recording`.

Motion
------
A walker (step 1.6–2.2 Hz, speed 0.8–1.6 m/s, turns, stops) carries the device in one of six carry modes
(:mod:`imu.sim.carry`: handheld, phoning, dangling, pocket, belt, backpack), possibly changing mode during a log.
Attitude ``R_nb(t)`` and position ``p_n(t)`` come from ONE smooth kinematic chain of analytic signals with exact
derivatives (:mod:`imu.sim.jet`, :mod:`imu.sim.trajectory`), so the true rate ``ω_b = vee(R_nbᵀ Ṙ_nb)`` and the
specific force ``f_b = R_nbᵀ (p̈_n − g_n)``, ``g_n = [0, 0, −g]`` (ENU), are exactly consistent with the true
attitude and position. Standing = the walking envelope is 0: the device is exactly still (truth interval
``quasi_static``).

Measurement model (constants drawn per seed from the device profile, :mod:`imu.sim.profiles`)
------------------------------------------------------------------------------------------------
A profile is a physical sensor (:class:`imu.sensor.SensorModel`: noise densities, bias random walks and turn-on
bounds, ranges, rates — what the estimators are given) plus the errors only the simulator draws (scale,
misalignment, temperature drift, quantisation, timing); ``simulate(..., sensor=...)`` swaps the former.

- gyro (rad/s, at gyro stamps t):  ``ω̃ = Q_g[(1 + s_g) ⊙ (M_g ω_b(t)) + b_g(t) + n_g]``, clipped at the gyro
  range (flagged in ``saturated``), with ``b_g(t) = b_g0 + rw_g(t) + k_g ⊙ (T(t) − T(0))``: initial bias
  (uniform within the profile's ±max, plus the scenario's extra bias, e.g. +3, −3, +3 deg/s), a random walk and
  a temperature-driven part following the temperature trace ``T(t)`` (°C, warming exponentially).
  ``truth.gyro_bias`` = ``b_g(t)``, ``truth.gyro_scale`` = ``s_g``, ``truth.rate`` = ``ω_b``; ``M_g`` (I + small
  off-diagonal misalignment) is in ``meta.extra['gyro_misalignment']`` (row-major 9 floats).
- accelerometer (m/s², at its own stamps): ``f̃ = clip(Q_a[(1 + s_a) ⊙ (M_a f_b) + b_a(t) + n_a], ±range)``;
  ``saturated`` where an axis reaches the range (e.g. ±2 g for the Nexus 5). ``truth.accel_bias`` = ``b_a(t)``
  at the accelerometer stamps.
- magnetometer (µT, ~50 Hz): ``m̃(t_s) = Q_m[R_nb(t)ᵀ m_n(p(t)) + h + n_m]`` with ``t = t_s − mag_lag``: the
  stamps lag the true sampling time by ``meta.extra['mag_lag_s']`` (inter-stream latency); ``h`` a constant
  hard-iron residual in b (``meta.extra['true_hard_iron_uT']``; truth, not a device estimate — so it is
  deliberately not ``mag_hard_iron_uT``, the readers' key for a device's own estimate). ``m_n``: constant
  outdoors; indoors piecewise-stable regions along the path (:mod:`imu.sim.magnetic`).
- temperature stream (°C, 1 Hz): ``T(t)`` + noise, quantised.
- ``Q[x] = lsb·round(x/lsb)``; ``n``: white noise with the profile's density × √rate (the gyro's optionally
  low-passed with unit DC gain, like a driver's DLPF: profile ``nexus5``); timestamps
  ``k/rate + phase + jitter`` (the value is sampled at the stamped time, except the mag lag).

Other truth in ``meta.extra``: ``gyro_misalignment`` (M_g row-major), ``accel_scale``, ``accel_misalignment``,
``extra_gyro_bias_rad_s``, ``field_n_uT`` (outdoor field), ``gyro_noise_density`` (rad/s/√Hz),
``accel_noise_density``, ``mag_noise_uT``, ``step_hz``, ``speed_m_s``, ``gravity_m_s2``, ``scenario``, ``seed``.

Scenarios: :mod:`imu.sim.catalogue` (``list_scenarios()``, names like ``pocket-indoor``, modifiers
``+nostill``, ``+clip``, ``+lag``, ``+hardiron``, ``+nexus5``, ``+ideal``, ``+nobias``); custom ones:
``simulate(dataclasses.replace(get_scenario(name), ...), seed)``.

Truth intervals (``truth.intervals``; int64 ns, half-open): ``quasi_static`` (standing still),
``qsmf`` (true field constant in n: standing, or walking inside a stable region — the whole log outdoors),
``field_transition`` (indoor, walking through a field change), ``carry_mode`` (column ``mode``),
``mode_transition`` (the device is being moved between modes), ``dropout`` (only with ``dropouts``: windows
where every sensor stream lost its samples; the truth streams stay complete). Times: int64 ns on a unix-epoch clock
(log start :data:`~imu.sim.simulate.T0_NS`); truth streams at the gyro stamps (``accel_bias`` at the accel
stamps).
"""

from imu.sim.carry import CARRY_MODES, MODES, CarryMode
from imu.sim.catalogue import SCENARIOS, get_scenario, list_scenarios
from imu.sim.profiles import PROFILES, DeviceProfile, get_profile, sensor_model
from imu.sim.scenario import Scenario
from imu.sim.simulate import T0_NS, simulate, simulate_scenario, with_gyro_scale

__all__ = [
    "CARRY_MODES", "MODES", "PROFILES", "SCENARIOS", "T0_NS", "CarryMode", "DeviceProfile", "Scenario",
    "get_profile", "get_scenario", "list_scenarios", "sensor_model", "simulate", "simulate_scenario",
    "with_gyro_scale",
]
