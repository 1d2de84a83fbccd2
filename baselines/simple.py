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


#: Bytes of the draws RandomPolicy makes ahead, for all envs together.
DRAW_AHEAD_BYTES = 2**22


class RandomPolicy:
    """u_i / u_max ~ U(-scale, scale)^m each step, env b's draws from ``policy_rng(seeds[b])``; messages zero.

    Each env's stream is drawn in blocks of several steps (a block of draws of a generator is the sequence of
    its draws one step at a time), so a step costs no call per env."""

    uses = "floor"

    def __init__(self, scenario, scale: float = 1.0):
        if not 0 < real_number(scale, "scale", error=OptionError) <= 1:
            raise OptionError(f"scale must be in (0, 1], got {scale}")
        self.scenario = get_scenario(scenario)
        self.scale = scale
        self._rngs: list[np.random.Generator] | None = None
        self._ahead, self._next = None, 0  # (B, steps, N, m) draws made ahead; the next one's step

    def reset(self, seeds) -> None:
        self._rngs = policy_streams(seeds)
        self._ahead = None

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        B, N = obs.shape[:2]
        self._rngs = streams_for_batch(self._rngs, B)
        m = self.scenario.agent.m
        if self._ahead is None or self._next == self._ahead.shape[1]:
            steps = max(1, DRAW_AHEAD_BYTES // (8 * B * N * m))
            # one stream per env: a draw depends on that env alone
            self._ahead = np.stack([rng.uniform(-self.scale, self.scale, (steps, N, m)) for rng in self._rngs])
            self._next = 0
        a = np.zeros((B, N, self.scenario.action_dim))
        a[..., :m] = self._ahead[:, self._next]
        self._next += 1
        return a
