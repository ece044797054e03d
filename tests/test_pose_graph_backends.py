"""The recording of ``evaluate.pose_graph_backends``: the problems it keeps are the ones solved."""

import numpy as np
import pytest

from acslam_env.slam.pose_graph import PoseGraph
from evaluate.pose_graph_backends import compare, compare_solvers, recording_optimize
from evaluate.slam_benchmark import synthetic_graph


def test_a_recorded_problem_solves_again_to_the_same_poses():
    graph = synthetic_graph(nodes=400, closures=20, seed=3)
    start = graph.poses.copy()
    with recording_optimize() as problems:
        graph.optimize(tolerance=1e-5)
    assert PoseGraph.optimize.__name__ == "optimize"  # unpatched after the block
    (problem,) = problems
    np.testing.assert_array_equal(problem.before, start)
    np.testing.assert_array_equal(problem.after, graph.poses)
    assert problem.tolerance == 1e-5 and problem.time_s > 0
    again = problem.graph_before()
    again.optimize(tolerance=problem.tolerance)
    np.testing.assert_array_equal(again.poses, problem.after)
    # Dead reckoning is far worse than the optimum it reached.
    assert problem.chi2(problem.before) > 100 * problem.chi2(problem.after)


def test_gtsam_batch_lm_reaches_our_optimum():
    pytest.importorskip("gtsam")
    graph = synthetic_graph(nodes=400, closures=20, seed=3)
    with recording_optimize() as problems:
        graph.optimize(tolerance=1e-6)
    result = compare(problems)
    assert result["ours"]["chi2_ratio"].tolist() == [1.0]
    # The same minimum (their error is measured in SE(2)'s exponential coordinates, ours in
    # x, y, θ: the optima differ by far less than 1 % of χ²).
    assert abs(result["gtsam_lm"]["chi2_ratio"][0] - 1.0) < 0.01
    assert result["isam2"]["chi2_ratio"][0] < 1.5


def test_the_solver_comparison_scores_every_solver_against_superlu():
    graph = synthetic_graph(nodes=400, closures=20, seed=3)
    with recording_optimize() as problems:
        graph.optimize(tolerance=1e-5)
    result = compare_solvers(problems, ("superlu", "ldlt", "superlu_reused"))
    assert result["superlu"]["chi2_rel"].tolist() == [0.0] * len(problems)
    for name in ("ldlt", "superlu_reused"):
        assert (result[name]["chi2_rel"] < 1e-6).all()
        assert result[name]["deterministic"].all() and (result[name]["time_s"] > 0).all()
