"""What every trainer shares: its config file, its run folder, held-out evaluation and the learning curve.

A run folder holds ``.ftmas-run`` (the run marker: the trainer, and whether the run is complete),
``model.zip`` (an SB3 model), ``config.json`` (everything needed to rebuild the policy: scenario,
overrides, the ``trainer`` that made the run, the SB3 class of model.zip (``model_format``), interface
settings, and ``normalize``: whether the model observes through ``vecnormalize.pkl``, the observation
statistics), ``eval.csv`` (the leaderboard's metrics on held-out seeds during training), ``final_eval.json``,
``learning_curve.png`` and ``train_time.json``. A trainer writes only into a new or empty folder, replaces
(``--force``) only a run a trainer wrote, and only once the new run is complete (``RunFolder``).

``RunFolder`` owns this format: every file name is one of the constants below, and every trainer writes its
run through the same skeleton: ``start_run`` (the folder and the scenario), ``RunFolder.writing`` (the config
with its trainer and label, the marker, the times), ``RunFolder.evaluation_due`` (one schedule rule for every
trainer) with ``RunFolder.record``, and ``RunFolder.finish`` (the model, its statistics, the final evaluation,
the learning curve).
"""

from __future__ import annotations

import contextlib
import csv
import json
import shutil
from pathlib import Path

from ftmas_env.errors import OptionError, suggest
from ftmas_env.seeding import HELD_OUT_SEEDS, SUITE_SEED_START, check_seeds
from ftmas_env.validation import check_keys, integer, real_number
from training.interface import FEATURES, MESSAGES, RESIDUAL_BASES, SETTINGS

EVAL_SEEDS = tuple(HELD_OUT_SEEDS[:8])  # episode seeds; training draws from streams disjoint from them
MARKER = ".ftmas-run"  # {"trainer": NAME, "status": "incomplete" | "complete"}, written by every trainer
MODEL_FILE, EXPORTED_FILE = "model.zip", "policy.pt2"  # an SB3 model, an exported actor (torch.export)
STATS_FILE = "vecnormalize.pkl"  # the observation statistics of a model with normalize: true
CONFIG_FILE = "config.json"
EVAL_FILE, FINAL_FILE, CURVE_FILE = "eval.csv", "final_eval.json", "learning_curve.png"
TIMES_FILE, CHECKPOINTS = "train_time.json", "checkpoints"
PROBES_CSV, PROBES_JSON = "probes.csv", "probes.json"  # the seed probes of a BenchMARL run (its ``probes``)
RUN_FILES = (MARKER, MODEL_FILE, EXPORTED_FILE, CONFIG_FILE, EVAL_FILE, STATS_FILE, CHECKPOINTS, "tb", FINAL_FILE,
             CURVE_FILE, TIMES_FILE, "open_loop.npz", PROBES_CSV, PROBES_JSON)
LEGACY_KEYS = ("scenario", "overrides", "num_envs", "seed", "eval_every", "eval_seeds")  # in every trainer's config
TRAINER_OUTPUTS = (MODEL_FILE, EXPORTED_FILE, EVAL_FILE, FINAL_FILE)
RESUMABLE = ("ppo", "sac", "td3")  # the trainers with --resume
COMMON = {"scenario": "paper-rl-v0", "overrides": {}, "num_envs": 16, "seed": 0, "eval_every": 20_000,
          "eval_seeds": list(EVAL_SEEDS), "progress_bar": True, "label": None, **SETTINGS}


CONFIGS = Path(__file__).resolve().parent / "configs"  # the shipped training configs, installed with the package


CONFIG_SUFFIXES = ("", ".yaml", ".yml", ".json")  # how a config's name may be given: with or without its suffix


def _named(folder: Path, name: str) -> list[Path]:
    """The files ``name`` may mean in ``folder``: the name as given, then with each config suffix."""
    return [folder / f"{name}{suffix}" for suffix in CONFIG_SUFFIXES]


def _shipped(name: str) -> Path | None:
    """The shipped config of that name (``chain3-ars-v0`` for ``training/configs/chain3-ars-v0.yaml``), or None."""
    return next((path for path in _named(CONFIGS, name) if path.is_file()), None)


def _shipped_names() -> list[str]:
    return sorted(f.stem for f in CONFIGS.glob("*.yaml"))


def config_path(name: str | Path) -> Path:
    """A config file: the path given, or else a shipped config by its name (``_shipped``)."""
    path = Path(name)
    if path.exists() or len(path.parts) != 1:
        return path
    return _shipped(path.name) or path


#: keys a run's config.json holds beside the trainer's settings (RunFolder and the trainers write them): a run's
#: own config.json (it names its ``trainer``) may be given as --config, and these keys are then left out
RECORDED_KEYS = ("trainer", "model_format", "normalize", "algorithm")
BASE_KEY = "base"  # a config key: the config this one changes (docs/LEARNING.md's one-factor experiments)


def _read_config(path: Path, where: str) -> dict:
    """The mapping the YAML or JSON config file ``path`` holds; ``where`` names it in errors."""
    import yaml

    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise OptionError(f"{where} is not UTF-8 text; save it as UTF-8") from None
    except OSError as exc:
        shipped = f" (nor a shipped config: {', '.join(_shipped_names())})" if len(path.parts) == 1 else ""
        raise OptionError(f"{where} cannot be read: {exc.strerror}{shipped}") from None
    try:
        data = (yaml.safe_load(text) or {}) if path.suffix in (".yaml", ".yml") else json.loads(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise OptionError(f"{where} does not parse: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise OptionError(f"{where} must hold a mapping of settings, got {type(data).__name__}")
    return data


def _base_path(base, path: Path, where: str) -> Path:
    """The file that ``base`` (the value of ``path``'s ``base`` key) names: a file beside ``path`` (the name as
    given, or with a config suffix), or else, for a bare name, the shipped config of that name."""
    if not isinstance(base, str) or not base.strip():
        raise OptionError(f"{where}: {BASE_KEY!r} must name a config file (a path beside it or a shipped config's "
                          f"name), got {base!r}")
    for candidate in _named(path.parent, base):
        if candidate.is_file():
            return candidate
        if candidate.exists() or candidate.is_symlink():
            raise OptionError(f"{where}: its {BASE_KEY} {base!r} names {candidate}, which is not a readable "
                              f"file (a folder or a broken link); name the base config's file")
    bare = len(Path(base).parts) == 1
    shipped = _shipped(base) if bare else None
    if shipped is not None:
        return shipped
    raise OptionError(f"{where}: its {BASE_KEY} {base!r} is neither a file beside it (in {path.parent})"
                      + (f" nor a shipped config{suggest(Path(base).stem, _shipped_names())}" if bare else "")
                      + "; name the base config's file by its path from this config's folder")


def _config_chain(path: Path) -> list[tuple[str, dict]]:
    """(how errors name the file, its settings) of the config file ``path`` and of the configs it is based on
    (``base``, ``_base_path``), the first base first."""
    chain, seen, where = [], [], f"config file {path}"
    while True:
        data = _read_config(path, where)
        key = path.resolve()
        if key in seen:
            raise OptionError(f"{where}: the {BASE_KEY!r} chain comes back to it "
                              f"({' -> '.join(str(p) for p in seen + [key])}); a config cannot be its own base")
        seen.append(key)
        chain.insert(0, (where, data))
        base = data.pop(BASE_KEY, None)
        if base is None:
            return chain
        path = _base_path(base, path, where)
        where = f"config file {path} (the base of {seen[-1]})"


def load_config(path: str | Path | None, defaults: dict, sections: tuple[str, ...] = ()) -> dict:
    """``defaults`` updated by a YAML or JSON file: the mapping-valued ``sections`` and ``overrides`` merge key by
    key (one level deep: a mapping inside them is replaced whole), the other keys are replaced. A file that names a
    ``base`` config updates that config's settings (which update its own base's, and so on) by the same rules. In a
    run's config.json (it names its ``trainer``) the keys of RECORDED_KEYS that ``defaults`` lacks are left out, so
    that it is a config too."""
    cfg = json.loads(json.dumps(defaults))
    if path is None:
        return cfg
    merged = tuple(sections) + (("overrides",) if isinstance(defaults.get("overrides"), dict) else ())
    for where, data in _config_chain(config_path(path)):
        if "trainer" in data:
            data = {k: v for k, v in data.items() if k in defaults or k not in RECORDED_KEYS}
        check_keys(data, defaults, where, error=OptionError)
        for name in merged:
            if name in data:
                if not isinstance(data[name], dict):
                    raise OptionError(f"{where}: key {name!r} must be a mapping, got {data[name]!r}")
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


def start_run(cfg: dict, out, trainer: str, resume: bool = False, force: bool = False, eval_every: int | None = None):
    """(the ``RunFolder`` of ``out``, the scenario, the interface settings) of a checked config; OptionError,
    with nothing written, if ``out`` may not be written (see ``RunFolder``). ``eval_every``: the period of the
    evaluations in the trainer's unit of progress (default ``cfg["eval_every"]``, see ``EvaluationSchedule``)."""
    from ftmas_env import get_scenario

    run = RunFolder(Path(out), trainer, resume, force, cfg["eval_every"] if eval_every is None else eval_every)
    scenario = get_scenario(cfg["scenario"], **cfg["overrides"])
    return run, scenario, {key: cfg[key] for key in SETTINGS}


class EvaluationSchedule:
    """When a trainer evaluates its policy on the held-out seeds, the one rule of every trainer: at the first
    check, then at the first check after ``every`` more units of progress, and at the last one. The unit is the
    trainer's: agent-steps of experience for ARS and the SB3 algorithms, iterations for DAgger (every one: the
    evaluation picks the model it keeps) and RLlib."""

    def __init__(self, every: int):
        self.every, self.next = every, 0

    def due(self, progress: int, last: bool = False) -> bool:
        if last or progress >= self.next:
            self.next = progress + self.every
            return True
        return False


class RunInterrupted(KeyboardInterrupt):
    """An interrupt during a run; its message says what the folders hold and how to go on."""


class RunFolder:
    """Where a trainer writes a run: ``out`` itself if it is new or empty (or, with ``resume``, the run to
    continue), else, with ``force`` over a run a trainer wrote (``foreign_reason``), the sibling ``OUT.new``,
    which replaces ``out`` only once it is complete. Anything else is refused, before anything is written.

    The run marker (MARKER) says which trainer wrote the folder and whether the run is complete. Also
    written at completion: ``train_time.json``, the wall and CPU seconds of this process and its children
    from the checks to the end (the times of one run; alone on the machine only if nothing else ran).
    """

    def __init__(self, out: Path, trainer: str, resume: bool = False, force: bool = False, eval_every: int = 1):
        import time

        if resume and force:
            raise OptionError("--resume continues the run in --out and --force replaces it: give one of them")
        _check_out_path(out)
        self.out, self.trainer = out, trainer
        self.replacing = not resume and _holds_files(out)
        self.path = _sibling(out, ".new") if self.replacing else out
        if self.replacing:
            self._check_replace(force)
        elif resume and _holds_files(out):
            reason = foreign_reason(out)
            if reason:
                raise OptionError(f"--resume: {out} holds {reason}, not a run to continue")
        self._started = time.perf_counter(), _cpu_seconds()
        self.schedule = EvaluationSchedule(eval_every)

    def _check_replace(self, force: bool) -> None:
        reason = foreign_reason(self.out)
        if reason:
            raise OptionError(f"{self.out} holds {reason}: a trainer replaces only a run folder it wrote; move "
                              "those files away or choose another --out")
        if not force:
            resume = "--resume OUT/checkpoints/CHECKPOINT.zip to continue it, " if self.trainer in RESUMABLE else ""
            raise OptionError(f"{self.out} already holds a run{_run_state(self.out)}: pass {resume}--force to "
                              "replace it once the new run is complete, or choose another --out")
        old = _sibling(self.out, ".old")
        for stale, free in ((self.path, _earlier_try(self.path)), (old, not old.exists())):
            if not free:
                raise OptionError(f"{stale} is in the way of the run replacing {self.out} (the new run is written "
                                  f"in {self.path}, the old one moved to {old} at the swap): move it away")

    @property
    def checkpoints(self) -> Path:
        """The folder of the run's checkpoints (``latest_checkpoint``)."""
        return self.path / CHECKPOINTS

    @contextlib.contextmanager
    def writing(self, config: dict):
        """The folder to write into, made and marked incomplete, with ``config`` as its config.json (with the
        ``trainer`` and the ``label``, ``default_label``); on leaving: train_time.json, the marker set complete,
        and a replaced run swapped out (moved to OUT.old, the new one moved in, the old one deleted). An interrupt
        leaves the run marked incomplete and raises RunInterrupted; any other error leaves it so too."""
        if self.replacing and self.path.exists():
            shutil.rmtree(self.path)  # an earlier try at replacing ``out``, stopped before it was complete
        self.path.mkdir(parents=True, exist_ok=True)
        self._mark("incomplete")
        config = dict(config, trainer=self.trainer, label=default_label(config))
        (self.path / CONFIG_FILE).write_text(json.dumps(config, indent=2))
        try:
            yield self.path
        except KeyboardInterrupt:
            raise RunInterrupted(self._interrupted()) from None
        self._write_times()
        self._mark("complete")
        if self.replacing:
            self._swap()

    def evaluation_due(self, progress: int, last: bool = False) -> bool:
        """Whether to evaluate now (``EvaluationSchedule``)."""
        return self.schedule.due(progress, last)

    def forget_evaluations_after(self, progress: int) -> None:
        """Drop the eval.csv rows after ``progress`` (a run resumed from an earlier checkpoint goes on from there:
        the rows of the abandoned continuation would mix with the new ones)."""
        path = self.path / EVAL_FILE
        if not path.exists():
            return
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            fields, rows = reader.fieldnames, [r for r in reader if int(r["timesteps"]) <= progress]
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)

    def record(self, progress: int, metrics: dict) -> None:
        """One row of eval.csv: the progress (agent-steps) and the held-out metrics."""
        append_row(self.path / EVAL_FILE, {"timesteps": progress, **metrics})

    def finish(self, final: dict, model=None, normalizer=None, progress: int | None = None) -> dict:
        """Save an SB3 ``model`` (model.zip) and its ``normalizer`` (vecnormalize.pkl), write the ``final``
        held-out metrics (final_eval.json; with ``progress``, also as the last row of eval.csv: the evaluation at
        the end) and the learning curve; returns ``final``."""
        if progress is not None:
            self.record(progress, final)
        if model is not None:
            model.save(self.path / MODEL_FILE)
        if normalizer is not None:
            normalizer.save(str(self.path / STATS_FILE))
        (self.path / FINAL_FILE).write_text(json.dumps(final, indent=2))
        plot_learning_curve(self.path)
        return final

    def _mark(self, status: str) -> None:
        (self.path / MARKER).write_text(json.dumps({"trainer": self.trainer, "status": status}))

    def _write_times(self) -> None:
        import os
        import platform
        import time

        wall, cpu = self._started
        record = {"wall_s": round(time.perf_counter() - wall, 1), "cpu_s": round(_cpu_seconds() - cpu, 1),
                  "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
                             f"Python {platform.python_version()}"}
        (self.path / TIMES_FILE).write_text(json.dumps(record, indent=2))

    def _swap(self) -> None:
        old = _sibling(self.out, ".old")
        if self.out.exists():
            self.out.rename(old)
        self.path.rename(self.out)
        shutil.rmtree(old, ignore_errors=True)
        self.path = self.out

    def _interrupted(self) -> str:
        where = (f"{self.out} still holds the earlier run and the new one, incomplete, is in {self.path}"
                 if self.replacing else f"{self.path} holds an incomplete run (its {MARKER} says so)")
        checkpoint = latest_checkpoint(self.path) if self.trainer in RESUMABLE else None
        if checkpoint is not None:
            return f"interrupted: {where}; continue it with --resume {checkpoint} --out {self.path}"
        why = "no checkpoint was saved yet" if self.trainer in RESUMABLE else f"{self.trainer} runs cannot resume"
        return f"interrupted: {where}; {why}, so train it again with --force --out {self.out}"


def append_row(path: Path, row: dict) -> None:
    """Append ``row`` to the CSV file ``path``, its header (the row's keys) first if the file is new."""
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def foreign_reason(folder: Path) -> str | None:
    """None if ``folder`` holds a run a trainer wrote (which --force may replace), else what it holds instead.

    A trainer's run holds nothing but RUN_FILES, and the run marker (MARKER); a run that predates the
    marker (the shipped ``models/*``) is recognised by a config.json that parses to a mapping holding
    LEGACY_KEYS and by one of TRAINER_OUTPUTS beside it."""
    names = sorted(p.name for p in folder.iterdir())
    stray = [name for name in names if name not in RUN_FILES]
    if stray:
        return f"files no trainer writes ({', '.join(stray)})"
    if _marker(folder) is not None:
        return None
    if not any(name in names for name in TRAINER_OUTPUTS):
        return (f"{', '.join(names)} but no run marker ({MARKER}) and none of the results of a run "
                f"({', '.join(TRAINER_OUTPUTS)})")
    try:
        config = json.loads((folder / CONFIG_FILE).read_text())
    except (OSError, ValueError):
        config = None
    if not isinstance(config, dict) or not set(LEGACY_KEYS) <= set(config):
        return (f"no run marker ({MARKER}) and no config.json of a trainer (a mapping with "
                f"{', '.join(LEGACY_KEYS)})")
    return None


def latest_checkpoint(folder: Path) -> Path | None:
    """The checkpoint of the most steps in FOLDER/checkpoints (``ALGORITHM_STEPS_steps.zip``), or None."""
    found = [p for p in (folder / CHECKPOINTS).glob("*_steps.zip") if p.stem.split("_")[-2].isdigit()]
    return max(found, key=lambda p: int(p.stem.split("_")[-2]), default=None)


def _marker(folder: Path) -> dict | None:
    try:
        data = json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "trainer" in data else None


def _run_state(folder: Path) -> str:
    marker = _marker(folder)
    return "" if marker is None else f" ({marker['trainer']}, {marker.get('status', 'incomplete')})"


def _earlier_try(folder: Path) -> bool:
    """Whether ``folder`` is absent, empty, or an incomplete run that a trainer wrote (a stopped replacement)."""
    if not folder.exists():
        return True
    if not folder.is_dir() or (_holds_files(folder) and foreign_reason(folder) is not None):
        return False
    return not _holds_files(folder) or (_marker(folder) or {}).get("status") == "incomplete"


def _holds_files(folder: Path) -> bool:
    return folder.is_dir() and any(folder.iterdir())


def _sibling(out: Path, suffix: str) -> Path:
    out = out.absolute()
    return out.with_name(out.name + suffix)


def _check_out_path(out: Path) -> None:
    """OptionError if ``out``, or the nearest folder above it that exists, is not a folder."""
    for folder in (out, *out.parents):
        if folder.exists():
            if not folder.is_dir():
                raise OptionError(f"--out {out}: {folder} is a file, not a folder; choose a folder for the run")
            return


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
    p.add_argument("--force", action="store_true", help="replace a run a trainer wrote in --out, once the new "
                   "run (written beside it, in OUT.new) is complete")
    p.add_argument("--out", required=True, help="output folder")
    return p


def run_from_args(cfg: dict, args, keys: tuple[str, ...], train, **train_kwargs) -> int:
    """The command line of a trainer: ``cfg`` updated by the given ``keys`` of ``args`` (and
    ``--no-progress``), trained into ``args.out`` (with ``--seeds``: one run per seed into ``OUT/seed-S``,
    one after another), each final evaluation printed. An interrupt prints one line on stderr (what the
    folders hold, how to go on) and returns 130."""
    import sys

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
        if len(seeds) > 1 and train_kwargs.get("resume") is not None:
            raise OptionError("--resume continues one run: give --seed (or one of --seeds), not several seeds")
        runs = [(dict(cfg, seed=s), Path(args.out) / f"seed-{s}") for s in seeds]
    for run_cfg, out in runs:
        try:
            train(run_cfg, out, force=args.force, **train_kwargs)
        except RunInterrupted as exc:
            print(f"ftmas train: {exc}", file=sys.stderr)
            return 130
        except KeyboardInterrupt:
            print(f"ftmas train: interrupted before the run began: nothing was written to {out}", file=sys.stderr)
            return 130
        print(json.dumps({"out": str(out), **json.loads((out / FINAL_FILE).read_text())}, indent=2))
    return 0


def _cpu_seconds() -> float:
    import resource

    return sum(getattr(resource.getrusage(who), f) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
               for f in ("ru_utime", "ru_stime"))


def selection_key(metrics: dict) -> tuple[float, float]:
    """Which evaluated model a trainer keeps (DAgger's iterations, an SB3 run with ``keep_best``): the highest FTB
    success rate on the held-out seeds, then the lowest tail RMS."""
    import numpy as np

    rms = metrics["tail_rms"]
    return metrics["ftb_success_rate"], -rms if np.isfinite(rms) else -np.inf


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


def plot_learning_curve(out: Path) -> Path | None:
    """OUT/learning_curve.png from OUT/eval.csv (return and FTB success rate on the held-out seeds)."""
    path = out / EVAL_FILE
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
    fig.savefig(out / CURVE_FILE, dpi=90)
    plt.close(fig)
    return out / CURVE_FILE
