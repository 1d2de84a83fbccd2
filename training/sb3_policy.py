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


def model_files(path: str | Path) -> tuple[Path, Path | None, Path | None]:
    """(model.zip, vecnormalize.pkl or None, config.json or None): every file a model entry loads."""
    p = Path(path)
    model = p / "model.zip" if p.is_dir() else p
    if not model.is_file():
        raise OptionError(f"no model at {model}: give a .zip saved by SB3 or a training run folder")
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


_WARNED: set[str] = set()


def warn_unpickle(files) -> None:
    """Say once per file that loading it unpickles it, which runs code with the user's rights."""
    new = [str(f) for f in files if f is not None and str(f) not in _WARNED]
    if new:
        _WARNED.update(new)
        warnings.warn(f"loading {', '.join(new)} unpickles it: a pickle can run any code with your rights, so load "
                      "only model files you trust", UserWarning, stacklevel=3)


class SB3Policy:
    """Policy protocol over an SB3 model: obs (B, N, obs_dim) -> actions (B, N, act_dim), deterministic.

    ``scenario`` defaults to the one recorded at training; the observation normalization saved with the
    model (VecNormalize) is applied. From memory: ``SB3Policy.from_model(model, scenario, normalizer)``.
    """

    def __init__(self, path: str | Path, scenario=None, deterministic: bool = True, device: str = "cpu"):
        from stable_baselines3 import PPO

        model_path, stats, _ = model_files(path)
        config = model_config(path)
        if scenario is None:
            if "scenario" not in config:
                raise OptionError(f"{model_path} has no config.json beside it: pass the scenario explicitly")
            scenario = get_scenario(config["scenario"], **config.get("overrides", {}))
        self.scenario = get_scenario(scenario)
        warn_unpickle([model_path, stats])
        self.model = PPO.load(model_path, device=device)
        self._check()
        self.normalizer = None
        if stats is not None:
            from stable_baselines3.common.vec_env import VecNormalize

            from ftmas_env.vector import make_vec_env

            self.normalizer = VecNormalize.load(str(stats), make_vec_env(self.scenario, 1))
            self.normalizer.training = False
        self.deterministic = deterministic
        self.message_scale = float(config.get("message_scale", 1.0))

    @classmethod
    def from_model(cls, model, scenario, normalizer=None, deterministic: bool = True,
                   message_scale: float = 1.0) -> SB3Policy:
        self = cls.__new__(cls)
        self.model, self.scenario, self.normalizer = model, get_scenario(scenario), normalizer
        self.deterministic, self.message_scale = deterministic, float(message_scale)
        self._check()
        return self

    def _check(self) -> None:
        from ftmas_env.observations import ObservationLayout

        dim = ObservationLayout(self.scenario).dim
        shape = self.model.observation_space.shape
        if shape != (dim,):
            raise OptionError(f"the model observes {shape}, but {self.scenario.id} gives ({dim},): it was trained "
                             "on a different scenario layout")
        if self.model.action_space.shape != (self.scenario.action_dim,):
            raise OptionError(f"the model acts in {self.model.action_space.shape}, the scenario expects "
                             f"({self.scenario.action_dim},)")

    def reset(self, seeds) -> None:
        pass

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        B, N = obs.shape[:2]
        flat = obs.reshape(B * N, -1).astype(np.float32)
        if self.normalizer is not None:
            flat = self.normalizer.normalize_obs(flat)
        actions, _ = self.model.predict(flat, deterministic=self.deterministic)
        actions = np.asarray(actions, dtype=np.float64).reshape(B, N, -1)
        actions[..., self.scenario.agent.m:] *= self.message_scale  # as the training VecEnv sent them
        return actions
