"""``measurement_noise``: Gaussian noise and a constant bias on what an agent measures (sensing stage).

Params (units of the measured quantity; 0 = none):
  std_own, bias_own            the own measurement (x_i or y_i)
  std_neighbor, bias_neighbor  every real neighbour slot's output y_j (padding slots stay 0)
  std_leader, bias_leader      the leader's state or output, for pinned agents only
Each entry gets its own independent N(0, std^2) draw every step; |bias| + 14 std must stay below half the
largest number of the observation dtype. The reward and the FTB termination use the true error, not the
measured one.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from ftmas_env.engine.compiled import kernel
from ftmas_env.engine.perturbations.base import Perturbation, register_perturbation
from ftmas_env.engine.streams import entry_offsets, normals_at
from ftmas_env.errors import ScenarioError
from ftmas_env.validation import real_number

#: Above the largest |z| the streams' normal returns: r + 53 ln 2 / r = 13.7, the ziggurat's tail (r = 3.654) from
#: a 53-bit uniform.
NORMAL_BOUND = 14.0


@dataclass(frozen=True)
class NoiseParams:
    std_own: float = 0.0
    std_neighbor: float = 0.0
    std_leader: float = 0.0
    bias_own: float = 0.0
    bias_neighbor: float = 0.0
    bias_leader: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = real_number(getattr(self, f.name), f"measurement_noise.{f.name}",
                                minimum=0.0 if f.name.startswith("std") else None)
            object.__setattr__(self, f.name, value)


class NoiseTable(NamedTuple):
    """The noisy entries of one env's (N, obs_dim) observations: per graph g the list ``entries[g, :counts[g]]``
    of entries measured in it (G, E), and per entry e its flat index ``target[e]`` and its ``std[e]`` and
    ``bias[e]``."""

    entries: np.ndarray
    counts: np.ndarray
    target: np.ndarray
    std: np.ndarray
    bias: np.ndarray


@kernel
def _add_noise(obs, step_hashes, graph, stream, table, start, stop):
    """For start <= b < stop, with g = graph[b]: observation entry target[e] += bias[e] + std[e] * normal for
    each entry e of the graph's list entries[g, :counts[g]] (``table``: the fields of a NoiseTable), the normal
    being entry e of the stream; target holds flat indices into one env's (N * obs_dim) observations. Only
    these entries are drawn (a list is padded to the longest by repeating its last entry, whose extra draws are
    dropped): an entry's number does not depend on which others are drawn."""
    entries, counts, target, std, bias = table
    B = obs.shape[0]
    G, E = entries.shape
    view = obs.reshape((B, -1))
    offsets = entry_offsets(stream, target.shape[0])
    chosen = np.empty((G, E), dtype=np.uint64)
    for g in range(G):
        for q in range(E):
            chosen[g, q] = offsets[entries[g, q]]
    hashes, normal = np.empty(E, dtype=np.uint64), np.empty(E)
    for b in range(start, stop):
        g = graph[b]
        normals_at(step_hashes[b], chosen[g], hashes, normal)
        for q in range(counts[g]):
            e = entries[g, q]
            view[b, target[e]] += bias[e] + std[e] * normal[q]


@register_perturbation
class MeasurementNoise(Perturbation):
    __doc__ = __doc__
    kind = "measurement_noise"
    stage = "sensing"
    Params = NoiseParams

    def __init__(self, params, scenario, stream: int, where: str):
        """The noise, at most |bias| + NORMAL_BOUND std, must stay below half the largest number of the
        observation dtype, so that every measurement of a true value below the other half is finite."""
        super().__init__(params, scenario, stream, where)
        dtype = scenario.info.observation_dtype
        limit = float(np.finfo(dtype).max) / 2
        for name in ("own", "neighbor", "leader"):
            std, bias = getattr(params, f"std_{name}"), getattr(params, f"bias_{name}")
            if abs(bias) + NORMAL_BOUND * std > limit:
                raise ScenarioError(f"{where}: measurement_noise.std_{name} = {std:g} and bias_{name} = {bias:g} add "
                                    f"up to |bias| + {NORMAL_BOUND:g} std = {abs(bias) + NORMAL_BOUND * std:.3g} to an "
                                    f"observation, more than half the largest {dtype} ({limit:.3g}): the "
                                    "observations would not be finite; lower them")

    def allocate(self, ctx) -> None:
        """The noisy entries of one env's (N, obs_dim) observations, agent-major (entry e = i W + j over the W
        noisy columns): flat index, std and bias; and per communication graph the entries that are measured
        in it (the leader block for pinned followers only, a neighbour slot's output for real slots only)."""
        p, obs_layout, buffer_layout = self.params, ctx.observation, ctx.layout
        sl, N, G = obs_layout.slices, ctx.agents, buffer_layout.G
        columns, std, bias, agent_gate = [], [], [], []
        for name, s, b in (("own", p.std_own, p.bias_own), ("leader", p.std_leader, p.bias_leader),
                           ("neighbor_output", p.std_neighbor, p.bias_neighbor)):
            if name not in sl or (s == 0.0 and b == 0.0):
                continue
            size = sl[name].stop - sl[name].start
            columns.append(np.arange(sl[name].start, sl[name].stop))
            std.append(np.full(size, s))
            bias.append(np.full(size, b))
            # per graph, which followers measure each column: (G, N, size)
            if name == "own":
                agent_gate.append(np.ones((G, N, size), dtype=bool))
            elif name == "leader":
                agent_gate.append(np.repeat(buffer_layout.pinned[..., None], size, axis=2))
            else:  # the real slots (G, N, D), each p columns wide
                agent_gate.append(np.repeat(buffer_layout.senders >= 0, size // buffer_layout.D, axis=2))
        cols = np.concatenate(columns) if columns else np.zeros(0, dtype=np.intp)
        target = (np.arange(N)[:, None] * obs_layout.dim + cols).ravel()
        std, bias = (np.tile(np.concatenate(v) if v else np.zeros(0), N) for v in (std, bias))
        measured = (np.concatenate(agent_gate, axis=2) if agent_gate else np.zeros((G, N, 0), dtype=bool)
                    ).reshape(G, -1)  # (G, N W)
        counts = measured.sum(axis=1)
        width = max(1, int(counts.max(initial=0)))
        entries = np.zeros((G, width), dtype=np.intp)
        for g, row in enumerate(measured):
            listed = np.flatnonzero(row)
            if listed.size:
                entries[g] = np.r_[listed, np.full(width - listed.size, listed[-1])]
        self._table = tuple(NoiseTable(entries, counts, target, std, bias))  # a plain tuple: faster to unbox
        self._noisy = bool(counts.any())  # whether any entry is measured with noise in some graph

    def sensing(self, ctx) -> None:
        if self._noisy:
            _add_noise(ctx.obs, ctx.step_hashes, ctx.link.graph, self.stream, self._table, ctx.envs.start,
                       ctx.envs.stop)
