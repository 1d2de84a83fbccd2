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

    ring      the last H = max_delay + 1 values of [y_j, m_j] of every follower         (H, B, N, p + k)
    leader_ring   the last H values of the leader information (x_0 or y_0)            (H, B, n_leader)
    hold      the value each receiver slot holds (the last delivered one)             (B, N, D, p + k)
    sender    the follower that value came from (-1: none yet)                        (B, N, D)
    age       steps since that value was sent                                          (B, N, D)
    delivered whether the slot received a packet this step                          (B, N, D)

Memory of the channel state: 8 B (H N (p + k) + H n_leader + N D (p + k + 2)) + B N D bytes, that is
O(batch * links * max delay) for the ring.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ftmas_env.compiled import kernel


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

    def channel_columns(self, p: int, leader: tuple[str, int]) -> tuple[np.ndarray, np.ndarray]:
        """Source columns of what each follower sends, [y_j, m_j] (N, p + k), and of the leader information
        ``leader`` = (field, width), ("x0", n) or ("y0", p), as (width,)."""
        N = len(self.pinning[0])
        y = np.arange(N)[:, None] * self.follower_width + self.row_fields["y"] + np.arange(p)
        m = self.msg0 + np.arange(N)[:, None] * self.k + np.arange(self.k)
        field, width = leader
        return np.concatenate([y, m], axis=1), self.leader_fields[field] + np.arange(width)

    def const_index(self, graph: int) -> np.ndarray:
        """(N, 1) source index of each follower's [g_i, mask, weights] block in graph ``graph``."""
        N = len(self.pinning[graph])
        return self.const0 + graph * self.per_graph + np.arange(N)[:, None] * (1 + 2 * self.D)


class ChannelState:
    """History ring and receiver slots of the channel stage (see the module docstring)."""

    def __init__(self, B: int, N: int, D: int, width: int, leader_width: int, max_delay: int):
        self.H = H = max_delay + 1
        self.ring = np.zeros((H, B, N, width))  # slot-major: a step writes one contiguous plane
        self.leader_ring = np.zeros((H, B, leader_width))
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
        self.ring[:, env_ids] = values[None]
        self.leader_ring[:, env_ids] = leader[None]
        real = senders >= 0  # (N, D) in graph 0
        self.hold[env_ids] = np.where(real[None, ..., None], values[:, np.maximum(senders, 0)], 0.0)
        self.sender[env_ids] = senders
        self.age[env_ids] = 0.0
        self.delivered[env_ids] = real

    def advance(self, envs: slice, source: np.ndarray, value_columns: np.ndarray, leader_columns: np.ndarray,
                senders: np.ndarray, link, switching: bool) -> None:
        """One channel step of the envs ``envs`` (a slice): write this step's values into ring slot step mod H
        (read from the source buffer (B, source_dim): value_columns (N, p + k) of each follower's [y_j, m_j],
        leader_columns (n_leader,)), then update every receiver slot. senders (G, N, D) per graph; ``link``
        (``ftmas_env.core.Link``) gives each env's step, graph, delays and delivered slots. A delivered slot
        takes its sender's value of ``delay`` steps ago (age min(delay, step)); an undelivered slot keeps its
        value and ages by one step; with ``switching``, a slot whose sender changed and got nothing holds 0
        and no sender (age step + 1), and a slot that is padding in the current graph holds 0 (age 0)."""
        _advance(link.step, source, value_columns, leader_columns, senders, link.graph, link.delay, link.delivered,
                 switching, self.ring, self.leader_ring, self.hold, self.sender, self.age, self.delivered,
                 envs.start, envs.stop)

    def write(self, obs: np.ndarray, envs: slice, link, targets: ChannelTargets) -> None:
        """Write the receiver slots of the envs ``envs`` into their observations obs[envs] at ``targets``, and
        the leader information of pinned followers whose link.leader_delay is > 0 (that many steps late, at
        most the env's step)."""
        _write(obs, link.step, link.leader_delay, self.hold, self.age, self.delivered, self.leader_ring, *targets,
               envs.start, envs.stop)


class ChannelTargets(NamedTuple):
    """Where the channel state shows in one env's observations, as flat indices into its (N * obs_dim)
    entries: every receiver slot's [y_j, m_j] (N * D * (p + k),) in ``hold`` order, its age and delivered
    flag (N * D,), and each follower's first leader entry and pinning weight (N,)."""

    hold: np.ndarray
    age: np.ndarray
    delivered: np.ndarray
    leader: np.ndarray
    pinning_weight: np.ndarray

    @classmethod
    def of(cls, N: int, D: int, p: int, k: int, obs_dim: int, start: dict[str, int]) -> ChannelTargets:
        """From the observation layout's block starts ``start`` (neighbor_output, neighbor_message,
        neighbor_age, neighbor_delivered, leader, pinning_weight); the neighbour blocks are absent when
        D = 0, and then no target points into them."""
        row = np.arange(N)[:, None, None] * obs_dim
        slot = np.arange(D)[None, :, None]
        parts = [row + start.get("neighbor_output", 0) + slot * p + np.arange(p)]
        if k:
            parts.append(row + start.get("neighbor_message", 0) + slot * k + np.arange(k))
        hold = np.concatenate(parts, axis=-1).ravel()
        flags = row[..., 0] + np.arange(D)[None, :]
        return cls(hold, (flags + start.get("neighbor_age", 0)).ravel(),
                   (flags + start.get("neighbor_delivered", 0)).ravel(),
                   np.arange(N) * obs_dim + start["leader"], np.arange(N) * obs_dim + start["pinning_weight"])


@kernel
def _advance(step, source, value_columns, leader_columns, senders, graph, delay, delivered_in, switching,
             ring, leader_ring, hold, sender, age, delivered, start, stop):
    H, _, N, W = ring.shape
    D = hold.shape[2]
    for b in range(start, stop):
        k = step[b]
        slot = k % H  # the only division of the env: the slot of a lag is slot - lag, wrapped once
        if H > 1:
            for j in range(N):
                for c in range(W):
                    ring[slot, b, j, c] = source[b, value_columns[j, c]]
            for c in range(leader_columns.shape[0]):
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
                delivered[b, i, d] = take


@kernel
def _write(obs, step, leader_delay, hold, age, delivered, leader_ring, hold_at, age_at, delivered_at, leader_at,
           pinning_at, start, stop):
    B = obs.shape[0]
    view = obs.reshape((B, -1))  # one env's observations as a flat row: the targets are flat indices
    held, aged, got = hold.reshape((B, -1)), age.reshape((B, -1)), delivered.reshape((B, -1))
    H, _, L = leader_ring.shape
    for b in range(start, stop):
        for e in range(hold_at.shape[0]):
            view[b, hold_at[e]] = held[b, e]
        for e in range(age_at.shape[0]):
            view[b, age_at[e]] = aged[b, e]
            view[b, delivered_at[e]] = got[b, e]
        for i in range(leader_at.shape[0]):
            if leader_delay[b, i] > 0 and view[b, pinning_at[i]] > 0:
                lag = min(leader_delay[b, i], step[b])
                slot = (step[b] - lag) % H
                for c in range(L):
                    view[b, leader_at[i] + c] = leader_ring[slot, b, c]
