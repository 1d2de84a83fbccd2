"""The Policy protocol shared by every controller, and a batched rollout that measures it.

A policy maps batched local observations (B, N, obs_dim) to batched actions (B, N, m + k); its
per-agent internal state lives in arrays. What a caller relies on, all of it part of the protocol:

``reset(seeds)``
    A new batch of ``len(seeds)`` envs. Env b's own randomness (an initial estimate, exploration) comes
    from ``ftmas_env.seeding.policy_rng(seeds[b])``, so it depends on that env's seed alone.
``act(obs, episode_start, state=None) -> actions``
    ``episode_start`` (B,) bool says which envs start an episode with this observation: their internal
    state is initialized from their stream (nothing is inferred from the time in the observation).
    ``state`` (B, state_dim), the global state of ``BatchedFTMAS.state``, is passed only to a policy that
    declares ``uses_global_state = True``.

Optional attributes, read through ``uses_global_state(policy)`` and ``estimate_of(policy)``:

``uses_global_state: bool = False``
    A centralized policy (the oracle): it receives the global state, and tables mark it as centralized.
``estimate: np.ndarray | None = None``
    The leader-state estimates x^ (B, N, n) after the last ``act``, so that its observer settling time
    can be measured.

A policy reads the graph it acts on (masks, weights, pinning) from each env's observation at every step.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.engine.layout import engine_bytes
from ftmas_env.errors import OptionError
from ftmas_env.metrics import episode_metrics
from ftmas_env.registry import get_scenario
from ftmas_env.scenario import Scenario
from ftmas_env.seeding import check_seeds, episode_rng
from ftmas_env.validation import check_memory, integer


@runtime_checkable
class Policy(Protocol):
    """``reset(seeds)`` before a batch of episodes; ``act(obs, episode_start, state)`` each step."""

    def reset(self, seeds: Sequence[int | None]) -> None: ...

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray: ...


def uses_global_state(policy) -> bool:
    """The optional ``uses_global_state`` attribute (default False); it must be a bool."""
    value = getattr(policy, "uses_global_state", False)
    if not isinstance(value, (bool, np.bool_)):
        raise OptionError(f"{type(policy).__name__}.uses_global_state must be True or False, got {value!r}")
    return bool(value)


def estimate_of(policy) -> np.ndarray | None:
    """The optional ``estimate`` attribute (default None): x^ (B, N, n) after the last act."""
    return getattr(policy, "estimate", None)


def check_policy(policy) -> None:
    """OptionError unless ``policy`` has ``reset(seeds)`` and ``act(obs, episode_start, state=None)``."""
    for name, args, kwargs in (("reset", ([0],), {}), ("act", (None, None), {"state": None})):
        method = getattr(policy, name, None)
        if not callable(method):
            raise OptionError(f"{type(policy).__name__} has no {name}() method: a policy needs reset(seeds) and "
                              "act(obs, episode_start, state=None) (see ftmas_env.policy.Policy)")
        try:
            inspect.signature(method).bind(*args, **kwargs)
        except TypeError as exc:
            raise OptionError(f"{type(policy).__name__}.{name}() does not take the protocol's arguments ({exc}): "
                              "use reset(seeds) and act(obs, episode_start, state=None)") from None
        except ValueError:  # no signature (a builtin): trust it
            pass
    uses_global_state(policy)


@dataclass
class Rollout:
    """Traces of a batched episode, recorded at t = 0 and every ``record_every`` steps, and per-env metrics.

    times (R,) with times[0] = 0, x (R, B, N, n), x0 (R, B, n), V (R, B) at those times; estimate
    (R, B, N, n) or None (NaN at t = 0: a policy forms it on its first act); u (R, B, N, m) the input held
    from each time on (NaN at the horizon). Entries after an env's end are NaN.
    """

    scenario: Scenario
    times: np.ndarray
    x: np.ndarray
    x0: np.ndarray
    u: np.ndarray
    V: np.ndarray
    estimate: np.ndarray | None
    metrics: list[dict] = field(default_factory=list)


#: The most entries of one per-step error buffer of ``rollout`` (it reduces them to max-norms chunk by chunk).
ERROR_BUFFER_ENTRIES = 2**18


def _error_chunk_steps(n_steps: int, batch: int, scenario: Scenario) -> int:
    """The steps C of ``rollout``'s per-step error buffers (C, B, N, n): at most ERROR_BUFFER_ENTRIES entries
    (at least one step)."""
    return int(max(1, min(n_steps, ERROR_BUFFER_ENTRIES // (batch * scenario.n_agents * scenario.agent.n))))


def rollout_bytes(scenario: Scenario, batch: int, record_every: int = 1, estimate: bool = True,
                  n_steps: int | None = None) -> int:
    """Peak bytes of the arrays ``rollout`` allocates beside its engine (``engine_bytes``) and the policy.

    With K steps (``n_steps``, default the scenario's decisions), B = ``batch`` envs, R = K // record_every + 1
    recorded times, C steps of the error buffers (``_error_chunk_steps``) and N, n, m of the scenario,
    8-byte entries of:
      per step      t (K); per env the max-errors, V and rewards (3 K B), the peaks of V over the control period
                    (K B, with a control period of more than one engine step), the estimate's max-errors (K B)
                    and the inputs (K + 1, B, N, m);
      recorded      x (R, B, N, n), x0 (R, B, n), the estimate (R, B, N, n), the recorded steps (R);
      buffers       the errors (C, B, N, n), the estimate and x0 (C, B, N, n) and (C, B, n), rewards (C, B, N);
      transient     the largest of: a flush's absolute errors (C, B, N, n) (twice with an estimate), the
                    metrics' input differences and their absolute values (2 K B N m) with at most four
                    (K, B) arrays, the returned copies of u (R, B, N, m) and V (R, B) and their times (2 R).
    ``estimate``: whether the policy reports an estimate (True gives an upper bound when it is not known);
    the terms marked "the estimate" count only then.
    """
    K = scenario.n_decisions if n_steps is None else n_steps
    B, N, n, m, e = batch, scenario.n_agents, scenario.agent.n, scenario.agent.m, int(estimate)
    R, C = K // record_every + 1, _error_chunk_steps(K, batch, scenario)
    per_step = K + B * ((3 + e + int(scenario.control_period > 1)) * K + (K + 1) * N * m)
    recorded = R * (B * ((1 + e) * N * n + n) + 1)
    buffers = C * B * ((1 + e) * N * n + N + e * n)
    transient = max((1 + e) * C * B * N * n, 2 * K * B * N * m + 4 * K * B, R * (B * (N * m + 1) + 2))
    return 8 * (per_step + recorded + buffers + transient)


def check_rollout_memory(scenario: Scenario, batch: int, record_every: int, estimate: bool, n_steps: int) -> None:
    """OptionError if the rollout's traces (``rollout_bytes``) and its engine would not fit in memory."""
    nbytes = rollout_bytes(scenario, batch, record_every, estimate, n_steps) + engine_bytes(scenario, batch)
    check_memory(nbytes, f"a rollout of {batch} env(s) x {n_steps} steps of {scenario.id}",
                 f"fewer steps (a larger dt = {scenario.dt:g} s or a shorter horizon = {scenario.horizon:g} s), "
                 f"fewer seeds, or a larger record_every (now {record_every}: it thins the recorded states, not the "
                 "per-step traces)", error=OptionError)


def rollout(scenario, policy: Policy, seeds, record_every: int = 1, initial: dict | None = None,
            n_steps: int | None = None) -> Rollout:
    """Run ``policy`` on ``len(seeds)`` copies of ``scenario`` (env b starts from episode seed seeds[b]). A step is a
    decision (``scenario.control_period`` engine steps; ``n_steps`` of them, default the episode's). Each env stops
    at its own termination; metrics use every step (the FTB peak every engine step), the returned traces t = 0 and
    every ``record_every``-th step. ``initial`` sets initial conditions as in ``BatchedFTMAS.reset``. Every env's
    result depends only on its own seed, not on its place in ``seeds``. A rollout that would not fit in memory
    (``rollout_bytes``) is an OptionError before its traces are allocated.
    """
    sc = get_scenario(scenario)
    check_policy(policy)
    seeds = check_seeds(seeds)
    record_every = integer(record_every, "record_every", minimum=1, error=OptionError)
    K = sc.n_decisions if n_steps is None else integer(n_steps, "n_steps", minimum=1, error=OptionError)
    B = len(seeds)
    core = BatchedFTMAS(sc, batch_size=B)
    given = core.validate_initial(initial, 1)  # once, for every env
    for b, seed in enumerate(seeds):
        core.reset(episode_rng(seed), env_ids=[b], initial=given)
    policy.reset(seeds)
    has_est = hasattr(policy, "estimate")  # a policy that estimates x_0 declares the attribute
    check_rollout_memory(sc, B, record_every, has_est, K)
    N, n, m = sc.n_agents, sc.agent.n, sc.agent.m
    times = (np.arange(K) + 1) * sc.decision_dt
    err_inf = np.full((K, B), np.nan)
    V = np.full((K, B), np.nan)
    V_peak = np.full((K, B), np.nan) if sc.control_period > 1 else V  # the largest V of each decision's steps
    reward = np.full((K, B), np.nan)
    u_all = np.full((K + 1, B, N, m), np.nan)  # u_all[k]: the input over step k (row K: none, at the horizon)
    global_state = uses_global_state(policy)
    est_inf = np.full((K, B), np.nan) if has_est else None
    rec = np.arange(record_every - 1, K, record_every)  # record the state after step rec[j] (0-based)
    xs = np.full((len(rec) + 1, B, N, n), np.nan)
    x0s = np.full((len(rec) + 1, B, n), np.nan)
    ests = np.full((len(rec) + 1, B, N, n), np.nan) if has_est else None
    xs[0], x0s[0] = core.x, core.x0
    V_start = core.ftb_value()
    end = np.full(B, K, dtype=np.int64)  # steps taken by each env
    alive = np.ones(B, dtype=bool)
    # Per-step errors are buffered for a chunk of steps and reduced to max-norms chunk by chunk.
    C = _error_chunk_steps(K, B, sc)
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
    start = np.ones(B, dtype=bool)
    no_start = np.zeros(B, dtype=bool)
    j = c = 0
    for k in range(K):
        actions = policy.act(obs, start, core.state() if global_state else None)
        start = no_start
        obs, r, term, _, info = core.step(actions)
        e_buf[c] = info["error"]
        r_buf[c] = r
        if has_est:
            est_buf[c] = estimate_of(policy)
            x0_hist[c] = core.x0
        V[k] = info["ftb_value"]
        V_peak[k] = info["ftb_peak"]
        u_all[k] = info["u"]
        c += 1
        if c == C:
            flush(k + 1, c)
            c = 0
        if j < len(rec) and rec[j] == k:
            xs[j + 1], x0s[j + 1] = core.x, core.x0
            if has_est:
                ests[j + 1] = estimate_of(policy)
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
        for arr in (err_inf, V, V_peak, reward) + ((est_inf,) if has_est else ()):
            arr[after, b] = np.nan
        u_all[after, b] = np.nan
        gone = np.r_[False, rec >= end[b]]
        xs[gone, b] = np.nan
        x0s[gone, b] = np.nan
        if has_est:
            ests[gone, b] = np.nan
    length, terminated_any = end, end < K
    metrics = episode_metrics(times, err_inf, V, u_all[:K], reward, length, terminated_any, sc, est_inf, V_peak)
    return Rollout(scenario=sc, times=np.r_[0.0, times[rec]], x=xs, x0=x0s, u=u_all[np.r_[0, rec + 1]],
                   V=np.concatenate([V_start[None], V[rec]]), estimate=ests, metrics=metrics)
