"""The one owner of the engine's memory layout: every offset and byte count of the source buffer, its rows, the
constants block, the receivers of the channel state, the global state vector and the memory estimate.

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
    ring          the last H = max_delay + 1 values of [y_j, m_j] of every follower,
                  then of the leader information                                     (H, B, N (p + k) + n_leader)
    sender        the follower each receiver slot's value came from (-1: none)        (B, N, D)

With channel state the observation's neighbour and leader blocks are gathered from the receivers row, the
rest from the source row. The receivers are kept out of the source buffer so that the passes of the
dynamics and the score over the source rows stream no more memory than without them.

Memory (``engine_bytes``, ``channel_bytes``): 8 B per buffer entry a env, the observation index of every graph,
the link arrays of the channel stage and one step's observations (float64 and a float32 copy); the channel
state, 8 B (H N (p + k) + H n_leader + N D + receiver_dim) per env: O(batch * links * max delay), the ring.
The global state vector (``state_slices``) is [x_0, v, x_1..x_N, w_1..w_N, messages, t]: ``BufferLayout.
state_index`` reads it from a buffer row, for ``state()``, the oracle and DAgger alike.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def consecutive_slices(sizes) -> dict[str, slice]:
    """Consecutive slices of the sizes [(name, size), ...] from 0 on, by name."""
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    return out


def _offsets(sizes) -> tuple[dict[str, int], int]:
    """(the offset of each field of [(name, size), ...] laid end to end, the total width)."""
    slices = consecutive_slices(sizes)
    return {name: sl.start for name, sl in slices.items()}, max(sl.stop for sl in slices.values())


def follower_row(agent) -> tuple[dict[str, int], int]:
    """(field offsets, width) of a follower row [x_i (n), w_i (r), u_i (m), y_i (p)]."""
    return _offsets([("x", agent.n), ("w", agent.r), ("u", agent.m), ("y", agent.p)])


def leader_row(agent, leader) -> tuple[dict[str, int], int]:
    """(field offsets, width) of the leader row [x_0 (n), v (s), k (1), 1 (1), y_0 (p), Gamma0^T (m q), t (1)]."""
    return _offsets([("x0", agent.n), ("v", leader.s), ("k", 1), ("one", 1), ("y0", agent.p),
                     ("gamma", leader.m * leader.q), ("t", 1)])


def leader_info(scenario) -> tuple[str, int]:
    """The leader information a pinned follower receives: (its leader-row field, width), ("x0", n) with
    ``info.leader == "state"``, else ("y0", p)."""
    a = scenario.agent
    return ("x0", a.n) if scenario.info.leader == "state" else ("y0", a.p)


def _const_width(D: int) -> int:
    """Entries of one follower's constants in one graph: [g_i, neighbour mask (D), neighbour weights (D)]."""
    return 1 + 2 * D


def max_degree(scenario) -> int:
    """D, the number of neighbour slots: the largest degree of any communication graph (under switching, of the
    list)."""
    return max(g.max_degree for g in scenario.communication_graphs)


def state_slices(scenario) -> dict[str, slice]:
    """Slices of the global state vector [x_0 (n), v (s), x (N n), w (N r), messages (N k), t (1)]."""
    a, N = scenario.agent, scenario.n_agents
    return consecutive_slices([("x0", a.n), ("v", scenario.leader.s), ("x", N * a.n), ("w", N * a.r),
                               ("messages", N * scenario.info.message_size), ("t", 1)])


def _source_sizes(scenario, D: int, G: int) -> list[tuple[str, int]]:
    """The blocks of a source row: the follower rows, the leader row, the messages, the constants of G graphs."""
    a, N = scenario.agent, scenario.n_agents
    return [("rows", N * follower_row(a)[1]), ("leader", leader_row(a, scenario.leader)[1]),
            ("msg", N * scenario.info.message_size), ("const", G * N * _const_width(D))]


def _receiver_sizes(scenario, D: int) -> list[tuple[str, int]]:
    """The blocks of a receivers row (empty without channel state)."""
    if not scenario.uses_channel_state:
        return []
    a, N = scenario.agent, scenario.n_agents
    return [("values", N * D * (a.p + scenario.info.message_size)), ("age", N * D), ("delivered", N * D),
            ("leader", N * leader_info(scenario)[1])]


class ObservationBlock(NamedTuple):
    """One block of a follower's observation: its shape, the bounds of its entries (-inf / inf: unbounded) and
    whether, with channel state (a delay or packet loss), it is read from the receivers row."""

    shape: tuple[int, ...]
    low: float = -np.inf
    high: float = np.inf
    received: bool = False


def time_bound(scenario) -> float:
    """The largest time t (s) an episode shows: the horizon, or the last step's t = n_steps dt where its
    float64 rounding (t = k dt + dt, up to two roundings) lands above it."""
    return max(scenario.horizon, scenario.n_steps * scenario.dt * (1 + 4 * np.finfo(np.float64).eps))


def observation_blocks(scenario) -> dict[str, ObservationBlock]:
    """The blocks of one follower's observation in their order, by name; blocks of size 0 are absent. What each
    holds: ``ftmas_env.engine.observations``; the source entries each is gathered from: ``ObservationBuilder``.
    A new block is declared here and given its source entries there; the layout, the observation space, the
    gather and the memory estimate follow.

    Bounds: g_i and w_ij lie in [0, their largest value in any communication graph] (padding slots: 0), the mask
    and delivered flags in [0, 1], t in [0, ``time_bound``] (s), a message in [-action_bound, action_bound] (what
    an action may send; padding: 0), the age of a slot in [0, n_steps] (steps: it grows by one a step at most);
    the own and leader values, the disturbance, Gamma0 and the neighbours' outputs (which noise may shift
    anywhere) are unbounded.
    """
    a, info, graphs = scenario.agent, scenario.info, scenario.communication_graphs
    D = max_degree(scenario)
    channel = D > 0 and scenario.uses_channel_state
    bound = info.action_bound
    blocks = {
        "own": ObservationBlock((a.n if info.own == "state" else a.p,)),
        "disturbance": ObservationBlock((a.r if info.measure_disturbance else 0,)),
        "pinning_weight": ObservationBlock((1,), 0.0, max(float(g.pinning.max()) for g in graphs)),
        "leader": ObservationBlock((leader_info(scenario)[1],), received=True),
        "gamma": ObservationBlock((a.m, scenario.leader.q)),
        "time": ObservationBlock((1,), 0.0, time_bound(scenario)),
        "neighbor_mask": ObservationBlock((D,), 0.0, 1.0),
        "neighbor_weight": ObservationBlock((D,), 0.0, max(float(g.adjacency.data.max(initial=0.0)) for g in graphs)),
        "neighbor_output": ObservationBlock((D, a.p), received=True),
        "neighbor_message": ObservationBlock((D, info.message_size), -bound, bound, received=True),
        "neighbor_age": ObservationBlock((D if channel else 0,), 0.0, float(scenario.n_steps), received=True),
        "neighbor_delivered": ObservationBlock((D if channel else 0,), 0.0, 1.0, received=True),
    }
    return {name: block for name, block in blocks.items() if int(np.prod(block.shape)) > 0}


def engine_bytes(scenario, batch_size: int) -> int:
    """Bytes an engine of ``batch_size`` envs allocates, estimated before allocating it: its source buffer, the
    observation index of every communication graph (and of the receivers with channel state), the link arrays
    of the channel stage, the observations of one step (float64 and a float32 copy), and with a heterogeneous kind
    (``model_mismatch``) each follower's row map and true model. The channel state
    itself is ``BufferLayout.channel_bytes``."""
    N, D, G, B = scenario.n_agents, max_degree(scenario), len(scenario.communication_graphs), batch_size
    blocks = observation_blocks(scenario)
    sizes = {name: int(np.prod(block.shape)) for name, block in blocks.items()}
    obs_dim = sum(sizes.values())
    received = sum(sizes[name] for name, block in blocks.items() if block.received) if scenario.uses_channel_state \
        else 0
    source = sum(size for _, size in _source_sizes(scenario, D, G)) + 1
    index = 8 * G * N * (obs_dim + received)
    link = B * (N * D * (8 + 1) + N * 8 + 2 * 8 + 2 * 8)  # delay, delivered, leader_delay, graph, step; key, hash
    a = scenario.agent
    # a heterogeneous kind: each follower's row map (inputs x width) and its true (A_i, B_i)
    models = 8 * B * N * ((a.n + a.r + a.m) * (a.n + a.r + a.m + a.p) + a.n * (a.n + a.m)) if any(
        kind.heterogeneous for kind in scenario.perturbation_kinds) else 0
    return 8 * B * source + index + link + 12 * B * N * obs_dim + models


class BufferLayout:
    """Offsets of the source buffer of one env, and the constants block for every communication graph."""

    def __init__(self, scenario):
        graphs = scenario.communication_graphs
        a, N, k = scenario.agent, scenario.n_agents, scenario.info.message_size
        self.N, self.D, self.G, self.k = N, max_degree(scenario), len(graphs), k
        D = self.D
        #: the leader information a pinned follower receives (``leader_info``)
        self.leader_info = leader_info(scenario)
        #: the width of what a follower sends, [y_j, m_j]
        self.channel_width = a.p + k
        self.row_fields, self.follower_width = follower_row(a)
        leader_fields, _ = leader_row(a, scenario.leader)
        self.per_graph = N * _const_width(D)
        self.slices = consecutive_slices(_source_sizes(scenario, D, self.G))
        self.dim = self.slices["const"].stop + 1
        self.zero = self.dim - 1
        #: the blocks of a receivers row, empty without channel state; its last entry is a 0
        self.receiver_slices = consecutive_slices(_receiver_sizes(scenario, D))
        self.receiver_dim = self.receiver_slices["leader"].stop + 1 if self.receiver_slices else 0
        #: source offsets of the leader row's fields
        self.leader_fields = {name: self.slices["leader"].start + off for name, off in leader_fields.items()}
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
        #: source columns of the global state vector, in the order of ``state_slices``
        n, s, r = a.n, scenario.leader.s, a.r
        rows = np.arange(N)[:, None] * self.follower_width
        x0 = self.leader_fields["x0"]
        self.state_index = np.concatenate([
            x0 + np.arange(n + s),  # x_0 and v, consecutive in the leader row
            (rows + self.row_fields["x"] + np.arange(n)).ravel(), (rows + self.row_fields["w"] + np.arange(r)).ravel(),
            np.arange(self.slices["msg"].start, self.slices["msg"].stop), [self.leader_fields["t"]]])

    @property
    def has_receivers(self) -> bool:
        """Whether there is channel state (a kind needs it), and with it a receivers row per env."""
        return bool(self.receiver_slices)

    def channel_bytes(self, batch_size: int, max_delay: int) -> int:
        """Bytes of the channel state of ``batch_size`` envs (``ftmas_env.engine.channel.ChannelState``), before
        allocating it: the rings, the senders and the receivers."""
        N, D, W, L = self.N, self.D, self.channel_width, self.leader_info[1]
        return 8 * batch_size * ((max_delay + 1) * (N * W + L) + N * D + self.receiver_dim)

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

    def const_index(self, graph: int) -> dict[str, np.ndarray]:
        """Source index of each follower's constants in graph ``graph``, by observation block: pinning_weight
        (N, 1), neighbor_mask (N, D), neighbor_weight (N, D)."""
        start = self.const0 + graph * self.per_graph + np.arange(self.N)[:, None] * _const_width(self.D)
        return {"pinning_weight": start, "neighbor_mask": start + 1 + np.arange(self.D),
                "neighbor_weight": start + 1 + self.D + np.arange(self.D)}
