"""Property-based tests (hypothesis) of the map loader and the settings: whatever a user feeds
them, the answer is a grid, a config, or the project's own clear error, never another
exception."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import acslam_env
from acslam_env.config import EnvConfig
from acslam_env.errors import ConfigError, MapFileError, MapFileNotFoundError
from acslam_env.world import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, load_map
from acslam_env.world.map_loader import MODES, save_map

# tmp_path is one folder for all examples of a test: every example overwrites the same files.
# Derandomized: the same examples on every run, so CI cannot fail by the draw.
FAST = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
MAP_ERRORS = (MapFileError, MapFileNotFoundError)

IMAGE = np.array([[0, 0, 0, 0], [0, 254, 254, 0], [0, 254, 205, 0], [0, 0, 0, 0]], dtype=np.uint8)
GOOD_YAML = {
    "image": "map.pgm",
    "resolution": 0.05,
    "origin": [-1.0, 2.0, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}


def write_image(folder: Path, image: np.ndarray = IMAGE, name: str = "map.pgm") -> Path:
    path = folder / name
    path.write_bytes(f"P5\n{image.shape[1]} {image.shape[0]}\n255\n".encode() + image.tobytes())
    return path


def write_yaml(folder: Path, text: str | bytes, name: str = "map.yaml") -> Path:
    path = folder / name
    if isinstance(text, str):
        path.write_text(text, encoding="utf-8")
    else:
        path.write_bytes(text)
    return path


# ------------------------------------------------------------------------ map loader
grids = st.integers(1, 24).flatmap(
    lambda h: st.integers(1, 24).flatmap(
        lambda w: arrays(np.int8, (h, w), elements=st.sampled_from([FREE, OCCUPIED, UNKNOWN]))
    )
)
finite = st.floats(allow_nan=False, allow_infinity=False)


# Random grids are mostly free to their border, which the sanity check rightly warns about.
@pytest.mark.filterwarnings("ignore::acslam_env.world.MapSanityWarning")
@FAST
@given(
    cells=grids, resolution=st.floats(1e-4, 100.0), ox=st.floats(-1e7, 1e7), oy=st.floats(-1e7, 1e7)
)
def test_save_then_load_gives_the_grid_back(tmp_path, cells, resolution, ox, oy):
    grid = OccupancyGrid(cells, resolution, (ox, oy))
    back = load_map(save_map(grid, tmp_path / "round.yaml"))
    np.testing.assert_array_equal(back.cells, np.where(cells == FREE, FREE, OCCUPIED))
    assert back.resolution_m == resolution
    assert back.origin_xy_m == (ox, oy)


# Hostile values: wrong types, non-finite, out of range.
hostile = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=8),
    st.integers(-(10**30), 10**30),
    st.floats(),
    st.lists(st.floats(), max_size=4),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)
values_of = {
    "image": st.one_of(st.just("map.pgm"), st.just("missing.pgm"), st.just(""), hostile),
    "resolution": st.one_of(st.floats(-1.0, 10.0), st.just(0), st.just(0.0), hostile),
    "origin": st.one_of(
        st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
        st.lists(finite, min_size=2, max_size=2).map(lambda v: [*v, 0.0]),
        hostile,
    ),
    "negate": st.one_of(st.sampled_from([0, 1, True, False, 2, -1, 0.0, 1.0]), hostile),
    "occupied_thresh": st.one_of(st.floats(-0.5, 1.5), hostile),
    "free_thresh": st.one_of(st.floats(-0.5, 1.5), hostile),
    "mode": st.one_of(st.sampled_from([*MODES, "Trinary", "bogus"]), hostile),
}


def _is_finite_number(v) -> bool:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def problems(meta: dict) -> list[str]:
    """The keys of a map_server yaml that the loader must reject (an oracle, spelt out)."""
    bad = [k for k in GOOD_YAML if k not in meta]
    if bad:
        return bad
    if not isinstance(meta["image"], str) or not meta["image"].strip():
        bad.append("image")
    if not (_is_finite_number(meta["resolution"]) and meta["resolution"] > 0):
        bad.append("resolution")
    o = meta["origin"]
    if not (isinstance(o, list) and len(o) == 3 and all(map(_is_finite_number, o)) and o[2] == 0):
        bad.append("origin")
    if not (isinstance(meta["negate"], int) and meta["negate"] in (0, 1)):
        bad.append("negate")
    occ, free = meta["occupied_thresh"], meta["free_thresh"]
    for key, v in (("occupied_thresh", occ), ("free_thresh", free)):
        if not (_is_finite_number(v) and 0 <= v <= 1):
            bad.append(key)
    if not bad and not free < occ:
        bad.append("free_thresh")
    if "mode" in meta and meta["mode"] not in MODES:
        bad.append("mode")
    if not bad and meta["image"] != "map.pgm":
        bad.append("image")  # no such file
    return bad


# Random negate, thresholds and modes can read IMAGE's walls as free space: the check warns.
@pytest.mark.filterwarnings("ignore::acslam_env.world.MapSanityWarning")
@settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_random_yaml_values_load_exactly_when_valid(tmp_path, data):
    write_image(tmp_path)
    meta = {}
    for key, strategy in values_of.items():
        choice = data.draw(st.sampled_from(["good", "hostile", "absent"]), label=key)
        if choice == "good" and key in GOOD_YAML:
            meta[key] = GOOD_YAML[key]
        elif choice == "hostile" or (choice == "good" and key == "mode"):
            meta[key] = data.draw(strategy, label=f"{key} value")
    path = write_yaml(tmp_path, yaml.safe_dump(meta))
    meta = yaml.safe_load(path.read_text())  # what the loader sees (yaml's own types)
    bad = problems(meta)
    if not bad:
        grid = load_map(path)
        assert grid.resolution_m == float(meta["resolution"])
        assert grid.origin_xy_m == (float(meta["origin"][0]), float(meta["origin"][1]))
        return
    with pytest.raises(MAP_ERRORS) as err:
        load_map(path)
    message = str(err.value)
    assert str(path) in message
    # The message names one of the wrong keys (the first the loader checks).
    assert any(key in message for key in bad) or "missing.pgm" in message, (bad, message)


@FAST
@given(text=st.text(max_size=200))
def test_random_text_as_yaml_is_a_map_file_error(tmp_path, text):
    path = write_yaml(tmp_path, text)
    with pytest.raises(MAP_ERRORS, match=r"map yaml file|map image"):
        load_map(path)


@FAST
@given(blob=st.binary(max_size=200))
def test_random_bytes_as_yaml_is_a_map_file_error(tmp_path, blob):
    path = write_yaml(tmp_path, blob)
    with pytest.raises(MAP_ERRORS):
        load_map(path)


@FAST
@given(cut=st.integers(0, 200))
def test_truncated_yaml_is_a_map_file_error_or_a_map(tmp_path, cut):
    write_image(tmp_path)
    text = yaml.safe_dump(GOOD_YAML)
    path = write_yaml(tmp_path, text[:cut])
    try:
        grid = load_map(path)
    except MAP_ERRORS as err:
        assert str(path) in str(err)
    else:
        # Cut inside the last value at most (e.g. free_thresh 0.19 for 0.196): still a map.
        assert cut >= text.rindex("free_thresh") + len("free_thresh: 0.1")
        assert grid.shape == IMAGE.shape


@pytest.mark.parametrize("depth", [10, 2000])
def test_deeply_nested_yaml_is_a_map_file_error(tmp_path, depth):
    # PyYAML composes nested lists recursively: thousands deep, it overflows the stack.
    path = write_yaml(tmp_path, "resolution: " + "[" * depth + "]" * depth)
    with pytest.raises(MapFileError, match=r"resolution|nested too deeply"):
        load_map(path)


def _encoded(kind: str) -> bytes:
    if kind == "pgm":
        return f"P5\n{IMAGE.shape[1]} {IMAGE.shape[0]}\n255\n".encode() + IMAGE.tobytes()
    return cv2.imencode(f".{kind}", IMAGE)[1].tobytes()


@FAST
@given(
    kind=st.sampled_from(["pgm", "png"]), cut=st.integers(0, 400), garbage=st.binary(max_size=64)
)
@example(kind="pgm", cut=19, garbage=bytes(8))  # refilled to the full length: a valid image
def test_truncated_or_corrupt_images_are_a_map_file_error_or_the_map(tmp_path, kind, cut, garbage):
    full = _encoded(kind)
    image_name = f"corrupt.{kind}"
    path = write_yaml(tmp_path, yaml.safe_dump({**GOOD_YAML, "image": image_name}))
    write_image(tmp_path)
    expected = load_map(write_yaml(tmp_path, yaml.safe_dump(GOOD_YAML), "good.yaml"))
    for blob, truncated in ((full[:cut], True), (garbage, False), (full[:cut] + garbage, False)):
        (tmp_path / image_name).write_bytes(blob)
        try:
            grid = load_map(path)
        except MapFileError as err:
            assert image_name in str(err)
        else:
            # Anything that loads is a map; a truncated image never loads, only the whole one,
            # and it is the map. (Garbage after a cut can make a valid image of other pixels.)
            assert set(np.unique(grid.cells)) <= {FREE, OCCUPIED}
            if truncated:
                assert blob == full
                np.testing.assert_array_equal(grid.cells, expected.cells)


def test_an_image_beyond_the_decoders_size_limit_is_a_map_file_error(tmp_path):
    (tmp_path / "map.pgm").write_bytes(b"P5\n100000 100000\n255\n" + bytes(64))
    path = write_yaml(tmp_path, yaml.safe_dump(GOOD_YAML))
    with pytest.raises(MapFileError, match=r"map\.pgm"):
        load_map(path)


def test_an_image_path_that_is_a_folder_is_a_map_file_error(tmp_path):
    (tmp_path / "maps").mkdir()
    path = write_yaml(tmp_path, yaml.safe_dump({**GOOD_YAML, "image": "maps"}))
    with pytest.raises(MapFileError, match="is not a file"):
        load_map(path)


# ----------------------------------------------------------------------------- settings
NUMERIC = [
    f
    for f in fields(EnvConfig)
    if f.metadata["lo"] is not None
    and f.metadata["choices"] is None
    and f.metadata["choices_each"] is None
]
INTEGER = {
    f.name for f in NUMERIC if isinstance(f.default, int) and not isinstance(f.default, bool)
} | {"map_seed"}


def _within(f) -> st.SearchStrategy:
    lo, hi = f.metadata["lo"], f.metadata["hi"]
    if f.name in INTEGER:
        value = st.integers(int(lo), int(hi) if hi is not None else 10**12)
    else:
        value = st.floats(lo, hi if hi is not None else 1e12)
    if isinstance(f.default, tuple):
        return st.lists(value, min_size=len(f.default), max_size=len(f.default)).map(tuple)
    return value


def _outside(f) -> st.SearchStrategy:
    lo, hi = f.metadata["lo"], f.metadata["hi"]
    below = (
        st.integers(-(10**30), math.ceil(lo) - 1)
        if f.name in INTEGER
        else st.floats(max_value=lo, exclude_max=True, allow_nan=False, allow_infinity=False)
    )
    above = (
        []
        if hi is None
        else [
            st.integers(math.floor(hi) + 1, 10**400)
            if f.name in INTEGER
            else st.floats(min_value=hi, exclude_min=True, allow_nan=False, allow_infinity=False)
        ]
    )
    return st.one_of(below, *above)


@FAST
@given(data=st.data())
def test_numeric_settings_within_their_range_are_kept(data):
    f = data.draw(st.sampled_from(NUMERIC), label="setting")
    value = data.draw(_within(f), label="value")
    config = EnvConfig.from_kwargs(**{f.name: value})
    assert getattr(config, f.name) == value


@FAST
@given(data=st.data())
def test_numeric_settings_outside_their_range_name_the_setting_and_the_range(data):
    f = data.draw(st.sampled_from(NUMERIC), label="setting")
    value = data.draw(_outside(f), label="value")
    if isinstance(f.default, tuple):
        i = data.draw(st.integers(0, len(f.default) - 1), label="index")
        value = tuple(value if j == i else f.default[j] for j in range(len(f.default)))
    with pytest.raises(ConfigError, match=f"'{f.name}'.*allowed range"):
        EnvConfig.from_kwargs(**{f.name: value})


wrong_types = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=10),
    st.binary(max_size=4),
    st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not math.isfinite(v)),
    st.complex_numbers(max_magnitude=10),
    st.lists(st.integers(), max_size=5),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    arrays(np.float64, st.integers(0, 3)),
    st.integers(-(10**400), 10**400),
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(name=st.sampled_from([f.name for f in fields(EnvConfig)]), value=wrong_types)
def test_any_value_of_any_setting_is_a_config_or_a_config_error(name, value):
    try:
        config = EnvConfig.from_kwargs(**{name: value})
    except ConfigError as err:
        assert repr(name) in str(err) or f"{name}[" in str(err) or f"{name} has" in str(err)
    else:
        stored = getattr(config, name)
        if name in REAL and stored is not None:  # None: an optional setting left unset
            # finite, or +inf where the setting allows it (unknown_cost)
            assert math.isfinite(float(stored)) or (stored == math.inf and name in INF_OK)
        assert stored == value or np.array_equal(
            np.asarray(stored, dtype=object), np.asarray(value, dtype=object)
        )


REAL = [f.name for f in NUMERIC if f.name not in INTEGER and not isinstance(f.default, tuple)]
INF_OK = {f.name for f in fields(EnvConfig) if f.metadata["inf_ok"]}


@FAST
@given(name=st.sampled_from(REAL), value=st.integers(2**1024, 10**400))
def test_an_int_beyond_the_float_range_is_no_real_setting(name, value):
    # Such an int passes a range check by comparison, but overflows in the simulation's float
    # arithmetic.
    with pytest.raises(ConfigError, match=f"'{name}' must be a finite number"):
        EnvConfig.from_kwargs(**{name: value})


@FAST
@given(name=st.from_regex(r"[a-z_]{1,20}", fullmatch=True))
def test_unknown_setting_names_list_the_valid_ones(name):
    assume(name not in {f.name for f in fields(EnvConfig)})
    with pytest.raises(
        ConfigError, match=f"unknown setting '{name}'.*Valid settings: .*, num_robots, "
    ):
        EnvConfig.from_kwargs(**{name: 1})


@FAST
@given(value=st.integers(1, 32), as_type=st.sampled_from([np.int64, np.int32, np.uint8, int]))
def test_numpy_numbers_are_taken_as_python_numbers(value, as_type):
    assume(value <= np.iinfo(np.uint8).max or as_type is not np.uint8)
    config = EnvConfig.from_kwargs(
        num_robots=as_type(value),
        lidar_range_m=np.float32(4.5),
        odometry_alphas=np.array([0.1, 0.0, 0.2, 0.0]),
        start_poses=np.zeros((value, 3)) + np.arange(value)[:, None],
    )
    assert type(config.num_robots) is int and config.num_robots == value
    assert type(config.lidar_range_m) is float and config.odometry_alphas == (0.1, 0.0, 0.2, 0.0)
    assert config.start_poses[0] == (0.0, 0.0, 0.0) and len(config.start_poses) == value
    hash(config)


# Ranges of the random-env test: the settings' own ranges except where an extreme value only
# makes the episode slow (the property is about crashes, not speed).
ENV_SETTINGS = {
    "num_robots": st.integers(1, 4),
    "coordination": st.sampled_from(["async", "sync"]),
    "slam": st.sampled_from(["pose_graph", "odometry", "perfect"]),
    "map_merge": st.sampled_from(["known", "estimated"]),
    "merge_confidence": st.floats(0.0, 100.0),
    "merge_period_s": st.floats(0.1, 100.0),
    "max_time_s": st.floats(1.0, 20.0),
    "dt_s": st.floats(0.01, 1.0).filter(lambda v: v >= 0.05),
    "max_candidates": st.integers(1, 1024),
    "server_period_s": st.floats(0.01, 10.0),
    "server_capacity": st.integers(1, 64),
    "server_time_per_point_s": st.floats(0.0, 5.0),
    "lidar_beams": st.integers(1, 1024),
    "lidar_fov_rad": st.floats(0.01, 2 * math.pi),
    "lidar_range_m": st.floats(0.1, 100.0),
    "lidar_noise_std_m": st.floats(0.0, 1.0),
    "robot_radius_m": st.floats(0.01, 2.0),
    "max_speed_mps": st.floats(0.01, 10.0),
    "max_turn_rate_radps": st.floats(0.01, 20.0),
    "odometry_alphas": st.tuples(*[st.floats(0.0, 1.0)] * 4),
    "keyframe_distance_m": st.floats(0.01, 10.0).filter(lambda v: v >= 0.05),
    "keyframe_rotation_rad": st.floats(0.01, 2 * math.pi),
    "loop_closure_radius_m": st.floats(0.0, 50.0),
    "loop_closure_min_node_gap": st.integers(1, 100000),
    "loop_closure_probability": st.floats(0.0, 1.0),
    "loop_closure_separation": st.integers(1, 100000),
    "goal_tolerance_m": st.floats(0.01, 5.0),
    "goal_timeout_s": st.floats(1.0, 1000.0),
    "stuck_timeout_s": st.floats(1.0, 1000.0),
    "unknown_cost": st.floats(1.0, 1000.0),
    "frontier_min_radius_px": st.floats(0.0, 50.0),
    "frontier_detectors": st.lists(
        st.sampled_from(["opencv", "rrt_global", "rrt_local"]), min_size=1, max_size=3, unique=True
    ).map(tuple),
    "rrt_rate_hz": st.floats(0.0, 1000.0),
    "frontier_canny_high": st.floats(1.0, 1000.0),
    "candidate_merge_radius_m": st.floats(0.0, 10.0),
    "blacklist_radius_m": st.floats(0.0, 10.0),
    "info_radius_m": st.floats(0.05, 10.0),
    "done_coverage": st.floats(0.0, 1.0),
    "start_spread_m": st.floats(0.0, 50.0),
    "reward_travel_weight": st.floats(0.0, 100.0),
    "reward_uncertainty_weight": st.floats(0.0, 100.0),
    "obs_map_crop_px": st.integers(0, 128),
    "obs_map_crop_m": st.floats(0.5, 200.0),
}


@settings(max_examples=25, deadline=None, derandomize=True)
@given(data=st.data())
def test_random_valid_settings_give_a_working_episode_or_a_clear_error(data):
    chosen = data.draw(
        st.lists(st.sampled_from(sorted(ENV_SETTINGS)), max_size=12, unique=True), label="settings"
    )
    kwargs = {name: data.draw(ENV_SETTINGS[name], label=name) for name in chosen}
    env = acslam_env.parallel_env(map="small", **{"max_time_s": 10.0, **kwargs})
    try:
        obs, infos = env.reset(seed=0)
    except ConfigError as err:
        # Only the team's start can fail: a robot too big, or a team too big to start close.
        assert "robot" in str(err)
        return
    from acslam_env.testing import InvariantChecker

    checker = InvariantChecker(env, "random settings", coverage_drop_tolerance=0.05)
    checker.after_reset(obs, infos)
    while env.agents:
        actions = {a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()}
        checker.before_step(obs, actions)
        obs, rewards, terms, truncs, infos = env.step(actions)
        checker.after_step(obs, rewards, terms, truncs, infos)
    assert checker.time_s <= env.config.max_time_s + env.config.dt_s + 1e-6
