"""Reinforcement learning with stable-baselines3 (PPO, SAC, TD3), one shared policy for every agent.

``ftmas train ppo --scenario paper-rl-v0 --timesteps 200000 --num-envs 16 --seed 0 --out runs/ppo``
(``sac`` and ``td3`` alike; also ``python -m training.rl ppo ...``). A YAML/JSON ``--config`` gives
defaults that the flags override; the values used are recorded in ``OUT/config.json`` next to
``OUT/model.zip``. The config's interface keys (``features``, ``messages``, ``message_scale``,
``residual``, ``residual_scale``: see ``training.interface``) say what the network sees and does: a
``residual`` run learns a bounded correction on a stabilizing base controller. ``init_from`` starts from
the weights and normalization of another run of the same algorithm and interface (RL fine-tuning of an
imitation run). ``shaping`` > 0 adds potential-based reward shaping in training
(``training.learning_env``). Also written: TensorBoard logs (``OUT/tb``), checkpoints (``OUT/checkpoints``, with the
VecNormalize statistics), the periodic evaluation on held-out seeds with the leaderboard's metrics
(``OUT/eval.csv``), and ``OUT/learning_curve.png``. ``--resume CHECKPOINT.zip`` continues a run.
Timesteps count agent-steps (slots).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ftmas_env.errors import OptionError
from ftmas_env.validation import real_number
from training.runs import (
    COMMON,
    append_eval,
    check_common,
    clear_out,
    default_label,
    evaluate_model,
    finish,
    load_config,
    policy_kwargs,
    run_from_args,
    start_run,
    trainer_parser,
)
from training.sb3_policy import ALGORITHMS, algorithm_class, model_config, model_files

ALGORITHM_DEFAULTS = {
    "ppo": {"n_steps": 256, "batch_size": 1024, "learning_rate": 3e-4, "gamma": 0.99, "gae_lambda": 0.95,
            "n_epochs": 5, "ent_coef": 0.0, "clip_range": 0.2, "policy_kwargs": {"net_arch": [64, 64]}},
    "sac": {"learning_rate": 3e-4, "buffer_size": 300_000, "batch_size": 256, "gamma": 0.99, "tau": 0.005,
            "learning_starts": 5_000, "train_freq": 1, "gradient_steps": 1, "policy_kwargs": {"net_arch": [64, 64]}},
    "td3": {"learning_rate": 3e-4, "buffer_size": 300_000, "batch_size": 256, "gamma": 0.99, "tau": 0.005,
            "learning_starts": 5_000, "train_freq": 1, "gradient_steps": 1, "action_noise_std": 0.1,
            "policy_kwargs": {"net_arch": [64, 64]}},
}
DEFAULTS = {**COMMON, "algorithm": "ppo", "timesteps": 200_000, "normalize": True, "normalize_reward": True,
            "checkpoint_every": 50_000, "init_from": None, "shaping": 0.0, **ALGORITHM_DEFAULTS}


def config_for(algorithm: str, path: str | Path | None = None) -> dict:
    """DEFAULTS with ``algorithm`` set, updated by the config file at ``path`` (whose own ``algorithm``, if
    given, must agree); only the chosen algorithm's section is kept."""
    if algorithm not in ALGORITHMS:
        raise OptionError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    cfg = load_config(path, DEFAULTS, sections=ALGORITHMS)
    named = [cfg["algorithm"]] if cfg["algorithm"] != DEFAULTS["algorithm"] else []
    named += [other for other in ALGORITHMS if other != algorithm and cfg[other] != DEFAULTS[other]]
    if path is not None and any(name != algorithm for name in named):
        wrong = next(name for name in named if name != algorithm)
        raise OptionError(f"config file {path} is for {wrong} (it sets 'algorithm' or a {wrong!r} section); run "
                          f"it with ftmas train {wrong}, or make it a {algorithm} config")
    cfg["algorithm"] = algorithm
    for other in ALGORITHMS:
        if other != algorithm:
            cfg.pop(other)
    return cfg


def check_config(cfg: dict) -> dict:
    """The run's settings, checked before anything is written."""
    cfg = check_common(cfg, ("timesteps", "num_envs", "eval_every", "checkpoint_every"))
    algorithm = cfg.get("algorithm", "ppo")
    if algorithm not in ALGORITHMS:
        raise OptionError(f"config key 'algorithm' must be one of {ALGORITHMS}, got {algorithm!r}")
    if not isinstance(cfg.get(algorithm), dict):
        raise OptionError(f"config key {algorithm!r} must be a mapping of {algorithm.upper()} arguments")
    return cfg


def algorithm_kwargs(section: dict, action_dim: int) -> dict:
    """The SB3 constructor arguments of a config's algorithm section: ``policy_kwargs`` with its activation
    by name, and ``action_noise_std`` (an off-policy learner's Gaussian exploration noise, per action entry)
    as SB3's ``action_noise``."""
    kwargs = dict(section)
    kwargs["policy_kwargs"] = policy_kwargs(kwargs.get("policy_kwargs", {}))
    if "action_noise_std" in kwargs:
        import numpy as np
        from stable_baselines3.common.noise import NormalActionNoise

        std = real_number(kwargs.pop("action_noise_std"), "action_noise_std", minimum=0.0, error=OptionError)
        kwargs["action_noise"] = NormalActionNoise(np.zeros(action_dim), np.full(action_dim, std))
    return kwargs


def _callbacks(cfg: dict, out: Path, venv):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class PeriodicEvaluation(BaseCallback):
        """Every ``eval_every`` timesteps: metrics on held-out seeds -> TensorBoard and eval.csv."""

        def __init__(self):
            super().__init__()
            self.next_at = 0

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at = self.num_timesteps + cfg["eval_every"]
                metrics = evaluate_model(self.model, venv.get_attr("interface")[0],
                                         venv if cfg["normalize"] else None, cfg["eval_seeds"])
                for k, v in metrics.items():
                    self.logger.record(f"eval/{k}", v)
                append_eval(out, self.num_timesteps, metrics)
            return True

    every = max(cfg["checkpoint_every"] // venv.num_envs, 1)
    checkpoints = CheckpointCallback(every, str(out / "checkpoints"), name_prefix=cfg["algorithm"],
                                     save_vecnormalize=cfg["normalize"], save_replay_buffer=False)
    return [PeriodicEvaluation(), checkpoints]


def _resume_files(resume: Path, cfg: dict) -> Path | None:
    """The VecNormalize statistics saved with checkpoint ``resume`` (None without normalization)."""
    if not resume.is_file():
        raise OptionError(f"--resume {resume}: no such checkpoint; give a .zip from OUT/checkpoints")
    if not cfg["normalize"]:
        return None
    parts = resume.stem.split("_")
    stats = resume.parent / f"{cfg['algorithm']}_vecnormalize_{parts[-2]}_steps.pkl" if len(parts) >= 3 else None
    if stats is None or not stats.is_file():
        raise OptionError(f"--resume {resume}: the VecNormalize statistics saved with it "
                          f"({stats.name if stats else cfg['algorithm'] + '_vecnormalize_<steps>_steps.pkl'}) are "
                          "missing; resume from a checkpoint written by this trainer, or pass --no-normalize")
    return stats


def _init_files(cfg: dict):
    """(model.zip, vecnormalize.pkl or None, its label) of the ``init_from`` run, checked against this run's
    settings."""
    source = model_config(cfg["init_from"])
    for key in ("algorithm", "scenario", "features", "messages", "message_scale", "residual"):
        if source.get(key, DEFAULTS.get(key)) != cfg[key]:
            raise OptionError(f"init_from {cfg['init_from']}: its {key} is {source.get(key)!r}, this run's is "
                              f"{cfg[key]!r}; they must agree")
    model, stats, _ = model_files(cfg["init_from"])
    return model, stats, default_label(source)


def train(cfg: dict, out: str | Path, resume: str | Path | None = None, force: bool = False):
    """Train as configured (``cfg["algorithm"]``); returns the model. Writes everything into ``out``.

    An ``out`` that already holds a run is only written into with ``resume`` (continue it) or ``force``
    (start over and replace it); otherwise OptionError, and nothing is touched.
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from training.learning_env import LearningVecEnv
    from training.sb3_policy import warn_unpickle

    cfg = check_config(cfg)
    out, scenario, settings = start_run(cfg, out, resume, force)
    resume = None if resume is None else Path(resume)
    stats = None if resume is None else _resume_files(resume, cfg)
    start = None
    if resume is None and cfg["init_from"]:
        start, stats, source_label = _init_files(cfg)
        warn_unpickle([start, stats])
        cfg["label"] = cfg["label"] or f"{source_label}, fine-tuned with {cfg['algorithm']}"
    cls = algorithm_class(cfg["algorithm"])
    venv = VecMonitor(LearningVecEnv(scenario, cfg["num_envs"], seed=cfg["seed"], settings=settings,
                                     shaping=cfg["shaping"], gamma=cfg[cfg["algorithm"]].get("gamma", 0.99)))
    cfg["label"] = default_label(cfg)
    if stats is not None:
        venv = VecNormalize.load(str(stats), venv)
        venv.norm_reward = cfg["normalize_reward"]
    elif cfg["normalize"]:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=cfg["normalize_reward"],
                            gamma=cfg[cfg["algorithm"]]["gamma"])
    if resume is not None or start is not None:
        model = cls.load(resume or start, env=venv, device="cpu", tensorboard_log=str(out / "tb"))
        if resume is None:
            model.set_random_seed(cfg["seed"])
    else:
        try:
            model = cls("MlpPolicy", venv, seed=cfg["seed"], device="cpu", tensorboard_log=str(out / "tb"),
                        verbose=0, **algorithm_kwargs(cfg[cfg["algorithm"]], venv.action_space.shape[0]))
        except TypeError as exc:
            raise OptionError(f"config section {cfg['algorithm']!r} holds an argument "
                              f"{cfg['algorithm'].upper()} does not take: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    if resume is None:  # a fresh run (with --force over an old one) starts from an empty folder of run files
        clear_out(out)
    (out / "config.json").write_text(json.dumps(cfg, indent=2))
    remaining = cfg["timesteps"] - (model.num_timesteps if resume is not None else 0)
    model.learn(total_timesteps=max(remaining, 0), callback=_callbacks(cfg, out, venv),
                progress_bar=cfg["progress_bar"], reset_num_timesteps=resume is None, tb_log_name=cfg["algorithm"])
    finish(out, model, venv.get_attr("interface")[0], venv if cfg["normalize"] else None, cfg)
    return model


def build_parser(algorithm: str):
    import sys

    return trainer_parser(f"ftmas train {algorithm}", sys.modules[__name__], [
        ("--timesteps", {"type": int, "help": "agent-steps to train for"}),
        ("--num-envs", {"type": int, "help": "env copies (each holds N agents)"}),
        ("--normalize", {"action": argparse.BooleanOptionalAction, "default": None,
                         "help": "VecNormalize observations and rewards (saved with the model)"}),
        ("--eval-every", {"type": int}),
        ("--resume", {"help": "a checkpoint .zip of this run to continue from"})])


def main(argv: list[str] | None = None, algorithm: str = "ppo") -> int:
    args = build_parser(algorithm).parse_args(argv)
    cfg = config_for(algorithm, args.config)
    return run_from_args(cfg, args, ("scenario", "timesteps", "num_envs", "seed", "normalize", "eval_every"), train,
                         resume=args.resume)


if __name__ == "__main__":
    import sys

    raise SystemExit(main(sys.argv[2:], sys.argv[1]) if len(sys.argv) > 1 else main(["--help"]))
