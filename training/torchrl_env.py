"""The batched engine as a TorchRL environment of one agent group, for multi-agent libraries built on TorchRL
(BenchMARL: ``training.benchmarl_trainer``).

``FTMASTorchEnv(scenario, num_envs, settings, shaping, gamma, normalize_observation, normalize_reward)``: ``num_envs``
copies of the scenario as a TorchRL ``EnvBase`` of batch size (num_envs,), with the group "agents" of the N
followers: observation (num_envs, N, F) float32, the ``PolicyInterface`` features, normalized by running statistics
unless ``normalize_observation`` is false (SB3's ``VecNormalize``, ``normalizer``: its ``obs_rms``, clipped at
``clip_obs``); action (num_envs, N, A) in [-1, 1] (a sample beyond the box is clipped, as stable-baselines3 clips
PPO's); reward (num_envs, N, 1), the env's reward with the potential-based shaping of ``LearningVecEnv``, with
``normalize_reward`` divided by the running std of each follower's discounted return (``VecNormalize``'s
``ret_rms``, as the stable-baselines3 route's ``normalize_reward``); done, terminated and truncated (num_envs, 1) per
copy (an FTB violation terminates, the horizon truncates).

It is ``LearningVecEnv`` underneath, so the training streams (``ftmas_env.seeding.training_rng``, seeded by
``set_seed``), the features and the reward are those of the stable-baselines3 route. That VecEnv resets a copy as
soon as it ends; this env returns the episode's last observation at that step, as TorchRL expects, and the new
episode's first one when the collector resets the copy (``_reset`` with a "_reset" mask).
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecNormalize
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from training.learning_env import LearningVecEnv

GROUP = "agents"


class FTMASTorchEnv(EnvBase):
    """``num_envs`` copies of ``scenario`` as one batched TorchRL env (the module docstring)."""

    def __init__(self, scenario, num_envs: int, settings: dict | None = None, shaping: float = 0.0,
                 gamma: float = 0.99, normalize_observation: bool = True, normalize_reward: bool = False,
                 seed: int | None = None):
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        self.vec = LearningVecEnv(scenario, num_envs, settings=settings, shaping=shaping, gamma=gamma)
        self.normalizer = VecNormalize(self.vec, norm_obs=normalize_observation, norm_reward=normalize_reward,
                                       gamma=gamma)
        self.scenario, self.n_copies = self.vec.scenario, num_envs
        N, F, A = self.vec.n_agents, self.vec.interface.feature_dim, self.vec.interface.action_dim
        self.n_agents, self.feature_dim, self.action_dim = N, F, A
        self.agent_names = [f"follower_{i}" for i in range(N)]
        self.observation_spec = Composite({GROUP: Composite({"observation": Unbounded((num_envs, N, F))},
                                                            shape=(num_envs, N))}, shape=(num_envs,))
        self.action_spec = Composite({GROUP: Composite({"action": Bounded(-1.0, 1.0, (num_envs, N, A))},
                                                       shape=(num_envs, N))}, shape=(num_envs,))
        self.reward_spec = Composite({GROUP: Composite({"reward": Unbounded((num_envs, N, 1))},
                                                       shape=(num_envs, N))}, shape=(num_envs,))
        flag = Categorical(2, (num_envs, 1), dtype=torch.bool)
        self.done_spec = Composite({"done": flag, "terminated": flag.clone(), "truncated": flag.clone()},
                                   shape=(num_envs,))
        self._obs = np.zeros((num_envs, N, F), dtype=np.float32)  # each copy's current observation
        self._started = False
        if seed is not None:
            self.set_seed(seed)

    @property
    def group_map(self) -> dict[str, list[str]]:
        return {GROUP: self.agent_names}

    def _set_seed(self, seed: int | None):
        self.normalizer.seed(seed)
        self._started = False
        return seed

    def _flags(self, done: np.ndarray, truncated: np.ndarray) -> dict:
        B = self.n_copies
        done, truncated = torch.as_tensor(done).reshape(B, 1), torch.as_tensor(truncated).reshape(B, 1)
        return {"done": done, "terminated": done & ~truncated, "truncated": truncated}

    def _reset(self, tensordict=None, **kwargs):
        """Every copy's current observation: a fresh episode for each copy at the first reset (or a full one); the
        copies of the "_reset" mask begin the episode that the VecEnv started when they ended."""
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None or not self._started:
            self._obs[...] = self.normalizer.reset().reshape(self._obs.shape)
            self._started = True
        no = np.zeros(self.n_copies, dtype=bool)
        return TensorDict({GROUP: self._group(observation=torch.as_tensor(self._obs.copy())), **self._flags(no, no)},
                          batch_size=self.batch_size)

    def _step(self, tensordict):
        B, N = self.n_copies, self.n_agents
        actions = tensordict.get((GROUP, "action")).detach().clamp(-1.0, 1.0).reshape(B * N, -1).numpy()
        obs, rewards, dones, infos = self.normalizer.step(actions)
        obs = obs.reshape(B, N, -1).astype(np.float32)
        done = dones.reshape(B, N)[:, 0]
        truncated = np.array([bool(infos[b * N].get("TimeLimit.truncated", False)) for b in range(B)])
        last = obs.copy()
        for b in np.flatnonzero(done):  # the episode's last observation; the next one waits for the reset
            last[b] = np.stack([infos[b * N + i]["terminal_observation"] for i in range(N)])
        self._obs[...] = obs
        reward = torch.as_tensor(rewards.reshape(B, N, 1).astype(np.float32))
        return TensorDict({GROUP: self._group(observation=torch.as_tensor(last), reward=reward),
                           **self._flags(done, truncated)}, batch_size=self.batch_size)

    def _group(self, **fields) -> TensorDict:
        """The group's entries, of batch size (num_envs, N)."""
        return TensorDict(fields, batch_size=(self.n_copies, self.n_agents))
