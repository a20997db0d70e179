"""Device profiles (issue 16 item 3): the file, the random-effects estimate, a simulated device's scale recovered
from other logs of it, the smoother's prior centred on it, and the CLI's manners."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from compare.cli import main
from compare.study import LogSpec, StudyParams, read_manifest, with_device_profile
from imu.errors import ImuError
from imu.recording import Recording
from imu.sim import simulate_scenario, with_gyro_scale
from smoother import SmootherError, SmootherParams, smooth
from smoother.device import DeviceProfile, GyroMatrixEstimate, estimate_profile, random_effects, without_prior

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample-handheld-indoor.mcap"
#: The simulated device's gyro scale-factor error (dimensionless), the same on every one of its logs.
S_DEVICE = np.array([0.02, -0.015, 0.01])
PROFILE = DeviceProfile(gyro_scale=(0.012, -0.004, 0.02), gyro_scale_sigma=(0.004, 0.005, 0.003), name="phone A",
                        gyro_misalignment=(0.001, -0.002, 0.0005), gyro_misalignment_sigma=(0.002, 0.002, 0.003),
                        gyro_scale_spread=(0.003, 0.0, 0.001), n_logs=3, sources=("a.mcap", "b.mcap", "c.mcap"))


def device_log(seed: int) -> Recording:
    """One 60 s log of the simulated device (dangling indoors: every axis turns enough to see its scale)."""
    return with_gyro_scale(simulate_scenario("dangling-indoor", seed=seed, duration_s=60.0), S_DEVICE)


def test_with_gyro_scale_is_the_device_gyro() -> None:
    rec = simulate_scenario("belt-outdoor", seed=2, duration_s=5.0)
    dev = with_gyro_scale(rec, S_DEVICE)
    assert rec.truth is not None and dev.truth is not None and rec.truth.gyro_scale is not None
    b = rec.truth.gyro_bias.values  # type: ignore[union-attr]
    # the bias-free rate is the same true rate seen through the other scale: (g' - b) / (1 + s') = (g - b) / (1 + s)
    seen, drawn = (dev.gyro.values - b) / (1 + S_DEVICE), (rec.gyro.values - b) / (1 + rec.truth.gyro_scale)
    np.testing.assert_allclose(seen, drawn, rtol=0, atol=1e-12)
    assert dev.truth.gyro_scale.tolist() == S_DEVICE.tolist() and dev.accel is rec.accel
    with pytest.raises(ImuError, match="truth bias at every gyro sample"):
        with_gyro_scale(simulate_scenario("belt-outdoor", seed=2, duration_s=5.0, truth_rate_hz=10.0), S_DEVICE)


# --- the file ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_profile_file_round_trips(tmp_path: Path, suffix: str) -> None:
    for prof in (PROFILE, DeviceProfile(gyro_scale=(0.01, 0.0, -0.02), gyro_scale_sigma=(0.01, 0.01, 0.01))):
        path = prof.save(tmp_path / f"{prof.name}{suffix}")
        assert DeviceProfile.load(path) == prof
    with pytest.raises(SmootherError, match="exists"):  # never over an existing file unless asked
        PROFILE.save(tmp_path / f"phone A{suffix}")
    PROFILE.save(tmp_path / f"phone A{suffix}", overwrite=True)


def test_bad_profile_file_names_the_file_and_key(tmp_path: Path) -> None:
    good = PROFILE.to_dict()
    cases = {
        "unknown key 'gyro_scal'": {**good, "gyro_scal": [0, 0, 0]},
        "missing key 'gyro_scale_sigma'": {k: v for k, v in good.items() if k != "gyro_scale_sigma"},
        "gyro_scale_sigma=.* must be > 0": {**good, "gyro_scale_sigma": [0.01, 0.0, 0.01]},
        "gyro_scale=.* must be 3 numbers": {**good, "gyro_scale": [0.01, 0.02]},
        "gyro_misalignment=.* 50 %": {**good, "gyro_misalignment": [0.6, 0.0, 0.0]},
    }
    for i, (pattern, values) in enumerate(cases.items()):
        path = tmp_path / f"bad{i}.json"
        path.write_text(json.dumps(values), encoding="utf-8")
        with pytest.raises(SmootherError, match=f"device profile .*bad{i}.json: .*{pattern}"):
            DeviceProfile.load(path)
    (tmp_path / "broken.toml").write_text("gyro_scale = [0.01,\n", encoding="utf-8")
    with pytest.raises(SmootherError, match=r"broken\.toml: not valid TOML"):
        DeviceProfile.load(tmp_path / "broken.toml")


# --- the estimate --------------------------------------------------------------------------------------------
def test_random_effects_mean_and_spread() -> None:
    # equal estimates: no spread, the fixed-effect mean and standard error
    mean, se, tau = random_effects(np.full((4, 1), 0.02), np.full((4, 1), 0.01))
    np.testing.assert_allclose([mean[0], se[0], tau[0]], [0.02, 0.005, 0.0], atol=1e-15)
    # DerSimonian–Laird by hand: y = 0, 0.1 with σ = 0.01: w = 1e4 each, Q = 50, C = 1e4, τ² = 49e-4
    mean, se, tau = random_effects(np.array([[0.0], [0.1]]), np.array([[0.01], [0.01]]))
    np.testing.assert_allclose(tau, [0.07], rtol=1e-12)
    np.testing.assert_allclose(mean, [0.05], rtol=1e-12)
    np.testing.assert_allclose(se, [np.sqrt((1e-4 + 49e-4) / 2)], rtol=1e-12)
    # a row with σ = inf weighs nothing
    mean, _, _ = random_effects(np.array([[0.0], [0.1], [5.0]]), np.array([[0.01], [0.01], [np.inf]]))
    np.testing.assert_allclose(mean, [0.05], rtol=1e-12)


def test_without_prior_recovers_the_data_estimate() -> None:
    # data x = 0.05 ± 0.02, prior 0 ± 0.03: posterior precision 1/0.02² + 1/0.03², mean x (1/0.02²) / that
    p_post = 1 / 0.02**2 + 1 / 0.03**2
    post, sig = np.array([0.05 / 0.02**2 / p_post]), np.array([p_post**-0.5])
    x, s = without_prior(post, sig, np.zeros(1), np.array([0.03]))
    np.testing.assert_allclose([x[0], s[0]], [0.05, 0.02], rtol=1e-12)
    _, s = without_prior(np.array([0.0]), np.array([0.03]), np.zeros(1), np.array([0.03]))
    assert s[0] == np.inf  # the prior alone: the log says nothing


def test_estimate_needs_two_logs() -> None:
    one = GyroMatrixEstimate(np.zeros(3), np.full(3, 0.01))
    with pytest.raises(SmootherError, match="at least 2 logs"):
        estimate_profile([one])


@pytest.fixture(scope="module")
def simulated_device() -> tuple[DeviceProfile, Recording]:
    """The simulated device's profile from three of its logs (seeds 1-3), and a fourth log (seed 4)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        refs = [smooth(device_log(seed)) for seed in (1, 2, 3)]
    return estimate_profile(refs, name="simulated"), device_log(4)


def test_profile_recovers_the_simulated_scale(simulated_device: tuple[DeviceProfile, Recording]) -> None:
    prof, _ = simulated_device
    err = np.asarray(prof.gyro_scale) - S_DEVICE
    # measured: +0.09 / +0.23 / +0.15 % with 1σ 0.21 / 0.38 / 0.38 %; single logs are off by up to 0.7 %
    assert np.abs(err).max() < 0.004
    assert np.all(np.abs(err) <= 2 * np.asarray(prof.gyro_scale_sigma))
    assert prof.n_logs == 3 and prof.gyro_misalignment is None  # these logs screen the misalignment out


def test_smooth_with_the_profile_recovers_the_bias(simulated_device: tuple[DeviceProfile, Recording]) -> None:
    prof, rec = simulated_device
    assert rec.truth is not None and rec.truth.gyro_bias is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain, with_prof = smooth(rec), smooth(rec, SmootherParams(device=prof))
    rms = {}
    for name, ref in (("plain", plain), ("profile", with_prof)):
        e = ref.bias - rec.truth.gyro_bias.interp(ref.t_ns)
        rms[name] = float(np.degrees(np.sqrt(np.mean(e**2))))
        assert np.mean(np.abs(e) <= 2 * ref.sigma) > 0.95
    # measured: 0.0041 deg/s without, 0.0039 with the profile
    assert rms["profile"] <= rms["plain"] + 5e-4 and rms["profile"] < 0.01
    assert with_prof.gyro_scale is not None and plain.gyro_scale is not None
    assert np.abs(with_prof.gyro_scale - S_DEVICE).max() <= np.abs(plain.gyro_scale - S_DEVICE).max() + 1e-3
    src = with_prof.diagnostics["gyro_matrix_prior"]["source"]
    assert "device profile 'simulated' (3 logs)" in src
    np.testing.assert_allclose(np.diag(with_prof.diagnostics["gyro_matrix_prior"]["mean"]), prof.gyro_scale)


def test_params_take_a_profile_and_stay_small() -> None:
    p = SmootherParams(device=PROFILE)
    E0, sig = p.gyro_matrix_prior(6)
    np.testing.assert_allclose(np.diag(E0), PROFILE.gyro_scale)
    assert E0[0, 1] == E0[1, 0] == 0.001 and E0[1, 2] == 0.0005
    np.testing.assert_allclose(sig, [0.004, 0.005, 0.003, 0.002, 0.002, 0.003])
    E0, sig = SmootherParams().gyro_matrix_prior(3)
    assert not E0.any() and sig.tolist() == [0.03, 0.03, 0.03]
    assert p.as_dict()["device"]["name"] == "phone A"
    assert len(dataclasses.fields(SmootherParams)) <= 20
    with pytest.raises(SmootherError, match="'gyro_scale' is not in model_parts"):
        SmootherParams(device=PROFILE, model_parts=frozenset({"gravity"}))
    with pytest.raises(SmootherError, match="DeviceProfile or None"):
        SmootherParams(device="phone.toml")  # type: ignore[arg-type]


# --- the CLI -------------------------------------------------------------------------------------------------
def test_cli_device_profile_skips_a_bad_log_and_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = []
    for seed in (1, 2):
        from imu.io import write_mcap

        logs.append(write_mcap(device_log(seed), tmp_path / f"dev{seed}.mcap"))
    bad = tmp_path / "notalog.csv"
    bad.write_text("this is not an IMU log\n", encoding="utf-8")
    out = tmp_path / "device.toml"
    assert main(["device-profile", *map(str, logs), str(bad), "-o", str(out), "--name", "sim phone"]) == 0
    cap = capsys.readouterr()
    assert "gyroref: warning:" in cap.err and "notalog.csv: skipped" in cap.err
    assert "device profile 'sim phone' from 2 log(s)" in cap.out and "gyro scale error (%" in cap.out
    prof = DeviceProfile.load(out)
    assert prof.n_logs == 2 and prof.sources == tuple(map(str, logs))
    before = out.read_bytes()
    assert main(["device-profile", *map(str, logs), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "output exists" in err and "--force" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == before
    assert main(["device-profile", str(logs[0]), str(bad), "-o", str(tmp_path / "one.toml")]) == 1
    assert "need at least 2 logs" in capsys.readouterr().err and not (tmp_path / "one.toml").exists()
    # the same file twice (here through a link) is one log, not two
    (tmp_path / "again.mcap").symlink_to(logs[0])
    assert main(["device-profile", str(logs[0]), str(tmp_path / "again.mcap"), "-o", str(tmp_path / "dup.toml")]) == 1
    cap = capsys.readouterr()
    assert "given more than once; counted once" in cap.err and "need at least 2 logs" in cap.err


@pytest.mark.parametrize("command", ["smooth", "compare", "study"])
def test_cli_bad_profile_file_is_one_line(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "phone.toml"
    bad.write_text("gyro_scale = [0.01, 0.0, 0.0]\ngyro_scale_sigma = [0.01, 0.01, 0.01]\nscale = 1\n",
                   encoding="utf-8")
    args = [str(SAMPLE), "-o", str(tmp_path / ("out.csv" if command == "smooth" else "out"))]
    assert main([command, *args, "--device-profile", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "phone.toml" in err and "unknown key 'scale'" in err
    assert not (tmp_path / "out.csv").exists() and not (tmp_path / "out").exists()


def test_cli_smooth_passes_the_profile(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import smoother

    seen: dict[str, SmootherParams] = {}

    class Captured(Exception):
        pass

    def fake(rec: Recording, params: SmootherParams, progress: bool = False) -> None:
        seen["params"] = params
        raise Captured

    monkeypatch.setattr(smoother, "smooth", fake)
    path = PROFILE.save(tmp_path / "phone.json")
    with pytest.raises(Captured):
        main(["smooth", str(SAMPLE), "-o", str(tmp_path / "out.csv"), "--device-profile", str(path)])
    assert seen["params"].device == PROFILE


def test_study_manifest_gives_a_log_its_profile(tmp_path: Path) -> None:
    PROFILE.save(tmp_path / "phone.toml")
    (tmp_path / "study.csv").write_text(f"path,device_profile\n{SAMPLE},phone.toml\n{SAMPLE},\n", encoding="utf-8")
    a, b = read_manifest(tmp_path / "study.csv")
    assert a.device_profile == str(tmp_path / "phone.toml") and b.device_profile == ""
    params = StudyParams().compare
    assert with_device_profile(params, a).smoother.device == PROFILE
    assert with_device_profile(params, b) is params
    assert with_device_profile(params, LogSpec(str(SAMPLE))).smoother is None
    (tmp_path / "bad.toml").write_text("gyro_scale = [0.01, 0.0, 0.0]\n", encoding="utf-8")
    (tmp_path / "bad.json").write_text(json.dumps([{"path": str(SAMPLE), "device_profile": "bad.toml"}]),
                                       encoding="utf-8")
    with pytest.raises(SmootherError, match=r"bad\.toml: missing key 'gyro_scale_sigma'"):
        read_manifest(tmp_path / "bad.json")
