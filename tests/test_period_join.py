"""imu.detect.period_join: the one rule for when two QSMF periods hold the same magnetic field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imu.detect import QsmfParams, join_tolerance_uT, same_field
from smoother.fields import join_periods


def test_join_tolerance_floor_scatter_and_cap() -> None:
    assert join_tolerance_uT(3.0) == 3.0
    assert join_tolerance_uT(3.0, scatter_uT=1.0, scatter_k=2.0) == 3.0  # the floor wins
    assert join_tolerance_uT(3.0, scatter_uT=2.5, scatter_k=2.0) == 5.0  # twice the scatter
    assert join_tolerance_uT(3.0, scatter_uT=2.5, scatter_k=2.0, tol_max_uT=4.0) == 4.0  # capped
    assert join_tolerance_uT(3.0, scatter_uT=2.5, scatter_k=2.0, tol_max_uT=1.0) == 3.0  # cap never below floor
    assert join_tolerance_uT(3.0, scatter_uT=math.sqrt(6.25), scatter_k=1.5, tol_max_uT=math.inf) == 3.75


def test_same_field_needs_vector_and_magnitude() -> None:
    a = np.array([20.0, 0.0, -40.0])
    assert same_field(a, a + np.array([2.9, 0.0, 0.0]), 3.0)
    assert not same_field(a, a + np.array([3.0, 0.0, 0.0]), 3.0)  # strict: a difference of exactly tol is another field
    turned = np.array([0.0, 20.0, -40.0])  # same magnitude, 28 µT apart as vectors
    assert not same_field(a, turned, 3.0)
    assert same_field(a, a * 1.05, 3.0)  # 2.24 µT longer: both tests pass
    assert not same_field(a, a * 1.07, 3.0)  # 3.13 µT
    # the magnitudes may come separately (the detector compares mean reading norms)
    assert not same_field(a, a, 3.0, norm_a_uT=45.0, norm_b_uT=48.5)
    assert same_field(a, a, 3.0, norm_a_uT=45.0, norm_b_uT=47.5)


def test_join_gap_is_the_longest_gap_the_detector_closes() -> None:
    assert QsmfParams().join_gap_s == pytest.approx(2.5, abs=1e-12)
    assert QsmfParams(close_gap_s=1.0, window_s=2.0, step_window_s=0.5).join_gap_s == pytest.approx(3.5, abs=1e-12)


def test_smoother_joins_by_the_shared_rule() -> None:
    s = 1_000_000_000
    periods = [(0, 10 * s), (11 * s, 20 * s), (21 * s, 30 * s), (40 * s, 50 * s)]
    rng = np.random.default_rng(3)
    fields = np.array([[20.0, 0.0, -40.0], [21.0, 0.5, -40.5], [30.0, 0.0, -40.0], [30.5, 0.0, -40.0]])
    mp = np.repeat(np.arange(4), 50)
    m = fields[mp] + rng.normal(0.0, 0.05, (len(mp), 3))
    j = join_periods(periods, mp, m)
    # 0+1 agree (1.2 µT); 2 is 10 µT away; 3 agrees with 2 but starts 10 s after it (> join_gap_s 2.5 s)
    np.testing.assert_array_equal(j.group, [0, 0, 1, 2])
    assert j.tol_uT == 3.0 and j.n_before == 4 and j.n_after == 3
