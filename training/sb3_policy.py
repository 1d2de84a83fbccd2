"""A trained stable-baselines3 model as a Policy (the same protocol as the scripted baselines).

Loading a model unpickles it: load only files you trust.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from ftmas_env import get_scenario
from ftmas_env.errors import OptionError
from training.runs import CONFIG_FILE, EXPORTED_FILE, MODEL_FILE, STATS_FILE

MODEL_FILES = (MODEL_FILE, EXPORTED_FILE)  # an SB3 model, an exported actor (torch.export): the run format's


class LayoutMismatch(OptionError):
    """A model cannot act on a scenario: its observation or action layout differs from the training one."""


SHIPPED_ROOT = Path(__file__).resolve().parents[1]  # the checkout, or site-packages of an installed wheel


def shipped_model(spec: str) -> Path | None:
    """The project's own model folder (or a file in it) named ``spec`` (``models/<name>`` as the checkout names
    it), wherever the project is installed; None when there is none."""
    parts = Path(spec).parts
    path = SHIPPED_ROOT.joinpath(*parts)
    return path if parts[:1] == ("models",) and ".." not in parts and path.exists() else None


def model_files(path: str | Path) -> tuple[Path, Path | None, Path | None]:
    """(the model file, vecnormalize.pkl or None, config.json or None): every file a model entry loads.

    ``path`` is a model file (``.zip`` of SB3, ``.pt2`` of torch.export) or a run folder holding one."""
    p = Path(path)
    model = next((p / name for name in MODEL_FILES if (p / name).is_file()), p / MODEL_FILES[0]) \
        if p.is_dir() else p
    if not model.is_file():
        raise OptionError(f"no model at {model}: give a .zip saved by SB3, a policy.pt2, or a training run folder")
    folder = model.parent
    stats, config = folder / STATS_FILE, folder / CONFIG_FILE
    return model, stats if stats.is_file() else None, config if config.is_file() else None


def model_config(path: str | Path) -> dict:
    """The training configuration recorded beside a model; OptionError if it is missing or malformed."""
    model, _, config = model_files(path)
    if config is None:
        raise OptionError(f"no config.json beside {model}: a model is rebuilt from its run's config.json (the "
                          "scenario and interface settings it was trained with); copy it back from the run folder")
    try:
        data = json.loads(config.read_text())
    except (OSError, ValueError) as exc:
        raise OptionError(f"{config} is not a readable training config ({exc}): retrain the model or fix the "
                          "file") from None
    if not isinstance(data, dict) or not isinstance(data.get("scenario", ""), str) \
            or not isinstance(data.get("overrides", {}), dict):
        raise OptionError(f"{config} does not hold a training config (a mapping with 'scenario' and 'overrides')")
    if data.get("normalize", False) not in (True, False):
        raise OptionError(f"{config}: 'normalize' must be true or false, got {data['normalize']!r}")
    return data


NORMALIZING_KEYS = {"directions": "an ARS run", "teacher": "a DAgger run"}  # runs that predate "normalize"


def normalization(config: dict) -> str | None:
    """Why a model observes through VecNormalize statistics (``vecnormalize.pkl``), '' if it does not, None
    if its config does not say: its ``normalize``, else (a config that predates that key, as the shipped
    ARS and DAgger models' do) an ARS or DAgger run, recognised by its keys (NORMALIZING_KEYS)."""
    if "normalize" in config:
        return "its config.json says normalize: true" if config["normalize"] else ""
    return next((f"{what} normalizes them" for key, what in NORMALIZING_KEYS.items() if key in config), None)


def trained_on(config: dict) -> str:
    """The scenario of a training config, with its overrides."""
    overrides = config.get("overrides") or {}
    return f"{config.get('scenario')}" + (f" with overrides {json.dumps(overrides)}" if overrides else "")


def model_format(config: dict) -> str:
    """The SB3 algorithm whose class loads a run's model.zip: ``model_format`` (ARS and DAgger save their linear
    policy as a PPO model), else the ``algorithm`` of an SB3 run (and of a run from before ``model_format``)."""
    return config.get("model_format", config.get("algorithm", "ppo"))


def load_run(path: str | Path, scenario=None):
    """(the model file, vecnormalize.pkl or None, the training config, its ``PolicyInterface`` on
    ``scenario``, by default the scenario recorded at training) of a run folder or model file; OptionError
    if its config.json is missing, or its statistics are missing where the model needs them or there
    where it does not."""
    from training.interface import PolicyInterface

    model_path, stats, _ = model_files(path)
    config = model_config(path)
    needs = normalization(config)
    if needs and stats is None:
        raise OptionError(f"{model_path.parent / 'vecnormalize.pkl'} is missing: the model was trained on "
                          f"normalized observations ({needs}) and acts wrongly on raw ones; copy the file back "
                          "from its run folder")
    if needs == "" and stats is not None:
        raise OptionError(f"{stats}: the model was trained on raw observations (its config.json says normalize: "
                          "false); remove this file, which belongs to another run")
    if scenario is None:
        if "scenario" not in config:
            raise OptionError(f"the config.json beside {model_path} names no scenario: pass the scenario "
                              "explicitly")
        scenario = get_scenario(config["scenario"], **config.get("overrides", {}))
    return model_path, stats, config, PolicyInterface.from_config(scenario, config)


def layout_mismatch(source, what: str, interface, config: dict | None) -> LayoutMismatch:
    """The error of a model that ``what`` (e.g. "observes (21,)") where its interface on the scenario
    expects otherwise: it names the scenario its config records."""
    known = f" ({trained_on(config)}, as its config.json records)" if config and "scenario" in config else ""
    return LayoutMismatch(f"{source} {what} on {interface.scenario.id}: it was trained on a different scenario "
                          f"layout{known}; evaluate it on a scenario of that layout")


_WARNED: set[str] = set()


def warn_unpickle(files) -> None:
    """Say once per file that loading it unpickles it, which runs code with the user's rights."""
    new = [str(f) for f in files if f is not None and str(f) not in _WARNED]
    if new:
        _WARNED.update(new)
        warnings.warn(f"loading {', '.join(new)} unpickles it: a pickle can run any code with your rights, so load "
                      "only model files you trust", UserWarning, stacklevel=3)


ALGORITHMS = ("ppo", "sac", "td3")


def algorithm_class(name: str):
    """The stable-baselines3 class of an algorithm name of ``ALGORITHMS``."""
    import stable_baselines3

    if name not in ALGORITHMS:
        raise OptionError(f"algorithm must be one of {ALGORITHMS}, got {name!r}")
    return getattr(stable_baselines3, name.upper())


def load_model(path: Path, algorithm: str, device: str = "cpu"):
    """The SB3 model of ``algorithm`` saved at ``path``; OptionError naming the file if it is truncated, empty
    or not such a model."""
    cls = algorithm_class(algorithm)
    try:
        return cls.load(path, device=device)
    except Exception as exc:  # a broken or foreign file: zipfile, pickle, torch and SB3 raise many kinds
        raise OptionError(f"{path} is not a {algorithm.upper()} model saved by stable-baselines3 "
                          f"({_brief(exc)}): copy it again from its run folder, or retrain") from None


def load_statistics(path: Path, interface):
    """The VecNormalize observation statistics saved at ``path`` for ``interface``'s features, frozen;
    OptionError naming the file if it is truncated, empty or not such statistics."""
    from stable_baselines3.common.vec_env import VecNormalize

    from training.learning_env import LearningVecEnv

    env = LearningVecEnv(interface.scenario, 1, settings=interface.settings)
    try:
        normalizer = VecNormalize.load(str(path), env)
    except Exception as exc:  # a broken or foreign pickle, or statistics of other features
        raise OptionError(f"{path} is not the VecNormalize statistics of ({interface.feature_dim},) features on "
                          f"{interface.scenario.id} ({_brief(exc)}): copy it again from the model's run folder, "
                          "or retrain") from None
    normalizer.training = False
    return normalizer


def _brief(exc: Exception) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())[:160]}"


class SB3Policy:
    """Policy protocol over an SB3 model: obs (B, N, obs_dim) -> actions (B, N, m + k), deterministic.

    The model acts through the ``PolicyInterface`` recorded in its training config (features, messages,
    residual base), with the observation normalization saved beside it (VecNormalize). ``scenario``
    defaults to the one recorded at training. From memory: ``SB3Policy.from_model(model, interface,
    normalizer)``.
    """

    def __init__(self, path: str | Path, scenario=None, deterministic: bool = True, device: str = "cpu"):
        model_path, stats, config, self.interface = load_run(path, scenario)
        warn_unpickle([model_path, stats])
        self.model = load_model(model_path, model_format(config), device)
        self._check(model_path, config)
        self.normalizer = None if stats is None else load_statistics(stats, self.interface)
        self.deterministic = deterministic

    @classmethod
    def from_model(cls, model, interface, normalizer=None, deterministic: bool = True) -> SB3Policy:
        self = cls.__new__(cls)
        self.model, self.interface, self.normalizer = model, interface, normalizer
        self.deterministic = deterministic
        self._check()
        return self

    @property
    def scenario(self):
        return self.interface.scenario

    @property
    def estimate(self) -> np.ndarray:
        """A residual policy's leader-state estimates: its base controller's (an AttributeError otherwise, so
        that ``hasattr(policy, "estimate")`` says whether there are any)."""
        base = self.interface.base
        if base is None or not hasattr(base, "estimate"):
            raise AttributeError("estimate: this model forms no leader-state estimate")
        return base.estimate

    def _check(self, source="the model", config: dict | None = None) -> None:
        shape = self.model.observation_space.shape
        if shape != (self.interface.feature_dim,):
            raise layout_mismatch(source, f"observes {shape}, but its interface gives ({self.interface.feature_dim},)",
                                  self.interface, config)
        if self.model.action_space.shape != (self.interface.action_dim,):
            raise layout_mismatch(source, f"acts in {self.model.action_space.shape}, but its interface expects "
                                  f"({self.interface.action_dim},)", self.interface, config)

    def reset(self, seeds) -> None:
        self.interface.reset(seeds)

    def network_actions(self, obs: np.ndarray) -> np.ndarray:
        """The model's actions (B, N, action_dim) on the engine's observations (B, N, obs_dim)."""
        B, N = obs.shape[:2]
        flat = self.interface.features(obs).reshape(B * N, -1)
        if self.normalizer is not None:
            flat = self.normalizer.normalize_obs(flat)
        actions, _ = self.model.predict(flat, deterministic=self.deterministic)
        return np.asarray(actions, dtype=np.float64).reshape(B, N, -1)

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        return self.interface.env_actions(self.network_actions(obs), obs, episode_start, state)
