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

    ring      the last H = max_delay + 1 values of [y_j, m_j] of every follower         (B, H, N, p + k)
    leader_ring   the last H values of the leader information (x_0 or y_0)            (B, H, n_leader)
    hold      the value each receiver slot holds (the last delivered one)             (B, N, D, p + k)
    sender    the follower that value came from (-1: none yet)                        (B, N, D)
    age       steps since that value was sent                                          (B, N, D)
    delivered whether the slot received a packet this step                          (B, N, D)

Memory of the channel state: 8 B (H N (p + k) + H n_leader + N D (p + k + 2)) + B N D bytes, that is
O(batch * links * max delay) for the ring.
"""

from __future__ import annotations

import numpy as np


class BufferLayout:
    """Offsets of the source buffer of one env, and the constants block for every communication graph."""

    def __init__(self, scenario, sim):
        graphs = scenario.communication_graphs
        N, k = scenario.n_agents, scenario.info.message_size
        self.D = D = max(g.max_degree for g in graphs)
        self.G = len(graphs)
        fw, lw = sim.follower_width, sim.leader_width
        msg0 = N * fw + lw
        const0 = msg0 + N * k
        self.per_graph = N * (1 + 2 * D)
        self.slices = {"rows": slice(0, N * fw), "leader": slice(N * fw, msg0), "msg": slice(msg0, const0),
                       "const": slice(const0, const0 + self.G * self.per_graph)}
        self.dim = const0 + self.G * self.per_graph + 1
        self.zero = self.dim - 1
        self.follower_width = fw
        self.row_fields = sim.follower_fields
        self.leader_fields = {name: N * fw + off for name, off in sim.leader_fields.items()}
        self.msg0, self.const0, self.k = msg0, const0, k
        self.neighbors = [g.neighbors_padded(D) for g in graphs]  # (index, weight, mask) per graph
        self.pinning = [g.pinning for g in graphs]
        #: (G, N, D): the follower each neighbour slot hears from in each graph, -1 for a padding slot
        self.senders = np.stack([np.where(mask, nbr, -1) for nbr, _, mask in self.neighbors])
        self.constants = np.concatenate([
            np.concatenate([g_pin[:, None], mask, weight], axis=1).ravel()
            for g_pin, (_, weight, mask) in zip(self.pinning, self.neighbors)])

    def const_index(self, graph: int) -> np.ndarray:
        """(N, 1) source index of each follower's [g_i, mask, weights] block in graph ``graph``."""
        N = len(self.pinning[graph])
        return self.const0 + graph * self.per_graph + np.arange(N)[:, None] * (1 + 2 * self.D)


class ChannelState:
    """History ring and receiver slots of the channel stage (see the module docstring)."""

    def __init__(self, B: int, N: int, D: int, width: int, leader_width: int, max_delay: int):
        self.H = H = max_delay + 1
        self.ring = np.zeros((B, H, N, width))
        self.leader_ring = np.zeros((B, H, leader_width))
        self.hold = np.zeros((B, N, D, width))
        self.sender = np.full((B, N, D), -1, dtype=np.int64)
        self.age = np.zeros((B, N, D))
        self.delivered = np.zeros((B, N, D), dtype=bool)
        self.leader_hold = np.zeros((B, leader_width))

    @staticmethod
    def nbytes(B: int, N: int, D: int, width: int, leader_width: int, max_delay: int) -> int:
        H = max_delay + 1
        return 8 * B * (H * N * width + H * leader_width + N * D * (width + 2)) + B * N * D

    def reset(self, env_ids, values: np.ndarray, leader: np.ndarray, senders: np.ndarray) -> None:
        """Every ring slot holds the first values (what a delayed receiver sees before the episode), and
        every real slot holds its neighbour's first value, delivered, age 0. values (b, N, p + k), leader
        (b, n_leader), senders (N, D) of graph 0 (-1: a padding slot)."""
        self.ring[env_ids] = values[:, None]
        self.leader_ring[env_ids] = leader[:, None]
        real = senders >= 0  # (N, D) in graph 0
        self.hold[env_ids] = np.where(real[None, ..., None], values[:, np.maximum(senders, 0)], 0.0)
        self.sender[env_ids] = senders
        self.age[env_ids] = 0.0
        self.delivered[env_ids] = real

    def record(self, step: np.ndarray, values: np.ndarray, leader: np.ndarray) -> None:
        """Write this step's values into ring slot step mod H of each env (nothing to keep when H = 1)."""
        if self.H == 1:
            return
        b = np.arange(len(step))
        self.ring[b, step % self.H] = values
        self.leader_ring[b, step % self.H] = leader

    def receive(self, step: np.ndarray, senders: np.ndarray, delay: np.ndarray, delivered: np.ndarray,
                values: np.ndarray, switching: bool) -> None:
        """Update the receiver slots for this step: a delivered slot takes its sender's value of ``delay``
        steps ago (age min(delay, step)); an undelivered slot keeps its value and ages by one step; with
        ``switching``, a slot whose sender changed and got nothing holds 0 and no sender (age steps + 1).
        ``values`` (B, N, p + k) are this step's, used directly when there is no delay."""
        B = len(step)
        real = senders >= 0
        take = delivered & real
        rows = np.arange(B)[:, None, None]
        if self.H == 1:
            delay = np.zeros_like(senders)
            candidate = values[rows, np.maximum(senders, 0)]
        else:
            delay = np.minimum(delay, step[:, None, None])
            candidate = self.ring[rows, (step[:, None, None] - delay) % self.H, np.maximum(senders, 0)]
        if switching:
            lost = real & ~take & (self.sender != senders)  # a new sender that sent nothing yet
            self.hold[lost] = 0.0
            self.age[lost] = np.broadcast_to(step[:, None, None], lost.shape)[lost]
            self.sender = np.where(take | (real & ~lost), senders, -1)
            self.age *= real
        np.copyto(self.hold, candidate, where=take[..., None])
        self.age += real  # padding slots stay at age 0
        np.copyto(self.age, delay, where=take, casting="unsafe")
        self.delivered = take

    def receive_leader(self, step: np.ndarray, delay: np.ndarray) -> np.ndarray:
        """The leader information each follower sees (B, N, n_leader), ``delay`` (B, N) steps late."""
        delay = np.minimum(delay, step[:, None])
        slot = (step[:, None] - delay) % self.H
        return self.leader_ring[np.arange(len(step))[:, None], slot]
