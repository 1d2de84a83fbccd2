"""Local information model: the observation of every follower as a flat vector with named slices.

Layout of one follower's observation (D = max degree, n/p/m/q/r/k from the scenario; blocks whose
size is 0 are absent; their order and shapes: ``ftmas_env.engine.layout.observation_shapes``):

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

The observation space declares the bounds that ``bounds`` gives (masks and flags in [0, 1], g_i, w_ij, t and
the age >= 0 and below their largest values, messages within the action bound), so that
``observation_space.contains(obs)`` holds for every observation of an episode.

Nothing global (x_0 of unpinned followers, theta0, non-neighbours, the spectrum of H) ever enters.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ftmas_env.engine.compiled import kernel
from ftmas_env.engine.layout import RECEIVER_BLOCKS, BufferLayout, consecutive_slices, observation_shapes
from ftmas_env.scenario import Scenario


class ObservationLayout:
    """Named slices of the flat observation, their bounds (``low``, ``high``) and dtype; ``unpack`` gives
    (..., *shape) views per name."""

    def __init__(self, scenario: Scenario):
        self.shapes: dict[str, tuple[int, ...]] = observation_shapes(scenario)
        self.slices = consecutive_slices([(name, int(np.prod(shape))) for name, shape in self.shapes.items()])
        self.dim = max(sl.stop for sl in self.slices.values())
        self.dtype = np.dtype(scenario.info.observation_dtype)
        #: the bounds of each entry of one observation (dim,), float64: -inf / inf where unbounded
        self.low, self.high = np.full(self.dim, -np.inf), np.full(self.dim, np.inf)
        for name, (low, high) in bounds(scenario).items():
            if name in self.slices:
                self.low[self.slices[name]], self.high[self.slices[name]] = low, high

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Views of obs (..., dim) per block, each reshaped to (..., *shape)."""
        lead = obs.shape[:-1]
        return {name: obs[..., sl].reshape(*lead, *self.shapes[name]) for name, sl in self.slices.items()}

    def space(self, copies: int = 1) -> spaces.Box:
        """Box of one observation (tiled ``copies`` times) with the bounds of ``bounds``, in the scenario's
        ``info.observation_dtype``."""
        return spaces.Box(np.tile(self.low, copies).astype(self.dtype), np.tile(self.high, copies).astype(self.dtype),
                          dtype=self.dtype)


def time_bound(scenario: Scenario) -> float:
    """The largest time t (s) an episode shows: the horizon, or the last step's t = n_steps dt where its
    float64 rounding (t = k dt + dt, up to two roundings) lands above it."""
    return max(scenario.horizon, scenario.n_steps * scenario.dt * (1 + 4 * np.finfo(np.float64).eps))


def bounds(scenario: Scenario) -> dict[str, tuple[float, float]]:
    """(low, high) of the observation blocks whose values are bounded, by block name; the others (own,
    disturbance, leader, gamma, neighbor_output, which noise may shift anywhere) are unbounded.

    g_i and w_ij lie in [0, their largest value in any communication graph] (padding slots: 0), the mask and
    delivered flags in [0, 1], t in [0, ``time_bound``] (s), a message in [-action_bound, action_bound] (what
    an action may send; padding: 0), the age of a slot in [0, n_steps] (steps: it grows by one a step at most).
    """
    graphs = scenario.communication_graphs
    bound = scenario.info.action_bound
    return {
        "pinning_weight": (0.0, max(float(g.pinning.max()) for g in graphs)),
        "time": (0.0, time_bound(scenario)),
        "neighbor_mask": (0.0, 1.0),
        "neighbor_weight": (0.0, max(float(g.adjacency.data.max(initial=0.0)) for g in graphs)),
        "neighbor_message": (-bound, bound),
        "neighbor_age": (0.0, float(scenario.n_steps)),
        "neighbor_delivered": (0.0, 1.0),
    }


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
        names = [name for name in sl if name in RECEIVER_BLOCKS] if recv else []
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
