import dataclasses

import pytest

from hal.config import config_from_mapping
from hal.errors import BackendNotFoundError, ConfigError
from hal.fake import FakeCamera, FakeDrive, FakeDriveConfig
from hal.registry import BACKENDS, create, load_backend


def test_unknown_backend_names_the_valid_ones():
    with pytest.raises(BackendNotFoundError, match="valid drive backends: .*fake"):
        load_backend("drive", "warp")
    with pytest.raises(BackendNotFoundError, match="valid kinds"):
        load_backend("teleporter", "fake")


def test_fake_backends_load_by_name():
    assert load_backend("drive", "fake") is FakeDrive
    assert isinstance(create("camera", "fake"), FakeCamera)
    assert set(BACKENDS) == {"drive", "camera"}


def test_unknown_config_key_names_the_valid_ones():
    with pytest.raises(ConfigError, match=r"\[drive\]\.max_sped.*valid keys are: max_speed_mps"):
        config_from_mapping(FakeDriveConfig, {"max_sped": 1.0}, where="[drive]")


def test_config_value_of_wrong_type_or_range_names_the_key():
    with pytest.raises(ConfigError, match="max_speed_mps must be a number"):
        config_from_mapping(FakeDriveConfig, {"max_speed_mps": "fast"})
    with pytest.raises(ConfigError, match="max_speed_mps must be a positive"):
        config_from_mapping(FakeDriveConfig, {"max_speed_mps": -1.0})
    cfg = config_from_mapping(FakeDriveConfig, {"max_speed_mps": 1})
    assert dataclasses.asdict(cfg)["max_speed_mps"] == 1.0
