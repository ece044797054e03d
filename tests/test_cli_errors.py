"""One helper turns errors into ``error: ...`` lines and exit statuses for every command line
(``acslam_env.cli_errors``): its rules, and the failures of ``evaluate report`` (a folder
without episodes: status 1), ``evaluate maps`` (an unknown map: 2) and ``train.ray_rollouts``
(bad settings: 2)."""

from __future__ import annotations

import sys

import pytest

from acslam_env.cli_errors import EXIT_INTERRUPTED, EXIT_OUTPUT, EXIT_USAGE, run_command
from acslam_env.errors import ConfigError, MapFileNotFoundError
from evaluate import cli
from evaluate.store import OutputError


def fails(err: BaseException):
    def command() -> None:
        raise err

    return command


@pytest.mark.parametrize(
    ("err", "options", "status", "line"),
    [
        (ConfigError("--x must be > 0"), {}, EXIT_USAGE, "error: --x must be > 0"),
        (
            OutputError("cannot write out/"),
            {"output": (OutputError,)},
            EXIT_OUTPUT,
            "error: cannot write out/",
        ),
        (OutputError("cannot write out/"), {}, EXIT_USAGE, "error: cannot write out/"),
        (PermissionError("denied"), {}, EXIT_OUTPUT, "error: denied"),
        (
            PermissionError("denied"),
            {"output_context": "cannot write the video 'x.gif'"},
            EXIT_OUTPUT,
            "error: cannot write the video 'x.gif': denied",
        ),
        # A missing map file is the user's setting, though it is an OSError too.
        (
            MapFileNotFoundError("no such map"),
            {"output_context": "cannot write"},
            EXIT_USAGE,
            "error: no such map",
        ),
    ],
)
def test_an_error_is_one_line_and_its_status(err, options, status, line, capsys):
    assert run_command(fails(err), **options) == status
    assert capsys.readouterr().err == line + "\n"


def test_a_command_returns_its_status_and_other_errors_pass():
    assert run_command(lambda: None) == 0
    assert run_command(lambda: 3) == 3
    with pytest.raises(KeyError):
        run_command(fails(KeyError("a bug")))
    with pytest.raises(KeyboardInterrupt):
        run_command(fails(KeyboardInterrupt()))


def test_an_interrupt_says_what_it_left(capsys):
    assert run_command(fails(KeyboardInterrupt()), interrupted="interrupted: kept") == (
        EXIT_INTERRUPTED
    )
    assert capsys.readouterr().err == "\ninterrupted: kept\n"


def test_evaluate_report_of_a_folder_without_episodes_is_status_1(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path)]) == EXIT_OUTPUT
    err = capsys.readouterr().err
    assert err.startswith(f"error: no episodes.jsonl in {tmp_path}") and err.count("\n") == 1


def test_evaluate_maps_of_an_unknown_map_is_status_2(tmp_path, capsys):
    assert cli.main(["maps", "nowhere", "--out", str(tmp_path)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "'nowhere'" in err and err.count("\n") == 1


def test_ray_rollouts_bad_settings_exit_with_status_2(capsys):
    ray_rollouts = pytest.importorskip("train.ray_rollouts")
    assert ray_rollouts.main(["--workers", "3", "--frames-per-batch", "200"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "multiple of --workers" in err


def test_the_usage_line_names_the_command_the_user_typed(monkeypatch):
    from acslam_env.cli_errors import program_name

    monkeypatch.setattr(sys, "argv", ["/venv/bin/acslam-evaluate", "--help"])
    assert program_name("evaluate") == "acslam-evaluate"
    monkeypatch.setattr(sys, "argv", ["/repo/evaluate/__main__.py", "--help"])
    assert program_name("evaluate") == "python -m evaluate"
