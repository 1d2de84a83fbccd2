"""The BenchMARL route (``ftmas train benchmarl``): the batched engine as a TorchRL env (TorchRL's own spec check,
episode ends, seeding), a short seeded MAPPO run that improves on its untrained start, the exported actor against
BenchMARL's deterministic policy and through the Policy protocol after a save/load round trip, bad configs."""

import json

import numpy as np
import pytest

pytest.importorskip("benchmarl")  # the marl extra; CI's last stage installs it

import torch  # noqa: E402

from ftmas_env.errors import OptionError  # noqa: E402
from training.benchmarl_trainer import DEFAULTS, check_config, train  # noqa: E402
from training.exported import ExportedPolicy  # noqa: E402
from training.torchrl_env import GROUP, FTMASTorchEnv  # noqa: E402

SETTINGS = {"features": "relative", "messages": "offset", "message_scale": 2.0}


def _env(seed=0, copies=3):
    return FTMASTorchEnv("chain3-rl-v0", copies, settings=SETTINGS, shaping=1.0, seed=seed)


def test_the_env_passes_torchrls_spec_check_and_is_seeded():
    from torchrl.envs.utils import check_env_specs

    check_env_specs(_env())
    torch.manual_seed(0)
    first = _env(seed=5).rollout(60, break_when_any_done=False)
    torch.manual_seed(0)
    again = _env(seed=5).rollout(60, break_when_any_done=False)
    other = _env(seed=6).rollout(60, break_when_any_done=False)
    assert torch.equal(first["next", GROUP, "observation"], again["next", GROUP, "observation"])
    assert not torch.equal(first["next", GROUP, "observation"], other["next", GROUP, "observation"])


def test_an_ended_copy_returns_its_last_observation_then_its_new_episode_at_the_reset():
    """A copy started beyond c2 terminates at its first step: the step gives the episode's last observation (that of
    the VecEnv's terminal_observation) and terminated; the collector's reset then gives the new episode's first."""
    env = _env(copies=2)
    td = env.reset()
    env.vec.core.reset(np.random.default_rng(1), env_ids=[0], initial={
        "follower_states": np.full((6, 3), 10.0)})  # V >= c2: terminated at the next step
    action = torch.zeros(2, 6, env.action_dim)
    td["agents", "action"] = action
    out = env.step(td)["next"]
    assert out["terminated"].tolist() == [[True], [False]] and not out["truncated"].any()
    ended = out[GROUP, "observation"][0]
    reset = env.reset(out.set("_reset", out["done"].clone()))
    assert not torch.equal(reset[GROUP, "observation"][0], ended)
    assert torch.equal(reset[GROUP, "observation"][1], out[GROUP, "observation"][1])  # not reset: unchanged


@pytest.mark.slow
def test_a_short_mappo_run_improves_on_its_untrained_start_and_exports_the_policys_actions(tmp_path):
    """On paper-rl-v0, 60,000 agent-steps (about half a minute alone): the held-out return of the untrained policy
    (the first evaluation, before any update) rises by more than half. The exported actor gives BenchMARL's
    deterministic actions, and the same actions after loading the run folder again."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    cfg = json.loads(json.dumps(DEFAULTS))
    cfg.update(scenario="paper-rl-v0", timesteps=60_000, num_envs=8, eval_every=10**9, eval_seeds=[10000, 10001],
               actor_cells=[64, 64], progress_bar=False)
    cfg["benchmarl"].update(lr=0.001, on_policy_collected_frames_per_batch=2048, on_policy_minibatch_size=512)
    experiment = train(cfg, tmp_path / "run")
    rows = (tmp_path / "run" / "eval.csv").read_text().splitlines()[1:]
    start, end = (float(r.split(",")[2]) for r in (rows[0], rows[-1]))
    assert end > start / 2 and end > start, (start, end)
    policy = ExportedPolicy(tmp_path / "run")
    features = 3 * torch.randn(5, 4, policy.interface.feature_dim)
    actor = policy.actor  # the folded normalization: its buffers
    with torch.no_grad():
        exported = actor(features.reshape(20, -1)).reshape(5, 4, -1)
        normalized = torch.clamp((features - actor.mean) / actor.scale, -10.0, 10.0)  # VecNormalize clip_obs
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            td = experiment.policy(TensorDict({GROUP: TensorDict({"observation": normalized}, batch_size=(5, 4))},
                                              batch_size=(5,)))
    assert torch.allclose(exported, torch.clamp(td[GROUP, "action"], -1, 1), atol=1e-6)
    from ftmas_env.engine.core import BatchedFTMAS

    core = BatchedFTMAS(policy.scenario, 3)
    core.reset(np.random.default_rng(0))
    obs, start_flags = core.observe(), np.ones(3, dtype=bool)
    again = ExportedPolicy(tmp_path / "run")
    policy.reset([0, 1, 2]), again.reset([0, 1, 2])
    assert np.array_equal(policy.act(obs, start_flags), again.act(obs, start_flags))


@pytest.mark.parametrize("change, match", [
    ({"algorithm": "qmix"}, "algorithm must be one of"),
    ({"actor_cells": [64, -1]}, "actor_cells must be a list of positive layer widths"),
    ({"critic_cells": 64}, "critic_cells must be a list"),
    ({"benchmarl": {"learning_rate": 0.1}}, r"'benchmarl' holds \['learning_rate'\]"),
    ({"algorithm_params": {"n_epochs": 3}}, r"'algorithm_params' holds \['n_epochs'\]"),
    ({"residual": "static-consensus"}, "learns from scratch"),
    ({"keep_best": "yes"}, "keep_best must be true or false"),
    ({"normalize_advantage": "yes"}, "normalize_advantage must be true or false"),
    ({"algorithm": "masac", "normalize_advantage": True}, "normalize_advantage is PPO's"),
])
def test_a_bad_config_is_refused_before_anything_is_written(tmp_path, change, match):
    cfg = dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", **change)
    with pytest.raises(OptionError, match=match):
        check_config(cfg)
    with pytest.raises(OptionError, match=match):
        train(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("algorithm", ["ippo", "masac"])
def test_the_export_gives_the_deterministic_action_of_each_algorithm(tmp_path, algorithm):
    """IPPO's unsquashed Gaussian (its mean, clipped) and MASAC's TanhNormal (tanh of its mean), untrained, with
    a normalizer that has seen data: the exported actor's actions are BenchMARL's deterministic ones."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from training.benchmarl_trainer import build_experiment, export_actor

    cfg = check_config(dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", algorithm=algorithm,
                            num_envs=2, actor_cells=[8]))
    experiment = build_experiment(cfg, SETTINGS, 6, tmp_path)
    env = experiment.collector.env.base_env
    env.rollout(20, break_when_any_done=False)  # the statistics move off their start
    path = tmp_path / "policy.pt2"
    export_actor(experiment.policy, env.normalizer, env.action_dim, cfg["algorithm_params"]["use_tanh_normal"], path)
    actor = torch.export.load(str(path)).module()
    features = 2 * torch.randn(3, 6, env.feature_dim)
    with torch.no_grad():
        exported = actor(features.reshape(18, -1)).reshape(3, 6, -1)
        normalized = torch.clamp((features - actor.mean) / actor.scale, -10.0, 10.0)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            td = experiment.policy(TensorDict({GROUP: TensorDict({"observation": normalized}, batch_size=(3, 6))},
                                              batch_size=(3,)))
    want = td[GROUP, "action"] if cfg["algorithm_params"]["use_tanh_normal"] else td[GROUP, "action"].clamp(-1, 1)
    assert torch.allclose(exported, want, atol=1e-5)
