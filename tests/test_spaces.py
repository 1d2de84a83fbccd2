"""Every observation and state of an episode lies in the space its face declares, and the spaces declare what
the fields' values are known to keep (``ftmas_env.engine.layout.observation_blocks``)."""

import gymnasium
import numpy as np
import pytest

import ftmas_env
from ftmas_env import get_scenario
from ftmas_env.centralized import gym_id
from ftmas_env.engine.layout import state_slices

IDS = ftmas_env.list_scenarios()
SHORT = 2.0  # s: the horizon of the unperturbed scenarios that run longer (the perturbed ones run as they are)


def short(scenario_id: str) -> dict:
    sc = get_scenario(scenario_id)
    return {} if sc.perturbations or sc.horizon <= SHORT else {"horizon": SHORT}


def random_actions(env, rng) -> dict:
    """Actions drawn uniformly over each agent's action box: controls in [-1, 1], messages up to the bound."""
    box = env.action_space(env.possible_agents[0])
    return {agent: rng.uniform(box.low, box.high).astype(np.float32) for agent in env.agents}


def zero_actions(env, rng) -> dict:
    return {agent: np.zeros(env.action_space(agent).shape, dtype=np.float32) for agent in env.agents}


def outside(space, x) -> list[int]:
    """The entries of x outside the bounds of ``space`` (empty if it holds x)."""
    return np.flatnonzero(~((x >= space.low) & (x <= space.high))).tolist()


@pytest.mark.parametrize("policy", [zero_actions, random_actions])
@pytest.mark.parametrize("scenario_id", IDS)
def test_parallel_env_episode_stays_in_its_spaces(scenario_id, policy):
    env = ftmas_env.parallel_env(scenario_id, **short(scenario_id))
    space = env.observation_space(env.possible_agents[0])
    assert space.dtype == np.dtype(env.scenario.info.observation_dtype)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    while True:
        for agent, o in obs.items():
            assert space.contains(o), (agent, env.core.time[0], outside(space, o))
        assert env.state_space.contains(env.state()), outside(env.state_space, env.state())
        if not env.agents:
            break
        obs, *_ = env.step(policy(env, rng))


@pytest.mark.parametrize("scenario_id", IDS)
def test_gymnasium_face_episode_stays_in_its_space(scenario_id):
    env = gymnasium.make(gym_id(scenario_id), **short(scenario_id))
    assert env.observation_space.dtype == np.float32
    env.action_space.seed(1)
    obs, _ = env.reset(seed=2)
    done = False
    while not done:
        assert env.observation_space.contains(obs), outside(env.observation_space, obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    assert env.observation_space.contains(obs), outside(env.observation_space, obs)


@pytest.mark.parametrize("scenario_id", ["paper-delay-v0", "paper-loss-v0", "paper-switching-v0", "chain3-v0"])
def test_vec_env_episode_stays_in_its_space(scenario_id):
    pytest.importorskip("stable_baselines3")
    from ftmas_env.vector import make_vec_env

    venv = make_vec_env(scenario_id, num_envs=2, seed=0, **short(scenario_id))
    rng = np.random.default_rng(0)
    obs = venv.reset()
    for _ in range(venv.scenario.n_steps):
        assert all(venv.observation_space.contains(o) for o in obs)
        obs, _, _, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, venv.action_space.shape[0])))
        assert all(venv.observation_space.contains(i["terminal_observation"]) for i in infos if i)


def block(space, layout, name: str) -> tuple[set, set]:
    sl = layout.slices[name]
    return set(space.low[sl].tolist()), set(space.high[sl].tolist())


@pytest.mark.parametrize("scenario_id", ["paper-delay-v0", "paper-switching-v0"])
def test_spaces_declare_the_bounds_of_each_block(scenario_id):
    env = ftmas_env.parallel_env(scenario_id)
    sc, layout, space = env.scenario, env.observation_layout, env.observation_space("follower_0")
    graphs = sc.communication_graphs
    f32 = lambda x: float(np.float32(x))  # noqa: E731
    bound = f32(sc.info.action_bound)
    expected = {
        "pinning_weight": ({0.0}, {f32(max(g.pinning.max() for g in graphs))}),
        "time": ({0.0}, {f32(sc.horizon)}),
        "neighbor_mask": ({0.0}, {1.0}),
        "neighbor_weight": ({0.0}, {f32(max(g.adjacency.data.max() for g in graphs))}),
        "neighbor_message": ({-bound}, {bound}),
        "neighbor_age": ({0.0}, {f32(sc.n_steps)}),
        "neighbor_delivered": ({0.0}, {1.0}),
        "own": ({-np.inf}, {np.inf}),
        "neighbor_output": ({-np.inf}, {np.inf}),
    }
    for name, want in expected.items():
        if name in layout.slices:
            assert block(space, layout, name) == want, name
    assert ("neighbor_age" in layout.slices) == bool(sc.uses_channel_state)
    sl = state_slices(sc)
    assert set(env.state_space.low[sl["messages"]]) == {-sc.info.action_bound}
    assert set(env.state_space.high[sl["messages"]]) == {sc.info.action_bound}
    assert env.state_space.low[sl["t"]][0] == 0.0 and env.state_space.high[sl["t"]][0] == pytest.approx(sc.horizon)
    assert set(env.state_space.high[sl["x"]]) == {np.inf}


def test_time_bound_covers_the_rounding_of_the_last_step():
    """paper-rl-v0 ends at t = 400 * 0.05 s, which float64 rounds to 20 + 3.6e-15 s: a float64 space holds it."""
    env = ftmas_env.parallel_env("paper-rl-v0", observation_dtype="float64")
    space = env.observation_space("follower_0")
    assert space.dtype == np.float64
    obs, _ = env.reset(seed=0)
    while env.agents:
        obs, *_ = env.step(zero_actions(env, None))
    assert env.core.time[0] > env.scenario.horizon  # the rounding this test is about
    assert all(space.contains(o) for o in obs.values())
    assert env.state_space.contains(env.state())
