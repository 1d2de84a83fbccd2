"""Centralized single-agent Gymnasium view: joint observation and joint action of all N followers.

Observation: the N local observations concatenated, (N * obs_dim,). Action: the N per-agent actions
concatenated, (N * (m + k),). Reward: the sum of the agents' rewards. Termination and truncation as
in the ParallelEnv. Registered as ``ftmas/<Name>-v0`` for every built-in scenario (e.g.
``gymnasium.make("ftmas/Paper-v0")`` after ``import ftmas_env``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.env import action_box, check_reset_options
from ftmas_env.errors import ActionError, OptionError
from ftmas_env.registry import get_scenario
from ftmas_env.render import Renderer
from ftmas_env.seeding import check_seed


class CentralizedFTMASEnv(gym.Env):
    """One controller for all followers; see ``FTMASParallelEnv`` for the task itself."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, scenario="paper-v0", render_mode: str | None = None, **overrides):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise OptionError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.scenario = get_scenario(scenario, **overrides)
        self.core = BatchedFTMAS(self.scenario, batch_size=1)
        N = self.scenario.n_agents
        self._obs_dtype = np.dtype(self.scenario.info.observation_dtype)
        self.observation_space = self.core.observer.layout.space(copies=N)
        self._running = False
        self.action_space = action_box(self.core.m, self.core.k, self.scenario.info.action_bound, copies=N)
        self.render_mode = render_mode
        self._renderer = Renderer(self.scenario, render_mode) if render_mode else None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; a rejected call (bad seed or options) changes nothing, the generator included."""
        options = check_reset_options(options, stacklevel=3)
        given = self.core.validate_initial(options, 1)
        super().reset(seed=None if seed is None else check_seed(seed))
        self.core.reset(self.np_random, initial=given)
        self._running = True
        V0 = float(self.core.ftb_value()[0])
        if self._renderer is not None:
            self._renderer.reset()
            self._renderer.record(0.0, np.linalg.norm(self.core.tracking_error()[0], axis=1),
                                  V0 / self.scenario.ftb.c2)
        return self._obs(self.core.observe()), {"ftb_value": V0, "time": 0.0}

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return obs[0].reshape(-1).astype(self._obs_dtype)

    def step(self, action):
        if not self._running:
            raise ActionError("the episode is over (or reset() was never called): call reset() before step()")
        try:
            a = np.asarray(action)
        except (TypeError, ValueError):
            a = np.asarray(None)
        if a.shape != self.action_space.shape or a.dtype.kind not in "fiu":
            raise ActionError(f"joint action must be real numbers of shape {self.action_space.shape} = "
                              f"N * (m + message_size), got shape {a.shape}, dtype {a.dtype}")
        try:
            obs, reward, terminated, truncated, info = self.core.step(a.reshape(1, self.core.N, -1))
        except ActionError as exc:
            raise exc.for_agent("the block of follower_{}".format) from None
        V, t = float(info["ftb_value"][0]), float(info["time"][0])
        if self._renderer is not None:
            self._renderer.record(t, np.linalg.norm(info["error"][0], axis=1), V / self.scenario.ftb.c2)
        term, trunc = bool(terminated[0]), bool(truncated[0])
        self._running = not (term or trunc)
        return (self._obs(obs), float(reward[0].sum()), term, trunc,
                {"ftb_value": V, "ftb_ratio": V / self.scenario.ftb.c2, "ftb_margin": 1.0 - V / self.scenario.ftb.c2,
                 "time": t})

    def render(self):
        return None if self._renderer is None else self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()


def gym_id(scenario_id: str) -> str:
    """'paper-distributed-v0' -> 'ftmas/PaperDistributed-v0'."""
    name, _, version = scenario_id.rpartition("-v")
    return "ftmas/" + "".join(part.capitalize() for part in name.split("-")) + f"-v{version}"
