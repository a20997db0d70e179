"""Straight-leg walks: ``SmootherParams.velocity_straight`` ('loosen' default: the loosened prior | 'off': no
stage-2 velocity prior where 'auto' loosens the horizontal one; measured, not the default: bench/RESULTS.md
smoother "Session 6c")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imu.sim import simulate_scenario
from smoother import SmootherParams, smooth
from smoother.errors import SmootherError


def test_velocity_straight_is_validated_and_defaults_to_loosen() -> None:
    assert SmootherParams().velocity_straight == "loosen"
    for bad in ("drop", "", "OFF"):
        with pytest.raises(SmootherError, match="velocity_straight"):
            SmootherParams(velocity_straight=bad)


def test_off_drops_the_prior_on_a_straight_walk_and_frees_its_pitch_axis() -> None:
    """handheld-indoor seed 2 (150 s, travel-direction time 7.1 s > 4.5 s): with the prior the lateral axis x is
    pulled (measured x RMS 0.0149 deg/s, rms(err/σ) 2.68); 'off' (measured 0.0074, 1.25) drops it in stage 2."""
    rec = simulate_scenario("handheld-indoor", seed=2)
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    out = {}
    for mode in ("loosen", "off"):
        ref = smooth(rec, dataclasses.replace(SmootherParams(), velocity_straight=mode))
        err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)
        out[mode] = (
            np.degrees(np.sqrt(np.mean(err**2, axis=0))),
            np.sqrt(np.mean((err / ref.sigma) ** 2, axis=0)),
            ref.diagnostics["velocity_prior_stage2"],
        )
    assert out["loosen"][2] is True and out["off"][2] is False
    assert out["loosen"][0][0] > 0.012 and out["loosen"][1][0] > 2.0
    assert out["off"][0][0] < 0.010 and out["off"][1][0] < 1.5
    assert np.all(out["off"][0] < 0.01)  # every axis within half the 0.02 deg/s target
