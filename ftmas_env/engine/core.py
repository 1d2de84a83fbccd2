"""The batched task engine: B independent copies of a scenario's N followers and leader.

Every face of the project (the PettingZoo ParallelEnv, the Gymnasium centralized view, the SB3
VecEnv) is a thin layer over ``BatchedFTMAS``; arrays are (B, N, dim) throughout.

One step, from time t_k = k dt to t_{k+1}, walks the stages of ``ftmas_env.engine.pipeline``:
    actions (B, N, m + k) -> u = u_max * clip(a[..., :m], -1, 1) (the documented input saturation),
                             messages = a[..., m:] (delivered in the observation at t_{k+1});
    exact ZOH step of followers and leader; channel; observations; e_i = x_i - x_0 at t_{k+1};
    reward (B, N) and termination (B,) per ``ftmas_env.rewards``; truncation at the horizon.
At small batch x agents, with a compiled draw of every kind acting in the dynamics stage, the same step runs as one
compiled kernel (``ftmas_env.engine.fused``) with the hooks of the kinds around it, with the same numbers bit for bit.
"""

from __future__ import annotations

import copy

import numba
import numpy as np

from ftmas_env.engine.channel import ChannelState
from ftmas_env.engine.draws import is_registered
from ftmas_env.engine.fused import (
    Outputs,
    Streams,
    advance_and_gather,
    checked_next_step,
    dynamics_of,
    fused_actions,
    fused_step,
    fused_step_with_channel,
    gather_of,
    row_maps,
    step_dynamics,
)
from ftmas_env.engine.layout import BufferLayout, engine_bytes
from ftmas_env.engine.observations import ObservationBuilder
from ftmas_env.engine.pipeline import STAGES, Link, StepContext
from ftmas_env.engine.simulator import LinearSimulator
from ftmas_env.engine.streams import step_hash
from ftmas_env.errors import ActionError, OptionError
from ftmas_env.rewards import Score
from ftmas_env.scenario import Scenario
from ftmas_env.seeding import perturbation_keys
from ftmas_env.validation import check_keys, check_memory, integer

INITIAL_CONDITION_KEYS = ("leader_state", "follower_states", "disturbance_states")


class InitialConditions(dict):
    """Initial conditions as ``BatchedFTMAS.validate_initial`` checked them, for ``batch`` envs: float arrays of
    shape (batch, ...) by key. ``reset`` takes them as they are, so a face that validates first (to refuse a
    bad call before it draws from a generator) validates once."""

    def __init__(self, arrays: dict, batch: int):
        super().__init__(arrays)
        self.batch = batch


#: Observation bytes of one block of envs: the channel and sensing stages run block by block, so that a
#: block's source rows, receiver slots and observations stay in the processor's cache between the stages.
BLOCK_BYTES = 1024 * 1024
#: Follower rows (batch x agents) up to which a step runs as one kernel (``fused``): ``benchmarks/speed_env.py``
#: measured it at 1.9x the stage walk's steps/s at 4 rows, 1.08x at 384 and 0.96x at 1,024 (beyond, the stage
#: walk's passes over whole arrays win).
FUSED_MAX_ROWS = 512


class BatchedFTMAS:
    """B copies of ``scenario``. Each env's state lives in one flat buffer row: the N follower rows
    [x_i, w_i, u_i, y_i] and the leader row [x_0, v, k, 1, y_0, Gamma0^T, t] of ``LinearSimulator``,
    then the messages (N, k) and the observation constants, so that a step is two matrix products and
    an observation one gather.
    """

    def __init__(self, scenario: Scenario, batch_size: int = 1):
        if not isinstance(scenario, Scenario):
            raise OptionError(f"BatchedFTMAS needs a Scenario (see ftmas_env.get_scenario), got "
                              f"{type(scenario).__name__}")
        self.scenario = sc = scenario
        self.B, self.N = B, N = integer(batch_size, "batch_size", minimum=1, error=OptionError), scenario.n_agents
        a = sc.agent
        self.n, self.m, self.r, self.k = n, m, r, k = a.n, a.m, a.r, sc.info.message_size
        check_memory(engine_bytes(sc, B), f"{B} env(s) of {sc.id} with {N} followers",
                     "use a smaller batch_size or fewer followers", error=OptionError)
        plant = a  # the true follower model: the scenario's, changed by kinds such as an exosystem mismatch
        for kind in sc.perturbation_kinds:
            plant = kind.plant(plant)
        self.sim = sim = LinearSimulator(plant, sc.leader, sc.dt, u_scale=sc.u_max)
        self.layout = BufferLayout(sc)
        self.observer = ObservationBuilder(sc, self.layout)
        self.obs_dim = self.observer.layout.dim
        self.act_dim = sc.action_dim
        self._score = Score(sc)
        self._period = sc.control_period
        self._u_max = sc.u_max
        self._action_bound = sc.info.action_bound
        with np.errstate(over="ignore"):  # a bound beyond float32 is inf for float32 actions, as numpy compares
            #: the bound in each float dtype of actions the fused step takes: numpy compares an array with a Python
            #: number in the array's dtype
            self._typed_bounds = {np.dtype(np.float64): np.float64(self._action_bound),
                                  np.dtype(np.float32): np.float32(self._action_bound)}
        self.buffer = np.zeros((B, self.layout.dim))
        src = self.layout.slices
        self.rows = self.buffer[:, src["rows"]].reshape(B, N, sim.follower_width)
        self.leader_rows = self.buffer[:, src["leader"]]
        self.messages = self.buffer[:, src["msg"]].reshape(B, N, k)
        self.buffer[:, src["const"]] = self.layout.constants
        f, ld = sim.follower_fields, sim.leader_fields
        self.x = self.rows[..., f["x"]:f["x"] + n]
        self.w = self.rows[..., f["w"]:f["w"] + r]
        self.z = self.rows[..., : f["u"]]  # [x_i, w_i]
        self.u_normalized = self.rows[..., f["u"]:f["u"] + m]  # u_i / u_max, saturated to [-1, 1]
        self.y = self.rows[..., f["y"]:]
        self.x0 = self.leader_rows[:, ld["x0"]:ld["x0"] + n]
        self._x0_bcast = self.x0[:, None, :]
        self.z0 = self.leader_rows[:, : ld["k"]]  # [x_0, v]
        self._k = self.leader_rows[:, ld["k"]]
        self._t = self.leader_rows[:, ld["t"]]
        self._gamma = self.leader_rows[:, ld["gamma"]:ld["t"]]
        self.z0[:, n:] = sc.leader.v0
        sim.refresh_outputs(self.rows, self.leader_rows)
        self._init_perturbations()

    def _init_perturbations(self) -> None:
        """The perturbation pipeline: the kinds by stage, their per-env state, the channel state."""
        sc, B, N, D = self.scenario, self.B, self.N, self.layout.D
        self.perturbations = [copy.copy(kind) for kind in sc.perturbation_kinds]  # each allocates its own state
        #: the kinds whose hooks a step calls, by stage (every kind is allocated and reset)
        self._stages = {stage: [p for p in self.perturbations if p.stage == stage and p.per_step] for stage in STAGES}
        self._keys = np.zeros(B, dtype=np.uint64)  # per-env key of the counter-based streams
        #: (B,) uint64: the hash of each env's key and current step, from which the step's numbers come
        self.step_hashes = np.zeros(B, dtype=np.uint64)
        self.link, self._link_ints = Link.zeros(B, N, D)
        per_block = max(1, BLOCK_BYTES // (8 * N * self.obs_dim))
        #: slices of at most ``per_block`` envs: the blocks of the channel and sensing stages
        self._blocks = [slice(start, min(start + per_block, B)) for start in range(0, B, per_block)]
        self.channel, self._no_receivers = None, np.zeros((B, 0))
        if self.layout.has_receivers:  # also without neighbour slots (D = 0): the leader information may be delayed
            lay, max_delay = self.layout, max(p.max_delay for p in self.perturbations)
            check_memory(lay.channel_bytes(B, max_delay),
                         f"the delay buffer of {B} env(s)", "use a shorter delay, a smaller batch or fewer followers",
                         error=OptionError)
            self.channel = ChannelState(B, lay, max_delay)
        #: the one argument of every hook (``ftmas_env.engine.pipeline``)
        self.context = StepContext(u=self.u_normalized, x=self.x, w=self.w, y=self.y, x0=self.x0, link=self.link,
                                   step_hashes=self.step_hashes, layout=self.layout, observation=self.observer.layout,
                                   batch=B, agents=N, envs=slice(0, B))
        for pert in self.perturbations:
            pert.allocate(self.context)
        #: the kind that gives each follower its own true model (``Perturbation.heterogeneous``), or None
        self._models = next((p for p in self.perturbations if p.heterogeneous), None)
        if self._models is not None:
            self.sim.heterogeneous(B, N)
        #: the arguments of the observation gather, over the channel's receivers where there is a channel state
        self._gather = gather_of(self.observer, self._no_receivers if self.channel is None else self.channel.receivers,
                                 self.link.graph)
        #: with a compiled draw of every kind acting in the dynamics stage (``ftmas_env.engine.draws``) and at most
        #: FUSED_MAX_ROWS follower rows, the step is one kernel (``ftmas_env.engine.fused``) with the hooks of the
        #: kinds around it, bit-identical to the stage walk
        compiled_dynamics = all(p.draw is not None for p in self._stages["dynamics"])
        fused = compiled_dynamics and B * N <= FUSED_MAX_ROWS
        self._fused = row_maps(self.sim, self.layout) if fused else None
        #: the compiled dynamics stage's arguments (``fused.Dynamics``) when every dynamics kind acting at a step has a
        #: draw, for the fused kernel and the stage walk alike (None: none acts at a step, or one has a Python hook)
        self._dynamics = dynamics_of(self._stages["dynamics"], self.sim, N) if compiled_dynamics else None
        channel_kinds = self._stages["channel"]
        #: whether the fused step runs the channel stage before its dynamics, none of its kinds reading the state:
        #: the kernel then also runs the channel state's step and the gather
        self._channel_first = all(not p.reads_state for p in channel_kinds)
        #: the channel kinds' compiled draws when every one has one (``ftmas_env.engine.draws``): the fused
        #: kernel runs them; else None, and the fused step calls their hooks before its kernel
        self._draws = tuple(p.draw for p in channel_kinds) if channel_kinds and all(
            p.draw is not None for p in channel_kinds) else None
        for kind in channel_kinds + self._stages["dynamics"]:
            if kind.draw is not None and not is_registered(kind.draw):
                raise OptionError(f"perturbation kind {kind.kind!r} has a draw of numba type "
                                  f"{numba.typeof(kind.draw)} with no registered function: register one with "
                                  "ftmas_env.engine.draws.register_draw")
        #: the Gather's arrays that the kernel of a channel stage takes (the receivers and graph it has)
        self._gather_tables = self._gather[0], self._gather[2], self._gather[3]
        #: the channel state's arguments of the fused kernel (None: no channel state)
        self._channel_args = None if self.channel is None else (self.channel.tables, self.channel.slots)
        #: whether the fused kernel runs a channel stage (channel kinds or a channel state, none reading the state)
        self._channel_in_kernel = self._channel_first and (self.channel is not None or bool(channel_kinds))
        self._streams = tuple(Streams(self._keys, self.link.step, self.step_hashes))
        self._link = tuple(self.link)  # the kernels' argument: its arrays change in place
        self._cost = np.empty((B, N))  # the fused step's scratch: each follower's e_i^T R e_i

    # ----- copies and pickles: the views are rebuilt over the copied buffer ----------------------------
    def _dynamic_arrays(self) -> dict[str, np.ndarray]:
        """Every array of the perturbation pipeline that changes during an episode, by a stable name."""
        out = {"keys": self._keys, "hash": self.step_hashes}
        out.update({f"link.{k}": v for k, v in self.link._asdict().items()})
        if self.channel is not None:
            out.update({f"channel.{k}": v for k, v in vars(self.channel).items() if isinstance(v, np.ndarray)})
        for i, pert in enumerate(self.perturbations):
            out.update({f"{i}.{k}": v for k, v in vars(pert).items() if isinstance(v, np.ndarray)})
        if self._models is not None:
            out["sim.follower_map_T"] = self.sim.follower_map_T  # each follower's discretized true model
        return out

    def __getstate__(self) -> dict:
        return {"scenario": self.scenario, "batch_size": self.B, "buffer": self.buffer,
                "dynamic": self._dynamic_arrays()}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["scenario"], state["batch_size"])
        self.buffer[...] = state["buffer"]
        mine = self._dynamic_arrays()
        for name, value in state["dynamic"].items():
            mine[name][...] = value

    # ----- views of the state -------------------------------------------------------------------
    @property
    def steps(self) -> np.ndarray:
        """Steps taken since reset (B,) int."""
        return self._k.astype(np.int64)

    @property
    def time(self) -> np.ndarray:
        """Time (B,) in seconds: k dt (to rounding)."""
        return self._t.copy()

    def tracking_error(self) -> np.ndarray:
        """e_i = x_i - x_0, (B, N, n)."""
        return self.x - self.x0[:, None, :]

    def ftb_value(self) -> np.ndarray:
        """V = e^T (I_N (x) R) e, (B,)."""
        return self.scenario.ftb.quadratic(self.tracking_error()).sum(axis=1)

    def gamma(self) -> np.ndarray:
        """Gamma0(t)^T (B, m, q)."""
        return self._gamma.reshape(self.B, self.m, -1)

    @property
    def graph(self) -> np.ndarray:
        """The current communication graph of each env (B,): an index into ``scenario.communication_graphs``."""
        return self.link.graph

    def observe(self) -> np.ndarray:
        """Local observations (B, N, obs_dim), float64: what each follower receives and measures now.

        The gather of the current graph (with a delay or packet loss, the neighbour and leader blocks come
        from the channel's receiver slots), then the sensing perturbations. Calling it twice at the same step
        gives the same array.
        """
        return self._run_blocks(advance=False)

    def _run_blocks(self, advance: bool, obs: np.ndarray | None = None) -> np.ndarray:
        """Block by block of envs: the channel stage of this step if ``advance`` (the channel kinds, then the
        channel state), then the sensing stage: the gather of the observations, unless ``obs`` (B, N, obs_dim)
        holds them already, then the sensing kinds."""
        gathered = obs is not None
        obs = np.empty((self.B, self.N, self.obs_dim)) if obs is None else obs
        link, channel, ctx = self.link, self.channel, self.context
        ctx.obs = obs
        for envs in self._blocks:
            ctx.envs = envs
            if advance:
                for pert in self._stages["channel"]:
                    pert.channel(ctx)
            if advance and channel is not None:  # then obs is None: a kernel that gathers also ran the channel
                advance_and_gather(self.buffer, channel.tables, channel.slots, self._link, self._gather, obs,
                                   envs.start, envs.stop)
            elif not gathered:
                self.observer.build(self.buffer, self._gather[1], link.graph, obs, envs)
            for pert in self._stages["sensing"]:
                pert.sensing(ctx)
        ctx.envs, ctx.obs = slice(0, self.B), None
        return obs

    def state(self) -> np.ndarray:
        """Global state (B, state_dim) = [x_0, v, x_1..x_N, w_1..w_N, messages, t] (``state_slices``)."""
        return self.buffer[:, self.layout.state_index]

    @property
    def state_dim(self) -> int:
        return self.layout.state_index.size

    # ----- reset and step -----------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, env_ids=None, initial: dict | None = None) -> None:
        """Reset envs ``env_ids`` (default all): sample the initial distribution from ``rng``, then
        overwrite with any explicit ``initial`` conditions (keys INITIAL_CONDITION_KEYS; shapes
        (n,), (N, n), (N, r), or with a leading batch axis over env_ids).

        Everything is validated before ``rng`` is drawn from or any state changes: a rejected reset
        leaves the engine and the generator as they were.
        """
        ids = self._env_ids(env_ids)
        b = len(ids)
        given = initial if isinstance(initial, InitialConditions) and initial.batch == b else \
            self.validate_initial(initial, b)
        init = self.scenario.init
        x0 = rng.uniform(-init.leader_halfwidth, init.leader_halfwidth, (b, self.n))
        x = rng.uniform(-init.follower_halfwidth, init.follower_halfwidth, (b, self.N, self.n))
        w = np.asarray(init.w0) + rng.uniform(-init.w_spread, init.w_spread, (b, self.N, self.r))
        x0, x, w = (given.get(key, default) for key, default in zip(INITIAL_CONDITION_KEYS, (x0, x, w)))
        self.rows[ids] = 0.0
        self.leader_rows[ids] = 0.0
        self.messages[ids] = 0.0
        self.x0[ids] = x0
        self.z0[ids, self.n:] = self.scenario.leader.v0
        self.x[ids] = x
        self.w[ids] = w
        self.sim.refresh_outputs(self.rows, self.leader_rows)
        if self.perturbations:
            self._reset_perturbations(ids, rng)

    def _reset_perturbations(self, ids: np.ndarray, rng: np.random.Generator) -> None:
        self._keys[ids] = perturbation_keys(rng, len(ids))
        self.step_hashes[ids] = step_hash(self._keys[ids], np.zeros(len(ids), dtype=np.int64))
        self.link.graph[ids] = 0
        self.link.step[ids] = 0
        self.link.delay[ids] = 0
        self.link.leader_delay[ids] = 0
        self.link.delivered[ids] = True
        ctx = self.context
        ctx.env_ids = ids
        for pert in self.perturbations:
            pert.reset(ctx)
        ctx.env_ids = None
        if self._models is not None:
            self.sim.set_models(ids, *self._models.models(ids))
        if self.channel is not None:
            self.channel.reset(ids, self.buffer[ids])

    def _env_ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.B)
        ids = np.atleast_1d(np.asarray(env_ids))
        if ids.dtype.kind not in "iu" or ids.ndim != 1 or ids.size == 0 or ids.min() < 0 or ids.max() >= self.B \
                or np.unique(ids).size != ids.size:
            raise OptionError(f"env_ids must be distinct integers in [0, {self.B}), got {env_ids!r}")
        return ids

    def validate_initial(self, initial: dict | None, b: int) -> InitialConditions:
        """Explicit initial conditions as float arrays of shape (b, ...), checked: keys, numbers, shapes."""
        if initial is None:
            return InitialConditions({}, b)
        if not isinstance(initial, dict):
            raise OptionError(f"initial conditions must be a dict with keys {list(INITIAL_CONDITION_KEYS)}, "
                              f"got {type(initial).__name__}")
        check_keys(initial, INITIAL_CONDITION_KEYS, "the initial conditions", error=OptionError)
        shapes = dict(zip(INITIAL_CONDITION_KEYS, ((self.n,), (self.N, self.n), (self.N, self.r))))
        out = {}
        for key, shape in shapes.items():
            if initial.get(key) is None:
                continue
            try:
                raw = np.asarray(initial[key])
            except (TypeError, ValueError):
                raw = np.asarray(None)
            if raw.dtype.kind not in "iuf":
                raise OptionError(f"reset option {key!r} must be an array of numbers of shape {shape}, "
                                  f"got {initial[key]!r}")
            if raw.shape not in (shape, (b, *shape)):
                raise OptionError(f"reset option {key!r} has shape {raw.shape}, expected {shape} or {(b, *shape)}")
            value = raw.astype(np.float64)
            if not np.all(np.isfinite(value)):
                raise OptionError(f"reset option {key!r} contains NaN or inf")
            out[key] = np.broadcast_to(value, (b, *shape))
        return InitialConditions(out, b)

    def validate_actions(self, actions) -> np.ndarray:
        """actions (B, N, act_dim) as an array; raises ActionError on shape, dtype or NaN/inf."""
        a = self._checked_array(actions)
        # One test for NaN, inf and the action bound (NaN fails every comparison).
        if not np.maximum.reduce(np.abs(a), axis=None) <= self._action_bound:
            raise self._action_error(a, np.argwhere(~(np.abs(a) <= self._action_bound))[0])
        return a

    def _checked_array(self, actions) -> np.ndarray:
        """actions as an array of real numbers of shape (B, N, act_dim); ActionError otherwise."""
        a = np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise ActionError(f"actions must be real numbers, got dtype {a.dtype}")
        if a.shape != (self.B, self.N, self.act_dim):
            raise ActionError(f"actions have shape {a.shape}, expected (batch, agents, m + k) = "
                              f"{(self.B, self.N, self.act_dim)}")
        return a

    def _action_error(self, a: np.ndarray, bad) -> ActionError:
        """The ActionError of the entry ``bad`` (env, agent, column) of the actions ``a``."""
        value = a[tuple(bad)]
        what = "a NaN or inf entry" if not np.isfinite(value) else f"the entry {value:g} beyond action_bound"
        reason = f"has {what}; every entry must be finite with |a| <= {self._action_bound:g}"
        return ActionError(f"action of env {bad[0]}, agent {bad[1]} {reason}", env=int(bad[0]), agent=int(bad[1]),
                           reason=reason)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every env one decision: ``scenario.control_period`` engine steps with the same actions. Returns
        obs (B,N,obs_dim), reward (B,N), terminated (B,), truncated (B,), info {"error" (B,N,n), "ftb_value" (B,),
        "ftb_peak" (B,), "u" (B,N,m), "time" (B,)}.

        Each engine step walks the stages of ``ftmas_env.engine.pipeline`` in order: action, dynamics, channel and
        sensing (block by block of envs), score. Over a control period, the reward is the sum of the engine
        steps' rewards and "ftb_peak" the largest V of its engine steps (the FTB bound is checked at every one);
        an env that terminates or is truncated within the period returns the outputs of that engine step (its
        reward summed up to it), and its engine state runs on to the end of the period, to be reset as every ended
        env must be. The actions are validated before any state changes, so a rejected step leaves the engine as
        it was.
        """
        obs, reward, terminated, truncated, info = self._engine_step(actions)
        info["ftb_peak"] = info["ftb_value"]
        if self._period == 1:
            return obs, reward, terminated, truncated, info
        ended = terminated | truncated
        peak = info["ftb_value"].copy()
        info["ftb_peak"] = peak
        for _ in range(self._period - 1):
            if ended.all():
                break
            step_obs, step_reward, step_terminated, step_truncated, step_info = self._engine_step(actions)
            live = ~ended
            reward[live] += step_reward[live]
            np.maximum(peak, np.where(live, step_info["ftb_value"], peak), out=peak)
            for mine, theirs in ((obs, step_obs), (terminated, step_terminated), (truncated, step_truncated),
                                 *((info[key], step_info[key]) for key in step_info)):
                mine[live] = theirs[live]
            ended |= step_terminated | step_truncated
        return obs, reward, terminated, truncated, info

    def _engine_step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One engine step of dt (``step`` without the control period)."""
        if self._fused is not None:
            return self._fused_step(actions)
        a = self.validate_actions(actions)
        ctx, stages = self.context, self._stages
        # action: saturation, then the action kinds
        u = self.u_normalized
        np.maximum(a[..., : self.m], -1.0, out=u)
        np.minimum(u, 1.0, out=u)
        for pert in stages["action"]:
            pert.action(ctx)
        self.messages[...] = a[..., self.m:]
        # dynamics: the exact step (with the outputs of the new state), then the dynamics kinds
        self.sim.step(self.rows, self.leader_rows)
        if self._dynamics is not None:  # every kind's draw and the changed outputs, in one kernel
            step_dynamics(self._dynamics, self.link.step, self.step_hashes, self.rows)
        elif stages["dynamics"]:
            before = self.x.copy()
            for pert in stages["dynamics"]:
                pert.dynamics(ctx)
            # y = C x of the followers whose state a kind changed (the others keep the product's bits)
            self.sim.refresh_follower_outputs(self.rows, np.any(self.x != before, axis=-1))
        if self.perturbations:
            np.copyto(self.link.step, self._k, casting="unsafe")
            step_hash(self._keys, self.link.step, out=self.step_hashes)
        obs = self._run_blocks(advance=bool(self.perturbations))
        # score, from the true state
        e = self.x - self._x0_bcast
        reward, V, terminated, truncated = self._score(e, u, self._k, self._t)
        info = {"error": e, "ftb_value": V, "u": self.u_normalized * self._u_max, "time": self._t.copy()}
        return obs, reward, terminated, truncated, info

    def _fused_step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """``step`` at small batch, every dynamics kind with a compiled draw: one compiled kernel for the action,
        dynamics and score stages, the channel state's step and the gather, then the sensing hooks. Action hooks
        run on the inputs that ``fused_actions`` wrote before the kernel; channel hooks run before the kernel too,
        on the step's number and streams, when none of them reads the state (``Perturbation.reads_state``), else
        after it with the channel state and the gather (the stage walk)."""
        a = np.ascontiguousarray(self._checked_array(actions))  # one compiled kernel per dtype, not per layout
        bound = self._typed_bounds.get(a.dtype)
        if bound is None:  # integers, float16: checked and widened here
            a, bound = self.validate_actions(a).astype(np.float64), self._typed_bounds[np.dtype(np.float64)]
        B, N = self.B, self.N
        out = Outputs(np.empty((B, N, self.obs_dim)), np.empty((B, N)), np.empty(B), np.empty(B, dtype=bool),
                      np.empty(B, dtype=bool), np.empty((B, N, self.n)), np.empty((B, N, self.m)), np.empty(B),
                      self._cost)
        weights, ending = self._score.weights, self._score.ending
        act = not self._stages["action"]  # whether the kernel runs the action stage itself
        if not act:  # the check, the saturation and the messages, then the action hooks on the inputs
            bad = fused_actions(a, bound, self.buffer, self._fused)
            if bad >= 0:
                raise self._action_error(a, np.unravel_index(bad, a.shape))
            for pert in self._stages["action"]:
                pert.action(self.context)
        if self._channel_in_kernel and self._stages["channel"] and self._draws is None:  # hooks reading no state
            bad = checked_next_step(a, bound, self._k, self._streams)
            if bad >= 0:
                raise self._action_error(a, np.unravel_index(bad, a.shape))
            for pert in self._stages["channel"]:
                pert.channel(self.context)
        if self._channel_in_kernel:
            bad = fused_step_with_channel(a, bound, act, self.buffer, self._fused, weights, ending, self._keys,
                                          self.step_hashes, self._gather_tables, tuple(out), self._link_ints,
                                          self.link.delivered, self._draws, self._channel_args, self._dynamics)
        else:
            bad = fused_step(a, bound, act, self.buffer, self._fused, weights, ending, self._streams,
                             bool(self.perturbations), self._gather, self._channel_first, tuple(out), self._dynamics)
        if bad >= 0:
            raise self._action_error(a, np.unravel_index(bad, a.shape))
        if not self._channel_first:  # the channel hooks, the channel state's step, the gather, the sensing hooks
            obs = self._run_blocks(advance=True)
        elif self._stages["sensing"]:
            obs = self._run_blocks(advance=False, obs=out.obs)
        else:
            obs = out.obs
        info = {"error": out.error, "ftb_value": out.V, "u": out.u, "time": out.time}
        return obs, out.reward, out.terminated, out.truncated, info
