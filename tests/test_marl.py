"""IPPO / MAPPO through TorchRL (``train.marl``) and Ray-launched collectors
(``train.ray_rollouts``): the env wrapper, masking, one update, a tiny run, the trained actor as
the ``rl`` coordinator, the Ray workers and their seeding.

Skipped without the ``marl`` extra (torchrl) or, for the Ray tests, the ``ray`` extra.
"""

from __future__ import annotations

import json

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

import acslam_env  # noqa: E402
from acslam_env.wrappers import FlatLayout  # noqa: E402
from train import marl  # noqa: E402
from train.marl import GROUP, OBS, MarlSettings  # noqa: E402

# Short episodes on the small map: about ten decision points each, many of them with one
# robot busy (only WAIT allowed).
TINY = {"map": ["small"], "robots": 2, "max_time_s": 30.0, "max_candidates": 16}


def _settings(**changes) -> MarlSettings:
    return MarlSettings(**{**TINY, **changes})


@pytest.fixture(scope="module")
def env():
    e = marl.make_env(_settings())
    yield e
    e.close()


def _biased(actor, favour: int) -> None:
    """Make the actor's logits ignore the observation and put +50 on action ``favour``.

    ``MultiAgentMLP`` keeps its weights in a TensorDict of parameters, not in the ``Linear``
    modules it prints: the output layer is the last weight and bias of ``named_parameters``.
    """
    (_, weight), (_, bias) = list(actor.named_parameters())[-2:]
    with torch.no_grad():
        weight.zero_()
        bias.zero_()
        bias[favour] = 50.0


def test_specs_match_the_acslam_spaces(env):
    plain = FlatLayout(
        acslam_env.parallel_env(map="small", num_robots=2, max_time_s=30.0, max_candidates=16)
    )
    space = plain.observation_space("robot_0")
    assert env.group_map == {GROUP: ["robot_0", "robot_1"]}
    assert env.observation_spec[OBS].shape == (2, *space["observation"].shape)
    assert env.observation_spec[GROUP, "action_mask"].shape == (2, 17)
    assert env.full_action_spec[GROUP, "action"].space.n == plain.action_space("robot_0").n
    assert env.observation_spec["state"].shape == plain.state_space.shape
    td = env.reset()
    assert td["state"].shape == plain.state_space.shape
    assert td[GROUP, "mask"].all()  # every robot is alive after a reset


def test_rollout_never_takes_a_masked_action(env):
    settings = _settings()
    actor = marl.make_actor(env, settings)
    # Favour candidate 0 hugely: wherever it is masked (a busy robot, an empty table) the
    # actor must still take an allowed action.
    _biased(actor, favour=0)
    td = env.rollout(40, actor, break_when_any_done=False)
    mask, action = td[GROUP, "action_mask"], td[GROUP, "action"]
    assert mask.gather(-1, action.unsqueeze(-1)).all()
    busy = mask.sum(-1) == 1
    assert busy.any() and (~mask[..., 0]).any()  # the bias was overruled somewhere
    assert (action[mask[..., 0]] == 0).all()  # and followed wherever allowed
    wait = settings.max_candidates
    assert (action[busy] == wait).all()
    # A busy robot's only action has probability 1: no policy gradient from it.
    assert (td[GROUP, "action_log_prob"][busy] == 0).all()
    assert td["next", "done"].any()  # episodes ended and the env reset itself


@pytest.mark.parametrize(
    ("algo", "critic_input"), [("ippo", "state"), ("mappo", "state"), ("mappo", "obs")]
)
def test_one_update_changes_parameters_with_finite_losses(env, algo, critic_input):
    settings = _settings(algo=algo, critic_input=critic_input, epochs=1, minibatch_size=10)
    torch.manual_seed(0)
    actor, critic = marl.make_actor(env, settings), marl.make_critic(env, settings)
    loss = marl.make_loss(actor, critic, settings)
    optimiser = torch.optim.Adam(loss.parameters(), lr=1e-3)
    batch = env.rollout(20, actor, break_when_any_done=False).detach()
    before = {k: v.clone() for k, v in loss.state_dict().items()}
    terms = marl.ppo_update(loss, optimiser, batch, settings, torch.Generator().manual_seed(0))
    assert set(terms) == {"loss_objective", "loss_critic", "loss_entropy", "entropy"}
    assert all(torch.isfinite(torch.tensor(v)) for v in terms.values())
    after = loss.state_dict()
    changed = [k for k in before if not torch.equal(before[k], after[k])]
    assert any("actor" in k for k in changed) and any("critic" in k for k in changed)
    assert batch[GROUP, "advantage"].shape == (20, 2, 1)


def test_mappo_state_critic_reads_the_global_state_and_ippo_does_not(env):
    td = env.rollout(3, marl.make_actor(env, _settings()), break_when_any_done=False)
    for algo, reads_state in (("mappo", True), ("ippo", False)):
        critic = marl.make_critic(env, _settings(algo=algo))
        value = critic(td.clone())[GROUP, "state_value"]
        other = td.clone()
        other["state"] = torch.rand_like(other["state"])
        changed = not torch.allclose(value, critic(other)[GROUP, "state_value"])
        assert changed == reads_state, algo
    centralised = marl.make_critic(env, _settings(algo="mappo", critic_input="obs"))
    value = centralised(td.clone())[GROUP, "state_value"]
    other = td.clone()
    other[OBS][:, 1] += 1.0  # robot 1's observation moves robot 0's value too
    assert not torch.allclose(value[:, 0], centralised(other)[GROUP, "state_value"][:, 0])


def test_training_runs_end_to_end_and_saves_a_loadable_policy(tmp_path, capsys):
    out = tmp_path / "run"
    argv = [
        "--map",
        "small",
        "--robots",
        "2",
        "--max-time-s",
        "30",
        "--max-candidates",
        "16",
        "--frames",
        "40",
        "--frames-per-batch",
        "20",
        "--minibatch-size",
        "10",
        "--epochs",
        "1",
        "--algo",
        "ippo",
        "--out",
        str(out),
    ]
    assert marl.main(argv) == 0
    printed = capsys.readouterr().out
    assert "frames=40" in printed and "frames_per_s=" in printed
    meta = json.loads((out / "settings.json").read_text())
    assert meta["settings"]["algo"] == "ippo"
    assert meta["spaces"] == {
        "robots": 2,
        "observation": 16 * 8 + 8,
        "actions": 17,
        "state": 64 * 64 + 8 * 2,
    }
    rows = (out / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("frames,") and len(rows) == 3  # header + one row per batch
    actor, settings = marl.load_actor(out)
    saved = torch.load(out / "policy.pt", weights_only=True)["actor"]
    assert all(torch.equal(v, saved[k]) for k, v in actor.state_dict().items())
    assert settings.frames == 40
    torch.manual_seed(0)  # the run's initial actor (train seeds torch with --seed)
    initial = marl.make_actor(marl.make_env(settings), settings).state_dict()
    assert all(v.shape == initial[k].shape for k, v in saved.items())
    assert any(not torch.equal(v, initial[k]) for k, v in saved.items())  # it learned


# ------------------------------------------------------------------- the trained actor as policy
EVAL = {"map": "small", "num_robots": 2, "max_time_s": 30.0, "slam": "perfect", "lidar_beams": 90}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny MAPPO run (K = 16 on the eval env's settings): its output folder."""
    out = tmp_path_factory.mktemp("mappo")
    marl.train(
        _settings(
            algo="mappo",
            frames=20,
            frames_per_batch=20,
            minibatch_size=10,
            epochs=1,
            env=["slam=perfect", "lidar_beams=90"],
            out=str(out),
        )
    )
    return out


def _episode(coordinator, seed=3, **changes):
    """One whole episode of ``coordinator``: (actions, goals given, final coverage); every
    action is checked against the mask."""
    env = acslam_env.parallel_env(**{**EVAL, "max_candidates": 16, **changes})
    obs, infos = env.reset(seed=seed)
    coordinator.reset(env)
    taken, goals = [], 0
    while env.agents:
        actions = coordinator.act(obs, infos)
        for agent, a in actions.items():
            assert obs[agent]["action_mask"][a], (agent, a)
        taken.append(actions)
        obs, _, _, _, infos = env.step(actions)
        goals += sum(e["kind"] == "goal_assigned" for i in infos.values() for e in i["events"])
    return taken, goals, infos["robot_0"]["coverage"]


def test_a_marl_output_runs_as_the_rl_coordinator(trained):
    import policies

    coordinator = policies.make("rl", path=trained)
    assert coordinator.torchrl and not coordinator.central
    assert coordinator.metadata["algorithm"] == "MAPPO"
    assert coordinator.metadata["settings"]["max_candidates"] == 16
    taken, goals, coverage = _episode(coordinator)
    assert len(taken) >= 3 and goals >= 2 and coverage > 0.2
    # Deterministic: the same episode again, from the folder or from its policy.pt.
    assert _episode(policies.make("rl", path=trained / "policy.pt"))[0] == taken
    assert _episode(coordinator)[0] == taken
    # Sampling: seeded, so the same seed gives the same episode.
    sampled = _episode(policies.make("rl", path=trained, deterministic=False, seed=1))[0]
    assert _episode(policies.make("rl", path=trained, deterministic=False, seed=1))[0] == sampled
    # More robots than in training: the shared actor acts for each on its own observation.
    assert _episode(coordinator, num_robots=3)[1] >= 2


def test_the_coordinator_acts_as_the_trained_actor(trained):
    """The actor rebuilt with torch alone gives the TorchRL actor's logits, and its most
    probable allowed action is the MaskedCategorical's deterministic one."""
    from tensordict.nn import InteractionType, set_interaction_type

    from policies.rl.torchrl_actor import load_actor

    actor, settings = marl.load_actor(trained)
    env = marl.make_env(settings)
    td = env.rollout(15, actor, break_when_any_done=False)
    env.close()
    rebuilt = load_actor(trained / "policy.pt")
    with torch.no_grad():
        logits = actor.module[0](td.clone())[GROUP, "logits"]
        with set_interaction_type(InteractionType.DETERMINISTIC):
            mode = actor(td.clone())[GROUP, "action"]
    assert torch.equal(rebuilt.net(td[OBS]), logits)
    probs = rebuilt.probabilities(td[OBS].numpy(), td[GROUP, "action_mask"].numpy())
    assert torch.equal(probs.argmax(-1), mode)
    assert (probs[~td[GROUP, "action_mask"]] == 0).all()


def test_a_marl_model_on_another_env_or_folder_raises_clearly(trained, tmp_path):
    import policies
    from policies.rl import ModelFileError, ModelFileNotFoundError, ModelMismatchError

    coordinator = policies.make("rl", path=trained)
    env = acslam_env.parallel_env(**EVAL, max_candidates=32)
    env.reset(seed=0)
    with pytest.raises(ModelMismatchError) as err:
        coordinator.reset(env)
    assert "max_candidates: the model was trained with 16, the env has 32" in str(err.value)
    env = acslam_env.parallel_env(**EVAL, max_candidates=16, obs_map_crop_px=16)
    env.reset(seed=0)
    with pytest.raises(
        ModelMismatchError, match="obs_map_crop_px: the model was trained with 0, the env has 16"
    ):
        coordinator.reset(env)
    with pytest.raises(ModelFileNotFoundError, match=r"no policy\.pt in folder"):
        policies.make("rl", path=tmp_path)
    (tmp_path / "policy.pt").write_text("not a torch file")
    with pytest.raises(ModelFileError, match="could not be read as a torch file"):
        policies.make("rl", path=tmp_path)
    torch.save({"actor": {"weight": torch.zeros(2, 2)}}, tmp_path / "policy.pt")
    with pytest.raises(ModelFileError, match=r"not the actor of python -m train\.marl"):
        policies.make("rl", path=tmp_path)


def test_bad_settings_exit_with_status_2(capsys):
    assert marl.main(["--algo", "qmix"]) == 2
    assert "--algo must be one of ippo, mappo" in capsys.readouterr().err
    assert marl.main(["--minibatch-size", "500", "--frames-per-batch", "100"]) == 2


# ----------------------------------------------------------------------------------- Ray
@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


def test_ray_collectors_return_the_frames_asked_and_follow_new_weights(env, local_ray):
    from train import ray_rollouts

    settings = ray_rollouts.RaySettings(**TINY, workers=2, frames_per_batch=20, frames=60)
    actor = marl.make_actor(env, settings)
    collector = ray_rollouts.ray_collector(env, actor, settings)
    try:
        batches = iter(collector)
        first = next(batches)
        assert first.batch_size == (2, 10)  # (workers, env steps of each)
        mask, action = first[GROUP, "action_mask"], first[GROUP, "action"]
        assert mask.gather(-1, action.unsqueeze(-1)).all()
        # The two workers run different episodes (their own seeds).
        assert not torch.equal(first[0]["state"], first[1]["state"])
        wait = settings.max_candidates
        assert (action != wait).any()
        # The workers act with their copies: changing the driver's actor (to always WAIT)
        # changes nothing until the weights are sent, and then every action.
        _biased(actor, favour=wait)
        second = next(batches)
        assert (second[GROUP, "action"] != wait).any()
        collector.update_policy_weights_()
        third = next(batches)
        assert third.numel() == 20
        assert (third[GROUP, "action"] == wait).all()
    finally:
        collector.shutdown()


def test_a_seeded_ray_run_is_reproducible(local_ray, tmp_path):
    """The workers seed their processes' torch generators: the same seed, the same policy."""
    from train import ray_rollouts

    saved = []
    for run in ("a", "b"):
        settings = ray_rollouts.RaySettings(
            **TINY,
            workers=2,
            frames_per_batch=20,
            frames=40,
            minibatch_size=10,
            epochs=1,
            algo="ippo",
            out=str(tmp_path / run),
        )
        marl.train(settings, make_collector=ray_rollouts.ray_collector)
        saved.append(torch.load(tmp_path / run / "policy.pt", weights_only=True)["actor"])
    assert all(torch.equal(v, saved[1][k]) for k, v in saved[0].items())


def test_ray_settings_need_whole_shares_per_worker():
    ray_rollouts = pytest.importorskip("train.ray_rollouts")
    with pytest.raises(ValueError, match="multiple of --workers"):
        ray_rollouts.RaySettings(workers=3, frames_per_batch=200).validate()
