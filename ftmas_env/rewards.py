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
        """Penalty per agent for a violation at time(s) t (s): ``violation_penalty`` of each t."""
        t = np.asarray(t, dtype=float)
        out = np.empty(t.shape)
        _penalties(t.ravel(), horizon, *self.penalty_terms, out.reshape(-1))
        return out

    @property
    def penalty_terms(self) -> tuple[float, float]:
        """(1 + effort_weight, the constant penalty or NaN): the arguments of ``violation_penalty`` after t and
        the horizon."""
        constant = np.nan if self.violation_penalty is None else float(self.violation_penalty)
        return 1.0 + self.effort_weight, constant


@inline
def violation_penalty(t, horizon, rate, constant):
    """The penalty each agent pays for a violation at time t (s): ``constant``, or where it is NaN
    1 + (horizon - t) rate with rate = 1 + effort_weight (``RewardWeights``)."""
    return constant if constant == constant else 1.0 + (horizon - t) * rate


@kernel
def _penalties(t, horizon, rate, constant, out):
    for j in range(t.shape[0]):
        out[j] = violation_penalty(t[j], horizon, rate, constant)


@inline
def agent_score(e, u, R, weighted, cost_scale, effort_scale):
    """(e_i^T R e_i, r_i before any penalty) of one follower from its error e (n,) and input u (m,) = u_i / u_max;
    ``weighted`` False: R = I (e_i^T e_i); the scales are -dt N / c2 and -dt effort_weight."""
    cost = np.dot(np.dot(e, R), e) if weighted else np.dot(e, e)
    return cost, cost * cost_scale + np.dot(u, u) * effort_scale


@inline
def _block_sum(a, lo, n):
    """a[lo] + ... + a[lo + n - 1] for n <= 128, as numpy adds such a block: one by one below 8 entries, else in 8
    partial sums combined as a tree, the rest one by one."""
    if n < 8:
        total = 0.0
        for j in range(n):
            total += a[lo + j]
        return total
    partial = np.empty(8)
    for j in range(8):
        partial[j] = a[lo + j]
    j = 8
    while j < n - n % 8:
        for c in range(8):
            partial[c] += a[lo + j + c]
        j += 8
    total = ((partial[0] + partial[1]) + (partial[2] + partial[3])) + ((partial[4] + partial[5]) +
                                                                       (partial[6] + partial[7]))
    while j < n:
        total += a[lo + j]
        j += 1
    return total


@inline
def pairwise_sum(a, lo, n):
    """a[lo] + ... + a[lo + n - 1] (a contiguous 1-D) as numpy's ``sum`` adds a contiguous row, so that V gets
    numpy's bits: blocks of up to 128 entries (``_block_sum``), and beyond, the sum of the two halves (the first
    a multiple of 8 long), here walked with an explicit stack (numba's disk cache cannot hold a recursive
    kernel)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    starts, sizes = np.empty(64, dtype=np.int64), np.empty(64, dtype=np.int64)
    states, lefts = np.zeros(64, dtype=np.int64), np.empty(64)  # state 0: new, 1: left half pending, 2: right
    starts[0], sizes[0], top, value = lo, n, 0, 0.0
    while top >= 0:
        half = sizes[top] // 2
        half -= half % 8
        if states[top] == 0 and sizes[top] <= 128:
            value = _block_sum(a, starts[top], sizes[top])
            top -= 1
        elif states[top] == 0:
            states[top] = 1
            starts[top + 1], sizes[top + 1], states[top + 1] = starts[top], half, 0
            top += 1
        elif states[top] == 1:
            lefts[top], states[top] = value, 2
            starts[top + 1], sizes[top + 1], states[top + 1] = starts[top] + half, sizes[top] - half, 0
            top += 1
        else:
            value = lefts[top] + value
            top -= 1
    return value


@inline
def env_score(cost, reward, k, t, ending):
    """(V, terminated, truncated) of one env from its followers' costs (N,) after the step k (a float count) at
    time t; on a termination every agent's reward (N,) pays the penalty, in place. ``ending``: the fields of
    ``Score.ending``."""
    c2, check_T, T_steps, n_steps, horizon, rate, constant = ending
    V = pairwise_sum(cost, 0, cost.shape[0])
    terminated = V >= c2 and (not check_T or k <= T_steps)
    truncated = k >= n_steps and not terminated
    if terminated:
        penalty = violation_penalty(t, horizon, rate, constant)
        for i in range(reward.shape[0]):
            reward[i] -= penalty
    return V, terminated, truncated


@kernel
def _score(e, u, k, t, weights, ending, cost, reward, V, terminated, truncated):
    """``Score`` for every env: cost, reward (B, N), V, terminated, truncated (B,) written."""
    R, weighted, cost_scale, effort_scale = weights
    for b in range(e.shape[0]):
        for i in range(e.shape[1]):
            cost[b, i], reward[b, i] = agent_score(e[b, i], u[b, i], R, weighted, cost_scale, effort_scale)
        V[b], terminated[b], truncated[b] = env_score(cost[b], reward[b], k[b], t[b], ending)


class Score:
    """The score stage of a step for a scenario: from e (B, N, n) = x_i - x_0, u (B, N, m) = u_i / u_max, the
    steps k (B,) and times t (B,) after the step, the reward r_i (B, N), V (B,), terminated (B,) (V >= c2 at a
    step k <= T / dt) and truncated (B,) (k >= n_steps, unless terminated), as the module docstring says.
    Each follower's part is ``agent_score``, each env's ``env_score`` (which the engine's fused step calls too).
    """

    def __init__(self, scenario):
        sc, n = scenario, scenario.agent.n
        T_steps = int(np.floor(sc.ftb.T / sc.dt + 1e-9))
        #: (R, weighted, -dt N / c2, -dt effort_weight): the arguments of ``agent_score`` after e and u
        weighted = not np.array_equal(sc.ftb.R, np.eye(n))  # skip the product for R = I
        self.weights = (np.ascontiguousarray(sc.ftb.R, dtype=np.float64), weighted,
                        -sc.dt * sc.n_agents / sc.ftb.c2, -sc.dt * sc.reward.effort_weight)
        #: (c2, whether FTB ends before the horizon, T / dt, n_steps, horizon, *penalty_terms): the last argument
        #: of ``env_score`` (FTB only constrains steps k <= T / dt)
        self.ending = (float(sc.ftb.c2), T_steps < sc.n_steps, T_steps, sc.n_steps, float(sc.horizon),
                       *sc.reward.penalty_terms)

    def __call__(self, e: np.ndarray, u: np.ndarray, k: np.ndarray, t: np.ndarray):
        """(reward (B, N), V (B,), terminated (B,), truncated (B,))."""
        B, N = e.shape[:2]
        cost, reward, V = np.empty((B, N)), np.empty((B, N)), np.empty(B)
        terminated, truncated = np.empty(B, dtype=bool), np.empty(B, dtype=bool)
        _score(np.ascontiguousarray(e), np.ascontiguousarray(u), k, t, self.weights, self.ending, cost, reward, V,
               terminated, truncated)
        return reward, V, terminated, truncated
