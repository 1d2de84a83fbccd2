"""Communication topology: weighted graph among followers plus leader pinning (Assumption 2).

W = [w_ij] (N, N) non-negative, zero diagonal, w_ij > 0 iff follower i receives from follower j; D = diag(g_i),
g_i > 0 iff follower i sees the leader; L = diag(W 1) - W; H = L + D. Undirected (the paper's Assumption 2): W
symmetric, and H is positive definite iff every connected component of the follower graph contains a pinned
follower. Directed (``directed=True``, beyond the paper): W may be asymmetric (one-way edges j -> i), and every
follower must be reachable from the leader along the edges (a spanning tree rooted at the leader), which makes
every eigenvalue of H have a positive real part. Stored sparse (CSR), so N = 10,000 is practical.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components
from scipy.sparse.linalg import ArpackNoConvergence, eigs, eigsh

from ftmas_env.errors import TopologyError

_DENSE_EIG_LIMIT = 2000
#: Measured peak bytes of building a Topology from a scenario file's lists, with margin: per undirected edge of
#: an edge list (``edge_adjacency``: about 280 B) and per entry of a dense (N, N) adjacency (about 48 B).
BYTES_PER_EDGE = 384
BYTES_PER_ADJACENCY_ENTRY = 64


def build_bytes(n_agents: int, n_edges: int | None) -> int:
    """Bytes that building the graph of a Topology of ``n_agents`` followers takes: from an edge list of
    ``n_edges`` undirected edges, or from a dense (N, N) adjacency where ``n_edges`` is None."""
    return n_agents**2 * BYTES_PER_ADJACENCY_ENTRY if n_edges is None else n_edges * BYTES_PER_EDGE


@dataclass(frozen=True, eq=False)
class Topology:
    """Follower graph ``adjacency`` (N, N) sparse, leader pinning weights ``pinning`` (N,).

    ``positions`` (N, 2), optional, is a layout used only for rendering. ``directed``: W may be asymmetric, w_ij > 0
    for an edge j -> i (i receives from j); every follower must then be reachable from the leader along the edges.
    """

    adjacency: sp.csr_array
    pinning: np.ndarray
    positions: np.ndarray | None = None
    check_reachable: bool = field(default=True, repr=False)  # False: one graph of a switching list
    directed: bool = False

    def __post_init__(self):
        W = _as_sparse(self.adjacency)
        N = W.shape[0]
        if W.shape != (N, N):
            raise TopologyError(f"adjacency must be square, got shape {W.shape}")
        if N == 0:
            raise TopologyError("the graph has no follower; give at least one")
        if not np.all(np.isfinite(W.data)):
            raise TopologyError("adjacency contains NaN or inf")
        if np.any(W.data < 0):
            raise TopologyError("adjacency has negative weights; Assumption 2 needs w_ij >= 0")
        if np.any(W.diagonal() != 0):
            raise TopologyError("adjacency has self-loops (non-zero diagonal); set w_ii = 0")
        if not isinstance(self.directed, (bool, np.bool_)):
            raise TopologyError(f"directed must be true or false, got {self.directed!r}")
        if not self.directed and not _symmetric(W):
            raise TopologyError("adjacency is not symmetric: an undirected graph (Assumption 2) needs w_ij = w_ji; "
                                "use (W + W.T) / 2, add the reverse edges, or declare the graph directed")
        g = np.array(self.pinning, dtype=np.float64).reshape(-1)
        if g.shape != (N,):
            raise TopologyError(f"pinning has {g.size} entries for {N} followers; give one g_i per follower")
        if not np.all(np.isfinite(g)) or np.any(g < 0):
            raise TopologyError("pinning weights g_i must be finite and >= 0")
        W.eliminate_zeros()
        if self.check_reachable:
            unreached = unreached_followers(W, g, self.directed)
            if unreached.size:
                fix = ("pin one of them (g_i > 0) or add an edge into them from a reached follower" if self.directed
                       else "pin one of them (g_i > 0) or connect them to a pinned follower")
                how = "along the directed edges (no spanning tree rooted at the leader)" if self.directed else \
                    "(Assumption 2)"
                raise TopologyError(f"followers {unreached[:10].tolist()}{'...' if unreached.size > 10 else ''} "
                                    f"cannot be reached from the leader {how}: {fix}")
        g.setflags(write=False)
        object.__setattr__(self, "adjacency", W)
        object.__setattr__(self, "pinning", g)
        if self.positions is not None:
            pos = np.array(self.positions, dtype=np.float64)
            if pos.shape != (N, 2) or not np.all(np.isfinite(pos)):
                raise TopologyError(f"positions must be finite with shape ({N}, 2), got shape {pos.shape}")
            object.__setattr__(self, "positions", pos)

    @property
    def n_agents(self) -> int:
        return self.adjacency.shape[0]

    @cached_property
    def is_undirected(self) -> bool:
        """Whether W is symmetric (Assumption 2): an undirected graph, or a directed one with every edge both ways."""
        return not self.directed or _symmetric(self.adjacency)

    @cached_property
    def degree(self) -> np.ndarray:
        """Number of neighbours of each follower, (N,) int."""
        return np.diff(self.adjacency.indptr)

    @property
    def max_degree(self) -> int:
        return int(self.degree.max()) if self.n_agents else 0

    @cached_property
    def laplacian(self) -> sp.csr_array:
        """L = diag(W 1) - W, sparse (N, N)."""
        W = self.adjacency
        return sp.csr_array(sp.diags_array(np.asarray(W.sum(axis=1)).ravel()) - W)

    @cached_property
    def H(self) -> sp.csr_array:
        """H = L + D, sparse (N, N)."""
        return sp.csr_array(self.laplacian + sp.diags_array(self.pinning))

    @cached_property
    def neighbors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Padded neighbour lists: index (N, D) int, weight (N, D), mask (N, D) bool; D = max degree.

        Padding slots point at the follower itself with weight 0 and mask False.
        """
        return self.neighbors_padded(self.max_degree)

    def neighbors_padded(self, D: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``neighbors`` padded to D >= max degree slots (the largest degree of a list of graphs)."""
        N = self.n_agents
        if D < self.max_degree:
            raise TopologyError(f"cannot pad {self.max_degree} neighbours into {D} slots")
        W = self.adjacency
        slot = np.arange(W.nnz) - np.repeat(W.indptr[:-1], self.degree)
        rows = np.repeat(np.arange(N), self.degree)
        index = np.repeat(np.arange(N)[:, None], D, axis=1)
        weight = np.zeros((N, D))
        mask = np.zeros((N, D), dtype=bool)
        index[rows, slot] = W.indices
        weight[rows, slot] = W.data
        mask[rows, slot] = True
        for arr in (index, weight, mask):
            arr.setflags(write=False)
        return index, weight, mask

    def eigenvalues_H(self) -> tuple[float, float]:
        """(lambda_min(H), lambda_max(H)) of a symmetric H; dense for N <= 2000, Lanczos beyond (computed once).

        For a directed graph with an asymmetric W (beyond Theorem 1, which needs a symmetric H), the reading the
        baselines use: (min Re lambda(H), max |lambda(H)|), both > 0 when the leader reaches every follower."""
        return self._eigenvalues_H

    @cached_property
    def _eigenvalues_H(self) -> tuple[float, float]:
        H = self.H
        if not self.is_undirected:
            if self.n_agents <= _DENSE_EIG_LIMIT:
                eig = np.linalg.eigvals(H.toarray())
            else:
                try:
                    eig = np.concatenate([eigs(H, k=1, which=which, return_eigenvectors=False)
                                          for which in ("SR", "LM")])
                except ArpackNoConvergence:
                    raise TopologyError(f"the eigenvalues of H of this directed graph of {self.n_agents} followers did "
                                        f"not converge (ARPACK); they are computed exactly up to N = "
                                        f"{_DENSE_EIG_LIMIT}: use fewer followers or an undirected graph") from None
            return float(eig.real.min()), float(np.abs(eig).max())
        if self.n_agents <= _DENSE_EIG_LIMIT:
            eig = np.linalg.eigvalsh(H.toarray())
            return float(eig[0]), float(eig[-1])
        lo = eigsh(H, k=1, sigma=0, which="LM", return_eigenvectors=False)[0]
        hi = eigsh(H, k=1, which="LA", return_eigenvectors=False)[0]
        return float(lo), float(hi)

    def to_dict(self) -> dict:
        """The scenario file's form: undirected edges [i, j, w_ij] with i < j, or directed edges [j, i, w_ij] (j sends
        to i) and ``directed``."""
        W = self.adjacency.tocoo()
        edges = [[int(j), int(i), float(w)] for i, j, w in zip(W.row, W.col, W.data)] if self.directed else [
            [int(i), int(j), float(w)] for i, j, w in zip(W.row, W.col, W.data) if i < j]
        out = {"n_agents": self.n_agents, "edges": edges, "pinning": self.pinning.tolist()}
        if self.directed:
            out["directed"] = True
        if self.positions is not None:
            out["positions"] = self.positions.tolist()
        return out


def _symmetric(W: sp.csr_array) -> bool:
    """Whether w_ij = w_ji, to 1e-12 of the largest weight."""
    return not W.nnz or abs(W - W.T).max() <= 1e-12 * max(1.0, abs(W).max())


def unpinned_followers(W: sp.csr_array, g: np.ndarray) -> np.ndarray:
    """The followers of the first connected component (of the undirected graph W) without a pinned follower (g_i > 0),
    empty when every component has one."""
    n_comp, labels = connected_components(W, directed=False)
    pinned = np.zeros(n_comp, dtype=bool)  # component c holds a pinned follower
    pinned[labels[g > 0]] = True
    if pinned.all():
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(labels == np.flatnonzero(~pinned)[0])


def unreached_followers(W: sp.csr_array, g: np.ndarray, directed: bool) -> np.ndarray:
    """The followers the leader does not reach: along the edges of a ``directed`` W (no spanning tree rooted at the
    leader), or those of the first connected component of an undirected W without a pinned follower."""
    return _unreached(W, g) if directed else unpinned_followers(W, g)


def _unreached(W: sp.csr_array, g: np.ndarray) -> np.ndarray:
    """The followers that no directed path from the leader reaches (the leader, node N, sends to the pinned
    followers, follower j to every i with w_ij > 0), sorted."""
    N = W.shape[0]
    pins = sp.csr_array((np.ones(np.count_nonzero(g > 0)), (np.zeros(np.count_nonzero(g > 0), dtype=int),
                                                            np.flatnonzero(g > 0))), shape=(1, N))
    sends = sp.csr_array(sp.block_array([[W.T, None], [pins, None]], format="csr"), shape=(N + 1, N + 1))
    reached = np.zeros(N + 1, dtype=bool)
    reached[breadth_first_order(sends, N, directed=True, return_predecessors=False)] = True
    return np.flatnonzero(~reached[:N])


def _as_sparse(adjacency) -> sp.csr_array:
    if sp.issparse(adjacency):
        return sp.csr_array(adjacency, dtype=np.float64, copy=True)
    try:
        raw = np.asarray(adjacency)
    except (TypeError, ValueError) as exc:
        raise TopologyError(f"adjacency must be a numeric (N, N) array or sparse matrix: {exc}") from exc
    if raw.dtype.kind not in "biuf":
        raise TopologyError(f"adjacency must hold numbers only, got dtype {raw.dtype}")
    arr = raw.astype(np.float64)
    if arr.ndim != 2:
        raise TopologyError(f"adjacency must be 2-D (N, N), got shape {arr.shape}")
    return sp.csr_array(arr)


def pinning_vector(n_agents: int, pinned, weight: float = 1.0) -> np.ndarray:
    """g (N,) from ``pinned``: "all", an iterable of follower indices, or a length-N float weight array."""
    if isinstance(pinned, str):
        if pinned != "all":
            raise TopologyError(f"pinned must be 'all', indices or weights, got {pinned!r}")
        return np.full(n_agents, weight)
    arr = np.asarray(pinned)
    if arr.dtype.kind == "f" and arr.shape == (n_agents,):
        return arr.astype(np.float64)
    arr = arr.reshape(-1)
    if arr.size and (arr.dtype.kind not in "iuf" or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr))):
        raise TopologyError(f"pinned follower indices must be integers, got {arr.tolist()[:10]}; give N = "
                            f"{n_agents} float weights g_i to set pinning weights instead")
    idx = arr.astype(np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n_agents):
        raise TopologyError(f"pinned indices {idx.tolist()[:10]} out of range for {n_agents} followers (0 .. "
                            f"{n_agents - 1})")
    g = np.zeros(n_agents)
    g[idx] = weight
    return g


def edge_adjacency(n_agents: int, edges, weight: float = 1.0, directed: bool = False) -> sp.csr_array:
    """Sparse W (N, N) from an edge list [(i, j) or (i, j, w_ij)]: undirected (symmetric W), or ``directed``, where
    an edge (j, i, w_ij) goes from j to i (i receives from j: W[i, j] = w_ij).

    Each edge may appear once: undirected, (0, 1) together with (1, 0) is a duplicate and an error (directed, they are
    two edges), as are self-loops, node indices that are not integers in [0, N) and weights that are not finite and
    > 0.
    """
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise TopologyError(f"n_agents must be an integer >= 1, got {n_agents!r}")
    rows, cols, data = [], [], []
    seen: dict[tuple[int, int], int] = {}
    for k, e in enumerate(edges):
        if not isinstance(e, (list, tuple, np.ndarray)) or len(e) not in (2, 3):
            raise TopologyError(f"edge {k} is {e!r}: give [i, j] or [i, j, w_ij]")
        ends = []
        for end in e[:2]:
            ok = isinstance(end, (int, np.integer)) and not isinstance(end, bool)
            if not ok and isinstance(end, (float, np.floating)) and float(end).is_integer():
                ok = True
            if not ok:
                raise TopologyError(f"edge {k} {list(e)!r}: node indices must be integers, got {end!r}")
            ends.append(int(end))
        i, j = ends
        if not (0 <= i < n_agents and 0 <= j < n_agents):
            raise TopologyError(f"edge {k} {list(e)!r}: node index out of range for {n_agents} followers "
                                f"(0 .. {n_agents - 1})")
        if i == j:
            raise TopologyError(f"edge {k} {list(e)!r} is a self-loop; remove it")
        pair = (i, j) if directed else (min(i, j), max(i, j))
        if pair in seen:
            same = "" if directed else " (edges are undirected: (i, j) and (j, i) are the same edge)"
            raise TopologyError(f"edge {k} {list(e)!r} repeats edge {seen[pair]}{same}; give each edge once")
        seen[pair] = k
        w = e[2] if len(e) > 2 else weight
        if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)) or not (
                np.isfinite(w) and w > 0):
            raise TopologyError(f"edge {k} {list(e)!r}: the weight w_ij must be a finite number > 0, got {w!r}")
        if directed:  # i sends to j
            rows.append(j)
            cols.append(i)
            data.append(float(w))
        else:
            rows += [i, j]
            cols += [j, i]
            data += [float(w), float(w)]
    return sp.csr_array(sp.coo_array((data, (rows, cols)), shape=(n_agents, n_agents)).tocsr())


def from_edges(n_agents: int, edges, pinned=(0,), weight: float = 1.0, positions=None,
               directed: bool = False) -> Topology:
    """Topology from an edge list [(i, j) or (i, j, w_ij)], undirected or ``directed`` (i -> j: j receives from i);
    ``pinned`` as in pinning_vector."""
    return Topology(edge_adjacency(n_agents, edges, weight, directed), pinning_vector(n_agents, pinned), positions,
                    directed=directed)


def _circle(n: int) -> np.ndarray:
    ang = 2 * np.pi * np.arange(n) / max(n, 1)
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


def cycle(n_agents: int, pinned=(0,), weight: float = 1.0) -> Topology:
    """Ring 0-1-...-(N-1)-0."""
    if n_agents < 3:
        raise TopologyError(f"a cycle needs at least 3 followers, got {n_agents}")
    edges = [(i, (i + 1) % n_agents) for i in range(n_agents)]
    return from_edges(n_agents, edges, pinned, weight, _circle(n_agents))


def path(n_agents: int, pinned=(0,), weight: float = 1.0) -> Topology:
    """Line 0-1-...-(N-1)."""
    pos = np.stack([np.arange(n_agents, dtype=float), np.zeros(n_agents)], axis=1)
    return from_edges(n_agents, [(i, i + 1) for i in range(n_agents - 1)], pinned, weight, pos)


def star(n_agents: int, pinned=(0,), weight: float = 1.0) -> Topology:
    """Hub 0 connected to every other follower."""
    pos = np.vstack([[0.0, 0.0], _circle(n_agents - 1)]) if n_agents > 1 else np.zeros((1, 2))
    return from_edges(n_agents, [(0, j) for j in range(1, n_agents)], pinned, weight, pos)


def complete(n_agents: int, pinned=(0,), weight: float = 1.0) -> Topology:
    """Every pair of followers connected."""
    edges = [(i, j) for i in range(n_agents) for j in range(i + 1, n_agents)]
    return from_edges(n_agents, edges, pinned, weight, _circle(n_agents))


def grid(rows: int, cols: int, pinned=(0,), weight: float = 1.0) -> Topology:
    """rows x cols lattice, 4-neighbourhood; follower index = r * cols + c."""
    idx = np.arange(rows * cols).reshape(rows, cols)
    edges = np.concatenate([np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
                            np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], 1)])
    pos = np.stack([idx % cols, idx // cols], axis=-1).reshape(-1, 2).astype(float)
    return _from_edge_array(rows * cols, edges, pinned, weight, pos)


def _from_edge_array(n_agents, edges: np.ndarray, pinned, weight, positions) -> Topology:
    """Vectorized edge-list constructor for large graphs (edges (E, 2) int, unit weight)."""
    i, j = edges[:, 0], edges[:, 1]
    data = np.full(2 * len(edges), float(weight))
    W = sp.coo_array((data, (np.concatenate([i, j]), np.concatenate([j, i]))),
                     shape=(n_agents, n_agents)).tocsr()
    W.data[:] = weight  # duplicate edges keep weight w, not a multiple of it
    return Topology(W, pinning_vector(n_agents, pinned), positions)


def knn_geometric(n_agents: int, k: int = 4, seed: int = 0, pinned=(0,), weight: float = 1.0) -> Topology:
    """Random points in the unit square, each joined to its k nearest (symmetrized), then bridged.

    Components left disconnected are joined by their closest pair of points, so the graph is
    connected for any seed.
    """
    from scipy.spatial import cKDTree

    if not 1 <= k < n_agents:
        raise TopologyError(f"k must be in [1, n_agents), got k={k}, n_agents={n_agents}")
    pos = np.random.default_rng(seed).random((n_agents, 2))
    _, nbr = cKDTree(pos).query(pos, k=k + 1)
    edges = np.stack([np.repeat(np.arange(n_agents), k), nbr[:, 1:].ravel()], axis=1)
    edges = _bridge_components(n_agents, edges, pos)
    return _from_edge_array(n_agents, edges, pinned, weight, pos)


def _bridge_components(n_agents: int, edges: np.ndarray, pos: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    while True:
        W = sp.coo_array((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_agents,) * 2)
        n_comp, labels = connected_components(W, directed=False)
        if n_comp == 1:
            return edges
        inside, outside = np.flatnonzero(labels == 0), np.flatnonzero(labels != 0)
        dist, nearest = cKDTree(pos[outside]).query(pos[inside])
        a = int(np.argmin(dist))
        edges = np.vstack([edges, [[inside[a], outside[nearest[a]]]]])


def erdos_renyi_connected(n_agents: int, p: float, seed: int = 0, pinned=(0,), weight: float = 1.0,
                          max_tries: int = 1000) -> Topology:
    """G(N, p) redrawn (same seed stream) until connected; fails clearly if p is too small."""
    if not 0 < p <= 1:
        raise TopologyError(f"edge probability p must be in (0, 1], got {p}")
    rng = np.random.default_rng(seed)
    iu = np.triu_indices(n_agents, 1)
    for _ in range(max_tries):
        keep = rng.random(iu[0].size) < p
        edges = np.stack([iu[0][keep], iu[1][keep]], axis=1)
        W = sp.coo_array((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_agents,) * 2)
        if connected_components(W, directed=False)[0] == 1:
            return _from_edge_array(n_agents, edges, pinned, weight, _circle(n_agents))
    raise TopologyError(f"no connected G({n_agents}, {p}) in {max_tries} draws: raise p above "
                        f"about log(N)/N = {np.log(n_agents) / n_agents:.3g}")


def from_adjacency(adjacency, pinning, positions=None, directed: bool = False) -> Topology:
    """Topology from a dense or sparse (N, N) adjacency (w_ij > 0: i receives from j) and pinning weights (N,) or
    indices."""
    W = _as_sparse(adjacency)
    return Topology(W, pinning_vector(W.shape[0], pinning), positions, directed=directed)


def from_networkx(graph, pinned=(0,), weight: str = "weight") -> Topology:
    """Topology from a networkx graph, undirected or directed (an edge u -> v: v receives from u); nodes are ordered
    as ``list(graph.nodes)``."""
    import networkx as nx

    W = nx.to_scipy_sparse_array(graph, weight=weight, format="csr")
    directed = graph.is_directed()
    return Topology(sp.csr_array(W.T) if directed else W, pinning_vector(W.shape[0], pinned), directed=directed)
