"""Exact zero-order-hold engine, batched over (batch, agents).

Follower i with its disturbance, z_i = [x_i; w_i] in R^{n+r}:
    z_i' = [[A, F], [0, Phi]] z_i + [B; 0] u_i                 (eq. 1 with w_i' = Phi w_i)
Leader with its input exosystem, z_0 = [x_0; v] in R^{n+s}:
    z_0' = [[A, B M], [0, S]] z_0,   u_0 = M v = Gamma0(t)^T theta0   (eqs. 2-3)

Both are discretized once with the matrix exponential of the augmented matrix (Van Loan), so that
for an input held constant over each step the update z(t+dt) = Ad z(t) + Bd u(t) has no
integration error at any dt.

The hot path works on *rows* that hold a state together with its outputs, so that one matrix
product advances the state and refreshes the outputs:
    follower row (n + r + m + p):  [x_i, w_i, u_i, y_i]                 y_i = C x_i
    leader row (n + s + 2 + p + m q + 1):  [x_0, v, k, 1, y_0, Gamma0^T (row-major), t]
with k the step count (exact integer in float64) and t = k dt.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ftmas_env.errors import OptionError
from ftmas_env.systems import AgentModel, Leader


def rowwise_matmul(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """X (..., j) @ M (j, k), each row computed on its own: the result of a row does not depend on how many
    rows there are. A plain ``X @ M`` hands all rows to one BLAS call, whose blocking makes a row's last
    bits depend on the batch size; a stack of one-row products does not. This is what makes an env's
    trajectory bit-identical whether it runs alone or in a batch."""
    return (X[..., None, :] @ M)[..., 0, :]


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH pair (Ad, Bd) = (e^{A dt}, int_0^dt e^{A s} ds B) from expm([[A, B], [0, 0]] dt)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


class LinearSimulator:
    """Batched exact stepper of follower rows (B, N, n+r+m+p) and leader rows (B, n+s+3+p+mq).

    The row holds the input in units of ``u_scale`` (u_i = u_scale * row input), so a normalized action
    is written into the row unscaled.
    """

    def __init__(self, agent: AgentModel, leader: Leader, dt: float, u_scale: float = 1.0):
        if not (np.isfinite(dt) and dt > 0):
            raise OptionError(f"dt must be a positive finite number of seconds, got {dt}")
        n, r, s, m, p = agent.n, agent.r, leader.s, agent.m, agent.p
        mq = leader.m * leader.q
        self.dt = float(dt)
        self.n, self.r, self.s, self.m, self.p = n, r, s, m, p
        Az = np.block([[agent.A, agent.F], [np.zeros((r, n)), agent.Phi]])
        Bz = np.vstack([agent.B, np.zeros((r, m))])
        A0 = np.block([[agent.A, agent.B @ leader.input_matrix], [np.zeros((s, n)), leader.S]])
        self.Ad, self.Bd = discretize(Az, Bz, dt)
        self.A0d, _ = discretize(A0, np.zeros((n + s, 1)), dt)
        # Follower row map: [x, w, u] (n+r+m) -> [x', w', u, y'] (n+r+m+p).
        nz = n + r
        M = np.zeros((nz + m + p, nz + m))
        M[:nz, :nz] = self.Ad
        M[:nz, nz:] = self.Bd * u_scale
        M[nz:nz + m, nz:] = np.eye(m)
        M[nz + m:] = agent.C @ M[:n]
        self.follower_map_T = np.ascontiguousarray(M.T)
        # Leader row map: [x0, v, k, 1] (n+s+2) -> [x0', v', k+1, 1, y0', Gamma0^T', t'] (n+s+3+p+mq).
        n0 = n + s
        G = leader.gamma_map.reshape(mq, s)
        M0 = np.zeros((n0 + 3 + p + mq, n0 + 2))
        M0[:n0, :n0] = self.A0d
        M0[n0, n0:] = [1.0, 1.0]
        M0[n0 + 1, n0 + 1] = 1.0
        M0[n0 + 2:n0 + 2 + p, :n0] = agent.C @ self.A0d[:n]
        M0[n0 + 2 + p:n0 + 2 + p + mq, :n0] = G @ self.A0d[n:]
        M0[-1, n0:] = [self.dt, self.dt]
        self.leader_map_T = np.ascontiguousarray(M0.T)
        self.follower_width, self.leader_width = nz + m + p, n0 + 3 + p + mq
        # Offsets of each field within a row.
        self.follower_fields = {"x": 0, "w": n, "u": nz, "y": nz + m}
        self.leader_fields = {"x0": 0, "v": n, "k": n0, "one": n0 + 1, "y0": n0 + 2, "gamma": n0 + 2 + p,
                              "t": n0 + 2 + p + mq}
        self.leader_outputs = (agent.C, G)

    def step(self, rows: np.ndarray, leader_rows: np.ndarray) -> None:
        """Advance in place by dt, the inputs u held constant: rows (B, N, n+r+m+p), leader_rows (B, ...)."""
        nz_m = self.n + self.r + self.m
        rows[...] = rowwise_matmul(rows[..., :nz_m], self.follower_map_T)
        leader_rows[...] = rowwise_matmul(leader_rows[..., : self.n + self.s + 2], self.leader_map_T)

    def refresh_outputs(self, rows: np.ndarray, leader_rows: np.ndarray) -> None:
        """Recompute y, y_0, Gamma0^T and t from the states (after a reset writes the states)."""
        n, s, m, p = self.n, self.s, self.m, self.p
        C, G = self.leader_outputs
        nz_m = n + self.r + m
        rows[..., nz_m:] = rowwise_matmul(rows[..., :n], C.T)
        n0 = n + s
        leader_rows[..., n0 + 1] = 1.0
        leader_rows[..., n0 + 2:n0 + 2 + p] = rowwise_matmul(leader_rows[..., :n], C.T)
        leader_rows[..., n0 + 2 + p:-1] = rowwise_matmul(leader_rows[..., n:n0], G.T)
        leader_rows[..., -1] = leader_rows[..., n0] * self.dt
