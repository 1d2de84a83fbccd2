"""Speed of the perturbation pipeline (README, speed table). Writes speed_perturbations.json (where: see
``benchmarks.speed_results``).

With all four families active at moderate intensity (noise std 0.01 on every channel, a delay varying in
0-5 steps per link and step on neighbours and leader, Gilbert-Elliott packet loss, a Markov switching
topology) against the same scenario without perturbations, side by side in one run:

1. the ParallelEnv step on paper-rl-v0 (N = 4);
2. the batched engine step at batch x agents = 1e5 (paper-rl-v0, 25,000 envs), and with all four at 1e3 and
   1e4 agents (where the state fits the processor's cache);
each also with one family at a time, and alone each kind of the second map: an actuator fault (every follower at
effectiveness U(0.3, 0.7)), an exosystem mismatch (1.5 times the frequency), a gust (std 0.2, tau = 0.5 s), a
gust pulse and heterogeneous followers (a model mismatch drawn per episode, the per-follower discretization)
(cost ratio = unperturbed steps/s over perturbed steps/s). The configurations
are timed in turn, round after round (best round of each), so that the machine's slow spells hit all alike.

Also the memory of the delay buffer (O(batch * links * max delay)) at the batched size.

Run: ``python benchmarks/speed_perturbations.py``
"""

from __future__ import annotations

import warnings

import numpy as np

import ftmas_env
from benchmarks.speed_env import best_rates
from benchmarks.speed_results import options, write_results
from ftmas_env.engine.core import BatchedFTMAS

SPLIT = [{"edges": [[0, 1], [2, 3]], "pinning": [1.0, 0.0, 0.0, 0.0]},
         {"edges": [[0, 2], [1, 3]], "pinning": [0.0, 1.0, 0.0, 0.0]}]
MODERATE = [
    {"kind": "measurement_noise", "params": {"std_own": 0.01, "std_neighbor": 0.01, "std_leader": 0.01}},
    {"kind": "delay", "params": {"mode": "time_varying", "min_steps": 0, "max_steps": 5, "leader": True}},
    {"kind": "packet_loss", "params": {"model": "gilbert_elliott", "p_good_to_bad": 0.05, "p_bad_to_good": 0.3}},
    {"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov", "dwell_s": 0.5,
                                              "transition": [[0.9, 0.1], [0.1, 0.9]]}},
]


#: the kinds of the second robustness map, each timed alone (not in "all_four"): an actuator fault, an exosystem
#: mismatch (no step hook), a gust (a dynamics kind: the step walks the stages), a gust pulse and heterogeneous
#: followers
SECOND_MAP = [
    {"kind": "actuator_fault", "params": {"mode": "loss_of_effectiveness", "rho": {"uniform": [0.3, 0.7]}}},
    {"kind": "exosystem_mismatch", "params": {"mode": "frequency", "frequency_scale": 1.5}},
    {"kind": "gust", "params": {"std": 0.2, "time_constant_s": 0.5}},
    {"kind": "gust_event", "params": {"shape": "pulse", "onset_s": {"uniform": [2.0, 6.0]}, "duration_s": 0.5,
                                      "amplitude": {"uniform": [-1.0, 1.0]}}},
    {"kind": "model_mismatch", "params": {"mode": "drawn", "dA_norm": 0.3, "db_max": 0.2}},
]


CONFIGS = (("unperturbed", []), ("all_four", MODERATE)) + tuple((spec["kind"], [spec])
                                                               for spec in MODERATE + SECOND_MAP)


def _ratios(rates: dict) -> dict:
    return {name: rates["unperturbed"] / rate for name, rate in rates.items() if name != "unperturbed"}


def parallel_env_step() -> dict:
    steps = {}
    for name, perts in CONFIGS:
        env = ftmas_env.parallel_env("paper-rl-v0", horizon=1e6, perturbations=perts)
        env.reset(seed=0)
        act = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
        steps[name] = lambda env=env, act=act: env.step(act)
        steps[name]()  # compiles the kernels before any timing
    rates = best_rates(steps, 5_000, repeats=7)
    return {"steps_per_s": rates, "cost_ratio": _ratios(rates), "target_at_most": 1.3}


def batched_step(slots: int = 100_000, configs=CONFIGS) -> dict:
    steps, channel_bytes = {}, 0
    for name, perts in configs:
        sc = ftmas_env.get_scenario("paper-rl-v0", horizon=1e6, perturbations=perts)
        B = slots // sc.n_agents
        core = BatchedFTMAS(sc, batch_size=B)
        core.reset(np.random.default_rng(0))
        a = np.zeros((B, sc.n_agents, sc.action_dim))
        steps[name] = lambda core=core, a=a: core.step(a)
        steps[name]()
        if name == "all_four":
            channel_bytes = core.layout.channel_bytes(B, core.channel.H - 1)
    rates = best_rates(steps, max(10, 1_000_000 // slots), repeats=7)
    return {"slots": slots, "steps_per_s": rates, "cost_ratio": _ratios(rates),
            "target_at_most": 2.0, "delay_buffer_bytes": channel_bytes,
            "delay_buffer_formula": "8 B (H N (p + k) + H n_leader + N D + N (D (p + k + 2) + n_leader) + 1), "
                                    "H = max delay + 1"}


def main(argv=None) -> None:
    args = options(__doc__, argv)
    warnings.filterwarnings("ignore")
    smaller = {slots: batched_step(slots, CONFIGS[:2])["cost_ratio"]["all_four"] for slots in (1_000, 10_000)}
    write_results("speed_perturbations", {"parallel_env": parallel_env_step(), "batched": batched_step(),
                                          "batched_all_four_cost_ratio_by_agents": smaller}, args.out)


if __name__ == "__main__":
    main()
