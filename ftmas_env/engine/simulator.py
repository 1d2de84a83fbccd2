"""Exact zero-order-hold engine, batched over (batch, agents).

Follower i with its disturbance, z_i = [x_i; w_i] in R^{n+r}:
    z_i' = [[A, F], [0, Phi]] z_i + [B; 0] u_i                 (eq. 1 with w_i' = Phi w_i)
Leader with its input exosystem, z_0 = [x_0; v] in R^{n+s}:
    z_0' = [[A, B M], [0, S]] z_0,   u_0 = M v = Gamma0(t)^T theta0   (eqs. 2-3)

Both are discretized once with the matrix exponential of the augmented matrix (Van Loan), so that
for an input held constant over each step the update z(t+dt) = Ad z(t) + Bd u(t) has no
integration error at any dt.

The hot path works on *rows* that hold a state together with its outputs, so that one matrix
product advances the state and refreshes the outputs (their fields: ``ftmas_env.engine.layout``):
    follower row (n + r + m + p):  [x_i, w_i, u_i, y_i]                 y_i = C x_i
    leader row (n + s + 2 + p + m q + 1):  [x_0, v, k, 1, y_0, Gamma0^T (row-major), t]
with k the step count (exact integer in float64) and t = k dt.
"""

from __future__ import annotations

import numpy as np

from ftmas_env.engine.layout import follower_row, leader_row
from ftmas_env.errors import OptionError
from ftmas_env.linalg import discretize, rowwise_matmul
from ftmas_env.systems import AgentModel, Leader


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
        self.u_scale = float(u_scale)
        self.n, self.r, self.s, self.m, self.p = n, r, s, m, p
        A0 = np.block([[agent.A, agent.B @ leader.input_matrix], [np.zeros((s, n)), leader.S]])
        self.A0d, _ = discretize(A0, np.zeros((n + s, 1)), dt)
        # Row fields and widths: ftmas_env.engine.layout.
        f, self.follower_width = follower_row(agent)
        ld, self.leader_width = leader_row(agent, leader)
        self.follower_fields, self.leader_fields = f, ld
        self.plant = agent
        #: the follower row map, transposed: (inputs, width), or (B, N, inputs, width) once ``heterogeneous``
        self.follower_map_T = self.follower_maps(agent.A, agent.B)
        # Leader row map: [x0, v, k, 1] (n+s+2) -> [x0', v', k+1, 1, y0', Gamma0^T', t'] (n+s+3+p+mq).
        n0 = ld["k"]
        G = leader.gamma_map.reshape(mq, s)
        M0 = np.zeros((self.leader_width, ld["y0"]))
        M0[:n0, :n0] = self.A0d
        M0[ld["k"], n0:] = [1.0, 1.0]
        M0[ld["one"], ld["one"]] = 1.0
        M0[ld["y0"]:ld["gamma"], :n0] = agent.C @ self.A0d[:n]
        M0[ld["gamma"]:ld["t"], :n0] = G @ self.A0d[n:]
        M0[ld["t"], n0:] = [self.dt, self.dt]
        self.leader_map_T = np.ascontiguousarray(M0.T)
        self.leader_outputs = (agent.C, G)

    def follower_maps(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """The transposed follower row maps [x, w, u] (n+r+m) -> [x', w', u, y'] (n+r+m+p) of followers with the
        models A (..., n, n), B (..., n, m) and the plant's F, Phi and C: (..., n+r+m, n+r+m+p), each the exact
        ZOH step of z_i = [x_i; w_i] with z_i' = [[A_i, F], [0, Phi]] z_i + [B_i; 0] u_i."""
        agent, f, n, r, m = self.plant, self.follower_fields, self.n, self.r, self.m
        lead = A.shape[:-2]
        Az = np.zeros((*lead, n + r, n + r))
        Az[..., :n, :n], Az[..., :n, n:], Az[..., n:, n:] = A, agent.F, agent.Phi
        Bz = np.zeros((*lead, n + r, m))
        Bz[..., :n, :] = B
        Ad, Bd = discretize(Az, Bz, self.dt)
        nz = f["u"]
        M = np.zeros((*lead, self.follower_width, f["y"]))
        M[..., :nz, :nz] = Ad
        M[..., :nz, nz:] = Bd * self.u_scale
        M[..., nz:f["y"], nz:] = np.eye(m)
        M[..., f["y"]:, :] = agent.C @ M[..., :n, :]
        return np.ascontiguousarray(np.swapaxes(M, -1, -2))

    def heterogeneous(self, batch: int, agents: int) -> None:
        """Give every follower of ``batch`` envs its own row map (``set_models``), the nominal one to begin with."""
        self._nominal_map_T = self.follower_map_T
        self.follower_map_T = np.ascontiguousarray(np.broadcast_to(self.follower_map_T, (
            batch, agents, *self.follower_map_T.shape)))
        #: the models (N, n, n), (N, n, m) last given to every env of a reset alike, and their maps (N, ...)
        self._shared_models = None

    def set_models(self, env_ids: np.ndarray, A: np.ndarray, B: np.ndarray) -> None:
        """The true models of the followers of envs ``env_ids`` (b,): A (b, N, n, n), B (b, N, n, m), discretized
        exactly (after ``heterogeneous``). A follower whose model is the plant's gets the nominal map, bit for bit;
        the others are discretized as a stack (``linalg.expm_stack``). Models given alike to every env of the reset
        (a given mismatch) are discretized once and kept for the next reset that gives them again."""
        alike = bool(len(env_ids)) and np.all(A == A[:1]) and np.all(B == B[:1])
        if alike and self._shared_models is not None:
            A0, B0, maps0 = self._shared_models
            if np.array_equal(A[0], A0) and np.array_equal(B[0], B0):
                self.follower_map_T[env_ids] = maps0
                return
        maps = np.empty((len(env_ids), *self.follower_map_T.shape[1:]))
        nominal = np.all(A == self.plant.A, axis=(-2, -1)) & np.all(B == self.plant.B, axis=(-2, -1))
        maps[nominal] = self._nominal_map_T
        maps[~nominal] = self.follower_maps(A[~nominal], B[~nominal])
        self.follower_map_T[env_ids] = maps
        if alike:
            self._shared_models = A[0].copy(), B[0].copy(), maps[0].copy()

    def step(self, rows: np.ndarray, leader_rows: np.ndarray) -> None:
        """Advance in place by dt, the inputs u held constant: rows (B, N, n+r+m+p), leader_rows (B, ...)."""
        rows[...] = rowwise_matmul(rows[..., : self.follower_fields["y"]], self.follower_map_T)  # shared or per row
        leader_rows[...] = rowwise_matmul(leader_rows[..., : self.leader_fields["y0"]], self.leader_map_T)

    def refresh_follower_outputs(self, rows: np.ndarray, which: np.ndarray | None = None) -> None:
        """Recompute y = C x of the follower rows (B, N, n+r+m+p) from their states: every row, or the rows
        where the mask ``which`` (B, N) is True."""
        y, C = self.follower_fields["y"], self.leader_outputs[0]
        if which is None:
            rows[..., y:] = rowwise_matmul(rows[..., : self.n], C.T)
        elif np.count_nonzero(which):
            rows[which, y:] = rowwise_matmul(rows[which, : self.n], C.T)

    def refresh_outputs(self, rows: np.ndarray, leader_rows: np.ndarray) -> None:
        """Recompute y, y_0, Gamma0^T and t from the states (after a reset writes the states)."""
        ld = self.leader_fields
        C, G = self.leader_outputs
        self.refresh_follower_outputs(rows)
        leader_rows[..., ld["one"]] = 1.0
        leader_rows[..., ld["y0"]:ld["gamma"]] = rowwise_matmul(leader_rows[..., : self.n], C.T)
        leader_rows[..., ld["gamma"]:ld["t"]] = rowwise_matmul(leader_rows[..., ld["v"]:ld["k"]], G.T)
        leader_rows[..., ld["t"]] = leader_rows[..., ld["k"]] * self.dt
