"""The BenchMARL route (``ftmas train benchmarl``): the batched engine as a TorchRL env (TorchRL's own spec check,
episode ends, seeding), a short seeded MAPPO run that improves on its untrained start, the exported actor against
BenchMARL's deterministic policy and through the Policy protocol after a save/load round trip, bad configs."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("benchmarl")  # the marl extra; CI's last stage installs it

import torch  # noqa: E402

from ftmas_env.errors import OptionError  # noqa: E402
from training.benchmarl_trainer import DEFAULTS, check_config, train  # noqa: E402
from training.exported import ExportedPolicy  # noqa: E402
from training.torchrl_env import GROUP, FTMASTorchEnv  # noqa: E402

PROJECT = str(Path(__file__).resolve().parents[1])  # the source files' folder, by absolute path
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
    (the first evaluation, before any update) rises by more than half, and the free scale has moved. The exported
    actor gives BenchMARL's deterministic actions, and the same actions after loading the run folder again."""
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
    assert experiment.policy.module[0].module[0].module[0].scale_parameter.abs().max() > 0  # the free scale trains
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
    ({"free_scale": 1}, "free_scale must be true or false"),
    ({"critic_orthogonal": "no"}, "critic_orthogonal must be true or false"),
    ({"benchmarl": {"share_policy_params": False}}, "share_policy_params must stay true"),
    ({"actor_output_gain": -0.01}, "actor_output_gain"),
    ({"actor_output_gain": "small"}, "actor_output_gain"),
    ({"algorithm": "masac", "normalize_advantage": True}, "normalize_advantage is PPO's"),
    ({"probes": 0}, "probes"),
    ({"probes": 2.5}, "probes"),
    ({"probe_timesteps": 0}, "probe_timesteps"),
    ({"probes": 2, "seed": 1000}, "seed must be below 1000 with probes > 1"),
    ({"normalize_observation": "no"}, "normalize_observation must be true or false"),
    ({"normalize_reward": 1}, "normalize_reward must be true or false"),
])
def test_a_bad_config_is_refused_before_anything_is_written(tmp_path, change, match):
    cfg = dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", **change)
    with pytest.raises(OptionError, match=match):
        check_config(cfg)
    with pytest.raises(OptionError, match=match):
        train(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()


BENCHMARLS_ACTOR = {"free_scale": False, "actor_output_gain": None}


@pytest.mark.parametrize("algorithm, actor", [("ippo", BENCHMARLS_ACTOR), ("masac", BENCHMARLS_ACTOR),
                                              ("mappo", {"free_scale": True, "actor_output_gain": 0.5})])
def test_the_export_gives_the_deterministic_action_of_each_algorithm(tmp_path, algorithm, actor):
    """IPPO's unsquashed Gaussian (its mean, clipped) and MASAC's TanhNormal (tanh of its mean) with BenchMARL's
    actor (the network's 2 A outputs), and MAPPO's actor with a free scale, untrained, with a normalizer that has
    seen data: the exported actor's actions are BenchMARL's deterministic ones, and the file names no path of this
    machine."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from training.benchmarl_trainer import build_experiment, export_actor

    cfg = check_config(dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", algorithm=algorithm,
                            num_envs=2, actor_cells=[8], **actor))
    experiment = build_experiment(cfg, SETTINGS, 6, tmp_path)
    env = experiment.collector.env.base_env
    env.rollout(20, break_when_any_done=False)  # the statistics move off their start
    path = tmp_path / "policy.pt2"
    export_actor(experiment.policy, env.normalizer, env.action_dim, cfg["algorithm_params"]["use_tanh_normal"], path)
    with zipfile.ZipFile(path) as program:  # torch records each node's stack trace: the export drops them
        text = b"".join(program.read(name) for name in program.namelist())
    assert not any(path in text for path in (PROJECT.encode(), b"site-packages", b"/tmp/"))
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


def test_the_normalizations_switch_off_the_feature_statistics_and_on_the_return_scale():
    """``normalize_observation`` false: the observations are the raw features of a ``LearningVecEnv`` of the same
    seed stepped with the same actions. ``normalize_reward`` true: each follower's reward is divided by the running
    std of its discounted return, computed here from every return seen so far (pooled, with VecNormalize's prior of
    weight 1e-4 at mean 0 and variance 1; the return restarts where an episode ends), clipped at 10."""
    from training.learning_env import LearningVecEnv

    B, gamma = 3, 0.99
    env = FTMASTorchEnv("chain3-rl-v0", B, settings=SETTINGS, shaping=1.0, gamma=gamma, normalize_observation=False,
                        normalize_reward=True, seed=4)
    vec = LearningVecEnv("chain3-rl-v0", B, settings=SETTINGS, shaping=1.0, gamma=gamma)
    vec.seed(4)
    td, raw = env.reset(), vec.reset()
    assert np.array_equal(td[GROUP, "observation"].numpy(), raw.reshape(B, 6, -1))
    rng, returns, seen, ended = np.random.default_rng(0), np.zeros(B * 6), [], 0
    for _ in range(40):
        action = rng.uniform(-1.5, 1.5, (B, 6, env.action_dim)).astype(np.float32)
        td["agents", "action"] = torch.as_tensor(action)
        out = env.step(td)["next"]
        raw, reward, done, _ = vec.step(np.clip(action, -1, 1).reshape(B * 6, -1))
        returns = returns * gamma + reward
        seen.append(returns.copy())
        pooled = np.concatenate(seen)
        n = pooled.size + 1e-4
        mean = pooled.sum() / n
        var = (1e-4 * 1.0 + ((pooled - mean) ** 2).sum() + 1e-4 * mean**2) / n
        want = np.clip(reward / np.sqrt(var + 1e-8), -10, 10).reshape(B, 6, 1)
        np.testing.assert_allclose(out[GROUP, "reward"].numpy(), want, rtol=1e-5)
        kept = out[GROUP, "observation"].numpy()
        live = ~done.reshape(B, 6)[:, 0]
        assert np.array_equal(kept[live], raw.reshape(B, 6, -1)[live])
        returns[done] = 0.0
        ended += int(done.sum())
        td = env.reset(out.set("_reset", out["done"].clone())) if out["done"].any() else out
    assert ended > 0  # the random actions end some episodes: the return restarts there
    assert not np.allclose(out[GROUP, "reward"].numpy(), reward.reshape(B, 6, 1))  # the rewards are rescaled


def test_raw_features_export_the_actor_without_statistics_or_clip(tmp_path):
    """With ``normalize_observation`` false the exported actor reads the raw features: features of size 30 (beyond
    the normalizer's clip of 10) give BenchMARL's deterministic actions on the same features."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from training.benchmarl_trainer import build_experiment, export_actor

    cfg = check_config(dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", num_envs=2, actor_cells=[8],
                            actor_output_gain=0.5, normalize_observation=False))
    experiment = build_experiment(cfg, SETTINGS, 6, tmp_path)
    env = experiment.collector.env.base_env
    env.rollout(10, break_when_any_done=False)
    path = tmp_path / "policy.pt2"
    export_actor(experiment.policy, env.normalizer, env.action_dim, False, path)
    actor = torch.export.load(str(path)).module()
    features = 30 * torch.randn(3, 6, env.feature_dim)
    with torch.no_grad():
        exported = actor(features.reshape(18, -1)).reshape(3, 6, -1)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            td = experiment.policy(TensorDict({GROUP: TensorDict({"observation": features}, batch_size=(3, 6))},
                                              batch_size=(3,)))
    assert torch.allclose(exported, td[GROUP, "action"].clamp(-1, 1), atol=1e-5)
    assert not torch.allclose(exported, torch.zeros_like(exported), atol=0.05)  # the actions depend on the features


def _actor_outputs(folder, cfg_change):
    """The untrained MAPPO actor of chain3-rl-v0 (6 followers): its network, its loc and scale on random features
    (3, 6, F), the env and the experiment."""
    from tensordict import TensorDict

    from training.benchmarl_trainer import build_experiment

    cfg = check_config(dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", num_envs=2, **cfg_change))
    experiment = build_experiment(cfg, SETTINGS, 6, folder)
    env = experiment.collector.env.base_env
    features = 3 * torch.randn(3, 6, env.feature_dim)
    with torch.no_grad():
        td = experiment.policy(TensorDict({GROUP: TensorDict({"observation": features}, batch_size=(3, 6))},
                                          batch_size=(3,)))
    network = experiment.policy.module[0].module[0].module[0]
    return network, td[GROUP, "loc"], td[GROUP, "scale"], env, experiment


def test_a_free_scale_is_one_parameter_per_action_and_starts_at_the_mappings_value(tmp_path):
    """With ``free_scale`` the scale is the same for every feature vector and follower (0.135 from
    biased_softplus_0.135 at the parameter's 0), the network has A outputs, and the loss trains the parameter;
    without it the scale varies with the features."""
    network, loc, scale, env, experiment = _actor_outputs(tmp_path, {"free_scale": True})
    assert network.mlp.params["0", "weight"].shape == (env.action_dim, env.feature_dim)
    assert torch.allclose(scale, torch.full_like(scale, 0.135), atol=1e-6)
    assert loc.std() > 0
    optimized = [p for group in experiment.optimizers[GROUP]["loss_objective"].param_groups for p in group["params"]]
    assert any(p is network.scale_parameter for p in optimized)  # the actor's optimizer trains it
    scale = _actor_outputs(tmp_path, {"free_scale": False})[2]
    assert scale.std() > 1e-3


@pytest.mark.parametrize("cells", [[], [8]])
def test_the_output_gain_initializes_the_mean_layer_orthogonally_with_a_zero_bias(tmp_path, cells):
    """``actor_output_gain`` g: the loc rows W of the output layer satisfy W W^T = g^2 I (A <= F) and their bias is 0;
    the rows of a network scale keep torch's default; the same seed gives the same weights."""
    gain = 0.01
    for free_scale in (True, False):
        change = {"actor_cells": cells, "actor_output_gain": gain, "free_scale": free_scale}
        network, loc, _, env, _ = _actor_outputs(tmp_path, change)
        layers = network.mlp.params
        last = layers[str(2 * len(cells))]
        W, b = last["weight"][: env.action_dim], last["bias"][: env.action_dim]
        assert torch.allclose(W @ W.T, gain**2 * torch.eye(env.action_dim), atol=1e-9)
        assert torch.equal(b, torch.zeros_like(b))
        if not free_scale:
            assert last["weight"][env.action_dim:].abs().max() > 10 * gain  # torch's default init
        again = _actor_outputs(tmp_path, change)[0]
        assert torch.equal(again.mlp.params[str(2 * len(cells)), "weight"], last["weight"])


@pytest.mark.parametrize("algorithm", ["mappo", "ippo"])
def test_critic_orthogonal_initializes_every_critic_layer_as_stable_baselines3(tmp_path, algorithm):
    """``critic_orthogonal``: each layer W (out, in) of the critic the loss trains (MAPPO's reads the 6 followers'
    features, IPPO's one follower's) is orthogonal with gain sqrt(2) (hidden) or 1 (output) on its smaller side,
    with a zero bias; without it the layers keep torch's default."""
    from training.benchmarl_trainer import build_experiment

    def critic_layers(orthogonal):
        cfg = check_config(dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", algorithm=algorithm,
                                num_envs=2, critic_orthogonal=orthogonal))
        params = build_experiment(cfg, SETTINGS, 6, tmp_path).losses[GROUP].critic_network_params
        layers = {key[:-1] for key in params.keys(True, True)}
        return [params[key] for key in sorted(layers, key=lambda key: int(key[-1]))]

    layers = critic_layers(True)
    assert len(layers) == 3
    for i, layer in enumerate(layers):
        W, gain = layer["weight"].detach(), 1.0 if i == len(layers) - 1 else 2.0 ** 0.5
        gram = W @ W.T if W.shape[0] <= W.shape[1] else W.T @ W
        assert torch.allclose(gram, gain**2 * torch.eye(gram.shape[0]), atol=1e-5)
        assert torch.equal(layer["bias"], torch.zeros_like(layer["bias"]))
    default = critic_layers(False)[0]["weight"].detach()
    assert not torch.allclose(default @ default.T, 2.0 * torch.eye(64), atol=0.1)


def _tiny(**change) -> dict:
    """A config of a few seconds' training on paper-rl-v0."""
    cfg = json.loads(json.dumps(DEFAULTS))
    cfg.update(scenario="paper-rl-v0", timesteps=8192, num_envs=4, eval_every=4096, eval_seeds=[10000],
               progress_bar=False, **change)
    cfg["benchmarl"].update(on_policy_collected_frames_per_batch=1024, on_policy_minibatch_size=256)
    return cfg


@pytest.mark.slow
def test_probes_train_the_seed_whose_held_out_evaluation_ranks_first_as_that_seed_alone(tmp_path):
    """``probes`` 3 from seed 2: probes.csv holds the evaluations of seeds 2, 1002 and 2002 (at least the first
    and the last of each probe); probes.json's trained seed is the one whose best row ranks first (FTB rate, then
    return) by an independent reading of the csv; the run's eval.csv is that of a plain run of that seed, row for
    row; --force replaces the probed run (its files are a run's)."""
    import csv

    from training.runs import foreign_reason

    train(_tiny(seed=2, probes=3, probe_timesteps=4096), tmp_path / "probed")
    with (tmp_path / "probed" / "probes.csv").open() as f:
        rows = list(csv.DictReader(f))
    seeds = [int(r["seed"]) for r in rows]
    assert sorted(set(seeds)) == [2, 1002, 2002] and all(seeds.count(s) >= 2 for s in set(seeds))  # start and end
    best = {}
    for r in rows:
        key = (float(r["ftb_success_rate"]), float(r["return"]))
        best[int(r["seed"])] = max(best.get(int(r["seed"]), key), key)
    summary = json.loads((tmp_path / "probed" / "probes.json").read_text())
    assert summary["trained_seed"] == max(best, key=best.get)
    assert [p["seed"] for p in summary["probes"]] == [2, 1002, 2002]
    train(_tiny(seed=summary["trained_seed"]), tmp_path / "plain")
    probed, plain = ((tmp_path / name / "eval.csv").read_text() for name in ("probed", "plain"))
    assert probed == plain
    assert json.loads((tmp_path / "probed" / "config.json").read_text())["seed"] == 2
    assert foreign_reason(tmp_path / "probed") is None
    train(_tiny(seed=2), tmp_path / "probed", force=True)
    assert not (tmp_path / "probed" / "probes.csv").exists()


def test_the_probe_rule_ranks_the_ftb_rate_before_the_return_and_keeps_the_first_of_equals(tmp_path, monkeypatch):
    """The probes' evaluations stubbed: seed 1000 keeps the bound on more held-out seeds than seed 0 with a lower
    return, so it is trained; of equal best evaluations (seeds 1000 and 3000) the lower seed wins."""
    from training import benchmarl_trainer

    table = {0: [(0.0, -50.0), (0.5, -1.0)], 1000: [(0.0, -90.0), (0.75, -20.0), (0.1, -5.0)],
             2000: [(0.0, -30.0)], 3000: [(0.75, -20.0)]}

    def stub(cfg, settings, n_agents, folder, files, record):
        for i, (rate, ret) in enumerate(table[cfg["seed"]]):
            record(i, {"ftb_success_rate": rate, "return": ret})
        return None, None

    monkeypatch.setattr(benchmarl_trainer, "_evaluated_run", stub)
    cfg = check_config(dict(json.loads(json.dumps(DEFAULTS)), scenario="chain3-rl-v0", probes=4))
    assert benchmarl_trainer._probe(cfg, SETTINGS, 6, tmp_path) == 1000
    summary = json.loads((tmp_path / "probes.json").read_text())
    assert summary["trained_seed"] == 1000
    assert [p["best"]["ftb_success_rate"] for p in summary["probes"]] == [0.5, 0.75, 0.0, 0.75]
    assert len((tmp_path / "probes.csv").read_text().splitlines()) == 1 + 7
    assert benchmarl_trainer._probe(dict(cfg, probes=1, seed=7), SETTINGS, 6, tmp_path / "none") == 7
    assert not (tmp_path / "none").exists()
