"""The channel stage's state: the history ring of what every follower sent, and each receiver slot's value,
age and delivered flag (their offsets: ``ftmas_env.engine.layout``).

Memory: ``BufferLayout.channel_bytes``, O(batch * links * max delay): the ring.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ftmas_env.engine.compiled import inline, kernel
from ftmas_env.engine.layout import BufferLayout


class ChannelTables(NamedTuple):
    """What the channel kernel reads of the layout: ``columns``, one int64 array of the source columns of each
    follower's [y_j, m_j] (N (p + k)), of the leader information (n_leader), each graph's senders (G N D) and
    pinned followers (G N, 0 or 1), each flattened in C order (``tables_views`` gives them back); G, the width
    W = p + k of what a follower sends and L = n_leader, whether there are several graphs, and where a receivers
    row holds the slots' values, ages and delivered flags and the leader information
    (``BufferLayout.receiver_slices``). One array, not four: each array a kernel takes costs its call about 0.2 us."""

    columns: np.ndarray
    G: int
    W: int
    L: int
    switching: bool
    values0: int
    age0: int
    delivered0: int
    leader0: int


class ChannelSlots(NamedTuple):
    """The channel state the kernel writes: the ring (H, B, N (p + k) + n_leader) of what the followers sent and
    of the leader information, the receivers (B, receiver_dim) and each receiver slot's sender (B, N, D)."""

    ring: np.ndarray
    receivers: np.ndarray
    sender: np.ndarray


class ChannelState:
    """History ring and receiver slots of the channel stage (see the module docstring). The receiver slots
    ``hold`` (B, N, D, p + k), ``age`` (B, N, D), ``delivered`` (B, N, D) (0 or 1) and ``leader_hold``
    (B, N, n_leader) are views of ``receivers`` (B, receiver_dim)."""

    def __init__(self, B: int, layout: BufferLayout, max_delay: int):
        N, D, W, L = layout.N, layout.D, layout.channel_width, layout.leader_info[1]
        self.H = H = max_delay + 1
        #: slot-major (a step writes one contiguous plane); per env, [y_j, m_j] of every follower j, then the
        #: leader information
        self.ring = np.zeros((H, B, N * W + L))
        self.sender = np.full((B, N, D), -1, dtype=np.int64)
        self.receivers = np.zeros((B, layout.receiver_dim))
        sl = layout.receiver_slices
        self.hold = self.receivers[:, sl["values"]].reshape(B, N, D, W)
        self.age = self.receivers[:, sl["age"]].reshape(B, N, D)
        self.delivered = self.receivers[:, sl["delivered"]].reshape(B, N, D)
        self.leader_hold = self.receivers[:, sl["leader"]].reshape(B, N, L)
        self.value_columns, self.leader_columns = layout.channel_columns()
        self.senders = layout.senders  # (G, N, D)
        self.pinned = layout.pinned
        columns = np.concatenate([self.value_columns.ravel(), self.leader_columns, self.senders.ravel(),
                                  self.pinned.ravel()]).astype(np.int64)
        #: the arguments of ``_advance``, built by name, as plain tuples (numba unboxes a tuple faster than a
        #: NamedTuple)
        self.tables = tuple(ChannelTables(columns, layout.G, W, L, layout.G > 1, sl["values"].start, sl["age"].start,
                                          sl["delivered"].start, sl["leader"].start))
        self.slots = tuple(ChannelSlots(self.ring, self.receivers, self.sender))

    def reset(self, env_ids, source: np.ndarray) -> None:
        """From the envs' source rows (b, source_dim): every ring slot holds the first values (what a delayed
        receiver sees before the episode), every real slot of graph 0 holds its neighbour's first value,
        delivered, age 0, and every follower the leader's first information."""
        values, leader = source[:, self.value_columns], source[:, self.leader_columns]
        senders = self.senders[0]
        self.ring[:, env_ids] = np.concatenate([values.reshape(len(values), -1), leader], axis=1)[None]
        real = senders >= 0  # (N, D) in graph 0
        self.hold[env_ids] = np.where(real[None, ..., None], values[:, np.maximum(senders, 0)], 0.0)
        self.sender[env_ids] = senders
        self.age[env_ids] = 0.0
        self.delivered[env_ids] = real
        self.leader_hold[env_ids] = leader[:, None, :]

    def advance(self, envs: slice, source: np.ndarray, link) -> None:
        """One channel step of the envs ``envs`` (a slice): write this step's values into ring slot step mod H
        (read from the source buffer (B, source_dim)), then update every receiver slot. ``link``
        (``ftmas_env.engine.pipeline.Link``) gives each env's step, graph, delays and delivered slots. A delivered slot
        takes its sender's value of ``delay`` steps ago (age min(delay, step)); an undelivered slot keeps its
        value and ages by one step; under switching graphs, a slot whose sender changed and got
        nothing holds 0 and no sender (age step + 1), and a slot that is padding in the current graph holds 0
        (age 0). Each pinned follower's leader information is that of link.leader_delay steps ago (at most
        the env's step); an unpinned follower's is not shown and not updated."""
        _advance(source, self.tables, self.slots, tuple(link), envs.start, envs.stop)


@inline
def tables_views(tables, N, D):
    """The four tables of ``ChannelTables.columns`` (``tables`` the fields of a ChannelTables): the value columns
    (N, W), the leader columns (L,), the senders (G, N, D) and the pinned flags (G, N)."""
    columns, G, W, L = tables[:4]
    values_end, leader_end, senders_end = N * W, N * W + L, N * W + L + G * N * D
    return (columns[:values_end].reshape((N, W)), columns[values_end:leader_end],
            columns[leader_end:senders_end].reshape((G, N, D)),
            columns[senders_end:senders_end + G * N].reshape((G, N)))


@kernel
def _advance(source, tables, slots, link, start, stop):
    """``ChannelState.advance`` of the envs start <= b < stop: ``tables`` the fields of a ChannelTables,
    ``slots`` those of the ChannelSlots written, ``link`` those of the step's Link, in their order."""
    _, _, W, L, switching, values0, age0, delivered0, leader0 = tables
    ring, receivers, sender = slots
    graph, delay, delivered_in, leader_delay, step = link  # the fields of Link, in their order
    H = ring.shape[0]
    N, D = sender.shape[1], sender.shape[2]
    value_columns, leader_columns, senders, pinned = tables_views(tables, N, D)
    NW = N * W  # the ring's leader information starts here
    for b in range(start, stop):
        row = receivers[b]  # the views of ChannelState, of env b
        hold = row[values0:values0 + N * D * W].reshape((N, D, W))
        age, delivered = row[age0:age0 + N * D].reshape((N, D)), row[delivered0:delivered0 + N * D].reshape((N, D))
        leader_hold = row[leader0:leader0 + N * L].reshape((N, L))
        k = step[b]
        slot = k % H  # the only division of the env: the slot of a lag is slot - lag, wrapped once
        if H > 1:
            for j in range(N):
                for c in range(W):
                    ring[slot, b, j * W + c] = source[b, value_columns[j, c]]
            for c in range(L):
                ring[slot, b, NW + c] = source[b, leader_columns[c]]
        g = graph[b]
        for i in range(N):
            for d in range(D):
                s = senders[g, i, d]
                real = s >= 0
                take = real and delivered_in[b, i, d]
                if switching:
                    if not real:  # padding in this graph: shows nothing, whatever it held before
                        sender[b, i, d] = -1
                        hold[i, d, :] = 0.0
                        age[i, d] = 0.0
                    elif take or sender[b, i, d] == s:
                        sender[b, i, d] = s
                    else:  # a new sender that sent nothing yet
                        sender[b, i, d] = -1
                        hold[i, d, :] = 0.0
                        age[i, d] = k
                if take:
                    if H > 1:
                        lag = min(delay[b, i, d], k)
                        read = slot - lag if slot >= lag else slot - lag + H
                        for c in range(W):
                            hold[i, d, c] = ring[read, b, s * W + c]
                    else:
                        lag = 0
                        for c in range(W):
                            hold[i, d, c] = source[b, value_columns[s, c]]
                    age[i, d] = lag
                elif real:
                    age[i, d] += 1.0
                delivered[i, d] = 1.0 if take else 0.0
            if pinned[g, i]:  # only a pinned follower sees the leader
                lag = min(leader_delay[b, i], k) if H > 1 else 0
                read = slot - lag if slot >= lag else slot - lag + H
                for c in range(L):
                    leader_hold[i, c] = ring[read, b, NW + c] if H > 1 else source[b, leader_columns[c]]
