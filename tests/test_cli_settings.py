"""``--env NAME=VALUE``: one reading (JSON, else a string) for evaluate and train."""

import pytest

from acslam_env import ConfigError
from acslam_env.cli_settings import parse_env_settings


def test_values_are_read_as_json_else_kept_as_strings():
    got = parse_env_settings(
        [
            "unknown_cost=3",
            "lidar_noise_std_m=0.01",
            "odometry_alphas=[0.1,0.2,0.3,0.4]",
            "slam=perfect",
            "x=true",
            "render_mode=null",
            'frontier_detectors=["opencv","rrt_global"]',
            "name=a=b",
            "empty=",
        ]
    )
    assert got == {
        "unknown_cost": 3,
        "lidar_noise_std_m": 0.01,
        "odometry_alphas": [0.1, 0.2, 0.3, 0.4],
        "slam": "perfect",
        "x": True,
        "render_mode": None,
        "frontier_detectors": ["opencv", "rrt_global"],
        "name": "a=b",
        "empty": "",
    }
    assert type(got["unknown_cost"]) is int and type(got["lidar_noise_std_m"]) is float
    # Python literals are not JSON: they stay strings (the env then rejects them by name).
    assert parse_env_settings(["slam='perfect'", "x=True"]) == {"slam": "'perfect'", "x": "True"}
    assert parse_env_settings(["a=1", "a=2"]) == {"a": 2}
    assert parse_env_settings([]) == {}


@pytest.mark.parametrize("item", ["unknown_cost", "=3", ""])
def test_an_item_without_a_name_and_value_is_named_in_the_error(item):
    with pytest.raises(ConfigError) as err:
        parse_env_settings(["slam=perfect", item])
    assert f"--env {item!r}" in str(err.value) and "NAME=VALUE" in str(err.value)
    with pytest.raises(ConfigError, match="--set 'x'"):
        parse_env_settings(["x"], option="--set")


def test_train_and_evaluate_read_env_settings_the_same_way():
    from evaluate import cli
    from train.settings import Settings

    items = ["unknown_cost=3", "odometry_alphas=[0.1,0.2,0.3,0.4]", "slam=perfect", "x=true"]
    settings = Settings(env=items).env_settings()
    assert (
        {k: settings[k] for k in ("unknown_cost", "odometry_alphas", "slam", "x")}
        == (cli.parse_env_settings(items))
        == parse_env_settings(items)
    )
    with pytest.raises(ConfigError, match="'unknown_cost'"):
        Settings(env=["unknown_cost"]).env_settings()
