"""Floor policies: do nothing, and act at random."""

from __future__ import annotations

import numpy as np

from ftmas_env import get_scenario


class ZeroPolicy:
    """u_i = 0 and empty messages."""

    def __init__(self, scenario):
        self.scenario = get_scenario(scenario)

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        return np.zeros(obs.shape[:2] + (self.scenario.action_dim,))


class RandomPolicy:
    """u_i / u_max ~ U(-scale, scale)^m each step (seeded by reset), messages zero."""

    def __init__(self, scenario, scale: float = 1.0):
        if not 0 < scale <= 1:
            raise ValueError(f"scale must be in (0, 1], got {scale}")
        self.scenario = get_scenario(scenario)
        self.scale = scale
        self._rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        a = np.zeros(obs.shape[:2] + (self.scenario.action_dim,))
        m = self.scenario.agent.m
        a[..., :m] = self._rng.uniform(-self.scale, self.scale, obs.shape[:2] + (m,))
        return a
