"""The exact ZOH engine against an independent ODE integration."""

import numpy as np
from scipy.integrate import solve_ivp

import ftmas_env
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.linalg import discretize


def test_discretize_scalar_closed_form():
    a, b, dt = -0.7, 2.0, 0.3
    Ad, Bd = discretize(np.array([[a]]), np.array([[b]]), dt)
    assert np.isclose(Ad[0, 0], np.exp(a * dt))
    assert np.isclose(Bd[0, 0], b * (np.exp(a * dt) - 1) / a)


def _simulate_ivp(sc, x0, x, w, U, dt):
    """Integrate followers and leader with solve_ivp under piecewise-constant inputs U (K, N, m)."""
    A, B, F, Phi = sc.agent.A, sc.agent.B, sc.agent.F, sc.agent.Phi
    ldr = sc.leader
    N, n, r = x.shape[0], x.shape[1], w.shape[1]

    def rhs(t, y, u):
        X = y[: N * n].reshape(N, n)
        Wd = y[N * n: N * (n + r)].reshape(N, r)
        x_0, v = y[N * (n + r): N * (n + r) + n], y[N * (n + r) + n:]
        dX = X @ A.T + u @ B.T + Wd @ F.T
        dW = Wd @ Phi.T
        dx0 = A @ x_0 + B @ (ldr.input_matrix @ v)
        return np.concatenate([dX.ravel(), dW.ravel(), dx0, ldr.S @ v])

    y = np.concatenate([x.ravel(), w.ravel(), x0, ldr.v0])
    for u in U:
        y = solve_ivp(rhs, (0, dt), y, args=(u,), rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1]
    return y[: N * n].reshape(N, n), y[N * (n + r): N * (n + r) + n]


def test_engine_matches_solve_ivp_under_piecewise_constant_input():
    for scenario_id, dt in (("paper-v0", 0.05), ("chain3-v0", 0.2)):
        sc = ftmas_env.get_scenario(scenario_id, dt=dt, horizon=10.0)
        core = BatchedFTMAS(sc, batch_size=1)
        rng = np.random.default_rng(7)
        core.reset(rng)
        x0, x, w = core.x0[0].copy(), core.x[0].copy(), core.w[0].copy()
        K = 40
        A_norm = rng.uniform(-1, 1, (K, 1, sc.n_agents, sc.action_dim))
        for a in A_norm:
            core.step(a)
        U = A_norm[..., : sc.agent.m][:, 0] * sc.u_max
        x_ref, x0_ref = _simulate_ivp(sc, x0, x, w, U, dt)
        assert np.allclose(core.x[0], x_ref, rtol=1e-8, atol=1e-8), scenario_id
        assert np.allclose(core.x0[0], x0_ref, rtol=1e-8, atol=1e-8), scenario_id


def test_exosystems_are_exact_over_long_horizons():
    sc = ftmas_env.get_scenario("paper-v0")
    core = BatchedFTMAS(sc, batch_size=2)
    core.reset(np.random.default_rng(0))
    zero = np.zeros((2, sc.n_agents, sc.action_dim))
    for _ in range(20_000):  # 20 s at dt = 1e-3
        core.step(zero)
    t = core.time[0]
    assert np.isclose(t, 20.0, atol=1e-9)
    assert np.allclose(core.w, [np.sin(t), np.cos(t)], atol=1e-9)  # w_i = [sin t, cos t]
    assert np.allclose(core.gamma()[:, 0], [np.sin(t), np.cos(t)], atol=1e-9)
    assert np.all(core.steps == 20_000)


def test_batch_rows_are_independent():
    sc = ftmas_env.get_scenario("chain3-v0")
    batched = BatchedFTMAS(sc, batch_size=3)
    batched.reset(np.random.default_rng(1))
    single = BatchedFTMAS(sc, batch_size=1)
    single.reset(np.random.default_rng(99), initial={"leader_state": batched.x0[1],
                                                      "follower_states": batched.x[1],
                                                      "disturbance_states": batched.w[1]})
    rng = np.random.default_rng(2)
    for _ in range(50):
        a = rng.uniform(-1, 1, (3, sc.n_agents, sc.action_dim))
        ob, rb, *_ = batched.step(a)
        os_, rs, *_ = single.step(a[1:2])
        assert np.allclose(ob[1], os_[0]) and np.allclose(rb[1], rs[0])
