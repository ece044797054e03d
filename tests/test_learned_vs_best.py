"""The report's comparison of learned coordinators with the best scripted method of each setting
(issue 29's test table), on hand-made records whose figures are worked out by hand."""

from __future__ import annotations

import json

from evaluate.records import group
from evaluate.report import build_report
from evaluate.tables import best_scripted, is_learned, learned_vs_best_table

SEEDS = range(5)


def record(method: str, seed: int, at_600: float, end: float, ssim: float, ae_m: float) -> dict:
    """A 1200 s episode with its coverage series (0 at 0 s, ``at_600`` at 600 s, ``end`` at the
    end) and its final map quality."""
    job = {
        "coordination": "async",
        "env": {"profile": "default"},
        "map": "willow_garage",
        "map_label": "willow_garage",
        "method": method,
        "robots": 3,
        "seed": seed,
        "time_s": 1200.0,
    }
    return {
        "key": json.dumps(job, sort_keys=True),
        "status": "ok",
        "error": None,
        "job": job,
        "settings": {"env": {}, "method": {}, "method_env": {}},
        "metrics": {"coverage": end, "ssim": ssim, "alignment_error_m": ae_m, "time_s": 1200.0},
        "series": {"time_s": [0.0, 600.0, 1200.0], "coverage": [0.0, at_600, end]},
        "management": None,
        "robots": {"distance_m": [1.0] * 3},
    }


def episodes() -> list[dict]:
    """frontier leads the scripted methods at 600 s (0.58-0.62, mean 0.60) though acslam ends
    higher (0.90 against 0.80); rl:a and rl:b cover 0.70-0.74 at 600 s (mean 0.72), every seed
    above every frontier seed; rl:a's maps are worse (SSIM 0.50-0.54 against 0.60-0.64), rl:b's
    the same as frontier's."""
    out = []
    for s in SEEDS:
        out.append(record("acslam", s, 0.50 + 0.01 * s, 0.90, 0.70, 0.05))
        out.append(record("frontier", s, 0.58 + 0.01 * s, 0.80 + 0.001 * s, 0.60 + 0.01 * s, 0.05))
        out.append(record("rl:a.zip", s, 0.70 + 0.01 * s, 0.81 + 0.001 * s, 0.50 + 0.01 * s, 0.05))
        out.append(record("rl:b.zip", s, 0.70 + 0.01 * s, 0.81 + 0.001 * s, 0.60 + 0.01 * s, 0.05))
    return out


def test_learned_methods_are_the_rl_ones():
    assert is_learned("rl") and is_learned("rl:models/m.zip")
    assert not is_learned("acslam") and not is_learned("random") and not is_learned("rlx")


def test_the_best_scripted_method_is_chosen_at_600_s_not_at_the_end():
    groups = group(episodes())
    assert best_scripted(groups, ("willow_garage", 3, "async", "")) == "frontier"
    # At the end acslam leads (0.90 against 0.80).
    assert best_scripted(groups, ("willow_garage", 3, "async", ""), 1200.0) == "acslam"


def test_the_table_gives_each_difference_with_its_p_and_the_goal():
    rows = {line.split(" | ")[3]: line.strip("| ").split(" | ") for line in table_rows()}
    a, b = rows["rl:a.zip"], rows["rl:b.zip"]
    assert a[4] == "frontier" and a[5] == "5 vs 5"
    assert a[6] == "72.0 ± 1.6" and a[7] == "60.0 ± 1.6"  # std of 1, 2, 3, 4, 5 pp: 1.58
    # Every rl seed above every frontier seed, 5 against 5: U = 25, exact two-sided
    # p = 2 / C(10, 5) = 2 / 252 = 0.0079.
    assert a[8] == "+12.0, 0.0079"
    assert a[9] == "+1.0, 0.0079"  # the ends: 0.81-0.815 against 0.80-0.804
    assert a[10] == "-0.100, 0.0079"  # rl:a's SSIM is significantly worse ...
    assert a[12] == "no"  # ... so its lead does not meet the goal
    assert b[10].startswith("+0.000,") and b[12] == "yes"


def table_rows() -> list[str]:
    lines = learned_vs_best_table(group(episodes()))
    return [line for line in lines if line.startswith("| willow_garage")]


def test_a_setting_without_a_scripted_method_has_no_row():
    only_rl = [r for r in episodes() if r["job"]["method"].startswith("rl")]
    assert learned_vs_best_table(group(only_rl)) == []


def test_the_report_has_the_section_only_with_a_learned_method(tmp_path):
    for name, records in (("with", episodes()), ("without", episodes()[:1])):
        out = tmp_path / name
        out.mkdir()
        text = "".join(json.dumps(r, sort_keys=True) + "\n" for r in records)
        (out / "episodes.jsonl").write_text(text)
        report = build_report(out).read_text()
        has = "## Learned coordinators against the best scripted method" in report
        assert has == (name == "with")
