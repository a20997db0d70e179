"""Magnetic environment: the true field m_n (µT, ENU) along the walked path.

- outdoor: one constant geomagnetic field (magnitude, inclination positive down, declination east of north).
- indoor: the field is a function of the distance walked ``s`` (m): piecewise-stable regions (constant field,
  each a perturbed copy of the geomagnetic one: direction turned by up to ``max_turn_deg``, magnitude scaled)
  joined by smooth transitions (septic smoothstep over ``transition_m``), as in a steel-framed building. While
  the walker stands or walks inside one region the field in n is constant (a QSMF period); transitions are where
  it changes. (The field depends on the walker's path, not on the few decimetres the device swings.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imu.errors import ImuError
from imu.rotations import exp_so3


def geomagnetic_field(magnitude_uT: float, inclination_deg: float, declination_deg: float) -> np.ndarray:
    """ENU field vector (3,) µT; inclination positive downward (northern hemisphere), declination east."""
    inc, dec = math.radians(inclination_deg), math.radians(declination_deg)
    return magnitude_uT * np.array([math.cos(inc) * math.sin(dec), math.cos(inc) * math.cos(dec), -math.sin(inc)])


@dataclass(frozen=True)
class MagneticParams:
    """Field settings. Geomagnetic: ``magnitude_uT``, ``inclination_deg``, ``declination_deg``.

    Indoor regions: lengths uniform in ``region_m`` (m of walked path), transitions uniform in ``transition_m``,
    field direction turned by up to ``max_turn_deg`` about a random axis, magnitude scaled by a factor uniform
    in ``scale_range``.
    """

    magnitude_uT: float = 47.0
    inclination_deg: float = 60.0
    declination_deg: float = 2.0
    region_m: tuple[float, float] = (4.0, 20.0)
    transition_m: tuple[float, float] = (1.0, 3.0)
    max_turn_deg: float = 35.0
    scale_range: tuple[float, float] = (0.6, 1.5)


@dataclass(frozen=True, eq=False)
class MagneticField:
    """A drawn field: ``starts_m`` (K,) region starts in walked distance, ``stable_end_m`` (K,) where each
    region's stable part ends (the transition to the next follows), ``fields_uT`` (K, 3) ENU."""

    environment: str
    starts_m: np.ndarray
    stable_end_m: np.ndarray
    fields_uT: np.ndarray

    def at(self, s_m: np.ndarray) -> np.ndarray:
        """m_n (N, 3) µT at walked distances ``s_m`` (N,)."""
        s = np.asarray(s_m, dtype=np.float64)
        if self.environment == "outdoor" or len(self.starts_m) == 1:
            return np.broadcast_to(self.fields_uT[0], (s.shape[0], 3)).copy()
        k = np.clip(np.searchsorted(self.starts_m, s, side="right") - 1, 0, len(self.starts_m) - 1)
        kn = np.minimum(k + 1, len(self.starts_m) - 1)
        b = self.stable_end_m[k]
        width = np.maximum(self.starts_m[kn] - b, 1e-9)
        x = np.clip((s - b) / width, 0.0, 1.0)
        x = np.where(kn == k, 0.0, x)
        w = x**4 * (35.0 - 84.0 * x + 70.0 * x**2 - 20.0 * x**3)
        return self.fields_uT[k] * (1.0 - w)[:, None] + self.fields_uT[kn] * w[:, None]

    def stable(self, s_m: np.ndarray) -> np.ndarray:
        """(N,) bool: True where the field is constant in a neighbourhood of ``s_m`` (inside a stable part)."""
        s = np.asarray(s_m, dtype=np.float64)
        if self.environment == "outdoor" or len(self.starts_m) == 1:
            return np.ones(s.shape[0], bool)
        k = np.clip(np.searchsorted(self.starts_m, s, side="right") - 1, 0, len(self.starts_m) - 1)
        return (s < self.stable_end_m[k]) | (k == len(self.starts_m) - 1)


def draw_field(environment: str, path_length_m: float, params: MagneticParams,
               rng: np.random.Generator) -> MagneticField:
    """Draw the field for a walk of ``path_length_m`` metres (regions cover a bit more than that)."""
    m0 = geomagnetic_field(params.magnitude_uT, params.inclination_deg, params.declination_deg)
    if environment == "outdoor":
        return MagneticField("outdoor", np.zeros(1), np.full(1, np.inf), m0[None, :])
    if environment != "indoor":
        raise ImuError(f"unknown environment '{environment}'; use 'outdoor' or 'indoor'")
    starts, ends, fields = [], [], []
    s = -1.0  # the first region starts before the log
    while s <= path_length_m + 1.0:
        length = rng.uniform(*params.region_m)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        turn = math.radians(params.max_turn_deg) * rng.uniform(0.2, 1.0)
        f = exp_so3(axis * turn) @ m0 * rng.uniform(*params.scale_range)
        starts.append(s)
        ends.append(s + length)
        fields.append(f)
        s = s + length + rng.uniform(*params.transition_m)
    return MagneticField("indoor", np.array(starts), np.array(ends), np.array(fields))
