"""``python -m evaluate replay``: a GIF (and an MP4) of an episode, its frames annotated with the
time and coverage, and its one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from evaluate.cli import main as evaluate_main
from evaluate.replay import annotate, record

FAST = {"slam": "perfect", "lidar_beams": 90}


def test_replay_writes_a_gif_with_a_frame_per_decision_and_the_last_held(tmp_path):
    from PIL import Image

    out = tmp_path / "sub" / "small.gif"
    result = record(out, map="small", robots=2, method="frontier", time_s=40.0, fps=4.0, env=FAST)
    assert result.path == out and out.is_file()
    # The reset's frame and one per decision step.
    assert result.frames == result.decisions + 1 >= 3
    assert result.time_s == pytest.approx(40.0, abs=1.0) and 0 < result.coverage <= 1
    with Image.open(out) as gif:
        assert gif.n_frames == result.frames
        assert max(gif.size) <= 480 + 60  # the frame, and the banner above it
        durations = []
        for i in range(gif.n_frames):
            gif.seek(i)
            durations.append(gif.info["duration"])
    # A GIF counts in hundredths of a second: 4 frames/s is 250 ms exactly.
    assert durations[:-1] == [250] * (result.frames - 1) and durations[-1] == 1500


def test_replay_period_keeps_one_frame_per_period(tmp_path):
    every = record(
        tmp_path / "a.gif", map="small", robots=2, method="frontier", time_s=60.0, env=FAST
    )
    sparse = record(
        tmp_path / "b.gif",
        map="small",
        robots=2,
        method="frontier",
        time_s=60.0,
        period_s=20.0,
        env=FAST,
    )
    assert sparse.decisions == every.decisions
    # At most one frame per 20 s window (0-20, 20-40, 40-60), the first and the last.
    assert 2 <= sparse.frames <= 4 < every.frames


def test_annotation_draws_time_and_coverage_in_a_banner_and_scales_the_frame():
    frame = np.full((900, 300, 3), 200, dtype=np.uint8)
    out = annotate(frame, 12.0, 0.5, "small, 2 robots, frontier, seed 0", max_side_px=480)
    assert out.shape[1] == 160 and out.shape[0] > 480  # 900 x 300 scaled to 480 x 160
    banner = out[: out.shape[0] - 480]
    assert (banner == 0).any() and (banner == 255).mean() > 0.5  # black text on white
    np.testing.assert_array_equal(out[-480:], 200)
    assert annotate(frame, 0.0, 0.0, "x", max_side_px=1000).shape[1] == 300


def test_replay_writes_an_mp4(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "small.mp4"
    assert (
        evaluate_main(
            [
                "replay",
                "--map",
                "small",
                "--robots",
                "1",
                "--time",
                "20",
                "--method",
                "frontier",
                "--fps",
                "4",
                "--env",
                "slam=perfect",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert out.stat().st_size > 1000 and out.read_bytes()[4:8] == b"ftyp"


def test_replay_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        evaluate_main(["replay", "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m evaluate replay [-h] [--map MAP]")
    assert "--period" in out and "--fps" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--out", "x.avi"], "error: --out 'x.avi': the video's name must end in .gif or .mp4\n"),
        (["--fps", "0", "--out", "x.gif"], "error: --fps must be > 0, got 0.0\n"),
        (
            ["--map", "nowhere", "--out", "x.gif"],
            "error: setting 'map' is 'nowhere': neither a map name (office, hospital, small, "
            "open_plan, willow_garage, aws_hospital, aws_small_house, aws_bookstore) nor the path "
            "of a map_server .yaml file\n",
        ),
    ],
)
def test_replay_errors_are_one_line_with_status_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert evaluate_main(["replay", *argv]) == 2
    assert capsys.readouterr().err == message
    assert not any(Path(tmp_path).iterdir())
