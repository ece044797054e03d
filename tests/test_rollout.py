"""The shared harness pieces: the one episode loop (``policies.run_episode``), the invariant
checks users run on their own coordinators (``acslam_env.testing``), the stage table of what
the benchmark times (``evaluate.probes``) and the subcommands of ``python -m evaluate``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import acslam_env
import policies
from acslam_env.testing import InvariantChecker, InvariantError, check_episode_invariants
from evaluate import cli, probes

REPO = Path(__file__).resolve().parents[1]
SHORT = {"map": "small", "num_robots": 2, "max_time_s": 30.0}


class FirstAllowed:
    """A user's own coordinator: every idle robot to the first candidate its mask allows."""

    def __init__(self) -> None:
        self.resets = 0

    def reset(self, env) -> None:
        self.resets += 1

    def act(self, observations, infos) -> dict[str, int]:
        return {a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in observations.items()}


class MaskBreaker(FirstAllowed):
    """Sends robot_0 to a candidate its mask forbids once it has a choice to make."""

    def act(self, observations, infos) -> dict[str, int]:
        actions = super().act(observations, infos)
        mask = observations["robot_0"]["action_mask"]
        if mask[:-1].any() and not mask[:-1].all():
            actions["robot_0"] = int(np.flatnonzero(mask[:-1] == 0)[0])
        return actions


def test_run_episode_calls_the_listeners_after_reset_and_every_step():
    env = acslam_env.parallel_env(**SHORT)
    seen: list[policies.Transition] = []
    coordinator = FirstAllowed()
    outcome = policies.run_episode(env, coordinator, seed=0, listeners=[seen.append])
    assert coordinator.resets == 1 and not env.agents
    assert [t.decision for t in seen] == list(range(outcome.decisions + 1))
    assert seen[0].after_reset and seen[0].actions == {} and seen[0].rewards == {}
    assert all(set(t.actions) == set(seen[k].observations) for k, t in enumerate(seen[1:]))
    assert outcome.last is seen[-1] and outcome.infos is seen[-1].infos
    assert outcome.terminated or outcome.truncated
    times = [next(iter(t.infos.values()))["time_s"] for t in seen]
    assert times == sorted(times) and times[-1] <= SHORT["max_time_s"] + 1e-9


def test_run_episode_replays_the_hand_written_loop():
    def hand_loop():
        env = acslam_env.parallel_env(**SHORT)
        coordinator = policies.make("frontier")
        obs, infos = env.reset(seed=3)
        coordinator.reset(env)
        steps = 0
        while env.agents:
            obs, _, _, _, infos = env.step(coordinator.act(obs, infos))
            steps += 1
        return steps, infos

    steps, infos = hand_loop()
    outcome = policies.run_episode(acslam_env.parallel_env(**SHORT), policies.make("frontier"), 3)
    assert outcome.decisions == steps
    assert outcome.infos["robot_0"]["coverage"] == infos["robot_0"]["coverage"]


def test_a_listener_error_ends_the_episode():
    def stop_at_two(transition: policies.Transition) -> None:
        if transition.decision == 2:
            raise RuntimeError("stop")

    env = acslam_env.parallel_env(**SHORT)
    with pytest.raises(RuntimeError, match="stop"):
        policies.run_episode(env, FirstAllowed(), 0, listeners=[stop_at_two])
    assert env.agents  # stopped mid-episode


@pytest.mark.parametrize("coordination", ["async", "sync"])
def test_invariants_hold_for_a_users_scripted_coordinator(coordination):
    env = acslam_env.parallel_env(**SHORT, coordination=coordination)
    checker = check_episode_invariants(
        env, FirstAllowed(), seed=0, label="first allowed", coverage_drop_tolerance=0.02
    )
    assert checker.steps >= 1 and checker.ended
    assert 0.0 < checker.coverage <= 1.0


def test_the_checker_is_a_listener_beside_others():
    env = acslam_env.parallel_env(**SHORT)
    checker = InvariantChecker(env, "listener", coverage_drop_tolerance=0.02)
    decisions: list[int] = []
    outcome = policies.run_episode(
        env, policies.make("acslam"), 1, listeners=[checker, lambda t: decisions.append(t.decision)]
    )
    assert checker.steps == outcome.decisions == decisions[-1]
    assert checker.terminated == outcome.terminated


def test_the_checker_names_a_coordinator_that_ignores_the_mask():
    env = acslam_env.parallel_env(**SHORT)
    with pytest.raises(
        InvariantError,
        match=r"breaker, step \d+: robot_0's action \d+ is not "
        "allowed by its mask",
    ):
        check_episode_invariants(env, MaskBreaker(), seed=0, label="breaker")
    assert issubclass(InvariantError, acslam_env.ACSlamError)


# ----------------------------------------------------------------------------- probes
def test_every_stage_names_a_callable_of_the_simulator():
    missing = [
        f"{stage}: {path}"
        for stage, paths in probes.STAGES.items()
        for path in paths
        if probes.resolve(path) is None
    ]
    assert missing == []


def test_a_wrapped_module_function_is_wrapped_where_it_was_imported_by_name():
    from acslam_env import frontiers

    sim_module = sys.modules["acslam_env.simulation"]

    original = frontiers.unknown_fraction
    calls: list[str] = []

    def wrap(stage, fn):
        def counted(*args, **kwargs):
            calls.append(stage)
            return fn(*args, **kwargs)

        return counted

    missing: list[str] = []
    with probes.wrapped(["decision_other"], wrap, missing) as found:
        assert found == {"decision_other"} and missing == []
        assert sim_module.unknown_fraction is not original  # bound by name in the simulation
        policies.run_episode(
            acslam_env.parallel_env(**{**SHORT, "max_time_s": 5.0}), FirstAllowed(), 0
        )
    assert sim_module.unknown_fraction is original and frontiers.unknown_fraction is original
    assert calls  # the decisions computed the unknown fraction through the wrapper


def test_an_unknown_name_is_reported_not_raised(monkeypatch):
    monkeypatch.setitem(
        probes.STAGES,
        "gone",
        ("acslam_env.simulation.Simulation.no_such", "acslam_env.no_such_module.f"),
    )
    missing: list[str] = []
    with probes.wrapped(["gone"], lambda stage, fn: fn, missing) as found:
        assert found == set()
    assert len(missing) == 2 and all(m.endswith("(gone)") for m in missing)


def test_the_coverage_probe_reads_only_state():
    env = acslam_env.parallel_env(**SHORT)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    time_s, coverage, explored_m2 = probes.coverage_sample(sim)
    assert time_s == 0.0 and 0.0 < coverage <= 1.0 and explored_m2 > 0
    assert probes.coverage_sample(sim) == (time_s, coverage, explored_m2)
    known = probes.known_in_world(sim)
    assert known.shape == (2, *sim.world.shape) and known.any(axis=(1, 2)).all()


# ------------------------------------------------------------------------ subcommands
def test_every_subcommand_is_listed_and_takes_help():
    listed = subprocess.run(
        [sys.executable, "-m", "evaluate", "--help"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for name in cli.SUBCOMMANDS:
        assert f"python -m evaluate {name}" in listed, name
    assert {"soak", "slam_benchmark", "loop_closure_frames", "maps", "bench"} <= set(
        cli.SUBCOMMANDS
    )
    for name in cli.MODULE_SUBCOMMANDS:
        with pytest.raises(SystemExit) as done:
            cli.main([name, "--help"])
        assert done.value.code == 0, name


def test_maps_subcommand_renders_a_plan(tmp_path, capsys):
    assert cli.main(["maps", "small", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "small.png").exists()
    assert "small.png" in capsys.readouterr().out
