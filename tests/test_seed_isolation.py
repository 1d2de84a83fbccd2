"""Every result depends on its own seed only."""


import numpy as np
import pytest

import ftmas_env
from baselines import ObserverSMCPolicy, RandomPolicy, StaticConsensusPolicy
from ftmas_env.policy import rollout
from ftmas_env.seeding import HELD_OUT_SEEDS, SUITE_SEED_START, episode_rng, training_rng

# ----- 6. every result depends on its own seed only ----------------------------------------------------


@pytest.mark.parametrize("make", [ObserverSMCPolicy, StaticConsensusPolicy, RandomPolicy])
def test_an_episode_depends_only_on_its_own_seed(make):
    sc = ftmas_env.get_scenario("paper-rl-v0", horizon=2.0)
    alone = rollout(sc, make(sc), seeds=[10_000]).metrics[0]
    batch = rollout(sc, make(sc), seeds=[10_001, 10_000, 10_002]).metrics
    assert batch[1] == alone and batch[0] != alone


@pytest.mark.parametrize("scenario_id", ["paper-rl-v0", "chain3-v0"])
def test_the_engine_is_bit_identical_alone_and_in_a_batch_of_64(scenario_id):
    sc = ftmas_env.get_scenario(scenario_id)
    alone, batch = ftmas_env.BatchedFTMAS(sc, 1), ftmas_env.BatchedFTMAS(sc, 64)
    alone.reset(episode_rng(7))
    for b in range(64):
        batch.reset(episode_rng(7 if b == 37 else 100 + b), env_ids=[b])
    rng = np.random.default_rng(0)
    for _ in range(500):
        actions = rng.uniform(-1, 1, (64, sc.n_agents, sc.action_dim))
        one = alone.step(actions[37:38])
        many = batch.step(actions)
        assert np.array_equal(one[0][0], many[0][37]) and np.array_equal(one[1][0], many[1][37])
    assert np.array_equal(alone.state()[0], batch.state()[37])


def test_training_streams_never_start_like_evaluation_or_suite_episodes():
    from benchmarks.suite import SUITES
    from training.runs import EVAL_SEEDS

    eval_seeds = set(EVAL_SEEDS) | {s for suite in SUITES.values() for s in suite.seeds}
    assert set(EVAL_SEEDS) <= set(HELD_OUT_SEEDS)
    assert all(s >= SUITE_SEED_START for suite in SUITES.values() for s in suite.seeds)
    starts = {tuple(episode_rng(s).uniform(size=4)) for s in list(eval_seeds) + list(HELD_OUT_SEEDS[:200])}
    for run_seed in (0, 1, 10_000, 20_000):
        for b in range(16):
            assert tuple(training_rng(run_seed, b).uniform(size=4)) not in starts
    # the VecEnv draws from exactly these streams
    venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=10_000)
    venv.reset()
    core = ftmas_env.BatchedFTMAS(venv.scenario, batch_size=1)
    core.reset(episode_rng(10_000))
    assert not np.allclose(venv.core.x0[0], core.x0[0])
    core.reset(training_rng(10_000, 0))
    assert np.array_equal(venv.core.x0[0], core.x0[0])
