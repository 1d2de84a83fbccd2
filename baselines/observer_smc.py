"""The paper's controller: adaptive distributed observer (Sec. 3.1) + integral sliding-mode control (Sec. 3.3).

Per follower i, from its own observation only (docs/MODEL.md sections 2-5):

  eps_i   = sum_j w_ij (x^_i - x^_j) + g_i (x^_i - x_0)                                     (13)
  x^_i'   = A x^_i + B Gamma0^T theta_i - m_i G C eps_i - d1 sign(P1 eps_i)                  (11)
  m_i'    = (xi / 2) ||C eps_i||^2                                                          (16)
  theta_i'= - tau Gamma0 B^T P1 eps_i                                                       (17)
  e_i     = x_i - x^_i  (x_0 is unknown to unpinned followers; docs/MODEL.md section 3)
  s_i     = L e_i - int_{T1,i}^t L (A + B K) e_i                                            (35)
  u_i     = Gamma0^T theta_i(T1,i) + K e_i - d2_i sign(s_i)  for t >= T1,i                  (57)
  d2_i    = eta + ||(B^T P2^-1 B)^-1 B^T P2^-1 F w_i|| + theta_error_bound sup_t ||Gamma0(t)||  (58)

x^_i is sent to the neighbours as the message. Each step, every agent reads g_i, its neighbour mask and
weights w_ij and the neighbours' last messages from its own observation, per env: nothing about the graph
is cached, so a graph that changes between steps or envs is followed. The observer's linear part is
integrated exactly over each step (zero-order hold); its other terms are held over the step. Before the
switch time T1,i, u_i = 0 (or, with ``before_switch="feedforward"``, Gamma0^T theta_i + K e_i). Each
follower switches on its own: when ||eps_i|| has stayed below ``switch_tol`` for ``dwell`` seconds
(``switch="dwell"``), or at the Theorem 1 bound (``switch="bound"``), or at a given time (a float).

What it assumes (and what breaks under ``ftmas_env.engine.perturbations``): exact measurements (with noise the
sign terms chatter on the noise), instantaneous messages (with a delay or packet loss it uses the last
delivered x^_j as if it were current; it does not read ``neighbor_age``), and the design of the scenario's
``topology`` (under switching, the design of that graph; the adaptive gain m_i does the rest). On a directed
graph (``topology.directed``) the laws are the same, with eps_i summing over the neighbours i hears (edges j -> i),
and the design reads lambda_min(H), lambda_max(H) as min Re lambda(H), max |lambda(H)| (``Topology.eigenvalues_H``):
Theorem 1 does not cover it.
"""

from __future__ import annotations

import numpy as np

from baselines.observer_smc_kernel import Maps, Options, State, act_kernel
from ftmas_env import get_scenario
from ftmas_env.design import design_for
from ftmas_env.engine.observations import ObservationLayout
from ftmas_env.errors import OptionError
from ftmas_env.linalg import discretize, rowwise_matmul
from ftmas_env.seeding import policy_streams, streams_for_batch


def disturbance_bound_of(scenario, M: np.ndarray) -> float:
    """max ||M w(t_k)||_2 over the episode's engine steps t_k = k dt (k = 0 .. n_steps) and over the scenario's
    initial box of w (w0 +- w_spread: its vertices, as the norm is convex), for the nominal exosystem w' = Phi w that
    the controller knows: the bound of (58) on ||(L B)^-1 L F w_i|| (M, (m, r)) where w_i is not measured. Exact at
    the steps at which the controller acts; a true exosystem other than the nominal one is not covered."""
    sc = scenario
    a, init = sc.agent, sc.init
    r = a.r
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * r)).reshape(r, -1) * init.w_spread if r else np.zeros((0, 1))
    w = np.asarray(init.w0, dtype=float)[:, None] + corners  # (r, 2^r)
    step = discretize(a.Phi, np.zeros((r, 1)), sc.dt)[0]
    block = min(sc.n_steps + 1, 1024)
    powers = np.empty((block, r, r))  # step^j, j < block: one block of steps in one product
    powers[0] = np.eye(r)
    for j in range(1, block):
        powers[j] = step @ powers[j - 1]
    leap, best = step @ powers[-1], 0.0
    for start in range(0, sc.n_steps + 1, block):
        count = min(block, sc.n_steps + 1 - start)
        values = M @ (powers[:count] @ w)  # (count, m, 2^r)
        best = max(best, float(np.sqrt((values**2).sum(axis=1).max())))
        w = leap @ w
    return best


class ObserverSMCPolicy:
    """Observer + sliding-mode baseline; every agent and env in one vectorized call.

    Parameters (defaults in brackets): d1 [5] observer sign gain; eta [0.1] reaching margin; xi [3],
    tau [1] adaptation rates; m_init [1] m_i(0); theta_init [0] theta_i(0); xhat_init ["uniform": U(-a, a)^n
    with a the followers' initial half-width, or "zeros"]; gains ["design": the LMI design of the
    scenario, "paper": the printed Sec. 4 gains, "paper-symmetrized": (P1 + P1^T)/2 with G recomputed];
    switch ["dwell", "bound", or a time in s]; switch_tol [0.1]; dwell [0.05 s]; before_switch ["zero" or
    "feedforward"]; boundary_layer [0: sign; phi > 0: sat(s / phi)]; theta_error_bound [2] the bound used in
    d2 for ||theta_i(T1) - theta0||; disturbance_bound [None: use the measured w_i, or where w_i is not
    measured the bound of the nominal exosystem and initial box (``disturbance_bound_of``); a number: bound on
    ||(L B)^-1 L F w_i|| when w_i is not measured]; known_input [False: True is Corollary 1, the observer
    uses u_0 = Gamma0^T theta0 (theta0 read from the scenario) instead of estimating theta]; observer_dt
    [1e-3 s] the largest step of the observer's integration (it substeps a coarser control period).
    """

    def __init__(self, scenario, *, d1: float = 5.0, eta: float = 0.1, xi: float = 3.0, tau: float = 1.0,
                 m_init: float = 1.0, theta_init: float = 0.0, xhat_init: str = "uniform", gains: str = "design",
                 switch="dwell", switch_tol: float = 0.1, dwell: float = 0.05, before_switch: str = "zero",
                 boundary_layer: float = 0.0, theta_error_bound: float = 2.0,
                 disturbance_bound: float | None = None, known_input: bool = False, observer_dt: float = 1e-3):
        sc = self.scenario = get_scenario(scenario)
        a, info = sc.agent, sc.info
        for name, value in (("d1", d1), ("eta", eta), ("xi", xi), ("tau", tau), ("m_init", m_init),
                            ("switch_tol", switch_tol), ("dwell", dwell), ("boundary_layer", boundary_layer),
                            ("theta_error_bound", theta_error_bound), ("observer_dt", observer_dt)):
            if not (np.isfinite(value) and value >= 0):
                raise OptionError(f"{name} must be a finite number >= 0, got {value!r}")
        if eta <= 0 or observer_dt <= 0:
            raise OptionError(f"eta (the reaching margin of (58)) and observer_dt must be > 0, "
                             f"got eta={eta}, observer_dt={observer_dt}")
        if xhat_init not in ("uniform", "zeros"):
            raise OptionError(f"xhat_init must be 'uniform' or 'zeros', got {xhat_init!r}")
        if before_switch not in ("zero", "feedforward"):
            raise OptionError(f"before_switch must be 'zero' or 'feedforward', got {before_switch!r}")
        if not (switch in ("dwell", "bound") or (isinstance(switch, (int, float)) and switch >= 0)):
            raise OptionError(f"switch must be 'dwell', 'bound' or a time >= 0 in seconds (inf: never), "
                             f"got {switch!r}")
        if info.own != "state" or info.leader != "state":
            raise OptionError(f"{sc.id}: the observer + SMC needs the own state and the leader state "
                             "(info.own = info.leader = 'state')")
        if info.message_size < a.n:
            raise OptionError(f"{sc.id}: the observer sends x^_i (n = {a.n}) to its neighbours, but messages have "
                             f"size {info.message_size}; use a scenario with message_size >= {a.n}")
        if disturbance_bound is not None and not (np.isfinite(disturbance_bound) and disturbance_bound >= 0):
            raise OptionError(f"disturbance_bound must be a finite number >= 0 (a bound on ||(L B)^-1 L F w_i||), "
                              f"got {disturbance_bound!r}")
        self.params = dict(d1=d1, eta=eta, xi=xi, tau=tau, m_init=m_init, theta_init=theta_init,
                           xhat_init=xhat_init, gains=gains, switch=switch, switch_tol=switch_tol, dwell=dwell,
                           before_switch=before_switch, boundary_layer=boundary_layer,
                           theta_error_bound=theta_error_bound, disturbance_bound=disturbance_bound,
                           known_input=known_input)
        dsg = design_for(sc, d1=d1, eta=eta, theta_error_bound=theta_error_bound)
        P1, G, P2 = self._gains(gains, dsg)
        A, B, C, F = a.A, a.B, a.C, a.F
        K = -B.T @ P2
        L = B.T @ np.linalg.inv(P2)
        self.K, self.L, self.P1, self.G, self.P2 = K, L, P1, G, P2
        n, m = a.n, a.m
        self.n, self.m, self.q = n, m, sc.leader.q
        # Observer ZOH over one decision (dt = the decision interval, scenario.decision_dt), all in one product:
        # x^(t+dt) = [x^, Gamma0^T theta, m G C eps, sign(P1 eps)] @ [Ad^T; B^T Bd^T; -Bd^T; -d1 Bd^T]
        # The observer runs at a step of at most observer_dt (it is part of the agent's computer): with
        # a coarse control period the adaptive gain m_i would otherwise destabilize the discrete loop.
        self.substeps = max(1, int(np.ceil(sc.decision_dt / observer_dt - 1e-9)))
        h = sc.decision_dt / self.substeps
        Ad, Bd = discretize(A, np.eye(n), h)
        self._est_map = np.vstack([Ad.T, B.T @ Bd.T, -Bd.T, -d1 * Bd.T])
        # One product of eps gives [P1 eps, G C eps, sqrt(xi dt / 2) C eps, tau dt B^T P1 eps].
        self._eps_map = np.hstack([P1.T, (G @ C).T, np.sqrt(xi * h / 2) * C.T, tau * h * (B.T @ P1).T])
        # e = x - x^ enters through [K e, L e, dt L (A + B K) e].
        e_map = np.hstack([K.T, L.T, sc.decision_dt * (L @ (A + B @ K)).T])
        dist_map = (np.linalg.solve(L @ B, L @ F)).T  # w -> (L B)^-1 L F w, (r, m)
        if not info.measure_disturbance and disturbance_bound is None:
            disturbance_bound = disturbance_bound_of(sc, dist_map.T)
            self.params["disturbance_bound"] = disturbance_bound
        self._k = info.message_size
        self.layout = ObservationLayout(sc)
        self.T1_bound = dsg.T1_bound
        # (58): eta + theta_error_bound sup_t ||Gamma0(t)|| bounds eta + ||Gamma0^T theta~_i||.
        d2_const = eta + theta_error_bound * dsg.gamma_norm
        # The part of every agent's map that does not depend on the graph: [obs, x^] -> [K e, L e, ..., w term]
        lay, rows = self.layout, self.layout.dim + n
        X = np.zeros((rows, n))  # [obs, x^] -> e = x - x^
        X[lay.slices["own"], :] = np.eye(n)
        X[lay.dim + np.arange(n), np.arange(n)] = -1.0
        Wd = np.zeros((rows, m))  # [obs, x^] -> (L B)^-1 L F w
        if "disturbance" in lay.slices:
            Wd[lay.slices["disturbance"]] = dist_map
        self._fixed_map = np.concatenate([X @ e_map, Wd], axis=-1)
        self._map_cols = 3 * n + C.shape[0] + m + self._fixed_map.shape[1]  # the columns: observer_smc_kernel
        graph_blocks = [name for name in ("pinning_weight", "neighbor_mask", "neighbor_weight") if name in lay.slices]
        self._graph_index = np.concatenate([np.arange(lay.dim)[lay.slices[name]] for name in graph_blocks])
        self.switch_time_fixed = self.T1_bound if switch == "bound" else (None if switch == "dwell" else float(switch))
        sl = self.layout.slices
        self._options = tuple(Options(
            n=n, m=m, q=self.q, p=C.shape[0], leader0=sl["leader"].start, gamma0=sl["gamma"].start,
            time_index=sl["time"].start, substeps=self.substeps, known_input=bool(known_input),
            theta0=np.array(sc.leader.theta0 if known_input else np.zeros(self.q), dtype=np.float64),  # a copy
            fixed_switch=self.switch_time_fixed is not None,
            switch_time=np.nan if self.switch_time_fixed is None else self.switch_time_fixed,
            switch_tol=float(switch_tol), dwell=float(dwell) - 1e-12, feedforward=before_switch == "feedforward",
            boundary_layer=float(boundary_layer), d2_const=float(d2_const), measured=disturbance_bound is None,
            disturbance_bound=np.nan if disturbance_bound is None else float(disturbance_bound),
            inv_u_max=1.0 / sc.u_max))
        self._rngs: list[np.random.Generator] | None = None
        self._batch = None
        self.estimate: np.ndarray | None = None  # x^ (B, N, n), the leader-state estimate of every agent

    def _gains(self, gains: str, dsg):
        """(P1, G, P2): from the scenario's design ``dsg`` or the paper's printed Sec. 4 gains."""
        sc = self.scenario
        if gains == "design":
            return dsg.observer.P1, dsg.observer.G, dsg.sliding.P2
        if gains in ("paper", "paper-symmetrized"):
            from ftmas_env.scenarios.paper import paper_data

            if sc.agent.n != 4 or sc.agent.m != 1 or not sc.id.startswith("paper"):
                raise OptionError(f"gains={gains!r} are the printed Sec. 4 gains: only for the paper scenarios")
            pg = paper_data()["paper_printed_gains"]
            P1, P2 = np.array(pg["P1"]), np.array(pg["P2"])
            if gains == "paper":
                return P1, np.array(pg["G"]), P2
            P1s = (P1 + P1.T) / 2
            return P1s, 0.5 * np.linalg.solve(P1s, sc.agent.C.T), P2
        raise OptionError(f"gains must be 'design', 'paper' or 'paper-symmetrized', got {gains!r}")

    # ----- protocol -------------------------------------------------------------------------------
    def reset(self, seeds) -> None:
        """A new batch of len(seeds) envs; env b's initial estimate comes from ``policy_rng(seeds[b])``."""
        self._rngs = policy_streams(seeds)
        self._batch = None

    def _allocate(self, B: int, N: int) -> None:
        """State arrays for B envs x N agents, and room for each agent's linear map (see _refresh_maps)."""
        self._rngs = streams_for_batch(self._rngs, B)
        n, m = self.n, self.m
        rows = self.layout.dim + n
        self._lin_map = np.zeros((B, N, rows, self._map_cols))
        self._graph = np.full((B, N, self._graph_index.size), np.nan)  # the graph the maps were built for
        self._g, self._deg = np.zeros((B, N, 1)), np.zeros((B, N, 1))
        self.estimate = np.zeros((B, N, n))
        self.m_gain = np.zeros((B, N, 1))
        self.theta = np.zeros((B, N, self.q))
        self.theta_frozen = np.zeros((B, N, self.q))
        self.integral = np.zeros((B, N, m))
        self.switched = np.zeros((B, N, 1), dtype=bool)
        self.switch_times = np.full((B, N), np.inf)
        self.calm_since = np.full((B, N), np.inf)
        self.s_at_switch = np.full((B, N, m), np.nan)
        self.reach_times = np.full((B, N), np.inf)
        self._all_switched = False
        self._all_reached = False
        self._batch = (B, N)

    def _refresh_maps(self, obs: np.ndarray) -> None:
        """Rebuild the linear map of every agent of every env whose graph (g_i, neighbour mask, w_ij, read
        from this step's observation) differs from the one its map was built for.

        Agent i's map M_i gives [obs_i, x^_i] @ M_i = [eps_i, P1 eps_i, G C eps_i, sqrt(xi dt/2) C eps_i,
        tau dt B^T P1 eps_i, K e_i, L e_i, dt L (A + B K) e_i, (L B)^-1 L F w_i] with e_i = x_i - x^_i.
        """
        graph = obs.take(self._graph_index, axis=-1)
        if graph.tobytes() == self._graph.tobytes():  # the common case, one cheap comparison
            return
        changed = np.flatnonzero((graph != self._graph).any(axis=(1, 2)))
        self._graph[changed] = graph[changed]
        n, sl, lay = self.n, self.layout.slices, self.layout
        view = lay.unpack(obs[changed])
        idx = np.arange(n)
        g = view["pinning_weight"]  # (b, N, 1)
        E = np.zeros((len(changed), obs.shape[1], lay.dim + n, n))  # [obs, x^] -> eps (13)
        E[..., sl["leader"].start + idx, idx] = -g
        deg = g.copy()
        if "neighbor_weight" in sl:
            w = view["neighbor_weight"] * view["neighbor_mask"]  # (b, N, D)
            D = w.shape[-1]
            msg_rows = sl["neighbor_message"].start + np.arange(D)[:, None] * self._k + idx  # (D, n)
            E[..., msg_rows, np.broadcast_to(idx, (D, n))] = -w[..., None]
            deg = deg + w.sum(axis=-1, keepdims=True)
        E[..., lay.dim + idx, idx] = deg
        self._lin_map[changed] = np.concatenate([E, rowwise_matmul(E, self._eps_map), np.broadcast_to(self._fixed_map, (
            *E.shape[:3], self._fixed_map.shape[-1]))], axis=-1)
        self._g[changed], self._deg[changed] = g, deg

    def _start(self, envs: np.ndarray) -> None:
        """Initial internal state of the envs ``envs``, whose episode starts with this observation."""
        p = self.params
        half = self.scenario.init.follower_halfwidth
        for b in envs:  # each env draws from its own stream
            self.estimate[b] = (self._rngs[b].uniform(-half, half, self.estimate.shape[1:])
                                if p["xhat_init"] == "uniform" else 0.0)
        self.m_gain[envs] = float(p["m_init"])
        self.theta[envs] = float(p["theta_init"])
        self.theta_frozen[envs] = 0.0
        self.integral[envs] = 0.0
        self.switched[envs] = False
        self.switch_times[envs] = np.inf
        self.calm_since[envs] = np.inf
        self.s_at_switch[envs] = np.nan
        self.reach_times[envs] = np.inf
        self._all_switched = False
        self._all_reached = False

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        """Actions (B, N, m + k) = [u_i / u_max, x^_i(t + dt), 0 ...] from observations (B, N, obs_dim); one
        compiled kernel for all agents (``baselines.observer_smc_kernel``)."""
        obs = np.ascontiguousarray(obs, dtype=np.float64)  # float32 observations widen exactly
        if obs.ndim != 3 or obs.shape[2] != self.layout.dim:
            raise OptionError(f"observations must have shape (batch, agents, {self.layout.dim}), got {obs.shape}")
        B, N = obs.shape[:2]
        if self._batch != (B, N):
            self._allocate(B, N)
        self._refresh_maps(obs)
        started = np.asarray(episode_start, dtype=bool)
        if started.shape != (B,):
            raise OptionError(f"episode_start must have one entry per env, shape ({B},), got {started.shape}")
        if np.count_nonzero(started):
            self._start(np.flatnonzero(started))
        actions = np.empty((B, N, self.m + self._k))
        new_estimate = np.empty_like(self.estimate)
        update_switch, update_reach = not self._all_switched, not self._all_reached
        act_kernel(obs, started, self.estimate, tuple(Maps(self._lin_map, self._g, self._deg, self._eps_map,
                                                           self._est_map)),
                   tuple(State(self.m_gain, self.theta, self.theta_frozen, self.integral, self.switched,
                               self.switch_times, self.calm_since, self.s_at_switch, self.reach_times)),
                   self._options, update_switch, update_reach, actions, new_estimate)
        self.estimate = new_estimate
        if update_switch:
            self._all_switched = bool(self.switched.all())
        if update_reach:
            self._all_reached = bool(np.isfinite(self.reach_times).all())
        return actions
