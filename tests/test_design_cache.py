"""The design cache: keyed on the whole graph and the solver, read-only, bounded."""

import pickle

import pytest

import ftmas_env
from ftmas_env import design
from ftmas_env.errors import OptionError

# ----- 3. the design cache ----------------------------------------------------------------------------


def test_design_cache_keys_on_the_whole_graph_and_the_solver():
    one = ftmas_env.get_scenario("paper-large-v0", n_agents=2500, seed=1)
    three = ftmas_env.get_scenario("paper-large-v0", n_agents=2500, seed=3)
    # the same weights, another structure
    assert one.topology.adjacency.data.tobytes() == three.topology.adjacency.data.tobytes()
    d1 = design.design_for(one)
    d3 = design.design_for(three)
    design._DESIGNS.clear()
    fresh = design.design_for(three)
    assert d3.T1_bound == fresh.T1_bound != d1.T1_bound
    sc = ftmas_env.get_scenario("paper-v0")
    default = design.design_for(sc)
    named = design.design_for(sc, solver="CLARABEL")
    assert named is not default and named is design.design_for(sc, solver="CLARABEL")
    assert design.design_for(sc.replace(id="renamed-v0")).scenario_id == "renamed-v0"
    with pytest.raises(OptionError, match="solver"):
        design.design_for(sc, solver="MOSEK-9")


def test_cached_designs_are_read_only_and_the_cache_is_bounded(monkeypatch):
    sc = ftmas_env.get_scenario("paper-v0")
    d = design.design_for(sc)
    with pytest.raises(ValueError, match="read-only"):
        d.observer.P1[0, 0] = 1.0
    with pytest.raises(TypeError):
        d.sliding.lmi_max_eig["(39)"] = 1.0
    assert pickle.loads(pickle.dumps(d)).to_dict() == d.to_dict()
    monkeypatch.setattr(design._DESIGNS, "maxsize", 2)
    for eta in (0.1, 0.2, 0.3, 0.4):
        design.design_for(sc, eta=eta)
    assert len(design._DESIGNS) == 2
