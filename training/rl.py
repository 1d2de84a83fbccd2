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
(``OUT/eval.csv``), and ``OUT/learning_curve.png``. ``keep_best: true`` makes the run's model the best of its
periodic evaluations on the held-out seeds (``selection_key``; the last model's evaluation is one of them), kept in
``OUT/checkpoints`` as it goes; ``lr_schedule: linear`` lowers the learning rate linearly to 0 over the run.
``--resume OUT/checkpoints/CHECKPOINT.zip --out OUT`` continues the run in OUT (or, into a new folder, the run of
that checkpoint) with the settings it was started with (``_resume_files``). Timesteps count agent-steps (slots).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ftmas_env.errors import OptionError
from ftmas_env.validation import check_memory, integer, real_number
from training.runs import (
    CHECKPOINTS,
    COMMON,
    CONFIG_FILE,
    check_common,
    default_label,
    evaluate_model,
    load_config,
    policy_kwargs,
    run_from_args,
    selection_key,
    start_run,
    trainer_parser,
)
from training.sb3_policy import ALGORITHMS, algorithm_class, load_run, model_format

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
            "checkpoint_every": 50_000, "init_from": None, "shaping": 0.0, "keep_best": False,
            "lr_schedule": "constant", **ALGORITHM_DEFAULTS}
LR_SCHEDULES = ("constant", "linear")
#: the files of the best evaluated model of a ``keep_best`` run, in OUT/checkpoints
BEST_MODEL, BEST_STATS, BEST_METRICS = "best.zip", "best_vecnormalize.pkl", "best.json"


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
        raise OptionError(f"config file {path} is for {wrong} (it, or a config it is based on, sets 'algorithm' or "
                          f"a {wrong!r} section); run it with ftmas train {wrong}, or make it a {algorithm} config")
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
    cfg[algorithm] = check_section(cfg[algorithm], algorithm)
    if not isinstance(cfg["keep_best"], bool):
        raise OptionError(f"config key 'keep_best' must be true or false, got {cfg['keep_best']!r}")
    if cfg["lr_schedule"] not in LR_SCHEDULES:
        raise OptionError(f"config key 'lr_schedule' must be one of {LR_SCHEDULES}, got {cfg['lr_schedule']!r}")
    if cfg["init_from"] and cfg["lr_schedule"] != "constant":
        raise OptionError(f"lr_schedule: {cfg['lr_schedule']} does not apply to an init_from run, which goes on with "
                          "its source model's learning rate: remove one of them")
    return cfg


def _number(value, field: str, **limits) -> float:
    """A real number within ``limits`` (those of ``real_number``); text, as YAML reads 3e-4, is named as such."""
    if isinstance(value, str):
        raise OptionError(f"{field} must be a number, got the text {value!r} (YAML reads 3e-4 as text: write "
                          "3.0e-4)")
    return real_number(value, field, error=OptionError, **limits)


def _fraction(value, field: str, low_open: bool = True) -> float:
    """A number in (0, 1] (``low_open``) or [0, 1]."""
    x = _number(value, field, minimum=0.0)
    if x > 1 or (low_open and x == 0):
        raise OptionError(f"{field} must be in {'(0' if low_open else '[0'}, 1], got {value!r}")
    return x


SECTION_RULES = {
    "learning_rate": lambda v, f: _number(v, f, positive=True),
    "gamma": _fraction, "tau": _fraction, "gae_lambda": lambda v, f: _fraction(v, f, low_open=False),
    "clip_range": lambda v, f: _number(v, f, positive=True),
    "batch_size": lambda v, f: integer(v, f, minimum=1, error=OptionError),
    "n_steps": lambda v, f: integer(v, f, minimum=1, error=OptionError),
    "n_epochs": lambda v, f: integer(v, f, minimum=1, error=OptionError),
    "buffer_size": lambda v, f: integer(v, f, minimum=1, error=OptionError),
    "learning_starts": lambda v, f: integer(v, f, minimum=0, error=OptionError),
}


def check_section(section: dict, algorithm: str) -> dict:
    """The SB3 arguments of a config's ``algorithm`` section with the ranges of SECTION_RULES, and
    ``policy_kwargs.net_arch``, checked (an OptionError names ``ALGORITHM.KEY``); SB3 refuses unknown keys."""
    out = dict(section)
    for key, rule in SECTION_RULES.items():
        if key in out:
            out[key] = rule(out[key], f"{algorithm}.{key}")
    if algorithm == "ppo" and out.get("batch_size") == 1:
        raise OptionError("ppo.batch_size must be at least 2 (PPO normalizes the advantages of a minibatch)")
    kwargs = out.get("policy_kwargs", {})
    if not isinstance(kwargs, dict):
        raise OptionError(f"{algorithm}.policy_kwargs must be a mapping of policy arguments, got {kwargs!r}")
    if "net_arch" in kwargs:
        arch = _net_arch(kwargs["net_arch"], f"{algorithm}.policy_kwargs.net_arch")
        out["policy_kwargs"] = dict(kwargs, net_arch=arch)
    return out


def _net_arch(arch, field: str):
    """Layer widths: a list of integers >= 1, or a mapping of such lists (``pi``, ``vf``, ``qf``)."""
    if isinstance(arch, dict):
        return {key: _net_arch(widths, f"{field}.{key}") for key, widths in arch.items()}
    if not isinstance(arch, list):
        raise OptionError(f"{field} must be a list of layer widths (or a mapping of them), got {arch!r}")
    return [integer(w, f"{field}[{i}]", minimum=1, error=OptionError) for i, w in enumerate(arch)]


def check_buffer(cfg: dict, venv) -> None:
    """OptionError if an off-policy learner's replay buffer (``buffer_size`` transitions of the features,
    next features, action, reward and flags, float32) would not fit in memory (``check_memory``)."""
    algorithm = cfg["algorithm"]
    size = cfg[algorithm].get("buffer_size")
    if size is None:
        return
    obs, act = venv.observation_space.shape[0], venv.action_space.shape[0]
    check_memory(max(size, venv.num_envs) * (2 * obs + act + 3) * 4, f"{algorithm}.buffer_size = {size} "
                 f"transitions of ({obs},) features", "lower buffer_size", error=OptionError)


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


class BestModel:
    """The best evaluated model of a ``keep_best`` run (``selection_key``), kept in OUT/checkpoints (BEST_MODEL, its
    VecNormalize statistics BEST_STATS, its metrics and timesteps BEST_METRICS), so that a resumed run goes on
    comparing with it."""

    def __init__(self, checkpoints: Path, resumed_at: int | None = None):
        """``resumed_at``: the timesteps of the checkpoint a resumed run goes on from; a best model kept after it
        belongs to the continuation that the resume abandons, and is forgotten."""
        self.folder = checkpoints
        path = checkpoints / BEST_METRICS
        self.record = json.loads(path.read_text()) if path.is_file() else None
        if self.record is not None and resumed_at is not None and self.record["timesteps"] > resumed_at:
            self.record = None

    def offer(self, metrics: dict, timesteps: int, model, normalizer) -> None:
        """Keep ``model`` (and ``normalizer``) if its ``metrics`` beat the best so far (a tie keeps the earlier)."""
        if self.record is not None and selection_key(metrics) <= selection_key(self.record["metrics"]):
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        model.save(self.folder / BEST_MODEL)
        if normalizer is not None:
            normalizer.save(str(self.folder / BEST_STATS))
        self.record = {"metrics": metrics, "timesteps": timesteps}
        (self.folder / BEST_METRICS).write_text(json.dumps(self.record, indent=2))


def _callbacks(cfg: dict, run, venv, best: BestModel | None):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class PeriodicEvaluation(BaseCallback):
        """On the run's schedule (every ``eval_every`` timesteps): held-out metrics -> TensorBoard, eval.csv (and
        the best model so far, with ``keep_best``)."""

        def _on_step(self) -> bool:
            if run.evaluation_due(self.num_timesteps):
                normalizer = venv if cfg["normalize"] else None
                metrics = evaluate_model(self.model, venv.get_attr("interface")[0], normalizer, cfg["eval_seeds"])
                for k, v in metrics.items():
                    self.logger.record(f"eval/{k}", v)
                run.record(self.num_timesteps, metrics)
                if best is not None:
                    best.offer(metrics, self.num_timesteps, self.model, normalizer)
            return True

    every = max(cfg["checkpoint_every"] // venv.num_envs, 1)
    checkpoints = CheckpointCallback(every, str(run.checkpoints), name_prefix=cfg["algorithm"],
                                     save_vecnormalize=cfg["normalize"], save_replay_buffer=False)
    return [PeriodicEvaluation(), checkpoints]


RESUME_FREE = ("timesteps", "progress_bar", "eval_every", "checkpoint_every", "label")  # may change on resume


def _resume_files(resume: Path, cfg: dict, out: Path) -> Path | None:
    """The VecNormalize statistics saved with checkpoint ``resume`` (None without normalization), once it is
    known to be a checkpoint of the run in ``out`` with this run's scenario and settings (all but
    RESUME_FREE). A checkpoint of another run is refused, also into a new folder: ``init_from`` starts a
    new run from another run's model."""
    if not resume.is_file():
        raise OptionError(f"--resume {resume}: no such checkpoint; give a .zip from OUT/checkpoints")
    if resume.name == BEST_MODEL:
        raise OptionError(f"--resume {resume}: that is the best model a keep_best run kept, not a checkpoint to go on "
                          f"from; give one of OUT/checkpoints/{cfg['algorithm']}_<steps>_steps.zip")
    run = resume.resolve().parent.parent
    if resume.resolve().parent.name != CHECKPOINTS or not (run / CONFIG_FILE).is_file():
        raise OptionError(f"--resume {resume}: not a checkpoint of a run (a .zip in OUT/checkpoints, beside "
                          f"OUT/config.json); give one from {out / 'checkpoints'}")
    if run != out.resolve():
        where = (f"give one from {out / 'checkpoints'}" if out.is_dir() and any(out.iterdir()) else
                 f"continue that run with --out {run}, or start a new run from its model with init_from: {run}")
        raise OptionError(f"--resume {resume} is a checkpoint of the run in {run}, not of --out {out}: {where}")
    _check_same_run(resume, _run_config(run / CONFIG_FILE), cfg)
    if not cfg["normalize"]:
        return None
    parts = resume.stem.split("_")
    stats = resume.parent / f"{cfg['algorithm']}_vecnormalize_{parts[-2]}_steps.pkl" if len(parts) >= 3 else None
    if stats is None or not stats.is_file():
        raise OptionError(f"--resume {resume}: the VecNormalize statistics saved with it "
                          f"({stats.name if stats else cfg['algorithm'] + '_vecnormalize_<steps>_steps.pkl'}) are "
                          "missing; resume from a checkpoint written by this trainer")
    return stats


def _run_config(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise OptionError(f"{path} is not a readable training config ({exc}): resume a run of this trainer") from None
    if not isinstance(data, dict):
        raise OptionError(f"{path} does not hold a training config (a mapping): resume a run of this trainer")
    return data


def _check_same_run(resume: Path, recorded: dict, cfg: dict) -> None:
    """OptionError if ``cfg`` differs from the config of the run of checkpoint ``resume`` other than in
    RESUME_FREE (a key the run's config lacks has its DEFAULTS value)."""
    for key, value in cfg.items():
        theirs = recorded.get(key, DEFAULTS.get(key))
        if key not in RESUME_FREE and json.loads(json.dumps(theirs)) != json.loads(json.dumps(value)):
            raise OptionError(f"--resume {resume}: its run has {key} = {json.dumps(theirs)}, this one "
                              f"{json.dumps(value)}; resume with the run's own config (its config.json), or start "
                              "a new run")


def _init_files(cfg: dict):
    """(model.zip, vecnormalize.pkl or None, its label) of the ``init_from`` run, checked against this run's
    settings."""
    model, stats, source, _ = load_run(cfg["init_from"])
    source_format = model_format(source)
    if source_format != cfg["algorithm"]:
        raise OptionError(f"init_from {cfg['init_from']}: its model is a {source_format} model, this run "
                          f"trains {cfg['algorithm']}; they must agree")
    for key in ("scenario", "features", "messages", "message_scale", "residual"):
        if source.get(key, DEFAULTS.get(key)) != cfg[key]:
            raise OptionError(f"init_from {cfg['init_from']}: its {key} is {source.get(key)!r}, this run's is "
                              f"{cfg[key]!r}; they must agree")
    if (stats is not None) != cfg["normalize"]:
        raise OptionError(f"init_from {cfg['init_from']}: it observes {'normalized' if stats else 'raw'} "
                          f"observations, this run has normalize: {str(cfg['normalize']).lower()}; they must agree")
    return model, stats, default_label(source)


def train(cfg: dict, out: str | Path, resume: str | Path | None = None, force: bool = False):
    """Train as configured (``cfg["algorithm"]``); returns the model. Writes everything into ``out``.

    An ``out`` that already holds a run is only written into with ``resume`` (a checkpoint of that run, to
    continue it) or ``force`` (a new run, swapped in once complete); otherwise OptionError, and nothing is
    touched (``training.runs.RunFolder``).
    """
    cfg = check_config(cfg)  # before the imports: a bad config is refused on any install
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from training.learning_env import LearningVecEnv
    from training.sb3_policy import warn_unpickle

    run, scenario, settings = start_run(cfg, out, cfg["algorithm"], resume is not None, force)
    resume = None if resume is None else Path(resume)
    stats = None if resume is None else _resume_files(resume, cfg, run.out)
    start = None
    if resume is None and cfg["init_from"]:
        start, stats, source_label = _init_files(cfg)
        warn_unpickle([start, stats])
        cfg["label"] = cfg["label"] or f"{source_label}, fine-tuned with {cfg['algorithm']}"
    cls = algorithm_class(cfg["algorithm"])
    venv = VecMonitor(LearningVecEnv(scenario, cfg["num_envs"], seed=cfg["seed"], settings=settings,
                                     shaping=cfg["shaping"], gamma=cfg[cfg["algorithm"]].get("gamma", 0.99)))
    check_buffer(cfg, venv)
    if stats is not None:
        venv = VecNormalize.load(str(stats), venv)
        venv.norm_reward = cfg["normalize_reward"]
    elif cfg["normalize"]:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=cfg["normalize_reward"],
                            gamma=cfg[cfg["algorithm"]]["gamma"])
    tb = str(run.path / "tb")
    if resume is not None or start is not None:
        model = cls.load(resume or start, env=venv, device="cpu", tensorboard_log=tb)
        if resume is None:
            model.set_random_seed(cfg["seed"])
    else:
        kwargs = algorithm_kwargs(cfg[cfg["algorithm"]], venv.action_space.shape[0])
        if cfg["lr_schedule"] == "linear":  # from the configured rate to 0 over the run
            from stable_baselines3.common.utils import LinearSchedule

            kwargs["learning_rate"] = LinearSchedule(kwargs.get("learning_rate", 3e-4), 0.0, 1.0)
        try:
            model = cls("MlpPolicy", venv, seed=cfg["seed"], device="cpu", tensorboard_log=tb, verbose=0, **kwargs)
        except TypeError as exc:
            raise OptionError(f"config section {cfg['algorithm']!r} holds an argument "
                              f"{cfg['algorithm'].upper()} does not take: {exc}") from None
    with run.writing(cfg):
        if resume is not None:
            run.forget_evaluations_after(model.num_timesteps)
        remaining = cfg["timesteps"] - (model.num_timesteps if resume is not None else 0)
        best = BestModel(run.checkpoints, model.num_timesteps if resume is not None else None) if cfg["keep_best"] \
            else None
        model.learn(total_timesteps=max(remaining, 0), callback=_callbacks(cfg, run, venv, best),
                    progress_bar=cfg["progress_bar"], reset_num_timesteps=resume is None,
                    tb_log_name=cfg["algorithm"])
        normalizer = venv if cfg["normalize"] else None
        final = evaluate_model(model, venv.get_attr("interface")[0], normalizer, cfg["eval_seeds"])
        if best is None:
            run.finish(final, model, normalizer, model.num_timesteps)
            return model
        best.offer(final, model.num_timesteps, model, normalizer)
        run.record(model.num_timesteps, final)  # the last model's evaluation; the run's model is the best one
        kept = cls.load(run.checkpoints / BEST_MODEL, device="cpu")
        stats = VecNormalize.load(str(run.checkpoints / BEST_STATS), venv.venv) if cfg["normalize"] else None
        run.finish(dict(best.record["metrics"], kept_timesteps=best.record["timesteps"]), kept, stats)
    return kept


def build_parser(algorithm: str):
    import sys

    return trainer_parser(f"ftmas train {algorithm}", sys.modules[__name__], [
        ("--timesteps", {"type": int, "help": "agent-steps to train for"}),
        ("--num-envs", {"type": int, "help": "env copies (each holds N agents)"}),
        ("--normalize", {"action": argparse.BooleanOptionalAction, "default": None,
                         "help": "VecNormalize observations and rewards (saved with the model)"}),
        ("--eval-every", {"type": int}),
        ("--resume", {"help": "a checkpoint .zip in OUT/checkpoints of the --out run, to continue it"})])


def main(argv: list[str] | None = None, algorithm: str = "ppo") -> int:
    args = build_parser(algorithm).parse_args(argv)
    cfg = config_for(algorithm, args.config)
    return run_from_args(cfg, args, ("scenario", "timesteps", "num_envs", "seed", "normalize", "eval_every"), train,
                         resume=args.resume)


if __name__ == "__main__":
    import sys

    raise SystemExit(main(sys.argv[2:], sys.argv[1]) if len(sys.argv) > 1 else main(["--help"]))
