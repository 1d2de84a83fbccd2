"""The perturbation seam: specs, the registry of kinds, and the base class each kind implements."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

from ftmas_env.engine.draws import run_draw, run_dynamics_draw
from ftmas_env.engine.pipeline import STAGES
from ftmas_env.errors import ScenarioError, suggest
from ftmas_env.validation import check_finite_tree, check_keys, integer

_KINDS: dict[str, type[Perturbation]] = {}


def _freeze(value):
    """Nested lists as tuples and mappings as read-only views: a validated spec cannot be edited afterwards."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


def plain(value):
    """The JSON-ready copy of a frozen value (tuples as lists, views as dicts)."""
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [plain(v) for v in value]
    return value


def drawn_spec(value, field: str, number, each: str) -> tuple:
    """A parameter given as one number, a list of them (one per ``each``), or ``{"uniform": [low, high]}`` drawn per
    episode: ("same", x), ("given", (x, ...)) or ("uniform", low, high), every number checked by ``number`` (a
    callable of one value that returns it as a float)."""
    if isinstance(value, Mapping):
        if set(value) != {"uniform"}:
            raise ScenarioError(f"{field} as a mapping must be {{\"uniform\": [low, high]}}, got {plain(value)!r}")
        bounds = value["uniform"]
        if isinstance(bounds, (str, bytes)) or not isinstance(bounds, Sequence) or len(bounds) != 2:
            raise ScenarioError(f"{field}.uniform must be [low, high], got {plain(bounds)!r}")
        low, high = (number(b) for b in bounds)
        if low > high:
            raise ScenarioError(f"{field}.uniform = [{low:g}, {high:g}] has low > high: swap them")
        return ("uniform", low, high)
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        if not value:
            raise ScenarioError(f"{field} is an empty list: give one number per {each}")
        return ("given", tuple(number(v) for v in value))
    return ("same", number(value))


def follower_indices(agents, field: str) -> tuple | None:
    """A kind's ``agents`` parameter: None (every follower) or a non-empty list of distinct follower indices."""
    if agents is None:
        return None
    if isinstance(agents, (str, bytes)) or not isinstance(agents, Sequence) or not agents:
        raise ScenarioError(f"{field} must be a non-empty list of follower indices (or absent: every follower), got "
                            f"{plain(agents)!r}")
    out = tuple(integer(a, f"{field}[{i}]", minimum=0) for i, a in enumerate(agents))
    if len(set(out)) != len(out):
        raise ScenarioError(f"{field} lists a follower twice: {list(out)}")
    return out


def followers_of(agents: tuple | None, N: int, where: str, field: str) -> tuple:
    """The followers a kind acts on (``follower_indices``' value; None: every follower), each one of the N."""
    agents = tuple(range(N)) if agents is None else agents
    beyond = [a for a in agents if a >= N]
    if beyond:
        raise ScenarioError(f"{where}: {field} {beyond} are not followers of this scenario (N = {N}: indices "
                            f"0 .. {N - 1})")
    return agents


@dataclass(frozen=True, eq=False)
class PerturbationSpec:
    """``kind`` (a registered name) and its ``params`` (validated by the kind, stored frozen)."""

    kind: str
    params: Mapping = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "params", _freeze(self.params))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "params": plain(self.params)}

    def __getstate__(self):
        return self.to_dict()

    def __setstate__(self, state):
        object.__setattr__(self, "kind", state["kind"])
        object.__setattr__(self, "params", _freeze(state["params"]))


def register_perturbation(cls: type[Perturbation]) -> type[Perturbation]:
    """Class decorator: make ``cls.kind`` usable in scenarios. Re-registering a kind is an error."""
    if cls.stage not in STAGES:
        raise ScenarioError(f"perturbation {cls.__name__} hooks unknown stage {cls.stage!r}; stages: {STAGES}")
    if cls.kind in _KINDS:
        raise ScenarioError(f"perturbation kind {cls.kind!r} is already registered")
    _KINDS[cls.kind] = cls
    return cls


def perturbation_kinds() -> list[str]:
    """The registered kinds, sorted."""
    return sorted(_KINDS)


def kind_class(name) -> type[Perturbation]:
    """The registered class of a kind; ScenarioError naming the known kinds otherwise."""
    if not isinstance(name, str):
        raise ScenarioError(f"perturbation kind must be a string, one of {', '.join(perturbation_kinds())}; got "
                            f"{name!r} ({type(name).__name__})")
    if name not in _KINDS:
        raise ScenarioError(f"unknown perturbation kind {name!r}{suggest(name, _KINDS)}; known kinds: "
                            f"{', '.join(perturbation_kinds())}")
    return _KINDS[name]


def check_perturbations(items, scenario) -> tuple[tuple[PerturbationSpec, ...], tuple[Perturbation, ...]]:
    """Specs (dicts or PerturbationSpecs) checked against ``scenario`` (known kinds, each kind at most once,
    parameters valid: each kind's ``Params``, then its constructor's checks), and the kinds built from them, once
    for the scenario, in stage order (then registration order). Nothing is applied before all of them pass."""
    if isinstance(items, (str, bytes, Mapping)) or not hasattr(items, "__iter__"):
        raise ScenarioError(f"perturbations must be a list of {{kind, params}} mappings, got {items!r}")
    specs, built = [], []
    for i, item in enumerate(items):
        where = f"perturbations[{i}]"
        if isinstance(item, PerturbationSpec):
            item = item.to_dict()
        check_keys(item, ("kind", "params"), where)
        if "kind" not in item:
            raise ScenarioError(f"{where} lacks 'kind'; known kinds: {', '.join(perturbation_kinds())}")
        cls = kind_class(item["kind"])
        spec = PerturbationSpec(cls.kind, item.get("params", {}))  # frozen before it is checked
        check_keys(spec.params, [f.name for f in dataclasses.fields(cls.Params)], f"{where} ({cls.kind}) params")
        check_finite_tree(plain(spec.params), f"{where}.params")
        params = cls.Params(**spec.params)
        check_modes(cls, spec.params, params, where)
        built.append(cls(params, scenario, stream=i + 1, where=where))
        specs.append(spec)
    mixed = [p for p in built if p.heterogeneous or p.needs_nominal_plant]
    if len(mixed) > 1 and any(p.heterogeneous for p in mixed):
        names = " and ".join(repr(p.kind) for p in mixed)
        raise ScenarioError(f"perturbation kinds {names} cannot be combined: a heterogeneous kind gives each follower "
                            "its own model, and the other needs that model to be the nominal one (or is "
                            "heterogeneous too)")
    kinds = [s.kind for s in specs]
    twice = sorted({k for k in kinds if kinds.count(k) > 1})
    if twice:
        raise ScenarioError(f"perturbation kind {twice[0]!r} appears more than once; give it once with all its "
                            "parameters")
    return tuple(specs), tuple(sorted(built, key=lambda p: (STAGES.index(p.stage), p.order)))


def check_modes(cls: type[Perturbation], given: Mapping, params, where: str) -> None:
    """Every parameter the user gave (the keys of ``given``) must be read by the mode of ``params`` or agree
    with what that mode does (``cls.agrees``); any other is refused, even at its default value, as it would be
    ignored."""
    for name in given:
        modes = cls.mode_params.get(name)
        mode = getattr(params, cls.mode_field) if modes else None
        if modes and mode not in modes and not cls.agrees(name, params):
            default = "" if cls.mode_field in given else " (the default)"
            raise ScenarioError(f"{where} ({cls.kind}): {name} is a parameter of {cls.mode_field} "
                                f"{' or '.join(map(repr, modes))}, not of {cls.mode_field} {mode!r}{default}: set "
                                f"{cls.mode_field} to {' or '.join(map(repr, modes))}, or remove {name}")


class Perturbation:
    """One kind of perturbation, batched over envs. Subclasses set ``kind``, ``stage``, ``Params`` (a frozen
    dataclass validating its fields) and implement the hook of their stage:

    - ``action(ctx)``: change the saturated input ``ctx.u`` (B, N, m) in place;
    - ``dynamics(ctx)``: change the state ``ctx.x``, ``ctx.w`` after the exact step (the outputs are refreshed
      after the stage);
    - ``channel(ctx)``: set fields of ``ctx.link`` (``ftmas_env.engine.pipeline.Link``) for the envs of the slice
      ``ctx.envs``: the current graph, the per-link delays, the delivered mask;
    - ``sensing(ctx)``: change the observations ``ctx.obs[ctx.envs]`` in place (``ctx.obs`` is (B, N, obs_dim)).

    Every hook takes the one narrow context of ``ftmas_env.engine.pipeline.StepContext``, never the engine. The
    channel and sensing stages run block by block of envs (``ctx.envs`` a slice, ``BLOCK_BYTES`` in
    ``ftmas_env.engine.core``), so that a block stays in the processor's cache between them. ``allocate(ctx)``
    makes per-env state arrays (``ctx.batch`` envs), ``reset(ctx)`` resets them for the envs ``ctx.env_ids``.
    A scenario builds each of its kinds once (``check_perturbations``: the constructor checks what needs the
    scenario and derives what the hooks need from it); an engine takes a shallow copy of each and allocates its
    own state, so attributes set in the constructor are shared and must not change.
    Random numbers come from per-env counter-based streams: ``ctx.uniform(stream, shape)`` /
    ``ctx.normal(...)`` in numpy, or ``uniform_at`` / ``normal_at`` of ``ftmas_env.engine.streams`` inside a
    compiled kernel.
    """

    kind: ClassVar[str]
    stage: ClassVar[str]
    order: ClassVar[int] = 0
    Params: ClassVar[type]
    #: Whether the kind needs the history ring and per-link channel state (delay, loss).
    uses_channel_state: ClassVar[bool] = False
    #: For a channel kind: whether its hook reads the step's state (x, w, y, u). One that does not (its link
    #: depends on the step, the streams and its own state only, as with every built-in kind) may be called before
    #: the dynamics, so that the engine's fused step runs the channel state and the gather in its kernel.
    reads_state: ClassVar[bool] = True
    #: For a channel kind that reads no state, or a dynamics kind: its hook as a compiled draw
    #: (``ftmas_env.engine.draws``), a plain tuple set by ``allocate``, or None (the default: ``channel`` or
    #: ``dynamics`` is a Python hook). The fused step runs the draws of the channel kinds inside its kernel when every
    #: one of them has one; it runs at all only when every dynamics kind that acts at a step has one.
    draw: tuple | None = None
    #: Whether the kind gives each follower of each env its own true model (``models``, read when an env is reset):
    #: the engine then discretizes every follower on its own. At most one kind of a scenario does.
    heterogeneous: ClassVar[bool] = False
    #: Whether the kind's exact step uses the nominal follower dynamics A (a gust's): it cannot then be combined with a
    #: heterogeneous kind.
    needs_nominal_plant: ClassVar[bool] = False
    #: For a kind with modes: the ``Params`` field that selects the mode, and each parameter that only some
    #: modes read, with those modes (``check_modes`` refuses it in another mode).
    mode_field: ClassVar[str] = ""
    mode_params: ClassVar[Mapping[str, tuple[str, ...]]] = MappingProxyType({})

    def __init__(self, params, scenario, stream: int, where: str):
        """``params`` checked (``Params``), ``scenario`` the one it perturbs, ``stream`` its random stream. A
        subclass checks here what needs the scenario (shapes, sizes), with a ScenarioError naming ``where``."""
        self.params = params
        self.scenario = scenario
        self.stream = stream

    @classmethod
    def agrees(cls, name: str, params) -> bool:
        """Whether ``name``, a parameter of a mode other than that of ``params``, says what the mode in use does
        (then it is redundant, not ignored, and ``check_modes`` accepts it)."""
        return False

    @property
    def per_step(self) -> bool:
        """Whether the hook of its stage does anything at a step (a kind that decides everything at reset, such as
        a fixed delay, says False: the engine then does not call the hook)."""
        return True

    @property
    def max_delay(self) -> int:
        """The longest delay in steps this kind can ask for (sizes the history ring)."""
        return 0

    def graphs(self) -> list | None:
        """The graphs this kind switches between (None: the scenario's own topology only)."""
        return None

    def plant(self, agent):
        """The follower model (``ftmas_env.systems.AgentModel``) the engine simulates, given the one before this kind
        (at first ``scenario.agent``): a kind that changes the true plant (an exosystem mismatch) returns a changed
        copy, which the engine discretizes once; the policies keep ``scenario.agent``. Default: ``agent``."""
        return agent

    def models(self, env_ids):
        """A ``heterogeneous`` kind's true follower models of the envs ``env_ids`` (b,) for their current episode:
        A (b, N, n, n) and B (b, N, n, m)."""
        raise NotImplementedError(f"perturbation kind {self.kind!r} is heterogeneous and needs models(env_ids)")

    def allocate(self, ctx) -> None:
        pass

    def reset(self, ctx) -> None:
        pass

    def channel(self, ctx) -> None:
        """The channel hook of a kind with a ``draw``: its registered function for the envs ``ctx.envs``."""
        if self.draw is None:
            raise NotImplementedError(f"perturbation kind {self.kind!r} of the channel stage needs a channel(ctx) "
                                      "hook or a registered draw (ftmas_env.engine.draws)")
        run_draw(self.draw, ctx.step_hashes, tuple(ctx.link), ctx.envs.start, ctx.envs.stop)

    def dynamics(self, ctx) -> None:
        """The dynamics hook of a kind with a ``draw``: its registered function for every env."""
        if self.draw is None:
            raise NotImplementedError(f"perturbation kind {self.kind!r} of the dynamics stage needs a dynamics(ctx) "
                                      "hook or a registered draw (ftmas_env.engine.draws)")
        run_dynamics_draw(self.draw, ctx.link.step, ctx.step_hashes, ctx.x)
