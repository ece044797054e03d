"""Section ``protocol``: the projected wall time of the ``paper`` sweep preset
(``evaluate.presets``: maps x robots x coordinations x methods x seeds of ``time_s``) on 2
workers, from a sample of its episodes.

The sample is one episode per map x method (``evaluate.episode.run_job``, as a sweep runs it:
the env of the preset, the metrics at the end), the robot count x coordination settings taken
in turn, forwards on the first map and backwards on the second, so that each method meets
both robot counts and both coordinations. Each sampled episode's wall time stands for its
map x method cell (every robot count, coordination and seed); an episode shorter than the
preset's (``--quick``) is scaled by the ratio of simulated times, which ignores the fixed
costs (env construction, metrics) and that later decisions cost more on a larger map: a rough
figure, marked shortened and not judged. Projected wall = the cells' summed time / workers
(the sweep keeps every worker busy: hundreds of episodes of similar length)."""

from __future__ import annotations

import itertools

from .common import SEED, TARGET_PROTOCOL_WALL_S, Budget
from .figures import Figure, Report, Target

PRESET = "paper"
WORKERS = 2


def bench_protocol(budget: Budget, report: Report) -> None:
    from ..episode import Job, run_job
    from ..jobs import map_label
    from ..presets import get_preset

    preset = get_preset(PRESET)
    sample_s = min(budget.protocol_time_s, preset.time_s)
    scale = preset.time_s / sample_s
    total = (
        len(preset.maps)
        * len(preset.robots)
        * len(preset.coordination)
        * len(preset.methods)
        * preset.seeds
    )
    per_cell = total // (len(preset.maps) * len(preset.methods))
    report.section(
        f"protocol: the '{PRESET}' preset ({total} episodes of {preset.time_s:g} s) "
        f"projected on {WORKERS} workers from one {sample_s:g} s episode per "
        "map x method"
    )
    settings = list(itertools.product(preset.robots, preset.coordination))
    projected, failed, sampled = 0.0, [], 0.0
    for i, map_spec in enumerate(preset.maps):
        for j, method in enumerate(preset.methods):
            # Forwards on one map, backwards on the next: each method meets both robot counts
            # and both coordinations (async episodes make more decisions than sync ones).
            robots, coordination = settings[(j if i % 2 == 0 else -1 - j) % len(settings)]
            job = Job(
                map_spec,
                map_label(map_spec),
                robots,
                coordination,
                method,
                SEED,
                sample_s,
                dict(preset.env),
            )
            record, _ = run_job(job)
            wall = record["timing"]["wall_s"]
            sampled += wall
            if record["status"] != "ok":
                failed.append(f"{map_label(map_spec)}/{method}: {record['error']}")
            report.line(
                f"{map_label(map_spec):<14} {method:<13} {robots} robots "
                f"{coordination:<5} {wall:6.1f} s"
            )
            projected += wall * scale * per_cell
    value = None if failed else projected / WORKERS
    how = (
        f"{sampled:.0f} s of sampled episodes; each stands for its {per_cell} map x method "
        f"episodes" + (f", scaled x{scale:g} by simulated time" if scale != 1 else "")
    )
    report.add(
        Figure(
            "protocol.paper_wall_s",
            f"'{PRESET}' protocol, {total} episodes, {WORKERS} workers, projected",
            value,
            "s",
            Target("<=", TARGET_PROTOCOL_WALL_S),
            runs=1,
            shortened=scale != 1,
            judged=scale == 1,
            note=how if not failed else "failed: " + "; ".join(failed),
        )
    )
