"""SLAM figures: ATE with and without loop closures on real episodes, with dead-reckoned or
scan-matched keyframe edges, and the cost of the pose-graph optimisation and of the
D-optimality criterion on a 2000-node graph.

    python -m evaluate slam_benchmark [--maps hospital willow_garage]
                                      [--time 1200] [--seeds 2] [--robots 3]
                                      [--method nearest] [--slam odometry pose_graph]
                                      [--keyframe-edges odometry] [--profile default]
                                      [--no-timings]

Dead reckoning against Open Karto's sequential scan matcher, 3 robots of ``frontier`` on the
AWS hospital for 600 s (issue 15)::

    python -m evaluate slam_benchmark --maps aws_hospital --robots 3 --time 600 --seeds 3 \\
        --method frontier --slam pose_graph --keyframe-edges odometry scan_match --no-timings
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import acslam_env
import policies
from acslam_env.cli_errors import program_name
from acslam_env.geometry import compose, relative, wrap_angle
from acslam_env.slam.d_optimality import graph_d_optimality
from acslam_env.slam.pose_graph import PoseGraph

from .episode import make_coordinator


def episode(
    map_name: str,
    slam: str,
    robots: int,
    time_s: float,
    seed: int,
    method: str = "nearest",
    **settings,
) -> dict:
    """One episode's SLAM figures; ``method`` a method spec of the sweeps (``nearest``: each
    robot to its nearest candidate; ``frontier``, ...); ``settings`` go to the env."""
    env = acslam_env.parallel_env(
        map=map_name, num_robots=robots, max_time_s=time_s, slam=slam, done_coverage=1.0, **settings
    )
    coordinator = make_coordinator(method, seed)
    start = time.perf_counter()
    outcome = policies.run_episode(env, coordinator, seed)
    info = next(iter(outcome.infos.values()))
    return {
        "ate_m": info["team_ate_m"],
        "closures": sum(r.slam.graph.num_loop_closures for r in env.sim.robots),
        "keyframes": sum(r.slam.graph.num_nodes for r in env.sim.robots),
        "coverage": info["coverage"],
        "sim_s": info["time_s"],
        "wall_s": time.perf_counter() - start,
    }


def rectangle_lap(width_m: float = 20.0, height_m: float = 30.0, step_m: float = 0.5):
    """True poses (M, 3) of one lap of a rectangle driven in ``step_m`` steps."""
    poses, x, y, yaw = [], 0.0, 0.0, 0.0
    for length in (width_m, height_m, width_m, height_m):
        for _ in range(round(length / step_m)):
            poses.append((x, y, yaw))
            x, y = x + step_m * np.cos(yaw), y + step_m * np.sin(yaw)
        yaw = float(wrap_angle(yaw + np.pi / 2))
    return np.array(poses)


def synthetic_graph(nodes: int = 2000, closures: int = 100, seed: int = 0) -> PoseGraph:
    """Laps of a 20 m x 30 m rectangle (200 keyframes a lap) from noisy odometry (the initial
    guess is dead reckoning), with ``closures`` closures to the same place on earlier laps."""
    rng = np.random.default_rng(seed)
    lap = rectangle_lap()
    truth = lap[np.arange(nodes) % len(lap)]
    odo_sigma, loop_sigma = np.array([0.02, 0.02, 0.005]), np.array([0.01, 0.01, 0.002])
    graph = PoseGraph()
    graph.add_node(truth[0])
    for k in range(1, nodes):
        z = relative(truth[k - 1], truth[k]) + rng.normal(0.0, odo_sigma)
        graph.add_node(compose(graph.poses[-1], z))
        graph.add_edge(k - 1, k, z, np.diag(1.0 / odo_sigma**2), "odometry")
    for j in rng.choice(np.arange(len(lap), nodes), size=closures, replace=False):
        i = int(j) - len(lap) * int(rng.integers(1, int(j) // len(lap) + 1))
        z = relative(truth[i], truth[j]) + rng.normal(0.0, loop_sigma)
        graph.add_edge(i, int(j), z, np.diag(1.0 / loop_sigma**2), "loop")
    return graph


def median_s(fn, runs: int = 5) -> float:
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog=f"{program_name('evaluate')} slam_benchmark", description=__doc__
    )
    parser.add_argument(
        "--maps",
        nargs="*",
        default=["hospital", "willow_garage"],
        help="map names or map_server yaml paths",
    )
    parser.add_argument("--time", type=float, default=1200.0)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument(
        "--method",
        default="nearest",
        help="coordinator, a method spec: nearest (each robot to its nearest "
        "candidate), frontier, acslam, ...",
    )
    parser.add_argument(
        "--slam",
        nargs="+",
        default=["odometry", "pose_graph"],
        choices=["odometry", "pose_graph", "perfect"],
    )
    parser.add_argument(
        "--keyframe-edges",
        nargs="+",
        default=["odometry"],
        choices=["odometry", "scan_match"],
        help="keyframe edge measurements to compare: odometry (dead reckoning) "
        "and/or scan_match (Open Karto's sequential scan matcher)",
    )
    parser.add_argument("--profile", default="default", help="env profile (default, ahmed2024)")
    parser.add_argument(
        "--no-timings", action="store_true", help="skip the optimiser and D-optimality timings"
    )
    args = parser.parse_args(argv)

    print(
        f"{args.robots} robots, {args.method}, {args.time:g} s, profile {args.profile}, "
        f"seeds 0-{args.seeds - 1}\n"
    )
    print(
        "| map | slam | keyframe edges | seed | team ATE [m] | loop closures | keyframes | "
        "coverage | wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for map_name in args.maps:
        ate = {}
        for edges in args.keyframe_edges:
            for slam in args.slam:
                runs = ate[slam, edges] = []
                for seed in range(args.seeds):
                    r = episode(
                        map_name,
                        slam,
                        args.robots,
                        args.time,
                        seed,
                        args.method,
                        profile=args.profile,
                        keyframe_edges=edges,
                    )
                    runs.append(r["ate_m"])
                    print(
                        f"| {Path(map_name).stem} | {slam} | {edges} | {seed} | "
                        f"{r['ate_m']:.3f} | {r['closures']} | {r['keyframes']} | "
                        f"{r['coverage']:.1%} | {r['wall_s']:.1f} |",
                        flush=True,
                    )
        for (slam, edges), runs in ate.items():
            print(
                f"| {Path(map_name).stem} | {slam} | {edges} | mean | {np.mean(runs):.3f} | | | | |"
            )
        for edges in args.keyframe_edges:
            if {("odometry", edges), ("pose_graph", edges)} <= set(ate):
                cut = 1 - np.mean(ate["pose_graph", edges]) / np.mean(ate["odometry", edges])
                print(
                    f"| {Path(map_name).stem} | {edges} edges: mean ATE cut by the pose "
                    f"graph: {cut:.0%} | | | | | | | |"
                )

    if args.no_timings:
        return

    graphs = [synthetic_graph(seed=seed) for seed in range(5)]
    optimise = []
    for graph in graphs:
        start = time.perf_counter()
        graph.optimize()
        optimise.append(time.perf_counter() - start)
    dopt = median_s(lambda: graph_d_optimality(graphs[0]))
    print(
        f"\n2000-node graph, 100 closures: optimisation {1e3 * statistics.median(optimise):.0f}"
        f" ms (median of 5 graphs, from dead reckoning), D-optimality {1e3 * dopt:.1f} ms "
        "(median of 5)"
    )


if __name__ == "__main__":
    main()
