"""High-order family: chains of integrators (UAV-like position/velocity/acceleration/jerk agents).

x_i = [position, velocity, acceleration(, jerk)] of order n, u_i the highest derivative:
A = shift matrix (all eigenvalues 0, a Jordan block: open-loop unstable), B = e_n, C = e_1^T (position),
F = 0.5 e_n (a matched gust, w_i = [sin(0.5 t + phi_i), cos(0.5 t + phi_i)]), leader input
u_0 = theta0 . [sin t, cos t], theta0 = [0.5, 0.5]. Doing nothing lets the tracking error grow
polynomially, so the zero policy violates the FTB bound well within T.

Registered ids (``n_agents`` and ``graph`` of chain3-v0 and chain4-v0 are factory parameters, e.g.
``get_scenario("chain3-v0", n_agents=12, graph="cycle")``; c1, c2 and delta = N follow from N):
  chain3-pinned-v0  chain3-v0 with every follower pinned: six decoupled tracking problems (the first rung
                    of the learning ladder, docs/LEARNING.md).
  chain3-v0   third order, n_agents = 6 followers on a graph = "path" (or "cycle"), follower 0 pinned.
  chain4-v0   fourth order, n_agents = 8 followers on a graph = "cycle" (or "path"), followers 0 and
              N // 2 pinned.
  chain3-rl-v0, chain4-rl-v0   chain3-v0 and chain4-v0 with a decision every RL_CONTROL_PERIOD = 10 engine steps
              (``control_period``: a digital controller at 10 Hz; the plant still steps exactly at dt = 0.01 s
              and the FTB bound is checked at every engine step): 200 decisions an episode, for reinforcement
              learning. The scripted controllers are continuous-time designs and lose the bound when sampled this
              slowly; the oracle keeps it.
Both graphs have maximum degree 2 (for N >= 3), so a variant keeps the observation layout of its default.
"""

from __future__ import annotations

import numpy as np

from ftmas_env import graphs
from ftmas_env.errors import OptionError, ScenarioError, suggest
from ftmas_env.registry import register_scenario
from ftmas_env.rewards import FTBSpec
from ftmas_env.scenario import BYTES_PER_AGENT_MIN, InformationModel, InitialDistribution, Scenario
from ftmas_env.systems import AgentModel, Leader
from ftmas_env.validation import check_memory, integer

CHAIN_GRAPHS = {"path": graphs.path, "cycle": graphs.cycle}


def chain_agent(order: int, gust: float = 0.5, gust_frequency: float = 0.5) -> AgentModel:
    """Integrator chain of the given order (n = order, m = 1, p = 1, r = 2)."""
    if order < 1:
        raise OptionError(f"order must be >= 1, got {order}")
    A = np.eye(order, k=1)
    B = np.eye(order)[:, -1:]
    F = np.zeros((order, 2))
    F[-1, 0] = gust
    Phi = [[0.0, gust_frequency], [-gust_frequency, 0.0]]
    return AgentModel(A=A, B=B, C=np.eye(order)[:1], F=F, Phi=Phi)


def chain_scenario(scenario_id: str, order: int, topology: graphs.Topology, *, dt: float = 0.01,
                   horizon: float = 20.0, c2_factor: float = 100.0, halfwidth: float = 0.5,
                   description: str = "") -> Scenario:
    """A chain-of-integrators scenario on any topology; c2 = c2_factor * c1."""
    agent = chain_agent(order)
    init = InitialDistribution(leader_halfwidth=halfwidth, follower_halfwidth=halfwidth,
                               w0=(0.0, 1.0), w_spread=0.0)
    N = topology.n_agents
    c1 = N * init.max_error_quadratic(np.eye(order))
    return Scenario(
        id=scenario_id, description=description or __doc__.splitlines()[0],
        agent=agent, leader=Leader.sinusoid([0.5, 0.5]), topology=topology,
        ftb=FTBSpec(c1=c1, c2=c2_factor * c1, T=horizon, R=np.eye(order), delta=float(N)),
        dt=dt, horizon=horizon, u_max=20.0,
        info=InformationModel(own="state", leader="state", measure_disturbance=True, message_size=order),
        init=init,
    )


@register_scenario("chain3-pinned-v0")
def chain3_pinned_v0() -> Scenario:
    """Third-order integrator chains, 6 followers on a path, every follower sees the leader."""
    return chain_scenario("chain3-pinned-v0", 3, graphs.path(6, pinned=tuple(range(6))),
                          description=chain3_pinned_v0.__doc__)


def _check_chain_graph(n_agents, graph: str) -> int:
    """n_agents as an int, refused unless ``graph`` is "path" or "cycle" and n_agents >= 2 (>= 3 on a cycle)."""
    n_agents = integer(n_agents, "n_agents", minimum=2)
    if not isinstance(graph, str) or graph not in CHAIN_GRAPHS:
        raise ScenarioError(f"graph must be one of {', '.join(map(repr, CHAIN_GRAPHS))}, got {graph!r}"
                            f"{suggest(graph, CHAIN_GRAPHS)}")
    if graph == "cycle" and n_agents < 3:
        raise ScenarioError(f"n_agents = {n_agents} is too few for graph='cycle' (a cycle needs 3 followers): "
                            "raise n_agents or use graph='path'")
    check_memory(n_agents * BYTES_PER_AGENT_MIN, f"a scenario of n_agents = {n_agents}", "use fewer followers")
    return n_agents


@register_scenario("chain3-v0")
def chain3_v0(n_agents: int = 6, graph: str = "path") -> Scenario:
    """Third-order integrator chains, n_agents followers on a path or a cycle, only follower 0 pinned."""
    N = _check_chain_graph(n_agents, graph)
    return chain_scenario("chain3-v0", 3, CHAIN_GRAPHS[graph](N, pinned=(0,)), description=(
        f"Third-order integrator chains, {N} followers on a {graph}, only follower 0 sees the leader."))


@register_scenario("chain4-v0")
def chain4_v0(n_agents: int = 8, graph: str = "cycle") -> Scenario:
    """Fourth-order integrator chains, n_agents followers on a cycle or a path, followers 0 and N // 2 pinned."""
    N = _check_chain_graph(n_agents, graph)
    return chain_scenario("chain4-v0", 4, CHAIN_GRAPHS[graph](N, pinned=(0, N // 2)), description=(
        f"Fourth-order integrator chains, {N} followers on a {graph}, followers 0 and {N // 2} see the leader."))


#: the engine steps of dt = 0.01 s between two decisions of the RL variants (0.1 s)
RL_CONTROL_PERIOD = 10


@register_scenario("chain3-rl-v0")
def chain3_rl_v0(n_agents: int = 6, graph: str = "path") -> Scenario:
    """chain3-v0 with a decision every 0.1 s (control_period = 10 engine steps of 0.01 s)."""
    sc = chain3_v0(n_agents, graph)
    return sc.replace(id="chain3-rl-v0", control_period=RL_CONTROL_PERIOD,
                      description=f"{sc.description} A decision every {RL_CONTROL_PERIOD} engine steps (0.1 s).")


@register_scenario("chain4-rl-v0")
def chain4_rl_v0(n_agents: int = 8, graph: str = "cycle") -> Scenario:
    """chain4-v0 with a decision every 0.1 s (control_period = 10 engine steps of 0.01 s)."""
    sc = chain4_v0(n_agents, graph)
    return sc.replace(id="chain4-rl-v0", control_period=RL_CONTROL_PERIOD,
                      description=f"{sc.description} A decision every {RL_CONTROL_PERIOD} engine steps (0.1 s).")
