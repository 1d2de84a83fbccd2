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
- An episode's **perturbations** (noise, delays, losses, switching) draw from counter-based streams
  (``ftmas_env.engine.streams``) under one 64-bit key per episode, ``perturbation_keys``: derived from the
  episode's generator without drawing from it, keyed by ``PERTURBATION_STREAM``.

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


def check_seed(seed, field: str = "seed") -> int:
    """An episode seed: an integer >= 0 (what numpy's SeedSequence takes), else OptionError naming ``field``.
    Every path that takes a seed (a reset, a rollout's seeds, a policy's streams) checks it here."""
    return integer(seed, field, minimum=0, error=OptionError)


def check_seeds(seeds) -> list[int]:
    """Episode seeds as a non-empty list of integers >= 0."""
    values = [seeds] if np.isscalar(seeds) else list(seeds)
    if not values:
        raise OptionError("seeds must hold at least one episode seed")
    return [check_seed(s, f"seeds[{i}]") for i, s in enumerate(values)]


def policy_streams(seeds) -> list[np.random.Generator]:
    """One policy stream per env, ``policy_rng(seeds[b])``, for ``Policy.reset(seeds)``."""
    if seeds is None or isinstance(seeds, (str, bytes)) or np.isscalar(seeds):
        raise OptionError(f"reset(seeds) takes one episode seed per env (a list such as [0, 1]), got {seeds!r}")
    return [policy_rng(None if s is None else check_seed(s, f"seeds[{i}]")) for i, s in enumerate(seeds)]


def streams_for_batch(streams: list[np.random.Generator] | None, batch: int) -> list[np.random.Generator]:
    """The streams of a policy's first ``act`` on ``batch`` envs: fresh entropy when reset() was never called,
    OptionError when reset() was given another number of seeds."""
    if streams is None:
        return [policy_rng(None) for _ in range(batch)]
    if len(streams) != batch:
        raise OptionError(f"reset(seeds) was given {len(streams)} seeds, but act() got {batch} envs: pass one "
                          "seed per env")
    return streams


# ----- the key of each episode's perturbations (its streams: ftmas_env.engine.streams) --------------------
PERTURBATION_STREAM = 3


def perturbation_keys(rng: np.random.Generator, count: int) -> np.ndarray:
    """64-bit keys (count,) for the perturbations of ``count`` episodes reset from ``rng``, derived without
    drawing from it (so the initial state is the one of the unperturbed scenario). Each key comes from a
    child of the generator's SeedSequence, keyed ``(child, PERTURBATION_STREAM)``: distinct from the
    training and policy streams, and new for every episode of a generator that is not re-seeded."""
    seq = rng.bit_generator.seed_seq
    keys = []
    for child in seq.spawn(count):
        keyed = np.random.SeedSequence(child.entropy, spawn_key=(*child.spawn_key, PERTURBATION_STREAM))
        keys.append(keyed.generate_state(1, np.uint64)[0])
    return np.array(keys, dtype=np.uint64)
