"""Compiled draws: the per-step work of a channel kind that reads no state, or of a dynamics kind, run inside the
fused step's kernel.

A channel kind whose link depends on the step, the streams and its own state only (``Perturbation.reads_state``
False) may describe its hook as a *link draw*: a plain tuple of its parameters and per-env state arrays
(``kind.draw``, set by ``allocate``), and a compiled function registered for that tuple's numba type,

    register_draw((0, 0, 0, False), _draw)     # an example draw of the kind, and
    def _draw(draw, step_hashes, link, start, stop): ...   # sets fields of link (the fields of a Link, in order)
                                                            # for the envs start <= b < stop

Then the fused step runs every channel kind's draw in its kernel (``draw_links``, one call a step instead of a
kernel call per kind), and the stage walk runs the same function (``run_draw``, the default ``channel`` hook),
so both give the same numbers. A dynamics kind's draw changes the follower states of one env after the exact step:

    def _step(draw, b, step, step_hash, x): ...   # x (N, n): env b's follower states, step: the steps it took
                                                   # before this one, step_hash: its stream hash of this step

registered the same way (``allocate`` may register its draw's own type, ``register_draw(self.draw, _step)``: the
types of its arrays follow their memory order); the fused step runs it per env after the exact rows
(``dynamics_of_env``, which also says which followers changed, for their outputs y = C x), the stage walk for
every env (``run_dynamics_draw``, the default ``dynamics`` hook). The type of a draw selects its function: two
kinds' draws must differ in numba type (``register_draw`` refuses a second function for a type). A plain tuple, not
a NamedTuple: numba unboxes a NamedTuple several times slower.
"""

from __future__ import annotations

import numba
from numba import literal_unroll
from numba.extending import overload

from ftmas_env.engine.compiled import inline, kernel

#: the Python function and its compiled form of each registered draw type
_DRAWS: dict = {}
#: the compiled form of each registered Python function (one per function, whatever the types it is registered for)
_COMPILED: dict = {}


def register_draw(example: tuple, function) -> None:
    """Register ``function`` (a Python function, compiled here: ``(draw, step_hashes, link, start, stop)`` for a link
    draw, ``(draw, b, step, step_hash, x)`` for a dynamics draw) for the draws of the numba type of ``example``.
    Registering a function again for a type it has is a no-op."""
    draw_type = numba.typeof(example)
    if draw_type in _DRAWS:
        if _DRAWS[draw_type][0] is function:
            return
        raise TypeError(f"a draw of type {draw_type} is already registered: give the draws of "
                        f"{function.__qualname__} another type (another field, or another field's type)")
    if function not in _COMPILED:
        _COMPILED[function] = inline(function)
    _DRAWS[draw_type] = function, _COMPILED[function]


def _compiled(draw_type):
    """The compiled function registered for a draw type, or None."""
    entry = _DRAWS.get(draw_type)
    return None if entry is None else entry[1]


def is_registered(draw: tuple) -> bool:
    """Whether the numba type of ``draw`` has a registered function."""
    return numba.typeof(draw) in _DRAWS


def link_draw(draw, step_hashes, link, start, stop):
    """Run the registered function of ``draw``'s type (in compiled code only)."""
    raise NotImplementedError("link_draw runs in compiled code only: call run_draw")


@overload(link_draw)
def _link_draw(draw, step_hashes, link, start, stop):
    function = _compiled(draw)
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


def dynamics_draw(draw, b, step, step_hash, x):
    """Run the registered function of ``draw``'s type (in compiled code only)."""
    raise NotImplementedError("dynamics_draw runs in compiled code only: call run_dynamics_draw")


@overload(dynamics_draw)
def _dynamics_draw(draw, b, step, step_hash, x):
    function = _compiled(draw)
    if function is not None:
        def run(draw, b, step, step_hash, x):
            function(draw, b, step, step_hash, x)
        return run
    return None


@kernel
def dynamics_of_env(draws, b, step, step_hash, x, before, changed):
    """Every dynamics draw of the tuple ``draws`` (one per dynamics kind, in stage order) on env b's follower states
    x (N, n) after the exact step, and ``changed`` (N,) bool: whether a state entry of follower i differs from
    before the draws (NaN differs from NaN, as numpy's ``!=`` says); ``before`` (N, n) a scratch array."""
    N, n = x.shape
    for i in range(N):
        for c in range(n):
            before[i, c] = x[i, c]
    for draw in literal_unroll(draws):
        dynamics_draw(draw, b, step, step_hash, x)
    for i in range(N):
        changed[i] = False
        for c in range(n):
            if x[i, c] != before[i, c]:
                changed[i] = True


@kernel
def run_dynamics_draw(draw, steps, step_hashes, x):
    """One dynamics kind's draw for every env: x (B, N, n) the follower states, steps (B,) int64 the steps each env
    took before this one, step_hashes (B,) uint64 their stream hashes."""
    for b in range(x.shape[0]):
        dynamics_draw(draw, b, steps[b], step_hashes[b], x[b])
