"""The Policy protocol shared by every controller, and a batched rollout that measures it.

A policy maps batched local observations (B, N, obs_dim) to batched actions (B, N, m + k); its
per-agent internal state lives in arrays. A centralized policy (the oracle) declares
``uses_global_state = True`` and then also receives the global state (B, state_dim) of
``BatchedFTMAS.state``. A policy that estimates the leader state exposes it as ``estimate``
(B, N, n) so that its observer settling time can be measured.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ftmas_env.core import BatchedFTMAS
from ftmas_env.metrics import episode_metrics
from ftmas_env.registry import get_scenario
from ftmas_env.scenario import Scenario


@runtime_checkable
class Policy(Protocol):
    """``reset(seed)`` before an episode; ``act(obs)`` each step, all agents and envs in one call."""

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, obs: np.ndarray, state: np.ndarray | None = None) -> np.ndarray: ...


@dataclass
class Rollout:
    """Traces of a batched episode, recorded every ``record_every`` steps, and per-env metrics.

    times (K,), x (K, B, N, n), x0 (K, B, n), estimate (K, B, N, n) or None, u (K, B, N, m), V (K, B).
    Entries after an env's end are NaN.
    """

    scenario: Scenario
    times: np.ndarray
    x: np.ndarray
    x0: np.ndarray
    u: np.ndarray
    V: np.ndarray
    estimate: np.ndarray | None
    metrics: list[dict] = field(default_factory=list)


def rollout(scenario, policy: Policy, seeds, record_every: int = 1, initial: dict | None = None,
            n_steps: int | None = None) -> Rollout:
    """Run ``policy`` on ``len(seeds)`` copies of ``scenario`` (env b reset with seeds[b]) to the horizon.

    Each env stops at its own termination; metrics use every step, the returned traces every
    ``record_every``-th. ``initial`` sets initial conditions as in ``BatchedFTMAS.reset``.
    """
    sc = get_scenario(scenario)
    seeds = list(np.atleast_1d(seeds))
    B = len(seeds)
    core = BatchedFTMAS(sc, batch_size=B)
    for b, seed in enumerate(seeds):
        core.reset(np.random.default_rng(int(seed)), env_ids=[b], initial=initial)
    policy.reset(int(seeds[0]) if B == 1 else int(np.random.default_rng(seeds).integers(2**31)))
    K = sc.n_steps if n_steps is None else int(n_steps)
    N, n, m = sc.n_agents, sc.agent.n, sc.agent.m
    times = (np.arange(K) + 1) * sc.dt
    err_inf = np.full((K, B), np.nan)
    V = np.full((K, B), np.nan)
    reward = np.full((K, B), np.nan)
    u_all = np.full((K, B, N, m), np.nan)
    has_est = hasattr(policy, "estimate")  # a policy that estimates x_0 reports it (B, N, n)
    est_inf = np.full((K, B), np.nan) if has_est else None
    rec = np.arange(record_every - 1, K, record_every)
    xs = np.full((len(rec), B, N, n), np.nan)
    x0s = np.full((len(rec), B, n), np.nan)
    ests = np.full((len(rec), B, N, n), np.nan) if has_est else None
    end = np.full(B, K, dtype=np.int64)  # steps taken by each env
    alive = np.ones(B, dtype=bool)
    global_state = getattr(policy, "uses_global_state", False)
    # Per-step errors are buffered for a chunk of steps and reduced to max-norms chunk by chunk.
    C = int(max(1, min(K, 2**18 // (B * N * n))))
    e_buf = np.empty((C, B, N, n))
    est_buf = np.empty((C, B, N, n)) if has_est else None
    r_buf = np.empty((C, B, N))
    x0_hist = np.empty((C, B, n)) if has_est else None

    def flush(k_end: int, count: int) -> None:
        span = slice(k_end - count, k_end)
        err_inf[span] = np.abs(e_buf[:count]).reshape(count, B, -1).max(axis=-1)
        reward[span] = r_buf[:count].sum(axis=-1)
        if has_est:
            x0 = x0_hist[:count, :, None, :]
            est_inf[span] = np.abs(est_buf[:count] - x0).reshape(count, B, -1).max(axis=-1)

    obs = core.observe()
    j = c = 0
    for k in range(K):
        actions = policy.act(obs, core.state() if global_state else None)
        obs, r, term, _, info = core.step(actions)
        e_buf[c] = info["error"]
        r_buf[c] = r
        if has_est:
            est_buf[c] = policy.estimate
            x0_hist[c] = core.x0
        V[k] = info["ftb_value"]
        u_all[k] = info["u"]
        c += 1
        if c == C:
            flush(k + 1, c)
            c = 0
        if j < len(rec) and rec[j] == k:
            xs[j], x0s[j] = core.x, core.x0
            if has_est:
                ests[j] = policy.estimate
            j += 1
        if np.count_nonzero(term) and np.count_nonzero(term & alive):
            newly = term & alive
            end[newly] = k + 1
            alive &= ~newly
            if not alive.any():
                break
    if c:
        flush(k + 1, c)
    # Entries after an env's end are NaN.
    for b in np.flatnonzero(end < K):
        after = slice(end[b], None)
        for arr in (err_inf, V, reward, u_all) + ((est_inf,) if has_est else ()):
            arr[after, b] = np.nan
        gone = rec >= end[b]
        xs[gone, b] = np.nan
        x0s[gone, b] = np.nan
        if has_est:
            ests[gone, b] = np.nan
    length, terminated_any = end, end < K
    metrics = episode_metrics(times, err_inf, V, u_all, reward, length, terminated_any, sc, est_inf)
    return Rollout(scenario=sc, times=times[rec], x=xs, x0=x0s, u=u_all[rec], V=V[rec], estimate=ests,
                   metrics=metrics)
