"""The walker: a drawn plan (walk/stand timeline, carry-mode slots, turns, gait) and its smooth signals.

Every signal is a :class:`~imu.sim.jet.Jet` of time (s since the log start) built from septic smoothsteps and
sinusoids, so the trajectory has exact first and second derivatives. Standing means the walking envelope is 0:
no speed, no turning, no gait oscillation — the device is exactly still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from imu.errors import ImuError
from imu.sim.carry import ANGLE_SLOTS, CARRY_MODES
from imu.sim.jet import Jet, smoothstep

#: Duration of a walk start or stop ramp (s) and of the envelope's reach before/after the log.
RAMP_S = 1.5


@dataclass(frozen=True, eq=False)
class SlotDraw:
    """One carry-mode slot with its random draw: ``mode`` name; ``harmonics`` per angle slot:
    (amp_rad (H,), mult (H,), phase (H,)); ``wander`` per dev angle: (amp_rad (2,), freq_hz (2,), phase (2,));
    ``base_rad`` (3,) yaw/pitch/roll; ``swing_mean_rad``; ``pivot_m`` (3,); ``lever_m``; ``com_scale``; ``surge_scale``;
    ``shake`` (amp_m (S,), mult (S,), phase (S,)) vertical shakes."""

    mode: str
    harmonics: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    wander: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    base_rad: np.ndarray
    swing_mean_rad: float
    pivot_m: np.ndarray
    lever_m: float
    com_scale: float
    surge_scale: float
    shake: tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True, eq=False)
class Plan:
    """A concrete walk. Times in s since the log start; the log covers [0, duration_s].

    - ``walks`` (W, 2): walking segments [a, b] (envelope ramps up over [a, a+RAMP_S], down over [b-RAMP_S, b]).
    - ``slots``: carry-mode slots; ``slot_changes`` (K-1,) start times of the transitions between consecutive
      slots, each ``mode_change_s`` long.
    - ``turns`` (T, 3): start, duration, heading change (rad); ``heading0`` (rad, from north toward west: ENU
      rotation about up).
    - gait: ``step_hz``, cadence wobble ``cadence_amp_rad``/``cadence_hz``/``cadence_phase``; ``speed_m_s``,
      ``speed_wobble``/``speed_wobble_hz``/``speed_phase``; meander ``meander_rad``/``meander_hz``/``meander_phase``;
      centre-of-mass oscillation ``com_amp_m`` (3,) (sway x at half, surge y and bounce z at the step frequency)
      with ``com_phase`` (3,); standing sway ``sway_amp_rad`` with ``sway_hz`` / ``sway_phase`` (3, 2) per dev angle.
    """

    duration_s: float
    walks: np.ndarray
    slots: tuple[SlotDraw, ...]
    slot_changes: np.ndarray
    mode_change_s: float
    turns: np.ndarray
    heading0: float
    step_hz: float
    cadence_amp_rad: float
    cadence_hz: float
    cadence_phase: float
    speed_m_s: float
    speed_wobble: float
    speed_wobble_hz: float
    speed_phase: float
    meander_rad: float
    meander_hz: float
    meander_phase: float
    com_amp_m: np.ndarray
    com_phase: np.ndarray
    sway_amp_rad: float = 0.0
    sway_hz: np.ndarray = field(default_factory=lambda: np.zeros((3, 2)))
    sway_phase: np.ndarray = field(default_factory=lambda: np.zeros((3, 2)))

    # ---- signals ------------------------------------------------------------------------------------------
    def envelope(self, t: np.ndarray) -> Jet:
        """Walking intensity in [0, 1] (0 = standing still)."""
        t = np.asarray(t, dtype=np.float64)
        if len(self.walks) == 0:
            return Jet.const(0.0, t.shape[0])
        i = np.clip(np.searchsorted(self.walks[:, 0], t, side="right") - 1, 0, len(self.walks) - 1)
        a, b = self.walks[i, 0], self.walks[i, 1]
        return smoothstep(t, a, RAMP_S) - smoothstep(t, b - RAMP_S, RAMP_S)

    def slot_weights(self, t: np.ndarray) -> list[Jet]:
        """Blend weight of each carry-mode slot (sum 1)."""
        t = np.asarray(t, dtype=np.float64)
        n = t.shape[0]
        steps = [smoothstep(t, float(c), self.mode_change_s) for c in self.slot_changes]
        out = []
        for k in range(len(self.slots)):
            w = Jet.const(1.0, n)
            if k > 0:
                w = steps[k - 1]
            if k < len(self.slots) - 1:
                w = w - steps[k]
            out.append(w)
        return out

    def heading(self, t: np.ndarray, env: Jet) -> Jet:
        """ψ (rad): turns (non-overlapping smoothsteps) plus a slow meander while walking."""
        t = np.asarray(t, dtype=np.float64)
        n = t.shape[0]
        psi = Jet.const(self.heading0, n)
        if len(self.turns):
            starts, dur, delta = self.turns[:, 0], self.turns[:, 1], self.turns[:, 2]
            before = np.concatenate([[0.0], np.cumsum(delta)])
            i = np.searchsorted(starts, t, side="right") - 1
            ii = np.clip(i, 0, len(starts) - 1)
            active = smoothstep(t, starts[ii], dur[ii]) * np.where(i >= 0, delta[ii], 0.0)
            psi = psi + active + before[np.maximum(i, 0)] * (i >= 0)
        wob = (Jet.time(t) * (2 * math.pi * self.meander_hz) + self.meander_phase).sin() * self.meander_rad
        return psi + env * wob

    def speed(self, t: np.ndarray, env: Jet) -> Jet:
        """Walking speed (m/s)."""
        wob = (Jet.time(t) * (2 * math.pi * self.speed_wobble_hz) + self.speed_phase).sin() * self.speed_wobble
        return env * (wob + 1.0) * self.speed_m_s

    def phase(self, t: np.ndarray) -> Jet:
        """Gait phase φ (rad): one cycle per step."""
        tj = Jet.time(t)
        wob = (tj * (2 * math.pi * self.cadence_hz) + self.cadence_phase).sin() * self.cadence_amp_rad
        return tj * (2 * math.pi * self.step_hz) + wob

    def breakpoints(self) -> np.ndarray:
        """Times where the walker's speed/heading signals are not analytic (ramp and turn ends), s."""
        pts = [self.walks[:, 0], self.walks[:, 0] + RAMP_S, self.walks[:, 1] - RAMP_S, self.walks[:, 1]]
        if len(self.turns):
            pts += [self.turns[:, 0], self.turns[:, 0] + self.turns[:, 1]]
        return np.unique(np.concatenate(pts))

    def quasi_static(self) -> np.ndarray:
        """(Q, 2) true still periods [start, end] within [0, duration]: standing and no mode change."""
        moving = [(float(a), float(b)) for a, b in self.walks]
        moving += [(float(c), float(c) + self.mode_change_s) for c in self.slot_changes]
        moving.sort()
        out = []
        cur = 0.0
        for a, b in moving:
            if a > cur:
                out.append((cur, min(a, self.duration_s)))
            cur = max(cur, b)
        if cur < self.duration_s:
            out.append((cur, self.duration_s))
        return np.array([(a, b) for a, b in out if b > a], dtype=np.float64).reshape(-1, 2)


def draw_slot(mode: str, rng: np.random.Generator) -> SlotDraw:
    """Randomise one carry mode: amplitudes ×U(0.8, 1.2), random phases, base angles ± N(0, 3°)."""
    cm = CARRY_MODES[mode]
    harmonics: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for name, _axis in ANGLE_SLOTS:
        hs = cm.osc.get(name, ())
        amp = np.array([math.radians(h.amp_deg) for h in hs]) * rng.uniform(0.8, 1.2, len(hs))
        mult = np.array([h.mult for h in hs])
        harmonics[name] = (amp, mult, rng.uniform(0, 2 * math.pi, len(hs)))
    wander: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for name in ("dev_x", "dev_y", "dev_z"):
        amp = math.radians(cm.wander_deg) * rng.uniform(0.5, 1.0, 2) / math.sqrt(2.0)
        wander[name] = (amp, rng.uniform(0.05, 0.3, 2), rng.uniform(0, 2 * math.pi, 2))
    base = np.radians(np.array(cm.base_deg) + rng.normal(0.0, 3.0, 3))
    shake = (np.array([h.amp_deg * 1e-3 for h in cm.shake]) * rng.uniform(0.8, 1.2, len(cm.shake)),
             np.array([h.mult for h in cm.shake]), rng.uniform(0, 2 * math.pi, len(cm.shake)))
    return SlotDraw(mode, harmonics, wander, base, math.radians(cm.swing_mean_deg), np.array(cm.pivot_m),
                    cm.lever_m, cm.com_scale, cm.surge_scale, shake)


def _stop_times(a: float, b: float, n: int) -> np.ndarray:
    return a + (b - a) * np.arange(1, n + 1) / (n + 1)


def make_plan(modes: tuple[str, ...], duration_s: float, *, still_start_s: float, still_end_s: float,
              stops: int, stop_s: float, no_still: bool, mode_change_s: float, stop_at_s: tuple[float, ...],
              standing_sway_deg: float,
              speed_m_s: tuple[float, float], step_hz: tuple[float, float], turn_every_s: tuple[float, float],
              turn_deg: tuple[float, float], rng: np.random.Generator) -> Plan:
    """Draw a concrete walk (see :class:`Plan`) for the given timeline settings (s, m/s, Hz, deg)."""
    lead = RAMP_S + 1.0
    if no_still:
        still_start_s = still_end_s = 0.0
        stops = 0
    a0 = still_start_s if still_start_s > 0 else -lead
    b0 = duration_s - still_end_s if still_end_s > 0 else duration_s + lead
    n_changes = len(modes) - 1
    slot_changes: list[float] = []
    if b0 - a0 < 2 * RAMP_S:
        walks = np.zeros((0, 2))  # too short to walk: standing only
        slot_changes = list(_stop_times(0.0, duration_s - mode_change_s, n_changes))
    elif no_still:
        walks = np.array([[a0, b0]])
        slot_changes = list(_stop_times(max(a0, 0.0), min(b0, duration_s), n_changes) - mode_change_s / 2)
    else:
        if stop_at_s:
            centres = np.sort(np.array([c for c in stop_at_s if a0 + stop_s < c < b0 - stop_s], dtype=float))
        else:
            centres = _stop_times(max(a0, 0.0), min(b0, duration_s), stops + n_changes)
        n_stops = len(centres)
        if n_stops < n_changes:
            raise ImuError(f"{len(modes)} carry modes need at least {n_changes} stops inside the walk, got "
                           f"{n_stops} (stop_at_s={stop_at_s}); add stops or set no_still=False")
        change_idx = {min(n_stops - 1, round((k / len(modes)) * (n_stops + 1)) - 1) for k in range(1, len(modes))}
        edges = [a0]
        for j, c in enumerate(centres):
            edges += [c - stop_s / 2, c + stop_s / 2]
            if j in change_idx:
                slot_changes.append(c - mode_change_s / 2)
        edges.append(b0)
        walks = np.array(edges).reshape(-1, 2)
        walks = walks[walks[:, 1] - walks[:, 0] >= 2 * RAMP_S]
    turns = []
    for a, b in walks:
        t = a + RAMP_S + rng.uniform(*turn_every_s) / 2
        while True:
            dur = rng.uniform(2.0, 4.0)
            if t + dur > b - RAMP_S:
                break
            turns.append((t, dur, rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(*turn_deg))))
            t += dur + rng.uniform(*turn_every_s)
    v0 = rng.uniform(*speed_m_s)
    frac = (v0 - speed_m_s[0]) / max(speed_m_s[1] - speed_m_s[0], 1e-9)
    f_step = float(np.clip(step_hz[0] + frac * (step_hz[1] - step_hz[0]) + rng.normal(0, 0.08), *step_hz))
    return Plan(
        duration_s=duration_s, walks=walks,
        slots=tuple(draw_slot(m, rng) for m in modes),
        slot_changes=np.array(slot_changes, dtype=np.float64), mode_change_s=mode_change_s,
        turns=np.array(turns, dtype=np.float64).reshape(-1, 3), heading0=rng.uniform(-math.pi, math.pi),
        step_hz=f_step, cadence_amp_rad=rng.uniform(0.2, 0.6), cadence_hz=rng.uniform(0.01, 0.03),
        cadence_phase=rng.uniform(0, 2 * math.pi),
        speed_m_s=v0, speed_wobble=rng.uniform(0.02, 0.06), speed_wobble_hz=rng.uniform(0.01, 0.05),
        speed_phase=rng.uniform(0, 2 * math.pi),
        meander_rad=math.radians(rng.uniform(2.0, 6.0)), meander_hz=rng.uniform(0.02, 0.08),
        meander_phase=rng.uniform(0, 2 * math.pi),
        com_amp_m=np.array([0.03, 0.015, 0.03]) * rng.uniform(0.7, 1.3, 3),
        com_phase=rng.uniform(0, 2 * math.pi, 3),
        sway_amp_rad=math.radians(standing_sway_deg), sway_hz=rng.uniform(0.1, 0.5, (3, 2)),
        sway_phase=rng.uniform(0, 2 * math.pi, (3, 2)),
    )
