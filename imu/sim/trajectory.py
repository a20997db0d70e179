"""One smooth trajectory of the device: attitude, body rate, position, velocity, acceleration — exactly consistent.

The device pose is the kinematic chain documented in :mod:`imu.sim.carry`, built with jets
(:mod:`imu.sim.jet`), so ``omega_b`` is exactly vee(R_nbᵀ dR_nb/dt) and ``a_n`` exactly d²p_n/dt². The walker's
horizontal position is the integral of its (analytic) velocity, computed with 4-point Gauss–Legendre quadrature
between knots that include every non-analytic point (ramp and turn ends): accurate to ~1e-12 m (checked
against 6 points).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from imu.sim.carry import ANGLE_SLOTS
from imu.sim.jet import Jet, RotJet, VecJet
from imu.sim.motion import RAMP_S, Plan, SlotDraw

_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
_KNOT_STEP_S = 0.1
#: The trajectory is defined on [-MARGIN_S, duration + MARGIN_S] (s).
MARGIN_S = RAMP_S + 2.0


@dataclass(frozen=True, eq=False)
class Kinematics:
    """The device at N times: ``R_nb`` (N, 3, 3), ``omega_b`` (N, 3) rad/s, ``p_n`` (N, 3) m, ``v_n`` (N, 3)
    m/s, ``a_n`` (N, 3) m/s² (ENU, gravity not included), ``s_m`` (N,) distance walked by the walker (m)."""

    R_nb: np.ndarray
    omega_b: np.ndarray
    p_n: np.ndarray
    v_n: np.ndarray
    a_n: np.ndarray
    s_m: np.ndarray

    def specific_force(self, gravity_m_s2: float) -> np.ndarray:
        """f_b = R_nbᵀ (a_n − g_n), g_n = [0, 0, −g] (N, 3) m/s²."""
        f_n = self.a_n + np.array([0.0, 0.0, gravity_m_s2])
        return np.einsum("nji,nj->ni", self.R_nb, f_n)


def _base_angle(slot: SlotDraw, k: int, n: int) -> Jet:
    return Jet.const(float(slot.base_rad[k]), n)


def base_matrix(base_rad: np.ndarray) -> np.ndarray:
    """R_z(yaw) R_x(pitch) R_y(roll) (3, 3) of a carry mode's holding angles (rad)."""
    one = RotJet.identity(1)
    for k, axis in enumerate(("z", "x", "y")):
        one = one.rotate(axis, Jet.const(float(base_rad[k]), 1))
    return one.R[0]


class Trajectory:
    """Evaluate a :class:`~imu.sim.motion.Plan` at any times (s since the log start) in its domain."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        t0, t1 = -MARGIN_S, plan.duration_s + MARGIN_S
        bp = plan.breakpoints()
        knots = np.unique(np.concatenate([np.arange(t0, t1 + _KNOT_STEP_S, _KNOT_STEP_S), bp[(bp > t0) & (bp < t1)]]))
        self._knots = knots
        h = np.diff(knots)
        nodes = knots[:-1, None] + (h[:, None] * (_GL_X[None, :] + 1.0) / 2.0)
        vals = self._walker_rates(nodes.ravel()).reshape(len(h), len(_GL_W), 3)
        seg = np.einsum("kqc,q->kc", vals, _GL_W) * (h[:, None] / 2.0)
        cum = np.vstack([np.zeros((1, 3)), np.cumsum(seg, axis=0)])
        self._cum = cum
        self._cum = cum - self._integral(np.zeros(1))[0]  # walker at the origin, s = 0 at t = 0

    def _walker_rates(self, t: np.ndarray) -> np.ndarray:
        """(N, 3): east velocity, north velocity, speed (m/s) of the walker."""
        env = self.plan.envelope(t)
        psi = self.plan.heading(t, env)
        v = self.plan.speed(t, env)
        return np.column_stack([-v.v * np.sin(psi.v), v.v * np.cos(psi.v), v.v])

    def _integral(self, t: np.ndarray) -> np.ndarray:
        """(N, 3): walker east, north position and distance walked at ``t`` (relative to the first knot)."""
        k = np.clip(np.searchsorted(self._knots, t, side="right") - 1, 0, len(self._knots) - 2)
        tk = self._knots[k]
        h = t - tk
        nodes = tk[:, None] + h[:, None] * (_GL_X[None, :] + 1.0) / 2.0
        vals = self._walker_rates(nodes.ravel()).reshape(len(t), len(_GL_W), 3)
        return self._cum[k] + np.einsum("nqc,q->nc", vals, _GL_W) * (h[:, None] / 2.0)

    def evaluate(self, t: np.ndarray) -> Kinematics:
        """Kinematics at times ``t`` (N,) s; the caller keeps ``t`` inside [-MARGIN_S, duration + MARGIN_S]."""
        t = np.asarray(t, dtype=np.float64)
        if len(self.plan.slots) == 1:
            return self._evaluate(t, [0])
        # evaluate each sample with only the carry-mode slots active there (weights of the others are 0)
        weights = self.plan.slot_weights(t)
        active = np.column_stack([(w.v != 0) | (w.d != 0) | (w.dd != 0) for w in weights])
        key = active @ (1 << np.arange(active.shape[1]))
        out = {name: np.empty((len(t), *shape)) for name, shape in
               (("R_nb", (3, 3)), ("omega_b", (3,)), ("p_n", (3,)), ("v_n", (3,)), ("a_n", (3,)), ("s_m", ()))}
        for k in np.unique(key):
            sel = key == k
            part = self._evaluate(t[sel], [i for i in range(active.shape[1]) if (int(k) >> i) & 1])
            for name, arr in out.items():
                arr[sel] = getattr(part, name)
        return Kinematics(**out)

    def _evaluate(self, t: np.ndarray, slot_idx: list[int]) -> Kinematics:
        plan = self.plan
        n = t.shape[0]
        env = plan.envelope(t)
        psi = plan.heading(t, env)
        speed = plan.speed(t, env)
        phi = plan.phase(t)
        all_w = plan.slot_weights(t)
        weights = [all_w[i] for i in slot_idx]
        slots = [plan.slots[i] for i in slot_idx]
        tj = Jet.time(t)

        # walker position (value by quadrature, derivatives analytic)
        vx, vy = speed * (-psi.sin()), speed * psi.cos()
        integ = self._integral(t)
        zero = np.zeros(n)
        p = VecJet(np.column_stack([integ[:, 0], integ[:, 1], zero]),
                   np.column_stack([vx.v, vy.v, zero]), np.column_stack([vx.d, vy.d, zero]))

        def blend(fn: Callable[[SlotDraw], Jet]) -> Jet:  # Σ_slots w_k · fn(slot)
            acc: Jet | None = None
            for w, slot in zip(weights, slots):
                term = fn(slot)
                term = term * w if len(slots) > 1 else term
                acc = term if acc is None else acc + term
            assert acc is not None  # at least one slot is active at every sample
            return acc

        def gait_angle(name: str) -> Jet:
            def fn(slot: SlotDraw) -> Jet:
                amp, mult, ph = slot.harmonics[name]
                out = Jet.const(slot.swing_mean_rad if name == "swing" else 0.0, n)
                osc = Jet.const(0.0, n)
                for a, m, p0 in zip(amp, mult, ph):
                    osc = osc + (phi * m + p0).sin() * a
                if name in slot.wander:
                    wa, wf, wp = slot.wander[name]
                    for a, f, p0 in zip(wa, wf, wp):
                        osc = osc + (tj * (2 * math.pi * f) + p0).sin() * a
                return out + env * osc
            return blend(fn)

        # centre-of-mass oscillation + pivot, in the walker frame
        ca, cp = plan.com_amp_m, plan.com_phase
        sway = (phi * 0.5 + cp[0]).sin() * ca[0]
        surge = (phi + cp[1]).sin() * ca[1]
        bounce = (phi + cp[2]).sin() * ca[2]
        com_scale = blend(lambda s: Jet.const(s.com_scale, n))

        def shake(slot: SlotDraw) -> Jet:
            out = Jet.const(0.0, n)
            for a, m, p0 in zip(*slot.shake):
                out = out + (phi * m + p0).sin() * a
            return out

        bounce = bounce * com_scale + blend(shake)
        offset = VecJet.stack(blend(lambda s: Jet.const(s.pivot_m[0], n)) + env * com_scale * sway,
                              blend(lambda s: Jet.const(s.pivot_m[1], n))
                              + env * blend(lambda s: Jet.const(s.com_scale * s.surge_scale, n)) * surge,
                              blend(lambda s: Jet.const(s.pivot_m[2], n)) + env * bounce)

        R_psi = RotJet.elementary("z", psi)
        p = p + R_psi.apply(offset)
        angles = {name: gait_angle(name) for name, _ in ANGLE_SLOTS}
        if plan.sway_amp_rad > 0:  # slow sway while standing (fades in as the walk stops)
            still = 1.0 - env
            for i, name in enumerate(("dev_x", "dev_y", "dev_z")):
                sway = Jet.const(0.0, n)
                for f, p0 in zip(plan.sway_hz[i], plan.sway_phase[i]):
                    sway = sway + (tj * (2 * math.pi * f) + p0).sin() * (plan.sway_amp_rad / math.sqrt(2.0))
                angles[name] = angles[name] + still * sway
        R = R_psi
        for name, axis in ANGLE_SLOTS[:3]:
            R = R.rotate(axis, angles[name])
        lever = blend(lambda s: Jet.const(s.lever_m, n))
        p = p + R.apply(VecJet.stack(Jet.const(0.0, n), Jet.const(0.0, n), -lever))
        if len(slots) == 1:  # constant holding orientation: one matrix product
            R = R.times_const(base_matrix(slots[0].base_rad))
        else:
            for k, axis in enumerate(("z", "x", "y")):
                R = R.rotate(axis, blend(functools.partial(_base_angle, k=k, n=n)))
        for name, axis in ANGLE_SLOTS[3:]:
            R = R.rotate(axis, angles[name])
        return Kinematics(R.R, R.body_rate(), p.v, p.d, p.dd, integ[:, 2])
