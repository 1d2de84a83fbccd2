"""Directed graphs (beyond Assumption 2): one-way edges j -> i, a spanning tree rooted at the leader instead of a
pinned follower per component, directed locality in the observation, the scenario file's form, the eigenvalue
reading of the baselines, ``ftmas design``'s disclaimer and rendering."""

import json

import numpy as np
import pytest

import ftmas_env
from ftmas_env import graphs
from ftmas_env.cli import main
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.errors import ScenarioError, TopologyError
from ftmas_env.scenario import scenario_from_dict


def test_every_follower_must_be_reachable_from_the_leader_along_the_edges():
    path = [[0, 1], [1, 2], [2, 3]]  # 0 -> 1 -> 2 -> 3
    assert graphs.from_edges(4, path, pinned=(0,), directed=True).n_agents == 4
    with pytest.raises(TopologyError, match=r"followers \[0\] cannot be reached .* directed edges"):
        graphs.from_edges(4, path, pinned=(1,), directed=True)  # 0 only sends
    with pytest.raises(TopologyError, match=r"followers \[2, 3\] cannot be reached"):
        graphs.from_edges(4, [[0, 1], [3, 2], [2, 3]], pinned=(0,), directed=True)  # a cycle no one enters
    assert graphs.from_edges(4, [[0, 1], [3, 2], [2, 3]], pinned=(0, 2), directed=True).n_agents == 4
    # the same edges undirected: one component per pinned follower is enough
    assert graphs.from_edges(4, path, pinned=(3,)).n_agents == 4


def test_one_way_edges_give_an_asymmetric_laplacian_and_both_directions_are_two_edges():
    topo = graphs.from_edges(3, [[0, 1], [1, 0, 2.0], [1, 2]], pinned=(0,), directed=True)
    W = topo.adjacency.toarray()
    assert W[1, 0] == 1.0 and W[0, 1] == 2.0 and W[2, 1] == 1.0 and W[1, 2] == 0.0
    assert not topo.is_undirected
    assert np.array_equal(topo.laplacian.toarray(), np.diag(W.sum(axis=1)) - W)
    with pytest.raises(TopologyError, match="repeats edge 0; give each edge once"):
        graphs.from_edges(3, [[0, 1], [0, 1]], directed=True)
    with pytest.raises(TopologyError, match="not symmetric.*declare the graph directed"):
        graphs.from_adjacency(W, pinning=(0,))
    assert graphs.from_adjacency(W, pinning=(0,), directed=True).directed


def test_the_eigenvalue_reading_of_a_directed_graph():
    sc = ftmas_env.get_scenario("paper-directed-v0")
    eig = np.linalg.eigvals(sc.topology.H.toarray())
    assert sc.topology.eigenvalues_H() == pytest.approx((eig.real.min(), np.abs(eig).max()), rel=1e-12)
    assert eig.real.min() > 0
    both_ways = graphs.from_edges(4, [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]], directed=True)
    assert both_ways.is_undirected  # every edge goes both ways: H is symmetric, Theorem 1's reading applies
    same = graphs.path(4)
    assert both_ways.eigenvalues_H() == pytest.approx(same.eigenvalues_H(), rel=1e-12)


@pytest.mark.parametrize("name", ["chain3-directed-v0", "paper-directed-v0"])
def test_a_follower_sees_a_neighbour_only_over_an_edge_into_it(name):
    """The observation of every follower, with and without a change of follower k's state: it changes for k and for
    the followers k sends to, and for no one else."""
    sc = ftmas_env.get_scenario(name)
    W = sc.topology.adjacency.toarray()
    for k in range(sc.n_agents):
        assert _observers_of(sc, k).tolist() == [i == k or W[i, k] > 0 for i in range(sc.n_agents)]


def _observers_of(sc, k: int, graph: int = 0) -> np.ndarray:
    """Whose observation (N,) changes with follower k's state, in communication graph ``graph``."""
    N, n = sc.n_agents, sc.agent.n
    engines = [BatchedFTMAS(sc, 1) for _ in range(2)]
    states = np.zeros((2, N, n))
    states[1, k] = 0.5
    for engine, x in zip(engines, states):
        engine.reset(np.random.default_rng(0), initial={"follower_states": x})
        engine.link.graph[:] = graph
    return np.any(engines[0].observe()[0] != engines[1].observe()[0], axis=-1)


def test_the_scenario_file_form_of_a_directed_graph():
    sc = ftmas_env.get_scenario("chain3-directed-v0")
    d = json.loads(json.dumps(sc.to_dict()))
    assert d["topology"]["directed"] is True and d["topology"]["edges"][0] == [0, 1, 1.0]  # [sender, receiver, w]
    back = scenario_from_dict(d)
    assert back.topology.directed and (back.topology.adjacency != sc.topology.adjacency).nnz == 0
    assert "directed" not in ftmas_env.get_scenario("chain3-v0").to_dict()["topology"]  # undirected files unchanged
    d["topology"]["directed"] = "yes"
    with pytest.raises(ScenarioError, match="topology.directed must be true or false"):
        scenario_from_dict(d)
    d["topology"]["directed"] = True
    d["topology"]["pinning"] = [0.0, 1.0] + [0.0] * 4
    with pytest.raises(TopologyError, match=r"followers \[0\] cannot be reached"):
        scenario_from_dict(d)


def test_design_says_theorem_1_does_not_cover_a_directed_graph(capsys):
    assert main(["design", "paper-directed-v0"]) == 0
    assert "do NOT cover it" in capsys.readouterr().out
    assert main(["design", "paper-v0"]) == 0
    assert "directed" not in capsys.readouterr().out


def test_a_directed_graph_renders_with_arrows():
    env = ftmas_env.parallel_env("paper-directed-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert env.unwrapped._renderer.directed and len(env.unwrapped._renderer.edges) == 4
    env.close()


#: the paper's followers switching every 0.5 s between two one-way paths of opposite direction, each pinned at its
#: first follower
ONE_WAY_SWITCHING = {"kind": "switching_topology", "params": {"mode": "periodic", "period_s": 0.5, "graphs": [
    {"directed": True, "edges": [[0, 1], [1, 2], [2, 3]], "pinning": [1.0, 0.0, 0.0, 0.0]},
    {"directed": True, "edges": [[3, 2], [2, 1], [1, 0]], "pinning": [0.0, 0.0, 0.0, 1.0]}]}}


def test_a_switching_list_of_directed_graphs_keeps_directed_locality_in_each_graph(capsys, tmp_path):
    """Each graph's observation: follower k's state reaches k and the followers k sends to in the current graph."""
    sc = ftmas_env.get_scenario("paper-rl-v0", perturbations=[ONE_WAY_SWITCHING])
    assert [g.directed for g in sc.communication_graphs] == [True, True]
    N = sc.n_agents
    for g, topology in enumerate(sc.communication_graphs):
        W = topology.adjacency.toarray()
        for k in range(N):
            assert _observers_of(sc, k, g).tolist() == [i == k or W[i, k] > 0 for i in range(N)], (g, k)
    env = ftmas_env.parallel_env("paper-rl-v0", perturbations=[ONE_WAY_SWITCHING])
    from pettingzoo.test import parallel_api_test

    parallel_api_test(env, num_cycles=30)
    (tmp_path / "switching.json").write_text(json.dumps(sc.to_dict()))
    capsys.readouterr()
    assert main(["design", str(tmp_path / "switching.json")]) == 0
    assert "A graph is directed" in capsys.readouterr().out


def test_a_switching_list_of_directed_graphs_must_reach_every_follower_along_the_edges():
    one_way = json.loads(json.dumps(ONE_WAY_SWITCHING))
    one_way["params"]["graphs"][1]["edges"] = [[0, 1], [1, 2], [2, 3]]  # both 0 -> 1 -> 2 -> 3: 3 sends to nobody
    one_way["params"]["graphs"][1]["pinning"] = [0.0, 0.0, 0.0, 1.0]
    assert ftmas_env.get_scenario("paper-rl-v0", perturbations=[one_way]).n_agents == 4
    one_way["params"]["graphs"][0]["pinning"] = [0.0, 0.0, 0.0, 1.0]  # now only follower 3 sees the leader
    with pytest.raises(ScenarioError, match=r"followers \[0, 1, 2\] cannot be reached from the leader along the "
                                            "directed edges in the union"):
        ftmas_env.get_scenario("paper-rl-v0", perturbations=[one_way])
    undirected = json.loads(json.dumps(one_way))
    for graph in undirected["params"]["graphs"]:
        del graph["directed"]
    assert ftmas_env.get_scenario("paper-rl-v0", perturbations=[undirected]).n_agents == 4  # reached both ways
    one_way["params"]["graphs"][0]["directed"] = "yes"
    with pytest.raises(ScenarioError, match=r"graphs\[0\].directed must be true or false"):
        ftmas_env.get_scenario("paper-rl-v0", perturbations=[one_way])
