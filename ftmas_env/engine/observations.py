"""Local information model: the observation of every follower as a flat vector with named slices.

Layout of one follower's observation (D = max degree, n/p/m/q/r/k from the scenario; blocks whose
size is 0 are absent; their order, shapes and bounds: ``ftmas_env.engine.layout.observation_blocks``):

    own                 x_i (n) if info.own == "state", else y_i = C x_i (p)
    disturbance         w_i (r), only if info.measure_disturbance
    pinning_weight      g_i (1); 0 means the follower does not see the leader
    leader              x_0 (n) or y_0 (p) if g_i > 0, else zeros
    gamma               Gamma0(t)^T flattened row-major (m * q): the known regressor
    time                t (1), seconds
    neighbor_mask       (D) 1 for a real neighbour slot, 0 for padding
    neighbor_weight     w_ij (D)
    neighbor_output     y_j (D * p), neighbour slot-major
    neighbor_message    the message m_j sent in the previous step (D * k)
    neighbor_age        steps since the value in each slot was sent (D), only with a delay or packet loss
    neighbor_delivered  1 if the slot received a packet this step (D), only with a delay or packet loss

Under a switching topology D is the largest degree of any of the graphs, and the mask, weights and
g_i are those of the current graph. With a delay or packet loss, a slot shows the last value delivered to
it (see ``ftmas_env.engine.layout``).

The observation space declares the bounds of ``observation_blocks`` (masks and flags in [0, 1], g_i, w_ij, t and
the age >= 0 and below their largest values, messages within the action bound), so that
``observation_space.contains(obs)`` holds for every observation of an episode.

Nothing global (x_0 of unpinned followers, theta0, non-neighbours, the spectrum of H) ever enters.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ftmas_env.engine.compiled import kernel
from ftmas_env.engine.layout import BufferLayout, consecutive_slices, observation_blocks
from ftmas_env.scenario import Scenario


class ObservationLayout:
    """Named slices of the flat observation, their bounds (``low``, ``high``) and dtype; ``unpack`` gives
    (..., *shape) views per name."""

    def __init__(self, scenario: Scenario):
        blocks = observation_blocks(scenario)
        self.shapes: dict[str, tuple[int, ...]] = {name: block.shape for name, block in blocks.items()}
        #: the blocks read from the receivers row when the scenario has channel state
        self.received = tuple(name for name, block in blocks.items() if block.received)
        self.slices = consecutive_slices([(name, int(np.prod(shape))) for name, shape in self.shapes.items()])
        self.dim = max(sl.stop for sl in self.slices.values())
        self.dtype = np.dtype(scenario.info.observation_dtype)
        #: the bounds of each entry of one observation (dim,), float64: -inf / inf where unbounded
        self.low, self.high = np.full(self.dim, -np.inf), np.full(self.dim, np.inf)
        for name, block in blocks.items():
            self.low[self.slices[name]], self.high[self.slices[name]] = block.low, block.high

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Views of obs (..., dim) per block, each reshaped to (..., *shape)."""
        lead = obs.shape[:-1]
        return {name: obs[..., sl].reshape(*lead, *self.shapes[name]) for name, sl in self.slices.items()}

    def space(self, copies: int = 1) -> spaces.Box:
        """Box of one observation (tiled ``copies`` times) with the bounds of ``observation_blocks``, in the scenario's
        ``info.observation_dtype``."""
        return spaces.Box(np.tile(self.low, copies).astype(self.dtype), np.tile(self.high, copies).astype(self.dtype),
                          dtype=self.dtype)


class ObservationBuilder:
    """Observations of all followers of a batch as one gather from the engine's source buffer.

    Every observation entry is one source entry (``ftmas_env.engine.layout.BufferLayout``): obs[b, i, j] =
    src[b, index[g_b, i, j]] with g_b the current graph of env b; padding and unpinned leader slots read
    the 0. With channel state (a delay or packet loss), the neighbour blocks and the leader block are read
    from the receivers row instead, which the channel stage writes: obs[b, i, receiver_columns[q]] =
    receivers[b, receiver_index[g_b, i, q]].
    """

    def __init__(self, scenario: Scenario, buffer: BufferLayout):
        self.layout = layout = ObservationLayout(scenario)
        a, info = scenario.agent, scenario.info
        N, n, r, p, k = scenario.n_agents, a.n, a.r, a.p, info.message_size
        fw, row, lead, zero = buffer.follower_width, buffer.row_fields, buffer.leader_fields, buffer.zero
        D = buffer.D
        base = np.arange(N)[:, None] * fw
        sl = layout.slices
        recv = buffer.receiver_index() if buffer.has_receivers else {}  # with channel state
        recv_zero = buffer.receiver_dim - 1
        names = [name for name in sl if name in layout.received] if recv else []
        #: the observation columns read from the receivers row (empty without channel state)
        self.receiver_columns = np.concatenate([np.arange(sl[nm].start, sl[nm].stop) for nm in names]
                                               ) if names else np.zeros(0, dtype=np.intp)
        self.index = np.full((buffer.G, N, layout.dim), zero, dtype=np.intp)
        self.receiver_index = np.full((buffer.G, N, self.receiver_columns.size), recv_zero, dtype=np.intp)
        for g, (nbr, _, mask) in enumerate(buffer.neighbors):
            index, at = self.index[g], {}
            const = buffer.const_index(g)

            def put(name, idx, keep=True, index=index, at=at):
                if name in recv:
                    at[name] = np.where(keep, recv[name], recv_zero)
                else:
                    index[:, sl[name]] = np.where(keep, idx, zero)

            put("own", base + row["x"] + np.arange(n) if info.own == "state" else base + row["y"] + np.arange(p))
            if "disturbance" in sl:
                put("disturbance", base + row["w"] + np.arange(r))
            put("pinning_weight", const["pinning_weight"])
            field, width = buffer.leader_info
            put("leader", lead[field] + np.arange(width), buffer.pinned[g][:, None])
            put("gamma", lead["gamma"] + np.arange(a.m * scenario.leader.q))
            put("time", lead["t"])
            if D:
                put("neighbor_mask", const["neighbor_mask"])
                put("neighbor_weight", const["neighbor_weight"])
                put("neighbor_output", (nbr[..., None] * fw + row["y"] + np.arange(p)).reshape(N, -1),
                    np.repeat(mask, p, axis=1))
                if k:
                    put("neighbor_message", (buffer.msg0 + nbr[..., None] * k + np.arange(k)).reshape(N, -1),
                        np.repeat(mask, k, axis=1))
                for name in ("neighbor_age", "neighbor_delivered"):
                    if name in sl:
                        put(name, None, mask)
            if names:
                self.receiver_index[g] = np.concatenate([at[nm] for nm in names], axis=1)
        self.index.setflags(write=False)
        self.receiver_index.setflags(write=False)

    def build(self, source: np.ndarray, receivers: np.ndarray, graph: np.ndarray, out: np.ndarray,
              envs: slice) -> None:
        """Write the observations out[envs] (b, N, dim) of the envs ``envs`` from the source buffer
        (B, source_dim), the receivers (B, receiver_dim) and each env's graph (B,) int64."""
        _gather(source, self.index, receivers, self.receiver_index, self.receiver_columns, graph, out, envs.start,
                envs.stop)


@kernel
def _gather(source, index, receivers, receiver_index, receiver_columns, graph, obs, start, stop):
    """obs[b, i, j] = source[b, index[g, i, j]], then obs[b, i, receiver_columns[q]] =
    receivers[b, receiver_index[g, i, q]], with g = graph[b], for start <= b < stop."""
    _, N, dim = obs.shape
    for b in range(start, stop):
        g = graph[b]
        for i in range(N):
            for j in range(dim):
                obs[b, i, j] = source[b, index[g, i, j]]
            for q in range(receiver_columns.shape[0]):
                obs[b, i, receiver_columns[q]] = receivers[b, receiver_index[g, i, q]]
