"""``--sensor FILE``: the device file reaches the simulator, the smoother, the EKF, compare and study."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import compare.comparison
import compare.study
import filter as ekf
import imu
import smoother
from compare.cli import main
from compare.comparison import CompareParams, compare_log
from compare.errors import CompareError
from compare.estimators import EkfEstimator, SensorAware, bias_frame
from compare.reference import with_sensor
from compare.study import StudyParams
from imu.recording import Recording
from imu.sensor import DEFAULT_SENSOR, SensorModel
from imu.sim import simulate_scenario

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample-handheld-indoor.mcap"
QUIET = dataclasses.replace(DEFAULT_SENSOR, name="quiet", gyro_noise_density=3.0e-5, mag_noise_uT=0.2)


class Captured(Exception):
    """Raised by the stand-ins below once they have seen the call."""


@pytest.fixture()
def quiet_file(tmp_path: Path) -> Path:
    return QUIET.save(tmp_path / "quiet.toml")


def test_sample_device_file_is_the_default_sensor() -> None:
    assert SensorModel.load(ROOT / "data" / "sensors" / "phone-default.toml") == DEFAULT_SENSOR


def test_simulate_sensor_file(quiet_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "quiet.mcap"
    assert main(["simulate", "-o", str(out), "--scenario", "belt-outdoor", "--seed", "4", "--duration", "6",
                 "--sensor", str(quiet_file)]) == 0
    rec = imu.read(str(out))
    want = simulate_scenario("belt-outdoor", seed=4, duration_s=6.0, sensor=QUIET)
    base = simulate_scenario("belt-outdoor", seed=4, duration_s=6.0)
    np.testing.assert_allclose(rec.gyro.values, want.gyro.values, rtol=0, atol=1e-12)
    assert np.abs(rec.gyro.values - base.gyro.values).max() > 1e-4  # 4x quieter noise: visibly another log
    assert want.meta.extra["gyro_noise_density"] == 3.0e-5


def test_bad_sensor_file_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("gyro_noise = 3e-4\n", encoding="utf-8")
    assert main(["simulate", "-o", str(tmp_path / "x.mcap"), "--sensor", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "unknown key 'gyro_noise'" in err and "bad.toml" in err and not (tmp_path / "x.mcap").exists()


def _fake_entry(seen: dict[str, Any]) -> Any:
    def entry(rec: Recording, params: Any = None, progress: bool = False, *, sensor: SensorModel | None = None
              ) -> Any:
        seen["sensor"] = sensor
        raise Captured

    return entry


@pytest.mark.parametrize("command", ["smooth", "filter"])
def test_smooth_and_filter_pass_the_sensor(command: str, quiet_file: Path, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}
    monkeypatch.setattr(smoother, "smooth", _fake_entry(seen))
    monkeypatch.setattr(ekf, "run", _fake_entry(seen))
    with pytest.raises(Captured):
        main([command, str(SAMPLE), "-o", str(tmp_path / "out.csv"), "--sensor", str(quiet_file)])
    assert seen["sensor"] == QUIET
    seen.clear()
    with pytest.raises(Captured):  # without --sensor the keyword is not passed: the estimator's default
        main([command, str(SAMPLE), "-o", str(tmp_path / "out.csv")])
    assert seen["sensor"] is None


@pytest.mark.parametrize("command", ["compare", "study"])
def test_compare_and_study_carry_the_sensor_in_their_params(command: str, quiet_file: Path, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    def fake(*args: Any, **kwargs: Any) -> Any:
        params = next(a for a in (*args, *kwargs.values()) if isinstance(a, (CompareParams, StudyParams)))
        seen["sensor"] = params.sensor if isinstance(params, CompareParams) else params.compare.sensor
        raise Captured

    monkeypatch.setattr(compare.comparison, "compare_log", fake)
    monkeypatch.setattr(compare.study, "run_study", fake)
    args = [str(SAMPLE)] if command == "compare" else ["--example", "paper-sim", "--duration", "5"]
    with pytest.raises(Captured):
        main([command, *args, "-o", str(tmp_path / "out"), "--sensor", str(quiet_file)])
    assert seen["sensor"] == QUIET


@dataclasses.dataclass(frozen=True)
class _Recorder:
    """A SensorAware estimator that reports, as its 'bias', the gyro noise density it was given."""

    name: str = "recorder"
    sensor: SensorModel | None = None

    def with_sensor(self, sensor: SensorModel) -> _Recorder:
        return dataclasses.replace(self, sensor=sensor)

    def estimate(self, rec: Recording) -> pd.DataFrame:
        nd = -1.0 if self.sensor is None else self.sensor.gyro_noise_density
        return bias_frame(np.array([rec.t0_ns, rec.t1_ns]), np.full((2, 3), nd))


def test_compare_log_gives_the_sensor_to_sensor_aware_estimators() -> None:
    rec = simulate_scenario("belt-outdoor", seed=9, duration_s=5.0)
    assert isinstance(_Recorder(), SensorAware) and isinstance(EkfEstimator(), SensorAware)
    for sensor, want in ((QUIET, 3.0e-5), (None, -1.0)):
        cmp = compare_log(rec, [_Recorder()], CompareParams(reference="none", sensor=sensor))
        (est,) = cmp.estimates
        assert est.status == "ok" and est.table is not None
        np.testing.assert_array_equal(est.table["bias_x"].to_numpy(), [want, want])


@dataclasses.dataclass(frozen=True)
class _Params:
    gain: float = 1.0
    sensor: SensorModel = DEFAULT_SENSOR


def test_with_sensor_uses_the_keyword_or_the_params_field() -> None:
    def takes(rec: Recording, params: Any = None, *, sensor: SensorModel | None = None) -> None: ...

    def old(rec: Recording, params: Any = None) -> None: ...

    p = _Params(gain=2.0)
    assert with_sensor(takes, p, None) == (p, {}) and with_sensor(old, p, None) == (p, {})
    assert with_sensor(takes, p, QUIET) == (p, {"sensor": QUIET})  # the keyword first
    assert with_sensor(old, p, QUIET) == (_Params(gain=2.0, sensor=QUIET), {})  # else the params' field
    with pytest.raises(CompareError, match="takes no sensor model"):
        with_sensor(old, object(), QUIET)
