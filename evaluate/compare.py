"""Compare coordinators on one map: final coverage (mean ± std over seeds) per method and
coordination, and for ``acslam`` the share of frontier points its management removed.

    python -m evaluate.compare [--map hospital] [--robots 3] [--time 1200] [--seeds 5]
                               [--methods frontier mags acslam utility hungarian random]
                               [--coordination async sync] [--workers 2]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import acslam_env
import policies


def run_episode(map_name: str, robots: int, time_s: float, coordination: str, method: str,
                seed: int) -> dict:
    env = acslam_env.parallel_env(map=map_name, num_robots=robots, max_time_s=time_s,
                                  coordination=coordination)
    coordinator = policies.make(method)
    start = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    coordinator.reset(env)
    while env.agents:
        obs, _, _, _, infos = env.step(coordinator.act(obs, infos))
    info = next(iter(infos.values()))
    decisions = getattr(coordinator, "decisions", [])
    before = sum(d["points_before"] for d in decisions)
    after = sum(d["points_after"] for d in decisions)
    return {
        "method": method, "coordination": coordination, "seed": seed,
        "coverage": info["coverage"], "time_s": info["time_s"],
        "points_evaluated": env.unwrapped.server.points_evaluated,
        "reduction": 1.0 - after / before if before else float("nan"),
        "wall_s": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m evaluate.compare", description=__doc__)
    parser.add_argument("--map", default="hospital")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--time", type=float, default=1200.0)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--methods", nargs="+", default=list(policies.available()))
    parser.add_argument("--coordination", nargs="+", default=["async", "sync"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)

    jobs = [(args.map, args.robots, args.time, c, m, s)
            for c in args.coordination for m in args.methods for s in range(args.seeds)]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_episode, *zip(*jobs, strict=True)))
    print(f"{len(jobs)} episodes, {time.perf_counter() - start:.0f} s wall, "
          f"{args.workers} workers\n")
    print("| method | coordination | coverage mean | std | points evaluated | "
          "points removed by management | wall per episode [s] |")
    print("|---|---|---|---|---|---|---|")
    for c in args.coordination:
        for m in args.methods:
            rows = [r for r in results if r["method"] == m and r["coordination"] == c]
            cov = np.array([r["coverage"] for r in rows])
            red = np.array([r["reduction"] for r in rows])
            reduction = f"{np.nanmean(red):.0%}" if np.isfinite(red).any() else "–"
            print(f"| {m} | {c} | {cov.mean():.1%} | {cov.std(ddof=1) if len(cov) > 1 else 0:.1%}"
                  f" | {np.mean([r['points_evaluated'] for r in rows]):.0f} | {reduction} | "
                  f"{np.mean([r['wall_s'] for r in rows]):.0f} |")


if __name__ == "__main__":
    main()
