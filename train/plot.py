"""The learning curve of a run as a PNG: ``python -m train plot DIR``.

Top: final coverage of the held-out evaluation episodes (mean and min-max over episodes)
against training env steps, the training episodes' coverage (rolling mean, light), and the
scripted baselines on the same evaluation episodes (dashed). Bottom: the same for the
time-averaged coverage (higher when the team explores sooner).
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path


def _rows(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def plot_run(folder: str | Path, path: str | Path | None = None) -> Path:
    """Draw ``folder``'s learning curve to ``path`` (default ``folder/learning_curve.png``).

    Raises:
        FileNotFoundError: ``folder`` has no ``eval.csv``; ImportError: no matplotlib.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ImportError(
            "the learning curve needs matplotlib: pip install 'acslam-env[eval]'"
        ) from err
    import numpy as np

    folder = Path(folder)
    evals = _rows(folder / "eval.csv")
    if not evals:
        raise FileNotFoundError(
            f"{str(folder)!r} has no eval.csv: is it a python -m train output folder?"
        )
    episodes = _rows(folder / "episodes.csv")
    baselines = _rows(folder / "baselines.csv")
    name = ""
    if (folder / "settings.json").is_file():
        name = json.loads((folder / "settings.json").read_text()).get("run_name", "")

    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for ax, key, label in (
        (axes[0], "coverage", "final coverage"),
        (axes[1], "coverage_mean", "time-averaged coverage"),
    ):
        by_step: dict[int, list[float]] = defaultdict(list)
        for r in evals:
            by_step[int(r["train_env_steps"])].append(float(r[key]))
        x = np.array(sorted(by_step))
        y = [np.array(by_step[s]) for s in x]
        ax.plot(x, [v.mean() for v in y], "o-", color="C0", label="rl (held-out seeds)")
        ax.fill_between(x, [v.min() for v in y], [v.max() for v in y], color="C0", alpha=0.2)
        if key == "coverage" and episodes:
            ex = np.array([int(r["env_steps"]) for r in episodes])
            ey = np.array([float(r["coverage"]) for r in episodes])
            window = max(1, len(ey) // 20)
            smooth = np.convolve(ey, np.ones(window) / window, mode="valid")
            ax.plot(
                ex[window - 1 :],
                smooth,
                color="C0",
                alpha=0.35,
                lw=1,
                label="rl (training episodes)",
            )
        methods = sorted({r["method"] for r in baselines})
        for i, m in enumerate(methods):
            level = np.mean([float(r[key]) for r in baselines if r["method"] == m])
            ax.axhline(level, ls="--", color=f"C{i + 1}", label=f"{m} ({level:.1%})")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    last = evals[-1]
    axes[0].set_title(
        f"{name}\n{int(last['train_timesteps'])} timesteps, "
        f"{int(last['train_env_steps'])} env steps, "
        f"{float(last['train_wall_s']) / 60:.0f} min",
        fontsize=9,
    )
    axes[1].set_xlabel("env steps (decision points)")
    fig.tight_layout()
    out = Path(path) if path is not None else folder / "learning_curve.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
