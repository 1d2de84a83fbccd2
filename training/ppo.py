"""PPO (stable-baselines3) on the native VecEnv, one shared policy for every agent.

``ftmas train ppo --scenario paper-rl-v0 --timesteps 200000 --num-envs 16 --seed 0 --out runs/ppo``
(also ``python -m training.ppo ...``). A YAML/JSON ``--config`` gives defaults that the flags override;
the values used are recorded in ``OUT/config.json`` next to ``OUT/model.zip``. Also written: TensorBoard
logs (``OUT/tb``), checkpoints (``OUT/checkpoints``, with the VecNormalize statistics), the periodic
evaluation on held-out seeds with the leaderboard's metrics (``OUT/eval.csv``), and ``OUT/learning_curve.png``.
``--resume CHECKPOINT.zip`` continues a run. Timesteps count agent-steps (slots).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

from ftmas_env.errors import OptionError
from ftmas_env.seeding import HELD_OUT_SEEDS, check_seeds
from ftmas_env.validation import check_keys, integer, real_number

EVAL_SEEDS = tuple(HELD_OUT_SEEDS[:8])  # episode seeds; training draws from streams disjoint from them
RUN_FILES = ("model.zip", "config.json", "eval.csv", "vecnormalize.pkl", "checkpoints")
DEFAULTS = {
    "scenario": "paper-rl-v0", "overrides": {}, "timesteps": 200_000, "num_envs": 16, "seed": 0,
    "normalize": True, "eval_every": 20_000, "eval_seeds": list(EVAL_SEEDS), "checkpoint_every": 50_000,
    "progress_bar": True, "message_scale": 1.0, "normalize_reward": True,
    "ppo": {"n_steps": 256, "batch_size": 1024, "learning_rate": 3e-4, "gamma": 0.99, "gae_lambda": 0.95,
            "n_epochs": 5, "ent_coef": 0.0, "clip_range": 0.2, "policy_kwargs": {"net_arch": [64, 64]}},
}


def load_config(path: str | Path | None) -> dict:
    """DEFAULTS updated by a YAML or JSON file (the ``ppo`` section merged key by key)."""
    cfg = json.loads(json.dumps(DEFAULTS))
    if path is None:
        return cfg
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise OptionError(f"config file {path} cannot be read: {exc.strerror}") from None
    try:
        data = (yaml.safe_load(text) or {}) if path.suffix in (".yaml", ".yml") else json.loads(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise OptionError(f"config file {path} does not parse: {' '.join(str(exc).split())}") from None
    check_keys(data, DEFAULTS, f"config file {path}", error=OptionError)
    ppo = dict(cfg["ppo"], **data.pop("ppo", {}))
    cfg.update(data)
    cfg["ppo"] = ppo
    return cfg


def check_config(cfg: dict) -> dict:
    """The run's settings, checked before anything is written: counts are integers >= 1, the seed >= 0."""
    for key in ("timesteps", "num_envs", "eval_every", "checkpoint_every"):
        cfg[key] = integer(cfg[key], key, minimum=1, error=OptionError)
    cfg["seed"] = integer(cfg["seed"], "seed", minimum=0, error=OptionError)
    cfg["message_scale"] = real_number(cfg["message_scale"], "message_scale", positive=True, error=OptionError)
    cfg["eval_seeds"] = check_seeds(cfg["eval_seeds"])
    if not isinstance(cfg["ppo"], dict):
        raise OptionError(f"config key 'ppo' must be a mapping of PPO arguments, got {cfg['ppo']!r}")
    return cfg


def evaluate_model(model, scenario, normalizer, seeds, message_scale: float = 1.0) -> dict:
    """Mean leaderboard metrics of the deterministic policy over ``seeds``."""
    from ftmas_env.metrics import mean_metrics
    from ftmas_env.policy import rollout
    from training.sb3_policy import SB3Policy

    norm = None
    if normalizer is not None:
        import copy

        norm = copy.copy(normalizer)  # shares the statistics, stops updating them
        norm.training = False
    policy = SB3Policy.from_model(model, scenario, norm, message_scale=message_scale)
    res = rollout(scenario, policy, seeds=list(seeds), record_every=10**9)
    return mean_metrics(res.metrics)


def _callbacks(cfg: dict, out: Path, scenario, venv):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class PeriodicEvaluation(BaseCallback):
        """Every ``eval_every`` timesteps: metrics on held-out seeds -> TensorBoard and eval.csv."""

        def __init__(self):
            super().__init__()
            self.next_at = 0

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                self.next_at = self.num_timesteps + cfg["eval_every"]
                normalizer = venv if cfg["normalize"] else None
                metrics = evaluate_model(self.model, scenario, normalizer, cfg["eval_seeds"], cfg["message_scale"])
                for k, v in metrics.items():
                    self.logger.record(f"eval/{k}", v)
                path = out / "eval.csv"
                new = not path.exists()
                with path.open("a", newline="") as f:
                    writer = csv.DictWriter(f, fieldnames=["timesteps", *metrics])
                    if new:
                        writer.writeheader()
                    writer.writerow({"timesteps": self.num_timesteps, **metrics})
            return True

    every = max(cfg["checkpoint_every"] // venv.num_envs, 1)
    checkpoints = CheckpointCallback(every, str(out / "checkpoints"), name_prefix="ppo",
                                     save_vecnormalize=cfg["normalize"])
    return [PeriodicEvaluation(), checkpoints]


def plot_learning_curve(out: Path) -> Path | None:
    """OUT/learning_curve.png from OUT/eval.csv (return and FTB success rate on the held-out seeds)."""
    path = out / "eval.csv"
    if not path.exists():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(path.open()))
    steps = [int(r["timesteps"]) for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps, [float(r["return"]) for r in rows], "o-", label="mean return (held-out seeds)")
    ax.set_xlabel("agent-steps")
    ax.set_ylabel("return per agent")
    ax2 = ax.twinx()
    ax2.plot(steps, [float(r["ftb_success_rate"]) for r in rows], "s--", color="tab:green", label="FTB success")
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_ylabel("FTB success rate")
    fig.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=90)
    plt.close(fig)
    return out / "learning_curve.png"


def _resume_files(resume: Path, normalize: bool) -> Path | None:
    """The VecNormalize statistics saved with checkpoint ``resume`` (None without normalization)."""
    if not resume.is_file():
        raise OptionError(f"--resume {resume}: no such checkpoint; give a .zip from OUT/checkpoints")
    if not normalize:
        return None
    parts = resume.stem.split("_")
    stats = resume.parent / f"ppo_vecnormalize_{parts[-2]}_steps.pkl" if len(parts) >= 3 else None
    if stats is None or not stats.is_file():
        raise OptionError(f"--resume {resume}: the VecNormalize statistics saved with it "
                          f"({stats.name if stats else 'ppo_vecnormalize_<steps>_steps.pkl'}) are missing; resume "
                          "from a checkpoint written by this trainer, or pass --no-normalize")
    return stats


def train(cfg: dict, out: str | Path, resume: str | Path | None = None, force: bool = False):
    """Train PPO as configured; returns the model. Writes everything into ``out``.

    An ``out`` that already holds a run is only written into with ``resume`` (continue it) or ``force``
    (start over and replace it); otherwise OptionError, and nothing is touched.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from ftmas_env import get_scenario
    from ftmas_env.vector import make_vec_env

    cfg = check_config(cfg)
    out = Path(out)
    existing = [name for name in RUN_FILES if (out / name).exists()]
    if existing and resume is None and not force:
        raise OptionError(f"{out} already holds a run ({', '.join(existing)}): pass --resume CHECKPOINT to "
                          "continue it, --force to replace it, or choose another --out")
    resume = None if resume is None else Path(resume)
    stats = None if resume is None else _resume_files(resume, cfg["normalize"])
    scenario = get_scenario(cfg["scenario"], **cfg["overrides"])
    venv = VecMonitor(make_vec_env(scenario, cfg["num_envs"], seed=cfg["seed"], message_scale=cfg["message_scale"]))
    out.mkdir(parents=True, exist_ok=True)
    if resume is not None:
        if stats is not None:
            venv = VecNormalize.load(str(stats), venv)
        model = PPO.load(resume, env=venv, device="cpu", tensorboard_log=str(out / "tb"))
    else:
        if cfg["normalize"]:
            venv = VecNormalize(venv, norm_obs=True, norm_reward=cfg["normalize_reward"], gamma=cfg["ppo"]["gamma"])
        try:
            model = PPO("MlpPolicy", venv, seed=cfg["seed"], device="cpu", tensorboard_log=str(out / "tb"),
                        verbose=0, **cfg["ppo"])
        except TypeError as exc:
            raise OptionError(f"config section 'ppo' holds an argument PPO does not take: {exc}") from None
    if resume is None:  # a fresh run (with --force over an old one) starts from an empty folder of run files
        for name in RUN_FILES + ("final_eval.json", "learning_curve.png"):
            target = out / name
            shutil.rmtree(target) if target.is_dir() else target.unlink(missing_ok=True)
    (out / "config.json").write_text(json.dumps(cfg, indent=2))
    remaining = cfg["timesteps"] - (model.num_timesteps if resume is not None else 0)
    model.learn(total_timesteps=max(remaining, 0), callback=_callbacks(cfg, out, scenario, venv),
                progress_bar=cfg["progress_bar"], reset_num_timesteps=resume is None, tb_log_name="ppo")
    model.save(out / "model.zip")
    if cfg["normalize"]:
        venv.save(str(out / "vecnormalize.pkl"))
    final = evaluate_model(model, scenario, venv if cfg["normalize"] else None, cfg["eval_seeds"],
                           cfg["message_scale"])
    (out / "final_eval.json").write_text(json.dumps(final, indent=2))
    plot_learning_curve(out)
    return model


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ftmas train ppo", description=__doc__.splitlines()[0])
    p.add_argument("--config", help="YAML or JSON file of defaults (keys of training.ppo.DEFAULTS)")
    p.add_argument("--scenario")
    p.add_argument("--timesteps", type=int, help="agent-steps to train for")
    p.add_argument("--num-envs", type=int, help="env copies (each holds N agents)")
    p.add_argument("--seed", type=int)
    p.add_argument("--normalize", action=argparse.BooleanOptionalAction, default=None,
                   help="VecNormalize observations and rewards (saved with the model)")
    p.add_argument("--eval-every", type=int)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--resume", help="a checkpoint .zip of this run to continue from")
    p.add_argument("--force", action="store_true", help="replace a run already in --out")
    p.add_argument("--out", required=True, help="output folder")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = load_config(args.config)
    for key in ("scenario", "timesteps", "num_envs", "seed", "normalize", "eval_every"):
        value = getattr(args, key)
        if value is not None:
            cfg[key] = value
    if args.no_progress:
        cfg["progress_bar"] = False
    train(cfg, args.out, resume=args.resume, force=args.force)
    print(json.dumps(json.loads((Path(args.out) / "final_eval.json").read_text()), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
