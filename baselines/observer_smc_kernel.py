"""One step of the observer + SMC (``ObserverSMCPolicy.act``) for every agent of every env, as one compiled kernel.

Per agent it does what the numpy formulation of ``baselines.observer_smc`` did, operation for operation and
in the same order, so that the actions are the same bits: the row products are numpy's own BLAS calls
(``ftmas_env.engine.blas``), the dot products are ``np.vecdot``'s (0.0 + ddot), and every other operation is
the same IEEE operation on the same operands. The equations are in ``baselines.observer_smc``; the columns of
an agent's linear map ``lin`` are

  eps (n) | P1 eps (n) | G C eps (n) | sqrt(xi h / 2) C eps (p) | tau h B^T P1 eps (m) | K e (m) | L e (m) |
  dt L (A + B K) e (m) | (L B)^-1 L F w (m)

and its observation holds Gamma0(t) (m x q, row-major) at ``gamma0`` and its time at ``time_index``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ftmas_env.engine.blas import dot, row_times, strided_dot
from ftmas_env.engine.compiled import kernel


class Maps(NamedTuple):
    """The linear maps: per agent (``lin_map`` (B, N, obs_dim + n, cols), g_i and sum_j w_ij + g_i (B, N, 1)), and
    shared: ``eps_map`` (n, 2n + p + m) eps -> [P1 eps, G C eps, sqrt(xi h / 2) C eps, tau h B^T P1 eps],
    ``est_map`` (3n + m, n) [x^, Gamma0^T theta, m G C eps, sign(P1 eps)] -> x^ one observer step later."""

    lin_map: np.ndarray
    pinning: np.ndarray
    degree: np.ndarray
    eps_map: np.ndarray
    est_map: np.ndarray


class State(NamedTuple):
    """The policy's internal state, updated in place (shapes (B, N, .) as in ``ObserverSMCPolicy``)."""

    m_gain: np.ndarray
    theta: np.ndarray
    theta_frozen: np.ndarray
    integral: np.ndarray
    switched: np.ndarray
    switch_times: np.ndarray
    calm_since: np.ndarray
    s_at_switch: np.ndarray
    reach_times: np.ndarray


class Options(NamedTuple):
    """Sizes, offsets and the controller's options, scalars but ``theta0`` (q,)."""

    n: int
    m: int
    q: int
    p: int
    leader0: int  # offset of x_0 in an observation
    gamma0: int  # offset of Gamma0(t)
    time_index: int
    substeps: int
    known_input: bool
    theta0: np.ndarray  # theta0 when known_input (Corollary 1), else unused
    fixed_switch: bool  # switch at a given time (``switch_time``) rather than after a dwell
    switch_time: float
    switch_tol: float
    dwell: float  # the dwell minus 1e-12 s
    feedforward: bool  # before_switch == "feedforward"
    boundary_layer: float
    d2_const: float
    measured: bool  # d2 from the measured w_i (else from ``disturbance_bound``)
    disturbance_bound: float
    inv_u_max: float


@kernel
def act_kernel(obs, started, estimate, maps, state, options, update_switch, update_reach, actions, new_estimate):
    """obs (B, N, obs_dim) float64, started (B,) bool, estimate (B, N, n) x^ at the step's start; writes actions
    (B, N, m + k) and new_estimate (B, N, n), updates ``state`` in place. ``maps``, ``state``, ``options``: the
    fields of Maps, State, Options in order. ``update_switch`` / ``update_reach``: whether some agent has not
    switched / not reached s = 0 yet (as the numpy formulation, which skipped those updates otherwise)."""
    lin_map, pinning, degree, eps_map, est_map = maps
    m_gain, theta, theta_frozen, integral, switched, switch_times, calm_since, s_at_switch, reach_times = state
    (n, m, q, p, leader0, gamma0, time_index, substeps, known_input, theta0, fixed_switch, switch_time, switch_tol,
     dwell, feedforward, boundary_layer, d2_const, measured, disturbance_bound, inv_u_max) = options
    B, N, dim = obs.shape
    c4 = 3 * n + p + m  # the columns: see the module docstring
    c5, c6, c7 = c4 + m, c4 + 2 * m, c4 + 3 * m
    vec, lin = np.empty(dim + n), np.empty(lin_map.shape[-1])
    prod, z = np.empty(c4 - n), np.empty(3 * n + m)
    est, est_next, tmp = np.empty(n), np.empty(n), np.empty(n)
    u_hat, s, u = np.empty(m), np.empty(m), np.empty(m)
    for b in range(B):
        t = obs[b, 0, time_index]
        for i in range(N):
            o, xhat = obs[b, i], estimate[b, i]
            th = theta0 if known_input else theta[b, i]
            vec[:dim] = o
            vec[dim:] = xhat
            row_times(vec, lin_map[b, i], lin)
            if started[b]:  # no message has arrived yet: only the leader term of (13) counts
                for c in range(n):
                    tmp[c] = pinning[b, i, 0] * (xhat[c] - o[leader0 + c])
                lin[:n] = tmp
                row_times(tmp, eps_map, prod)
                lin[n:c4] = prod
            prod[:] = lin[n:c4]
            est[:] = xhat
            for sub in range(substeps):  # (11), (16), (17); neighbours' messages held over the control period
                for c in range(m):  # Gamma0^T theta_i
                    u_hat[c] = strided_dot(q, o, gamma0 + c * q, 1, th, 0, 1)
                if sub:
                    for c in range(n):
                        tmp[c] = lin[c] + degree[b, i, 0] * (est[c] - xhat[c])
                    row_times(tmp, eps_map, prod)
                z[:n] = est
                z[n:n + m] = u_hat
                for c in range(n):
                    z[n + m + c] = m_gain[b, i, 0] * prod[n + c]
                    z[2 * n + m + c] = np.sign(prod[c])
                row_times(z, est_map, est_next)
                est[:] = est_next
                m_gain[b, i, 0] += strided_dot(p, prod, 2 * n, 1, prod, 2 * n, 1)
                if not known_input:
                    for j in range(q):  # Gamma0 tau h B^T P1 eps
                        th[j] -= strided_dot(m, o, gamma0 + j, q, prod, 2 * n + p, 1)
            if update_switch:  # the switch to the sliding-mode law, with theta_i frozen and the integral reset
                if fixed_switch:
                    now = t >= switch_time
                else:
                    calm = np.sqrt(dot(lin[:n], lin[:n])) < switch_tol
                    calm_since[b, i] = min(calm_since[b, i], t) if calm else np.inf
                    now = calm and t - calm_since[b, i] >= dwell
                if now and not switched[b, i, 0]:
                    switched[b, i, 0] = True
                    switch_times[b, i] = t
                    theta_frozen[b, i] = th
                    integral[b, i] = 0.0
            for c in range(m):  # (35) with e = x - x^
                s[c] = lin[c5 + c] - integral[b, i, c]
            if update_reach and switched[b, i, 0]:  # s_i(T1), and the first time s_i changes sign after it
                if np.isnan(s_at_switch[b, i, 0]):
                    s_at_switch[b, i] = s
                if np.isinf(reach_times[b, i]):
                    for c in range(m):
                        if np.sign(s[c]) != np.sign(s_at_switch[b, i, c]):
                            reach_times[b, i] = t
                            break
            for c in range(m):
                integral[b, i, c] += lin[c6 + c] if switched[b, i, 0] else lin[c6 + c] * 0.0
            if not measured:  # (58)
                d2 = d2_const + disturbance_bound
            elif m == 1:
                d2 = d2_const + np.abs(lin[c7])
            else:
                d2 = d2_const + np.sqrt(strided_dot(m, lin, c7, 1, lin, c7, 1))
            for c in range(m):  # (57)
                if boundary_layer > 0:
                    v = s[c] / boundary_layer
                    sgn = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
                else:
                    sgn = np.sign(s[c])
                u[c] = strided_dot(q, o, gamma0 + c * q, 1, theta_frozen[b, i], 0, 1) + lin[c4 + c] - d2 * sgn
                if not switched[b, i, 0]:
                    u[c] = u_hat[c] + lin[c4 + c] if feedforward else 0.0
                actions[b, i, c] = u[c] * inv_u_max
            actions[b, i, m:m + n] = est
            actions[b, i, m + n:] = 0.0
            new_estimate[b, i] = est
