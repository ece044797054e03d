"""SE(2) poses: the one-pose fast path gives the array path's bits, and the maths is right."""

import math

import numpy as np
import pytest

from acslam_env.geometry import compose, inverse, relative, wrap_angle


def _poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = np.column_stack(
        [
            rng.uniform(-60, 60, n),
            rng.uniform(-60, 60, n),
            rng.uniform(-4 * math.pi, 4 * math.pi, n),
        ]
    )
    # Angles where wrapping decides the result: on and next to +-pi, zero, and -0.0.
    edge = np.array(
        [
            math.pi,
            -math.pi,
            np.nextafter(math.pi, 0),
            np.nextafter(-math.pi, 0),
            0.0,
            -0.0,
            2 * math.pi,
            1e-300,
        ]
    )
    poses[: min(n, len(edge)), 2] = edge[:n]
    return poses


@pytest.mark.parametrize("fn", [compose, relative])
def test_one_pose_matches_the_array_path_bit_for_bit(fn):
    a, b = _poses(4000, 0), _poses(4000, 1)[::-1].copy()
    batched = fn(a, b)  # (N, 3): the NumPy path
    one = np.array([fn(a[k], b[k]) for k in range(len(a))])  # (3,) each: the float path
    assert one.dtype == np.float64
    assert np.array_equal(one.view(np.int64), batched.view(np.int64))  # the same bits, -0.0 too


def test_inverse_one_pose_matches_the_array_path_bit_for_bit():
    a = _poses(4000, 2)
    one = np.array([inverse(p) for p in a])
    assert np.array_equal(one.view(np.int64), inverse(a).view(np.int64))


def test_known_poses():
    # A robot at (1, 2) facing +y; a point 1 m ahead of it is at (1, 3) facing +y.
    a = np.array([1.0, 2.0, math.pi / 2])
    np.testing.assert_allclose(
        compose(a, np.array([1.0, 0.0, 0.0])), [1.0, 3.0, math.pi / 2], atol=1e-12
    )
    # ⊖a ⊕ a is the identity; the inverse of a pose at (1, 2) facing +y is (-2, 1) facing -y.
    np.testing.assert_allclose(relative(a, a), [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(inverse(a), [-2.0, 1.0, -math.pi / 2], atol=1e-12)
    # Yaws wrap to [-pi, pi): pi itself reads as -pi.
    assert (
        compose(np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 0.0, math.pi / 2]))[2] == -math.pi
    )
    assert float(wrap_angle(3 * math.pi)) == -math.pi


def test_other_inputs_keep_the_array_path():
    # Lists and integer arrays take the array path (as float64); batches broadcast.
    assert np.array_equal(compose([1, 2, 0], [1, 0, 0]), np.array([2.0, 2.0, 0.0]))
    assert np.array_equal(
        compose(np.array([1, 2, 0]), np.array([1, 0, 0])), np.array([2.0, 2.0, 0.0])
    )
    out = relative(_poses(5, 3), _poses(1, 4)[0])
    assert out.shape == (5, 3)
