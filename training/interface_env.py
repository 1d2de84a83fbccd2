"""The PettingZoo parallel env seen through a ``PolicyInterface``, for multi-agent learning libraries.

Each follower observes ``{"obs": features, "state": critic_state}`` (float32) with ``with_state=True``,
else the features alone, and acts with the network's actions in [-1, 1]^action_dim. ``obs`` is local
(the interface's features of the follower's own observation); ``state`` is global, for a centralized
critic only: every follower's tracking error e_i = x_i - x_0 (N n), every disturbance w_i (N r) and
t / horizon, the global state of ``FTMASParallelEnv.state()`` in the leader's frame. An actor must read
``obs`` alone. Rewards, terminations and infos are the wrapped env's.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ftmas_env.env import FTMASParallelEnv, check_action_dict
from ftmas_env.errors import ActionError
from training.interface import PolicyInterface


def critic_state(core) -> np.ndarray:
    """[e (N n), w (N r), t / horizon] of env 0 of a ``BatchedFTMAS``, float32."""
    sc = core.scenario
    e = core.tracking_error()[0].reshape(-1)
    return np.concatenate([e, core.w[0].reshape(-1), [core.time[0] / sc.horizon]]).astype(np.float32)


class InterfaceParallelEnv(ParallelEnv):
    """``FTMASParallelEnv(scenario)`` with the observations and actions of ``PolicyInterface(**settings)``."""

    metadata = {"name": "ftmas_interface_v0", "render_modes": []}

    def __init__(self, scenario="chain3-v0", settings: dict | None = None, with_state: bool = True):
        self.env = FTMASParallelEnv(scenario)
        self.scenario = self.env.scenario
        self.interface = PolicyInterface(self.scenario, **(settings or {}))
        self.with_state = with_state
        self.possible_agents = self.env.possible_agents
        self.agents: list[str] = []
        feats = spaces.Box(-np.inf, np.inf, (self.interface.feature_dim,), np.float32)
        state = spaces.Box(-np.inf, np.inf, (len(critic_state(self.env.core)),), np.float32)
        self._obs_space = spaces.Dict({"obs": feats, "state": state}) if with_state else feats
        self._act_space = spaces.Box(-1.0, 1.0, (self.interface.action_dim,), np.float32)
        self._start = np.ones(1, dtype=bool)
        self._agent_keys = frozenset(self.possible_agents)

    def observation_space(self, agent: str):
        return self._obs_space

    def action_space(self, agent: str):
        return self._act_space

    def _observations(self) -> dict:
        feats = self.interface.features(self.env.core.observe())[0]
        if not self.with_state:
            return dict(zip(self.agents, feats))
        state = critic_state(self.env.core)
        return {agent: {"obs": f, "state": state} for agent, f in zip(self.agents, feats)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        _, infos = self.env.reset(seed=seed, options=options)
        self.interface.reset([seed])
        self._start[:] = True
        self.agents = self.env.agents[:]
        return self._observations(), infos

    def step(self, actions: dict):
        check_action_dict(actions, self.agents, self._agent_keys)
        try:
            net = np.array([actions[agent] for agent in self.possible_agents], dtype=np.float64)[None]
        except (TypeError, ValueError):
            net = None
        if net is None or net.shape != (1, len(self.possible_agents), self.interface.action_dim) \
                or not np.all(np.isfinite(net)):
            raise ActionError(f"every action must be {self.interface.action_dim} finite real numbers (no NaN or "
                              "inf); refused before a residual base or the env moves")
        env_actions = self.interface.env_actions(net, self.env.core.observe(), self._start)[0]
        self._start[:] = False
        _, rewards, terms, truncs, infos = self.env.step(dict(zip(self.possible_agents, env_actions)))
        obs = self._observations()
        self.agents = self.env.agents[:]
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        return self.env.state()
