"""What ``pip install`` puts into site-packages: the harness under private names only.

``evaluate`` is also a popular PyPI package: the wheel must never hold a top-level ``evaluate``
(or ``train``), and the console scripts must reach the harness under its installed names.
Read from pyproject.toml's setuptools configuration (what the wheel is built from), which is
fast; ``pip wheel --no-deps . -w DIR`` shows the same top-level names.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _config() -> dict:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_the_wheel_has_no_top_level_evaluate_or_train():
    setuptools = _config()["tool"]["setuptools"]
    top_level = {name.split(".")[0] for name in setuptools["packages"]}
    assert top_level == {"acslam_env", "policies", "acslam_evaluate", "acslam_train"}
    assert setuptools["package-dir"] == {"acslam_evaluate": "evaluate", "acslam_train": "train"}


def test_every_package_folder_of_the_checkout_is_installed():
    setuptools = _config()["tool"]["setuptools"]
    folders = {"evaluate": "acslam_evaluate", "train": "acslam_train"}
    installed = set()
    for init in [*REPO.glob("*/__init__.py"), *REPO.glob("*/*/__init__.py")]:
        parts = init.parent.relative_to(REPO).parts
        if parts[0] in ("tests", "docs"):
            continue
        installed.add(".".join([folders.get(parts[0], parts[0]), *parts[1:]]))
    assert installed == set(setuptools["packages"])


def test_the_console_scripts_name_the_installed_packages():
    scripts = _config()["project"]["scripts"]
    assert scripts == {
        "acslam-evaluate": "acslam_evaluate.cli:main",
        "acslam-train": "acslam_train:main",
    }


def test_the_harness_imports_no_top_level_evaluate_or_train():
    """Inside evaluate/ and train/ imports are relative, so both run as acslam_evaluate /
    acslam_train, where no ``evaluate`` / ``train`` package exists."""
    import ast

    for path in [*REPO.glob("evaluate/**/*.py"), *REPO.glob("train/**/*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [node.module]
                if isinstance(node, ast.ImportFrom) and node.level == 0
                else [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else []
            )
            for name in filter(None, names):
                assert name.split(".")[0] not in ("evaluate", "train"), (path, name)
