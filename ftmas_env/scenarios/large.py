"""Large-N generators on sparse graphs (N up to 10,000 and beyond).

Registered ids (``n_agents`` and ``seed`` are factory parameters: ``get_scenario(id, n_agents=10_000)``):
  paper-large-v0   Section 4 agents on a k-nearest-neighbour geometric graph (k = 4), one follower
                   in 20 pinned; dt = 0.01 s, horizon 10 s.
  chain3-large-v0  third-order chains on a square-ish grid, one follower in 25 pinned; dt = 0.01 s, 10 s.
"""

from __future__ import annotations

import numpy as np

from ftmas_env import graphs
from ftmas_env.registry import register_scenario
from ftmas_env.scenario import Scenario
from ftmas_env.scenarios.integrator_chain import chain_scenario
from ftmas_env.scenarios.paper import paper_scenario
from ftmas_env.validation import check_memory, integer

GRAPH_BYTES_PER_AGENT = 4096  # measured peak of building a k = 4 graph and its scenario, with margin


def _check_size(n_agents) -> int:
    """n_agents as an int, refused before any graph is built if it is not a size >= 2 that fits in memory."""
    n_agents = integer(n_agents, "n_agents", minimum=2)
    check_memory(n_agents * GRAPH_BYTES_PER_AGENT, f"a graph of n_agents = {n_agents}", "use fewer followers")
    return n_agents


def _grid_shape(n_agents: int) -> tuple[int, int]:
    rows = int(np.floor(np.sqrt(n_agents)))
    while n_agents % rows:
        rows -= 1
    return rows, n_agents // rows


@register_scenario("paper-large-v0")
def paper_large_v0(n_agents: int = 100, seed: int = 0) -> Scenario:
    """Section 4 agents on a connected 4-nearest-neighbour geometric graph, every 20th follower pinned."""
    n_agents = _check_size(n_agents)
    seed = integer(seed, "seed", minimum=0)
    topo = graphs.knn_geometric(n_agents, k=min(4, n_agents - 1), seed=seed, pinned=np.arange(0, n_agents, 20))
    base = paper_scenario("paper-large-v0", dt=0.01, horizon=10.0, description=paper_large_v0.__doc__)
    c1 = n_agents * base.init.max_error_quadratic(base.ftb.R)
    return base.replace(topology=topo, c1=c1, c2=c1 * base.ftb.c2 / base.ftb.c1,
                        delta=n_agents * base.ftb.delta / base.n_agents)


@register_scenario("chain3-large-v0")
def chain3_large_v0(n_agents: int = 100) -> Scenario:
    """Third-order chains on a rows x cols grid (rows * cols = n_agents), every 25th follower pinned."""
    n_agents = _check_size(n_agents)
    rows, cols = _grid_shape(n_agents)
    topo = graphs.grid(rows, cols, pinned=np.arange(0, n_agents, 25))
    return chain_scenario("chain3-large-v0", 3, topo, horizon=10.0, description=chain3_large_v0.__doc__)
