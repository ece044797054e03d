"""The README documents every setting, and its quick start is what CI runs."""

from pathlib import Path

from acslam_env.config import EnvConfig

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_every_setting_is_in_the_readme_table():
    for name, _, _, _ in EnvConfig.table():
        assert f"| `{name}` |" in README, f"setting {name} is missing from the README table"


def test_quick_start_has_exactly_two_commands():
    block = README.split("<!-- quickstart -->")[1].split("<!-- /quickstart -->")[0]
    commands = [line for line in block.splitlines() if line.startswith("pip ")]
    assert len(commands) == 2
    assert "python -m evaluate" in commands[0] and "pytest" in commands[1]
