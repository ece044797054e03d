"""``python -m evaluate replay``: a GIF or MP4 of one episode, from the env's ``rgb_array`` frames.

    python -m evaluate replay --map aws_hospital --robots 3 --method acslam --seed 0 \\
        --time 600 --out out/replay/hospital.gif [--fps 8] [--period 5] [--max-side 480]

One frame per decision step (``env.render()`` after each ``step``: the merged map, the robots'
true and estimated poses, trajectories, pose graphs, goals and the candidates), or, with
``--period S``, the first frame of each S simulated seconds, so that the video's time runs
evenly; each frame is scaled so that its longer side is at most ``--max-side`` pixels and gets a
banner with the simulated time, the coverage of the reachable free area, and the episode's map,
robots, method and seed. The last frame is held for a second and a half.

The format follows the file name: ``.gif`` (Pillow, which the eval extra brings with
matplotlib) or ``.mp4`` (H.264 through imageio's ffmpeg: ``pip install 'acslam-env[video]'``).
A bad option prints one ``error: ...`` line and exits with status 2, an output file that
cannot be written with status 1, as the rest of ``python -m evaluate``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

import acslam_env
from acslam_env.cli_errors import program_name, run_command
from acslam_env.errors import ConfigError
from acslam_env.rendering import CANDIDATE_COLOUR, LOOP_EDGE_COLOUR, ROBOT_COLOURS

FORMATS = (".gif", ".mp4")
HOLD_LAST_S = 1.5  # the last frame stays this long [s of video]
_BANNER_RGB = (255, 255, 255)
_TEXT_RGB = (0, 0, 0)


@dataclass
class Replay:
    """What ``record`` wrote."""

    path: Path
    frames: int  # distinct frames (the held last one counted once)
    decisions: int
    time_s: float  # simulated time at the end [s]
    coverage: float  # final coverage of the reachable free area, in [0, 1]
    wall_s: float


def annotate(
    frame: np.ndarray, time_s: float, coverage: float, label: str, max_side_px: int
) -> np.ndarray:
    """``frame`` scaled to at most ``max_side_px`` on its longer side, under a banner of two
    lines: the time [s] and coverage, then ``label``."""
    h, w = frame.shape[:2]
    if max(h, w) > max_side_px:
        f = max_side_px / max(h, w)
        frame = cv2.resize(
            frame, (max(1, round(w * f)), max(1, round(h * f))), interpolation=cv2.INTER_AREA
        )
    lines = (f"t = {time_s:4.0f} s   coverage {coverage:5.1%}", label)
    w = frame.shape[1]
    font = cv2.FONT_HERSHEY_SIMPLEX
    # The largest font (up to 0.5) that fits each line in the frame's width.
    scale = min(
        0.5, *(0.5 * (w - 8) / max(1, cv2.getTextSize(t, font, 0.5, 1)[0][0]) for t in lines)
    )
    line_h = max(8, round(22 * scale / 0.5))
    banner = np.full((line_h * len(lines) + 6, w, 3), _BANNER_RGB, dtype=np.uint8)
    for i, text in enumerate(lines):
        cv2.putText(banner, text, (4, line_h * (i + 1)), font, scale, _TEXT_RGB, 1, cv2.LINE_AA)
    return np.ascontiguousarray(np.vstack([banner, frame]))


class _GifWriter:
    """Frames quantised to one fixed palette (the renderer's colours, greys and a colour
    cube), so Pillow stores each frame as its change from the one before."""

    def __init__(self, path: Path, fps: float) -> None:
        from PIL import Image

        self._image = Image
        self._path = path
        self._duration_ms = 1000.0 / fps
        self._frames: list[Any] = []
        self._durations: list[int] = []
        colours = [
            *ROBOT_COLOURS,
            CANDIDATE_COLOUR,
            LOOP_EDGE_COLOUR,
            _BANNER_RGB,
            _TEXT_RGB,
            *[(g, g, g) for g in (200, 128, 64, 160, 230)],
        ]
        cube = [
            (r, g, b)
            for r in range(0, 256, 51)
            for g in range(0, 256, 51)
            for b in range(0, 256, 51)
        ]
        flat = [c for rgb in (colours + cube)[:256] for c in rgb]
        self._palette = Image.new("P", (1, 1))
        self._palette.putpalette(flat + [0] * (768 - len(flat)))

    def add(self, frame: np.ndarray, repeat: int = 1) -> None:
        image = self._image.fromarray(frame).quantize(
            palette=self._palette, dither=self._image.Dither.NONE
        )
        self._frames.append(image)
        self._durations.append(round(self._duration_ms * repeat))

    def close(self) -> None:
        first, *rest = self._frames
        first.save(
            self._path,
            save_all=True,
            append_images=rest,
            duration=self._durations,
            loop=0,
            optimize=False,
            disposal=1,
        )


class _Mp4Writer:
    """H.264 through imageio-ffmpeg, streamed (frames padded to even sides for yuv420p)."""

    def __init__(self, path: Path, fps: float) -> None:
        try:
            import imageio.v2 as imageio
            import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio uses)
        except ImportError as err:
            raise ConfigError(
                f"an MP4 needs imageio and imageio-ffmpeg: pip install "
                f"'acslam-env[video]' (or write a .gif) ({err})"
            ) from err
        self._writer = imageio.get_writer(
            path, fps=fps, codec="libx264", quality=7, pixelformat="yuv420p", macro_block_size=2
        )
        self._shape: tuple[int, int] | None = None

    def add(self, frame: np.ndarray, repeat: int = 1) -> None:
        if self._shape is None:
            self._shape = (frame.shape[0] + frame.shape[0] % 2, frame.shape[1] + frame.shape[1] % 2)
        padded = np.full((*self._shape, 3), 255, dtype=np.uint8)
        h, w = min(frame.shape[0], self._shape[0]), min(frame.shape[1], self._shape[1])
        padded[:h, :w] = frame[:h, :w]
        for _ in range(repeat):
            self._writer.append_data(padded)

    def close(self) -> None:
        self._writer.close()


def record(
    out: Path,
    map: str = "aws_hospital",
    robots: int = 3,
    method: str = "acslam",
    seed: int = 0,
    time_s: float = 600.0,
    coordination: str = "async",
    fps: float = 8.0,
    period_s: float = 0.0,
    max_side_px: int = 480,
    env: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Replay:
    """Run one episode of ``method`` and write its video to ``out`` (see the module docstring).

    Raises:
        ConfigError: a bad option or env setting, an unknown method, an ``out`` that is neither
            .gif nor .mp4, or an MP4 without imageio-ffmpeg.
        OSError: ``out`` cannot be written.
    """
    from .episode import make_coordinator

    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ConfigError(
            f"--out {str(out)!r}: the video's name must end in {' or '.join(FORMATS)}"
        )
    if not fps > 0:
        raise ConfigError(f"--fps must be > 0, got {fps}")
    if period_s < 0:
        raise ConfigError(f"--period must be >= 0 [s], got {period_s}")
    if max_side_px < 64:
        raise ConfigError(f"--max-side must be >= 64 [px], got {max_side_px}")
    start = time.perf_counter()
    envir = acslam_env.parallel_env(
        map=map,
        num_robots=robots,
        coordination=coordination,
        max_time_s=time_s,
        render_mode="rgb_array",
        **(env or {}),
    )
    coordinator = make_coordinator(method, seed)
    label = f"{Path(str(map)).stem}, {robots} robots, {method}, seed {seed}"
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = _Mp4Writer(out, fps) if out.suffix.lower() == ".mp4" else _GifWriter(out, fps)

    obs, infos = envir.reset(seed=seed)
    coordinator.reset(envir)

    def capture(infos: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        info = next(iter(infos.values()))
        return annotate(envir.render(), info["time_s"], info["coverage"], label, max_side_px), info

    # A frame is written once the next one is taken, so that the last can be held.
    frame, info = capture(infos)
    frames, decisions, next_s, report_s = 0, 0, period_s, 0.0
    while envir.agents:
        obs, _, _, _, infos = envir.step(coordinator.act(obs, infos))
        decisions += 1
        now_s = next(iter(infos.values()))["time_s"]
        if envir.agents and now_s + 1e-9 < next_s:
            continue  # --period: not yet time for the next frame
        writer.add(frame)
        frames += 1
        frame, info = capture(infos)
        if period_s > 0:
            next_s = (np.floor(now_s / period_s + 1e-9) + 1) * period_s
        if progress is not None and now_s >= report_s:
            progress(f"  t = {now_s:6.0f} s   coverage {info['coverage']:6.1%}   {frames} frames")
            report_s += max(time_s / 10, 1.0)
    writer.add(frame, repeat=max(1, round(HOLD_LAST_S * fps)))
    frames += 1
    writer.close()
    envir.close()
    return Replay(
        out,
        frames,
        decisions,
        float(info["time_s"]),
        float(info["coverage"]),
        time.perf_counter() - start,
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=f"{program_name('evaluate')} replay",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--map",
        default="aws_hospital",
        help="map name (acslam_env.presets()) or map_server yaml (default: %(default)s)",
    )
    p.add_argument("--robots", type=int, default=3, help="number of robots (default: 3)")
    p.add_argument(
        "--method",
        default="acslam",
        help="coordinator: NAME or NAME:PATH, e.g. rl:runs/ppo/model.zip (default: %(default)s)",
    )
    p.add_argument("--coordination", choices=("sync", "async"), default="async")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    p.add_argument(
        "--time",
        type=float,
        default=600.0,
        dest="time_s",
        help="simulated seconds of the episode (default: %(default)s)",
    )
    p.add_argument(
        "--env",
        nargs="+",
        default=[],
        metavar="NAME=VALUE",
        help="more env settings, VALUE read as JSON, e.g. slam=perfect",
    )
    p.add_argument(
        "--out",
        type=Path,
        help="the video, .gif or .mp4 (default: out/replay/MAP_Nr_METHOD_seedS.gif)",
    )
    p.add_argument(
        "--fps",
        type=float,
        default=8.0,
        help="frames per second of the video (default: %(default)s)",
    )
    p.add_argument(
        "--period",
        type=float,
        default=0.0,
        dest="period_s",
        help="one frame per this many simulated seconds; 0: one per decision step "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--max-side",
        type=int,
        default=480,
        dest="max_side_px",
        help="longer side of a frame [px] (default: %(default)s)",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``python -m evaluate replay ARGV``; returns the exit status."""
    from acslam_env.cli_settings import parse_env_settings

    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    out = args.out or Path("out/replay") / (
        f"{Path(args.map).stem}_{args.robots}r_"
        f"{args.method.replace(':', '-').replace('/', '-')}"
        f"_seed{args.seed}.gif"
    )

    def replay() -> None:
        result = record(
            out,
            map=args.map,
            robots=args.robots,
            method=args.method,
            seed=args.seed,
            time_s=args.time_s,
            coordination=args.coordination,
            fps=args.fps,
            period_s=args.period_s,
            max_side_px=args.max_side_px,
            env=parse_env_settings(args.env),
            progress=print,
        )
        print(
            f"{result.path}: {result.frames} frames of {result.decisions} decisions, "
            f"{result.time_s:.0f} s simulated, coverage {result.coverage:.1%}, "
            f"{result.wall_s:.1f} s wall"
        )

    return run_command(replay, output_context=f"cannot write the video {str(out)!r}")
