"""The README's invariant check passes on the default env of every shipped floor plan.

``check_episode_invariants(env, coordinator, seed=0)`` with its default tolerance must not fail on
a correct env: coverage may dip a little when scans move or cells are re-classified (the checker's
docstring), but a fall of more than ``COVERAGE_DROP_TOLERANCE`` in one step is a broken map.
"""

from __future__ import annotations

import pytest

import acslam_env
import policies
from acslam_env.testing import COVERAGE_DROP_TOLERANCE, InvariantError, check_episode_invariants

SHIPPED = ("willow_garage", "aws_hospital", "aws_bookstore", "aws_small_house")


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_the_readme_call_passes_on_every_shipped_map(name):
    # The README's call, shortened to 240 s (Willow Garage's first coverage dip, which a zero
    # tolerance would fail, comes within the first ten decisions).
    env = acslam_env.parallel_env(map=name, max_time_s=240.0)
    checker = check_episode_invariants(env, policies.make("frontier"), seed=0)
    assert checker.steps >= 1 and 0.0 < checker.coverage <= 1.0
    assert all(0.0 < drop <= COVERAGE_DROP_TOLERANCE for _, drop in checker.coverage_drops)


def test_a_fall_beyond_the_tolerance_names_it_with_readable_digits():
    env = acslam_env.parallel_env(map="small", max_time_s=30.0)
    checker = acslam_env.testing.InvariantChecker(env, "tiny fall", coverage_drop_tolerance=0.0)
    checker.coverage = 0.047153  # as if the last step had seen this much
    info = {
        "coverage": 0.047124,
        "explored_m2": 1.0,
        "time_s": 1.0,
        "ate_m": 0.0,
        "team_ate_m": 0.0,
        "candidates_xy_m": [],
    }
    with pytest.raises(InvariantError) as raised:
        checker._check_infos({"robot_0": info})
    message = str(raised.value)
    # 0.047153 - 0.047124 = 2.9e-05: four fixed decimals would print it as "0.0000".
    assert "by 2.9e-05, 0.0029 percentage points; tolerance 0" in message
