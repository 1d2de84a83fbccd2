"""PPO rollout collection: the native VecEnv against the SuperSuit route (README, speed table).

Both routes feed stable-baselines3's PPO ``collect_rollouts`` (policy forward pass included) on the same
scenario with the same number of env copies; agent-steps per second, best of 3. The SuperSuit route is
``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(..., base_class="stable_baselines3")`` over the
ParallelEnv (PPO without ``seed=``: SuperSuit's SB3 route fails with it). Writes speed_ppo.json (where: see
``benchmarks.speed_results``). Run: ``python benchmarks/speed_ppo.py`` (needs the ``bench`` extra).
"""

from __future__ import annotations

import time
import warnings

import ftmas_env
from benchmarks.speed_results import options, write_results

SCENARIO, COPIES, N_STEPS = "paper-rl-v0", 64, 64


def collection_rate(venv, seed) -> float:
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, n_steps=N_STEPS, batch_size=N_STEPS, device="cpu", seed=seed)
    _, callback = model._setup_learn(10**9, None)
    callback.on_training_start(locals(), globals())
    best = 0.0
    for _ in range(3):
        t = time.perf_counter()
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=N_STEPS)
        best = max(best, N_STEPS * venv.num_envs / (time.perf_counter() - t))
    return best


def main(argv=None) -> None:
    args = options(__doc__, argv)
    warnings.filterwarnings("ignore")
    import supersuit as ss

    native = collection_rate(ftmas_env.make_vec_env(SCENARIO, COPIES, seed=0), seed=0)
    vec = ss.pettingzoo_env_to_vec_env_v1(ftmas_env.parallel_env(SCENARIO))
    supersuit = collection_rate(ss.concat_vec_envs_v1(vec, COPIES, num_cpus=0, base_class="stable_baselines3"),
                                seed=None)
    results = {"scenario": SCENARIO, "env_copies": COPIES, "agent_slots": COPIES * 4, "n_steps": N_STEPS,
               "native_agent_steps_per_s": native, "supersuit_agent_steps_per_s": supersuit,
               "ratio": native / supersuit, "target_ratio": 8.0}
    write_results("speed_ppo", results, args.out)


if __name__ == "__main__":
    main()
