"""The scenario catalogue, the Recording contract of simulated logs, errors and the `simulate` command."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imu import ImuError, Recording
from imu.columns import END_NS, START_NS
from imu.sim import MODES, get_scenario, list_scenarios, simulate, simulate_scenario

PROTOCOL = [f"{m}-{e}" for m in MODES for e in ("outdoor", "indoor")]


def test_catalogue_has_the_paper_protocol() -> None:
    names = list_scenarios()
    assert set(PROTOCOL) <= set(names) and {"mixed-indoor", "mixed-outdoor"} <= set(names)
    assert all(isinstance(d, str) and d for d in names.values())
    s = get_scenario("pocket-indoor")
    assert s.modes == ("pocket",) and s.environment == "indoor" and s.extra_gyro_bias_deg_s == (3.0, -3.0, 3.0)
    assert 120.0 <= s.duration_s <= 180.0 and s.still_end_s > 0


@pytest.mark.parametrize("name", PROTOCOL)
def test_every_protocol_scenario_gives_a_full_recording(name: str) -> None:
    rec = simulate_scenario(name, seed=7, duration_s=24.0, rate_hz=50.0)
    assert isinstance(rec, Recording)
    mode, env = name.split("-")
    m = rec.meta
    assert (m.carry_mode, m.environment, m.format, m.device) == (mode, env, "sim", "phone")
    assert m.source == f"sim:{name}:seed=7"
    assert np.isfinite(m.gyro_range_rad_s) and np.isfinite(m.accel_range_m_s2)
    assert abs(rec.gyro.rate_hz - 50.0) < 0.5 and abs(rec.mag.rate_hz - 50.0) < 0.5
    assert rec.temperature is not None and rec.duration_s == pytest.approx(24.0, abs=0.05)
    tr = rec.truth
    for s in (tr.gyro_bias, tr.attitude, tr.position, tr.velocity, tr.rate):
        np.testing.assert_array_equal(s.t_ns, rec.gyro.t_ns)
    np.testing.assert_array_equal(tr.accel_bias.t_ns, rec.accel.t_ns)
    np.testing.assert_allclose(np.linalg.norm(tr.attitude.values, axis=1), 1.0, atol=1e-12)
    assert tr.gyro_scale.shape == (3,)
    for key in ("quasi_static", "qsmf", "carry_mode", "field_transition", "mode_transition"):
        df = tr.intervals[key]
        assert list(df.columns[:2]) == [START_NS, END_NS] and df[START_NS].dtype == np.int64
        assert (df[END_NS] > df[START_NS]).all()
    assert list(tr.intervals["carry_mode"]["mode"]) == [mode]
    assert len(tr.intervals["quasi_static"]) == 1  # the final still period
    assert (len(tr.intervals["field_transition"]) > 0) == (env == "indoor") or rec.duration_s < 30


def test_reproducible_and_seed_dependent() -> None:
    a = simulate_scenario("belt-indoor", seed=3, duration_s=10.0)
    b = simulate_scenario("belt-indoor", seed=3, duration_s=10.0)
    c = simulate_scenario("belt-indoor", seed=4, duration_s=10.0)
    np.testing.assert_array_equal(a.gyro.values, b.gyro.values)
    np.testing.assert_array_equal(a.mag.t_ns, b.mag.t_ns)
    assert not np.array_equal(a.gyro.values, c.gyro.values)
    assert not np.array_equal(a.truth.gyro_bias.values[0], c.truth.gyro_bias.values[0])


def test_mixed_scenario_changes_mode_at_stops() -> None:
    rec = simulate_scenario("mixed-indoor", seed=1, duration_s=160.0, rate_hz=50.0)
    iv = rec.truth.intervals
    modes = list(iv["carry_mode"]["mode"])
    assert modes == list(get_scenario("mixed-indoor").modes) and rec.meta.carry_mode == "mixed"
    assert len(iv["mode_transition"]) == len(modes) - 1
    qs = iv["quasi_static"]
    assert len(qs) >= 2 * (len(modes) - 1)
    # still periods are really still; mode transitions are not still
    for a, b in zip(qs[START_NS], qs[END_NS]):
        assert np.all(rec.truth.rate.slice(int(a), int(b)).values == 0.0)
    for a, b in zip(iv["mode_transition"][START_NS], iv["mode_transition"][END_NS]):
        assert np.abs(rec.truth.rate.slice(int(a), int(b)).values).max() > 0.05
        assert not ((qs[START_NS] < b) & (qs[END_NS] > a)).any()


def test_no_still_option_and_short_logs() -> None:
    rec = simulate_scenario("pocket-outdoor+nostill", seed=2, duration_s=30.0)
    assert len(rec.truth.intervals["quasi_static"]) == 0
    assert np.abs(rec.truth.rate.values[-50:]).max() > 0.1  # still walking at the end
    tiny = simulate_scenario("handheld-indoor", seed=2, duration_s=2.0)  # too short to walk: standing only
    assert len(tiny.gyro) > 300 and np.all(tiny.truth.rate.values == 0.0)


@pytest.mark.parametrize(("name", "kwargs", "needle"), [
    ("walking-on-the-moon", {}, "walking-on-the-moon"),
    ("pocket-indoor+sideways", {}, "+sideways"),
    ("pocket-indoor", {"duration_s": -1.0}, "duration"),
    ("pocket-indoor", {"rate_hz": float("nan")}, "rate"),
])
def test_bad_requests_raise_imu_error(name: str, kwargs: dict, needle: str) -> None:
    with pytest.raises(ImuError, match=needle.replace("+", r"\+")):
        simulate_scenario(name, **kwargs)


def test_cli_simulate_writes_mcap_and_refuses_to_overwrite(tmp_path, capsys) -> None:
    from compare.cli import main

    assert main(["simulate", "--list"]) == 0
    assert "pocket-indoor" in capsys.readouterr().out
    out = tmp_path / "walk.mcap"
    args = ["simulate", "--scenario", "pocket-indoor", "--seed", "3", "-o", str(out), "--duration", "8",
            "--rate", "100"]
    assert main(args) == 0 and out.exists()
    import imu

    rec = imu.read(str(out))
    ref = simulate_scenario("pocket-indoor", seed=3, duration_s=8.0, rate_hz=100.0)
    np.testing.assert_array_equal(rec.gyro.values, ref.gyro.values)
    np.testing.assert_array_equal(rec.truth.gyro_bias.values, ref.truth.gyro_bias.values)
    capsys.readouterr()
    assert main(args) == 1
    assert "--force" in capsys.readouterr().err
    assert main(["simulate", "--scenario", "nope", "-o", str(tmp_path / "x.mcap")]) == 1


def test_stops_at_chosen_times_and_thinned_truth() -> None:
    sc = dataclasses.replace(get_scenario("belt-outdoor"), stop_at_s=(20.0,), stop_s=5.0, duration_s=40.0)
    rec = simulate(sc, seed=1, truth_rate_hz=10.0)
    qs = rec.truth.intervals["quasi_static"]
    got = np.column_stack([qs[START_NS], qs[END_NS]]).astype(float) * 1e-9 - rec.t0_ns * 1e-9
    np.testing.assert_allclose(got, [[17.5, 22.5], [30.0, 40.0]], atol=0.01)
    assert len(rec.truth.gyro_bias) == (len(rec.gyro) + 19) // 20
    np.testing.assert_array_equal(rec.truth.attitude.t_ns, rec.gyro.t_ns[::20])
    full = simulate(sc, seed=1)
    np.testing.assert_array_equal(full.gyro.values, rec.gyro.values)
    np.testing.assert_array_equal(full.truth.gyro_bias.values[::20], rec.truth.gyro_bias.values)
    with pytest.raises(ImuError, match="stops"):
        simulate(dataclasses.replace(get_scenario("mixed-indoor"), stop_at_s=(50.0,)), seed=1)


@pytest.mark.parametrize(("fname", "name", "duration"), [
    ("sample-handheld-indoor.mcap", "handheld-indoor", 120.0),
    ("sample-dangling-indoor-nexus5.mcap", "dangling-indoor+nexus5", 90.0),
])
def test_bundled_samples_are_what_data_readme_says(fname: str, name: str, duration: float) -> None:
    """data/*.mcap must match the commands in data/README.md (regenerate them when the simulator changes)."""
    from conftest import DATA

    import imu

    path = DATA / fname
    assert path.stat().st_size <= 2_000_000
    assert f"--scenario {name} --seed 1 --duration {duration:.0f} --rate 100 --truth-rate 10" in (
        DATA / "README.md").read_text()
    rec = imu.read(str(path))
    ref = simulate_scenario(name, seed=1, duration_s=duration, rate_hz=100.0, truth_rate_hz=10.0)
    np.testing.assert_array_equal(rec.gyro.t_ns, ref.gyro.t_ns)
    np.testing.assert_allclose(rec.gyro.values, ref.gyro.values, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.mag.values, ref.mag.values, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.truth.gyro_bias.values, ref.truth.gyro_bias.values, rtol=0, atol=1e-12)


def test_dropouts_and_standing_sway() -> None:
    rec = simulate_scenario("handheld-indoor+gaps+sway", seed=1, duration_s=60.0)
    drops = rec.truth.intervals["dropout"]
    assert len(drops) == 3
    for s in (rec.gyro, rec.accel, rec.mag):
        for a, b in zip(drops[START_NS], drops[END_NS]):
            assert not ((s.t_ns >= a) & (s.t_ns < b)).any()
    gaps = rec.gaps()
    assert set(gaps["stream"]) == {"gyro", "accel", "mag"} and (gaps["duration_s"] >= 0.45).all()
    assert len(rec.truth.rate) > len(rec.gyro)  # truth stays complete
    # standing: small, nonzero sway (deg/s); without +sway the same final still period is exactly still
    a, b = (int(x) for x in rec.truth.intervals["quasi_static"].iloc[-1][[START_NS, END_NS]])
    w = np.degrees(rec.truth.rate.slice(a, b).values)
    assert 0.02 < np.sqrt(np.mean(w**2)) < 1.0
    plain = simulate_scenario("handheld-indoor", seed=1, duration_s=60.0)
    assert np.all(plain.truth.rate.slice(a, b).values == 0.0)


@pytest.mark.parametrize(("changes", "needle"), [
    ({"modes": ("skateboard",)}, "skateboard"),
    ({"environment": "underwater"}, "underwater"),
    ({"device": "tricorder"}, "tricorder"),
    ({"dropout_s": 0.0}, "dropout_s"),
])
def test_bad_scenarios_name_the_setting(changes: dict, needle: str) -> None:
    with pytest.raises(ImuError, match=needle):
        simulate(dataclasses.replace(get_scenario("belt-indoor"), **changes), seed=0, duration_s=5.0)
