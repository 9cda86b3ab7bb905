"""A sweep of a config with ``[sensors]`` (the IMU estimator reads them): its rerun files state the IMUs."""

from __future__ import annotations

import tomllib
from dataclasses import replace

from cwstab.config import Settings, settings_from_mapping
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.sweep.results import _table, base_tables


def test_the_rerun_config_of_a_sensor_config_holds_its_imus() -> None:
    s = Settings()
    imus = (
        ImuSettings(channels=("angle", "rate"), rate_hz=100.0, rate_sigma_deg_s=0.03),
        ImuSettings(channels=("angle",), angle_sigma_deg=0.2, rate_hz=100.0),
    )
    s = replace(s, sensors=SensorSettings(imu=imus), observer=replace(s.observer, method="kalman", sensors="all"))
    tables = base_tables(s)
    text = "\n".join(_table(k, v) for k, v in tables.items())
    back = settings_from_mapping(tomllib.loads(text))
    assert back.sensors == s.sensors
    assert back.observer == s.observer
    assert "sensors" not in base_tables(Settings())  # the default states no IMU
