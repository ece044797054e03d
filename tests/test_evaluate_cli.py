"""``python -m evaluate``'s command line as a newcomer meets it: default output folders named
by the sweep (two sweeps never share one), exit statuses a script can check, defaults in
``--help``."""

from __future__ import annotations

import pytest

from evaluate import cli
from evaluate.jobs import build_jobs, sweep_identity
from evaluate.store import default_out_dir
from sweep_args import tiny_sweep_args

TIME_S = 20.0


def _identity(maps=("hospital",), seeds=3, time_s=300.0):
    return sweep_identity(
        build_jobs(
            list(maps), [3], ["sync", "async"], ["frontier", "mags", "acslam"], seeds, time_s
        )
    )


def test_a_default_folder_is_named_by_the_sweep():
    quick = _identity()
    assert str(default_out_dir("quick", quick, quick)) == "out/evaluate/quick"
    willow = default_out_dir("quick", _identity(["willow_garage"], 1, 120.0), quick)
    assert willow.parent.as_posix() == "out/evaluate"
    assert willow.name.startswith("quick-willow_garage-") and len(willow.name) == 28
    assert default_out_dir("quick", _identity(["willow_garage"], 1, 120.0), quick) == willow
    other = default_out_dir("quick", _identity(["willow_garage"], 1, 60.0), quick)
    assert other != willow and other.name.startswith("quick-willow_garage-")


def test_two_sweeps_without_out_both_run(tmp_path, monkeypatch, capsys):
    """The README's own example after the Quick start: no refusal."""
    monkeypatch.chdir(tmp_path)
    base = tiny_sweep_args()
    assert cli.main([*base, "--time", str(TIME_S)]) == 0
    assert cli.main([*base, "--time", str(TIME_S / 2)]) == 0
    folders = sorted(p.name for p in (tmp_path / "out" / "evaluate").iterdir())
    assert len(folders) == 2 and all(f.startswith("quick-small-") for f in folders)
    assert cli.main([*base, "--time", str(TIME_S)]) == 0  # the same sweep resumes
    assert "0 episodes run (0 failed), 1 already done" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("methods", "status", "said"),
    [
        (["frontier", "rl:missing.zip"], cli.EXIT_SOME_FAILED, "error: 1 of the sweep's 2"),
        (["rl:missing.zip"], cli.EXIT_ALL_FAILED, "error: every one of the sweep's 1"),
    ],
)
def test_failed_episodes_give_a_status_a_script_can_check(tmp_path, capsys, methods, status, said):
    rc = cli.main(tiny_sweep_args(methods=methods, time_s=TIME_S, out=tmp_path))
    assert rc == status
    assert said in capsys.readouterr().err


def test_help_shows_the_defaults_the_exit_statuses_and_the_method_syntax(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for part in (
        "quick: hospital",
        "quick: frontier mags acslam",
        "quick: 3)",
        "mags:candidates=merged",
        "3 some episodes of the sweep failed",
        "4 every episode failed",
        "out/evaluate/PRESET-MAPS-HASH",
    ):
        assert part in text, part


def test_replay_help_keeps_its_usage_example_on_two_lines(capsys):
    with pytest.raises(SystemExit):
        cli.main(["replay", "--help"])
    assert "--seed 0 \\\n        --time 600" in capsys.readouterr().out
