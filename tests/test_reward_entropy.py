"""The multi-robot code's entropy variant (``acslam_env.reward.entropy``), by hand."""

import math

import numpy as np
import pytest

from acslam_env.reward import entropy_variant_reward, mean_ray_entropy, ray_cells
from acslam_env.reward.entropy import digits_before_decimal

# ------------------------------------------------------------------- (d) entropy variant


def test_entropy_variant_by_hand():
    # digits(123.4) = 3, so 10³: 123.4 + (1 - 0.25) · 1000 + exp(-0.6 · 2).
    assert entropy_variant_reward(123.4, 0.25, 2.0) == pytest.approx(
        123.4 + 750.0 + math.exp(-1.2), rel=1e-14
    )
    assert entropy_variant_reward(0.5, 1.0, 0.0) == pytest.approx(0.5 + 0.0 + 1.0)


@pytest.mark.parametrize(
    ("x", "digits"),
    [
        (123.4, 3),
        (0.5, 1),
        (9.99, 1),
        (10.0, 2),
        (-12.5, 3),
        (1e16, 5),
        (1.5e16, 1),
    ],
)
def test_digits_as_the_public_code_counts_them(x, digits):
    assert digits_before_decimal(x) == digits


# -------------------------------------------------------------------- (e) ray entropy


def binary_entropy(p):
    return -(p * math.log2(p) + (1 - p) * math.log2(1 - p))


def test_ray_entropy_on_a_hand_made_strip():
    res = 0.05
    strip = np.zeros((3, 20), dtype=np.float32)  # row 1 is the ray's row
    a, b = (0.5 * res, 1.5 * res), (9.5 * res, 1.5 * res)  # cells (1, 0) .. (1, 9): 10 cells
    assert mean_ray_entropy(strip, res, (0.0, 0.0), a, b) == pytest.approx(1.0)
    known = binary_entropy(1 / (1 + math.exp(-5)))  # ≈ 0.058 bits at log-odds ±5
    strip[1, :10] = [5, -5] * 5
    assert mean_ray_entropy(strip, res, (0.0, 0.0), a, b) == pytest.approx(known, rel=1e-6)
    strip[1, 5:10] = 0.0  # half the ray unknown again
    assert mean_ray_entropy(strip, res, (0.0, 0.0), a, b) == pytest.approx(
        (5 * known + 5 * 1.0) / 10, rel=1e-6
    )
    # The public code's cell model: known cells p = 0.45, unknown p = 0.1.
    assert mean_ray_entropy(
        strip, res, (0.0, 0.0), a, b, cell_model="public_code"
    ) == pytest.approx((5 * binary_entropy(0.45) + 5 * binary_entropy(0.1)) / 10, rel=1e-12)
    # Cells off the grid count as unknown: 10 cells inside (5 known), 10 outside.
    off = (19.5 * res, 1.5 * res)
    strip[1, 10:] = 0.0
    assert mean_ray_entropy(strip[:, :10], res, (0.0, 0.0), a, off) == pytest.approx(
        (5 * known + 15 * 1.0) / 20, rel=1e-6
    )


def test_ray_cells_walk_4_connected_from_end_to_end():
    cells = ray_cells((0, 0), (2, 5))
    assert len(cells) == 1 + 2 + 5
    np.testing.assert_array_equal(cells[0], [0, 0])
    np.testing.assert_array_equal(cells[-1], [2, 5])
    assert (np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1).all()
