"""The control period (``Scenario.control_period``): a decision holds its action over K exact engine steps, sums
their rewards, checks the FTB bound at every one of them and delivers the observation of the last; checked against
K engine steps of the same scenario with a decision every engine step."""

import json

import numpy as np
import pytest

import ftmas_env
from baselines import make_policy
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.errors import ScenarioError
from ftmas_env.policy import rollout

K = 10


def _pair(scenario_id="chain3-v0", batch=4, **overrides):
    """(the engine with a control period K, the same scenario's engine with K = 1), reset alike."""
    engines = [BatchedFTMAS(ftmas_env.get_scenario(scenario_id, control_period=period, **overrides), batch)
               for period in (K, 1)]
    for engine in engines:
        engine.reset(np.random.default_rng(3))
    return engines


def test_a_decision_is_k_engine_steps_with_the_action_held():
    held, single = _pair()
    rng = np.random.default_rng(0)
    sc = held.scenario
    for _ in range(5):
        a = rng.uniform(-0.3, 0.3, (4, sc.n_agents, sc.action_dim))
        obs, reward, terminated, truncated, info = held.step(a)
        steps = [single.step(a) for _ in range(K)]
        assert not terminated.any() and not truncated.any()
        assert np.array_equal(obs, steps[-1][0])  # the observation (and the messages in it) at the decision
        total = steps[0][1].copy()
        for step in steps[1:]:
            total += step[1]
        assert np.array_equal(reward, total)
        assert np.array_equal(info["ftb_value"], steps[-1][4]["ftb_value"])
        assert np.array_equal(info["ftb_peak"], np.max([s[4]["ftb_value"] for s in steps], axis=0))
        assert np.array_equal(info["time"], steps[-1][4]["time"]) and np.array_equal(held.buffer, single.buffer)
    assert np.allclose(held.time, 5 * K * sc.dt)


def test_the_bound_is_checked_at_every_engine_step():
    """An action that drives V beyond c2 within a decision ends the env at that engine step, with that step's
    outputs and the rewards summed up to it, while the other envs run the whole period."""
    held, single = _pair(batch=3)
    sc = held.scenario
    a = np.zeros((3, sc.n_agents, sc.action_dim))
    a[0, :, 0] = 1.0  # env 0 pushes every follower away at full input
    ended_at, taken = None, []
    for k in range(40 * K):
        taken.append(single.step(a))
        if taken[-1][2][0]:
            ended_at = k
            break
    assert ended_at is not None and ended_at % K != K - 1  # it ends inside a decision
    for _ in range(ended_at // K + 1):
        obs, reward, terminated, truncated, info = held.step(a)
    assert terminated.tolist() == [True, False, False]
    last = taken[ended_at]
    assert np.array_equal(obs[0], last[0][0]) and np.array_equal(info["error"][0], last[4]["error"][0])
    start = ended_at - ended_at % K
    assert np.array_equal(reward[0], np.sum([taken[k][1][0] for k in range(start, ended_at + 1)], axis=0))
    assert info["ftb_peak"][0] >= sc.ftb.c2 and info["time"][1] == pytest.approx((start + K) * sc.dt)


def test_the_horizon_truncates_at_the_last_decision():
    sc = ftmas_env.get_scenario("chain3-v0", control_period=K, horizon=0.5)
    engine = BatchedFTMAS(sc, 1)
    engine.reset(np.random.default_rng(0))
    ends = [engine.step(np.zeros((1, sc.n_agents, sc.action_dim)))[3][0] for _ in range(sc.n_decisions)]
    assert ends == [False] * (sc.n_decisions - 1) + [True] and sc.n_decisions == 5


@pytest.mark.parametrize("bad, match", [
    (0, "control_period must be an integer >= 1"), (2.5, "control_period must be an integer"),
    ("10", "control_period must be an integer"), (True, "control_period must be an integer"),
    (7, "not a whole number of control periods of 7 steps"), (10**30, "not a whole number of control periods")])
def test_a_bad_control_period_is_refused(bad, match):
    with pytest.raises(ScenarioError, match=match):
        ftmas_env.get_scenario("chain3-v0", control_period=bad)


def test_the_ftb_window_must_end_at_a_decision():
    base = ftmas_env.get_scenario("chain3-v0").to_dict()["ftb"]
    with pytest.raises(ScenarioError, match="ftb.T = 5.05 s must be a whole number of control periods"):
        ftmas_env.get_scenario("chain3-v0", control_period=K, ftb=dict(base, T=5.05))
    assert ftmas_env.get_scenario("chain3-v0", control_period=K, ftb=dict(base, T=5.0)).ftb.T == 5.0


def test_the_control_period_is_a_field_of_the_scenario_file(tmp_path):
    sc = ftmas_env.get_scenario("chain3-rl-v0")
    assert sc.control_period == K and sc.n_decisions == 200 and sc.decision_dt == pytest.approx(0.1)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(sc.to_dict()))
    assert ftmas_env.load_scenario(path).control_period == K
    bad = dict(sc.to_dict(), control_period=[10])
    path.write_text(json.dumps(bad))
    with pytest.raises(ScenarioError, match=f"scenario file {path}: control_period must be an integer"):
        ftmas_env.load_scenario(path)
    old = sc.to_dict()
    del old["control_period"]  # a file written before the field: one engine step a decision
    assert ftmas_env.scenario_from_dict(old).control_period == 1


def test_a_rollout_counts_decisions_and_the_peak_of_every_engine_step():
    sc = ftmas_env.get_scenario("chain3-rl-v0", horizon=2.0)
    res = rollout(sc, make_policy("oracle", sc), seeds=[1, 2])
    assert res.times[-1] == pytest.approx(2.0) and len(res.times) == sc.n_decisions + 1
    assert all(m["episode_length"] == sc.n_decisions and m["ftb_satisfied"] for m in res.metrics)
    full = ftmas_env.get_scenario("chain3-rl-v0")
    zero = rollout(full, make_policy("zero", full), seeds=[1])
    assert not zero.metrics[0]["ftb_satisfied"] and zero.metrics[0]["max_ftb_ratio"] >= 1.0


def test_the_baselines_take_the_decision_interval():
    """The observer of the observer + SMC integrates over a decision (substeps of at most observer_dt), and
    predicts its state estimate for the next decision."""
    sc = ftmas_env.get_scenario("chain3-rl-v0")
    smc = make_policy("observer-smc", sc)
    assert smc.substeps == 100  # 0.1 s in steps of 1e-3 s
    assert make_policy("observer-smc", ftmas_env.get_scenario("chain3-v0")).substeps == 10


def test_every_face_steps_a_decision():
    """The ParallelEnv, the Gymnasium centralized env and the SB3 VecEnv each advance one decision a step."""
    import gymnasium

    from ftmas_env.centralized import gym_id

    sc = ftmas_env.get_scenario("chain3-rl-v0")
    par = ftmas_env.parallel_env("chain3-rl-v0")
    par.reset(seed=0)
    _, _, _, _, infos = par.step({agent: np.zeros(sc.action_dim, np.float32) for agent in par.agents})
    assert infos["follower_0"]["time"] == pytest.approx(sc.decision_dt)
    cen = gymnasium.make(gym_id("chain3-rl-v0"))
    cen.reset(seed=0)
    assert cen.step(np.zeros(cen.action_space.shape, np.float32))[4]["time"] == pytest.approx(sc.decision_dt)
    vec = ftmas_env.make_vec_env("chain3-rl-v0", num_envs=2, seed=0)
    vec.reset()
    vec.step(np.zeros((vec.num_envs, sc.action_dim), np.float32))
    assert np.allclose(vec.core.time, sc.decision_dt)


@pytest.mark.slow
def test_ppo_with_the_shipped_control_period_config_improves_clearly_in_a_short_run(tmp_path):
    """The config of models/chain3-rl-ppo-v0 for 5e5 agent-steps (about 30 s here): the held-out return of its last
    evaluation beats the untrained start's by a clear margin, and the run's model round-trips through the Policy
    protocol with the actions it was evaluated with."""
    pytest.importorskip("stable_baselines3")
    from training.rl import config_for, train
    from training.sb3_policy import SB3Policy

    cfg = config_for("ppo", "chain3-rl-ppo-v0")
    cfg.update(timesteps=500_000, eval_every=250_000, eval_seeds=[10_000, 10_001, 10_002, 10_003],
               progress_bar=False, keep_best=False)
    train(cfg, tmp_path)
    rows = [line.split(",") for line in (tmp_path / "eval.csv").read_text().splitlines()]
    column = rows[0].index("return")
    start, end = float(rows[1][column]), float(rows[-1][column])
    assert end > start + 0.2 * abs(start), (start, end)
    sc = ftmas_env.get_scenario("chain3-rl-v0")
    policy = SB3Policy(tmp_path, sc)
    engine = BatchedFTMAS(sc, 2)
    engine.reset(np.random.default_rng(0))
    obs = engine.observe()
    first = policy.act(obs, np.ones(2, dtype=bool))
    again = SB3Policy(tmp_path, sc).act(obs, np.ones(2, dtype=bool))
    assert np.array_equal(first, again) and first.shape == (2, sc.n_agents, sc.action_dim)
