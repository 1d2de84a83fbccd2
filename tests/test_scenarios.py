import json

import numpy as np
import pytest
import yaml

import ftmas_env
from ftmas_env.errors import ModelError, ScenarioError, TopologyError
from ftmas_env.scenarios.paper import matched_F, paper_data

REQUIRED = {"paper-v0", "paper-distributed-v0", "paper-matched-v0", "paper-rl-v0", "chain3-v0", "chain4-v0",
            "paper-large-v0", "chain3-large-v0"}


def test_registry_lists_the_required_scenarios():
    assert REQUIRED <= set(ftmas_env.list_scenarios())


def test_unknown_id_lists_valid_ones():
    with pytest.raises(ScenarioError, match="paper-v0"):
        ftmas_env.get_scenario("paper-v9")


def test_paper_v0_is_section_4(paper):
    d = paper_data()
    assert np.array_equal(paper.agent.A, d["A"]) and np.array_equal(paper.agent.F, d["F"])
    assert paper.dt == 1e-3 and paper.horizon == 100.0 and paper.n_steps == 100_000
    assert np.array_equal(paper.topology.laplacian.toarray(), d["laplacian"])
    assert paper.topology.pinning.tolist() == [1, 1, 1, 1]
    assert paper.info.own == "state" and paper.info.leader == "state" and paper.info.measure_disturbance
    assert np.allclose(np.linalg.eigvalsh(paper.topology.H.toarray()), [1, 3, 3, 5])


def test_variants():
    dist = ftmas_env.get_scenario("paper-distributed-v0")
    assert dist.topology.pinning.tolist() == [1, 0, 0, 0]
    matched = ftmas_env.get_scenario("paper-matched-v0")
    B = matched.agent.B
    # F is now in range(B): the unmatched part (I - B (B^T B)^-1 B^T) F vanishes
    assert np.allclose(matched.agent.F - B @ np.linalg.lstsq(B, matched.agent.F, rcond=None)[0], 0)
    assert np.allclose(matched.agent.F, matched_F(B, np.array(paper_data()["F"])))
    rl = ftmas_env.get_scenario("paper-rl-v0")
    assert rl.dt > 0.01 and rl.n_steps <= 1000


def test_high_order_family_is_open_loop_unstable():
    for sid in ("chain3-v0", "chain4-v0"):
        sc = ftmas_env.get_scenario(sid)
        A = sc.agent.A
        # nilpotent Jordan block: A^n = 0 but A^(n-1) != 0, so the zero-input response grows like t^(n-1)
        assert np.allclose(np.linalg.matrix_power(A, sc.agent.n), 0)
        assert not np.allclose(np.linalg.matrix_power(A, sc.agent.n - 1), 0)


def test_large_generators_scale():
    sc = ftmas_env.get_scenario("paper-large-v0", n_agents=10_000)
    assert sc.n_agents == 10_000 and sc.topology.max_degree < 20
    sc = ftmas_env.get_scenario("chain3-large-v0", n_agents=400)
    assert sc.n_agents == 400


def test_overrides():
    sc = ftmas_env.get_scenario("paper-v0", dt=0.01, horizon=5.0, message_size=0, c2=500.0, effort_weight=0.1)
    assert (sc.dt, sc.horizon, sc.info.message_size, sc.ftb.c2, sc.reward.effort_weight) == (0.01, 5.0, 0, 500.0, 0.1)
    with pytest.raises(ScenarioError, match="unknown scenario override 'dtt'"):
        ftmas_env.get_scenario("paper-v0", dtt=0.1)
    with pytest.raises(ScenarioError, match="c1"):
        ftmas_env.get_scenario("paper-v0", c1=1.0)  # does not cover the initial box
    with pytest.raises(ScenarioError, match="whole number"):
        ftmas_env.get_scenario("paper-v0", dt=0.3, horizon=1.0)
    with pytest.raises(ScenarioError, match="positive"):
        ftmas_env.get_scenario("paper-v0", dt=-1.0)


def test_a_section_override_is_a_model_or_a_mapping_checked_like_a_file():
    line = {"n_agents": 3, "edges": [[0, 1], [1, 2]], "pinning": [1.0, 0.0, 0.0]}
    sc = ftmas_env.get_scenario("chain3-v0", topology=line, c2=50.0)
    assert sc.n_agents == 3 and sc.topology.to_dict()["edges"] == [[0, 1, 1.0], [1, 2, 1.0]] and sc.ftb.c2 == 50.0
    assert ftmas_env.get_scenario("paper-v0", info={"message_size": 2}).info.message_size == 2
    assert ftmas_env.get_scenario("paper-v0", topology=sc.topology).n_agents == 3
    for override, match in ((dict(leader=5), "'leader' must be a Leader or a mapping"),
                            (dict(topology=[1]), "'topology' must be a Topology or a mapping"),
                            (dict(agent={}), "section 'agent' lacks"),
                            (dict(topology={**line, "pinning": [1.0, float("nan"), 0.0]}), r"topology.pinning\[1\]"),
                            (dict(ftb={"c1": 1.0}), "section 'ftb' lacks")):
        with pytest.raises(ScenarioError, match=match):
            ftmas_env.get_scenario("paper-v0", **override)


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_round_trip_through_a_file(tmp_path, suffix, paper):
    d = paper.replace(id="mine-v0").to_dict()
    path = tmp_path / f"mine{suffix}"
    path.write_text(json.dumps(d) if suffix == ".json" else yaml.safe_dump(d))
    again = ftmas_env.get_scenario(str(path))
    assert again.id == "mine-v0"
    assert np.array_equal(again.agent.A, paper.agent.A)
    assert (again.topology.adjacency != paper.topology.adjacency).nnz == 0
    assert again.ftb.c2 == paper.ftb.c2 and again.dt == paper.dt
    env = ftmas_env.parallel_env(str(path))
    obs, _ = env.reset(seed=0)
    ref, _ = ftmas_env.parallel_env("paper-v0").reset(seed=0)
    assert all(np.array_equal(obs[a], ref[a]) for a in obs)


def test_custom_scenario_from_dict_with_bad_parts(paper):
    d = paper.to_dict()
    bad = dict(d, agent=dict(d["agent"], A=[[1.0]]))
    with pytest.raises(ModelError):
        ftmas_env.scenario_from_dict(bad)
    bad = dict(d, topology={"adjacency": [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]],
                            "pinning": [1, 0, 0, 0]})
    with pytest.raises(TopologyError, match="cannot be reached"):
        ftmas_env.scenario_from_dict(bad)
    with pytest.raises(ScenarioError, match="lacks"):
        ftmas_env.scenario_from_dict({"agent": d["agent"]})
    with pytest.raises(ScenarioError, match="does not exist"):
        ftmas_env.get_scenario("no/such/file.yaml")


def test_register_scenario_rejects_bad_ids(paper):
    with pytest.raises(ScenarioError, match="name-v0"):
        ftmas_env.register_scenario("noversion", lambda: paper)
    with pytest.raises(ScenarioError, match="already registered"):
        ftmas_env.register_scenario("paper-v0", lambda: paper)
