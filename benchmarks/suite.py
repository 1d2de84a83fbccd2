"""Versioned benchmark suites: frozen scenarios, episode seeds and default entries.

Episode seeds are disjoint from training by construction (``ftmas_env.seeding``): training draws from
keyed streams that no episode seed produces, evaluation during training uses the held-out episode seeds
10,000 .. 19,999 (a training config that names a suite seed is refused), and the suites use 20,000 and up.

``suite-v0`` (5 seeds per cell) and ``suite-v1`` are kept as they were, so that their tables can be made again.
``suite-v1``: 100 seeds per cell, the perturbed scenarios, out-of-distribution variants of the hard scenarios, and
every learned method trained from three seeds. ``suite-v2``, the benchmark, keeps suite-v1's scenarios, seeds and
statistics and adds one scenario per family of the second robustness map (an exosystem mismatch, an
Ornstein-Uhlenbeck gust, band-limited gusts, a gust pulse, an unmeasured disturbance, an actuator fault,
heterogeneous followers, a directed graph), the control-period variants of the chains (``chain3-rl-v0``,
``chain4-rl-v0``, chain3-rl-v0 with the initial box 2 and 4 times wider) and the models learned there and with a
randomized initial box.
"""

from __future__ import annotations

from dataclasses import dataclass

from ftmas_env import get_scenario
from ftmas_env.errors import OptionError, suggest


@dataclass(frozen=True)
class Variant:
    """A scenario of a suite: the registered id, its overrides, and the name its table goes by."""

    scenario: str
    overrides: tuple[tuple[str, object], ...] = ()
    name: str = ""
    about: str = ""  # what an out-of-distribution variant changes, for the tables

    @property
    def label(self) -> str:
        return self.name or self.scenario

    @property
    def out_of_distribution(self) -> bool:
        return bool(self.about)


@dataclass(frozen=True)
class Suite:
    """variants: the scenarios; seeds: the episode seeds; quick_*: the --quick subset (variant labels);
    policies: the default entries; training_runs: per shipped model, the folders of the other training
    seeds of the same config (the method's spread across seeds); time_limit_s: per chunk of a cell."""

    id: str
    variants: tuple[Variant, ...]
    seeds: tuple[int, ...]
    quick_scenarios: tuple[str, ...]
    quick_seeds: tuple[int, ...]
    policies: tuple[str, ...]
    time_limit_s: float = 600.0
    training_runs: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def variant(self, label: str) -> Variant:
        for v in self.variants:
            if v.label == label:
                return v
        raise OptionError(f"{label} is not in {self.id}{suggest(label, [v.label for v in self.variants])}; its "
                          f"scenarios: {[v.label for v in self.variants]}")

    def cells(self, quick: bool = False) -> list[tuple[Variant, tuple[int, ...]]]:
        """(variant, seeds) of every scenario of the suite (or of its quick subset)."""
        if quick:
            return [(self.variant(label), self.quick_seeds) for label in self.quick_scenarios]
        return [(v, self.seeds) for v in self.variants]

    def entries(self) -> list[str]:
        """The default entries and the other training runs of each shipped model."""
        return list(self.policies) + [run for _, runs in self.training_runs for run in runs]

    def other_runs(self) -> set[str]:
        """The other training runs of the shipped models: they measure the spread of a method across
        training seeds, on the scenarios it was trained for, so they skip the out-of-distribution variants."""
        return {run for _, runs in self.training_runs for run in runs}


SHIPPED_MODELS = ("models/paper-rl-v0", "models/chain3-ars-v0", "models/chain4-ars-v0", "models/chain3-residual-v0",
                  "models/chain4-residual-v0", "models/chain3-dagger-v0", "models/chain4-dagger-v0",
                  "models/chain3-large-ars-v0")
#: the models of suite-v2 beside suite-v1's: PPO and BenchMARL MAPPO (also with probed seeds) on chain3-rl-v0, ARS
#: on chain3-v0 with the initial box drawn from 1-4 times the nominal, BenchMARL MAPPO (also with a wider initial
#: scale) and PPO on chain4-rl-v0, MAPPO with the wider scale on chain3-rl-v0, PPO with a wider std on both chains
SUITE_V2_MODELS = ("models/chain3-rl-ppo-v0", "models/chain3-robust-ars-v0", "models/chain3-rl-mappo-v0",
                   "models/chain4-rl-mappo-v0", "models/chain3-rl-mappo-probes-v0", "models/chain4-rl-ppo-v0",
                   "models/chain4-rl-mappo-scale037-v0", "models/chain3-rl-mappo-scale037-v0",
                   "models/chain4-rl-ppo-std061-v0", "models/chain3-rl-ppo-std061-v0")
BASELINE_ENTRIES = ("oracle", "observer-smc", "static-consensus", "zero", "random")
TRAINING_SEEDS = (1, 2)  # beside seed 0, the shipped model: models/seeds/<name>/seed-S


def _ood(scenario: str, n_agents: int, graph: str) -> tuple[Variant, ...]:
    """The out-of-distribution variants of a hard scenario: the initial box scaled by 2 and 4 (c1 and c2
    by 4 and 16), another N of the same graph family, another graph of the same maximum degree."""
    return (Variant(scenario, (("init_scale", 2.0),), f"{scenario}+init-x2", "initial box x2"),
            Variant(scenario, (("init_scale", 4.0),), f"{scenario}+init-x4", "initial box x4"),
            Variant(scenario, (("n_agents", n_agents),), f"{scenario}+n{n_agents}", f"N = {n_agents}"),
            Variant(scenario, (("graph", graph),), f"{scenario}+{graph}", f"a {graph} of the same max degree"))


def _family(scenario: str, name: str, about: str) -> Variant:
    """A family of the second robustness map on chain3-v0: the perturbations of the registered ``scenario`` (a
    chain3-v0 with one kind added) as an override of chain3-v0, so that the models learned on chain3-v0 run on it
    beside the baselines (an out-of-distribution variant for them)."""
    specs = [spec.to_dict() for spec in get_scenario(scenario).perturbations]
    return Variant("chain3-v0", (("perturbations", specs),), f"chain3-v0+{name}", about)


SUITE_V0_SCENARIOS = (Variant("paper-v0"), Variant("paper-distributed-v0"), Variant("paper-matched-v0"),
                      Variant("paper-rl-v0"), Variant("chain3-v0"), Variant("chain4-v0"),
                      Variant("chain3-large-v0", (("n_agents", 400),)))

SUITES = {
    "suite-v0": Suite(
        id="suite-v0",
        variants=SUITE_V0_SCENARIOS,
        seeds=tuple(range(20_000, 20_005)),
        quick_scenarios=("paper-rl-v0", "chain3-v0"),
        quick_seeds=(20_000, 20_001),
        policies=BASELINE_ENTRIES + SHIPPED_MODELS,
    ),
    "suite-v1": Suite(
        id="suite-v1",
        variants=SUITE_V0_SCENARIOS
        + (Variant("paper-noise-v0"), Variant("paper-delay-v0"), Variant("paper-loss-v0"),
           Variant("paper-switching-v0"), Variant("chain3-delay-v0"))
        + _ood("chain3-v0", 12, "cycle") + _ood("chain4-v0", 16, "path"),
        seeds=tuple(range(20_100, 20_200)),
        quick_scenarios=("paper-rl-v0", "chain3-v0"),
        quick_seeds=(20_100, 20_101),
        policies=BASELINE_ENTRIES + SHIPPED_MODELS,
        time_limit_s=1800.0,
        training_runs=tuple((model, tuple(f"models/seeds/{model.split('/')[-1]}/seed-{s}" for s in TRAINING_SEEDS))
                            for model in SHIPPED_MODELS),
    ),
}
SUITES["suite-v2"] = Suite(
    id="suite-v2",
    variants=SUITES["suite-v1"].variants
    + (_family("chain3-exo-v0", "exo", "the exosystem twice as fast"),
       _family("chain3-gust-v0", "gust", "an Ornstein-Uhlenbeck gust"),
       _family("chain3-bandgust-v0", "bandgust", "band-limited gusts"),
       _family("chain3-pulse-v0", "pulse", "a gust pulse"),
       _family("chain3-fault-v0", "fault", "actuator loss of effectiveness"),
       _family("chain3-mismatch-v0", "mismatch", "heterogeneous followers"),
       Variant("chain3-unmeasured-v0"), Variant("chain3-directed-v0"),
       Variant("chain3-rl-v0"), Variant("chain4-rl-v0"),
       Variant("chain3-rl-v0", (("init_scale", 2.0),), "chain3-rl-v0+init-x2", "initial box x2"),
       Variant("chain3-rl-v0", (("init_scale", 4.0),), "chain3-rl-v0+init-x4", "initial box x4")),
    seeds=SUITES["suite-v1"].seeds,
    quick_scenarios=("paper-rl-v0", "chain3-v0"),
    quick_seeds=(20_100, 20_101),
    policies=BASELINE_ENTRIES + SHIPPED_MODELS + SUITE_V2_MODELS,
    time_limit_s=1800.0,
    training_runs=tuple((model, tuple(f"models/seeds/{model.split('/')[-1]}/seed-{s}" for s in TRAINING_SEEDS))
                        for model in SHIPPED_MODELS + SUITE_V2_MODELS),
)


def get_suite(suite_id: str) -> Suite:
    if suite_id not in SUITES:
        raise OptionError(f"unknown suite {suite_id!r}{suggest(suite_id, SUITES)}; suites: {', '.join(SUITES)}")
    return SUITES[suite_id]
