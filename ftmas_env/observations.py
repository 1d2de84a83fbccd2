"""Local information model: the observation of every follower as a flat vector with named slices.

Layout of one follower's observation (D = max degree, n/p/m/q/r/k from the scenario; blocks whose
size is 0 are absent):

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

Nothing global (x_0 of unpinned followers, theta0, non-neighbours, the spectrum of H) ever enters.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ftmas_env.scenario import Scenario
from ftmas_env.simulator import LinearSimulator


class ObservationLayout:
    """Named slices of the flat observation; ``unpack`` gives (..., *shape) views per name."""

    def __init__(self, scenario: Scenario):
        a, info, D = scenario.agent, scenario.info, scenario.topology.max_degree
        own = a.n if info.own == "state" else a.p
        lead = a.n if info.leader == "state" else a.p
        self.shapes: dict[str, tuple[int, ...]] = {}
        for name, shape in (
            ("own", (own,)),
            ("disturbance", (a.r if info.measure_disturbance else 0,)),
            ("pinning_weight", (1,)),
            ("leader", (lead,)),
            ("gamma", (a.m, scenario.leader.q)),
            ("time", (1,)),
            ("neighbor_mask", (D,)),
            ("neighbor_weight", (D,)),
            ("neighbor_output", (D, a.p)),
            ("neighbor_message", (D, info.message_size)),
        ):
            if int(np.prod(shape)) > 0:
                self.shapes[name] = shape
        self.slices: dict[str, slice] = {}
        start = 0
        for name, shape in self.shapes.items():
            size = int(np.prod(shape))
            self.slices[name] = slice(start, start + size)
            start += size
        self.dim = start

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Views of obs (..., dim) per block, each reshaped to (..., *shape)."""
        lead = obs.shape[:-1]
        return {name: obs[..., sl].reshape(*lead, *self.shapes[name]) for name, sl in self.slices.items()}

    def space(self, horizon: float, dtype: str = "float32", copies: int = 1) -> spaces.Box:
        """Box of one observation (tiled ``copies`` times): masks in [0, 1], weights and time >= 0, the rest
        unbounded; ``dtype`` is the scenario's ``info.observation_dtype``."""
        low = np.full(self.dim, -np.inf)
        high = np.full(self.dim, np.inf)
        for name in ("pinning_weight", "neighbor_mask", "neighbor_weight", "time"):
            if name in self.slices:
                low[self.slices[name]] = 0.0
        if "neighbor_mask" in self.slices:
            high[self.slices["neighbor_mask"]] = 1.0
        high[self.slices["time"]] = horizon
        return spaces.Box(np.tile(low, copies).astype(dtype), np.tile(high, copies).astype(dtype), dtype=dtype)


class ObservationBuilder:
    """Observations of all followers of a batch as one gather from the engine's source buffer.

    The engine keeps, per env, one flat source vector: the N follower rows and the leader row of
    ``LinearSimulator``, the messages (N k), then a block of constants (the g_i, neighbour masks and
    weights of every follower, and a 0). Every observation entry is one source entry:
    obs[b, i, j] = src[b, index[i, j]]; padding and unpinned leader slots read the 0.
    """

    def __init__(self, scenario: Scenario, sim: LinearSimulator):
        self.layout = layout = ObservationLayout(scenario)
        a, info, topo = scenario.agent, scenario.info, scenario.topology
        N, n, r, p, k = topo.n_agents, a.n, a.r, a.p, info.message_size
        fw, lw = sim.follower_width, sim.leader_width
        nbr, weight, mask = topo.neighbors
        D = nbr.shape[1]
        const_values = np.concatenate([topo.pinning[:, None], mask, weight], axis=1).ravel()
        msg0 = N * fw + lw
        const0 = msg0 + N * k
        self.source_layout = {"rows": slice(0, N * fw), "leader": slice(N * fw, msg0),
                              "msg": slice(msg0, const0), "const": slice(const0, const0 + const_values.size + 1)}
        self.source_dim = const0 + const_values.size + 1
        self.constants = np.r_[const_values, 0.0]
        zero = self.source_dim - 1
        row = sim.follower_fields
        lead = {name: N * fw + off for name, off in sim.leader_fields.items()}
        const = const0 + np.arange(N)[:, None] * (1 + 2 * D)
        base = np.arange(N)[:, None] * fw
        index = np.full((N, layout.dim), zero, dtype=np.intp)
        sl = layout.slices

        def put(name, idx, keep=True):
            index[:, sl[name]] = np.where(keep, idx, zero)

        put("own", base + row["x"] + np.arange(n) if info.own == "state" else base + row["y"] + np.arange(p))
        if "disturbance" in sl:
            put("disturbance", base + row["w"] + np.arange(r))
        put("pinning_weight", const)
        pinned = (topo.pinning > 0)[:, None]
        put("leader", lead["x0"] + np.arange(n) if info.leader == "state" else lead["y0"] + np.arange(p), pinned)
        put("gamma", lead["gamma"] + np.arange(a.m * scenario.leader.q))
        put("time", lead["t"])
        if D:
            put("neighbor_mask", const + 1 + np.arange(D))
            put("neighbor_weight", const + 1 + D + np.arange(D))
            put("neighbor_output", (nbr[..., None] * fw + row["y"] + np.arange(p)).reshape(N, -1),
                np.repeat(mask, p, axis=1))
            if k:
                put("neighbor_message", (msg0 + nbr[..., None] * k + np.arange(k)).reshape(N, -1),
                    np.repeat(mask, k, axis=1))
        self.index = index

    def build(self, source: np.ndarray) -> np.ndarray:
        """Observations (B, N, dim) from the source buffer (B, source_dim)."""
        return source[:, self.index]
