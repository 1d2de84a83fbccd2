"""BenchMARL's MAPPO, IPPO or MASAC on the batched engine: the route of a multi-agent library.

``ftmas train benchmarl --algorithm mappo --config training/configs/chain3-rl-mappo-v0.yaml --out OUT``

BenchMARL (built on TorchRL) trains one actor shared by the followers on their local features
(``training.torchrl_env.FTMASTorchEnv``: ``num_envs`` copies of the scenario as one batched TorchRL env, the
``PolicyInterface`` features normalized by running statistics (``normalize_observation``, default true), the reward
with potential-based shaping, divided by the running std of the discounted return with ``normalize_reward`` (default
false; as the stable-baselines3 route's key)).
``mappo``'s critic reads every follower's features (centralized training, decentralized execution), ``ippo``'s
only the follower's own, ``masac`` is the off-policy soft actor-critic with a centralized critic. The actor is
an MLP of ``actor_cells`` hidden units (``[]``: linear) for the Gaussian's mean (``training.benchmarl_actor``).
By default the actor is stable-baselines3's: the scale one free parameter per action (``free_scale``) through
BenchMARL's ``scale_mapping`` (``biased_softplus_S``: scale S where the parameter is 0), the mean's output layer
initialized orthogonally with gain ``actor_output_gain`` (0.01; the untrained actor acts near 0).
``free_scale: false`` and ``actor_output_gain: null`` give BenchMARL's own actor: the scale an output of the same
network, torch's default initialization (docs/LEARNING.md, "A multi-agent library", compares them on MAPPO and IPPO;
MASAC takes the same defaults, untested in training). The critic has ``critic_cells``, torch's default
initialization or, with ``critic_orthogonal``, stable-baselines3's (orthogonal, gains sqrt(2) and 1).
``timesteps`` and ``eval_every`` count agent-steps (BenchMARL's frames times N).
``benchmarl`` holds arguments of BenchMARL's ``ExperimentConfig`` (``lr``, ``gamma``, ``clip_grad_val``,
``on_policy_collected_frames_per_batch``, ...), ``algorithm_params`` those of the algorithm's config (``lmbda``,
``entropy_coef``, ...; over ``ALGORITHM_PARAMS``); a name either does not take is an error. ``normalize_advantage``
(MAPPO and IPPO; default: true for them) normalizes the advantages of each minibatch, as stable-baselines3's PPO
does (BenchMARL builds TorchRL's PPO loss without it).

The deterministic actor (the Gaussian's mean clipped to [-1, 1], or its tanh with ``use_tanh_normal``, with the
feature normalization folded in) is exported with ``torch.export`` (``OUT/policy.pt2``) beside ``OUT/config.json``;
``ExportedPolicy`` runs it through the Policy protocol, so ``ftmas evaluate`` and the leaderboard take the folder
like any model. ``OUT/eval.csv``
holds the held-out metrics every ``eval_every`` agent-steps; with ``keep_best`` the run's model is its best
evaluation (``selection_key``; kept in OUT/checkpoints/best.pt2), else the last. A run cannot be resumed.

With ``probes`` K > 1 the run first probes K training seeds, ``seed + PROBE_SEED_STRIDE * k`` for k < K (the first
is ``seed`` itself), each a run of ``probe_timesteps`` agent-steps evaluated as above, and then trains the seed
whose best probe evaluation ranks first (``probe_key``: the held-out FTB rate, then the return) for ``timesteps``
from scratch: a restart rule against the runs that stall, decided on the held-out seeds alone. OUT/probes.csv holds
every probe evaluation (its ``seed`` column the probed seed), OUT/probes.json the trained seed and each probe's
best evaluation; the agent-steps of the probes count in the run's time (train_time.json), not in eval.csv.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from ftmas_env.errors import OptionError
from ftmas_env.validation import real_number
from training.runs import (
    COMMON,
    EXPORTED_FILE,
    PROBES_CSV,
    PROBES_JSON,
    EvaluationSchedule,
    append_row,
    check_common,
    evaluate_policy,
    load_config,
    run_from_args,
    selection_key,
    start_run,
    trainer_parser,
)

ALGORITHMS = ("mappo", "ippo", "masac")
DEFAULTS = {**COMMON, "features": "relative", "messages": "offset", "message_scale": 2.0, "algorithm": "mappo",
            "timesteps": 1_000_000, "eval_every": 500_000, "shaping": 1.0, "actor_cells": [],
            "critic_cells": [64, 64], "critic_orthogonal": False, "free_scale": True, "actor_output_gain": 0.01,
            "keep_best": True, "normalize_advantage": None, "normalize_observation": True, "normalize_reward": False,
            "probes": 1, "probe_timesteps": 1_000_000,
            "benchmarl": {"lr": 3e-4, "gamma": 0.99, "on_policy_collected_frames_per_batch": 4096,
                          "on_policy_n_minibatch_iters": 5, "on_policy_minibatch_size": 1024},
            "algorithm_params": {}}
#: each algorithm's parameters unless the config's ``algorithm_params`` say otherwise: an initial scale of 0.135
#: (where the free parameter, or with ``free_scale: false`` the network's output, is 0); PPO's Gaussian unsquashed
#: (its samples clipped to the box, as SB3 does), SAC's squashed by tanh
_PPO_PARAMS = {"scale_mapping": "biased_softplus_0.135", "use_tanh_normal": False, "lmbda": 0.95}
ALGORITHM_PARAMS = {"mappo": _PPO_PARAMS, "ippo": _PPO_PARAMS,
                    "masac": {"scale_mapping": "biased_softplus_0.135", "use_tanh_normal": True}}
SECTIONS = ("benchmarl", "algorithm_params")
BEST_FILE = "best.pt2"
PROBE_SEED_STRIDE = 1000  # probe k of training seed s trains seed s + 1000 k: the seeds 0..999 probe disjoint sets


def _algorithm_config(name: str):
    from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig

    return {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}[name]


def _cells(value, field: str) -> list[int]:
    if not isinstance(value, list) or not all(isinstance(c, int) and not isinstance(c, bool) and c > 0
                                              for c in value):
        raise OptionError(f"{field} must be a list of positive layer widths ([] for a linear actor), got {value!r}")
    return value


def check_config(cfg: dict) -> dict:
    cfg = check_common(cfg, ("timesteps", "eval_every", "probes", "probe_timesteps"))
    if cfg["probes"] > 1 and cfg["seed"] >= PROBE_SEED_STRIDE:
        raise OptionError(f"seed must be below {PROBE_SEED_STRIDE} with probes > 1 (probe k trains seed "
                          f"seed + {PROBE_SEED_STRIDE} k), got {cfg['seed']}")
    if cfg["algorithm"] not in ALGORITHMS:
        raise OptionError(f"algorithm must be one of {ALGORITHMS}, got {cfg['algorithm']!r}")
    if cfg["residual"] is not None:
        raise OptionError("the BenchMARL route learns from scratch: set residual to null")
    cfg["shaping"] = real_number(cfg["shaping"], "shaping", minimum=0.0, error=OptionError)
    if cfg["actor_output_gain"] is not None:
        cfg["actor_output_gain"] = real_number(cfg["actor_output_gain"], "actor_output_gain", minimum=0.0,
                                               error=OptionError)
    cfg["actor_cells"], cfg["critic_cells"] = (_cells(cfg[k], k) for k in ("actor_cells", "critic_cells"))
    if cfg["normalize_advantage"] is None:
        cfg["normalize_advantage"] = cfg["algorithm"] != "masac"
    for key in ("free_scale", "critic_orthogonal", "keep_best", "normalize_advantage", "normalize_observation",
                "normalize_reward"):
        if not isinstance(cfg[key], bool):
            raise OptionError(f"{key} must be true or false, got {cfg[key]!r}")
    if cfg["normalize_advantage"] and cfg["algorithm"] == "masac":
        raise OptionError("normalize_advantage is PPO's (mappo, ippo): set it false for masac")
    for section in SECTIONS:
        if not isinstance(cfg[section], dict):
            raise OptionError(f"config key {section!r} must be a mapping, got {cfg[section]!r}")
    cfg["algorithm_params"] = {**ALGORITHM_PARAMS[cfg["algorithm"]], **cfg["algorithm_params"]}
    from benchmarl.experiment import ExperimentConfig

    for section, fields in (("benchmarl", ExperimentConfig.__dataclass_fields__),
                            ("algorithm_params", _algorithm_config(cfg["algorithm"]).__dataclass_fields__)):
        unknown = sorted(set(cfg[section]) - set(fields))
        if unknown:
            raise OptionError(f"config section {section!r} holds {unknown}, which BenchMARL's "
                              f"{'ExperimentConfig' if section == 'benchmarl' else cfg['algorithm']} does not take")
    if cfg["benchmarl"].get("share_policy_params", True) is not True:
        raise OptionError("benchmarl.share_policy_params must stay true: the followers share one actor, the one the "
                          "export runs for every follower")
    return cfg


def _linear_stack(mlp):
    """A plain torch module with the weights of BenchMARL's actor (a MultiAgentMLP shared by the agents): features
    (B, F) -> the network's outputs (B, 2 A)."""
    import copy

    single = copy.deepcopy(mlp._empty_net)
    mlp.params.to_module(single)  # the one parameter set of a shared network
    return single


def export_actor(policy, normalizer, action_dim: int, squashed: bool, path: Path) -> None:
    """``torch.export`` program of the interface's features (B, F) -> the deterministic action (B, A) of the BenchMARL
    ``policy``: clip(mean, -1, 1), or tanh(mean) if ``squashed`` (a TanhNormal on [-1, 1]), with VecNormalize's
    feature statistics folded in: f~ = clip((f - mean) / sqrt(var + eps), +-clip) (f~ = f where the normalizer does
    not normalize observations: mean 0, scale 1, no clip)."""
    import numpy as np
    import torch

    from training.exported import save_actor

    model = policy.module[0].module[0].module[0]  # ProbabilisticActor > (network, extractor) > network
    mlp = getattr(model, "mlp", None)
    if mlp is None:
        raise OptionError(f"the BenchMARL actor is a {type(model).__name__}: the export knows only MLP actors")
    if normalizer.norm_obs:
        stats = normalizer.obs_rms
        mean, scale, clip = stats.mean, (stats.var + normalizer.epsilon) ** 0.5, float(normalizer.clip_obs)
    else:
        F = normalizer.observation_space.shape[0]
        mean, scale, clip = np.zeros(F), np.ones(F), float("inf")

    class Actor(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = _linear_stack(mlp)
            self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
            self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
            self.clip = clip

        def forward(self, features: torch.Tensor) -> torch.Tensor:
            f = torch.clamp((features - self.mean) / self.scale, -self.clip, self.clip)
            mean = self.net(f)[..., :action_dim]
            return torch.tanh(mean) if squashed else torch.clamp(mean, -1.0, 1.0)

    save_actor(Actor(), mean.shape[0], path)


def _task(cfg: dict, settings: dict):
    """The BenchMARL task of the configured scenario (``training.benchmarl_task``)."""
    from training.benchmarl_task import FTMASTask

    return FTMASTask(name=str(cfg["scenario"]), config={
        "scenario": cfg["scenario"], "overrides": cfg["overrides"], "settings": settings, "shaping": cfg["shaping"],
        "gamma": cfg["benchmarl"].get("gamma", 0.99), "normalize_observation": cfg["normalize_observation"],
        "normalize_reward": cfg["normalize_reward"]})


def build_experiment(cfg: dict, settings: dict, n_agents: int, folder: Path, callbacks=()):
    """The BenchMARL ``Experiment`` of a checked config, its own files in ``folder``/checkpoints."""
    import torch
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    (folder / "checkpoints").mkdir(parents=True, exist_ok=True)  # BenchMARL's run files (its task, config, callbacks)
    experiment_config = ExperimentConfig.get_from_yaml()
    frames = -(-cfg["timesteps"] // n_agents)  # BenchMARL counts the batched env's frames: agent-steps / N
    for key, value in {"sampling_device": "cpu", "train_device": "cpu", "buffer_device": "cpu",
                       "max_n_frames": frames, "on_policy_n_envs_per_worker": cfg["num_envs"],
                       "off_policy_n_envs_per_worker": cfg["num_envs"], "evaluation": False, "render": False,
                       "loggers": [], "create_json": False, "checkpoint_interval": 0, "checkpoint_at_end": False,
                       "save_folder": str(folder / "checkpoints"), **cfg["benchmarl"]}.items():
        setattr(experiment_config, key, value)
    algorithm_config = _algorithm_config(cfg["algorithm"]).get_from_yaml()
    for key, value in cfg["algorithm_params"].items():
        setattr(algorithm_config, key, value)
    from training.benchmarl_actor import ActorMlpConfig, CriticMlpConfig

    model = ActorMlpConfig(num_cells=cfg["actor_cells"], layer_class=torch.nn.Linear, activation_class=torch.nn.Tanh,
                           free_scale=cfg["free_scale"], output_gain=cfg["actor_output_gain"])
    critic = (CriticMlpConfig if cfg["critic_orthogonal"] else MlpConfig)(
        num_cells=cfg["critic_cells"], layer_class=torch.nn.Linear, activation_class=torch.nn.Tanh)
    torch.manual_seed(cfg["seed"])
    experiment = Experiment(task=_task(cfg, settings), algorithm_config=algorithm_config, model_config=model,
                            critic_model_config=critic, seed=cfg["seed"], config=experiment_config,
                            callbacks=list(callbacks))
    if cfg["normalize_advantage"]:
        for loss in experiment.losses.values():
            loss.normalize_advantage = True  # TorchRL's ClipPPOLoss reads it at each minibatch
    return experiment


def probe_key(metrics: dict) -> tuple[float, float]:
    """How probes rank (``probes``): the held-out FTB success rate, then the mean return (which, unlike the tail RMS
    of ``selection_key``, ranks the probes that keep the bound on no held-out seed yet)."""
    return metrics["ftb_success_rate"], metrics["return"]


def _evaluated_run(cfg: dict, settings: dict, n_agents: int, folder: Path, files: Path, record) -> tuple:
    """Run one BenchMARL experiment of ``cfg`` (its own files in ``files``/checkpoints), its actor exported to the run
    ``folder``'s policy.pt2 and evaluated on the held-out seeds when due (``EvaluationSchedule`` every ``eval_every``
    agent-steps) and at the end, each evaluation passed to ``record(agent_steps, metrics)``; returns (the
    experiment, its last evaluation)."""
    from training.benchmarl_task import EveryBatch
    from training.exported import ExportedPolicy

    schedule, state = EvaluationSchedule(cfg["eval_every"]), {"normalizer": None}

    def evaluate(experiment) -> dict:
        normalizer, steps = state["normalizer"], int(experiment.total_frames) * n_agents
        export_actor(experiment.policy, normalizer, normalizer.venv.interface.action_dim,
                     cfg["algorithm_params"]["use_tanh_normal"], folder / EXPORTED_FILE)
        metrics = evaluate_policy(ExportedPolicy(folder), cfg["eval_seeds"])
        record(steps, metrics)
        if cfg["progress_bar"]:
            print(f"seed {cfg['seed']}, {steps} agent-steps: FTB {metrics['ftb_success_rate']:.2f}, "
                  f"return {metrics['return']:.4g}", flush=True)
        return metrics

    def periodic_evaluation(experiment) -> None:
        state["normalizer"] = experiment.collector.env.base_env.normalizer  # the features' running statistics
        if schedule.due(int(experiment.total_frames) * n_agents):
            evaluate(experiment)

    experiment = build_experiment(cfg, settings, n_agents, files, [EveryBatch(periodic_evaluation)])
    experiment.run()
    return experiment, evaluate(experiment)


def _probe(cfg: dict, settings: dict, n_agents: int, folder: Path) -> int:
    """The seed to train (``probes``): each probed seed's run of ``probe_timesteps``, its evaluations appended to
    ``folder``/probes.csv; ``folder``/probes.json the summary. Returns ``cfg["seed"]`` if ``probes`` is 1."""
    if cfg["probes"] == 1:
        return cfg["seed"]
    best = {}
    for k in range(cfg["probes"]):
        seed = cfg["seed"] + PROBE_SEED_STRIDE * k
        probe = dict(cfg, seed=seed, timesteps=cfg["probe_timesteps"])

        def record(steps: int, metrics: dict, seed=seed) -> None:
            append_row(folder / PROBES_CSV, {"seed": seed, "timesteps": steps, **metrics})
            if seed not in best or probe_key(metrics) > probe_key(best[seed]):
                best[seed] = metrics

        _evaluated_run(probe, settings, n_agents, folder, folder / "checkpoints" / f"probe-{seed}", record)
    chosen = max(best, key=lambda s: probe_key(best[s]))  # the first of equals: the lowest probe
    (folder / PROBES_JSON).write_text(json.dumps({
        "trained_seed": chosen, "probe_timesteps": cfg["probe_timesteps"],
        "probes": [{"seed": s, "best": m} for s, m in best.items()]}, indent=2))
    return chosen


def train(cfg: dict, out: str | Path, force: bool = False):
    """Train as configured (with ``probes`` > 1, the best-probed seed); returns the BenchMARL experiment."""
    cfg = check_config(cfg)  # before the heavy imports: a bad config is refused on any install
    run, scenario, settings = start_run(cfg, out, "benchmarl", force=force)
    N = scenario.n_agents
    with run.writing(dict(cfg, normalize=False)) as folder:
        trained = dict(cfg, seed=_probe(cfg, settings, N, folder))
        state = {"best": None}
        exported, best_file = folder / EXPORTED_FILE, folder / "checkpoints" / BEST_FILE

        def record(steps: int, metrics: dict) -> None:
            run.record(steps, metrics)
            if cfg["keep_best"] and (state["best"] is None or selection_key(metrics) > selection_key(state["best"])):
                best_file.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(exported, best_file)
                state["best"] = metrics

        experiment, final = _evaluated_run(trained, settings, N, folder, folder, record)
        if cfg["keep_best"] and selection_key(state["best"]) > selection_key(final):
            shutil.copyfile(best_file, exported)
            final = state["best"]  # its evaluation on the same seeds
        run.finish(final)
    return experiment


def build_parser():
    import sys

    return trainer_parser("ftmas train benchmarl", sys.modules[__name__], [
        ("--algorithm", {"choices": ALGORITHMS}),
        ("--timesteps", {"type": int, "help": "agent-steps of experience"})])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = load_config(args.config, DEFAULTS, sections=SECTIONS)
    return run_from_args(cfg, args, ("scenario", "algorithm", "timesteps", "seed"), train)


if __name__ == "__main__":
    raise SystemExit(main())
