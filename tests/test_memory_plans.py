"""Plans of memory made before allocating: a rollout's traces (``ftmas_env.policy.rollout_bytes``) and a scenario
file's followers and edges are refused up front, with the fields to change."""

import json
import tracemalloc

import numpy as np
import pytest

import ftmas_env.scenario
from ftmas_env import get_scenario, load_scenario, scenario_from_dict, validation
from ftmas_env.engine.layout import engine_bytes
from ftmas_env.errors import OptionError, ScenarioError
from ftmas_env.policy import rollout, rollout_bytes


class Zero:
    """u = 0, no messages; with ``estimate=True`` it reports a (zero) leader-state estimate as well."""

    def __init__(self, scenario, estimate: bool = False):
        self.dim, self.shape = scenario.action_dim, (scenario.n_agents, scenario.agent.n)
        if estimate:
            self.estimate = None

    def reset(self, seeds):
        if hasattr(self, "estimate"):
            self.estimate = np.zeros((len(seeds), *self.shape))

    def act(self, obs, episode_start, state=None):
        return np.zeros((*obs.shape[:2], self.dim))


def machine_of(monkeypatch, nbytes: int) -> None:
    """Make this machine's physical memory ``nbytes`` for ``check_memory``."""
    monkeypatch.setattr(validation, "physical_memory_bytes", lambda: nbytes)


def test_a_rollout_beyond_memory_is_refused_naming_what_to_change(monkeypatch):
    sc = get_scenario("paper-v0")  # 1e5 steps: about 10 MB of traces per env
    machine_of(monkeypatch, 8 * 2**20)
    assert engine_bytes(sc, 2) < 2**20 < rollout_bytes(sc, 2, 1, estimate=False)
    with pytest.raises(OptionError, match=r"rollout of 2 env\(s\) x 100000 steps.*GiB.*dt = 0.001 s.*horizon = 100 s"
                                          r".*fewer seeds.*record_every \(now 1"):
        rollout(sc, Zero(sc), seeds=[0, 1])


@pytest.mark.parametrize("estimate, record_every, batch", [(False, 1, 2), (True, 10, 1), (True, 1, 3)])
def test_rollout_bytes_is_the_peak_of_a_rollout(estimate, record_every, batch):
    sc = get_scenario("paper-v0", horizon=20.0)
    policy = Zero(sc, estimate)
    rollout(sc, policy, seeds=list(range(batch)), record_every=record_every, n_steps=10)  # compile, warm up
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        result = rollout(sc, policy, seeds=list(range(batch)), record_every=record_every)
        peak = tracemalloc.get_traced_memory()[1] - before
    finally:
        tracemalloc.stop()
    assert result.metrics[0]["episode_length"] == sc.n_steps
    planned = rollout_bytes(sc, batch, record_every, estimate) + engine_bytes(sc, batch)
    assert 0.8 * planned < peak < 1.1 * planned


def test_the_runner_chunks_by_rollout_bytes():
    from benchmarks import runner

    assert not hasattr(runner, "rollout_bytes_per_env")
    for scenario_id in ("paper-v0", "chain3-v0", "chain3-large-v0"):
        sc = get_scenario(scenario_id)
        every, size = runner.record_every(sc), runner.chunk_envs(sc)
        # the largest chunk that fits: its traces are within CHUNK_BYTES, one env more is not
        assert rollout_bytes(sc, size, every) <= runner.CHUNK_BYTES < rollout_bytes(sc, size + 1, every)
    assert runner.chunk_envs(get_scenario("paper-v0")) >= 100  # a paper-v0 cell of the suite is one chunk


def paper_with(topology: dict) -> dict:
    d = get_scenario("paper-v0").to_dict()
    d["topology"] = topology
    return d


@pytest.fixture
def small_machine(monkeypatch):
    """64 MiB of memory (32 MiB to plan with), and a scenario whose lists are walked fails the test."""
    machine_of(monkeypatch, 64 * 2**20)

    def walked(*args, **kwargs):
        raise AssertionError("the scenario's lists were walked before its size was checked")

    monkeypatch.setattr(ftmas_env.scenario, "check_finite_tree", walked)


def test_a_scenario_file_of_too_many_followers_is_refused_before_its_lists_are_read(tmp_path, small_machine):
    n = 200_000  # 512 B each: 98 MiB
    path = tmp_path / "many.json"
    path.write_text(json.dumps(paper_with({"n_agents": n, "edges": [], "pinning": [1.0] * n})))
    with pytest.raises(ScenarioError, match=rf"{path}: a scenario of {n} followers and 0 edges would need about .* "
                                            "GiB.*lower topology.n_agents or give fewer topology.edges"):
        load_scenario(path)


def test_an_edge_list_too_long_is_refused_before_it_is_read(small_machine):
    edges = [[0, 1]] * 100_000  # 384 B each: 37 MiB
    with pytest.raises(ScenarioError, match="1000 followers and 100000 edges.*give fewer topology.edges"):
        scenario_from_dict(paper_with({"n_agents": 1000, "edges": edges, "pinning": [1.0] * 1000}))


def test_a_dense_adjacency_too_large_is_refused_before_it_is_read(small_machine):
    n = 1000  # 64 B an entry: 61 MiB
    with pytest.raises(ScenarioError, match="1000 followers and a dense adjacency.*topology.n_agents and "
                                            "topology.edges instead"):
        scenario_from_dict(paper_with({"adjacency": [[0.0] * n] * n, "pinning": [1.0] * n}))


def _counting_walk(monkeypatch) -> list:
    """Count the calls of ``validation.check_finite_tree`` (it calls itself once per item it walks)."""
    calls, walk = [], validation.check_finite_tree

    def counted(*args, **kwargs):
        calls.append(args[1])
        return walk(*args, **kwargs)

    monkeypatch.setattr(validation, "check_finite_tree", counted)
    return calls


def test_a_scenario_file_of_many_followers_that_fits_is_read_without_walking_its_lists(tmp_path, monkeypatch):
    """(1e7 followers and no edges took minutes, one Python call per number; a list of numbers is one pass.)"""
    n = 200_000
    path = tmp_path / "many.json"
    d = paper_with({"n_agents": n, "edges": [[i, i + 1, 1.0] for i in range(n - 1)], "pinning": [1.0] * n})
    d["ftb"].update(c1=1e12, c2=1e13, delta=1e9)  # the bounds of (4)-(5) cover the box of n followers
    path.write_text(json.dumps(d))
    calls = _counting_walk(monkeypatch)
    assert load_scenario(path).n_agents == n
    assert 0 < len(calls) < 1000


@pytest.mark.parametrize("where, bad", [("pinning", 150_000), ("edges", 70_000)])
def test_a_nan_deep_in_a_long_list_is_still_named_with_its_path(monkeypatch, where, bad):
    n = 200_000
    topology = {"n_agents": n, "edges": [[i, i + 1, 1.0] for i in range(n - 1)], "pinning": [1.0] * n}
    if where == "pinning":
        topology["pinning"][bad] = float("nan")
        field = rf"topology.pinning\[{bad}\] is nan"
    else:
        topology["edges"][bad][2] = float("inf")
        field = rf"topology.edges\[{bad}\]\[2\] is inf"
    with pytest.raises(ScenarioError, match=field):
        scenario_from_dict(paper_with(topology))
