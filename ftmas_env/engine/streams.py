"""Counter-based random streams of the perturbations: every number a hash of (env key, step, stream, entry).

An env's key comes from its episode seed (``ftmas_env.seeding.perturbation_keys``); the kernels that draw
from these streams call ``uniform_at`` and ``normal_at`` directly, the engine's hooks ``counter_uniform`` and
``counter_normal``. Stateless: a number depends on its env's key, the step, the stream and the entry only,
never on the batch, so a copy of an env draws what the original draws.
"""

from __future__ import annotations

import numpy as np
from scipy import special

from ftmas_env.engine.compiled import inline, kernel

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1, _MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S8, _S11, _S27, _S30, _S31, _BYTE = (np.uint64(s) for s in (8, 11, 27, 30, 31, 255))


@inline
def mix(z):
    """SplitMix64's finalizer on a uint64 (wrapping arithmetic)."""
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@inline
def entry_offset(stream, entry):
    """The hash of (``stream``, ``entry``), an int >= 0: the part of an entry's hash that no step changes."""
    return mix(np.uint64(stream) * _MIX1 + np.uint64(entry + 1) * _GOLDEN)


@inline
def entry_offsets(stream, count):
    """``entry_offset(stream, e)`` for e < count, (count,) uint64: computed once per kernel call."""
    out = np.empty(count, dtype=np.uint64)
    for e in range(count):
        out[e] = entry_offset(stream, e)
    return out


@inline
def unit(z):
    """The 53 high bits of a hash as a float in [0, 1)."""
    return np.float64(z >> _S11) * 2.0**-53


@inline
def uniform_at(step_hash, offset):
    """A uniform number in [0, 1): the entry with ``offset`` (``entry_offset``) in the step with ``step_hash``."""
    return unit(mix(step_hash ^ offset))


def _ziggurat(layers: int = 256, r: float = 3.6541528853610088) -> tuple[np.ndarray, np.ndarray]:
    """Marsaglia and Tsang's ziggurat of the standard normal (2000), in Doornik's form (2005): the right
    edges x_0 > x_1 = r > ... > x_layers = 0 of layers of equal area v (the base layer with the tail beyond r,
    x_0 = v / f(r)), and the ratios x_{i+1} / x_i below which a point of layer i lies inside the density."""
    f = lambda x: np.exp(-0.5 * x * x)  # noqa: E731
    v = r * f(r) + np.sqrt(np.pi / 2) * float(special.erfc(r / np.sqrt(2)))
    x = np.empty(layers + 1)
    x[0], x[1], x[layers] = v / f(r), r, 0.0
    for i in range(1, layers - 1):
        x[i + 1] = np.sqrt(-2.0 * np.log(v / x[i] + f(x[i])))
    return x, x[1:] / x[:-1]


_ZIG_X, _ZIG_RATIO = _ziggurat()
_ZIG_R = _ZIG_X[1]


@inline
def _inner(z):
    """The ziggurat's common case for the hash z: the normal number if z's point lies inside its layer's
    rectangle (98.8 % of hashes), else NaN. Branch-free, so that loops over it vectorize."""
    i = np.int64(z & _BYTE)
    u = unit(z)
    x = u * _ZIG_X[i]
    x = -x if (z >> _S8) & np.uint64(1) else x
    return x if u < _ZIG_RATIO[i] else np.nan


@inline
def normal_at(step_hash, offset):
    """A standard normal number: the entry with ``offset`` (``entry_offset``) in the step with ``step_hash``.

    The ziggurat (``_ziggurat``): a hash gives the layer (bits 0-7), the sign (bit 8) and a uniform (bits
    11-63); the 1.2 % of draws that fall outside the inner rectangle take further hashes of the SplitMix
    sequence that starts at the entry's hash. Exact in distribution, tails included."""
    z = mix(step_hash ^ offset)
    x = _inner(z)
    return x if x == x else _normal_beyond(z)


@inline
def normals_at(step_hash, offsets, hashes, out):
    """out[e] = normal_at(step_hash, offsets[e]) for every e, in passes that vectorize: the hashes (into
    the scratch array ``hashes``), the common case, then the rare rest."""
    for e in range(offsets.shape[0]):
        hashes[e] = mix(step_hash ^ offsets[e])
    for e in range(offsets.shape[0]):
        out[e] = _inner(hashes[e])
    for e in range(offsets.shape[0]):
        if out[e] != out[e]:
            out[e] = _normal_beyond(hashes[e])


@kernel
def _normal_beyond(z0):
    """The ziggurat's loop from the entry's hash z0 on (the wedges and the tail), called for 1.2 % of draws."""
    z, j = z0, np.uint64(0)
    while True:
        i = np.int64(z & _BYTE)
        sign = -1.0 if (z >> _S8) & np.uint64(1) else 1.0
        u = unit(z)
        x = u * _ZIG_X[i]
        if u < _ZIG_RATIO[i]:
            return sign * x
        j += np.uint64(1)
        z = mix(z0 + j * _GOLDEN)
        if i == 0:  # the tail beyond r, by Marsaglia's method
            while True:
                a = -np.log(1.0 - unit(z)) / _ZIG_R
                j += np.uint64(1)
                b = -np.log(1.0 - unit(mix(z0 + j * _GOLDEN)))
                j += np.uint64(1)
                z = mix(z0 + j * _GOLDEN)
                if 2.0 * b >= a * a:
                    return sign * (_ZIG_R + a)
        f0 = np.exp(-0.5 * (_ZIG_X[i] * _ZIG_X[i] - x * x))
        f1 = np.exp(-0.5 * (_ZIG_X[i + 1] * _ZIG_X[i + 1] - x * x))
        if f1 + unit(z) * (f0 - f1) < 1.0:
            return sign * x
        j += np.uint64(1)
        z = mix(z0 + j * _GOLDEN)


@inline
def hash_of_step(key, step):
    """The hash of an env's key (uint64) and step (int64), from which that step's numbers come."""
    return mix(key ^ mix(np.uint64(step) * _GOLDEN))


@kernel
def _step_hashes(keys, steps, out):
    for b in range(keys.shape[0]):
        out[b] = hash_of_step(keys[b], steps[b])


@kernel
def _fill(step_hashes, stream, normal, out):
    """out[b, e]: entry e of ``stream`` in env b's step, standard normal if ``normal`` else uniform."""
    offsets = entry_offsets(stream, out.shape[1])
    for b in range(out.shape[0]):
        h = step_hashes[b]
        for e in range(out.shape[1]):
            out[b, e] = normal_at(h, offsets[e]) if normal else uniform_at(h, offsets[e])


def step_hash(keys: np.ndarray, steps: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(B,) uint64: the hash of each env's perturbation key (B,) uint64 and step (B,) int64, from which that
    step's numbers come; written into ``out`` if given."""
    out = np.empty(keys.shape, dtype=np.uint64) if out is None else out
    _step_hashes(keys, steps, out)
    return out


def counter_uniform(step_hashes: np.ndarray, stream: int, shape: tuple[int, ...]) -> np.ndarray:
    """Uniform numbers in [0, 1), (B, *shape): entry e of env b is
    ``uniform_at(step_hashes[b], entry_offset(stream, e))``.

    Stateless and vectorized over envs: an env's numbers depend on its key, the step and the stream only,
    never on the batch it runs in, and a copy of an env draws what the original draws. Kernels call
    ``uniform_at`` directly.
    """
    out = np.empty((len(step_hashes), int(np.prod(shape))))
    _fill(np.ascontiguousarray(step_hashes, dtype=np.uint64), stream, False, out)
    return out.reshape((len(step_hashes), *shape))


def counter_normal(step_hashes: np.ndarray, stream: int, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal numbers (B, *shape): entry e of env b is
    ``normal_at(step_hashes[b], entry_offset(stream, e))``."""
    out = np.empty((len(step_hashes), int(np.prod(shape))))
    _fill(np.ascontiguousarray(step_hashes, dtype=np.uint64), stream, True, out)
    return out.reshape((len(step_hashes), *shape))
