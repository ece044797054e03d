"""A robot's own map just before and just after the loop closure that corrected it most:
``python -m evaluate loop_closure_frames [--map hospital] [--time 600] --out DIR``."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

import acslam_env
import policies
from acslam_env.cli_errors import program_name
from acslam_env.rendering import draw_robot_map

from . import probes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog=f"{program_name('evaluate')} loop_closure_frames", description=__doc__
    )
    parser.add_argument("--map", default="hospital")
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--time", type=float, default=600.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out"))
    args = parser.parse_args(argv)

    env = acslam_env.parallel_env(
        map=args.map, num_robots=args.robots, max_time_s=args.time, slam="pose_graph"
    )
    sim = env.unwrapped.sim
    best = {"shift_m": 0.0}

    def capture(stage: str, move_scans):
        # The map rebuild (probes.STAGES) takes the robot's map first.
        def moved(lmap, *args, **kwargs):
            index = next(r.index for r in sim.robots if r.map is lmap)
            # The map still holds the drifted scans; the graph is already optimised.
            before = draw_robot_map(sim, index)
            shift = sim.robots[index].slam.last_correction_m
            placed = move_scans(lmap, *args, **kwargs)
            if shift > best["shift_m"]:
                best.update(
                    shift_m=shift,
                    robot=index,
                    time_s=sim.time_s,
                    before=before,
                    after=draw_robot_map(sim, index),
                )
            return placed

        return moved

    with probes.wrapped(["map_rebuild"], capture):
        policies.run_episode(env, policies.make("nearest"), args.seed)
    if "before" not in best:
        print("no loop closure in this episode")
        return
    # The corrected map's seen box may differ from the drifted one: pad both to one height.
    height = max(best["before"].shape[0], best["after"].shape[0])
    panels = [
        np.pad(p, ((0, height - p.shape[0]), (0, 0), (0, 0)), constant_values=255)
        for p in (best["before"], best["after"])
    ]
    gap = np.full((height, 8, 3), 255, np.uint8)
    side_by_side = np.hstack([panels[0], gap, panels[1]])
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"loop_closure_{Path(args.map).stem}.png"
    cv2.imwrite(str(path), cv2.cvtColor(side_by_side, cv2.COLOR_RGB2BGR))
    print(
        f"robot_{best['robot']} at t = {best['time_s']:.0f} s: the closure moved keyframes by "
        f"up to {best['shift_m']:.2f} m; before | after: {path}"
    )


if __name__ == "__main__":
    main()
