"""imu.sensor: the physical sensor model, its device files and its agreement with the simulator."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import pytest

from imu.errors import ImuError
from imu.sensor import DEFAULT_SENSOR, DEG, G0, UNIT_KEYS, SensorModel
from imu.sim.profiles import DeviceProfile


def _custom() -> SensorModel:
    return SensorModel(name="bench \"unit\" 7", description="fitted to a static log", gyro_noise_density=2.9e-5,
                       gyro_bias_rw=3.3e-6, gyro_bias_max_rad_s=0.0, gyro_range_rad_s=math.nan,
                       accel_noise_density=7.1e-4, accel_bias_rw=2.5e-5, accel_bias_max_m_s2=0.2,
                       accel_range_m_s2=math.inf, mag_noise_uT=0.65, imu_rate_hz=198.59, mag_rate_hz=math.nan)


def _same(a: SensorModel, b: SensorModel) -> bool:
    """Field-wise equality that treats nan == nan (dataclass == does not)."""
    for key, va in a.to_dict().items():
        vb = b.to_dict()[key]
        if isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb):
            continue
        if va != vb:
            return False
    return True


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_save_load_round_trip_is_exact(tmp_path: Path, suffix: str) -> None:
    for model in (DEFAULT_SENSOR, _custom()):
        path = model.save(tmp_path / f"device{suffix}")
        back = SensorModel.load(path)
        assert _same(back, model), (suffix, back, model)
    assert math.isnan(back.gyro_range_rad_s) and math.isinf(back.accel_range_m_s2)
    assert back.name == 'bench "unit" 7'


def test_partial_file_keeps_defaults_and_converts_unit_keys(tmp_path: Path) -> None:
    path = tmp_path / "icm.toml"
    path.write_text('name = "icm42688"\ngyro_noise_density_deg_s_rthz = 0.0028\naccel_noise_density_ug_rthz = 70\n'
                    'accel_range_g = 16\nimu_rate_hz = 400\nmag_noise_uT = 0.3\n',
                    encoding="utf-8")
    model = SensorModel.load(path)
    assert model.name == "icm42688"
    assert model.gyro_noise_density == pytest.approx(4.8869e-5, rel=1e-4)  # 0.0028 deg/s/√Hz
    assert model.accel_noise_density == pytest.approx(6.8647e-4, rel=1e-4)  # 70 µg/√Hz
    assert model.accel_range_m_s2 == pytest.approx(156.9064, rel=1e-6)
    assert model.imu_rate_hz == 400.0 and isinstance(model.imu_rate_hz, float)
    assert model.mag_noise_uT == 0.3
    assert model.gyro_bias_rw == DEFAULT_SENSOR.gyro_bias_rw  # not in the file: the default
    assert {field for field, _ in UNIT_KEYS.values()} <= set(DEFAULT_SENSOR.to_dict())


@pytest.mark.parametrize("text, words", [
    ('gyro_noise = 3e-4\n', ["unknown key 'gyro_noise'", "bad.toml"]),
    ('gyro_noise_density = -1e-4\n', ["gyro_noise_density=-0.0001", ">= 0", "bad.toml"]),
    ('gyro_noise_density = nan\n', ["gyro_noise_density=nan", "finite"]),
    ('accel_range_m_s2 = 0.0\n', ["accel_range_m_s2=0.0", "> 0"]),
    ('imu_rate_hz = inf\n', ["imu_rate_hz=inf", "> 0"]),
    ('mag_noise_uT = "0.4"\n', ["mag_noise_uT='0.4'", "number"]),
    ('gyro_bias_rw = true\n', ["gyro_bias_rw=True", "number"]),
    ('gyro_range_deg_s = 2000\ngyro_range_rad_s = 34.9\n', ["gyro_range_rad_s", "second time"]),
    ('name = ""\n', ["name must not be empty"]),
    ('gyro_noise_density = \n', ["not valid TOML", "bad.toml"]),
])
def test_bad_device_file_names_key_and_file(tmp_path: Path, text: str, words: list[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ImuError) as info:
        SensorModel.load(path)
    for word in words:
        assert word in str(info.value), str(info.value)


def test_bad_json_and_paths(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"accel_noise": 2e-3}), encoding="utf-8")
    with pytest.raises(ImuError, match="unknown key 'accel_noise'"):
        SensorModel.load(path)
    path.write_text("[1, 2]", encoding="utf-8")
    with pytest.raises(ImuError, match="one table/object"):
        SensorModel.load(path)
    with pytest.raises(ImuError, match="cannot read"):
        SensorModel.load(tmp_path / "missing.toml")
    with pytest.raises(ImuError, match=re.escape("use .toml or .json")):
        SensorModel.load(tmp_path / "device.yaml")
    with pytest.raises(ImuError, match=re.escape("use .toml or .json")):
        DEFAULT_SENSOR.save(tmp_path / "device.yaml")


def test_constructor_validates_and_model_is_frozen() -> None:
    with pytest.raises(ImuError, match=re.escape("accel_bias_rw=-1.0")):
        SensorModel(accel_bias_rw=-1.0)
    with pytest.raises(ImuError, match=re.escape("gyro_range_rad_s=-1.0")):
        SensorModel(gyro_range_rad_s=-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_SENSOR.gyro_bias_rw = 1.0  # type: ignore[misc]


def test_default_agrees_with_the_simulator_phone_profile() -> None:
    phone = DeviceProfile()
    pairs = {"gyro_noise_density": phone.gyro_noise_density, "gyro_bias_rw": phone.gyro_bias_rw,
             "gyro_bias_max_rad_s": phone.gyro_bias_max, "gyro_range_rad_s": phone.gyro_range,
             "accel_noise_density": phone.accel_noise_density, "accel_bias_rw": phone.accel_bias_rw,
             "accel_bias_max_m_s2": phone.accel_bias_max, "accel_range_m_s2": phone.accel_range,
             "mag_noise_uT": phone.mag_noise, "imu_rate_hz": phone.imu_rate_hz, "mag_rate_hz": phone.mag_rate_hz}
    for key, value in pairs.items():
        assert getattr(DEFAULT_SENSOR, key) == value, key  # one value per quantity: equal floats
    # the datasheet figures the docstring names, in their own units
    assert DEFAULT_SENSOR.gyro_noise_density / DEG == pytest.approx(0.007, rel=1e-12)
    assert DEFAULT_SENSOR.accel_noise_density / G0 * 1e6 == pytest.approx(150.0, rel=1e-12)
    assert DEFAULT_SENSOR.gyro_range_rad_s / DEG == pytest.approx(2000.0, rel=1e-12)
