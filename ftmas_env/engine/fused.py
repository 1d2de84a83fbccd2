"""The step as one compiled kernel at small batch: the action check, saturation, messages, the exact ZOH rows, the
score (each follower's, then each env's V, termination, penalty and truncation), the info arrays, the channel state
and the observation gather, env by env.

It is the stage walk of ``ftmas_env.engine.pipeline`` (the action kinds' hooks run between ``fused_actions`` and the
kernel; the dynamics kinds' compiled draws (``ftmas_env.engine.draws``) inside it, after each env's exact rows, with
y = C x of the followers they changed; the channel kinds' compiled draws inside it or their Python hooks before it;
the sensing kinds' hooks after it), and gives the same numbers bit for bit: the row products are
the same BLAS calls as ``linalg.rowwise_matmul`` (``blas.row_times``), the score is ``rewards.agent_score`` and
``rewards.env_score`` (V as numpy's sum adds a row), the gather is the observation builder's kernel. A channel kind
that reads the state (``Perturbation.reads_state``) makes the engine walk the channel and sensing stages after the
kernel (``BatchedFTMAS.step``). At N = 4 this saves most of the step's numpy calls (about 1 us each).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import types
from numba.extending import overload

from ftmas_env.engine.blas import row_times
from ftmas_env.engine.channel import _advance
from ftmas_env.engine.compiled import inline, kernel
from ftmas_env.engine.draws import draw_links, dynamics_of_env
from ftmas_env.engine.observations import _gather
from ftmas_env.engine.pipeline import link_of
from ftmas_env.engine.streams import hash_of_step
from ftmas_env.rewards import agent_score, env_score


class RowMaps(NamedTuple):
    """The simulator's row maps and where their rows and fields sit in a source row (``ftmas_env.engine.layout``);
    the widths of the rows and of their inputs are the maps' shapes."""

    follower: np.ndarray  # (1, 1, inputs, follower_width), or (B, N, ...) per follower: [x, w, u] -> [x', w', u, y']
    leader: np.ndarray  # (leader_inputs, leader_width): [x0, v, k, 1] -> the new leader row
    rows0: int  # offset of follower 0's row
    u: int  # offset of u in a follower row
    leader0: int  # offset of the leader row
    k: int  # offset of the step count k in the leader row
    t: int  # offset of the time t in the leader row
    msg0: int  # offset of follower 0's message
    m: int
    n: int
    u_max: float


class Dynamics(NamedTuple):
    """What the fused step needs to run the dynamics kinds: their draws (``ftmas_env.engine.draws``, in stage order),
    scratch arrays (the states before the draws (N, n), which followers changed (N,) bool, an output row (p,)), and
    C^T (n, p) and the offset of y in a follower row, to recompute y = C x of the followers whose state changed."""

    draws: tuple
    before: np.ndarray
    changed: np.ndarray
    y_row: np.ndarray
    C_T: np.ndarray
    y: int


class Gather(NamedTuple):
    """The arguments of the observation gather (``ObservationBuilder``) besides the source and the output."""

    index: np.ndarray
    receivers: np.ndarray
    receiver_index: np.ndarray
    receiver_columns: np.ndarray
    graph: np.ndarray


class Streams(NamedTuple):
    """Each env's key of the counter-based streams (B,) uint64, and what the step writes from it: the step taken
    (B,) int64 (``Link.step``) and its hash (B,) uint64 (``ftmas_env.engine.streams``)."""

    keys: np.ndarray
    step: np.ndarray
    hashes: np.ndarray


class Outputs(NamedTuple):
    """What a step writes (``BatchedFTMAS.step``): obs (B, N, obs_dim) (not written when the kernel does not
    gather), reward (B, N), V, terminated, truncated (B,), the info's error (B, N, n), u (B, N, m) and time (B,),
    and the followers' costs e_i^T R e_i (B, N)."""

    obs: np.ndarray
    reward: np.ndarray
    V: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    error: np.ndarray
    u: np.ndarray
    time: np.ndarray
    cost: np.ndarray


def row_maps(sim, layout) -> tuple:
    """The fields of the ``RowMaps`` of a ``LinearSimulator`` laid out by a ``BufferLayout``, as a plain tuple
    (numba unboxes a tuple faster than a NamedTuple)."""
    ld, follower = sim.leader_fields, sim.follower_map_T
    follower = follower if follower.ndim == 4 else follower[None, None]  # shared by every follower
    return tuple(RowMaps(follower, sim.leader_map_T, layout.slices["rows"].start, sim.follower_fields["u"],
                         layout.slices["leader"].start, ld["k"], ld["t"], layout.msg0, sim.m, sim.n, sim.u_scale))


def dynamics_of(kinds, sim, N: int) -> tuple | None:
    """The fields of the ``Dynamics`` of these dynamics kinds (each with a draw) of a ``LinearSimulator`` with N
    followers, as a plain tuple, or None without kinds."""
    if not kinds:
        return None
    C = sim.leader_outputs[0]
    return tuple(Dynamics(tuple(kind.draw for kind in kinds), np.empty((N, sim.n)), np.zeros(N, dtype=bool),
                          np.empty(C.shape[0]), C.T, sim.follower_fields["y"]))


def apply_dynamics(dynamics, b, keys, source, maps):
    """The dynamics draws of env b on its follower rows just stepped (the leader row not yet: its step count is the
    steps before this one), and y = C x of the followers they changed (``dynamics`` the fields of a Dynamics, or
    None: nothing). Compiled code only."""
    raise NotImplementedError("apply_dynamics runs in compiled code only")


@overload(apply_dynamics)
def _apply_dynamics(dynamics, b, keys, source, maps):
    if isinstance(dynamics, types.NoneType):
        return lambda dynamics, b, keys, source, maps: None

    def run(dynamics, b, keys, source, maps):
        follower, _, rows0, _, l0, k_at, _, _, _, _, _ = maps  # RowMaps
        fw, N = follower.shape[3], dynamics[2].shape[0]  # Dynamics.changed
        k = np.int64(source[b, l0 + k_at])
        _dynamics_of_rows(dynamics, b, k, hash_of_step(keys[b], k), source[b, rows0:rows0 + N * fw].reshape((N, fw)))
    return run


@inline
def _dynamics_of_rows(dynamics, b, step, step_hash, rows):
    """The dynamics draws of env b (``dynamics`` the fields of a Dynamics) on its follower rows (N, follower_width)
    just stepped, and y = C x of the followers whose state they changed."""
    draws, before, changed, y_row, C_T, y_at = dynamics  # Dynamics
    N, n, p = changed.shape[0], before.shape[1], y_row.shape[0]
    dynamics_of_env(draws, b, step, step_hash, rows[:, :n], before, changed)
    for i in range(N):
        if changed[i]:
            row_times(rows[i, :n], C_T, y_row)
            for c in range(p):
                rows[i, y_at + c] = y_row[c]


@kernel
def step_dynamics(dynamics, steps, step_hashes, rows):
    """The dynamics stage of the stage walk when every dynamics kind has a draw: ``_dynamics_of_rows`` of every env,
    rows (B, N, follower_width) the follower rows just stepped, steps (B,) int64 the steps each env took before this
    one, step_hashes (B,) uint64 their stream hashes (the numbers of the fused step, by construction)."""
    for b in range(rows.shape[0]):
        _dynamics_of_rows(dynamics, b, steps[b], step_hashes[b], rows[b])


def gather_of(observer, receivers: np.ndarray, graph: np.ndarray) -> tuple:
    """The fields of the ``Gather`` of an ``ObservationBuilder`` with these receivers and graphs, as a plain
    tuple."""
    return tuple(Gather(observer.index, receivers, observer.receiver_index, observer.receiver_columns, graph))


@kernel
def first_bad_action(actions, bound):
    """The flat index (C order) of the first entry of actions (B, N, A) that is NaN, inf or beyond ``bound`` in
    absolute value, or -1. ``bound`` has the actions' dtype: numpy compares an array with a Python number in the
    array's dtype."""
    B, N, A = actions.shape
    for b in range(B):
        for i in range(N):
            for c in range(A):
                if not abs(actions[b, i, c]) <= bound:
                    return (b * N + i) * A + c
    return -1


@inline
def _next_step(k, streams):
    """The step after k (B,) (the leader rows' float step counts) and its stream hashes, into the fields of a
    ``Streams``: what ``fused_step`` writes after the step, known before it."""
    keys, steps, hashes = streams  # Streams
    for b in range(k.shape[0]):
        steps[b] = np.int64(k[b]) + 1
        hashes[b] = hash_of_step(keys[b], steps[b])


@kernel
def checked_next_step(actions, bound, k, streams):
    """``first_bad_action`` of the actions; when none, ``_next_step`` of k. Returns what ``first_bad_action``
    returns."""
    bad = first_bad_action(actions, bound)
    if bad < 0:
        _next_step(k, streams)
    return bad


@inline
def _write_actions(actions, source, maps, b):
    """The action stage of env b: u_i / u_max = clip(a, -1, 1) and the messages, into its source row."""
    _, N, A = actions.shape
    follower, _, rows0, u0, _, _, _, msg0, m, _, _ = maps  # RowMaps
    fw, k = follower.shape[3], A - m
    for i in range(N):
        r0 = rows0 + i * fw
        for c in range(m):
            v = actions[b, i, c]
            v = v if v > -1.0 else -1.0
            source[b, r0 + u0 + c] = v if v < 1.0 else 1.0
        for c in range(k):
            source[b, msg0 + i * k + c] = actions[b, i, m + c]


@kernel
def fused_actions(actions, bound, source, maps):
    """The action stage of every env before the action kinds' hooks: the check (``first_bad_action``; when an
    entry fails, its index is returned and nothing is changed), then the saturated inputs and the messages
    (``maps`` the fields of a RowMaps). Returns -1."""
    bad = first_bad_action(actions, bound)
    if bad >= 0:
        return bad
    for b in range(actions.shape[0]):
        _write_actions(actions, source, maps, b)
    return -1


@kernel
def fused_step(actions, bound, act, source, maps, weights, ending, streams, hashing, gather, observe, outputs,
               dynamics):
    """One step of every env: if ``act``, the action stage (actions (B, N, m + k) checked against ``bound`` first,
    ``first_bad_action``: when one fails, its index is returned and nothing is changed; then ``_write_actions``),
    else the inputs and messages ``fused_actions`` and the action hooks wrote; the source rows (B, source_dim)
    advanced in place, ``outputs`` (the fields of an ``Outputs``) written, the step and its stream hash only if
    ``hashing``, the observations only if ``observe``. ``maps``, ``streams``, ``gather``, ``weights``, ``ending``:
    the fields of a RowMaps, a Streams, a Gather, ``Score.weights`` and ``Score.ending``; ``dynamics`` those of a
    Dynamics, or None. Returns -1."""
    if act:
        bad = first_bad_action(actions, bound)
        if bad >= 0:
            return bad
    _step_envs(actions, act, source, maps, weights, ending, streams, hashing, gather, observe, outputs, dynamics)
    return -1


@inline
def _step_envs(actions, act, source, maps, weights, ending, streams, hashing, gather, observe, outputs, dynamics):
    """``fused_step`` after its action check: the actions written if ``act``, every env stepped (with the dynamics
    draws, ``apply_dynamics``) and scored, the hashes if ``hashing``, the gather if ``observe``."""
    B, N = actions.shape[:2]
    follower, leader, rows0, u0, l0, k_at, t_at, msg0, m, n, u_max = maps  # RowMaps
    shared_envs, shared_agents, inputs, fw = follower.shape
    leader_inputs, leader_width = leader.shape
    R, weighted, cost_scale, effort_scale = weights
    obs, reward, V, terminated, truncated, error, u, time, cost = outputs  # Outputs
    row, leader_row = np.empty(fw), np.empty(leader_width)
    for b in range(B):
        if act:
            _write_actions(actions, source, maps, b)
        for i in range(N):
            r0 = rows0 + i * fw
            row_times(source[b, r0:r0 + inputs], follower[min(b, shared_envs - 1), min(i, shared_agents - 1)], row)
            source[b, r0:r0 + fw] = row
        apply_dynamics(dynamics, b, streams[0], source, maps)  # Streams.keys
        row_times(source[b, l0:l0 + leader_inputs], leader, leader_row)
        source[b, l0:l0 + leader_width] = leader_row
        for i in range(N):
            r0 = rows0 + i * fw
            error[b, i] = source[b, r0:r0 + n] - source[b, l0:l0 + n]
            for c in range(m):
                u[b, i, c] = source[b, r0 + u0 + c] * u_max
            cost[b, i], reward[b, i] = agent_score(error[b, i], source[b, r0 + u0:r0 + u0 + m], R, weighted,
                                                   cost_scale, effort_scale)
        time[b] = source[b, l0 + t_at]
        V[b], terminated[b], truncated[b] = env_score(cost[b], reward[b], source[b, l0 + k_at], time[b], ending)
        if hashing:
            keys, steps, hashes = streams  # Streams
            steps[b] = np.int64(source[b, l0 + k_at])
            hashes[b] = hash_of_step(keys[b], steps[b])
    if observe:
        index, receivers, receiver_index, receiver_columns, graph = gather  # Gather
        _gather(source, index, receivers, receiver_index, receiver_columns, graph, obs, 0, B)


@kernel
def advance_and_gather(source, tables, slots, link, gather, obs, start, stop):
    """The channel state's step (``ChannelState.advance``: ``tables``, ``slots`` and ``link`` its kernel's
    arguments) and then the observation gather (``gather`` the fields of a Gather), for the envs start <= b <
    stop: the two kernels of a block of the stage walk in one call."""
    _advance(source, tables, slots, link, start, stop)
    index, receivers, receiver_index, receiver_columns, graph = gather  # Gather
    _gather(source, index, receivers, receiver_index, receiver_columns, graph, obs, start, stop)


@kernel
def fused_step_with_channel(actions, bound, act, source, maps, weights, ending, keys, hashes, tables, outputs,
                            link_ints, delivered, draws, channel, dynamics):
    """The step of an engine whose channel kinds read no state: the action check (if ``act``: when an entry fails, its
    index is returned and nothing is changed), the step's number and stream hashes, the channel kinds' draws
    (``draws``: a tuple of ``ftmas_env.engine.draws`` draws, or None when the channel hooks ran before this
    kernel or there are none) on the step's Link (``link_of`` its ``link_ints`` and ``delivered``), ``fused_step``,
    then the channel state's step and the gather (``advance_and_gather``; ``channel`` = (tables, slots) of the
    ChannelState) or, without a channel state (``channel`` None), the gather alone. ``keys`` and ``hashes`` are the
    Streams' besides the step (``Link.step``), ``tables`` the Gather's besides the receivers and the graph (the
    channel's and the Link's): each array taken once, as each costs the call about 0.2 us. The actions are checked
    once. ``dynamics``: the fields of a Dynamics, or None. Returns what ``fused_step`` returns."""
    if act:
        bad = first_bad_action(actions, bound)
        if bad >= 0:
            return bad
    B = actions.shape[0]
    link = link_of(link_ints, delivered)
    graph, step = link[0], link[4]  # Link
    streams = (keys, step, hashes)  # Streams
    _next_step(source[:, maps[4] + maps[5]], streams)  # RowMaps.leader0 + RowMaps.k: each env's step count
    if draws is not None:
        draw_links(draws, hashes, link, 0, B)
    index, receiver_index, receiver_columns = tables
    if channel is None:
        gather = (index, np.zeros((B, 0)), receiver_index, receiver_columns, graph)  # Gather
        _step_envs(actions, act, source, maps, weights, ending, streams, False, gather, True, outputs, dynamics)
        return -1
    channel_tables, slots = channel
    gather = (index, slots[1], receiver_index, receiver_columns, graph)  # Gather, with ChannelSlots.receivers
    _step_envs(actions, act, source, maps, weights, ending, streams, False, gather, False, outputs, dynamics)
    advance_and_gather(source, channel_tables, slots, link, gather, outputs[0], 0, B)
    return -1
