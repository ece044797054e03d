"""Render ground-truth floor plans to PNG: ``python -m evaluate maps [MAP ...] --out DIR``.

With no MAP, renders every preset (into ``out/floor_plans`` unless ``--out`` says). Free space is
white, walls black, north up.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2

import acslam_env
from acslam_env.cli_errors import program_name
from acslam_env.rendering import map_image
from acslam_env.world import load_world


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog=f"{program_name('evaluate')} maps", description=__doc__)
    parser.add_argument("maps", nargs="*", help="preset names or map_server yaml paths")
    parser.add_argument("--out", type=Path, default=Path("out") / "floor_plans")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.maps or acslam_env.presets():
        world = load_world(name)
        path = args.out / f"{Path(name).stem}.png"
        cv2.imwrite(str(path), map_image(world.cells)[::-1])
        w, h = world.size_m
        print(f"{path}: {w:.1f} x {h:.1f} m, {world.free_area_m2():.0f} m² free")


if __name__ == "__main__":
    main()
