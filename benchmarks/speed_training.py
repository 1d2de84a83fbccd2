"""Training throughput of every learning method on chain3-v0 (and of the control-period routes, SB3 PPO and
BenchMARL's MAPPO, on chain3-rl-v0), side by side (README, speed table).

Each method runs its own trainer (``training.rl``, ``training.ars``, ``training.dagger``,
``training.rllib``, ``training.benchmarl_trainer``) for a short fixed budget with one thread; agent-steps of
experience per second of wall time, setup and one held-out evaluation episode included (as a user would see it).
RLlib's row also gives the Ray start-up separately. Writes speed_training.json (where: see
``benchmarks.speed_results``). Run:
``python benchmarks/speed_training.py`` (RLlib's row needs the ``ray`` extra, BenchMARL's the ``marl`` extra).
"""

from __future__ import annotations

import json
import tempfile
import time
import warnings
from pathlib import Path

from benchmarks.speed_results import options, write_results
from training.runs import EVAL_FILE

SCENARIO = "chain3-v0"
COMMON = {"scenario": SCENARIO, "seed": 0, "eval_seeds": [10_000], "progress_bar": False, "features": "relative",
          "messages": "offset", "message_scale": 2.0}


def _timed(train, cfg: dict) -> tuple[float, int]:
    """Seconds of wall time of one run in a scratch folder (removed after it), and the agent-steps of its last
    evaluation row (``EVAL_FILE``)."""
    with tempfile.TemporaryDirectory(prefix="ftmas-speed-") as scratch:
        out = Path(scratch) / "run"
        t = time.perf_counter()
        train(cfg, out)
        seconds = time.perf_counter() - t
        return seconds, int((out / EVAL_FILE).read_text().splitlines()[-1].split(",")[0])


def sb3_rate(algorithm: str, timesteps: int, num_envs: int, **changes) -> dict:
    from training.rl import config_for, train

    cfg = config_for(algorithm)
    cfg.update(COMMON, timesteps=timesteps, num_envs=num_envs, eval_every=10**12, checkpoint_every=10**12,
               **changes)
    seconds, _ = _timed(train, cfg)
    return {"agent_steps": timesteps, "seconds": seconds, "agent_steps_per_s": timesteps / seconds}


def ars_rate(iterations: int, directions: int) -> dict:
    from training.ars import DEFAULTS, train

    cfg = json.loads(json.dumps(DEFAULTS))
    cfg.update(COMMON, iterations=iterations, directions=directions, top=directions // 2, eval_every=10**12)
    seconds, steps = _timed(train, cfg)  # the experience: episodes end early
    return {"agent_steps": steps, "seconds": seconds, "agent_steps_per_s": steps / seconds}


def dagger_rate(iterations: int, num_envs: int) -> dict:
    import ftmas_env
    from training.dagger import DEFAULTS, train

    cfg = json.loads(json.dumps(DEFAULTS))
    cfg.update(COMMON, iterations=iterations, num_envs=num_envs, steps_per_iteration=2000)
    seconds, _ = _timed(train, cfg)
    steps = iterations * num_envs * ftmas_env.get_scenario(SCENARIO).n_agents * 2000
    return {"agent_steps": steps, "seconds": seconds, "agent_steps_per_s": steps / seconds}


def rllib_rate(iterations: int, runners: int) -> dict:
    import ray

    from training.rllib import DEFAULTS, train

    t = time.perf_counter()
    ray.init(num_cpus=runners + 1, include_dashboard=False, log_to_driver=False)
    startup = time.perf_counter() - t
    try:
        cfg = json.loads(json.dumps(DEFAULTS))
        cfg.update(COMMON, iterations=iterations, num_env_runners=runners, eval_every=iterations)
        seconds, steps = _timed(train, cfg)
    finally:
        ray.shutdown()
    return {"agent_steps": steps, "seconds": seconds, "agent_steps_per_s": steps / seconds,
            "ray_startup_s": startup, "num_env_runners": runners}


def benchmarl_rate(timesteps: int) -> dict:
    from training.benchmarl_trainer import DEFAULTS, SECTIONS, train
    from training.runs import config_path, load_config

    cfg = load_config(config_path("chain3-rl-mappo-v0"), DEFAULTS, sections=SECTIONS)
    cfg.update(COMMON, scenario="chain3-rl-v0", timesteps=timesteps, eval_every=10**12)
    seconds, _ = _timed(train, cfg)
    return {"agent_steps": timesteps, "seconds": seconds, "agent_steps_per_s": timesteps / seconds}


def main(argv=None) -> None:
    args = options(__doc__, argv)
    warnings.filterwarnings("ignore")
    import torch

    from training.rl import ALGORITHM_DEFAULTS, config_for

    torch.set_num_threads(1)
    sac = dict(ALGORITHM_DEFAULTS["sac"], learning_starts=2_000)
    td3 = dict(ALGORITHM_DEFAULTS["td3"], learning_starts=2_000)
    results = {"scenario": SCENARIO, "threads": 1, "methods": {
        "ppo (16 copies)": sb3_rate("ppo", 200_000, 16),
        "ppo linear actor on chain3-rl-v0, a decision every 10 engine steps (16 copies)": sb3_rate(
            "ppo", 200_000, 16, scenario="chain3-rl-v0", normalize_reward=False, shaping=1.0,
            ppo=config_for("ppo", "chain3-rl-ppo-v0")["ppo"]),
        "ppo residual on static-consensus (16 copies)": sb3_rate("ppo", 100_000, 16, residual="static-consensus",
                                                                messages="free", message_scale=1.0),
        "sac (4 copies)": sb3_rate("sac", 20_000, 4, sac=sac),
        "td3 (4 copies)": sb3_rate("td3", 20_000, 4, td3=td3),
        "ars (32 policies per batch)": ars_rate(5, 16),
        "dagger (16 copies, oracle labels and fit)": dagger_rate(2, 16),
    }}
    try:
        results["methods"]["rllib mappo (1 env runner)"] = rllib_rate(3, 1)
    except ImportError:
        results["methods"]["rllib mappo (1 env runner)"] = None
    try:
        results["methods"]["benchmarl mappo linear actor on chain3-rl-v0 (16 copies)"] = benchmarl_rate(200_000)
    except ImportError:
        results["methods"]["benchmarl mappo linear actor on chain3-rl-v0 (16 copies)"] = None
    write_results("speed_training", results, args.out)


if __name__ == "__main__":
    main()
