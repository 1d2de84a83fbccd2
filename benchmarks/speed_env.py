"""Speed of the core environment (README, speed table). Writes speed_env.json (where: see
``benchmarks.speed_results``).

1. ParallelEnv steps/s on paper-v0 against mpe2's simple_spread_v3 (N = 3, continuous actions),
   both with fixed actions, measured in this same run. mpe2 1.2 renamed it simple_spread_v4: the results
   name the one this run used (the ``bench`` extra pins mpe2 1.1.1, the README table's).
2. Raw batched stepping at batch x agents = 1e5 (LinearSimulator.step on the rows, and the whole
   BatchedFTMAS.step) against a bare numpy ``x @ Ad.T + u @ Bd.T`` of the same sizes.
3. Cost per agent-step of BatchedFTMAS.step and of the ParallelEnv at N = 100 and N = 10,000.
4. The unperturbed BatchedFTMAS.step fused into one kernel against the stage walk, at 4 to 1e5 follower rows
   (batch x agents) of paper-v0: where the fused step pays (``core.FUSED_MAX_ROWS``).

Run: ``python benchmarks/speed_env.py`` (needs the ``bench`` extra for mpe2).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import platform
import time
import warnings

import numpy as np

import ftmas_env
from benchmarks.speed_results import options, write_results
from ftmas_env.engine import core as engine_core
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.errors import OptionError


def best_rates(fns: dict, n: int, repeats: int = 5) -> dict:
    """Best calls per second of each function over ``repeats`` rounds of n calls. Each round times every
    function once, in turn, so that a slow spell of the machine hits all of them alike."""
    best = dict.fromkeys(fns, 0.0)
    for _ in range(repeats):
        for name, fn in fns.items():
            t = time.perf_counter()
            for _ in range(n):
                fn()
            best[name] = max(best[name], n / (time.perf_counter() - t))
    return best


def best_rate(fn, n: int, repeats: int = 5) -> float:
    """Best calls per second of ``fn`` over ``repeats`` runs of n calls."""
    return best_rates({"fn": fn}, n, repeats)["fn"]


#: The names of mpe2's simple_spread, oldest first: mpe2 1.1 (the README's table) has v3, 1.2 renamed it v4.
SIMPLE_SPREAD = ("simple_spread_v3", "simple_spread_v4")


def simple_spread():
    """mpe2's simple_spread module and its name, whichever of SIMPLE_SPREAD this mpe2 has; OptionError naming
    the ``bench`` extra where there is none."""
    if importlib.util.find_spec("mpe2") is None:
        raise OptionError('speed_env.py compares with mpe2, which the bench extra installs: pip install -e ".[bench]"')
    for name in SIMPLE_SPREAD:
        if importlib.util.find_spec(f"mpe2.{name}") is not None:
            return importlib.import_module(f"mpe2.{name}"), name
    raise OptionError(f"mpe2 {importlib.metadata.version('mpe2')} has none of {', '.join(SIMPLE_SPREAD)}: install "
                      'the one the bench extra pins, pip install -e ".[bench]"')


def parallel_env_vs_mpe() -> dict:
    spread, name = simple_spread()
    mpe = spread.parallel_env(N=3, continuous_actions=True, max_cycles=10**9)
    mpe.reset(seed=0)
    mpe_act = {a: mpe.action_space(a).sample() for a in mpe.agents}
    env = ftmas_env.parallel_env("paper-v0")
    env.reset(seed=0)
    act = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
    rates = best_rates({"ours": lambda: env.step(act), "theirs": lambda: mpe.step(mpe_act)}, 5_000, repeats=7)
    ours, theirs = rates["ours"], rates["theirs"]
    return {"ftmas_paper_v0_steps_per_s": ours, f"mpe2_{name}_steps_per_s": theirs, "mpe2_env": name,
            "mpe2_version": importlib.metadata.version("mpe2"), "ratio": ours / theirs, "target_ratio": 20.0}


def raw_batched_stepping(slots: int = 100_000) -> dict:
    sc = ftmas_env.get_scenario("paper-v0")
    B = slots // sc.n_agents
    core = BatchedFTMAS(sc, batch_size=B)
    core.reset(np.random.default_rng(0))
    sim = core.sim
    nz = sim.follower_fields["u"]
    Ad_T, Bd_T = sim.follower_map_T[:nz, :nz], sim.follower_map_T[nz:, :nz]  # the exact step's (n+r) outputs
    z = np.random.default_rng(1).standard_normal((B, sc.n_agents, nz))
    u = np.zeros((B, sc.n_agents, sc.agent.m))
    a = np.zeros((B, sc.n_agents, sc.action_dim))

    def bare():
        return z @ Ad_T + u @ Bd_T

    bare_rate = best_rate(bare, 50)
    sim_rate = best_rate(lambda: sim.step(core.rows, core.leader_rows), 50)
    core_rate = best_rate(lambda: core.step(a), 20)
    return {"slots": B * sc.n_agents, "bare_numpy_updates_per_s": bare_rate,
            "simulator_steps_per_s": sim_rate, "simulator_fraction_of_bare": sim_rate / bare_rate,
            "engine_steps_per_s": core_rate, "engine_fraction_of_bare": core_rate / bare_rate,
            "target_fraction": 0.2}


def agent_step_cost(N: int) -> dict:
    """Microseconds per agent-step of BatchedFTMAS.step and of the ParallelEnv at N followers."""
    sc = ftmas_env.get_scenario("paper-large-v0", n_agents=N, horizon=1000.0)
    core = BatchedFTMAS(sc, batch_size=1)
    core.reset(np.random.default_rng(0))
    a = np.zeros((1, N, sc.action_dim))
    engine = best_rate(lambda: core.step(a), max(20, 200_000 // N))
    env = ftmas_env.parallel_env(sc)
    env.reset(seed=0)
    act = {ag: np.zeros(sc.action_dim, np.float32) for ag in env.agents}
    par = best_rate(lambda: env.step(act), max(10, 50_000 // N), repeats=3)
    return {"engine_us_per_agent_step": 1e6 / (engine * N), "parallel_env_us_per_agent_step": 1e6 / (par * N)}


def per_agent_cost() -> dict:
    out = {N: agent_step_cost(N) for N in (100, 10_000)}
    for key in ("engine", "parallel_env"):
        out[f"{key}_ratio_10000_over_100"] = (out[10_000][f"{key}_us_per_agent_step"]
                                              / out[100][f"{key}_us_per_agent_step"])
    out["target_ratio_at_most"] = 2.0
    return out


def fused_against_walk(rows=(4, 32, 128, 384, 1024, 4096, 100_000)) -> dict:
    """Steps/s of the unperturbed step of paper-v0 at each number of follower rows, fused and by the stage walk
    (the two give the same bits: tests/test_pipeline.py)."""
    sc = ftmas_env.get_scenario("paper-v0")
    out, cap = {}, engine_core.FUSED_MAX_ROWS
    for r in rows:
        B = r // sc.n_agents
        engine_core.FUSED_MAX_ROWS = r  # fused at this size, whatever the cap
        try:
            fused = BatchedFTMAS(sc, batch_size=B)
        finally:
            engine_core.FUSED_MAX_ROWS = cap
        walk = BatchedFTMAS(sc, batch_size=B)
        walk._fused = None
        a = np.zeros((B, sc.n_agents, sc.action_dim))
        for core in (fused, walk):
            core.reset(np.random.default_rng(0))
            core.step(a)  # compiles the kernels before any timing
        steps = {"fused": lambda f=fused, a=a: f.step(a), "walk": lambda w=walk, a=a: w.step(a)}
        rates = best_rates(steps, max(20, 400_000 // r), 5)
        out[r] = {"fused_steps_per_s": rates["fused"], "walk_steps_per_s": rates["walk"],
                  "fused_over_walk": rates["fused"] / rates["walk"]}
    out["fused_max_rows"] = cap
    return out


def main(argv=None) -> None:
    args = options(__doc__, argv)
    warnings.filterwarnings("ignore")
    results = {
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "processor": platform.machine(), "cpus": __import__("os").cpu_count()},
        "parallel_env_vs_mpe": parallel_env_vs_mpe(),
        "raw_batched_stepping": raw_batched_stepping(),
        "per_agent_cost": per_agent_cost(),
        "fused_against_walk": fused_against_walk(),
    }
    write_results("speed_env", results, args.out)


if __name__ == "__main__":
    main()
