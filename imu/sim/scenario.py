"""The :class:`Scenario`: what one simulated log is (modes × environment × duration × device × options)."""

from __future__ import annotations

from dataclasses import dataclass, field

from imu.errors import ImuError
from imu.sim.carry import CARRY_MODES
from imu.sim.magnetic import MagneticParams

ENVIRONMENTS = ("outdoor", "indoor")


@dataclass(frozen=True)
class Scenario:
    """A named, reproducible simulation recipe (the log is a pure function of it and the seed).

    - ``modes``: carry modes in order; with several, the walk is split evenly and each change happens during a
      stop of ``stop_s`` (transition ``mode_change_s`` long, in the middle of the stop).
    - ``environment``: 'outdoor' (constant field) or 'indoor' (piecewise-stable field, see
      :mod:`imu.sim.magnetic`); ``magnetic``: its parameters.
    - ``duration_s`` (s), ``device`` (profile name, :mod:`imu.sim.profiles`), ``rate_hz`` (None: the
      profile's IMU rate).
    - ``still_start_s`` / ``still_end_s``: standing periods at the start/end (quasi-static; 0 for none);
      ``stops``: extra standing stops of ``stop_s`` during the walk, evenly spaced, or centred at
      ``stop_at_s`` (s from the start) when given; ``no_still``: no still period at all
      (overrides the three, like the tyrex walks).
    - ``extra_gyro_bias_deg_s``: added to the drawn bias (the paper's +3, −3, +3 deg/s); part of the truth.
    - ``speed_m_s`` / ``step_hz``: ranges the walker's speed and cadence are drawn from;
      ``turn_every_s``: range of the gap between turns; ``turn_deg``: range of |heading change| per turn.
    - Overrides of the device profile when not None: ``accel_range_m_s2`` (clipping, e.g. 19.553 = ±2 g on the Nexus 5),
      ``mag_lag_s``, ``mag_hard_iron_uT`` (residual hard-iron, uniform in ±, constant in b).
    - ``standing_sway_deg``: amplitude of a slow (0.1–0.5 Hz) sway of the device while the walker stands (0:
      exactly still; with sway the ``quasi_static`` truth periods are "standing", rate small but not 0).
    - ``dropouts``: number of logging dropouts of ``dropout_s`` each (every sensor stream loses the samples in
      the window; truth streams stay complete; truth interval ``dropout``).
    - ``gravity_m_s2``: local gravity magnitude; ``with_mag`` / ``with_temperature``: include those streams.
    """

    name: str
    description: str
    modes: tuple[str, ...] = ("handheld",)
    environment: str = "outdoor"
    duration_s: float = 150.0
    device: str = "phone"
    rate_hz: float | None = None
    still_start_s: float = 0.0
    still_end_s: float = 10.0
    stops: int = 0
    stop_s: float = 6.0
    stop_at_s: tuple[float, ...] = ()
    no_still: bool = False
    mode_change_s: float = 3.0
    extra_gyro_bias_deg_s: tuple[float, float, float] = (3.0, -3.0, 3.0)
    speed_m_s: tuple[float, float] = (0.8, 1.6)
    step_hz: tuple[float, float] = (1.6, 2.2)
    turn_every_s: tuple[float, float] = (8.0, 30.0)
    turn_deg: tuple[float, float] = (30.0, 120.0)
    accel_range_m_s2: float | None = None
    mag_lag_s: float | None = None
    mag_hard_iron_uT: float | None = None
    magnetic: MagneticParams = field(default_factory=MagneticParams)
    standing_sway_deg: float = 0.0
    dropouts: int = 0
    dropout_s: float = 0.5
    gravity_m_s2: float = 9.80665
    with_mag: bool = True
    with_temperature: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "modes", tuple(self.modes))
        if not self.modes:
            raise ImuError(f"scenario '{self.name}': give at least one carry mode")
        for m in self.modes:
            if m not in CARRY_MODES:
                raise ImuError(f"scenario '{self.name}': unknown carry mode '{m}'; known: {', '.join(CARRY_MODES)}")
        if self.environment not in ENVIRONMENTS:
            raise ImuError(f"scenario '{self.name}': environment '{self.environment}' not in {ENVIRONMENTS}")
        if not self.duration_s > 0:
            raise ImuError(f"scenario '{self.name}': duration_s={self.duration_s} must be > 0")
        if self.dropouts < 0 or not self.dropout_s > 0 or self.standing_sway_deg < 0:
            raise ImuError(f"scenario '{self.name}': dropouts={self.dropouts}, dropout_s={self.dropout_s} and "
                           f"standing_sway_deg={self.standing_sway_deg} must be >= 0 (dropout_s > 0)")
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise ImuError(f"scenario '{self.name}': rate_hz={self.rate_hz} must be > 0")

    @property
    def mode_label(self) -> str:
        """``meta.carry_mode``: the mode, or 'mixed' when the log changes mode."""
        return self.modes[0] if len(set(self.modes)) == 1 else "mixed"
