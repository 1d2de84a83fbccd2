"""PettingZoo's and Gymnasium's own checkers on every registered scenario."""

import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test
from pettingzoo.test.state_test import state_test

import ftmas_env
from ftmas_env.centralized import gym_id

from .conftest import SMALL_OVERRIDES

IDS = ftmas_env.list_scenarios()


@pytest.mark.parametrize("scenario_id", IDS)
def test_parallel_api(scenario_id):
    kw = SMALL_OVERRIDES.get(scenario_id, {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the test passes an unused {"options": 1}
        parallel_api_test(ftmas_env.parallel_env(scenario_id, **kw), num_cycles=300)


@pytest.mark.parametrize("scenario_id", IDS)
def test_parallel_seed(scenario_id):
    """PettingZoo's seed test: the same seed gives the same observations, rewards and action samples."""
    kw = SMALL_OVERRIDES.get(scenario_id, {})
    parallel_seed_test(lambda: ftmas_env.parallel_env(scenario_id, **kw), num_cycles=30)


@pytest.mark.parametrize("scenario_id", IDS)
def test_aec_api(scenario_id):
    kw = SMALL_OVERRIDES.get(scenario_id, {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        api_test(ftmas_env.env(scenario_id, **kw), num_cycles=100)


@pytest.mark.parametrize("scenario_id", IDS)
def test_state(scenario_id):
    kw = SMALL_OVERRIDES.get(scenario_id, {})
    state_test(ftmas_env.env(scenario_id, **kw), ftmas_env.parallel_env(scenario_id, **kw))


@pytest.mark.parametrize("scenario_id", IDS)
def test_render(scenario_id, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    kw = SMALL_OVERRIDES.get(scenario_id, {})
    render_test(lambda render_mode=None: ftmas_env.env(scenario_id, render_mode=render_mode, **kw))


@pytest.mark.parametrize("scenario_id", ["paper-v0", "paper-distributed-v0", "chain3-v0", "paper-rl-v0"])
def test_centralized_gymnasium_view(scenario_id):
    env = gymnasium.make(gym_id(scenario_id))
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    sc = ftmas_env.get_scenario(scenario_id)
    assert obs.shape == (sc.n_agents * ftmas_env.parallel_env(scenario_id).observation_layout.dim,)
    assert env.action_space.shape == (sc.n_agents * sc.action_dim,)


def test_centralized_view_matches_parallel_env():
    cen = gymnasium.make("ftmas/Chain3-v0").unwrapped
    par = ftmas_env.parallel_env("chain3-v0")
    o1, _ = cen.reset(seed=3)
    o2, _ = par.reset(seed=3)
    assert np.array_equal(o1, np.concatenate([o2[a] for a in par.possible_agents]))
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, cen.action_space.shape).astype(np.float32)
        o1, r1, *_ = cen.step(a)
        o2, r2, *_ = par.step(dict(zip(par.possible_agents, a.reshape(par.num_agents, -1))))
        assert np.allclose(o1, np.concatenate([o2[x] for x in par.possible_agents]))
        assert np.isclose(r1, sum(r2.values()))


def test_pettingzoo_registry():
    if not hasattr(pettingzoo, "make"):
        pytest.skip("this PettingZoo has no registry")
    env = pettingzoo.make("parallel", "ftmas/Paper-v0")
    assert isinstance(env.unwrapped, ftmas_env.FTMASParallelEnv)
    assert env.unwrapped.scenario.id == "paper-v0"
