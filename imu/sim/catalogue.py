"""The named scenario catalogue (reproducible: a log is a pure function of its name and seed).

Names: ``"{mode}-{env}"`` for the paper's protocol (mode in handheld, phoning, dangling, pocket, belt, backpack;
env in outdoor, indoor: 150 s walking in one mode ending with a 10 s still period, extra gyro biases +3, −3,
+3 deg/s), ``mixed-indoor`` / ``mixed-outdoor`` (mode changes at stops), ``tyrex-{mode}`` (Nexus 5 walks like
the tyrex recordings: a turn every 1–4 s as around a room (the path is not bounded), no still period,
±2 g clipping, mag 28 ms late).

Modifiers can be appended with ``+``: ``+nostill`` (no still period), ``+clip`` (accelerometer clips at
±19.553 m/s², ±2 g like the Nexus 5),
``+lag`` (magnetometer 28 ms late), ``+hardiron`` (residual hard-iron up to ±5 µT per axis), ``+nexus5`` /
``+ideal`` (device profile), ``+nobias`` (no extra protocol bias), ``+sway`` (0.2 deg sway while standing),
``+gaps`` (three 0.5 s logging dropouts), e.g. ``pocket-indoor+nexus5+nostill``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType

from imu.errors import ImuError
from imu.sim.carry import MODES
from imu.sim.scenario import ENVIRONMENTS, Scenario

_ENV_TURNS = {"outdoor": {"turn_deg": (20.0, 100.0), "turn_every_s": (10.0, 40.0)},
              "indoor": {"turn_deg": (80.0, 100.0), "turn_every_s": (5.0, 20.0)}}


def _protocol(mode: str, env: str) -> Scenario:
    return Scenario(
        name=f"{mode}-{env}",
        description=f"paper protocol: 150 s {mode} walk {env}s, 10 s still at the end, extra bias "
                    "+3/-3/+3 deg/s",
        modes=(mode,), environment=env, **_ENV_TURNS[env])  # type: ignore[arg-type]


def _build() -> dict[str, Scenario]:
    out: dict[str, Scenario] = {}
    for env in ENVIRONMENTS:
        for mode in MODES:
            s = _protocol(mode, env)
            out[s.name] = s
    mixed = ("handheld", "pocket", "phoning", "dangling", "backpack", "belt", "handheld")
    for env in ENVIRONMENTS:
        out[f"mixed-{env}"] = Scenario(
            name=f"mixed-{env}", description=f"300 s {env}s changing mode at stops: {' -> '.join(mixed)}; "
                                             "5 s still at start, 10 s at the end",
            modes=mixed, environment=env, duration_s=300.0, still_start_s=5.0, **_ENV_TURNS[env])  # type: ignore[arg-type]
    for mode in ("handheld", "phoning", "pocket", "dangling"):
        out[f"tyrex-{mode}"] = Scenario(
            name=f"tyrex-{mode}", description=f"like a tyrex Nexus 5 walk: 120 s {mode}, a turn every 1-4 s, no still "
                                              "period, ±2 g clipping, mag 28 ms late, no extra bias",
            modes=(mode,), environment="indoor", duration_s=120.0, device="nexus5", no_still=True,
            extra_gyro_bias_deg_s=(0.0, 0.0, 0.0), turn_deg=(60.0, 180.0), turn_every_s=(1.0, 4.0),
            speed_m_s=(0.8, 1.1), step_hz=(1.6, 1.8))
    return out


SCENARIOS: Mapping[str, Scenario] = MappingProxyType(_build())

_MODIFIERS = {
    "nostill": {"no_still": True},
    "clip": {"accel_range_m_s2": 19.553},
    "lag": {"mag_lag_s": 0.028},
    "hardiron": {"mag_hard_iron_uT": 5.0},
    "nexus5": {"device": "nexus5"},
    "ideal": {"device": "ideal"},
    "nobias": {"extra_gyro_bias_deg_s": (0.0, 0.0, 0.0)},
    "sway": {"standing_sway_deg": 0.2},
    "gaps": {"dropouts": 3},
}


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name`` (base name plus optional ``+modifier``s; see the module docstring)."""
    base, *mods = name.split("+")
    if base not in SCENARIOS:
        known = ", ".join(list(SCENARIOS)[:3])
        raise ImuError(f"unknown scenario '{base}'; see `gyroref simulate --list` (e.g. {known}, ...)")
    s = SCENARIOS[base]
    for m in mods:
        if m not in _MODIFIERS:
            raise ImuError(f"scenario '{name}': unknown modifier '+{m}'; known: {', '.join(_MODIFIERS)}")
        s = dataclasses.replace(s, **_MODIFIERS[m])  # type: ignore[arg-type]
    return dataclasses.replace(s, name=name)


#: One-line help on the modifiers (the CLI prints it under the list).
MODIFIERS_HELP = ("modifiers (append to any name, e.g. pocket-indoor+nexus5+nostill): +nostill, +clip (±2 g), "
                  "+lag (mag 28 ms late), +hardiron (±5 µT), +nexus5, +ideal (error-free), +nobias, +sway, +gaps")


def list_scenarios() -> dict[str, str]:
    """Scenario name -> one-line description (modifiers ``+nostill`` etc. apply to any of them)."""
    return {name: s.description for name, s in SCENARIOS.items()}
