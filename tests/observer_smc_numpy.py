"""The observer + SMC's step written with numpy array operations: the reference that the compiled kernel
(``baselines.observer_smc_kernel``) must reproduce bit for bit (``tests/test_observer_smc_kernel.py``).

It is the formulation the policy used before the kernel, over the same maps and state: every agent and env
at once, one numpy call per operation."""

from __future__ import annotations

import numpy as np

from baselines.observer_smc import ObserverSMCPolicy
from baselines.observer_smc_kernel import Options
from ftmas_env.linalg import rowwise_matmul


class NumpyObserverSMC(ObserverSMCPolicy):
    """ObserverSMCPolicy whose ``act`` is the numpy formulation."""

    def act(self, obs, episode_start, state=None):
        B, N = obs.shape[:2]
        if self._batch != (B, N):
            self._allocate(B, N)
        self._refresh_maps(obs)
        p, sl, opt = self.params, self.layout.slices, Options(*self._options)
        n, m, dim = self.n, self.m, self.layout.dim
        c = [int(v) for v in np.cumsum([n, n, n, opt.p, m, m, m, m])]
        started = np.asarray(episode_start, dtype=bool).reshape(B)
        any_started = np.count_nonzero(started)
        if any_started:
            self._start(np.flatnonzero(started))
        t = obs[:, :1, sl["time"]]
        xhat = self.estimate
        vec = np.zeros((B, N, 1, dim + n))
        vec[:, :, 0, :dim] = obs
        vec[:, :, 0, dim:] = xhat
        lin = (vec @ self._lin_map)[:, :, 0]
        if any_started:
            eps0 = self._g * (xhat - obs[..., sl["leader"]])
            lin = lin.copy()
            at_start = np.concatenate([eps0, rowwise_matmul(eps0, self._eps_map)], axis=-1)
            lin[..., : c[4]] = np.where(started[:, None, None], at_start, lin[..., : c[4]])
        gamma = obs[..., sl["gamma"]].reshape(B, N, m, self.q)
        theta = self.theta if not opt.known_input else np.broadcast_to(opt.theta0, self.theta.shape)
        u_hat = np.vecdot(gamma, theta[..., None, :])
        prod = lin[..., c[0]:c[4]]
        for sub in range(self.substeps):
            if sub:
                u_hat = np.vecdot(gamma, theta[..., None, :])
                prod = rowwise_matmul(lin[..., : c[0]] + self._deg * (self.estimate - xhat), self._eps_map)
            z = np.concatenate([self.estimate, u_hat, self.m_gain * prod[..., n:2 * n], np.sign(prod[..., :n])],
                               axis=-1)
            self.estimate = rowwise_matmul(z, self._est_map)
            Ce = prod[..., 2 * n:c[3] - c[0]]
            self.m_gain += np.vecdot(Ce, Ce)[..., None]
            if not opt.known_input:
                self.theta -= np.vecdot(gamma, prod[..., c[3] - c[0]:, None], axis=-2)
        if not self._all_switched:
            self._switch(t[:, :, 0], lin[..., : c[0]], theta)
        s = lin[..., c[5]:c[6]] - self.integral
        if not self._all_reached:
            self._track_reaching(t[:, :, 0], s)
        LAe = lin[..., c[6]:c[7]]
        self.integral += LAe if self._all_switched else LAe * self.switched
        if p["disturbance_bound"] is None:
            d = lin[..., c[7]:]
            d2 = opt.d2_const + (np.abs(d) if m == 1 else np.sqrt(np.vecdot(d, d))[..., None])
        else:
            d2 = opt.d2_const + p["disturbance_bound"]
        phi = p["boundary_layer"]
        sgn = np.clip(s / phi, -1.0, 1.0) if phi > 0 else np.sign(s)
        Ke = lin[..., c[4]:c[5]]
        u = np.vecdot(gamma, self.theta_frozen[..., None, :]) + Ke - d2 * sgn
        if not self._all_switched:
            u_pre = u_hat + Ke if p["before_switch"] == "feedforward" else 0.0
            u = np.where(self.switched, u, u_pre)
        parts = [u * opt.inv_u_max, self.estimate]
        if self._k > n:
            parts.append(np.zeros((B, N, self._k - n)))
        return np.concatenate(parts, axis=-1)

    def _track_reaching(self, t, s):
        just = self.switched[..., 0] & np.isnan(self.s_at_switch[..., 0])
        if np.count_nonzero(just):
            self.s_at_switch[just] = s[just]
        crossed = (self.switched[..., 0] & np.isinf(self.reach_times)
                   & np.any(np.sign(s) != np.sign(self.s_at_switch), axis=-1))
        if np.count_nonzero(crossed):
            self.reach_times[crossed] = np.broadcast_to(t, crossed.shape)[crossed]
            self._all_reached = bool(np.isfinite(self.reach_times).all())

    def _switch(self, t, eps, theta):
        fixed = self.switch_time_fixed
        if fixed is not None:
            now = np.broadcast_to(t >= fixed, self.switch_times.shape)
        else:
            calm = np.sqrt(np.vecdot(eps, eps)) < self.params["switch_tol"]
            self.calm_since = np.where(calm, np.minimum(self.calm_since, t), np.inf)
            now = calm & (t - self.calm_since >= self.params["dwell"] - 1e-12)
        new = now & ~self.switched[..., 0]
        if np.count_nonzero(new):
            self.switched[..., 0] |= new
            self.switch_times[new] = np.broadcast_to(t, new.shape)[new]
            self.theta_frozen[new] = theta[new]
            self.integral[new] = 0.0
            self._all_switched = bool(self.switched.all())
