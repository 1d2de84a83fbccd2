"""Versioned benchmark suites: frozen scenarios, episode seeds and default entries.

Episode seeds are disjoint from training by construction (``ftmas_env.seeding``): training draws from
keyed streams that no episode seed produces, evaluation during training uses the held-out episode seeds
10,000 .. 19,999, and the suites use 20,000 and up.
"""

from __future__ import annotations

from dataclasses import dataclass

from ftmas_env.errors import OptionError, suggest


@dataclass(frozen=True)
class Suite:
    """scenarios: (scenario id, overrides) pairs; seeds: the episode seeds; quick_*: the --quick subset."""

    id: str
    scenarios: tuple[tuple[str, tuple[tuple[str, object], ...]], ...]
    seeds: tuple[int, ...]
    quick_scenarios: tuple[str, ...]
    quick_seeds: tuple[int, ...]
    policies: tuple[str, ...]
    time_limit_s: float = 600.0

    def scenario_overrides(self, scenario_id: str) -> dict:
        for sid, overrides in self.scenarios:
            if sid == scenario_id:
                return dict(overrides)
        raise OptionError(f"{scenario_id} is not in {self.id}; its scenarios: {[s for s, _ in self.scenarios]}")

    def cells(self, quick: bool = False) -> list[tuple[str, dict, int]]:
        """(scenario id, overrides, seed) of every episode of the suite (or of its quick subset)."""
        names = self.quick_scenarios if quick else [s for s, _ in self.scenarios]
        seeds = self.quick_seeds if quick else self.seeds
        return [(sid, self.scenario_overrides(sid), seed) for sid in names for seed in seeds]


SUITES = {
    "suite-v0": Suite(
        id="suite-v0",
        scenarios=(
            ("paper-v0", ()), ("paper-distributed-v0", ()), ("paper-matched-v0", ()), ("paper-rl-v0", ()),
            ("chain3-v0", ()), ("chain4-v0", ()), ("chain3-large-v0", (("n_agents", 400),)),
        ),
        seeds=tuple(range(20_000, 20_005)),
        quick_scenarios=("paper-rl-v0", "chain3-v0"),
        quick_seeds=(20_000, 20_001),
        policies=("oracle", "observer-smc", "static-consensus", "zero", "random",
                  "models/paper-rl-v0", "models/chain3-ars-v0", "models/chain4-ars-v0",
                  "models/chain3-residual-v0", "models/chain4-residual-v0", "models/chain3-dagger-v0",
                  "models/chain4-dagger-v0", "models/chain3-large-ars-v0"),
    ),
}


def get_suite(suite_id: str) -> Suite:
    if suite_id not in SUITES:
        raise OptionError(f"unknown suite {suite_id!r}{suggest(suite_id, SUITES)}; suites: {', '.join(SUITES)}")
    return SUITES[suite_id]
