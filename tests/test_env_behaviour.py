"""Determinism, locality, reward and termination against independent computation, bad input."""

import numpy as np
import pytest

import ftmas_env
from ftmas_env.errors import ActionError, OptionError

from .conftest import zero_actions


def _rollout(env, seed, steps, action_seed=0):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    trace = [np.concatenate([obs[a] for a in env.possible_agents] + [np.zeros(env.num_agents)])]
    for _ in range(steps):
        acts = {a: rng.uniform(-0.2, 0.2, env.action_space(a).shape) for a in env.agents}
        obs, rew, term, trunc, _ = env.step(acts)
        trace.append(np.concatenate([obs[a] for a in env.possible_agents] + [list(rew.values())]))
        if not env.agents:
            break
    return np.array(trace)


@pytest.mark.parametrize("scenario_id", ["paper-v0", "paper-distributed-v0", "chain3-v0"])
def test_multi_step_determinism(scenario_id):
    a = _rollout(ftmas_env.parallel_env(scenario_id), seed=11, steps=500)
    b = _rollout(ftmas_env.parallel_env(scenario_id), seed=11, steps=500)
    assert len(a) == 501 and np.array_equal(a, b)
    c = _rollout(ftmas_env.parallel_env(scenario_id), seed=12, steps=500)
    assert not np.allclose(a[0], c[0])


def test_reset_without_seed_continues_the_stream():
    env = ftmas_env.parallel_env("paper-v0")
    first, _ = env.reset(seed=5)
    second, _ = env.reset()
    assert not np.array_equal(first["follower_0"], second["follower_0"])
    again, _ = env.reset(seed=5)
    assert np.array_equal(first["follower_0"], again["follower_0"])


def test_observation_layout_holds_local_information():
    env = ftmas_env.parallel_env("paper-distributed-v0")
    sc = env.scenario
    obs, _ = env.reset(seed=0)
    x, w, x0 = env.core.x[0], env.core.w[0], env.core.x0[0]
    lay = env.observation_layout
    index, weight, mask = sc.topology.neighbors
    msgs = np.arange(sc.n_agents * sc.info.message_size, dtype=float).reshape(sc.n_agents, -1)
    acts = {a: np.r_[0.0, msgs[i]] for i, a in enumerate(env.agents)}
    obs, *_ = env.step(acts)
    x, w, x0, t = env.core.x[0], env.core.w[0], env.core.x0[0], env.core.time[0]
    for i, agent in enumerate(env.possible_agents):
        o = lay.unpack(obs[agent])
        assert np.allclose(o["own"], x[i]) and np.allclose(o["disturbance"], w[i])
        assert np.isclose(o["time"][0], t)
        assert np.allclose(o["gamma"][0], [np.sin(t), np.cos(t)])
        pinned = sc.topology.pinning[i] > 0
        assert o["pinning_weight"][0] == sc.topology.pinning[i]
        assert np.allclose(o["leader"], x0 if pinned else 0.0)
        for slot in range(index.shape[1]):
            j = index[i, slot]
            expect_y = sc.agent.C @ x[j] if mask[i, slot] else 0.0
            assert np.allclose(o["neighbor_output"][slot], expect_y)
            assert np.allclose(o["neighbor_message"][slot], msgs[j] if mask[i, slot] else 0.0)
            assert o["neighbor_weight"][slot] == weight[i, slot]


def test_locality_non_neighbours_do_not_change_an_observation():
    sc = ftmas_env.get_scenario("chain3-v0")  # path 0-1-2-3-4-5, only 0 pinned
    base = ftmas_env.parallel_env(sc)
    pert = ftmas_env.parallel_env(sc)
    ob, _ = base.reset(seed=1)
    x = base.core.x[0].copy()
    x_pert = x.copy()
    x_pert[4] += 10.0  # follower 4: neighbour of 3 and 5 only
    opts = {"leader_state": base.core.x0[0].copy(), "disturbance_states": base.core.w[0].copy()}
    op, _ = pert.reset(seed=1, options=opts | {"follower_states": x_pert})
    ob, _ = base.reset(seed=1, options=opts | {"follower_states": x})
    for i in (0, 1, 2):
        assert np.array_equal(ob[f"follower_{i}"], op[f"follower_{i}"])
    for i in (3, 4, 5):
        assert not np.array_equal(ob[f"follower_{i}"], op[f"follower_{i}"])
    # a message reaches only the neighbours, one step later
    acts = zero_actions(base)
    loud = dict(acts, follower_4=np.r_[0.0, 5.0, 5.0, 5.0].astype(np.float32))
    o1, *_ = base.step(acts)
    o2, *_ = pert.step(loud)
    lay = base.observation_layout
    for i in (0, 1, 2):
        assert np.array_equal(lay.unpack(o1[f"follower_{i}"])["neighbor_message"],
                              lay.unpack(o2[f"follower_{i}"])["neighbor_message"])
    assert not np.array_equal(lay.unpack(o1["follower_3"])["neighbor_message"],
                              lay.unpack(o2["follower_3"])["neighbor_message"])


def test_reward_matches_its_definition():
    env = ftmas_env.parallel_env("paper-v0", effort_weight=0.3)
    sc = env.scenario
    env.reset(seed=2)
    acts = {a: np.r_[0.5 * (i - 1.5), np.zeros(4)].astype(np.float32) for i, a in enumerate(env.agents)}
    _, rew, _, _, infos = env.step(acts)
    x, x0 = env.core.x[0], env.core.x0[0]
    N = sc.n_agents
    for i, agent in enumerate(env.possible_agents):
        e = x[i] - x0
        u = np.clip(acts[agent][:1], -1, 1)
        expect = -sc.dt * (N * e @ sc.ftb.R @ e / sc.ftb.c2 + 0.3 * float(u @ u))
        assert np.isclose(rew[agent], expect, rtol=1e-12)
        assert np.allclose(infos[agent]["tracking_error"], e)
        assert np.allclose(infos[agent]["control"], u * sc.u_max)
    V = sum((x[i] - x0) @ (x[i] - x0) for i in range(N))
    assert np.isclose(infos["follower_0"]["ftb_value"], V)
    assert np.isclose(infos["follower_0"]["ftb_margin"], 1 - V / sc.ftb.c2)
    assert np.isclose(infos["follower_0"]["time"], sc.dt)


def test_input_saturation_is_the_only_clipping():
    env = ftmas_env.parallel_env("paper-v0")
    env.reset(seed=0)
    acts = zero_actions(env)
    acts["follower_0"] = np.r_[7.0, 100.0, -100.0, 0.0, 0.0]
    _, _, _, _, infos = env.step(acts)
    assert infos["follower_0"]["control"][0] == env.scenario.u_max
    msg = env.observation_layout.unpack(env.core.observe()[0, 1])["neighbor_message"]
    assert 100.0 in msg and -100.0 in msg  # follower_1 neighbours follower_0; messages arrive unclipped


def test_termination_on_ftb_violation_with_penalty():
    env = ftmas_env.parallel_env("chain3-v0")
    sc = env.scenario
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, rew, term, trunc, infos = env.step(zero_actions(env))
        steps += 1
    # doing nothing on the open-loop unstable chain violates the bound before T
    assert all(term.values()) and not any(trunc.values())
    assert infos["follower_0"]["ftb_value"] >= sc.ftb.c2
    assert steps * sc.dt <= sc.ftb.T
    t = infos["follower_0"]["time"]
    penalty = 1 + (sc.horizon - t) * (1 + sc.reward.effort_weight)  # the default, by hand
    assert np.isclose(sc.reward.penalty(sc.horizon, t), penalty)
    assert all(r < -penalty + 1e-9 for r in rew.values())
    with pytest.raises(ActionError, match="call reset"):
        env.step(zero_actions(env))


def test_truncation_at_the_horizon():
    env = ftmas_env.parallel_env("paper-v0", dt=0.1, horizon=2.0)
    env.reset(seed=0)
    n = 0
    while env.agents:
        _, _, term, trunc, _ = env.step(zero_actions(env))
        n += 1
    assert n == 20 and all(trunc.values()) and not any(term.values())


def test_no_termination_after_T():
    env = ftmas_env.parallel_env("chain3-v0", T=0.5, horizon=30.0)
    env.reset(seed=0)
    while env.agents:
        _, _, term, trunc, infos = env.step(zero_actions(env))
    assert all(trunc.values()) and infos["follower_0"]["ftb_value"] > env.scenario.ftb.c2


def test_reset_options_set_initial_conditions():
    env = ftmas_env.parallel_env("paper-v0")
    sc = env.scenario
    x0 = np.array([0.1, 0.2, 0.3, 0.4])
    xs = np.arange(16, dtype=float).reshape(4, 4) / 16
    ws = np.tile([0.0, 0.5], (4, 1))
    obs, infos = env.reset(seed=0, options={"leader_state": x0, "follower_states": xs, "disturbance_states": ws})
    lay = env.observation_layout
    assert np.allclose(lay.unpack(obs["follower_2"])["own"], xs[2])
    assert np.allclose(lay.unpack(obs["follower_2"])["leader"], x0)
    assert np.allclose(env.core.w[0], ws)
    assert infos["follower_0"]["ftb_admissible"] is True
    far = env.reset(options={"follower_states": np.full((4, 4), 10.0)})[1]
    assert far["follower_0"]["ftb_admissible"] is False
    with pytest.raises(OptionError, match="follower_states"):
        env.reset(options={"follower_states": np.zeros(3)})
    with pytest.raises(OptionError, match="NaN"):
        env.reset(options={"leader_state": [np.nan, 0, 0, 0]})
    with pytest.warns(UserWarning, match="not used"):
        env.reset(options={"leader_stat": x0})
    assert sc is env.scenario


@pytest.mark.parametrize("mutate, match", [
    (lambda a: a.pop("follower_1"), "missing \\['follower_1'\\]"),
    (lambda a: a.update(follower_9=np.zeros(5)), "unknown \\['follower_9'\\]"),
    (lambda a: a.update(follower_2=np.zeros(3)), "follower_2 has shape \\(3,\\)"),
    (lambda a: a.update(follower_2=np.zeros((5, 1))), "follower_2 has shape \\(5, 1\\)"),
    (lambda a: a.update(follower_3=np.r_[np.nan, 0, 0, 0, 0]), "follower_3.*NaN"),
    (lambda a: a.update(follower_0=np.r_[0, np.inf, 0, 0, 0]), "follower_0.*inf"),
    (lambda a: a.update(follower_0=np.array(["a"] * 5)), "real numbers"),
    (lambda a: a.update(follower_0=np.zeros(5, dtype=complex)), "real numbers"),
])
def test_bad_actions_raise_and_leave_the_state_alone(mutate, match):
    env = ftmas_env.parallel_env("paper-v0")
    env.reset(seed=0)
    env.step(zero_actions(env))
    before = env.state().copy()
    acts = zero_actions(env)
    mutate(acts)
    with pytest.raises(ActionError, match=match):
        env.step(acts)
    assert np.array_equal(env.state(), before)
    env.step(zero_actions(env))  # still usable


def test_non_dict_actions_and_bad_render_mode():
    env = ftmas_env.parallel_env("paper-v0")
    env.reset(seed=0)
    with pytest.raises(ActionError, match="dict"):
        env.step([np.zeros(5)] * 4)
    with pytest.raises(ValueError, match="render_mode"):
        ftmas_env.parallel_env("paper-v0", render_mode="ascii")


def test_state_holds_the_global_state():
    env = ftmas_env.parallel_env("paper-v0")
    env.reset(seed=4)
    env.step(zero_actions(env))
    c = env.core
    expect = np.concatenate([c.z0[0], c.x[0].ravel(), c.w[0].ravel(), c.messages[0].ravel(), c.time])
    assert np.array_equal(env.state(), expect)
    assert env.state_space.contains(env.state())
