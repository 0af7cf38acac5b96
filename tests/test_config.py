"""The configuration: defaults, TOML loading, and errors that name the key."""

from __future__ import annotations

import pytest

from ospnn.core.config import Config, ConfigError, config_from_dict, load_config


def test_defaults_round_trip():
    cfg = Config()
    assert config_from_dict(cfg.to_dict()) == cfg
    assert len(cfg.digest()) == 12


def test_toml_overrides_only_what_it_names(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[friction]\nstiction_ratio = 0.25\n")
    cfg = load_config(path)
    assert cfg.friction.stiction_ratio == 0.25
    assert cfg.friction.stribeck_velocity == Config().friction.stribeck_velocity


@pytest.mark.parametrize(
    "data, match",
    [
        ({"friction": {"stiction": 1.0}}, r"unknown key 'friction.stiction'"),
        ({"frction": {}}, r"unknown key 'frction'"),
        ({"friction": {"stribeck_velocity": "slow"}}, r"'friction.stribeck_velocity' must be a number"),
        ({"friction": {"stribeck_velocity": 0.0}}, r"'friction.stribeck_velocity' must be positive"),
        ({"friction": {"enabled": 1}}, r"'friction.enabled' must be true or false"),
        ({"model": {"max_jacobian_condition": 0.5}}, r"'model.max_jacobian_condition' must be at least"),
        ({"model": 3}, r"'model' must be a table"),
    ],
)
def test_errors_name_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        config_from_dict(data, "test.toml")


def test_bad_toml_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[friction\n")
    with pytest.raises(ConfigError, match="broken.toml: not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")
