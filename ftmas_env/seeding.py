"""Which seed drives which randomness: the rule that keeps training, held-out evaluation and suites apart.

- An **episode seed** s (an integer >= 0) gives the episode's initial state through ``episode_rng(s)``,
  the generator of ``env.reset(seed=s)`` (numpy's ``default_rng(s)``). Held-out evaluation during training
  uses the episode seeds in ``HELD_OUT_SEEDS``; the leaderboard suites use ``SUITE_SEED_START`` and up.
- **Training** env copy b of a run with seed s draws every episode from ``training_rng(s, b)``, a stream
  keyed by the spawn key ``(TRAINING_STREAM, b)``. A keyed SeedSequence assembles at least six 32-bit
  words of input, an episode seed below 2^128 at most four, so no training stream is the stream of any
  episode seed, whatever the run seed: training never starts an episode like an evaluation episode.
- A **policy's own randomness** in the env with episode seed s (for example the observer's initial
  estimate) comes from ``policy_rng(s)``, keyed by ``POLICY_STREAM``: independent of the initial state
  drawn from the same seed, and of the other envs of the batch.

Each episode's result therefore depends only on its own seed, wherever it sits in a list or a batch.
"""

from __future__ import annotations

import numpy as np

from ftmas_env.errors import OptionError
from ftmas_env.validation import integer

TRAINING_STREAM = 1
POLICY_STREAM = 2
HELD_OUT_SEEDS = range(10_000, 20_000)
SUITE_SEED_START = 20_000


def episode_rng(seed: int | None) -> np.random.Generator:
    """The generator of an episode's initial state (``env.reset(seed=seed)`` uses the same)."""
    return np.random.default_rng(seed)


def training_rng(run_seed: int, copy: int) -> np.random.Generator:
    """The stream of training env copy ``copy`` of a run seeded ``run_seed`` (disjoint from episode seeds)."""
    return np.random.default_rng(np.random.SeedSequence(run_seed, spawn_key=(TRAINING_STREAM, copy)))


def policy_rng(seed: int | None) -> np.random.Generator:
    """A policy's own stream for the env whose episode seed is ``seed`` (None: fresh entropy)."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(POLICY_STREAM,)))


def policy_streams(seeds) -> list[np.random.Generator]:
    """One policy stream per env, ``policy_rng(seeds[b])``, for ``Policy.reset(seeds)``."""
    if seeds is None or isinstance(seeds, (str, bytes)) or np.isscalar(seeds):
        raise OptionError(f"reset(seeds) takes one episode seed per env (a list such as [0, 1]), got {seeds!r}")
    return [policy_rng(None if s is None else integer(s, f"seeds[{i}]", minimum=0, error=OptionError))
            for i, s in enumerate(seeds)]


def streams_for_batch(streams: list[np.random.Generator] | None, batch: int) -> list[np.random.Generator]:
    """The streams of a policy's first ``act`` on ``batch`` envs: fresh entropy when reset() was never called,
    OptionError when reset() was given another number of seeds."""
    if streams is None:
        return [policy_rng(None) for _ in range(batch)]
    if len(streams) != batch:
        raise OptionError(f"reset(seeds) was given {len(streams)} seeds, but act() got {batch} envs: pass one "
                          "seed per env")
    return streams
