"""The one place where the engine's inner loops are compiled (numba), with the options they all share.

A kernel is a plain Python function over numpy arrays and scalars, written as explicit loops over envs,
agents and links. ``kernel`` compiles it to machine code on its first call for the argument types seen and
caches that code on disk where numba finds a writable folder (``NUMBA_CACHE_DIR`` if set, else beside the
source, else the user's cache folder), so later processes load it. Fast-math is never enabled: every result
is the IEEE result of the loop as written, the same alone, in a batch and in another process. ``inline``
marks the small scalar helpers that kernels call (the stream hashes).

numba keys a cached kernel on its own source file only: after an edit of a helper that kernels inline from
another module (``blas``, ``streams``, ``rewards.agent_score``, a channel kind's registered draw), a checkout's
cached kernels are stale; delete the ``__pycache__/*.nbi`` files (or point ``NUMBA_CACHE_DIR`` at a fresh
folder). An installed package is not affected: an upgrade rewrites every source file.

Where none of those folders is writable (a read-only install and home), the kernels compile without a disk
cache, in memory in each process, and one ``UncachedWarning`` says how to get the cache back. That is more
robust than a temporary folder: a fresh ``mkdtemp`` folder per process is never read again (the same
compile time, plus a folder left behind each run), and one fixed folder in the shared temp directory
could be planted by another user with cache files that numba would load and run.
"""

from __future__ import annotations

import functools
import warnings

import numba

_OPTIONS = {"nogil": True, "error_model": "numpy"}


class UncachedWarning(RuntimeWarning):
    """No writable folder for numba's cache: the kernels compile again in each process."""


def kernel(fn):
    """Compile ``fn`` (loops over arrays) with the engine's options; called like the Python function."""
    return _cached(numba.njit(**_OPTIONS)(fn))


def inline(fn):
    """Compile a scalar helper that kernels call; inlined into them."""
    return _cached(numba.njit(inline="always", **_OPTIONS)(fn))


def _cached(dispatcher):
    """``dispatcher`` with numba's disk cache, or without one (and a warning) if no cache folder is writable."""
    try:
        dispatcher.enable_caching()
    except RuntimeError:  # numba: "cannot cache function ...: no locator available for file ..."
        _warn_uncached()
    return dispatcher


@functools.cache
def _warn_uncached() -> None:
    """Warn once per process that the kernels are not cached on disk."""
    warnings.warn("no writable folder for numba's cache (NUMBA_CACHE_DIR, the ftmas_env package folder, the user's "
                  "cache folder): the kernels compile again in each process (a few seconds); set NUMBA_CACHE_DIR "
                  "to a writable folder to cache them", UncachedWarning, stacklevel=4)
