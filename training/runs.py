"""What every trainer shares: its config file, its run folder, held-out evaluation and the learning curve.

A run folder holds ``model.zip`` (an SB3 model), ``config.json`` (everything needed to rebuild the
policy: scenario, overrides, algorithm, interface settings), ``vecnormalize.pkl`` (the observation
statistics), ``eval.csv`` (the leaderboard's metrics on held-out seeds during training),
``final_eval.json`` and ``learning_curve.png``.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

from ftmas_env.errors import OptionError
from ftmas_env.seeding import HELD_OUT_SEEDS, SUITE_SEED_START, check_seeds
from ftmas_env.validation import check_keys, integer, real_number
from training.interface import FEATURES, MESSAGES, RESIDUAL_BASES, SETTINGS

EVAL_SEEDS = tuple(HELD_OUT_SEEDS[:8])  # episode seeds; training draws from streams disjoint from them
RUN_FILES = ("model.zip", "policy.pt2", "config.json", "eval.csv", "vecnormalize.pkl", "checkpoints", "final_eval.json",
             "learning_curve.png", "train_time.json", "open_loop.npz")
COMMON = {"scenario": "paper-rl-v0", "overrides": {}, "num_envs": 16, "seed": 0, "eval_every": 20_000,
          "eval_seeds": list(EVAL_SEEDS), "progress_bar": True, "label": None, **SETTINGS}


def load_config(path: str | Path | None, defaults: dict, sections: tuple[str, ...] = ()) -> dict:
    """``defaults`` updated by a YAML or JSON file; the mapping-valued ``sections`` merge key by key."""
    cfg = json.loads(json.dumps(defaults))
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
    if not isinstance(data, dict):
        raise OptionError(f"config file {path} must hold a mapping of settings, got {type(data).__name__}")
    check_keys(data, defaults, f"config file {path}", error=OptionError)
    for name in sections:
        if name in data:
            if not isinstance(data[name], dict):
                raise OptionError(f"config key {name!r} must be a mapping of arguments, got {data[name]!r}")
            cfg[name].update(data.pop(name))
    cfg.update(data)
    return cfg


def check_common(cfg: dict, counts: tuple[str, ...]) -> dict:
    """The shared settings, checked before anything is written: ``counts`` are integers >= 1, the seed >= 0,
    the eval seeds no suite seeds, the interface settings known."""
    for key in counts:
        cfg[key] = integer(cfg[key], key, minimum=1, error=OptionError)
    cfg["seed"] = integer(cfg["seed"], "seed", minimum=0, error=OptionError)
    cfg["message_scale"] = real_number(cfg["message_scale"], "message_scale", positive=True, error=OptionError)
    cfg["residual_scale"] = real_number(cfg["residual_scale"], "residual_scale", positive=True, error=OptionError)
    cfg["eval_seeds"] = check_eval_seeds(cfg["eval_seeds"])
    for key, allowed in (("features", FEATURES), ("messages", MESSAGES), ("residual", RESIDUAL_BASES + (None,))):
        if cfg[key] not in allowed:
            raise OptionError(f"config key {key!r} must be one of {allowed}, got {cfg[key]!r}")
    if not isinstance(cfg["overrides"], dict):
        raise OptionError(f"config key 'overrides' must be a mapping of scenario fields, got {cfg['overrides']!r}")
    return cfg


def check_eval_seeds(seeds) -> list[int]:
    """The episode seeds of held-out evaluation during training: OptionError for any suite seed
    (>= SUITE_SEED_START), which are the leaderboard's test data."""
    seeds = check_seeds(seeds)
    suite = [s for s in seeds if s >= SUITE_SEED_START]
    if suite:
        raise OptionError(f"eval_seeds must not hold the suites' episode seeds ({SUITE_SEED_START} and up, the "
                          f"leaderboard's test data), got {suite}: evaluate during training on the held-out seeds "
                          f"{HELD_OUT_SEEDS.start}..{HELD_OUT_SEEDS.stop - 1}")
    return seeds


ACTIVATIONS = ("tanh", "relu", "elu")


def policy_kwargs(kwargs: dict) -> dict:
    """SB3 ``policy_kwargs`` from a config's: ``activation_fn`` given by name (one of ACTIVATIONS)."""
    import torch

    out = dict(kwargs)
    if "activation_fn" in out:
        name = out["activation_fn"]
        if name not in ACTIVATIONS:
            raise OptionError(f"policy_kwargs.activation_fn must be one of {ACTIVATIONS}, got {name!r}")
        out["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}[name]
    return out


def default_label(cfg: dict) -> str:
    """What a model uses, as the leaderboard shows it: learned, residual on <base>, imitation of <teacher>."""
    if cfg.get("label"):
        return str(cfg["label"])
    if cfg.get("residual"):
        return f"residual on {cfg['residual']}"
    return "learned"


def start_run(cfg: dict, out, resume=None, force: bool = False):
    """(out as a Path, the scenario, the interface settings) of a checked config; OptionError if ``out``
    already holds a run and neither ``resume`` nor ``force`` was given (nothing is written)."""
    from ftmas_env import get_scenario

    out = Path(out)
    guard_out(out, resume, force)
    scenario = get_scenario(cfg["scenario"], **cfg["overrides"])
    return out, scenario, {key: cfg[key] for key in SETTINGS}


def trainer_parser(prog: str, module, extra=()):
    """The command line of a trainer: --config, --scenario, --seed or --seeds, ``extra`` (name, kwargs) pairs,
    --no-progress, --force, --out."""
    import argparse

    p = argparse.ArgumentParser(prog=prog, description=module.__doc__.splitlines()[0])
    p.add_argument("--config", help=f"YAML or JSON file of defaults (keys of {module.__name__}.DEFAULTS)")
    p.add_argument("--scenario")
    seed = p.add_mutually_exclusive_group()
    seed.add_argument("--seed", type=int)
    seed.add_argument("--seeds", type=int, nargs="+", help="train one run per seed, one after another, into "
                      "OUT/seed-S (the same config, only the seed changed)")
    for name, kwargs in extra:
        p.add_argument(name, **kwargs)
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.add_argument("--force", action="store_true", help="replace a run already in --out")
    p.add_argument("--out", required=True, help="output folder")
    return p


def run_from_args(cfg: dict, args, keys: tuple[str, ...], train, **train_kwargs) -> int:
    """The command line of a trainer: ``cfg`` updated by the given ``keys`` of ``args`` (and
    ``--no-progress``), trained into ``args.out`` (with ``--seeds``: one run per seed into ``OUT/seed-S``,
    one after another), each final evaluation printed."""
    for key in keys:
        value = getattr(args, key)
        if value is not None:
            cfg[key] = value
    if args.no_progress:
        cfg["progress_bar"] = False
    seeds = getattr(args, "seeds", None)
    if seeds is None:
        runs = [(cfg, Path(args.out))]
    else:
        seeds = list(dict.fromkeys(integer(s, "--seeds", minimum=0, error=OptionError) for s in seeds))
        runs = [(dict(cfg, seed=s), Path(args.out) / f"seed-{s}") for s in seeds]
    for run_cfg, out in runs:
        timed_train(train, run_cfg, out, force=args.force, **train_kwargs)
        print(json.dumps({"out": str(out), **json.loads((out / "final_eval.json").read_text())}, indent=2))
    return 0


def timed_train(train, cfg: dict, out: Path, **train_kwargs):
    """``train(cfg, out, ...)``, then OUT/train_time.json: wall and CPU seconds of this process and its
    children, with the machine (the times of one run; alone on the machine only if nothing else ran)."""
    import os
    import platform
    import time

    wall, cpu = time.perf_counter(), _cpu_seconds()
    result = train(cfg, out, **train_kwargs)
    record = {"wall_s": round(time.perf_counter() - wall, 1), "cpu_s": round(_cpu_seconds() - cpu, 1),
              "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
                         f"Python {platform.python_version()}"}
    (Path(out) / "train_time.json").write_text(json.dumps(record, indent=2))
    return result


def _cpu_seconds() -> float:
    import resource

    return sum(getattr(resource.getrusage(who), f) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
               for f in ("ru_utime", "ru_stime"))


def guard_out(out: Path, resume, force: bool) -> None:
    """OptionError if ``out`` already holds a run and neither ``resume`` nor ``force`` was given."""
    existing = [name for name in RUN_FILES if (out / name).exists()]
    if existing and resume is None and not force:
        raise OptionError(f"{out} already holds a run ({', '.join(existing)}): pass --resume CHECKPOINT to "
                          "continue it, --force to replace it, or choose another --out")


def clear_out(out: Path) -> None:
    """Remove the run files of an earlier run in ``out`` (a fresh run starts from an empty folder)."""
    for name in RUN_FILES:
        target = out / name
        shutil.rmtree(target) if target.is_dir() else target.unlink(missing_ok=True)


def evaluate_policy(policy, seeds) -> dict:
    """Mean leaderboard metrics of a Policy (with a ``scenario``) over episode ``seeds``."""
    from ftmas_env.metrics import mean_metrics
    from ftmas_env.policy import rollout

    return mean_metrics(rollout(policy.scenario, policy, seeds=list(seeds), record_every=10**9).metrics)


def evaluate_model(model, interface, normalizer, seeds) -> dict:
    """Mean leaderboard metrics of the deterministic policy of an SB3 model over episode ``seeds``."""
    import copy

    from training.interface import PolicyInterface
    from training.sb3_policy import SB3Policy

    norm = None
    if normalizer is not None:
        norm = copy.copy(normalizer)  # shares the statistics, stops updating them
        norm.training = False
    fresh = PolicyInterface(interface.scenario, **interface.settings)  # the training env keeps its base's state
    return evaluate_policy(SB3Policy.from_model(model, fresh, norm), seeds)


def append_eval(out: Path, timesteps: int, metrics: dict) -> None:
    """One row of OUT/eval.csv."""
    path = out / "eval.csv"
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["timesteps", *metrics])
        if new:
            writer.writeheader()
        writer.writerow({"timesteps": timesteps, **metrics})


def finish(out: Path, model, interface, normalizer, cfg: dict) -> dict:
    """Save the model and its statistics, evaluate it on the held-out seeds, plot the learning curve."""
    model.save(out / "model.zip")
    if normalizer is not None:
        normalizer.save(str(out / "vecnormalize.pkl"))
    final = evaluate_model(model, interface, normalizer, cfg["eval_seeds"])
    (out / "final_eval.json").write_text(json.dumps(final, indent=2))
    plot_learning_curve(out)
    return final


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
