"""Accuracy of the reference smoother against simulated truth and real mocap-derived references.

Tolerances are what the smoother achieves with margin (full tables in bench/RESULTS.md, "Smoother"):
- simulated paper-protocol walks (160 s, seed 0, 1–3 % gyro scale error): handheld and belt outdoors meet the
  0.02 deg/s per-axis RMS target; pocket outdoors (the scale error on the turning axis made it 0.18 deg/s before
  the joint scale estimate) and backpack indoors (QSMF periods) within 0.03; the estimated scale within 0.6 % of
  the truth on every axis of the pocket walk; sigma of the right order (rms(err/σ) < 2.5 per axis, at least 75 %
  of the keyframes within 2 sigma over the axes; the pooled protocol figures are in RESULTS.md);
- real Nexus 5 walks (tyrex): mean bias within the protocol's tolerance of the mocap-derived bias per axis
  (0.25 deg/s + the walk's half-spread; ``protocol_tolerance_deg_s`` in tests/conftest.py), known misses as
  strict xfails.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from smoother_helpers import solve as _solve
from walk_helpers import known_miss

from smoother import SmootherParams, smooth
from smoother.gyro_model import SCALE_TOL, WALD_SCREEN, WALD_THRESHOLD
from smoother.inputs import Mode

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("scenario", "tol_deg"),
    [("handheld-outdoor", 0.02), ("belt-outdoor", 0.02), ("pocket-outdoor", 0.03), ("backpack-indoor", 0.03)],
)
def test_simulated_walk_bias_rms(scenario: str, tol_deg: float) -> None:
    from imu.sim import simulate_scenario

    rec = simulate_scenario(scenario, seed=0)
    ref = smooth(rec, SmootherParams())
    assert ref.status == "ok", ref.message
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)
    rms_deg = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
    assert rms_deg.max() <= tol_deg, f"{scenario}: RMS error {rms_deg} deg/s"
    if scenario == "pocket-outdoor":
        assert ref.gyro_scale is not None and rec.truth.gyro_scale is not None
        np.testing.assert_allclose(ref.gyro_scale, rec.truth.gyro_scale, atol=0.006)
    # sigma is of the right order per axis: rescaled to the residuals (sigma_unit_weight: ×0.30–0.31 on these)
    # and split-checked (factor 1 on these), so neither 3× conservative as before session 3 (coverage 1.0 on
    # every log) nor over-confident; measured rms(err/σ) 0.11–1.77 per axis, 2σ coverage 0.69–1.0 per axis,
    # pooled over the 36-log protocol 0.977 (bench/RESULTS.md, "Session 3")
    z = np.abs(err) / ref.sigma
    assert ref.diagnostics["sigma_unit_weight_factor"] < 0.5
    assert np.sqrt(np.mean(z**2, axis=0)).max() < 2.5, f"{scenario}: rms(err/σ) {np.sqrt(np.mean(z**2, axis=0))}"
    cover = np.mean(z <= 2.0, axis=0)
    assert cover.mean() >= 0.75, f"{scenario}: fraction within 2 sigma {cover}"
    # the scale loop reports whether its last correction was below the tolerance
    last = np.abs(ref.diagnostics["gyro_scale_steps"][-1]).max()
    assert ref.diagnostics["gyro_scale_converged"] == bool(last < SCALE_TOL)
    # decided from the log: no significant symmetric misalignment on these four (Wald 1–11 < 16.27): scale only
    assert ref.diagnostics["gyro_misalignment_test"]["chosen"] == "off" and ref.gyro_misalignment is None
    # the extra +3, -3, +3 deg/s of the protocol are found (the sensor's own bias is within ±2 deg/s)
    mean_deg = np.degrees(ref.bias.mean(axis=0))
    assert mean_deg[0] > 0.5 and mean_deg[1] < -0.5 and mean_deg[2] > 0.5


TUNED = ("Thibaud_Nexus5_NoDist_AR", "Thibaud_Nexus5_NoDist_Phoning", "Thibaud_Nexus5_NoDist_Texting")


# three walks the defaults were tuned on (with their diagnostics) and the four Android walks they were not tuned on
# (bench/RESULTS.md tunes on the other ten), one tolerance rule for all (the protocol_tolerance_deg_s fixture)
@pytest.mark.parametrize("seq", [
    *TUNED,  # measured max |error| 0.05 / 0.17 / 0.17 deg/s (tolerances 0.27 / 0.34 / 0.42)
    "Thibaud_Nexus5_Dist_AR",  # 0.11 (0.30)
    known_miss("Thibaud_Nexus5_Dist_BackPocket", "0.21 / 0.40 / 0.01 deg/s against a tolerance of 0.32"),
    "Thibaud_Nexus5_Dist_FrontPocket",  # 0.11 (0.31)
    known_miss("Thibaud_Nexus5_Dist_Phoning", "-0.42 / -0.14 / -0.17 deg/s against a tolerance of 0.40"),
])
def test_tyrex_walk_matches_mocap_bias(tyrex_dir: Path, protocol_tolerance_deg_s, seq: str) -> None:
    """The mean bias of a real walk within the protocol's tolerance of the mocap-derived bias on every axis; a
    walk that misses is an explicit strict xfail naming the measured miss (never a wider tolerance)."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    d = tyrex_dir / "android" / seq
    rec = read_tyrex(d)
    b_ref, _half = mocap_bias(d)
    ref = smooth(rec, SmootherParams())
    assert ref.status == "ok", ref.message
    err_deg = np.degrees(ref.bias.mean(axis=0) - b_ref)
    tol = protocol_tolerance_deg_s(seq)
    assert np.abs(err_deg).max() <= tol, f"{seq}: bias error {err_deg} deg/s vs mocap (tolerance {tol:.2f})"
    if seq not in TUNED:
        return
    # 'auto' velocity prior: walking loops in the mocap room decorrelate the direction within ~3 s (mocap
    # attitude: Phoning 1.6 s, Texting 2.0 s) -> the tight prior; the slow AR walk (0.15 m/s) measures 6.4 s
    travel = ref.diagnostics["travel_direction"]["integral_s"]
    if "AR" not in seq:
        assert travel < 4.0 and ref.diagnostics["velocity_horizontal_factor"] == 1.0, travel
    # the magnetometer lag of the Nexus 5 (~28 ms) was found and applied
    lag_ms = -ref.diagnostics["time_offsets_applied_ns"]["mag_ns"] * 1e-6
    assert 15 < lag_ms < 45


def test_gyro_misalignment_recovered_when_large() -> None:
    """A symmetric cross-axis misalignment of 2 % / −1.5 % put on top of a simulated pocket walk (whose own
    misalignment is ~0.2 %) is recovered by the symmetric model (to 0.5 %; its sigma is ~0.3 %)
    and the bias stays within the 0.03 deg/s of the walk without it. (Scale-only on the same log: RMS 0.04 /
    0.06 deg/s on x / z at 160 s, RESULTS.md "Session 2".)"""
    from imu.recording import Stream
    from imu.sim import simulate_scenario

    rec = simulate_scenario("pocket-outdoor", seed=0, duration_s=100.0)
    e_inj = np.array([[0.0, 0.02, 0.0], [0.02, 0.0, -0.015], [0.0, -0.015, 0.0]])
    m_inj = np.eye(3) + e_inj
    g = rec.gyro
    rec2 = rec.replace(gyro=Stream(g.name, g.t_ns, g.values @ m_inj.T, g.source, g.saturated))
    assert rec.truth is not None and rec.truth.gyro_bias is not None and rec.truth.gyro_scale is not None
    m_true = m_inj @ np.diag(1.0 + rec.truth.gyro_scale) @ np.reshape(rec.meta.extra["gyro_misalignment"], (3, 3))
    ref = _solve(rec2, Mode(misalignment="symmetric"))
    assert ref.status == "ok", ref.message
    mis = ref.gyro_misalignment
    assert mis is not None and mis.shape == (3, 3)
    np.testing.assert_array_equal(np.diag(mis), 0.0)
    # symmetric up to the second-order product with the scale, (1 + s_i) d_ij
    np.testing.assert_allclose(mis, mis.T, atol=1e-3)
    sym_true = 0.5 * (m_true + m_true.T)
    np.testing.assert_allclose(mis[[0, 1], [1, 2]], sym_true[[0, 1], [1, 2]], atol=0.005)
    sig = np.asarray(ref.diagnostics["gyro_misalignment_sigma"])
    assert sig.shape == (3,) and np.all((sig > 0) & (sig < 0.01))
    # the bias in the measured gyro's units: the injected matrix scales the true bias too
    err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns) @ m_inj.T
    rms_deg = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
    assert rms_deg.max() <= 0.03, f"RMS error {rms_deg} deg/s"
    assert "misalignment" in ref.describe()


def test_sigma_split_check_flags_a_model_error() -> None:
    """The split-half check: on a consistent simulated walk the two halves agree within their sigmas (factor
    near 1); a 0.5 deg/s gyro-bias step in the middle (which the bias random walk cannot follow) makes them
    disagree by many sigmas and the sigma is inflated by that factor."""
    from imu.recording import Stream
    from imu.sim import simulate_scenario

    p = SmootherParams()
    rec = simulate_scenario("handheld-outdoor", seed=0, duration_s=80.0)
    ref = smooth(rec, p)
    info = ref.diagnostics["sigma_split"]
    assert info["applied"] and ref.status == "ok"
    assert info["factor"] == max(1.0, float(np.sqrt(np.mean(np.square(info["z"])))))
    assert info["factor"] < 2.0, info
    g = rec.gyro
    step = np.where((g.t_ns > (rec.t0_ns + rec.t1_ns) // 2)[:, None], np.radians([0.5, 0.0, 0.0]), 0.0)
    ref_step = smooth(rec.replace(gyro=Stream(g.name, g.t_ns, g.values + step, g.source, g.saturated)), p)
    info_s = ref_step.diagnostics["sigma_split"]
    assert info_s["applied"] and info_s["factor"] > 3.0, info_s
    assert abs(info_s["z"][0]) > 5.0  # the x axis carries the step
    # too short to split: nothing applied, sigma untouched
    short = smooth(rec.slice(rec.t0_ns, rec.t0_ns + int(50e9)), p)
    assert short.diagnostics["sigma_split"]["applied"] is False


def test_auto_horizontal_velocity_prior_follows_the_walk(monkeypatch: pytest.MonkeyPatch) -> None:
    """The zero-mean velocity prior pulls the walking velocity of long straight legs toward 0 (the measured cause
    of the backpack-indoor x miss, bench/RESULTS.md "Session 2, round 2"). The smoother measures the
    travel-direction correlation time T from the stage-1 attitude (9.6 s on this walk; from the truth attitude
    9.9 s, the truth velocity's 9.1 s; the tyrex mocap-room walks 1.4–2.7 s) and above 4.5 s loosens
    the horizontal sigma (and the displacement bounds) by √(2 T f_kf) (≈ 6.2 at 2 Hz keyframes): RMS x 0.023
    → 0.005 deg/s on seed 0 (bench/RESULTS.md "Session 3")."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("backpack-indoor", seed=0)
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    rms = {}
    params = SmootherParams()
    for label in ("auto", "tight"):
        if label == "tight":  # no walk counts as straight: the horizontal prior stays tight
            monkeypatch.setattr("smoother.pedestrian.STRAIGHT_WALK_THRESHOLD_S", float("inf"))
        ref = smooth(rec, params)
        assert ref.status == "ok", ref.message
        err = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)
        rms[label] = np.degrees(np.sqrt(np.mean(err**2, axis=0)))
        travel = ref.diagnostics["travel_direction"]
        assert travel["status"] == "ok" and 7.0 < travel["integral_s"] < 20.0, travel
        # auto: the independent-draw equivalent √(2 T f_kf) of a velocity correlated over T (≈ 4.4 here at 1 Hz)
        want = np.sqrt(2.0 * travel["integral_s"] * params.keyframe_hz) if label == "auto" else 1.0
        assert ref.diagnostics["velocity_horizontal_factor"] == pytest.approx(want, rel=1e-12)
    assert rms["auto"].max() <= 0.015, f"auto: RMS error {rms['auto']} deg/s"
    # the tight prior misses the bar auto meets (x 0.0176 at the default 1 Hz keyframes, 0.023 at 2 Hz)
    assert rms["tight"][0] > 0.015, f"the tight prior no longer pulls here: {rms['tight']} deg/s (test is moot)"


def test_auto_misalignment_taken_where_it_is_in_the_log() -> None:
    """The misalignment model decided from simulated dangling-outdoor 0, whose simulated gyro misalignment (~0.6 %
    xy at ~3 rad/s swings) is the measured cause of its scale-only miss (bench/RESULTS.md "Session 2, round 2"):
    the Wald statistic of the symmetric terms is far above χ²₃(0.999) and stays so after the split-half
    deflation (~199 → ~34, bench/RESULTS.md "Session 3b"), the symmetric solution is kept and meets 0.01 deg/s
    on every axis, while the unchosen scale-only one misses 0.02 (the test fails if the choice stops
    mattering)."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("dangling-outdoor", seed=0)
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    ref = smooth(rec, SmootherParams())
    assert ref.status == "ok", ref.message
    t = ref.diagnostics["gyro_misalignment_test"]
    assert t["chosen"] == "symmetric", t
    assert t["wald"] >= t["statistic"] > WALD_THRESHOLD and t["split_factor"] >= 1.0
    assert ref.gyro_misalignment is not None
    tb = rec.truth.gyro_bias.interp(ref.t_ns)
    rms = np.degrees(np.sqrt(np.mean((ref.bias - tb) ** 2, axis=0)))
    rms_off = np.degrees(np.sqrt(np.mean((np.asarray(t["unchosen_bias_rad_s"]) - tb) ** 2, axis=0)))
    assert rms.max() <= 0.01, f"auto (symmetric): RMS error {rms} deg/s"
    assert rms_off.max() >= 0.02, f"scale-only no longer misses here: {rms_off} deg/s (test is moot)"


def test_auto_misalignment_refused_where_it_soaks_up_other_errors(tyrex_dir: Path) -> None:
    """On the magnetically disturbed tyrex Dist_Swinging walk the symmetric terms are significant by the
    model's own sigmas (Wald ~45 > 16.27), but the split halves show the model over-confident by f ~6 (2.6 with
    the second field join): the deflated statistic (~1; ~7) keeps the scale-only solution,
    within 0.3 deg/s of the mocap bias; the symmetric one gives x −0.30 (bench/RESULTS.md "Session 2",
    "Session 3b", "Session 5")."""
    from imu.io import read_tyrex
    from imu.io.tyrex import mocap_bias

    d = tyrex_dir / "android" / "Thibaud_Nexus5_Dist_Swinging"
    rec = read_tyrex(d)
    b_ref, _half = mocap_bias(d)
    ref = smooth(rec, SmootherParams())
    assert ref.status == "ok", ref.message
    t = ref.diagnostics["gyro_misalignment_test"]
    assert t["wald"] > WALD_THRESHOLD, t  # the statistic alone would take it
    assert t["split_factor"] > 2.0 and t["statistic"] < WALD_THRESHOLD and t["chosen"] == "off", t
    err_deg = np.degrees(ref.bias.mean(axis=0) - b_ref)
    assert np.abs(err_deg).max() <= 0.3, f"bias error {err_deg} deg/s vs mocap"


def test_gyro_matrix_outer_loop_converges_in_few_solves() -> None:
    """With the magnetometer readings' rotations coupled to B(i) and S(0), the linearised model of each outer
    solve carries δ's whole first-order effect, so the symmetric outer loop on simulated dangling-outdoor 0
    converges like Newton's method (each δ step a tiny fraction of the previous one) and stops within three
    solves (uncoupled it was a linear fixed-point iteration, each step ~half the previous one: bench/RESULTS.md
    "Session 4")."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("dangling-outdoor", seed=0)
    ref = _solve(rec, Mode(misalignment="symmetric"))
    assert ref.status == "ok", ref.message
    s = np.abs(np.asarray(ref.diagnostics["gyro_scale_steps"])).max(axis=1)  # measured: 2.2 %, 0.12 %, 0.0009 %
    assert len(s) <= 3 and (len(s) < 3 or s[2] < 0.05 * s[1]), f"coupled steps {s}"
    assert len(s) >= 2 and s[1] < 0.1 * s[0], f"coupled steps {s}"


def test_misalignment_screen_keeps_the_decision_and_the_result(monkeypatch: pytest.MonkeyPatch) -> None:
    """The one-step screen (``WALD_SCREEN``): on simulated pocket-outdoor 0 one full Gauss–Newton step of the symmetric
    model from the scale-only solution gives a Wald statistic well below the threshold (measured 5.6; the loop's
    converged W is 5.9), so the scale-only model is kept without the symmetric loop — bit for bit the scale-only
    model's result — and the loop (screen 0) reaches the same decision."""
    from imu.sim import simulate_scenario

    rec = simulate_scenario("pocket-outdoor", seed=0)
    screened = _solve(rec, Mode())
    t = screened.diagnostics["gyro_misalignment_test"]
    assert t["chosen"] == "off" and "one-step" in t["reason"], t
    assert t["wald_one_step"] < WALD_SCREEN * WALD_THRESHOLD
    off = _solve(rec, Mode(misalignment="off"))
    np.testing.assert_array_equal(screened.bias, off.bias)
    np.testing.assert_array_equal(screened.sigma, off.sigma)
    monkeypatch.setattr("smoother.gyro_model.WALD_SCREEN", 0.0)
    looped = _solve(rec, Mode())
    tl = looped.diagnostics["gyro_misalignment_test"]
    assert tl["chosen"] == "off" and tl["wald"] < WALD_THRESHOLD, tl
    assert 0.5 * tl["wald"] < t["wald_one_step"] < 2.0 * tl["wald"], (t["wald_one_step"], tl["wald"])
