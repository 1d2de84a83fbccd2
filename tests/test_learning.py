"""The learned-controller methods: the policy interface, residual RL, DAgger, SAC/TD3, and their models."""

import importlib.util
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import ftmas_env  # noqa: E402
from baselines.oracle import OraclePolicy  # noqa: E402
from baselines.static_consensus import StaticConsensusPolicy  # noqa: E402
from ftmas_env.errors import OptionError, ScenarioError  # noqa: E402
from ftmas_env.policy import rollout, uses_global_state  # noqa: E402
from training import SB3Policy  # noqa: E402
from training.dagger import DEFAULTS as DAGGER_DEFAULTS  # noqa: E402
from training.dagger import OracleTeacher  # noqa: E402
from training.dagger import train as train_dagger  # noqa: E402
from training.interface import PolicyInterface  # noqa: E402
from training.learning_env import LearningVecEnv  # noqa: E402
from training.rl import algorithm_kwargs, config_for, train  # noqa: E402
from training.runs import evaluate_model  # noqa: E402


def _obs(scenario, seed=0, steps=30):
    """Engine observations after a few steps of static consensus (B = 2)."""
    sc = ftmas_env.get_scenario(scenario)
    core = ftmas_env.BatchedFTMAS(sc, 2)
    core.reset(np.random.default_rng(seed))
    pol = StaticConsensusPolicy(sc)
    pol.reset([0, 1])
    start = np.ones(2, bool)
    for _ in range(steps):
        core.step(pol.act(core.observe(), start))
        start = np.zeros(2, bool)
    return sc, core


# ----- the interface -------------------------------------------------------------------------------------


def test_relative_features_are_those_of_the_local_observation_in_relative_coordinates():
    sc, core = _obs("chain3-v0")
    obs = core.observe()
    iface = PolicyInterface(sc, features="relative", messages="offset")
    feats = iface.features(obs)
    assert feats.shape == (2, sc.n_agents, iface.feature_dim) and feats.dtype == np.float32
    blocks = iface.layout.unpack(obs)
    # follower 0 is pinned: its first block is its tracking error; the others' is zero
    assert np.allclose(feats[:, 0, :3], core.x[:, 0] - core.x0, atol=1e-5)
    assert np.all(feats[:, 1:, :3] == 0)
    # translation invariance: shifting every state (own, leader, neighbours, messages) by the same vector
    shift = np.array([5.0, 0.0, 0.0])  # a position shift: e^{A dt} leaves it as it is
    moved = obs.copy()
    for name in ("own", "leader", "neighbor_message"):
        view = iface.layout.unpack(moved)[name]
        pinned = blocks["pinning_weight"] > 0 if name == "leader" else True
        mask = blocks["neighbor_mask"][..., None] if name == "neighbor_message" else 1.0
        view += np.where(pinned, shift * mask, 0.0)
    iface.layout.unpack(moved)["neighbor_output"][...] += shift[0] * blocks["neighbor_mask"][..., None]
    assert np.allclose(iface.features(moved), feats, atol=1e-4)
    # locality: an agent's features depend on its own observation row only
    other = obs.copy()
    other[:, 3] += 100.0
    changed = iface.features(other)
    assert np.array_equal(np.delete(changed, 3, axis=1), np.delete(feats, 3, axis=1))


def test_offset_messages_and_labels_invert_each_other():
    sc, core = _obs("chain3-v0")
    obs = core.observe()
    iface = PolicyInterface(sc, features="relative", messages="offset", message_scale=2.0)
    a = np.random.default_rng(0).uniform(-1, 1, (2, sc.n_agents, iface.action_dim))
    env = iface.env_actions(a, obs, np.zeros(2, bool))
    assert np.allclose(env[..., 1:], iface.layout.unpack(obs)["own"] + 2.0 * a[..., 1:])
    assert np.allclose(iface.network_labels(env, obs), a)


def test_interface_settings_are_checked():
    with pytest.raises(OptionError, match="features must be one of"):
        PolicyInterface("chain3-v0", features="absolute")
    with pytest.raises(OptionError, match="residual must be one of"):
        PolicyInterface("chain3-v0", residual="lqr")
    with pytest.raises(OptionError, match="needs message_size"):
        PolicyInterface(ftmas_env.get_scenario("chain3-v0", message_size=2), messages="offset")
    with pytest.raises(OptionError, match="residual_scale"):
        PolicyInterface("chain3-v0", residual="static-consensus", residual_scale=-1)


# ----- residual RL ---------------------------------------------------------------------------------------


def _zero_model(venv):
    """An untrained PPO model whose mean action is exactly 0."""
    import torch
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, seed=0, device="cpu")
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    return model


@pytest.mark.parametrize("base", ["static-consensus", "observer-smc"])
def test_residual_with_zero_correction_is_its_base_exactly(base):
    from baselines import make_policy

    sc = ftmas_env.get_scenario("chain3-v0", horizon=3.0)
    iface = PolicyInterface(sc, features="relative", residual=base)
    policy = SB3Policy.from_model(_zero_model(LearningVecEnv(sc, 1, settings=iface.settings)), iface)
    seeds = [20_000, 20_001]
    ours, theirs = rollout(sc, policy, seeds), rollout(sc, make_policy(base, sc), seeds)
    assert np.array_equal(ours.u, theirs.u, equal_nan=True) and np.array_equal(ours.x, theirs.x, equal_nan=True)
    assert ours.metrics == theirs.metrics
    assert iface.action_dim == sc.agent.m  # the correction is on the control only; messages are the base's


def test_residual_correction_is_added_to_the_base_control():
    sc, core = _obs("chain3-v0")
    obs = core.observe()
    iface = PolicyInterface(sc, residual="static-consensus", residual_scale=0.5)
    base = StaticConsensusPolicy(sc)
    iface.reset([1, 2])
    base.reset([1, 2])
    start = np.ones(2, bool)
    corr = np.full((2, sc.n_agents, 1), 0.2)
    got = iface.env_actions(corr, obs, start)
    want = base.act(obs, start)
    assert np.allclose(got[..., :1], want[..., :1] + 0.1) and np.array_equal(got[..., 1:], want[..., 1:])


# ----- DAgger --------------------------------------------------------------------------------------------


def test_oracle_teacher_sends_the_leader_state():
    sc, core = _obs("chain3-v0")
    teacher = OracleTeacher(sc)
    acts = teacher.act(core.observe(), np.ones(2, bool), core.state())
    oracle = OraclePolicy(sc).act(core.observe(), np.ones(2, bool), core.state())
    assert np.array_equal(acts[..., :1], oracle[..., :1])
    assert np.array_equal(acts[..., 1:], np.broadcast_to(core.x0[:, None, :], acts[..., 1:].shape))


def _dagger_cfg(**changes):
    cfg = json.loads(json.dumps(DAGGER_DEFAULTS))
    cfg.update(scenario="chain3-v0", num_envs=4, iterations=2, steps_per_iteration=2000, epochs=12,
               eval_seeds=[10_000, 10_001], progress_bar=False, seed=0)
    cfg.update(changes)
    return cfg


@pytest.mark.slow
def test_dagger_student_learns_from_local_observations_only(tmp_path):
    cfg = _dagger_cfg()
    sc = ftmas_env.get_scenario("chain3-v0")
    student = train_dagger(cfg, tmp_path)
    iface = PolicyInterface.from_config(sc, cfg)
    assert student.observation_space.shape == (iface.feature_dim,)
    policy = SB3Policy(tmp_path)
    assert not uses_global_state(policy)
    # the student's action of follower i is a function of follower i's observation row alone
    _, core = _obs("chain3-v0")
    obs = core.observe()
    policy.reset([0, 1])
    a = policy.act(obs, np.zeros(2, bool))
    other = obs.copy()
    other[:, 4] = np.random.default_rng(1).standard_normal(other[:, 4].shape)
    b = policy.act(other, np.zeros(2, bool))
    assert np.array_equal(np.delete(a, 4, axis=1), np.delete(b, 4, axis=1))
    # it improved clearly over its untrained start: the zero-ish start violates FTB, the student keeps it
    untrained = _zero_model(LearningVecEnv(sc, 1, settings=iface.settings))
    before = evaluate_model(untrained, iface, None, cfg["eval_seeds"])
    after = json.loads((tmp_path / "final_eval.json").read_text())
    assert before["ftb_success_rate"] == 0.0 and after["ftb_success_rate"] == 1.0, (before, after)
    recorded = json.loads((tmp_path / "config.json").read_text())
    assert recorded["label"] == "imitation of oracle"
    assert (recorded["trainer"], recorded["model_format"], "algorithm" in recorded) == ("dagger", "ppo", False)
    # save/load: the loaded student acts as the one in memory
    from stable_baselines3.common.vec_env import VecNormalize

    norm = VecNormalize.load(str(tmp_path / "vecnormalize.pkl"), LearningVecEnv(sc, 1, settings=iface.settings))
    norm.training = False
    in_memory = SB3Policy.from_model(student, PolicyInterface.from_config(sc, cfg), norm)
    in_memory.reset([0, 1])
    assert np.array_equal(in_memory.act(obs, np.zeros(2, bool)), a)


def test_dagger_refuses_bad_settings(tmp_path):
    with pytest.raises(OptionError, match="teacher must be"):
        train_dagger(_dagger_cfg(teacher="static-consensus"), tmp_path)
    with pytest.raises(OptionError, match="beta must be in"):
        train_dagger(_dagger_cfg(beta=1.5), tmp_path)
    with pytest.raises(OptionError, match="residual to null"):
        train_dagger(_dagger_cfg(residual="static-consensus"), tmp_path)
    with pytest.raises(OptionError, match="message_size must be 0 or 3"):
        train_dagger(_dagger_cfg(messages="free", overrides={"message_size": 2}), tmp_path)
    assert not any(tmp_path.iterdir())  # nothing written


# ----- SAC, TD3, residual PPO: short runs improve clearly ------------------------------------------------


def _rl_cfg(algorithm, **changes):
    cfg = config_for(algorithm)
    cfg.update(scenario="paper-rl-v0", num_envs=4, seed=0, eval_every=10**9, eval_seeds=[10_000, 10_001],
               progress_bar=False, checkpoint_every=10**9)
    cfg.update(changes)
    return cfg


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["sac", "td3"])
def test_short_off_policy_training_improves_clearly(tmp_path, algorithm):
    from training.sb3_policy import algorithm_class

    cfg = _rl_cfg(algorithm, timesteps=12_000, features="relative")
    cfg[algorithm].update(learning_starts=1_000, **({"learning_rate": 1e-3, "gradient_steps": 2}
                                                     if algorithm == "td3" else {}))
    iface = PolicyInterface(cfg["scenario"], features="relative")
    venv = LearningVecEnv(cfg["scenario"], 1, settings=iface.settings)
    kwargs = algorithm_kwargs(cfg[algorithm], iface.action_dim)
    untrained = algorithm_class(algorithm)("MlpPolicy", venv, seed=0, device="cpu", **kwargs)
    before = evaluate_model(untrained, iface, None, cfg["eval_seeds"])["return"]
    train(cfg, tmp_path)
    after = json.loads((tmp_path / "final_eval.json").read_text())["return"]
    assert after > before + 0.4 * abs(before), (before, after)
    _assert_round_trip(tmp_path, algorithm)


@pytest.mark.slow
def test_short_residual_training_improves_on_its_base(tmp_path):
    cfg = _rl_cfg("ppo", timesteps=40_000, features="relative", residual="static-consensus", num_envs=8)
    cfg["ppo"].update(n_steps=256, batch_size=1024)
    base = rollout(cfg["scenario"], StaticConsensusPolicy(cfg["scenario"]), cfg["eval_seeds"]).metrics
    before = float(np.mean([m["return"] for m in base]))
    train(cfg, tmp_path)
    after = json.loads((tmp_path / "final_eval.json").read_text())
    assert after["return"] > before + 0.2 * abs(before) and after["ftb_success_rate"] == 1.0, (before, after)
    assert json.loads((tmp_path / "config.json").read_text())["label"] == "residual on static-consensus"
    _assert_round_trip(tmp_path, "ppo")


def _assert_round_trip(path, algorithm):
    """The model loaded from its run folder acts exactly as the one loaded by hand."""
    from stable_baselines3.common.vec_env import VecNormalize

    from training.sb3_policy import algorithm_class

    cfg = json.loads((path / "config.json").read_text())
    sc = ftmas_env.get_scenario(cfg["scenario"])
    loaded = SB3Policy(path)
    iface = PolicyInterface.from_config(sc, cfg)
    norm = VecNormalize.load(str(path / "vecnormalize.pkl"), LearningVecEnv(sc, 1, settings=iface.settings))
    norm.training = False
    by_hand = SB3Policy.from_model(algorithm_class(algorithm).load(path / "model.zip", device="cpu"), iface, norm)
    _, core = _obs(cfg["scenario"])
    for policy in (loaded, by_hand):
        policy.reset([3, 4])
    start = np.ones(2, bool)
    assert np.array_equal(loaded.act(core.observe(), start), by_hand.act(core.observe(), start))


@pytest.mark.slow
def test_init_from_must_match_the_run(tmp_path):
    cfg = _dagger_cfg(iterations=1, steps_per_iteration=50)
    train_dagger(cfg, tmp_path / "dagger")
    bad = config_for("ppo")
    bad.update(scenario="chain3-v0", init_from=str(tmp_path / "dagger"), features="raw")
    with pytest.raises(OptionError, match="its features is 'relative'"):
        train(bad, tmp_path / "ft")
    other = config_for("sac")
    other.update(scenario="chain3-v0", init_from=str(tmp_path / "dagger"), features="relative", messages="offset",
                 message_scale=2.0)
    with pytest.raises(OptionError, match="its model is a ppo model, this run trains sac"):
        train(other, tmp_path / "ft")
    good = config_for("ppo")
    good.update(scenario="chain3-v0", init_from=str(tmp_path / "dagger"), features="relative", messages="offset",
                message_scale=2.0, timesteps=512, num_envs=1, eval_every=10**9, checkpoint_every=10**9,
                progress_bar=False, eval_seeds=[10_000])
    good["ppo"].update(n_steps=64, batch_size=64)
    model = train(good, tmp_path / "ft")
    assert model.num_timesteps >= 512
    label = json.loads((tmp_path / "ft" / "config.json").read_text())["label"]
    assert label == "imitation of oracle, fine-tuned with ppo"


# ----- ARS ------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_short_ars_run_learns_to_keep_the_bound_from_scratch(tmp_path):
    from training.ars import DEFAULTS as ARS_DEFAULTS
    from training.ars import train as train_ars

    cfg = json.loads(json.dumps(ARS_DEFAULTS))
    cfg.update(scenario="chain3-pinned-v0", iterations=25, directions=8, top=4, eval_every=10**12,
               eval_seeds=[10_000, 10_001], progress_bar=False)
    model = train_ars(cfg, tmp_path)
    rows = (tmp_path / "eval.csv").read_text().splitlines()
    first, last = (dict(zip(rows[0].split(","), r.split(","))) for r in (rows[1], rows[-1]))
    assert float(first["ftb_success_rate"]) == 0.0 and float(last["ftb_success_rate"]) == 1.0, (first, last)
    assert float(last["return"]) > 0.5 * float(first["return"])
    recorded = json.loads((tmp_path / "config.json").read_text())
    assert recorded["label"] == "learned"
    assert (recorded["trainer"], recorded["model_format"], "algorithm" in recorded) == ("ars", "ppo", False)
    assert model.policy.action_net.weight.abs().sum() > 0
    _assert_round_trip(tmp_path, "ppo")


def test_ars_residual_starts_as_its_base(tmp_path):
    from training.ars import DEFAULTS as ARS_DEFAULTS
    from training.ars import train as train_ars

    cfg = json.loads(json.dumps(ARS_DEFAULTS))
    cfg.update(scenario="chain3-v0", overrides={"horizon": 2.0}, residual="static-consensus", iterations=1,
               directions=2, top=1, eval_every=10**12, eval_seeds=[10_000], progress_bar=False)
    train_ars(cfg, tmp_path)
    first = (tmp_path / "eval.csv").read_text().splitlines()[1].split(",")
    sc = ftmas_env.get_scenario("chain3-v0", horizon=2.0)
    base = rollout(sc, StaticConsensusPolicy(sc), [10_000]).metrics[0]
    assert float(first[2]) == pytest.approx(base["return"], rel=1e-6)
    assert json.loads((tmp_path / "config.json").read_text())["residual"] == "static-consensus"


# ----- the multi-agent route: PettingZoo through RLlib, exported actor ------------------------------------


def test_interface_env_passes_the_pettingzoo_parallel_api_test_and_keeps_obs_local():
    from pettingzoo.test import parallel_api_test

    from training.interface_env import InterfaceParallelEnv

    settings = {"features": "relative", "messages": "offset", "message_scale": 2.0}
    env = InterfaceParallelEnv("chain3-v0", settings)
    parallel_api_test(env, num_cycles=30)
    obs, _ = env.reset(seed=3)
    core = env.env.core
    feats = PolicyInterface("chain3-v0", **settings).features(core.observe())[0]
    for i, agent in enumerate(env.possible_agents):
        assert np.array_equal(obs[agent]["obs"], feats[i])  # the actor's input: local features only
    e = core.tracking_error()[0].reshape(-1)
    assert np.allclose(obs["follower_0"]["state"][: e.size], e, atol=1e-6)
    # bad actions: a clear ActionError, and a NaN is refused by the env underneath
    from ftmas_env.errors import ActionError

    good = {agent: np.zeros(4, np.float32) for agent in env.possible_agents}
    with pytest.raises(ActionError, match="exactly the live agents"):
        env.step(dict(list(good.items())[1:]))
    with pytest.raises(ActionError, match="4 finite real numbers"):
        env.step(dict(good, follower_0=np.zeros(3)))
    with pytest.raises(ActionError, match="NaN"):
        env.step(dict(good, follower_0=np.array([np.nan, 0, 0, 0])))


@pytest.mark.slow
def test_rllib_route_trains_on_a_local_ray_runtime_and_exports_a_policy(tmp_path):
    pytest.importorskip("ray.rllib")
    from training.exported import ExportedPolicy
    from training.rllib import DEFAULTS as RLLIB_DEFAULTS
    from training.rllib import train as train_rllib

    cfg = json.loads(json.dumps(RLLIB_DEFAULTS))
    cfg.update(scenario="chain3-v0", overrides={"horizon": 1.0}, iterations=1, num_env_runners=1, eval_every=1,
               eval_seeds=[10_000], progress_bar=False)
    cfg["ppo"].update(train_batch_size_per_learner=600, minibatch_size=300, num_epochs=1)
    train_rllib(cfg, tmp_path)
    assert (tmp_path / "policy.pt2").is_file() and (tmp_path / "eval.csv").is_file()
    policy = ExportedPolicy(tmp_path)
    assert not uses_global_state(policy)
    res = rollout(policy.scenario, policy, seeds=[1, 2], n_steps=20)
    assert len(res.metrics) == 2
    # the exported actor loads through ftmas evaluate's loader and acts the same
    from training.evaluate import load_policy

    loaded = load_policy(str(tmp_path), policy.scenario)
    _, core = _obs("chain3-v0")
    obs = core.observe()
    assert np.array_equal(loaded.act(obs, np.ones(2, bool)), policy.act(obs, np.ones(2, bool)))
    assert json.loads((tmp_path / "config.json").read_text())["label"] == "learned"


def test_exported_policy_refuses_a_foreign_layout(tmp_path):
    import torch

    from training.exported import ExportedPolicy

    program = torch.export.export(torch.nn.Linear(5, 1), (torch.zeros(2, 5),),
                                  dynamic_shapes=({0: torch.export.Dim("batch")},))
    torch.export.save(program, str(tmp_path / "policy.pt2"))
    (tmp_path / "config.json").write_text(json.dumps({"scenario": "chain3-v0", "features": "relative"}))
    with pytest.raises(OptionError, match="different scenario layout"):
        ExportedPolicy(tmp_path)
    (tmp_path / "policy.pt2").write_bytes(b"not an exported program")
    with pytest.raises(OptionError, match="not an exported actor"):
        ExportedPolicy(tmp_path)


# ----- bad configurations: a clear error, nothing written ---------------------------------------------


def test_trainers_refuse_bad_configurations(tmp_path):
    from training.ars import DEFAULTS as ARS_DEFAULTS
    from training.ars import train as train_ars
    from training.rllib import DEFAULTS as RLLIB_DEFAULTS
    from training.rllib import check_config as check_rllib

    def ars(**changes):
        cfg = json.loads(json.dumps(ARS_DEFAULTS))
        cfg.update(progress_bar=False, **changes)
        return cfg

    with pytest.raises(OptionError, match="top must be at most directions"):
        train_ars(ars(directions=4, top=8), tmp_path)
    with pytest.raises(OptionError, match="randomize must be"):
        train_ars(ars(randomize={"kind": "delay"}), tmp_path)
    with pytest.raises(OptionError, match="randomize must be"):
        train_ars(ars(randomize={"override": "init_scale", "values": []}), tmp_path)
    with pytest.raises(OptionError, match="randomize must be"):
        train_ars(ars(randomize={"override": "init_scale", "values": 2.0}), tmp_path)
    with pytest.raises(ScenarioError, match="unknown scenario override 'init_scal'"):
        train_ars(ars(scenario="chain3-v0", randomize={"override": "init_scal", "values": [2.0]}), tmp_path)
    with pytest.raises(ScenarioError, match="init_scale must be positive"):
        train_ars(ars(scenario="chain3-v0", randomize={"override": "init_scale", "values": [1.0, -2.0]}), tmp_path)
    with pytest.raises(OptionError, match="objective must be one of"):
        train_ars(ars(objective="speed"), tmp_path)
    with pytest.raises(OptionError, match="unknown perturbation kind"):
        train_ars(ars(scenario="chain3-v0", randomize={"kind": "wind", "param": "p", "values": [0.1]}), tmp_path)
    with pytest.raises(OptionError, match="step_size"):
        train_ars(ars(step_size=-1), tmp_path)
    with pytest.raises(OptionError, match="features"):
        train_ars(ars(features="absolute"), tmp_path)
    with pytest.raises(OptionError, match="residual to null"):
        check_rllib(dict(json.loads(json.dumps(RLLIB_DEFAULTS)), residual="static-consensus"))
    if importlib.util.find_spec("ray") is not None:
        rllib_cfg = json.loads(json.dumps(RLLIB_DEFAULTS))
        rllib_cfg["ppo"]["n_steps"] = 64  # an SB3 argument
        with pytest.raises(OptionError, match="RLlib's PPO does not take"):
            check_rllib(rllib_cfg)
    bad = _rl_cfg("sac", timesteps=100)
    bad["sac"]["n_epochs"] = 3  # a PPO argument
    with pytest.raises(OptionError, match="SAC does not take"):
        train(bad, tmp_path)
    assert not any(tmp_path.iterdir())


def test_a_config_file_for_one_algorithm_is_refused_by_another(tmp_path):
    path = tmp_path / "ppo.yaml"
    path.write_text("scenario: chain3-v0\nppo: {n_steps: 64}\n")
    assert config_for("ppo", path)["ppo"]["n_steps"] == 64
    with pytest.raises(OptionError, match="is for ppo"):
        config_for("sac", path)
    (tmp_path / "x.yaml").write_text("algorithm: td3\n")
    with pytest.raises(OptionError, match="is for td3"):
        config_for("ppo", tmp_path / "x.yaml")
    (tmp_path / "y.yaml").write_text("- a list\n")
    with pytest.raises(OptionError, match="must hold a mapping"):
        config_for("ppo", tmp_path / "y.yaml")


def test_trainer_command_line_runs_and_refuses_a_second_run_into_the_same_folder(tmp_path, capsys):
    from ftmas_env.cli import main as ftmas

    cfg = tmp_path / "ars.yaml"
    cfg.write_text("scenario: chain3-v0\noverrides: {horizon: 1.0}\niterations: 1\ndirections: 2\ntop: 1\n"
                   "eval_seeds: [10000]\n")
    out = tmp_path / "run"
    assert ftmas(["train", "ars", "--config", str(cfg), "--seed", "3", "--no-progress", "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["seed"] == 3
    assert "ftb_success_rate" in capsys.readouterr().out
    before = (out / "model.zip").read_bytes()
    assert ftmas(["train", "ars", "--config", str(cfg), "--no-progress", "--out", str(out)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (out / "model.zip").read_bytes() == before
    assert ftmas(["train", "ars", "--config", str(cfg), "--no-progress", "--force", "--out", str(out)]) == 0
    assert ftmas(["train", "dagger", "--config", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2
    assert "cannot be read" in capsys.readouterr().err


def test_ars_randomizes_a_scenario_override_such_as_the_initial_box(tmp_path):
    """``randomize: {override, values}``: one scenario per value (the box x s, c1 and c2 x s^2), and a short run over
    them trains and writes its model."""
    from training.ars import DEFAULTS as ARS_DEFAULTS
    from training.ars import train as train_ars
    from training.ars import training_scenarios

    base = ftmas_env.get_scenario("chain3-v0")
    scenarios = training_scenarios(base, {"override": "init_scale", "values": [1.0, 4.0]})
    assert [sc.ftb.c2 for sc in scenarios] == [base.ftb.c2, 16 * base.ftb.c2]
    assert scenarios[1].init.follower_halfwidth == 4 * base.init.follower_halfwidth
    cfg = dict(json.loads(json.dumps(ARS_DEFAULTS)), scenario="chain3-v0", iterations=2, directions=2, top=1,
               progress_bar=False, eval_seeds=[10000], randomize={"override": "init_scale", "values": [1.0, 4.0]})
    train_ars(cfg, tmp_path / "run")
    assert (tmp_path / "run" / "model.zip").exists()
    assert json.loads((tmp_path / "run" / "config.json").read_text())["randomize"]["override"] == "init_scale"
