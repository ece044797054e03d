"""The pose-graph optimiser against GTSAM's, and its linear solvers against each other, on the
graphs of a real episode (issue 16's "incremental solver" lever, weighed).

    python -m evaluate pose_graph_backends [--map willow_garage] [--time 1200] [--robots 3]
                                           [--method acslam] [--seed 0] [--solvers]

One episode is run with every ``PoseGraph.optimize`` call recorded (the graph as it stood: its
poses before the call, its edges, the tolerance, and the poses after), so the problems are the
ones the simulation solves, at loop closures, in order. Each is then solved again by

- **ours**: ``PoseGraph.optimize`` (sparse Levenberg-Marquardt, SuperLU), its time in the episode;
- **GTSAM batch LM**: ``gtsam.LevenbergMarquardtOptimizer`` on the whole graph from the same
  initial poses, the same relative tolerance;
- **GTSAM iSAM2**: one ``gtsam.ISAM2`` per robot, fed at each closure the nodes and edges added
  since its last update (QR factorisation; ``relinearizeSkip`` 1, threshold 0.01: the most
  exact settings tried), the incremental smoother of Kaess et al., IJRR 2012.

Node 0 is held by a constrained prior (our gauge). GTSAM's ``BetweenFactorPose2`` measures the
error in SE(2)'s exponential coordinates, ours in (x, y, θ) (Grisetti et al.), so every solution
is scored by *our* χ² and reported as a ratio to ours (1.0: as good). Needs ``pip install gtsam``
(not a dependency of acslam-env).

With ``--solvers``, each problem is solved again by ``PoseGraph.optimize`` with each exact linear
solver in its Levenberg-Marquardt loop (``compare_solvers``): ``superlu`` (today's: SciPy's
SuperLU, a fresh ordering at every iteration), ``ldlt`` (ours: compiled LDLᵀ, symbolic analysis
once per call, the graph's node order), and, where installed (``pip install qdldl cholespy``),
``superlu_reused`` (SuperLU's column permutation of the first iteration kept, later iterations
factorise the permuted matrix with ``permc_spec="NATURAL"``), ``qdldl`` (AMD once, numeric-only
refactorisation at each iteration) and ``cholespy`` (CHOLMOD, analysed and factorised at each
iteration). Reported: time per call and χ² relative to superlu's, |χ² - χ²_superlu| / χ²_superlu,
and whether a second solve gives the same bits.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import time
from collections.abc import Iterator
from dataclasses import dataclass
from unittest import mock

import numpy as np
import scipy.sparse.linalg as spla

import acslam_env
import policies
from acslam_env.cli_errors import program_name
from acslam_env.slam import linear_solvers
from acslam_env.slam.normal_equations import SystemPattern, chi2_of, edge_errors
from acslam_env.slam.pose_graph import PoseGraph

from .episode import make_coordinator


@dataclass(frozen=True)
class Problem:
    """One ``PoseGraph.optimize`` call of an episode: the graph as it stood, and what it gave.

    Attributes:
        graph_id: which robot's graph (``id`` of the graph, distinct within one episode).
        before / after: (N, 3) poses [m, m, rad] before and after the call.
        edge_i, edge_j: (E,) node indices; edge_z: (E, 3) measurements; edge_info: (E, 3, 3).
        tolerance: the call's ``tolerance``; time_s: its wall time [s].
    """

    graph_id: int
    before: np.ndarray
    after: np.ndarray
    edge_i: np.ndarray
    edge_j: np.ndarray
    edge_z: np.ndarray
    edge_info: np.ndarray
    tolerance: float
    time_s: float

    def chi2(self, poses: np.ndarray) -> float:
        """χ² of ``poses`` under this problem's edges (our error, ``PoseGraph.chi2``)."""
        return chi2_of(edge_errors(poses, self.edge_i, self.edge_j, self.edge_z), self.edge_info)

    def graph_before(self) -> PoseGraph:
        """A new ``PoseGraph``: the graph as it stood before the call (``before``, the edges)."""
        graph = PoseGraph()
        for pose in self.before:
            graph.add_node(pose)
        for i, j, z, info in zip(
            self.edge_i, self.edge_j, self.edge_z, self.edge_info, strict=True
        ):
            graph.add_edge(int(i), int(j), z, info)
        return graph


@contextlib.contextmanager
def recording_optimize() -> Iterator[list[Problem]]:
    """Within the block, every ``PoseGraph.optimize`` call is recorded into the list yielded."""
    problems: list[Problem] = []
    optimize = PoseGraph.optimize

    def recorded(
        graph: PoseGraph, max_iterations: int = 20, tolerance: float = 1e-6, solver: str = "superlu"
    ):
        before = graph.poses.copy()
        start = time.perf_counter()
        result = optimize(graph, max_iterations, tolerance, solver)
        problems.append(
            Problem(
                id(graph),
                before,
                graph.poses.copy(),
                graph.edge_i.copy(),
                graph.edge_j.copy(),
                graph.edge_z.copy(),
                graph.edge_info.copy(),
                tolerance,
                time.perf_counter() - start,
            )
        )
        return result

    PoseGraph.optimize = recorded
    try:
        yield problems
    finally:
        PoseGraph.optimize = optimize


def episode_problems(
    map_name: str, robots: int, time_s: float, method: str, seed: int
) -> list[Problem]:
    """The optimisation problems of one episode, in the order it solved them."""
    env = acslam_env.parallel_env(map=map_name, num_robots=robots, max_time_s=time_s)
    with recording_optimize() as problems:
        policies.run_episode(env, make_coordinator(method, seed), seed)
    return problems


def _factors(gtsam, problem: Problem, first_edge: int = 0):
    graph = gtsam.NonlinearFactorGraph()
    for k in range(first_edge, len(problem.edge_i)):
        graph.add(
            gtsam.BetweenFactorPose2(
                int(problem.edge_i[k]),
                int(problem.edge_j[k]),
                gtsam.Pose2(*problem.edge_z[k]),
                gtsam.noiseModel.Gaussian.Information(problem.edge_info[k]),
            )
        )
    return graph


def _values(gtsam, poses: np.ndarray, first_node: int = 0):
    values = gtsam.Values()
    for i in range(first_node, len(poses)):
        values.insert(i, gtsam.Pose2(*poses[i]))
    return values


def _poses(estimate, n: int) -> np.ndarray:
    return np.array([[p.x(), p.y(), p.theta()] for p in (estimate.atPose2(i) for i in range(n))])


def compare(problems: list[Problem]) -> dict[str, dict[str, np.ndarray]]:
    """Per back end (``ours``, ``gtsam_lm``, ``isam2``): ``time_s`` and ``chi2_ratio`` (our χ²
    of its solution over our χ² of ours) per problem."""
    import gtsam

    gauge = gtsam.noiseModel.Constrained.All(3)
    params = gtsam.ISAM2Params()
    params.setFactorization("QR")
    params.relinearizeSkip = 1
    params.setRelinearizeThreshold(0.01)
    smoothers: dict[int, list] = {}  # graph_id -> [ISAM2, nodes fed, edges fed]
    out = {name: {"time_s": [], "chi2_ratio": []} for name in ("ours", "gtsam_lm", "isam2")}
    for p in problems:
        n, ours_chi2 = len(p.before), max(p.chi2(p.after), 1e-300)
        out["ours"]["time_s"].append(p.time_s)
        out["ours"]["chi2_ratio"].append(1.0)

        graph = _factors(gtsam, p)
        graph.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(*p.before[0]), gauge))
        lm = gtsam.LevenbergMarquardtParams()
        lm.setRelativeErrorTol(p.tolerance)
        lm.setMaxIterations(20)
        start = time.perf_counter()
        estimate = gtsam.LevenbergMarquardtOptimizer(graph, _values(gtsam, p.before), lm).optimize()
        out["gtsam_lm"]["time_s"].append(time.perf_counter() - start)
        out["gtsam_lm"]["chi2_ratio"].append(p.chi2(_poses(estimate, n)) / ours_chi2)

        state = smoothers.get(p.graph_id)
        start = time.perf_counter()
        if state is None:
            state = smoothers[p.graph_id] = [gtsam.ISAM2(params), 0, 0]
            new_factors = graph  # the gauge with every edge so far
        else:
            new_factors = _factors(gtsam, p, state[2])
        state[0].update(new_factors, _values(gtsam, p.before, state[1]))
        estimate = state[0].calculateEstimate()
        out["isam2"]["time_s"].append(time.perf_counter() - start)
        out["isam2"]["chi2_ratio"].append(p.chi2(_poses(estimate, n)) / ours_chi2)
        state[1], state[2] = n, len(p.edge_i)
    return {name: {k: np.asarray(v) for k, v in d.items()} for name, d in out.items()}


class _SuperLUReused:
    """SuperLU with the column permutation of its first factorisation kept: later iterations
    factorise the permuted matrix in natural order (the ordering computed once per call)."""

    def __init__(self, pattern: SystemPattern) -> None:
        self.pattern, self.perm = pattern, None

    def solve(self, h_data: np.ndarray, lam: float, rhs: np.ndarray) -> np.ndarray | None:
        m = self.pattern.damped(h_data, lam)
        options = {"diag_pivot_thresh": 0.0, "options": {"SymmetricMode": True}}
        try:
            if self.perm is None:
                lu = spla.splu(m, permc_spec="MMD_AT_PLUS_A", **options)
                self.perm = lu.perm_c
                x = lu.solve(rhs)
            else:
                p = self.perm
                lu = spla.splu(m[p][:, p].tocsc(), permc_spec="NATURAL", **options)
                x = np.empty_like(rhs)
                x[p] = lu.solve(rhs[p])
        except RuntimeError:
            return None
        return x if np.isfinite(x).all() else None


class _QDLDL:
    """qdldl: AMD ordering and symbolic analysis at the first iteration, ``update`` (numeric
    refactorisation only) at the later ones."""

    def __init__(self, pattern: SystemPattern) -> None:
        self.pattern, self.solver = pattern, None

    def solve(self, h_data: np.ndarray, lam: float, rhs: np.ndarray) -> np.ndarray | None:
        import qdldl

        data = h_data.copy()
        data[self.pattern.diagonal] += lam
        m = self.pattern.matrix(data)
        try:
            if self.solver is None:
                self.solver = qdldl.Solver(m)
            else:
                self.solver.update(m)
            x = self.solver.solve(rhs)
        except ValueError:
            return None
        return x if np.isfinite(x).all() else None


class _Cholespy:
    """cholespy (CHOLMOD's supernodal Cholesky): analysed and factorised at every iteration."""

    def __init__(self, pattern: SystemPattern) -> None:
        self.pattern = pattern

    def solve(self, h_data: np.ndarray, lam: float, rhs: np.ndarray) -> np.ndarray | None:
        from cholespy import CholeskySolverD, MatrixType

        data = h_data.copy()
        data[self.pattern.diagonal] += lam
        p = self.pattern
        try:
            chol = CholeskySolverD(
                p.size, p.indptr.astype(np.int32), p.indices, data, MatrixType.CSC
            )
        except (ValueError, RuntimeError):
            return None
        x = np.zeros_like(rhs)
        chol.solve(np.ascontiguousarray(rhs), x)
        return x if np.isfinite(x).all() else None


_MEASURED_SOLVERS = {
    "superlu_reused": (_SuperLUReused, "scipy"),
    "qdldl": (_QDLDL, "qdldl"),
    "cholespy": (_Cholespy, "cholespy"),
}


def compare_solvers(
    problems: list[Problem], solvers: tuple[str, ...] | None = None
) -> dict[str, dict[str, np.ndarray]]:
    """Per linear solver: ``time_s`` of each problem's ``optimize``, ``chi2_rel`` (its final χ²
    relative to superlu's) and ``deterministic`` (a second solve gives the same poses, bit for
    bit). ``solvers``: default, ours (``POSE_GRAPH_SOLVERS``) and the installed measured ones."""
    if solvers is None:
        solvers = linear_solvers.POSE_GRAPH_SOLVERS + tuple(
            name
            for name, (_, package) in _MEASURED_SOLVERS.items()
            if importlib.util.find_spec(package) is not None
        )
    extra = {name: _MEASURED_SOLVERS[name][0] for name in solvers if name in _MEASURED_SOLVERS}
    out = {name: {"time_s": [], "chi2_rel": [], "deterministic": []} for name in solvers}
    with mock.patch.dict(linear_solvers.LINEAR_SOLVERS, extra):
        for p in problems:
            reference = None
            for name in dict.fromkeys(("superlu", *solvers)):  # superlu first: the reference
                runs = []
                for _ in range(2):
                    graph = p.graph_before()
                    start = time.perf_counter()
                    graph.optimize(tolerance=p.tolerance, solver=name)
                    runs.append((time.perf_counter() - start, graph.chi2(), graph.poses.copy()))
                if reference is None:
                    reference = max(runs[0][1], 1e-300)
                if name not in out:
                    continue
                out[name]["time_s"].append(min(runs[0][0], runs[1][0]))
                out[name]["chi2_rel"].append(abs(runs[0][1] - reference) / reference)
                out[name]["deterministic"].append(runs[0][2].tobytes() == runs[1][2].tobytes())
    return {name: {k: np.asarray(v) for k, v in d.items()} for name, d in out.items()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog=f"{program_name('evaluate')} pose_graph_backends",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--map", default="willow_garage", help="map name or map_server yaml")
    parser.add_argument("--time", type=float, default=1200.0, help="simulated seconds")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--method", default="acslam", help="coordinator (a method spec)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--solvers",
        action="store_true",
        help="compare the exact linear solvers (compare_solvers), not GTSAM",
    )
    args = parser.parse_args(argv)
    if not args.solvers and importlib.util.find_spec("gtsam") is None:
        parser.error("needs GTSAM's Python package: pip install gtsam")

    problems = episode_problems(args.map, args.robots, args.time, args.method, args.seed)
    nodes = max((len(p.before) for p in problems), default=0)
    print(
        f"{args.map}, {args.robots} robots, {args.method}, {args.time:g} s, seed {args.seed}: "
        f"{len(problems)} optimisations, graphs of up to {nodes} nodes\n"
    )
    if args.solvers:
        print(
            "| solver | total [s] | median [ms] | χ² rel. to superlu: median | max | "
            "deterministic |"
        )
        print("|---|---|---|---|---|---|")
        for name, r in compare_solvers(problems).items():
            t, q = r["time_s"], r["chi2_rel"]
            print(
                f"| {name} | {t.sum():.3f} | {1e3 * np.median(t):.2f} | {np.median(q):.1e} | "
                f"{q.max():.1e} | {bool(r['deterministic'].all())} |"
            )
        return
    print("| back end | total [s] | median [ms] | χ² / ours: median | p90 | max |")
    print("|---|---|---|---|---|---|")
    for name, r in compare(problems).items():
        t, q = r["time_s"], r["chi2_ratio"]
        print(
            f"| {name} | {t.sum():.2f} | {1e3 * np.median(t):.2f} | {np.median(q):.4f} | "
            f"{np.percentile(q, 90):.4f} | {q.max():.4f} |"
        )


if __name__ == "__main__":
    main()
