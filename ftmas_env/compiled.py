"""The one place where the engine's inner loops are compiled (numba), with the options they all share.

A kernel is a plain Python function over numpy arrays and scalars, written as explicit loops over envs,
agents and links. ``kernel`` compiles it to machine code on its first call for the argument types seen and
caches that code beside the source (or in ``NUMBA_CACHE_DIR``), so later processes load it. Fast-math is
never enabled: every result is the IEEE result of the loop as written, the same alone, in a batch and in
another process. ``inline`` marks the small scalar helpers that kernels call (the stream hashes).
"""

from __future__ import annotations

import numba

_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}


def kernel(fn):
    """Compile ``fn`` (loops over arrays) with the engine's options; called like the Python function."""
    return numba.njit(**_OPTIONS)(fn)


def inline(fn):
    """Compile a scalar helper that kernels call; inlined into them."""
    return numba.njit(inline="always", **_OPTIONS)(fn)
