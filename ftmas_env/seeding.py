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

import functools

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


def check_seeds(seeds) -> list[int]:
    """Episode seeds as a non-empty list of integers >= 0."""
    values = [seeds] if np.isscalar(seeds) else list(seeds)
    if not values:
        raise OptionError("seeds must hold at least one episode seed")
    return [integer(s, f"seeds[{i}]", minimum=0, error=OptionError) for i, s in enumerate(values)]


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


# ----- counter-based streams for the perturbations ------------------------------------------------------
PERTURBATION_STREAM = 3
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1, _MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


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


def _mix(z: np.ndarray) -> np.ndarray:
    """SplitMix64's finalizer on uint64 arrays (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def step_hash(keys: np.ndarray, step: np.ndarray) -> np.ndarray:
    """(B,) uint64: the hash of each env's perturbation key and step, from which that step's numbers come."""
    with np.errstate(over="ignore"):
        return _mix(np.asarray(keys, dtype=np.uint64) ^ _mix(np.asarray(step, dtype=np.uint64) * _GOLDEN))


@functools.lru_cache(maxsize=256)
def _offsets(stream: int, count: int) -> np.ndarray:
    with np.errstate(over="ignore"):
        out = _mix(np.uint64(stream) * _MIX1 + np.arange(1, count + 1, dtype=np.uint64) * _GOLDEN)
    out.setflags(write=False)
    return out


def _hashed(step_hashes: np.ndarray, stream: int, count: int) -> np.ndarray:
    with np.errstate(over="ignore"):
        return _mix(step_hashes[:, None] ^ _offsets(stream, count)[None, :])


def counter_uniform(step_hashes: np.ndarray, stream: int, shape: tuple[int, ...]) -> np.ndarray:
    """Uniform numbers in [0, 1), (B, *shape): entry e of env b is a hash of (step_hashes[b], stream, e).

    Stateless and vectorized over envs: an env's numbers depend on its key, the step and the stream only,
    never on the batch it runs in, and a copy of an env draws what the original draws.
    """
    z = _hashed(step_hashes, stream, int(np.prod(shape)))
    return ((z >> np.uint64(11)).astype(np.float64) * 2.0**-53).reshape((len(step_hashes), *shape))


def counter_normal(step_hashes: np.ndarray, stream: int, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal numbers (B, *shape) by Box-Muller: each 64-bit hash gives two 24-bit uniforms and two
    independent normals, computed in float32 (four times faster than float64; the 24-bit uniforms cut the
    tails at 5.8 standard deviations, a probability of 1e-8)."""
    count = int(np.prod(shape))
    z = _hashed(step_hashes, stream, (count + 1) // 2)
    u1 = ((z >> np.uint64(40)).astype(np.float32) + np.float32(1.0)) * np.float32(2.0**-24)  # in (0, 1]
    angle = (z & np.uint64(0xFFFFFF)).astype(np.float32) * np.float32(2.0 * np.pi * 2.0**-24)
    radius = np.sqrt(np.float32(-2.0) * np.log(u1))
    both = np.empty((len(step_hashes), 2 * z.shape[1]))
    np.multiply(radius, np.cos(angle), out=both[:, : z.shape[1]])
    np.multiply(radius, np.sin(angle), out=both[:, z.shape[1]:])
    return both[:, :count].reshape((len(step_hashes), *shape))
