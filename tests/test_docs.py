"""The README and the pages under docs/ state facts of the code; these tests hold them to it.

The site itself is checked by ``mkdocs build --strict`` (the ``docs`` extra); here: the
generated settings page is current, the README is short and its links resolve, the quick start
is what CI runs, and the facts the pages quote (spaces, models, presets, return types, the
reference the profiles cite) match the code.
"""

import importlib.util
import inspect
import re
from pathlib import Path

import pytest
import yaml

import acslam_env
from acslam_env.config import EnvConfig
from acslam_env.profiles import PROFILES
from evaluate.presets import PRESETS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = (ROOT / "README.md").read_text(encoding="utf-8")
REFERENCE = "docs/reference/ahmed2024-real-system.md"
NUMBER_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight"}


def _page(name: str) -> str:
    return (DOCS / name).read_text(encoding="utf-8")


def _gen_settings():
    spec = importlib.util.spec_from_file_location("gen_settings", DOCS / "gen_settings.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_settings_page_is_current():
    assert _page("settings.md") == _gen_settings().render(), (
        "docs/settings.md is stale: run python docs/gen_settings.py"
    )


def test_every_setting_is_in_the_settings_page():
    page = _page("settings.md")
    for name, _, _, _ in EnvConfig.table():
        assert f"| `{name}` |" in page, f"setting {name} is missing from docs/settings.md"


def test_quick_start_has_exactly_two_commands():
    block = README.split("<!-- quickstart -->")[1].split("<!-- /quickstart -->")[0]
    commands = [line for line in block.splitlines() if line.startswith("pip ")]
    assert len(commands) == 2
    assert "python -m evaluate" in commands[0] and "pytest" in commands[1]


def test_readme_is_short():
    assert len(README.splitlines()) <= 200


def test_readme_links_resolve():
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README):
        if "://" in target:
            continue
        assert (ROOT / target).exists(), f"README links to {target}, which is not there"


def test_every_nav_page_exists():
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))

    def pages(node):
        if isinstance(node, str):
            yield node
        elif isinstance(node, list):
            for item in node:
                yield from pages(item)
        elif isinstance(node, dict):
            for value in node.values():
                yield from pages(value)

    for page in pages(config["nav"]):
        assert (DOCS / page).is_file(), f"mkdocs.yml's nav names {page}, which is not there"


def test_models_table_lists_every_model():
    listed = set(re.findall(r"^\| `([^`]+\.zip)` \|", _page("training.md"), re.MULTILINE))
    shipped = {path.name for path in (ROOT / "models").glob("*.zip")}
    assert listed == shipped


def test_every_model_has_an_evaluation_command_with_its_settings():
    """docs/training.md gives, for each models/*.zip, a ready python -m evaluate command whose
    robots, coordination, time and env settings are those the model was trained with."""
    import shlex

    from policies.rl import read_metadata

    page = _page("training.md").replace("\\\n", " ")
    commands = {}
    for line in page.splitlines():
        words = shlex.split(line) if line.startswith("python -m evaluate ") else []
        for word in words:
            if word.startswith("rl:models/"):
                commands[word.removeprefix("rl:models/")] = words
    assert set(commands) == {path.name for path in (ROOT / "models").glob("*.zip")}
    for name, words in commands.items():
        settings = read_metadata(ROOT / "models" / name)["settings"]

        def after(flag, words=words):
            rest = words[words.index(flag) + 1 :]
            return next(iter([rest[:i] for i, w in enumerate(rest) if w.startswith("--")]), rest)

        assert after("--robots") == [str(settings["num_robots"])], name
        assert after("--coordination") == [settings["coordination"]], name
        assert float(after("--time")[0]) == settings["max_time_s"], name
        env = dict(item.split("=", 1) for item in after("--env"))
        assert int(env.pop("max_candidates")) == settings["max_candidates"], name
        assert env == ({"profile": settings["profile"]} if "profile" in settings else {}), name


def test_paper_preset_methods_are_the_documented_ones():
    methods = PRESETS["paper"].methods
    listed = ", ".join(f"`{m}`" for m in methods[:-1]) + f" and `{methods[-1]}`"
    page = " ".join(_page("evaluation.md").split())  # the sentence wraps over lines
    assert f"{NUMBER_WORDS[len(methods)]} methods: {listed}" in page


def test_run_episode_return_is_documented():
    assert inspect.signature(acslam_env.run_episode).return_annotation == "EpisodeOutcome"
    assert "returns an `EpisodeOutcome`" in " ".join(_page("coordinators.md").split())


def test_env_card_shows_the_spaces_of_a_built_env():
    env = acslam_env.parallel_env(map="small")
    card = _page("env.md")
    agent = env.possible_agents[0]
    for space in (env.action_space(agent), env.observation_space(agent), env.state_space):
        assert str(space).replace("[0. 0. 0. ... 0. 0. 0.]", "0.0") in card, str(space)
    cropped = acslam_env.parallel_env(map="small", obs_map_crop_px=32)
    assert f"'map': {cropped.observation_space(agent)['map']}" in card


@pytest.mark.parametrize("setting", sorted(PROFILES["ahmed2024"]))
def test_profile_sources_cite_a_section_of_the_shipped_reference(setting):
    _, source = PROFILES["ahmed2024"][setting]
    assert source.startswith(REFERENCE + ", "), source
    section = source[len(REFERENCE) + 2 :].split(":")[0]
    headings = re.findall(
        r"^## (.+)$", (ROOT / REFERENCE).read_text(encoding="utf-8"), re.MULTILINE
    )
    assert section in headings, f"{setting}: {section!r} is not a section of {REFERENCE}"
