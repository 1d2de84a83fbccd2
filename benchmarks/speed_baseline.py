"""Speed of the analytic baseline (README, speed table). Writes speed_baseline.json (where: see
``benchmarks.speed_results``).

One full paper-v0 episode (100 s, 1e5 steps, N = 4) with ObserverSMCPolicy through ``ftmas_env.policy.rollout``
(engine step, policy act, per-step metric traces), best of 3; plus the policy's act() and the engine's step()
alone per call.

Run: ``python benchmarks/speed_baseline.py``
"""

from __future__ import annotations

import time
import timeit
import warnings

import numpy as np

import ftmas_env
from baselines import ObserverSMCPolicy
from benchmarks.speed_results import options, write_results
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.policy import rollout


def main(argv=None) -> None:
    args = options(__doc__, argv)
    warnings.filterwarnings("ignore")
    sc = ftmas_env.get_scenario("paper-v0")
    pol = ObserverSMCPolicy(sc)
    episodes = []
    for seed in range(3):
        t = time.perf_counter()
        rollout(sc, pol, seeds=[seed], record_every=100)
        episodes.append(time.perf_counter() - t)
    core = BatchedFTMAS(sc)
    core.reset(np.random.default_rng(0))
    pol.reset([0])
    obs = core.observe()
    start, running = np.ones(1, dtype=bool), np.zeros(1, dtype=bool)
    for k in range(1000):
        a = pol.act(obs, start if k == 0 else running)
        obs, *_ = core.step(a)
    n = 20_000
    act_us = min(timeit.repeat(lambda: pol.act(obs, running), number=n, repeat=3)) / n * 1e6
    step_us = min(timeit.repeat(lambda: core.step(a), number=n, repeat=3)) / n * 1e6
    results = {"paper_v0_episode_seconds_best": min(episodes), "paper_v0_episode_seconds_all": episodes,
               "policy_act_us": act_us, "engine_step_us": step_us, "target_seconds": 5.0}
    write_results("speed_baseline", results, args.out)


if __name__ == "__main__":
    main()
