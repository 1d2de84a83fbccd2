"""Versioned scenario registry: ``list_scenarios()``, ``get_scenario(id, **overrides)``, ``register_scenario``;
``perturbed_overrides``, the override that sets one parameter of a scenario's perturbation kind."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path

from ftmas_env.engine.perturbations import perturbation_kinds
from ftmas_env.errors import OptionError, ScenarioError, suggest
from ftmas_env.scenario import Scenario, load_scenario

_REGISTRY: dict[str, Callable[..., Scenario]] = {}


def register_scenario(scenario_id: str, factory: Callable[..., Scenario] | None = None):
    """Register ``factory(**kwargs) -> Scenario`` under a versioned id such as ``"my-task-v0"``.

    Usable as a decorator. Ids must end in ``-v<integer>``; re-registering an id is an error.
    """
    head, _, version = scenario_id.rpartition("-v")
    if not head or not version.isdigit():
        raise ScenarioError(f"scenario id {scenario_id!r} must look like 'name-v0'")

    def add(fn):
        if scenario_id in _REGISTRY:
            raise ScenarioError(f"scenario id {scenario_id!r} is already registered; bump its version")
        _REGISTRY[scenario_id] = fn
        return fn

    return add if factory is None else add(factory)


def _load_builtin() -> None:
    import ftmas_env.scenarios  # noqa: F401  (registers the built-in scenarios)


def list_scenarios() -> list[str]:
    """Ids of every registered scenario, sorted."""
    _load_builtin()
    return sorted(_REGISTRY)


def get_scenario(scenario: str | Path | Scenario, **overrides) -> Scenario:
    """A Scenario from a registered id, a .json/.yaml path, or a Scenario, with overrides applied.

    Overrides that are parameters of the id's factory (e.g. ``n_agents`` of a generator) go to the
    factory; the rest replace Scenario fields or sub-fields (see ``Scenario.replace``). ``init_scale=s``
    (any scenario) widens the initial box s times, with c1 and c2 scaled by s**2 (``Scenario.scaled_init``).
    """
    if isinstance(scenario, Scenario):
        return scenario.replace(**overrides) if overrides else scenario
    name = str(scenario)
    if name.endswith((".json", ".yaml", ".yml")):
        base = load_scenario(name)
        return base.replace(**overrides) if overrides else base
    _load_builtin()
    if name not in _REGISTRY:
        raise ScenarioError(f"unknown scenario {name!r}{suggest(name, _REGISTRY)}; registered ids: "
                            f"{', '.join(sorted(_REGISTRY))} (or give a path to a .json/.yaml scenario file)")
    factory = _REGISTRY[name]
    params = inspect.signature(factory).parameters
    factory_kwargs = {k: v for k, v in overrides.items() if k in params}
    rest = {k: v for k, v in overrides.items() if k not in params}
    built = factory(**factory_kwargs)
    return built.replace(**rest) if rest else built


def perturbed_overrides(scenario: str, kind: str, param: str, value) -> dict:
    """The ``perturbations`` override that sets ``params[param] = value`` in the scenario's ``kind``."""
    if kind not in perturbation_kinds():
        raise OptionError(f"unknown perturbation kind {kind!r}{suggest(kind, perturbation_kinds())}; known kinds: "
                          f"{', '.join(perturbation_kinds())}")
    specs = [s.to_dict() for s in get_scenario(scenario).perturbations]
    if not any(s["kind"] == kind for s in specs):
        specs.append({"kind": kind, "params": {}})
    for s in specs:
        if s["kind"] == kind:
            s["params"][param] = value
    overrides = {"perturbations": specs}
    get_scenario(scenario, **overrides)  # a bad name or value fails here, before anything runs
    return overrides
