"""Out-of-distribution options: ``init_scale`` (any scenario) and the chain factories' ``n_agents`` / ``graph``."""

import dataclasses
import json

import numpy as np
import pytest

import ftmas_env
from ftmas_env import graphs
from ftmas_env.errors import ScenarioError
from ftmas_env.scenarios.integrator_chain import chain_scenario

SCALED_INIT = ("leader_halfwidth", "follower_halfwidth")
SCALED_FTB = ("c1", "c2")


def _max_v0(sc) -> float:
    """The largest V(0) = sum_i e_i^T R e_i the initial box allows."""
    return sc.n_agents * sc.init.max_error_quadratic(sc.ftb.R)


def _edges(sc) -> set[tuple[int, int]]:
    return {(i, j) for i, j, w in sc.topology.to_dict()["edges"] if w == 1.0}


@pytest.mark.parametrize("scenario_id", ["chain3-v0", "chain4-v0", "paper-v0", "paper-delay-v0"])
@pytest.mark.parametrize("s", [0.5, 2.0, 3.7])
def test_init_scale_scales_exactly_the_four_fields(scenario_id, s):
    base = ftmas_env.get_scenario(scenario_id).to_dict()
    scaled = ftmas_env.get_scenario(scenario_id, init_scale=s).to_dict()
    assert scaled.keys() == base.keys()
    for key in base.keys() - {"init", "ftb", "description"}:
        assert scaled[key] == base[key], key
    for key in base["init"]:
        assert scaled["init"][key] == (s * base["init"][key] if key in SCALED_INIT else base["init"][key]), key
    for key in base["ftb"]:
        assert scaled["ftb"][key] == (s**2 * base["ftb"][key] if key in SCALED_FTB else base["ftb"][key]), key
    assert scaled["description"].startswith(base["description"]) and f"init_scale = {s:g}" in scaled["description"]


@pytest.mark.parametrize("scenario_id", ["chain3-v0", "chain4-v0"])
@pytest.mark.parametrize("s", [0.25, 1.5, 2.0, 10.0])
def test_init_scale_keeps_c1_the_largest_v0_of_the_box(scenario_id, s):
    sc = ftmas_env.get_scenario(scenario_id, init_scale=s)
    assert sc.ftb.c1 == pytest.approx(_max_v0(sc), rel=1e-12)
    assert sc.ftb.c2 == pytest.approx(100 * sc.ftb.c1, rel=1e-12)


def test_init_scale_composes_with_other_overrides_and_is_applied_once():
    sc = ftmas_env.get_scenario("chain3-v0", init_scale=2, n_agents=12, horizon=10.0)
    assert sc.n_agents == 12 and sc.horizon == 10.0 and sc.init.follower_halfwidth == 1.0
    assert sc.ftb.c1 == pytest.approx(_max_v0(sc), rel=1e-12)
    expected = ftmas_env.get_scenario("chain3-v0", n_agents=12).scaled_init(2).replace(horizon=10.0)
    assert sc.to_dict() == expected.to_dict()
    info = {**dataclasses.asdict(sc.info), "message_size": 1}
    mapped = ftmas_env.get_scenario("chain3-v0", info=info, init_scale=2)
    assert mapped.info.message_size == 1 and mapped.init.leader_halfwidth == 1.0


def test_init_scale_keeps_a_field_given_by_name():
    sc = ftmas_env.get_scenario("chain4-v0", init_scale=2, c2=1000.0)
    assert sc.ftb.c2 == 1000.0 and sc.ftb.c1 == 4 * ftmas_env.get_scenario("chain4-v0").ftb.c1


def test_init_scale_on_a_file_and_a_scenario_object(tmp_path):
    base = ftmas_env.get_scenario("chain4-v0")
    path = tmp_path / "chain4.json"
    path.write_text(json.dumps(base.to_dict()))
    expected = base.scaled_init(3.0).to_dict()
    assert ftmas_env.get_scenario(str(path), init_scale=3.0).to_dict() == expected
    assert ftmas_env.get_scenario(base, init_scale=3.0).to_dict() == expected


@pytest.mark.parametrize("bad", [True, "2", None, float("nan"), float("inf"), 0, 0.0, -1.0])
def test_init_scale_refuses_bad_values(bad):
    with pytest.raises(ScenarioError, match="init_scale"):
        ftmas_env.get_scenario("chain3-v0", init_scale=bad)


def test_a_misspelt_init_scale_is_suggested():
    with pytest.raises(ScenarioError, match="did you mean 'init_scale'"):
        ftmas_env.get_scenario("chain3-v0", init_scal=2.0)


@pytest.mark.parametrize("scenario_id, kwargs, edges, pinned", [
    ("chain3-v0", {"n_agents": 4}, {(0, 1), (1, 2), (2, 3)}, [0]),
    ("chain3-v0", {"graph": "cycle"}, {(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (0, 5)}, [0]),
    ("chain3-v0", {"n_agents": 2}, {(0, 1)}, [0]),
    ("chain4-v0", {"n_agents": 10}, {(i, i + 1) for i in range(9)} | {(0, 9)}, [0, 5]),
    ("chain4-v0", {"n_agents": 7, "graph": "path"}, {(i, i + 1) for i in range(6)}, [0, 3]),
    ("chain4-v0", {"n_agents": 3}, {(0, 1), (1, 2), (0, 2)}, [0, 1]),
])
def test_chain_factory_parameters(scenario_id, kwargs, edges, pinned):
    sc = ftmas_env.get_scenario(scenario_id, **kwargs)
    N = sc.n_agents
    assert N == kwargs.get("n_agents", N) and _edges(sc) == edges
    assert np.flatnonzero(sc.topology.pinning).tolist() == pinned
    assert sc.ftb.c1 == _max_v0(sc) and sc.ftb.c2 == 100 * sc.ftb.c1 and sc.ftb.delta == float(N)
    assert f"{N} followers" in sc.description


@pytest.mark.parametrize("scenario_id, order, topology, description", [
    ("chain3-v0", 3, graphs.path(6, pinned=(0,)),
     "Third-order integrator chains, 6 followers on a path, only follower 0 sees the leader."),
    ("chain4-v0", 4, graphs.cycle(8, pinned=(0, 4)),
     "Fourth-order integrator chains, 8 followers on a cycle, followers 0 and 4 see the leader."),
])
def test_chain_defaults_are_the_scenarios_of_before(scenario_id, order, topology, description):
    before = chain_scenario(scenario_id, order, topology, description=description).to_dict()
    assert ftmas_env.get_scenario(scenario_id).to_dict() == before


@pytest.mark.parametrize("scenario_id, kwargs, name", [
    ("chain3-v0", {"n_agents": 1}, "n_agents"),
    ("chain3-v0", {"n_agents": 2.5}, "n_agents"),
    ("chain3-v0", {"n_agents": "6"}, "n_agents"),
    ("chain3-v0", {"n_agents": True}, "n_agents"),
    ("chain3-v0", {"graph": "star"}, "graph"),
    ("chain3-v0", {"graph": None}, "graph"),
    ("chain3-v0", {"graph": "cycle", "n_agents": 2}, "n_agents"),
    ("chain4-v0", {"n_agents": 2}, "n_agents"),
    ("chain4-v0", {"graph": "Path"}, "graph"),
])
def test_chain_factory_refuses_bad_values(scenario_id, kwargs, name):
    with pytest.raises(ScenarioError, match=name):
        ftmas_env.get_scenario(scenario_id, **kwargs)


def _observation_shapes(scenario_id, **overrides) -> set[tuple[int, ...]]:
    env = ftmas_env.parallel_env(scenario_id, **overrides)
    return {env.observation_space(agent).shape for agent in env.possible_agents}


@pytest.mark.parametrize("scenario_id, overrides", [
    ("chain3-v0", {"graph": "cycle"}), ("chain3-v0", {"n_agents": 12}), ("chain3-v0", {"init_scale": 2.0}),
    ("chain4-v0", {"graph": "path"}), ("chain4-v0", {"n_agents": 12, "init_scale": 0.5}),
])
def test_variants_keep_the_observation_shape(scenario_id, overrides):
    base = _observation_shapes(scenario_id)
    assert len(base) == 1 and _observation_shapes(scenario_id, **overrides) == base
