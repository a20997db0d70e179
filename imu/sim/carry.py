"""Carry modes: where the device sits on the walker and how it moves with the gait.

The device pose is one kinematic chain (see :mod:`imu.sim.trajectory`)::

    p_n = p_walker(t) + R_z(ψ) [pivot + com_osc(t)] + R_z(ψ) R_z(yaw) R_x(swing) R_y(tilt) [0, 0, -lever]
    R_nb = R_z(ψ) · R_z(torso_yaw) R_x(swing) R_y(tilt) · R_z(base_yaw) R_x(base_pitch) R_y(base_roll)
           · R_x(dev_x) R_y(dev_y) R_z(dev_z)

The walker frame w has x to the walker's right, y forward, z up; ψ is the heading (rotation about up from north).
``torso_yaw``, ``swing`` (about the walker's lateral axis: arm or thigh pendulum) and ``tilt`` (lateral roll)
are gait oscillations in the walker frame; ``base_*`` is how the device is held (Z-X-Y Euler angles, deg);
``dev_*`` are small device-frame oscillations (hand bounce) and slow wander. Every oscillation is scaled by the
walking envelope, so a standing walker holds the device perfectly still.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

#: The angle slots of the chain, in order, with their rotation axis.
ANGLE_SLOTS: tuple[tuple[str, str], ...] = (
    ("torso_yaw", "z"), ("swing", "x"), ("tilt", "y"), ("dev_x", "x"), ("dev_y", "y"), ("dev_z", "z"),
)


@dataclass(frozen=True)
class Harmonic:
    """One gait oscillation: ``amp_deg`` at ``mult`` × the step frequency (0.5 = stride, arm/leg swing)."""

    amp_deg: float
    mult: float


@dataclass(frozen=True)
class CarryMode:
    """Device placement and gait-driven motion of one carry mode (angles deg, lengths m).

    - ``pivot_m``: where the carrier point (hand, shoulder, hip, ear, back) is relative to the walker's centre
      of mass, walker frame (x right, y forward, z up).
    - ``lever_m``: pendulum length from the pivot to the device (arm for dangling, thigh for pocket), along -z of
      the swung frame.
    - ``swing_mean_deg``: mean pendulum angle; ``base_deg``: (yaw, pitch, roll) of the device in the carrier frame.
    - ``osc``: per angle slot (see :data:`ANGLE_SLOTS`) a tuple of :class:`Harmonic`.
    - ``wander_deg``: slow (0.05-0.3 Hz) random wander amplitude of each ``dev_*`` angle while walking.
    - ``com_scale``: scale of the centre-of-mass bounce/sway/surge felt by the device (1 = the walker's);
      ``surge_scale``: a further factor on the forward surge alone.
    - ``shake``: small vertical translations of the device (:class:`Harmonic` with ``amp_deg`` read as mm),
      e.g. typing taps.
    """

    name: str
    description: str
    pivot_m: tuple[float, float, float]
    lever_m: float
    swing_mean_deg: float
    base_deg: tuple[float, float, float]
    osc: Mapping[str, tuple[Harmonic, ...]] = field(default_factory=dict)
    wander_deg: float = 0.0
    com_scale: float = 1.0
    surge_scale: float = 1.0
    shake: tuple[Harmonic, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "osc", MappingProxyType(dict(self.osc)))


H = Harmonic

#: The six carry modes of the paper's protocol.
CARRY_MODES: Mapping[str, CarryMode] = MappingProxyType({
    "handheld": CarryMode(
        "handheld", "held in front, reading/texting (screen up, top forward, ~10 deg tilt; typing taps)",
        pivot_m=(0.15, 0.30, 0.25), lever_m=0.0, swing_mean_deg=0.0, base_deg=(0.0, 10.0, 2.0),
        osc={"torso_yaw": (H(4.0, 0.5),), "swing": (H(0.8, 1.0),), "tilt": (H(1.5, 0.5),),
             "dev_x": (H(0.6, 1.0), H(0.5, 2.5)), "dev_y": (H(0.3, 1.0),)},
        wander_deg=2.0, com_scale=0.25, surge_scale=2.5, shake=(H(1.6, 2.5),)),
    "phoning": CarryMode(
        "phoning", "at the ear (screen facing the head, top up and back)",
        pivot_m=(0.10, 0.05, 0.60), lever_m=0.0, swing_mean_deg=0.0, base_deg=(17.5, 39.0, -116.5),
        osc={"torso_yaw": (H(4.0, 0.5),), "swing": (H(2.0, 1.0),), "tilt": (H(8.0, 0.5),),
             "dev_x": (H(2.5, 1.0),), "dev_z": (H(3.0, 1.0),)},
        wander_deg=3.0, com_scale=1.0),
    "dangling": CarryMode(
        "dangling", "in the hand of a swinging arm (arm pendulum at half the step frequency)",
        pivot_m=(0.20, 0.0, 0.45), lever_m=0.5, swing_mean_deg=25.0, base_deg=(-30.0, -31.0, 91.0),
        osc={"torso_yaw": (H(5.0, 0.5),), "swing": (H(24.0, 0.5), H(3.0, 1.0)), "tilt": (H(6.0, 0.5),),
             "dev_y": (H(8.0, 0.5),), "dev_x": (H(10.0, 0.5),)},
        wander_deg=2.0, com_scale=0.6),
    "pocket": CarryMode(
        "pocket", "front trouser pocket (top up, tilted, screen to the thigh; thigh swing)",
        pivot_m=(0.12, 0.05, -0.05), lever_m=0.45, swing_mean_deg=8.0, base_deg=(141.0, 60.0, -85.0),
        osc={"torso_yaw": (H(12.0, 0.5),), "swing": (H(17.0, 0.5), H(3.0, 1.0)), "tilt": (H(5.0, 0.5),),
             "dev_y": (H(3.0, 1.0),)},
        wander_deg=0.5, com_scale=1.5),
    "belt": CarryMode(
        "belt", "clipped on the belt at the right hip (upright, screen outward)",
        pivot_m=(0.17, 0.0, -0.05), lever_m=0.0, swing_mean_deg=0.0, base_deg=(90.0, 90.0, 0.0),
        osc={"torso_yaw": (H(5.0, 0.5),), "swing": (H(2.0, 1.0),), "tilt": (H(4.0, 0.5),),
             "dev_x": (H(0.5, 2.0),)},
        wander_deg=0.3, com_scale=1.0),
    "backpack": CarryMode(
        "backpack", "upright in a backpack (screen backward)",
        pivot_m=(0.0, -0.20, 0.40), lever_m=0.0, swing_mean_deg=0.0, base_deg=(0.0, 90.0, 0.0),
        osc={"torso_yaw": (H(3.0, 0.5),), "swing": (H(2.0, 1.0),), "tilt": (H(2.5, 0.5),),
             "dev_x": (H(1.5, 1.0),), "dev_z": (H(1.0, 0.5),)},
        wander_deg=0.5, com_scale=1.1),
})

MODES: tuple[str, ...] = tuple(CARRY_MODES)
