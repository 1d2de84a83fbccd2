"""Compiled link draws: the per-step work of a channel kind that reads no state, run inside the fused step's kernel.

A channel kind whose link depends on the step, the streams and its own state only (``Perturbation.reads_state``
False) may describe its hook as a *draw*: a plain tuple of its parameters and per-env state arrays (``kind.draw``,
set by ``allocate``), and a compiled function registered for that tuple's numba type,

    register_draw((0, 0, 0, False), _draw)     # an example draw of the kind, and
    def _draw(draw, step_hashes, link, start, stop): ...   # sets fields of link (the fields of a Link, in order)
                                                            # for the envs start <= b < stop

Then the fused step runs every channel kind's draw in its kernel (``draw_links``, one call a step instead of a
kernel call per kind), and the stage walk runs the same function (``run_draw``, the default ``channel`` hook),
so both give the same numbers. The type of a draw selects its function: two kinds' draws must differ in numba
type (``register_draw`` refuses a second function for a type). A plain tuple, not a NamedTuple: numba unboxes a
NamedTuple several times slower.
"""

from __future__ import annotations

import numba
from numba import literal_unroll
from numba.extending import overload

from ftmas_env.engine.compiled import inline, kernel

#: the compiled function of each registered draw type
_DRAWS: dict = {}


def register_draw(example: tuple, function) -> None:
    """Register ``function(draw, step_hashes, link, start, stop)`` (a Python function, compiled here) for the draws
    of the numba type of ``example``."""
    draw_type = numba.typeof(example)
    if draw_type in _DRAWS:
        raise TypeError(f"a link draw of type {draw_type} is already registered: give the draws of "
                        f"{function.__qualname__} another type (another field, or another field's type)")
    _DRAWS[draw_type] = inline(function)


def is_registered(draw: tuple) -> bool:
    """Whether the numba type of ``draw`` has a registered function."""
    return numba.typeof(draw) in _DRAWS


def link_draw(draw, step_hashes, link, start, stop):
    """Run the registered function of ``draw``'s type (in compiled code only)."""
    raise NotImplementedError("link_draw runs in compiled code only: call run_draw")


@overload(link_draw)
def _link_draw(draw, step_hashes, link, start, stop):
    function = _DRAWS.get(draw)
    if function is not None:
        def run(draw, step_hashes, link, start, stop):
            function(draw, step_hashes, link, start, stop)
        return run
    return None


@kernel
def draw_links(draws, step_hashes, link, start, stop):
    """Every draw of the tuple ``draws`` (one per channel kind, in stage order), for the envs start <= b < stop (a
    kernel: numba unrolls a loop over a heterogeneous tuple in a function it compiles, not in one it inlines)."""
    for draw in literal_unroll(draws):
        link_draw(draw, step_hashes, link, start, stop)


@kernel
def run_draw(draw, step_hashes, link, start, stop):
    """One kind's draw, for the envs start <= b < stop: ``step_hashes`` (B,) uint64, ``link`` the fields of the
    step's ``Link``."""
    link_draw(draw, step_hashes, link, start, stop)
