"""``Scenario``: everything one episode needs, frozen, validated, and serializable to/from JSON/YAML."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from ftmas_env import graphs
from ftmas_env.engine.perturbations import check_perturbations, kind_class
from ftmas_env.errors import FTMASError, ScenarioError, suggest
from ftmas_env.rewards import FTBSpec, RewardWeights
from ftmas_env.systems import AgentModel, Leader
from ftmas_env.validation import check_finite_tree, check_keys, check_memory, integer, real_number

OBSERVATION_DTYPES = ("float32", "float64")
MAX_STEPS = 10**9  # horizon / dt above this is a typo, not an episode
BYTES_PER_AGENT_MIN = 512  # the least an engine of one env needs per follower (observation index, rows, dicts)


@dataclass(frozen=True)
class InformationModel:
    """What a follower may observe (the information model of the README).

    own: "state" (x_i, what the paper's controller needs) or "output" (y_i = C x_i).
    leader: "state" (x_0) or "output" (y_0), seen only by pinned followers (g_i > 0).
    measure_disturbance: whether w_i (the "known waveform") is part of the observation.
    message_size: k, the length of the message each follower sends its neighbours (0 = none).
    action_bound: every action entry must satisfy |a| <= action_bound (messages are sent unchanged; the
    control part is saturated to [-1, 1] anyway). A finite bound keeps every action space a finite Box.
    observation_dtype: the dtype of the observations every face returns ("float32", what PettingZoo and
    the RL libraries expect, or "float64"); the engine computes in float64 either way.
    """

    own: str = "state"
    leader: str = "state"
    measure_disturbance: bool = True
    message_size: int = 0
    action_bound: float = 1e6
    observation_dtype: str = "float32"

    def __post_init__(self):
        for name in ("own", "leader"):
            if getattr(self, name) not in ("state", "output"):
                raise ScenarioError(f"info.{name} must be 'state' or 'output', got {getattr(self, name)!r}")
        if not isinstance(self.measure_disturbance, (bool, np.bool_)):
            raise ScenarioError(f"info.measure_disturbance must be true or false, got {self.measure_disturbance!r}")
        object.__setattr__(self, "message_size", integer(self.message_size, "info.message_size", minimum=0))
        object.__setattr__(self, "action_bound", real_number(self.action_bound, "info.action_bound", minimum=1.0))
        if self.observation_dtype not in OBSERVATION_DTYPES:
            raise ScenarioError(f"info.observation_dtype must be one of {OBSERVATION_DTYPES}, "
                                f"got {self.observation_dtype!r}")


@dataclass(frozen=True)
class InitialDistribution:
    """x_0(0) ~ U(-leader_halfwidth, +)^n, x_i(0) ~ U(-follower_halfwidth, +)^n independently,
    w_i(0) = w0 + U(-w_spread, +)^r. Leader exosystem v(0) = Leader.v0 (a known signal)."""

    leader_halfwidth: float = 1.0
    follower_halfwidth: float = 1.0
    w0: tuple[float, ...] = ()
    w_spread: float = 0.0

    def __post_init__(self):
        if not isinstance(self.w0, (list, tuple, np.ndarray)):
            raise ScenarioError(f"init.w0 must be a list of r numbers, got {self.w0!r}")
        object.__setattr__(self, "w0", tuple(real_number(x, f"init.w0[{i}]") for i, x in enumerate(self.w0)))
        for name in ("leader_halfwidth", "follower_halfwidth", "w_spread"):
            object.__setattr__(self, name, real_number(getattr(self, name), f"init.{name}", minimum=0.0))

    def max_error_quadratic(self, R: np.ndarray) -> float:
        """sup of e_i^T R e_i over the box e_i in [-(a0 + a), a0 + a]^n (vertex enumeration, n <= 12)."""
        n = R.shape[0]
        half = self.leader_halfwidth + self.follower_halfwidth
        if n > 12:
            return float(np.linalg.eigvalsh(R)[-1] * n * half**2)
        signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * n)).reshape(n, -1).T * half
        return float(np.max(np.einsum("ki,ij,kj->k", signs, R, signs)))


@dataclass(frozen=True, eq=False)
class Scenario:
    """A complete, frozen task definition.

    dt: the engine step (s), at which the plant is discretized exactly (ZOH), the channel runs and the FTB bound
    is checked; horizon: episode length (s); u_max: input bound (each u_i entry is saturated to [-u_max, u_max]);
    ftb: the FTB spec, whose c1 must cover the initial distribution; perturbations: specs ``{kind, params}`` of
    ``ftmas_env.engine.perturbations`` (empty: the paper's ideal conditions); control_period: the steps of dt
    between two decisions (the sampling period of a digital controller, ``decision_dt`` = control_period * dt
    seconds): every action is held over that many exact engine steps, the rewards are summed, the FTB bound is
    checked at every engine step, and observations and messages are delivered at decision times. The horizon must
    be a whole number of control periods.
    """

    id: str
    agent: AgentModel
    leader: Leader
    topology: graphs.Topology
    ftb: FTBSpec
    dt: float
    horizon: float
    u_max: float
    info: InformationModel = field(default_factory=InformationModel)
    init: InitialDistribution = field(default_factory=InitialDistribution)
    reward: RewardWeights = field(default_factory=RewardWeights)
    description: str = ""
    perturbations: tuple = ()
    control_period: int = 1

    def __post_init__(self):
        a, ldr = self.agent, self.leader
        if ldr.m != a.m:
            raise ScenarioError(f"leader input has m = {ldr.m} but the agents have m = {a.m}")
        if self.ftb.R.shape != (a.n, a.n):
            raise ScenarioError(f"FTB weight R has shape {self.ftb.R.shape}, expected ({a.n}, {a.n})")
        for name in ("id", "description"):
            if not isinstance(getattr(self, name), str):
                raise ScenarioError(f"{name} must be a string, got {getattr(self, name)!r}")
        for name in ("dt", "horizon", "u_max"):
            object.__setattr__(self, name, real_number(getattr(self, name), name, positive=True))
        if self.horizon / self.dt > MAX_STEPS:
            raise ScenarioError(f"horizon / dt = {self.horizon / self.dt:.3g} steps is more than {MAX_STEPS:.0e}: "
                                "raise dt or shorten the horizon")
        if self.horizon < self.dt:
            raise ScenarioError(f"horizon {self.horizon} s is shorter than one step dt = {self.dt} s")
        if len(self.init.w0) != a.r:
            raise ScenarioError(f"initial disturbance w0 has {len(self.init.w0)} entries, expected r = {a.r}")
        if self.n_steps != round(self.horizon / self.dt, 6):
            raise ScenarioError(f"horizon {self.horizon} s is not a whole number of steps of dt = {self.dt} s")
        object.__setattr__(self, "control_period", integer(self.control_period, "control_period", minimum=1))
        if self.n_steps % self.control_period:
            raise ScenarioError(f"horizon {self.horizon} s ({self.n_steps} steps of dt = {self.dt} s) is not a whole "
                                f"number of control periods of {self.control_period} steps: give a control_period "
                                f"that divides {self.n_steps}, or another horizon")
        T_steps = self.ftb.T / self.dt
        if self.control_period > 1 and self.ftb.T < self.horizon and (
                abs(T_steps - round(T_steps)) > 1e-9 * max(T_steps, 1) or round(T_steps) % self.control_period):
            raise ScenarioError(f"ftb.T = {self.ftb.T:g} s must be a whole number of control periods "
                                f"({self.control_period} x dt = {self.decision_dt:g} s) or at least the horizon, so "
                                "that the FTB window ends at a decision")
        sup_v0 = self.n_agents * self.init.max_error_quadratic(self.ftb.R)
        if self.ftb.c1 < sup_v0 * (1 - 1e-9):
            raise ScenarioError(f"FTB c1 = {self.ftb.c1} does not cover the initial distribution "
                                f"(sup e(0)^T (I (x) R) e(0) = {sup_v0:.4g}): raise c1 or shrink the box")
        w_sup = np.sum((np.abs(self.init.w0) + self.init.w_spread) ** 2) * self.n_agents
        if self.ftb.delta < w_sup * (1 - 1e-9):
            raise ScenarioError(f"FTB delta = {self.ftb.delta} is below sum_i |w_i(0)|^2 <= {w_sup:.4g} "
                                "of the initial distribution: raise delta")
        specs, kinds = check_perturbations(self.perturbations, self)
        object.__setattr__(self, "perturbations", specs)
        object.__setattr__(self, "_kinds", kinds)

    def __getstate__(self) -> dict:  # the kinds hold frozen mappings that do not pickle: built again on load
        return {k: v for k, v in self.__dict__.items() if k != "_kinds"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "_kinds", check_perturbations(self.perturbations, self)[1])

    @property
    def perturbation_kinds(self) -> tuple:
        """The kinds of ``perturbations``, built once when the scenario was checked, in stage order: an engine
        takes a shallow copy of each (``ftmas_env.engine.perturbations.Perturbation``)."""
        return self._kinds

    @cached_property
    def communication_graphs(self) -> tuple[graphs.Topology, ...]:
        """The graphs the followers may communicate on: a switching list, else the scenario's topology."""
        for pert in self._kinds:
            listed = pert.graphs()
            if listed:
                return tuple(listed)
        return (self.topology,)

    @property
    def uses_channel_state(self) -> bool:
        """Whether a perturbation needs the history ring and receiver slots (a delay or packet loss)."""
        return any(kind_class(spec.kind).uses_channel_state for spec in self.perturbations)

    @property
    def n_agents(self) -> int:
        return self.topology.n_agents

    @property
    def n_steps(self) -> int:
        return int(round(self.horizon / self.dt))

    @property
    def decision_dt(self) -> float:
        """The time between two decisions (s): control_period * dt."""
        return self.control_period * self.dt

    @property
    def n_decisions(self) -> int:
        """The decisions of an episode: n_steps / control_period."""
        return self.n_steps // self.control_period

    @property
    def action_dim(self) -> int:
        return self.agent.m + self.info.message_size

    def scaled_init(self, scale) -> Scenario:
        """A copy whose initial box is ``scale`` (> 0, dimensionless) times as wide.

        init.leader_halfwidth and init.follower_halfwidth are multiplied by scale, ftb.c1 and ftb.c2 by
        scale**2: V = sum_i e_i^T R e_i is quadratic in the error, so a c1 that was the largest V(0) of the
        box stays so. The disturbance's initial state (init.w0, init.w_spread), T, R and delta are unchanged;
        the description says the box is scaled.
        """
        s = real_number(scale, "init_scale", positive=True)
        init = dataclasses.replace(self.init, leader_halfwidth=s * self.init.leader_halfwidth,
                                   follower_halfwidth=s * self.init.follower_halfwidth)
        ftb = dataclasses.replace(self.ftb, c1=s**2 * self.ftb.c1, c2=s**2 * self.ftb.c2)
        note = f"Initial box scaled by init_scale = {s:.12g}."
        return dataclasses.replace(self, init=init, ftb=ftb, description=f"{self.description} {note}".strip())

    def replace(self, **changes) -> Scenario:
        """A copy with top-level fields (dt, horizon, u_max, ftb, info, ...) or their sub-fields replaced.

        Sub-fields are accepted by name too: ``message_size``, ``c2``, ``effort_weight``, ... A section
        (agent, leader, topology, ftb, info, init, reward) is replaced whole by its model object or by a
        mapping in the scenario file's form (checked as a file is: unknown or missing keys, non-finite
        numbers), e.g. ``topology={"n_agents": 3, "edges": [[0, 1], [1, 2]], "pinning": [1, 0, 0]}``.
        ``init_scale=s`` widens the initial box s times (``scaled_init``: halfwidths x s, c1 and c2 x s**2);
        it is applied first, so a field given by name in the same call keeps the value given.
        """
        if "init_scale" in changes:
            scaled = self.scaled_init(changes.pop("init_scale"))
            return scaled.replace(**changes) if changes else scaled
        sub = {"info": InformationModel, "init": InitialDistribution, "reward": RewardWeights, "ftb": FTBSpec}
        models = {"agent": AgentModel, "leader": Leader, "topology": graphs.Topology, **sub}
        top = {f.name for f in dataclasses.fields(self)}
        mapped = {key: value for key, value in changes.items() if key in models and isinstance(value, Mapping)}
        if mapped:
            rebuilt = scenario_from_dict({**self.to_dict(), **mapped})
            return rebuilt.replace(**{k: v for k, v in changes.items() if k not in mapped})
        bad = [key for key, value in changes.items() if key in models and not isinstance(value, models[key])]
        if bad:
            keys = ", ".join(_section_keys()[bad[0]])
            raise ScenarioError(f"override {bad[0]!r} must be a {models[bad[0]].__name__} or a mapping with the "
                                f"keys of the scenario file's {bad[0]!r} section ({keys}), got "
                                f"{type(changes[bad[0]]).__name__}; to change one field, pass it by name (e.g. "
                                "c2=..., message_size=...)")
        direct = {k: v for k, v in changes.items() if k in top}
        nested: dict[str, dict] = {}
        for key, value in changes.items():
            if key in top:
                continue
            owner = next((name for name, cls in sub.items()
                          if key in {f.name for f in dataclasses.fields(cls)}), None)
            if owner is None:
                sub_fields = {f.name for cls in sub.values() for f in dataclasses.fields(cls)}
                valid = sorted(top | sub_fields | {"init_scale"})
                raise ScenarioError(f"unknown scenario override {key!r}{suggest(key, valid)}; valid names: "
                                    f"{', '.join(valid)}")
            nested.setdefault(owner, {})[key] = value
        for owner, values in nested.items():
            direct[owner] = dataclasses.replace(direct.get(owner, getattr(self, owner)), **values)
        return dataclasses.replace(self, **direct)

    def to_dict(self) -> dict:
        """JSON-ready description; ``scenario_from_dict(s.to_dict())`` rebuilds an equal scenario."""
        return {
            "id": self.id, "description": self.description,
            "agent": self.agent.to_dict(), "leader": self.leader.to_dict(),
            "topology": self.topology.to_dict(), "ftb": self.ftb.to_dict(),
            "dt": self.dt, "horizon": self.horizon, "u_max": self.u_max,
            "info": dataclasses.asdict(self.info), "init": dataclasses.asdict(self.init),
            "reward": dataclasses.asdict(self.reward),
            "perturbations": [spec.to_dict() for spec in self.perturbations],
            "control_period": self.control_period,
        }


SECTIONS = {
    "agent": ("A", "B", "C", "F", "Phi", "check_assumptions"),
    "leader": ("S", "v0", "gamma_map", "theta0"),
    "topology": ("n_agents", "edges", "adjacency", "pinning", "positions", "directed"),
}
REQUIRED = {
    "": ("agent", "leader", "topology", "ftb", "dt", "horizon", "u_max"),
    "agent": ("A", "B", "C", "F", "Phi"),
    "leader": ("S", "v0", "gamma_map", "theta0"),
    "topology": ("pinning",),
    "ftb": ("c1", "c2", "T", "R", "delta"),
}


def _section_keys() -> dict[str, tuple[str, ...]]:
    dataclass_sections = {"ftb": FTBSpec, "info": InformationModel, "init": InitialDistribution,
                          "reward": RewardWeights}
    keys = dict(SECTIONS)
    keys.update({name: tuple(f.name for f in dataclasses.fields(cls)) for name, cls in dataclass_sections.items()})
    return keys


def _check_schema(d) -> None:
    """Known keys at every level, required keys present, one form of topology (errors name the path)."""
    check_keys(d, [f.name for f in dataclasses.fields(Scenario)], "the scenario")
    sections = _section_keys()
    for name, keys in sections.items():
        if name in d:
            check_keys(d[name], keys, f"scenario section {name!r}")
    for where, keys in REQUIRED.items():
        block = d if where == "" else d.get(where, {})
        missing = [k for k in keys if k not in block]
        if missing:
            label = "the scenario" if where == "" else f"scenario section {where!r}"
            raise ScenarioError(f"{label} lacks {missing}; required keys: {list(keys)}")
    top = d["topology"]
    if ("adjacency" in top) == ("edges" in top or "n_agents" in top):
        raise ScenarioError("scenario section 'topology' needs either 'adjacency' (N x N) or both 'n_agents' "
                            "and 'edges' ([[i, j, w_ij], ...]), not both and not neither")
    if "edges" in top and "n_agents" not in top or "n_agents" in top and "edges" not in top:
        raise ScenarioError("scenario section 'topology' needs 'n_agents' together with 'edges'")


def _topology_size(top) -> tuple[int, int | None, str]:
    """(N, the number of edges or None for a dense adjacency, the fix) of a scenario's topology section, read
    without walking its lists."""
    if "adjacency" not in top:
        edges = top["edges"]
        return (integer(top["n_agents"], "topology.n_agents", minimum=1),
                len(edges) if isinstance(edges, (list, tuple, np.ndarray)) else 0,
                "lower topology.n_agents or give fewer topology.edges")
    W = top["adjacency"]
    rows = len(W) if isinstance(W, (list, tuple, np.ndarray)) else 0  # a sparse matrix from code: not a file's
    return rows, None, ("give fewer followers, or topology.n_agents and topology.edges instead of a dense "
                        "topology.adjacency")


def _check_size(top) -> None:
    """Refuse, before any list is walked, a scenario whose followers (BYTES_PER_AGENT_MIN each) and graph
    (``graphs.build_bytes``) do not fit in memory."""
    n_agents, n_edges, fix = _topology_size(top)
    edges = "a dense adjacency" if n_edges is None else f"{n_edges} edges"
    check_memory(n_agents * BYTES_PER_AGENT_MIN + graphs.build_bytes(n_agents, n_edges),
                 f"a scenario of {n_agents} followers and {edges}", fix)


def scenario_from_dict(d: dict) -> Scenario:
    """Build a Scenario from a dict with the keys of ``Scenario.to_dict`` (see README for an example).

    ``topology`` is ``{"n_agents", "edges": [[i, j, w], ...], "pinning": [...]}`` or
    ``{"adjacency": [[...]], "pinning": [...]}``; ``pinning`` holds the N weights g_i. With ``"directed": true`` an
    edge [j, i, w] goes one way, from j to i (i receives from j), and ``adjacency[i][j]`` is its weight. Unknown keys at
    any level, missing required keys and non-finite numbers anywhere raise ``ScenarioError`` naming them, and
    so, before anything is read or built, do followers and edges that would not fit in memory.
    """
    _check_schema(d)
    top = d["topology"]
    _check_size(top)
    check_finite_tree(d, "")
    directed = top.get("directed", False)
    if not isinstance(directed, bool):
        raise ScenarioError(f"topology.directed must be true or false, got {directed!r}")
    if "adjacency" in top:
        W = top["adjacency"]
    else:
        W = graphs.edge_adjacency(integer(top["n_agents"], "topology.n_agents", minimum=1), top["edges"],
                                  directed=directed)
    topology = graphs.Topology(W, top["pinning"], top.get("positions"), directed=directed)
    return Scenario(
        id=d.get("id", "custom-v0"), description=d.get("description", ""),
        agent=AgentModel(**d["agent"]), leader=Leader(**d["leader"]), topology=topology,
        ftb=FTBSpec(**d["ftb"]), dt=d["dt"], horizon=d["horizon"], u_max=d["u_max"],
        info=InformationModel(**d.get("info", {})), init=InitialDistribution(**d.get("init", {})),
        reward=RewardWeights(**d.get("reward", {})), perturbations=d.get("perturbations", ()),
        control_period=d.get("control_period", 1),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a .json or .yaml/.yml file (schema of ``scenario_from_dict``).

    Every error names the file: a parse error with its line and column, a schema error with its key path.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file {path} does not exist")
    if path.suffix not in (".json", ".yaml", ".yml"):
        raise ScenarioError(f"scenario file {path} must end in .json, .yaml or .yml")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {path} cannot be read: {exc}") from None
    if path.suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(f"scenario file {path} is not valid JSON: {exc.msg} at line {exc.lineno}, "
                                f"column {exc.colno}") from None
    else:
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ScenarioError(f"scenario file {path} is not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path} must hold a mapping at top level, got {type(data).__name__}")
    try:
        return scenario_from_dict(data)
    except FTMASError as exc:
        raise type(exc)(f"scenario file {path}: {exc}") from None
