"""The unperturbed step as one compiled kernel: saturation, messages, the exact ZOH rows, each follower's score
and the observation gather, env by env, for a scenario without perturbation kinds.

It is the stage walk of ``ftmas_env.engine.pipeline`` with nothing to perturb, and gives the same numbers bit
for bit: the row products are the same BLAS calls as ``linalg.rowwise_matmul`` (``blas.row_times``), the
score is ``rewards.agent_score``, the gather is the observation builder's kernel. What is left to
numpy is what spans agents (V = sum_i e_i^T R e_i, termination, truncation: ``rewards.Score.finish``). At
N = 4 this saves most of the step's numpy calls (about 1 us each).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ftmas_env.engine.blas import row_times
from ftmas_env.engine.compiled import kernel
from ftmas_env.engine.observations import _gather
from ftmas_env.rewards import agent_score


class RowMaps(NamedTuple):
    """The simulator's row maps and where their rows sit in a source row (``ftmas_env.engine.layout``); the
    widths of the rows and of their inputs are the maps' shapes."""

    follower: np.ndarray  # (inputs, follower_width): [x, w, u] -> [x', w', u, y']
    leader: np.ndarray  # (leader_inputs, leader_width): [x0, v, k, 1] -> the new leader row
    rows0: int  # offset of follower 0's row
    u: int  # offset of u in a follower row
    leader0: int  # offset of the leader row
    msg0: int  # offset of follower 0's message
    m: int
    n: int


class Gather(NamedTuple):
    """The arguments of the observation gather (``ObservationBuilder``) besides the source and the output."""

    index: np.ndarray
    receivers: np.ndarray
    receiver_index: np.ndarray
    receiver_columns: np.ndarray
    graph: np.ndarray


def row_maps(sim, layout) -> tuple:
    """The fields of the ``RowMaps`` of a ``LinearSimulator`` laid out by a ``BufferLayout``, as a plain tuple
    (numba unboxes a tuple faster than a NamedTuple)."""
    return tuple(RowMaps(sim.follower_map_T, sim.leader_map_T, layout.slices["rows"].start,
                         sim.follower_fields["u"], layout.slices["leader"].start, layout.msg0, sim.m, sim.n))


def gather_of(observer, receivers: np.ndarray, graph: np.ndarray) -> tuple:
    """The fields of the ``Gather`` of an ``ObservationBuilder`` with these receivers and graphs, as a plain
    tuple."""
    return tuple(Gather(observer.index, receivers, observer.receiver_index, observer.receiver_columns, graph))


@kernel
def unperturbed_step(actions, source, maps, weights, gather, cost, reward, obs):
    """One step of every env: actions (B, N, m + k) float64 (validated), the source rows (B, source_dim) advanced
    in place; cost, reward (B, N) and obs (B, N, obs_dim) written. ``maps`` and ``gather`` are the fields of a
    RowMaps and a Gather in their order, ``weights`` those of ``Score.weights``."""
    B, N, A = actions.shape
    follower, leader, rows0, u0, l0, msg0, m, n = maps  # RowMaps
    (inputs, fw), (leader_inputs, leader_width), k = follower.shape, leader.shape, A - m
    R, weighted, cost_scale, effort_scale = weights
    index, receivers, receiver_index, receiver_columns, graph = gather  # Gather
    row, leader_row = np.empty(fw), np.empty(leader_width)
    for b in range(B):
        for i in range(N):
            r0 = rows0 + i * fw
            for c in range(m):  # u_i / u_max = clip(a, -1, 1)
                v = actions[b, i, c]
                v = v if v > -1.0 else -1.0
                source[b, r0 + u0 + c] = v if v < 1.0 else 1.0
            for c in range(k):
                source[b, msg0 + i * k + c] = actions[b, i, m + c]
            row_times(source[b, r0:r0 + inputs], follower, row)
            source[b, r0:r0 + fw] = row
        row_times(source[b, l0:l0 + leader_inputs], leader, leader_row)
        source[b, l0:l0 + leader_width] = leader_row
        for i in range(N):
            r0 = rows0 + i * fw
            e = source[b, r0:r0 + n] - source[b, l0:l0 + n]
            cost[b, i], reward[b, i] = agent_score(e, source[b, r0 + u0:r0 + u0 + m], R, weighted, cost_scale,
                                                   effort_scale)
    _gather(source, index, receivers, receiver_index, receiver_columns, graph, obs, 0, B)
