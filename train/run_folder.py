"""A training run's output folder (``--out``): one run per folder.

- ``claim``: a folder that already holds a run's files is refused (``RunFolderError``, naming
  what differs from the run there), unless ``overwrite`` (``--overwrite``) deletes those files
  first; ``python -m train`` continues the run there with ``--resume`` instead.
- ``cut_logs``: a resumed run continues from its latest checkpoint, so the rows its CSV logs
  hold past that checkpoint's timesteps (written after it, by a run killed before the next one)
  are cut off, and the logs show one run, not two (``progress.csv`` is kept up to the
  checkpoint by ``kept_progress`` and rewritten by SB3's CSV writer).
"""

from __future__ import annotations

import csv
import shutil
from collections.abc import Sequence
from pathlib import Path

from acslam_env.errors import ConfigError

# The files and folders a python -m train run writes into --out (train/__init__.py).
TRAIN_FILES = (
    "settings.json",
    "model.zip",
    "checkpoints",
    "tb",
    "eval.csv",
    "baselines.csv",
    "episodes.csv",
    "progress.csv",
    "learning_curve.png",
    "bc.json",
    "minari",
)
# The CSV logs of python -m train, and their timesteps column.
TIMESTEP_COLUMNS = {
    "episodes.csv": "timesteps",
    "eval.csv": "train_timesteps",
    "progress.csv": "time/total_timesteps",
}


class RunFolderError(ConfigError):
    """``--out`` holds another run (and neither ``--resume`` nor ``--overwrite`` was given)."""


def claim(
    out: Path,
    files: Sequence[str],
    overwrite: bool,
    differences: Sequence[str] | None,
    resume_hint: str = "",
) -> None:
    """Make ``out`` ready for a new run: refuse it when it holds any of ``files``, or, with
    ``overwrite``, delete them first (nothing else in the folder is touched).

    ``differences``: ``"--timesteps: 4096 here, 2048 in the folder"`` for each setting that
    differs from the run there (empty: the same settings; None: unknown, no settings.json);
    ``resume_hint``: how to continue that run instead, when the command can.
    """
    found = [name for name in files if (out / name).exists()]
    if not found:
        return
    if overwrite:
        for name in found:
            path = out / name
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
        return
    what = (
        "its settings unknown (no readable settings.json)"
        if differences is None
        else f"what differs: {'; '.join(differences)}"
        if differences
        else "with the same settings"
    )
    raise RunFolderError(
        f"--out {str(out)!r} holds another run ({', '.join(found)}), {what}. Writing this run "
        f"into it would mix the two runs' files. Give another --out{resume_hint}, or add "
        "--overwrite to delete that run's files and start afresh."
    )


def setting_differences(
    here: dict[str, object], there: dict[str, object], ignored: Sequence[str] = ()
) -> list[str]:
    """``"--timesteps: 4096 here, 2048 in the folder"`` for each setting that differs."""
    return [
        f"--{name.replace('_', '-')}: {here.get(name)!r} here, {there.get(name)!r} in the folder"
        for name in here
        if name not in ignored and here.get(name) != there.get(name)
    ]


def cut_logs(out: Path, timesteps: int) -> None:
    """Cut ``episodes.csv`` and ``eval.csv`` in ``out`` back to the rows of at most
    ``timesteps`` (the checkpoint a resumed run continues from)."""
    for name in ("episodes.csv", "eval.csv"):
        path = out / name
        if path.is_file():
            header, rows = _read(path, TIMESTEP_COLUMNS[name], timesteps)
            path.write_text("".join([header, *rows]))


def kept_progress(out: Path, timesteps: int) -> tuple[list[str], str]:
    """The columns and the text (header and rows) of ``progress.csv`` up to ``timesteps``;
    ([], "") when there is none."""
    path = out / "progress.csv"
    if not path.is_file() or not path.stat().st_size:
        return [], ""
    header, rows = _read(path, TIMESTEP_COLUMNS["progress.csv"], timesteps)
    return next(csv.reader([header])), "".join([header, *rows])


def _read(path: Path, column: str, timesteps: int) -> tuple[str, list[str]]:
    """The header line of a CSV log and its lines before the first whose ``column`` exceeds
    ``timesteps`` (the logs are written in order of timesteps; a line with no number there
    belongs to the one before it); a last line torn by a kill (no newline) is dropped."""
    header, *lines = path.read_text().splitlines(keepends=True)
    names = next(csv.reader([header]))
    index = names.index(column)
    kept = []
    for line in lines:
        values = next(csv.reader([line]), [])
        try:
            beyond = float(values[index]) > timesteps
        except (IndexError, ValueError):
            beyond = False
        if beyond or not line.endswith("\n"):
            break
        kept.append(line)
    return header, kept
