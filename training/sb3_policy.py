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

MODEL_FILES = ("model.zip", "policy.pt2")  # an SB3 model, an exported actor (torch.export)


class LayoutMismatch(OptionError):
    """A model cannot act on a scenario: its observation or action layout differs from the training one."""


def model_files(path: str | Path) -> tuple[Path, Path | None, Path | None]:
    """(the model file, vecnormalize.pkl or None, config.json or None): every file a model entry loads.

    ``path`` is a model file (``.zip`` of SB3, ``.pt2`` of torch.export) or a run folder holding one."""
    p = Path(path)
    model = next((p / name for name in MODEL_FILES if (p / name).is_file()), p / MODEL_FILES[0]) \
        if p.is_dir() else p
    if not model.is_file():
        raise OptionError(f"no model at {model}: give a .zip saved by SB3, a policy.pt2, or a training run folder")
    folder = model.parent
    stats, config = folder / "vecnormalize.pkl", folder / "config.json"
    return model, stats if stats.is_file() else None, config if config.is_file() else None


def model_config(path: str | Path) -> dict:
    """The training configuration recorded beside a model ({} if there is none); OptionError if malformed."""
    config = model_files(path)[2]
    if config is None:
        return {}
    try:
        data = json.loads(config.read_text())
    except (OSError, ValueError) as exc:
        raise OptionError(f"{config} is not a readable training config ({exc}): retrain the model or fix the "
                          "file") from None
    if not isinstance(data, dict) or not isinstance(data.get("scenario", ""), str) \
            or not isinstance(data.get("overrides", {}), dict):
        raise OptionError(f"{config} does not hold a training config (a mapping with 'scenario' and 'overrides')")
    return data


def load_run(path: str | Path, scenario=None):
    """(the model file, vecnormalize.pkl or None, the training config, its ``PolicyInterface`` on
    ``scenario``, by default the scenario recorded at training) of a run folder or model file."""
    from training.interface import PolicyInterface

    model_path, stats, _ = model_files(path)
    config = model_config(path)
    if scenario is None:
        if "scenario" not in config:
            raise OptionError(f"{model_path} has no config.json beside it: pass the scenario explicitly")
        scenario = get_scenario(config["scenario"], **config.get("overrides", {}))
    return model_path, stats, config, PolicyInterface.from_config(scenario, config)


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
        self.model = algorithm_class(config.get("algorithm", "ppo")).load(model_path, device=device)
        self._check()
        self.normalizer = None
        if stats is not None:
            from stable_baselines3.common.vec_env import VecNormalize

            from training.learning_env import LearningVecEnv

            env = LearningVecEnv(self.interface.scenario, 1, settings=self.interface.settings)
            self.normalizer = VecNormalize.load(str(stats), env)
            self.normalizer.training = False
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

    def _check(self) -> None:
        shape = self.model.observation_space.shape
        if shape != (self.interface.feature_dim,):
            raise LayoutMismatch(f"the model observes {shape}, but its interface on {self.scenario.id} gives "
                              f"({self.interface.feature_dim},): it was trained on a different scenario layout")
        if self.model.action_space.shape != (self.interface.action_dim,):
            raise LayoutMismatch(f"the model acts in {self.model.action_space.shape}, its interface on "
                              f"{self.scenario.id} expects ({self.interface.action_dim},)")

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
