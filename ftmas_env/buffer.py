"""The one owner of the engine's memory layout: the flat per-env source buffer and the channel state.

Source buffer, one row (source_dim,) per env, so that a step is two matrix products and an observation
one gather:

    rows      N follower rows of ``LinearSimulator``: [x_i, w_i, u_i, y_i]            N * follower_width
    leader    the leader row: [x_0, v, k, 1, y_0, Gamma0^T, t]                          leader_width
    msg       the messages each follower sent last step                               N * k
    const     per communication graph g (G of them: 1, or the switching list):
              per follower [g_i, neighbour mask (D), neighbour weights (D)]          G * N * (1 + 2 D)
    zero      one 0, read by padding slots and by unpinned leader slots                1

D is the largest degree of any communication graph. The channel state (only for kinds that need it:
delay, packet loss) lives beside the buffer, per env:

    receivers     one row (receiver_dim,) per env: what each follower's receiver slots show, per follower
                  and slot [y_j, m_j] (N D (p + k)), the age of each slot (N D), its delivered flag
                  (N D), the leader information each follower receives (N n_leader; x_0 or y_0), and a 0
    ring          the last H = max_delay + 1 values of [y_j, m_j] of every follower     (H, B, N, p + k)
    leader_ring   the last H values of the leader information                         (H, B, n_leader)
    sender        the follower each receiver slot's value came from (-1: none)        (B, N, D)

With channel state the observation's neighbour and leader blocks are gathered from the receivers row, the
rest from the source row. The receivers are kept out of the source buffer so that the passes of the
dynamics and the score over the source rows stream no more memory than without them.

Memory of the channel state: 8 B (H N (p + k) + H n_leader + N D + N (D (p + k + 2) + n_leader) + 1) bytes
per env: O(batch * links * max delay), the ring.
"""

from __future__ import annotations

import numpy as np

from ftmas_env.compiled import kernel


class BufferLayout:
    """Offsets of the source buffer of one env, and the constants block for every communication graph."""

    def __init__(self, scenario, sim):
        graphs = scenario.communication_graphs
        a, N, k = scenario.agent, scenario.n_agents, scenario.info.message_size
        self.N, self.D, self.G, self.k = N, max(g.max_degree for g in graphs), len(graphs), k
        D = self.D
        #: the leader information a pinned follower receives: (source field, width), ("x0", n) or ("y0", p)
        self.leader_info = ("x0", a.n) if scenario.info.leader == "state" else ("y0", a.p)
        #: the width of what a follower sends, [y_j, m_j]
        self.channel_width = a.p + k
        fw, lw = sim.follower_width, sim.leader_width
        self.per_graph = N * (1 + 2 * D)
        self.slices = consecutive_slices([("rows", N * fw), ("leader", lw), ("msg", N * k),
                                          ("const", self.G * self.per_graph)])
        self.dim = self.slices["const"].stop + 1
        self.zero = self.dim - 1
        #: the blocks of a receivers row, empty without channel state; its last entry is a 0
        self.receiver_slices = consecutive_slices([
            ("values", N * D * self.channel_width), ("age", N * D), ("delivered", N * D),
            ("leader", N * self.leader_info[1])]) if scenario.uses_channel_state else {}
        self.receiver_dim = self.receiver_slices["leader"].stop + 1 if self.receiver_slices else 0
        self.follower_width = fw
        self.row_fields = sim.follower_fields
        self.leader_fields = {name: N * fw + off for name, off in sim.leader_fields.items()}
        self.msg0, self.const0 = self.slices["msg"].start, self.slices["const"].start
        self.neighbors = [g.neighbors_padded(D) for g in graphs]  # (index, weight, mask) per graph
        self.pinning = [g.pinning for g in graphs]
        #: (G, N, D): the follower each neighbour slot hears from in each graph, -1 for a padding slot
        self.senders = np.stack([np.where(mask, nbr, -1) for nbr, _, mask in self.neighbors])
        #: (G, N): which followers see the leader in each graph
        self.pinned = np.stack([g > 0 for g in self.pinning])
        self.constants = np.concatenate([
            np.concatenate([g_pin[:, None], mask, weight], axis=1).ravel()
            for g_pin, (_, weight, mask) in zip(self.pinning, self.neighbors)])

    @property
    def has_receivers(self) -> bool:
        """Whether there is channel state (a kind needs it), and with it a receivers row per env."""
        return bool(self.receiver_slices)

    def channel_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """Source columns of what each follower sends, [y_j, m_j] (N, p + k), and of the leader information
        (n_leader,)."""
        p = self.channel_width - self.k
        y = np.arange(self.N)[:, None] * self.follower_width + self.row_fields["y"] + np.arange(p)
        m = self.msg0 + np.arange(self.N)[:, None] * self.k + np.arange(self.k)
        field, width = self.leader_info
        return np.concatenate([y, m], axis=1), self.leader_fields[field] + np.arange(width)

    def receiver_index(self) -> dict[str, np.ndarray]:
        """Index into the receivers row (N, ...) of what each follower's receivers show, by observation block:
        neighbor_output (N, D p), neighbor_message (N, D k), neighbor_age (N, D), neighbor_delivered (N, D)
        and leader (N, n_leader)."""
        N, D, W, p = self.N, self.D, self.channel_width, self.channel_width - self.k
        sl = self.receiver_slices
        slot = (np.arange(N)[:, None] * D + np.arange(D)) * W  # (N, D)
        flags = np.arange(N)[:, None] * D + np.arange(D)
        return {"neighbor_output": (slot[..., None] + np.arange(p)).reshape(N, -1),
                "neighbor_message": (slot[..., None] + p + np.arange(self.k)).reshape(N, -1),
                "neighbor_age": sl["age"].start + flags, "neighbor_delivered": sl["delivered"].start + flags,
                "leader": sl["leader"].start + np.arange(N)[:, None] * self.leader_info[1]
                + np.arange(self.leader_info[1])}

    def const_index(self, graph: int) -> np.ndarray:
        """(N, 1) source index of each follower's [g_i, mask, weights] block in graph ``graph``."""
        return self.const0 + graph * self.per_graph + np.arange(self.N)[:, None] * (1 + 2 * self.D)


class ChannelState:
    """History ring and receiver slots of the channel stage (see the module docstring). The receiver slots
    ``hold`` (B, N, D, p + k), ``age`` (B, N, D), ``delivered`` (B, N, D) (0 or 1) and ``leader_hold``
    (B, N, n_leader) are views of ``receivers`` (B, receiver_dim)."""

    def __init__(self, B: int, layout: BufferLayout, max_delay: int):
        N, D, W, L = layout.N, layout.D, layout.channel_width, layout.leader_info[1]
        self.H = H = max_delay + 1
        self.ring = np.zeros((H, B, N, W))  # slot-major: a step writes one contiguous plane
        self.leader_ring = np.zeros((H, B, L))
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
        self.switching = layout.G > 1

    @staticmethod
    def nbytes(B: int, layout: BufferLayout, max_delay: int) -> int:
        """Bytes of the channel state of B envs, before allocating it: the rings, the senders and the receivers."""
        N, D, W, L = layout.N, layout.D, layout.channel_width, layout.leader_info[1]
        return 8 * B * ((max_delay + 1) * (N * W + L) + N * D + layout.receiver_dim)

    def reset(self, env_ids, source: np.ndarray) -> None:
        """From the envs' source rows (b, source_dim): every ring slot holds the first values (what a delayed
        receiver sees before the episode), every real slot of graph 0 holds its neighbour's first value,
        delivered, age 0, and every follower the leader's first information."""
        values, leader = source[:, self.value_columns], source[:, self.leader_columns]
        senders = self.senders[0]
        self.ring[:, env_ids] = values[None]
        self.leader_ring[:, env_ids] = leader[None]
        real = senders >= 0  # (N, D) in graph 0
        self.hold[env_ids] = np.where(real[None, ..., None], values[:, np.maximum(senders, 0)], 0.0)
        self.sender[env_ids] = senders
        self.age[env_ids] = 0.0
        self.delivered[env_ids] = real
        self.leader_hold[env_ids] = leader[:, None, :]

    def advance(self, envs: slice, source: np.ndarray, link) -> None:
        """One channel step of the envs ``envs`` (a slice): write this step's values into ring slot step mod H
        (read from the source buffer (B, source_dim)), then update every receiver slot. ``link``
        (``ftmas_env.core.Link``) gives each env's step, graph, delays and delivered slots. A delivered slot
        takes its sender's value of ``delay`` steps ago (age min(delay, step)); an undelivered slot keeps its
        value and ages by one step; under switching graphs, a slot whose sender changed and got
        nothing holds 0 and no sender (age step + 1), and a slot that is padding in the current graph holds 0
        (age 0). Each pinned follower's leader information is that of link.leader_delay steps ago (at most
        the env's step); an unpinned follower's is not shown and not updated."""
        _advance(link.step, source, self.value_columns, self.leader_columns, self.senders, self.pinned, link.graph,
                 link.delay, link.delivered, link.leader_delay, self.switching, self.ring, self.leader_ring,
                 self.hold, self.sender, self.age, self.delivered, self.leader_hold, envs.start, envs.stop)


def consecutive_slices(sizes) -> dict[str, slice]:
    """Consecutive slices of the sizes [(name, size), ...] from 0 on, by name."""
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    return out


@kernel
def _advance(step, source, value_columns, leader_columns, senders, pinned, graph, delay, delivered_in, leader_delay,
             switching, ring, leader_ring, hold, sender, age, delivered, leader_hold, start, stop):
    H, _, N, W = ring.shape
    D, L = hold.shape[2], leader_ring.shape[2]
    for b in range(start, stop):
        k = step[b]
        slot = k % H  # the only division of the env: the slot of a lag is slot - lag, wrapped once
        if H > 1:
            for j in range(N):
                for c in range(W):
                    ring[slot, b, j, c] = source[b, value_columns[j, c]]
            for c in range(L):
                leader_ring[slot, b, c] = source[b, leader_columns[c]]
        g = graph[b]
        for i in range(N):
            for d in range(D):
                s = senders[g, i, d]
                real = s >= 0
                take = real and delivered_in[b, i, d]
                if switching:
                    if not real:  # padding in this graph: shows nothing, whatever it held before
                        sender[b, i, d] = -1
                        hold[b, i, d, :] = 0.0
                        age[b, i, d] = 0.0
                    elif take or sender[b, i, d] == s:
                        sender[b, i, d] = s
                    else:  # a new sender that sent nothing yet
                        sender[b, i, d] = -1
                        hold[b, i, d, :] = 0.0
                        age[b, i, d] = k
                if take:
                    if H > 1:
                        lag = min(delay[b, i, d], k)
                        read = slot - lag if slot >= lag else slot - lag + H
                        for c in range(W):
                            hold[b, i, d, c] = ring[read, b, s, c]
                    else:
                        lag = 0
                        for c in range(W):
                            hold[b, i, d, c] = source[b, value_columns[s, c]]
                    age[b, i, d] = lag
                elif real:
                    age[b, i, d] += 1.0
                delivered[b, i, d] = 1.0 if take else 0.0
            if pinned[g, i]:  # only a pinned follower sees the leader
                lag = min(leader_delay[b, i], k) if H > 1 else 0
                read = slot - lag if slot >= lag else slot - lag + H
                for c in range(L):
                    leader_hold[b, i, c] = leader_ring[read, b, c] if H > 1 else source[b, leader_columns[c]]
