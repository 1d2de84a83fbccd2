"""``switching_topology``: the communication graph switches among a list of graphs (channel stage).

Params:
  graphs       a list of graphs on the scenario's N followers, each ``{"edges": [[i, j, w_ij], ...],
               "pinning": [g_1, ..., g_N]}`` (an edge [i, j] has weight 1; without "pinning" no follower of
               that graph sees the leader; the pinning set may switch too), and ``"directed": true`` for a
               graph of one-way edges [j, i, w_ij] (j sends to i; beyond Assumption 2). A graph may be
               disconnected or unpinned alone; the union of all graphs (with the union of the pinnings) must let
               every follower be reached from the leader: along the directed edges when a graph is directed.
  mode         "periodic": graph floor(t / period_s) mod G, t = k dt the time of the observation after k
               steps; "markov": from the current graph g, after at least dwell_s seconds in it, the next step
               moves to graph h with probability transition[g][h]
  period_s     seconds per graph of the periodic mode (> 0), not necessarily a whole number of steps dt: a
               graph then lasts floor or ceil of period_s / dt steps (below dt some graphs are never seen)
  transition   G x G row-stochastic matrix of the Markov mode
  dwell_s      minimum time in a graph before the Markov chain may leave it (>= 0)
period_s belongs to the periodic mode, transition and dwell_s to the Markov mode: a parameter of the other
mode is an error, and so is a time of more than 2**63 - 1 steps.
Every episode starts in graph 0. Neighbour slots are padded to the largest degree of any graph, and
show the current graph's mask and weights.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp

from ftmas_env import graphs as graph_lib
from ftmas_env.engine.compiled import kernel
from ftmas_env.engine.draws import register_draw
from ftmas_env.engine.perturbations.base import Perturbation, plain, register_perturbation
from ftmas_env.engine.streams import entry_offset, uniform_at
from ftmas_env.errors import FTMASError, ScenarioError
from ftmas_env.validation import real_matrix, real_number

MODES = ("periodic", "markov")
MAX_STEP_COUNT = 2.0**63  # the first step count an int64 cannot hold


@dataclass(frozen=True)
class SwitchingParams:
    graphs: tuple = ()
    mode: str = "periodic"
    period_s: float = 1.0
    transition: tuple = ()
    dwell_s: float = 0.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise ScenarioError(f"switching_topology.mode must be one of {MODES}, got {self.mode!r}")
        if not isinstance(self.graphs, (list, tuple)) or len(self.graphs) < 1:
            raise ScenarioError("switching_topology.graphs must be a list of at least one graph "
                                "{edges, pinning}")
        object.__setattr__(self, "period_s", real_number(self.period_s, "switching_topology.period_s",
                                                         positive=True))
        object.__setattr__(self, "dwell_s", real_number(self.dwell_s, "switching_topology.dwell_s", minimum=0.0))
        if self.mode == "markov":
            G = len(self.graphs)
            P = real_matrix(self.transition, G)
            if P is None or np.any(P < 0) or not np.allclose(P.sum(axis=1), 1.0):
                raise ScenarioError(f"switching_topology.transition must be a {G} x {G} matrix of probabilities "
                                    f"(each >= 0, each row summing to 1), got {self.transition!r}")


def _check_step_counts(params: SwitchingParams, dt: float, where: str) -> None:
    """period_s and dwell_s must be fewer than MAX_STEP_COUNT steps of dt (the engine counts them in int64)."""
    for name in ("period_s", "dwell_s"):
        steps = getattr(params, name) / dt
        if steps >= MAX_STEP_COUNT:
            raise ScenarioError(f"{where}.params.{name} = {getattr(params, name):g} s is {steps:.3g} steps of dt = "
                                f"{dt:g} s, more than a step counter holds (2**63 - 1): give a shorter time")


def _topologies(params: SwitchingParams, n_agents: int, where: str) -> list[graph_lib.Topology]:
    out = []
    for g, item in enumerate(params.graphs):
        if not isinstance(item, Mapping) or set(item) - {"edges", "pinning", "directed"} or "edges" not in item:
            raise ScenarioError(f"{where}.params.graphs[{g}] must be {{'edges': [[i, j, w_ij], ...], "
                                f"'pinning': [g_1, ..., g_N], 'directed': false}}, got {plain(item)!r}")
        pinning, directed = item.get("pinning", [0.0] * n_agents), item.get("directed", False)
        if not isinstance(directed, bool):
            raise ScenarioError(f"{where}.params.graphs[{g}].directed must be true or false, got {plain(directed)!r}")
        try:
            W = graph_lib.edge_adjacency(n_agents, item["edges"], directed=directed)
            out.append(graph_lib.Topology(W, pinning, check_reachable=False, directed=directed))
        except FTMASError as exc:
            raise ScenarioError(f"{where}.params.graphs[{g}] (graphs must have the scenario's N = {n_agents} "
                                f"followers): {exc}") from None
        except (TypeError, ValueError):
            raise ScenarioError(f"{where}.params.graphs[{g}].edges must be a list of [i, j, w_ij] (or [i, j]: "
                                f"weight 1), got {plain(item['edges'])!r}") from None
    return out


@register_perturbation
class SwitchingTopology(Perturbation):
    __doc__ = __doc__
    kind = "switching_topology"
    stage = "channel"
    order = 0
    reads_state = False
    Params = SwitchingParams
    mode_field = "mode"
    mode_params = MappingProxyType({"period_s": ("periodic",), "transition": ("markov",), "dwell_s": ("markov",)})

    def __init__(self, params, scenario, stream: int, where: str):
        """The graphs must have the scenario's N followers, and every follower must be reachable from the leader
        in their union; period_s and dwell_s must fit a step counter."""
        super().__init__(params, scenario, stream, where)
        _check_step_counts(params, scenario.dt, where)
        self._graphs = tops = _topologies(params, scenario.n_agents, where)
        union = sum((t.adjacency for t in tops), sp.csr_array((scenario.n_agents,) * 2))
        pinned = np.any([t.pinning > 0 for t in tops], axis=0)
        directed = any(t.directed for t in tops)
        members = graph_lib.unreached_followers(union, pinned, directed)
        if members.size:
            along = " along the directed edges" if directed else ""
            raise ScenarioError(f"{where}: followers {members[:10].tolist()} cannot be reached from the leader{along} "
                                "in the union of the switching graphs: pin one of them in some graph or connect it")
        self._period_steps, self._whole_steps = _period_steps(params.period_s, scenario.dt)
        self._dwell_steps = int(np.ceil(params.dwell_s / scenario.dt - 1e-9))
        self._cumulative = np.cumsum(np.asarray(params.transition, dtype=float), axis=1) if params.mode == "markov" \
            else None

    def graphs(self) -> list[graph_lib.Topology]:
        return self._graphs

    def allocate(self, ctx) -> None:
        """The steps each env has spent in its current graph, and the draw of the mode
        (``ftmas_env.engine.draws``)."""
        self.since = np.zeros(ctx.batch, dtype=np.int64)  # steps in the current graph (link.graph)
        if self._cumulative is None:
            self.draw = (float(self._period_steps), int(self._whole_steps), len(self._graphs))
        else:
            self.draw = (int(self.stream), self._cumulative, max(self._dwell_steps, 1), self.since)

    def reset(self, ctx) -> None:
        self.since[ctx.env_ids] = 0


TOLERANCE = 1e-9  # relative: a step count this close to a whole number of periods has reached it


def _period_steps(period_s: float, dt: float) -> tuple[float, int]:
    """(period_s / dt, that ratio as an integer if it is within TOLERANCE of one, else 0)."""
    ratio = period_s / dt
    whole = round(ratio)
    return ratio, whole if whole >= 1 and abs(ratio - whole) <= TOLERANCE * ratio else 0


@kernel
def _periodic(steps, period_steps, whole_steps, n_graphs, current, start, stop):
    """current[b] = floor(k_b / period_steps) mod G = floor(t_k / period_s) mod G, k_b the steps taken (the
    observation is at t_k), for start <= b < stop: integer division by ``whole_steps`` when the period is a
    whole number of steps, else the quotient floored with a relative TOLERANCE at the boundaries."""
    for b in range(start, stop):
        if whole_steps > 0:
            index = steps[b] // whole_steps
        else:
            index = np.int64(np.floor(steps[b] / period_steps * (1.0 + TOLERANCE)))
        current[b] = index % n_graphs


@kernel
def _markov(step_hashes, stream, cumulative, min_dwell, current, since, start, stop):
    """After at least ``min_dwell`` steps in graph g, move to the graph h with cumulative[g, h - 1] <= u <
    cumulative[g, h] (u entry 0 of the stream); since[b] counts the steps in the current graph; for
    start <= b < stop."""
    G, offset = cumulative.shape[0], entry_offset(stream, 0)
    for b in range(start, stop):
        since[b] += 1
        if since[b] < min_dwell:
            continue
        u = uniform_at(step_hashes[b], offset)
        g = current[b]
        nxt = 0
        for h in range(G):
            nxt += u >= cumulative[g, h]
        nxt = min(nxt, G - 1)
        if nxt != g:
            current[b] = nxt
            since[b] = 0


def _draw_periodic(draw, step_hashes, link, start, stop):
    """The draw of the periodic mode, ``(period_steps, whole_steps, n_graphs)``."""
    period_steps, whole_steps, n_graphs = draw
    graph, _, _, _, step = link  # Link
    _periodic(step, period_steps, whole_steps, n_graphs, graph, start, stop)


def _draw_markov(draw, step_hashes, link, start, stop):
    """The draw of the Markov mode, ``(stream, cumulative, min_dwell, since)``."""
    stream, cumulative, min_dwell, since = draw
    graph, _, _, _, _ = link  # Link
    _markov(step_hashes, stream, cumulative, min_dwell, graph, since, start, stop)


register_draw((0.0, 0, 0), _draw_periodic)
register_draw((0, np.zeros((1, 1)), 0, np.zeros(1, dtype=np.int64)), _draw_markov)
