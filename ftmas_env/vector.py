"""stable-baselines3 VecEnv over the batched engine: num_envs copies x N agents = num_envs * N slots.

Slot ``b * N + i`` is follower i of env copy b; one policy acts for every slot (parameter sharing).
Each env copy resets on its own when it terminates (FTB violation) or is truncated (horizon); the
slots of that copy then report ``done`` with ``infos[slot]["terminal_observation"]`` and
``infos[slot]["TimeLimit.truncated"]`` (True only for a truncation that is not also a termination), so
that PPO bootstraps at the time limit and not at an FTB violation. Observations are float32.
Seeding: ``make_vec_env(..., seed=s)`` or ``VecEnv.seed(s)`` (what ``PPO(seed=s)`` calls) gives env copy
b the training stream ``ftmas_env.seeding.training_rng(s, b)`` at the next reset, disjoint by construction
from every episode seed of held-out evaluation and of the leaderboard suites.

Actions are in [-1, 1]^(m + k) (stable-baselines3 needs a finite box): the control as in the env, the
message scaled by ``message_scale`` before it is sent (a scaling, not a clipping: PPO itself clips its
samples to the box).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.env import action_box
from ftmas_env.errors import ActionError, OptionError
from ftmas_env.registry import get_scenario
from ftmas_env.render import Renderer
from ftmas_env.seeding import check_seed, training_rng
from ftmas_env.validation import integer, real_number


class FTMASVecEnv(VecEnv):
    """``num_envs`` copies of a scenario as an SB3 VecEnv of ``num_envs * N`` agent slots."""

    def __init__(self, scenario="paper-rl-v0", num_envs: int = 1, seed: int | None = None,
                 render_mode: str | None = None, message_scale: float = 1.0, **overrides):
        if render_mode not in (None, "rgb_array"):
            raise OptionError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.scenario = get_scenario(scenario, **overrides)
        num_envs = integer(num_envs, "num_envs", minimum=1, error=OptionError)
        self.core = BatchedFTMAS(self.scenario, batch_size=num_envs)
        self.n_copies, self.n_agents = num_envs, self.scenario.n_agents
        self._obs_dtype = np.dtype(self.scenario.info.observation_dtype)
        obs_space = self.core.observer.layout.space()
        self.render_mode = render_mode
        if not 0 < real_number(message_scale, "message_scale", error=OptionError) <= self.scenario.info.action_bound:
            raise OptionError(f"message_scale must be in (0, action_bound], got {message_scale}")
        self.message_scale = float(message_scale)
        super().__init__(self.n_copies * self.n_agents, obs_space, action_box(self.core.m, self.core.k, 1.0))
        self._renderers = [Renderer(self.scenario, "rgb_array") for _ in range(self.n_copies)] if render_mode else []
        self._rngs = [np.random.default_rng() for _ in range(self.n_copies)]
        if seed is not None:
            self.seed(seed)
        self._actions: np.ndarray | None = None

    # ----- the VecEnv contract ---------------------------------------------------------------------
    def seed(self, seed: int | None = None):
        """Seed the next reset (what ``PPO(seed=...)`` calls); the run seed must be an integer >= 0."""
        return super().seed(None if seed is None else check_seed(seed))

    def reset(self) -> np.ndarray:
        run_seed = self._seeds[0]
        if run_seed is not None:
            self._rngs = [training_rng(run_seed, b) for b in range(self.n_copies)]
        for b in range(self.n_copies):
            self._reset_copy(b)
        self._reset_seeds()
        self._reset_options()
        return self._flat_obs(self.core.observe())

    def _reset_copy(self, b: int) -> None:
        self.core.reset(self._rngs[b], env_ids=[b], initial=self._options[b * self.n_agents] or None)
        if self._renderers:
            self._renderers[b].reset()

    def _flat_obs(self, obs: np.ndarray) -> np.ndarray:
        """Slot observations (num_envs * N, obs_dim) from the engine's (n_copies, N, obs_dim)."""
        return obs.reshape(self.num_envs, -1).astype(self._obs_dtype)

    def _env_actions(self, a: np.ndarray) -> np.ndarray:
        """Engine actions (n_copies, N, m + k) from the slots' actions reshaped to (n_copies, N, dim)."""
        if self.core.k and self.message_scale != 1.0:
            a = a.astype(np.float64)  # a copy: the caller's array stays as it was
            a[..., self.core.m:] *= self.message_scale
        return a

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise OptionError("step_wait() called without step_async(actions)")
        a = np.asarray(self._actions)
        self._actions = None
        dim = self.action_space.shape[0]
        if a.shape not in ((self.num_envs, dim), (self.num_envs * dim,)) or a.dtype.kind not in "fiu":
            raise ActionError(f"actions must be real numbers of shape (num_envs * N, {dim}) = "
                              f"{(self.num_envs, dim)}, got shape {a.shape}, dtype {a.dtype}")
        obs, reward, terminated, truncated, info = self.core.step(
            self._env_actions(a.reshape(self.n_copies, self.n_agents, -1)))
        if self._renderers:
            errs = np.linalg.norm(info["error"], axis=-1)
            for b, rend in enumerate(self._renderers):
                rend.record(info["time"][b], errs[b], info["ftb_value"][b] / self.scenario.ftb.c2)
        reward = self._reward(reward, info, terminated)
        finished = terminated | truncated
        dones = np.repeat(finished, self.n_agents)
        infos = [{} for _ in range(self.num_envs)]
        if finished.any():
            flat = self._flat_obs(obs)
            for b in np.flatnonzero(finished):
                limit = bool(truncated[b] and not terminated[b])
                for i in range(self.n_agents):
                    slot = b * self.n_agents + i
                    infos[slot] = {"terminal_observation": flat[slot], "TimeLimit.truncated": limit}
                self._reset_copy(b)
            obs = self.core.observe()
        return self._flat_obs(obs), reward.reshape(-1).astype(np.float32), dones, infos

    def _reward(self, reward: np.ndarray, info: dict, terminated: np.ndarray) -> np.ndarray:
        """The slots' rewards (n_copies, N) of a step: the env's (a trainer may shape them)."""
        return reward

    def close(self) -> None:
        for rend in self._renderers:
            rend.close()

    def get_images(self) -> list[np.ndarray]:
        if not self._renderers:
            raise OptionError("make the VecEnv with render_mode='rgb_array' to render it")
        return [rend.render() for rend in self._renderers]

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_vec_env(scenario="paper-rl-v0", num_envs: int = 1, seed: int | None = None, **kwargs) -> FTMASVecEnv:
    """The SB3 VecEnv of ``num_envs`` copies x N agents (see ``FTMASVecEnv``)."""
    return FTMASVecEnv(scenario, num_envs=num_envs, seed=seed, **kwargs)
