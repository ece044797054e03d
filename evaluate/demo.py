"""A short demo episode: robots explore with ``policies.make("nearest")`` (each to its nearest
candidate, no coordination); writes a PNG of the final merged map and prints the coverage over
time."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2

import acslam_env
import policies
from acslam_env.cli_errors import program_name


def run(map_name: str, robots: int, time_s: float, seed: int, out: Path) -> None:
    env = acslam_env.parallel_env(
        map=map_name, num_robots=robots, max_time_s=time_s, render_mode="rgb_array"
    )
    start = time.perf_counter()
    next_report_s = [0.0]

    def progress(transition: policies.Transition) -> None:
        """A line about every tenth of the episode, at the decisions it goes on from."""
        info = next(iter(transition.infos.values()), None)
        if env.agents and info is not None and info["time_s"] >= next_report_s[0]:
            print(
                f"  t = {info['time_s']:6.0f} s   coverage {info['coverage']:6.1%}   "
                f"explored {info['explored_m2']:7.1f} m²"
            )
            next_report_s[0] += max(time_s / 10, 1.0)

    outcome = policies.run_episode(env, policies.make("nearest"), seed, listeners=[progress])
    steps = outcome.decisions
    info = next(iter(outcome.infos.values()))
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"demo_{Path(map_name).stem}_{robots}robots_seed{seed}.png"
    cv2.imwrite(str(path), cv2.cvtColor(env.render(), cv2.COLOR_RGB2BGR))
    print(
        f"{map_name}, {robots} robots, seed {seed}: coverage {info['coverage']:.1%} "
        f"({info['explored_m2']:.0f} m² explored) after {info['time_s']:.0f} s simulated, "
        f"{steps} decisions, {time.perf_counter() - start:.1f} s wall"
    )
    print(f"final merged map: {path}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog=f"{program_name('evaluate')} demo", description=__doc__)
    parser.add_argument("--map", default="small", help="preset name or map_server yaml")
    parser.add_argument("--robots", type=int, default=2)
    parser.add_argument("--time", type=float, default=300.0, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out"))
    args = parser.parse_args(argv)
    run(args.map, args.robots, args.time, args.seed, args.out)
