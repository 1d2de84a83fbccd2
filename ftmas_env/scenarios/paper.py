"""Section 4 of Xu et al. (Symmetry 2025, 17, 2061) with its minus signs restored (data/paper_section4.json).

N = 4 followers, n = 4, m = 1, p = 2, r = 2 (w_i = [sin t, cos t] from Phi, w_i(0) = [0, 1]); the
leader input is u_0 = theta0 . [sin t, cos t] with theta0 = [1, 1]; graph the cycle 1-2-4-3-1 with
unit weights. R = I; x_0(0), x_i(0) ~ U(-1, 1)^4, so c1 = 4 * 16 = 64 covers every initial error
and delta = 4 = sum_i |w_i(0)|^2.

Registered ids:
  paper-v0              the paper exactly: D = I (every follower sees the leader), dt = 1e-3 s, 100 s.
  paper-distributed-v0  only follower 1 pinned (g = [1, 0, 0, 0]): the distributed observer matters.
  paper-matched-v0      F replaced by its matched part B (B^T B)^{-1} B^T F (see ``matched_F``).
  paper-rl-v0           paper-v0 with dt = 0.05 s and a 20 s horizon, for reinforcement learning.

Pitfall (docs/MODEL.md section 8.1): in paper-v0 the disturbance on x2 is unmatched (B[1] = 0, F[1] = 1.1),
so no controller brings max |x_ij - x_0j| below 0.1; the x2 error stays near 0.49. The paper's
"< 0.1 after 89.39 s" is not reproducible as printed; FTB (boundedness) is what holds.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

import numpy as np

from ftmas_env import graphs
from ftmas_env.registry import register_scenario
from ftmas_env.rewards import FTBSpec
from ftmas_env.scenario import InformationModel, InitialDistribution, Scenario
from ftmas_env.systems import AgentModel, Leader


@lru_cache(maxsize=1)
def paper_data() -> dict:
    """The Section 4 example as restored in data/paper_section4.json (row-major nested lists)."""
    return json.loads(resources.files("ftmas_env.scenarios").joinpath("data/paper_section4.json").read_text())


def matched_F(B: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Least-squares projection of F onto range(B): B (B^T B)^{-1} B^T F (the matched part of F)."""
    return B @ np.linalg.solve(B.T @ B, B.T @ F)


def paper_agent(matched: bool = False) -> AgentModel:
    d = paper_data()
    B, F = np.array(d["B"]), np.array(d["F"])
    return AgentModel(A=d["A"], B=B, C=d["C"], F=matched_F(B, F) if matched else F, Phi=d["Phi"])


def paper_leader() -> Leader:
    d = paper_data()
    exo = d["leader_exosystem"]
    return Leader(S=exo["S"], v0=exo["v0"], gamma_map=np.eye(2)[None], theta0=d["theta0"])


def paper_topology(pinning=None) -> graphs.Topology:
    d = paper_data()
    L = np.array(d["laplacian"], dtype=float)
    g = d["pinning"] if pinning is None else pinning
    # The cycle 1-2-4-3-1 drawn as a square.
    pos = np.array([[0.0, 1.0], [1.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
    return graphs.Topology(np.diag(np.diag(L)) - L, np.asarray(g, dtype=float), pos)


def paper_scenario(scenario_id: str = "paper-v0", *, matched: bool = False, pinning=None,
                   dt: float = 1e-3, horizon: float = 100.0, c2: float = 200.0,
                   description: str = "") -> Scenario:
    """The Section 4 example as a Scenario; keyword arguments give the registered variants."""
    d = paper_data()
    agent = paper_agent(matched)
    N = d["N"]
    init = InitialDistribution(leader_halfwidth=1.0, follower_halfwidth=1.0, w0=tuple(d["w0"]))
    c1 = N * init.max_error_quadratic(np.eye(agent.n))
    return Scenario(
        id=scenario_id, description=description or __doc__.splitlines()[0],
        agent=agent, leader=paper_leader(), topology=paper_topology(pinning),
        ftb=FTBSpec(c1=c1, c2=c2, T=horizon, R=np.eye(agent.n), delta=N * float(np.dot(d["w0"], d["w0"]))),
        dt=dt, horizon=horizon, u_max=20.0,
        info=InformationModel(own="state", leader="state", measure_disturbance=True, message_size=agent.n),
        init=init,
    )


@register_scenario("paper-v0")
def paper_v0() -> Scenario:
    """Section 4 exactly: every follower pinned (D = I), dt = 1e-3 s, horizon 100 s."""
    return paper_scenario("paper-v0", description=paper_v0.__doc__)


@register_scenario("paper-distributed-v0")
def paper_distributed_v0() -> Scenario:
    """Section 4 agents with only follower 1 pinned, so followers 2-4 rely on the distributed observer."""
    return paper_scenario("paper-distributed-v0", pinning=[1.0, 0.0, 0.0, 0.0],
                          description=paper_distributed_v0.__doc__)


@register_scenario("paper-matched-v0")
def paper_matched_v0() -> Scenario:
    """Section 4 with the disturbance made matched: F -> B (B^T B)^{-1} B^T F = 0.12 B.

    The printed F has a component outside range(B) (1.1 on x2, where B[1] = 0) that no input can
    cancel, so the paper's tracking claim cannot hold. Keeping only the least-squares projection of
    F onto range(B) removes exactly that unmatched part: the sliding-mode controller can then reject
    the whole disturbance and e_i -> 0 becomes possible, which is what this variant tests.
    """
    return paper_scenario("paper-matched-v0", matched=True, description=paper_matched_v0.__doc__)


@register_scenario("paper-rl-v0")
def paper_rl_v0() -> Scenario:
    """Section 4 for reinforcement learning: dt = 0.05 s (400 steps over a 20 s horizon)."""
    return paper_scenario("paper-rl-v0", dt=0.05, horizon=20.0, description=paper_rl_v0.__doc__)
