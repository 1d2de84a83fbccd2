"""The VecEnv a learner trains on: ``FTMASVecEnv`` seen through a ``PolicyInterface``.

Observations are the interface's features (float32, (num_envs * N, feature_dim)), actions the network's
(in [-1, 1]^action_dim); the interface turns them into engine actions from the engine's float64
observations, exactly as ``SB3Policy`` does at evaluation. ``shaping`` adds a potential-based reward
shaping term for training (see ``_reward``); evaluation always uses the env's reward. A residual
policy's base controller is reset with one seed per env copy, drawn from that copy's training stream,
and told of each copy's new episode.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ftmas_env.errors import OptionError
from ftmas_env.validation import real_number
from ftmas_env.vector import FTMASVecEnv
from training.interface import PolicyInterface


class LearningVecEnv(FTMASVecEnv):
    """``num_envs`` copies x N agents of ``scenario``; ``settings``: the keys of ``interface.SETTINGS``."""

    def __init__(self, scenario, num_envs: int = 1, seed: int | None = None, settings: dict | None = None,
                 shaping: float = 0.0, gamma: float = 0.99, **overrides):
        super().__init__(scenario, num_envs=num_envs, **overrides)
        self.shaping = real_number(shaping, "shaping", minimum=0.0, error=OptionError)
        self.gamma = real_number(gamma, "gamma", minimum=0.0, error=OptionError)
        self._potential = np.zeros((self.n_copies, self.n_agents))
        self.interface = PolicyInterface(self.scenario, **(settings or {}))
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.interface.feature_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.interface.action_dim,), np.float32)
        self._started = np.ones(self.n_copies, dtype=bool)
        self._obs: np.ndarray | None = None  # the engine's observations the next actions are taken on
        if seed is not None:
            self.seed(seed)

    @property
    def engine_observations(self) -> np.ndarray:
        """The engine's observations (n_copies, N, obs_dim) float64 that the next actions are taken on."""
        return self._obs

    def reset(self) -> np.ndarray:
        flat = super().reset()
        self.interface.reset([int(rng.integers(2**62)) for rng in self._rngs])
        return flat

    def _reset_copy(self, b: int) -> None:
        super()._reset_copy(b)
        self._started[b] = True
        if self.shaping:
            self._potential[b] = self._potentials(self.core.x[b] - self.core.x0[b])

    def _potentials(self, error: np.ndarray) -> np.ndarray:
        """Phi_i = -shaping * N e_i^T R e_i / c1 for errors (..., N, n)."""
        ftb = self.scenario.ftb
        return -self.shaping * self.n_agents * ftb.quadratic(error) / ftb.c1

    def _reward(self, reward: np.ndarray, info: dict, terminated: np.ndarray) -> np.ndarray:
        """With ``shaping`` > 0, potential-based shaping r_i + gamma Phi_i(s') - Phi_i(s) (Ng et al., 1999:
        it leaves the optimal policies as they are) with Phi_i(s') = 0 when the episode terminates: a dense
        signal of whether each follower's error grows, scaled by c1 instead of the bound c2."""
        if not self.shaping:
            return reward
        after = np.where(terminated[:, None], 0.0, self._potentials(info["error"]))
        shaped = reward + self.gamma * after - self._potential
        self._potential = after
        return shaped
    def _flat_obs(self, obs: np.ndarray) -> np.ndarray:
        self._obs = obs
        return self.interface.features(obs).reshape(self.num_envs, -1)

    def _env_actions(self, a: np.ndarray) -> np.ndarray:
        out = self.interface.env_actions(a, self._obs, self._started)
        self._started[:] = False
        return out
