"""Finite-time boundedness spec (Definition 2), the per-agent reward and the FTB termination.

With e_i = x_i - x_0 and the stacked quadratic V(t) = e^T (I_N (x) R) e = sum_i e_i^T R e_i:

    FTB w.r.t. (c1, c2, T, R, delta):  V(0) <= c1 and sum_i w_i(0)^T w_i(0) <= delta
                                       ==>  V(t) < c2  for all t in [0, T].

Reward of follower i for a step of length dt (units: seconds of normalized cost):

    r_i = -dt * ( N e_i^T R e_i / c2  +  effort_weight * ||u_i / u_max||^2 )

(N e_i^T R e_i / c2 = 1 when every agent uses exactly its share of the bound). The episode terminates
when V reaches c2 at a time t <= T; each agent then also receives ``-penalty(t)``, by default
1 + (horizon - t)(1 + effort_weight): the most the rest of the episode could have cost inside the bound,
so that staying inside longer always pays, even for a policy that fails in the end. The episode is
truncated at the horizon (n_steps). ``Score`` computes all of it for a batch: the last stage of a step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftmas_env.engine.compiled import inline, kernel
from ftmas_env.errors import ModelError, ScenarioError
from ftmas_env.systems import as_matrix
from ftmas_env.validation import real_number


@dataclass(frozen=True, eq=False)
class FTBSpec:
    """FTB bounds: c1 < c2 (on e^T (I (x) R) e), horizon T (s), weight R (n, n) > 0, delta (on w^T w)."""

    c1: float
    c2: float
    T: float
    R: np.ndarray
    delta: float

    def __post_init__(self):
        for name in ("c1", "c2", "T"):
            object.__setattr__(self, name, real_number(getattr(self, name), f"ftb.{name}", positive=True))
        object.__setattr__(self, "delta", real_number(self.delta, "ftb.delta", minimum=0.0))
        try:
            R = np.array(as_matrix(self.R, "ftb.R"))
        except ModelError as exc:
            raise ScenarioError(str(exc)) from None
        if R.ndim != 2 or R.shape[0] != R.shape[1]:
            raise ScenarioError(f"ftb.R must be square (n, n), got shape {R.shape}")
        if not np.allclose(R, R.T) or np.linalg.eigvalsh((R + R.T) / 2)[0] <= 0:
            raise ScenarioError("ftb.R must be symmetric positive definite")
        if not self.c1 < self.c2:
            raise ScenarioError(f"FTB bounds need 0 < c1 < c2, got c1={self.c1}, c2={self.c2}: raise ftb.c2")
        R.setflags(write=False)
        object.__setattr__(self, "R", R)

    def quadratic(self, e: np.ndarray) -> np.ndarray:
        """e_i^T R e_i for e (..., n) -> (...)."""
        return np.einsum("...i,ij,...j->...", e, self.R, e)

    def to_dict(self) -> dict:
        return {"c1": self.c1, "c2": self.c2, "T": self.T, "R": self.R.tolist(), "delta": self.delta}


@dataclass(frozen=True)
class RewardWeights:
    """effort_weight rho on ||u/u_max||^2; the penalty each agent pays on an FTB termination at time t.

    ``violation_penalty=None`` (default): 1 + (horizon - t)(1 + rho), the cost the rest of the episode
    could have had at the bound (the mean agent cost rate there is at most 1 + rho), plus 1; a number
    gives a constant penalty instead.
    """

    effort_weight: float = 0.01
    violation_penalty: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "effort_weight", real_number(self.effort_weight, "reward.effort_weight",
                                                              minimum=0.0))
        if self.violation_penalty is not None:
            object.__setattr__(self, "violation_penalty", real_number(
                self.violation_penalty, "reward.violation_penalty", minimum=0.0))

    def penalty(self, horizon: float, t):
        """Penalty per agent for a violation at time(s) t (s)."""
        if self.violation_penalty is not None:
            return np.full_like(np.asarray(t, dtype=float), float(self.violation_penalty))
        return 1.0 + (horizon - np.asarray(t, dtype=float)) * (1.0 + self.effort_weight)


@inline
def agent_score(e, u, R, weighted, cost_scale, effort_scale):
    """(e_i^T R e_i, r_i before any penalty) of one follower from its error e (n,) and input u (m,) = u_i / u_max;
    ``weighted`` False: R = I (e_i^T e_i); the scales are -dt N / c2 and -dt effort_weight."""
    cost = np.dot(np.dot(e, R), e) if weighted else np.dot(e, e)
    return cost, cost * cost_scale + np.dot(u, u) * effort_scale


@kernel
def _score_agents(e, u, R, weighted, cost_scale, effort_scale, cost, reward):
    """cost[b, i], reward[b, i] = ``agent_score`` of e[b, i] (B, N, n) and u[b, i] (B, N, m)."""
    for b in range(e.shape[0]):
        for i in range(e.shape[1]):
            cost[b, i], reward[b, i] = agent_score(e[b, i], u[b, i], R, weighted, cost_scale, effort_scale)


class Score:
    """The score stage of a step for a scenario: from e (B, N, n) = x_i - x_0, u (B, N, m) = u_i / u_max, the
    steps k (B,) and times t (B,) after the step, the reward r_i (B, N), V (B,), terminated (B,) (V >= c2 at a
    step k <= T / dt) and truncated (B,) (k >= n_steps, unless terminated), as the module docstring says.
    Each follower's part is ``agent_score`` (which the engine's fused step calls too), the rest ``finish``."""

    def __init__(self, scenario):
        sc, n = scenario, scenario.agent.n
        self.T_steps = int(np.floor(sc.ftb.T / sc.dt + 1e-9))
        #: (R, weighted, -dt N / c2, -dt effort_weight): the arguments of ``agent_score`` after e and u
        weighted = not np.array_equal(sc.ftb.R, np.eye(n))  # skip the product for R = I
        self.weights = (np.ascontiguousarray(sc.ftb.R, dtype=np.float64), weighted,
                        -sc.dt * sc.n_agents / sc.ftb.c2, -sc.dt * sc.reward.effort_weight)
        self._check_T = self.T_steps < sc.n_steps  # FTB only constrains steps k <= T / dt
        self._c2, self._n_steps = sc.ftb.c2, sc.n_steps
        self._penalty, self._horizon = sc.reward.penalty, sc.horizon

    def __call__(self, e: np.ndarray, u: np.ndarray, k: np.ndarray, t: np.ndarray):
        """(reward (B, N), V (B,), terminated (B,), truncated (B,))."""
        cost, reward = np.empty(e.shape[:2]), np.empty(e.shape[:2])
        _score_agents(np.ascontiguousarray(e), np.ascontiguousarray(u), *self.weights, cost, reward)
        return self.finish(cost, reward, k, t)

    def finish(self, cost: np.ndarray, reward: np.ndarray, k: np.ndarray, t: np.ndarray):
        """From each follower's cost and reward (B, N): (reward with the penalty of a termination, V,
        terminated, truncated)."""
        V = cost.sum(axis=1)
        terminated = V >= self._c2
        if self._check_T:
            terminated &= k <= self.T_steps
        truncated = k >= self._n_steps
        if np.count_nonzero(terminated):
            truncated &= ~terminated
            reward[terminated] -= self._penalty(self._horizon, t[terminated])[:, None]
        return reward, V, terminated, truncated
