"""A check the perturbation kinds' tests share: an env's trajectory is the same alone and in a batch."""

import numpy as np

from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.seeding import episode_rng


def assert_alone_as_in_a_batch(sc, batch: int = 64, at: int = 21, seed: int = 7, steps: int = 100):
    """Env ``at`` of a batch (the others reset from other seeds) steps as the same env alone: every observation and
    reward, bit for bit, with the same random actions. Returns the two engines."""
    alone, many = BatchedFTMAS(sc, 1), BatchedFTMAS(sc, batch)
    alone.reset(episode_rng(seed))
    for b in range(batch):
        many.reset(episode_rng(seed if b == at else 100 + b), env_ids=[b])
    act = np.random.default_rng(0).uniform(-1, 1, (batch, sc.n_agents, sc.action_dim))
    for _ in range(steps):
        one, all_ = alone.step(act[at:at + 1]), many.step(act)
        assert np.array_equal(one[0][0], all_[0][at]) and np.array_equal(one[1][0], all_[1][at])
    return alone, many
