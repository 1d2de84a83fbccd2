import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

from ftmas_env import graphs
from ftmas_env.errors import TopologyError


@pytest.mark.parametrize("topo", [
    graphs.cycle(5), graphs.path(4), graphs.star(6), graphs.complete(4), graphs.grid(3, 4),
    graphs.knn_geometric(40, k=3, seed=1), graphs.erdos_renyi_connected(30, 0.2, seed=2),
])
def test_laplacian_and_H(topo):
    W = topo.adjacency.toarray()
    L = topo.laplacian.toarray()
    assert np.allclose(L, np.diag(W.sum(1)) - W)
    assert np.allclose(L.sum(1), 0)
    H = topo.H.toarray()
    assert np.allclose(H, L + np.diag(topo.pinning))
    lo, hi = topo.eigenvalues_H()
    eig = np.linalg.eigvalsh(H)
    assert lo > 0 and np.isclose(lo, eig[0]) and np.isclose(hi, eig[-1])


def test_neighbor_lists_match_adjacency():
    topo = graphs.knn_geometric(50, k=4, seed=3)
    index, weight, mask = topo.neighbors
    W = topo.adjacency.toarray()
    assert index.shape == (50, topo.max_degree)
    for i in range(50):
        nbrs = index[i][mask[i]]
        assert set(nbrs) == set(np.flatnonzero(W[i]))
        assert np.allclose(weight[i][mask[i]], W[i, nbrs])
        assert np.all(weight[i][~mask[i]] == 0) and np.all(index[i][~mask[i]] == i)


def test_cycle_structure():
    topo = graphs.cycle(6, pinned=(2,))
    assert np.all(topo.degree == 2)
    assert topo.pinning.tolist() == [0, 0, 1, 0, 0, 0]


@pytest.mark.parametrize("W, g, match", [
    ([[0, 1], [0, 0]], [1, 1], "not symmetric"),
    ([[0, -1], [-1, 0]], [1, 1], "negative"),
    ([[1, 1], [1, 0]], [1, 1], "self-loops"),
    ([[0, 1, 0], [1, 0, 0], [0, 0, 0]], [1, 0, 0], "cannot be reached"),
    ([[0, 1], [1, 0]], [0, 0], "cannot be reached"),
    ([[0, 1], [1, 0]], [1, 1, 1], "pinning has 3"),
    ([[0, np.nan], [np.nan, 0]], [1, 1], "NaN"),
    ([[0, 1, 1], [1, 0, 1]], [1, 1], "square"),
    ([[0, 1], [1, 0]], [-1.0, 1.0], ">= 0"),
])
def test_assumption_2_violations(W, g, match):
    with pytest.raises(TopologyError, match=match):
        graphs.Topology(np.array(W, dtype=float), g)


def test_from_networkx_and_adjacency():
    G = nx.petersen_graph()
    topo = graphs.from_networkx(G, pinned=(0, 5))
    assert topo.n_agents == 10 and np.all(topo.degree == 3)
    same = graphs.from_adjacency(nx.to_numpy_array(G), pinning=(0, 5))
    assert (topo.adjacency != same.adjacency).nnz == 0
    one_way = graphs.from_networkx(nx.DiGraph([(0, 1), (1, 2)]))  # u -> v: v receives from u
    assert one_way.directed and one_way.adjacency[1, 0] == 1 and one_way.adjacency[0, 1] == 0


def test_large_sparse_graph_is_practical():
    topo = graphs.knn_geometric(10_000, k=4, seed=0, pinned=np.arange(0, 10_000, 100))
    assert sp.issparse(topo.adjacency) and topo.adjacency.nnz < 10_000 * 20
    lo, _ = topo.eigenvalues_H()  # Lanczos path
    assert lo > 0
    index, _, _ = topo.neighbors
    assert index.shape[0] == 10_000


def test_erdos_renyi_too_sparse_fails_clearly():
    with pytest.raises(TopologyError, match="raise p"):
        graphs.erdos_renyi_connected(200, 0.001, seed=0, max_tries=5)
