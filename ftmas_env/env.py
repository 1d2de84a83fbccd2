"""PettingZoo ParallelEnv over one copy (batch = 1) of the batched engine."""

from __future__ import annotations

import warnings

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from ftmas_env.engine.core import INITIAL_CONDITION_KEYS, BatchedFTMAS
from ftmas_env.engine.layout import state_slices, time_bound
from ftmas_env.errors import ActionError, OptionError, suggest
from ftmas_env.registry import get_scenario
from ftmas_env.render import Renderer
from ftmas_env.seeding import check_seed, episode_rng


def action_box(m: int, k: int, bound: float, copies: int = 1) -> spaces.Box:
    """Per-agent action space (tiled ``copies`` times): control in [-1, 1]^m, message in [-bound, bound]^k."""
    high = np.tile(np.r_[np.ones(m), np.full(k, bound)], copies).astype(np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


def state_box(scenario) -> spaces.Box:
    """The global state's space (state_dim,), float64: the messages in [-action_bound, action_bound] (what an
    action may send), t in [0, ``time_bound``] (s), the states unbounded."""
    sl = state_slices(scenario)
    low, high = np.full(sl["t"].stop, -np.inf), np.full(sl["t"].stop, np.inf)
    low[sl["messages"]], high[sl["messages"]] = -scenario.info.action_bound, scenario.info.action_bound
    low[sl["t"]], high[sl["t"]] = 0.0, time_bound(scenario)
    return spaces.Box(low, high, dtype=np.float64)


def check_action_dict(actions, agents: list[str], keys: frozenset[str]) -> None:
    """The checks of a ParallelEnv step's ``actions`` that every face shares: an episode is running (``agents``,
    the live agents, is not empty) and ``actions`` is a dict holding exactly the live agents; ActionError.
    ``keys`` is the same agents as a set, kept by the caller so that a step builds none."""
    if not agents:
        raise ActionError("the episode is over (or reset() was never called): call reset() before step()")
    if not isinstance(actions, dict):
        raise ActionError(f"actions must be a dict {{agent: array}}, got {type(actions).__name__}")
    if actions.keys() != keys:
        missing = [agent for agent in agents if agent not in actions]
        unknown = sorted(set(actions) - keys, key=str)
        raise ActionError(f"actions must hold exactly the live agents; missing {missing}, unknown {unknown}")


class FTMASParallelEnv(ParallelEnv):
    """Distributed finite-time tracking of a leader by N disturbed linear followers.

    ## Description
    Follower i obeys x_i' = A x_i + B u_i + F w_i, y_i = C x_i, with a disturbance w_i' = Phi w_i;
    the leader obeys x_0' = A x_0 + B u_0 with u_0 = Gamma0(t)^T theta0, theta0 unknown to the
    followers (Xu et al., Symmetry 2025, 17, 2061, eqs. 1-3). Followers communicate on an undirected
    graph (weights w_ij; or, declared so, a directed one: i hears j over an edge j -> i) and only pinned
    followers (g_i > 0) see the leader. The plant is integrated exactly (zero-order hold, matrix
    exponential) at the scenario's dt. A step is one decision: the action is held over
    ``scenario.control_period`` engine steps of dt (default 1), and the step's observation is the one at the decision
    time t + control_period * dt. Agents are ``follower_0`` ...
    ``follower_{N-1}``.

    ## Action space
    ``Box((m + k,), float32)`` per agent: the first m entries, in [-1, 1], are the normalized control,
    u_i = u_max * clip(a, -1, 1) (this saturation is the only clipping anywhere; actions outside
    [-1, 1] are saturated, not rejected); the last k = ``scenario.info.message_size`` entries, in
    [-action_bound, action_bound], are a message delivered unchanged to every neighbour in its next
    observation. NaN/inf, an entry beyond ``action_bound``, a wrong shape or dtype, a missing or unknown
    agent raise ``ActionError`` and leave the env unchanged.

    ## Observation space
    A flat ``Box`` of local information only; its named slices are
    ``env.observation_layout.slices`` (see ``ftmas_env.engine.observations`` for the layout): own state or
    output, measured disturbance (if the scenario measures it), g_i, the leader's state or output
    (zeros unless pinned), Gamma0(t), t, and per neighbour slot (padded to the max degree) a mask,
    w_ij, y_j and the message m_j of the previous step. Its bounds are those each block's values keep
    (``ftmas_env.engine.layout.observation_blocks``: masks in [0, 1], g_i, w_ij and t >= 0, ...);
    ``state_space`` bounds the messages and t of the global state likewise.

    ## Rewards
    With e_i = x_i - x_0 and V = sum_i e_i^T R e_i (the FTB quadratic of ``scenario.ftb``):
    r_i = -dt * (N e_i^T R e_i / c2 + effort_weight * ||u_i / u_max||^2), and additionally
    -penalty(t) for each agent on the step that terminates the episode at time t, by default
    1 + (horizon - t)(1 + effort_weight) (``ftmas_env.rewards``): surviving longer always pays. With a control
    period, a step's reward is the sum over its engine steps.

    ## Starting state
    x_0(0) and x_i(0) uniform in boxes, w_i(0) = w0 (+ uniform spread), v(0) = v0
    (``scenario.init``); ``reset(options={...})`` sets them explicitly with the keys
    ``leader_state`` (n,), ``follower_states`` (N, n), ``disturbance_states`` (N, r).

    ## Episode end
    Termination (every agent): V(t) >= c2 at a time t <= T, a violation of finite-time boundedness, checked
    at every engine step (also within a control period: the step then returns that engine step's outputs).
    Truncation (every agent): t reaches the horizon ``scenario.horizon`` without a violation.

    ## Infos (per agent)
    ``tracking_error`` e_i (n,), ``control`` the applied u_i (m,), ``ftb_value`` V, ``ftb_ratio`` V/c2,
    ``ftb_margin`` 1 - V/c2 (> 0 while inside the bound), ``time`` t (s). At reset also
    ``ftb_admissible``: V(0) <= c1 and sum_i |w_i(0)|^2 <= delta.

    ## Arguments
    ``parallel_env(scenario="paper-v0", render_mode=None, **overrides)``: a registered id, a path to a
    .json/.yaml scenario or a Scenario; overrides as in ``ftmas_env.get_scenario``.

    ## Version history
    v0: initial release.
    """

    metadata = {"name": "ftmas_v0", "render_modes": ["human", "rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, scenario="paper-v0", render_mode: str | None = None, **overrides):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise OptionError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        self.scenario = get_scenario(scenario, **overrides)
        self.render_mode = render_mode
        self.core = BatchedFTMAS(self.scenario, batch_size=1)
        N = self.scenario.n_agents
        self.possible_agents = [f"follower_{i}" for i in range(N)]
        self.agents: list[str] = []
        self._agent_keys = frozenset(self.possible_agents)
        self.observation_layout = self.core.observer.layout
        self._obs_dtype = np.dtype(self.scenario.info.observation_dtype)
        self._obs_space = self.observation_layout.space()
        self._act_space = action_box(self.core.m, self.core.k, self.scenario.info.action_bound)
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._act_space)
        self.state_space = state_box(self.scenario)
        self._renderer = Renderer(self.scenario, render_mode) if render_mode else None
        self.np_random, self._np_random_seed = seeding.np_random(None)

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode. A rejected call (bad seed or options) changes nothing, the generator included."""
        options = check_reset_options(options, stacklevel=3)
        core = self.core
        given = core.validate_initial(options, 1)
        rng = self.np_random if seed is None else episode_rng(check_seed(seed))
        core.reset(rng, initial=given)
        if seed is not None:
            self.np_random, self._np_random_seed = rng, seed
        self.agents = self.possible_agents[:]
        obs = core.observe()[0].astype(self._obs_dtype)
        V0 = float(core.ftb_value()[0])
        ftb = self.scenario.ftb
        admissible = bool(V0 <= ftb.c1 and float(np.sum(core.w**2)) <= ftb.delta)
        e = core.tracking_error()[0]
        u0 = np.zeros(core.m)
        infos = self._infos(e, np.broadcast_to(u0, (core.N, core.m)), V0, 0.0)
        for info in infos.values():
            info["ftb_admissible"] = admissible
        if self._renderer is not None:
            self._renderer.reset()
            self._renderer.record(0.0, np.linalg.norm(e, axis=1), V0 / ftb.c2)
        return dict(zip(self.agents, obs)), infos

    def _infos(self, e: np.ndarray, u: np.ndarray, V: float, t: float) -> dict:
        ratio = V / self.scenario.ftb.c2
        margin = 1.0 - ratio
        return {agent: {"tracking_error": ei, "control": ui, "ftb_value": V, "ftb_ratio": ratio,
                        "ftb_margin": margin, "time": t}
                for agent, ei, ui in zip(self.agents, e, u)}

    def validate_action(self, agent: str, action) -> np.ndarray:
        """One agent's action as a float array (m + k,); ActionError naming the agent otherwise."""
        if agent not in self._agent_keys:
            raise ActionError(f"unknown agent {agent!r}{suggest(agent, self.possible_agents)}")
        try:
            a = np.asarray(action)
        except (TypeError, ValueError):  # ragged nesting
            a = np.asarray(None)
        if a.dtype.kind not in "fiu":
            raise ActionError(f"action of {agent} must be an array of {self.core.act_dim} real numbers, "
                              f"got {action!r}")
        if a.shape != (self.core.act_dim,):
            raise ActionError(f"action of {agent} has shape {a.shape}, expected ({self.core.act_dim},) "
                              "= m + message_size")
        bound = self.scenario.info.action_bound
        if not np.all(np.abs(a) <= bound):
            raise ActionError(f"action of {agent} has a NaN or inf entry or one beyond action_bound: every "
                              f"entry must be finite with |a| <= {bound:g}")
        return a

    def _stack(self, actions: dict) -> np.ndarray:
        check_action_dict(actions, self.agents, self._agent_keys)  # live agents: all of them or none
        try:
            a = np.array([actions[agent] for agent in self.possible_agents])
        except (TypeError, ValueError):  # ragged: found and named below
            a = np.empty(0, dtype=object)
        if a.shape != (self.core.N, self.core.act_dim) or a.dtype.kind not in "fiu":
            for agent in self.possible_agents:
                self.validate_action(agent, actions[agent])
        return a[None]

    def step(self, actions: dict):
        a = self._stack(actions)
        try:
            obs, reward, terminated, truncated, info = self.core.step(a)
        except ActionError as exc:
            raise exc.for_agent(self.possible_agents.__getitem__) from None
        V, t = info["ftb_value"].item(), info["time"].item()
        e = info["error"][0]
        agents = self.agents
        infos = self._infos(e, info["u"][0], V, t)
        term, trunc = bool(terminated[0]), bool(truncated[0])
        out = (dict(zip(agents, obs[0].astype(self._obs_dtype))), dict(zip(agents, reward[0].tolist())),
               dict.fromkeys(agents, term), dict.fromkeys(agents, trunc), infos)
        if self._renderer is not None:
            self._renderer.record(t, np.linalg.norm(e, axis=1), V / self.scenario.ftb.c2)
        if term or trunc:
            self.agents = []
        return out

    def state(self) -> np.ndarray:
        return self.core.state()[0]

    def render(self):
        if self._renderer is None:
            warnings.warn("render() called with render_mode=None; pass render_mode='rgb_array' or "
                          "'human' to parallel_env()", stacklevel=2)
            return None
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()


def parallel_env(scenario="paper-v0", render_mode: str | None = None, **overrides) -> FTMASParallelEnv:
    """The PettingZoo ParallelEnv of a scenario (see ``FTMASParallelEnv``)."""
    return FTMASParallelEnv(scenario, render_mode=render_mode, **overrides)


class FTMASAECEnv(parallel_to_aec_wrapper):
    """The AEC face: agents act in turn and the engine steps after the last one.

    Each action is validated when it is given, so a bad action raises at the agent that sent it and is
    not stored: the same agent may then act again with a valid one, and the env stays usable.
    """

    def step(self, action) -> None:
        agent = self.agent_selection
        if not (self.terminations[agent] or self.truncations[agent]):
            action = self.env.validate_action(agent, action)
        super().step(action)


def env(scenario="paper-v0", render_mode: str | None = None, **overrides):
    """The same task as a PettingZoo AEC env (agents act in turn, the step happens after the last)."""
    return OrderEnforcingWrapper(FTMASAECEnv(parallel_env(scenario, render_mode=render_mode, **overrides)))


def check_reset_options(options, stacklevel: int = 2) -> dict:
    """The known reset options of ``options`` (a dict or None); unknown keys are warned about, not used.

    PettingZoo's own API test passes unknown options, so they warn instead of raising.
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise OptionError(f"reset options must be a dict with keys {list(INITIAL_CONDITION_KEYS)}, "
                          f"got {type(options).__name__}")
    unknown = sorted(set(options) - set(INITIAL_CONDITION_KEYS), key=str)
    if unknown:
        warnings.warn(f"reset options {unknown} are not used; known keys: {list(INITIAL_CONDITION_KEYS)}",
                      stacklevel=stacklevel)
    return {k: v for k, v in options.items() if k in INITIAL_CONDITION_KEYS}
