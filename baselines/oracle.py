"""Centralized, fully informed ceiling: LQ feedback plus the least-squares optimal feedforward.

The oracle reads the global state (leader state x_0, the leader exosystem v, every w_i) and theta0.
With the joint exosystem zeta_i = [v; w_i], zeta' = S_z zeta, S_z = diag(S, Phi), the error obeys
e_i' = A e_i + B u_i + E zeta_i with E = [-B M, F] (u_0 = M v). For a feedforward u_i = U_i zeta_i +
K (e_i - X_i zeta_i), where X_i S_z = A X_i + B U_i + E (a Sylvester equation), e_i - X_i zeta_i decays
with A + B K and e_i -> X_i zeta_i(t). U_i minimizes the mean of e^T R e over the scenario's tail window
[(1 - TAIL_FRACTION) horizon, horizon]: the minimum achievable tail RMS of any controller whose
steady state is linear in the exosystem. With a matched disturbance the minimum is 0 (X = 0); with
an unmatched one (paper-v0) it is not. Under every perturbation it stays the ceiling: it reads the true
global state, so no noise, delay, loss or switching reaches it.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_sylvester

from ftmas_env import get_scenario
from ftmas_env.engine.layout import state_slices
from ftmas_env.errors import OptionError
from ftmas_env.linalg import rowwise_matmul
from ftmas_env.metrics import TAIL_FRACTION


def regulator_basis(A, B, S_z, E):
    """X_E and X_k with X(U) = X_E + sum_k u_k X_k solving X S_z - A X = B U + E (U = sum_k u_k e_k)."""
    if np.min(np.abs(np.subtract.outer(np.linalg.eigvals(A), np.linalg.eigvals(S_z)))) < 1e-9:
        raise OptionError("A and the exosystem share an eigenvalue: the regulator equation has no unique "
                         "solution, so the oracle's feedforward is not defined for this scenario")
    m, d = B.shape[1], S_z.shape[0]
    X_E = solve_sylvester(-A, S_z, E)
    basis = []
    for k in range(m * d):
        U = np.zeros(m * d)
        U[k] = 1.0
        basis.append(solve_sylvester(-A, S_z, B @ U.reshape(m, d)))
    return X_E, np.array(basis)


def optimal_feedforward(X_E, X_basis, zeta_tail: np.ndarray, R: np.ndarray):
    """U minimizing sum_tau e(tau)^T R e(tau), e = X(U) zeta(tau), for samples zeta_tail (T, ..., d).

    Returns U (..., m d) (flattened row-major) and the minimal mean of e^T R e over the samples.
    """
    a = zeta_tail @ X_E.T  # (T, ..., n)
    b = np.einsum("kij,t...j->t...ki", X_basis, zeta_tail)  # (T, ..., K, n)
    Rb = b @ R
    H = np.einsum("t...ki,t...li->...kl", Rb, b)
    f = np.einsum("t...ki,t...i->...k", Rb, a)
    u = -(np.linalg.pinv(H) @ f[..., None])[..., 0]  # minimal-norm optimum (zeta may be degenerate)
    e = a + np.einsum("t...ki,...k->t...i", b, u)
    return u, np.einsum("t...i,ij,t...j->...", e, R, e) / zeta_tail.shape[0]


class OraclePolicy:
    """Ceiling policy (centralized: ``uses_global_state``); q, r weight the LQ design (Q = q R_ftb, R_u = r I)."""

    uses_global_state = True

    def __init__(self, scenario, q: float = 1.0, r: float = 0.01, tail_samples: int = 400):
        sc = self.scenario = get_scenario(scenario)
        a, ldr = sc.agent, sc.leader
        A, B, F = a.A, a.B, a.F
        P = solve_continuous_are(A, B, q * sc.ftb.R, r * np.eye(a.m))
        self.K = -B.T @ P / r
        s, rr = ldr.s, a.r
        self.S_z = np.block([[ldr.S, np.zeros((s, rr))], [np.zeros((rr, s)), a.Phi]])
        self.M = ldr.input_matrix
        E = np.hstack([-B @ self.M, F])
        self.X_E, self.X_basis = regulator_basis(A, B, self.S_z, E)
        t0 = (1.0 - TAIL_FRACTION) * sc.horizon
        taus = np.linspace(t0, sc.horizon, tail_samples)
        self._flows = np.array([expm(self.S_z * t) for t in taus])  # zeta(tau) = flow(tau) zeta(0)
        self._slices = state_slices(sc)
        self._U = self._X = None
        self.predicted_tail_ms = None

    def reset(self, seeds) -> None:
        self._U = self._X = None

    def _plan(self, zeta0: np.ndarray, envs: np.ndarray) -> None:
        """Optimal U_i, X_i for the agents of envs ``envs`` from zeta_i(0) (len(envs), N, d)."""
        zeta_tail = np.einsum("tij,...j->t...i", self._flows, zeta0)
        u, ms = optimal_feedforward(self.X_E, self.X_basis, zeta_tail, self.scenario.ftb.R)
        m, d = self.scenario.agent.m, self.S_z.shape[0]
        self._U[envs] = u.reshape(*u.shape[:-1], m, d)
        self._X[envs] = self.X_E + np.einsum("...k,kij->...ij", u, self.X_basis)
        self.predicted_tail_ms[envs] = ms

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        if state is None:
            raise OptionError("OraclePolicy is centralized: pass the global state (B, state_dim) to act()")
        sc, sl = self.scenario, self._slices
        B, N = obs.shape[:2]
        n, r, m = sc.agent.n, sc.agent.r, sc.agent.m
        x0, v = state[:, sl["x0"]], state[:, sl["v"]]
        x = state[:, sl["x"]].reshape(B, N, n)
        w = state[:, sl["w"]].reshape(B, N, r)
        zeta = np.concatenate([np.broadcast_to(v[:, None, :], (B, N, v.shape[1])), w], axis=-1)
        started = np.flatnonzero(np.asarray(episode_start, dtype=bool).reshape(B))
        if self._U is None or self._U.shape[0] != B:
            d = self.S_z.shape[0]
            self._U, self._X = np.zeros((B, N, m, d)), np.zeros((B, N, n, d))
            self.predicted_tail_ms = np.zeros((B, N))
            started = np.arange(B)  # a first call plans every env from its current state
        if started.size:
            self._plan(zeta[started], started)
        e = x - x0[:, None, :]
        ex = e - (self._X @ zeta[..., None])[..., 0]
        u = (self._U @ zeta[..., None])[..., 0] + rowwise_matmul(ex, self.K.T)  # u_0 is inside U zeta (E = [-B M, F])
        actions = np.zeros((B, N, sc.action_dim))
        actions[..., :m] = u / sc.u_max
        return actions
