"""Floor policies: do nothing, and act at random."""

from __future__ import annotations

import numpy as np

from ftmas_env import get_scenario
from ftmas_env.errors import OptionError
from ftmas_env.seeding import policy_streams, streams_for_batch
from ftmas_env.validation import real_number


class ZeroPolicy:
    """u_i = 0 and empty messages."""

    uses = "floor"  # the leaderboard's label: a reference point, not a controller

    def __init__(self, scenario):
        self.scenario = get_scenario(scenario)

    def reset(self, seeds) -> None:
        pass

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        return np.zeros(obs.shape[:2] + (self.scenario.action_dim,))


class RandomPolicy:
    """u_i / u_max ~ U(-scale, scale)^m each step, env b's draws from ``policy_rng(seeds[b])``; messages zero."""

    uses = "floor"

    def __init__(self, scenario, scale: float = 1.0):
        if not 0 < real_number(scale, "scale", error=OptionError) <= 1:
            raise OptionError(f"scale must be in (0, 1], got {scale}")
        self.scenario = get_scenario(scenario)
        self.scale = scale
        self._rngs: list[np.random.Generator] | None = None

    def reset(self, seeds) -> None:
        self._rngs = policy_streams(seeds)

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        B, N = obs.shape[:2]
        self._rngs = streams_for_batch(self._rngs, B)
        a = np.zeros((B, N, self.scenario.action_dim))
        m = self.scenario.agent.m
        for b, rng in enumerate(self._rngs):  # one stream per env: a draw depends on that env alone
            a[b, :, :m] = rng.uniform(-self.scale, self.scale, (N, m))
        return a
