"""The ``gust`` kind: an Ornstein-Uhlenbeck gust or band-limited noise through F, stepped exactly. Its step's mean
and covariance against the integrals they are, its samples against them, its statistics independent of dt, zero
gust bit-identical; band-limited gusts against their sinusoids and their variance."""

import numpy as np
import pytest
from scipy.integrate import quad_vec, solve_ivp
from scipy.linalg import expm

import ftmas_env
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.engine.perturbations.gust import gust_step
from ftmas_env.errors import ScenarioError
from tests.batch_checks import assert_alone_as_in_a_batch

TAU = 0.4
SIGMA = np.array([[0.25, 0.05], [0.05, 0.16]])


def _gusty(batch, dt=0.01, covariance=SIGMA, seed=0):
    spec = [{"kind": "gust", "params": {"covariance": covariance.tolist(), "time_constant_s": TAU}}]
    sc = ftmas_env.get_scenario("chain3-v0", dt=dt, perturbations=spec)
    engine = BatchedFTMAS(sc, batch)
    still = {"follower_states": np.zeros((sc.n_agents, 3)), "disturbance_states": np.zeros((sc.n_agents, 2))}
    engine.reset(np.random.default_rng(seed), initial=still)
    return sc, engine, engine.perturbations[0]


@pytest.mark.parametrize("dt", [0.01, 0.3])
def test_the_step_is_the_integral_of_the_joint_system(dt):
    """Gamma = int_0^dt e^{A (dt - s)} F e^{-s / tau} ds, a = e^{-dt / tau} I and Q = int_0^dt e^{M s} W e^{M^T s} ds,
    by quadrature."""
    a = ftmas_env.get_scenario("chain3-v0").agent
    n, r = a.F.shape
    Gamma, decay, Q = gust_step(a.A, a.F, SIGMA, TAU, dt)
    want = quad_vec(lambda s: expm(a.A * (dt - s)) @ a.F * np.exp(-s / TAU), 0.0, dt, epsabs=1e-14)[0]
    assert np.allclose(Gamma, want, rtol=0, atol=1e-12)
    assert np.allclose(decay, np.exp(-dt / TAU) * np.eye(r), rtol=0, atol=1e-14)
    M = np.block([[a.A, a.F], [np.zeros((r, n)), -np.eye(r) / TAU]])
    W = np.zeros((n + r, n + r))
    W[n:, n:] = 2 * SIGMA / TAU
    want_Q = quad_vec(lambda s: expm(M * s) @ W @ expm(M * s).T, 0.0, dt, epsabs=1e-14)[0]
    assert np.allclose(Q, want_Q, rtol=1e-10, atol=1e-14)
    assert np.allclose(Q[n:, n:], SIGMA * (1 - np.exp(-2 * dt / TAU)), rtol=1e-10)  # the OU variance


def test_one_step_samples_have_that_mean_and_covariance():
    """From x = 0, w = 0 and a fixed gust, the state after one step is the gust's effect d alone."""
    B = 6000
    sc, engine, gust = _gusty(B)
    g0 = np.array([0.3, -0.2])
    gust.g[...] = g0
    engine.step(np.zeros((B, sc.n_agents, sc.action_dim)))
    samples = np.concatenate([engine.x, gust.g], axis=-1).reshape(-1, 5)  # B N draws of [d, g(dt)]
    Gamma, decay, Q = gust_step(sc.agent.A, sc.agent.F, SIGMA, TAU, sc.dt)
    mean = np.r_[Gamma @ g0, decay @ g0]
    sd = np.sqrt(np.diag(Q))
    assert np.all(np.abs(samples.mean(axis=0) - mean) < 5 * sd / np.sqrt(len(samples)))
    cov = np.cov(samples.T)
    assert np.all(np.abs(cov - Q) < 5 * np.sqrt(np.outer(np.diag(Q), np.diag(Q)) * 2 / len(samples)))


@pytest.mark.parametrize("dt", [0.01, 0.05])
def test_the_statistics_do_not_depend_on_dt(dt):
    """The stationary covariance Sigma (from the first draw on) and the autocorrelation e^{-lag / tau} at lag 0.2 s."""
    B = 3000
    sc, engine, gust = _gusty(B, dt=dt)
    first = gust.g.reshape(-1, 2).copy()
    lag = int(round(0.2 / dt))
    for _ in range(lag):
        engine.step(np.zeros((B, sc.n_agents, sc.action_dim)))
    later = gust.g.reshape(-1, 2)
    count = len(first)
    assert np.allclose(np.cov(first.T), SIGMA, atol=5 * 0.25 * np.sqrt(2 / count))
    assert np.allclose(np.cov(later.T), SIGMA, atol=5 * 0.25 * np.sqrt(2 / count))
    corr = (first[:, 0] * later[:, 0]).mean() / SIGMA[0, 0]
    assert corr == pytest.approx(np.exp(-0.2 / TAU), abs=5 / np.sqrt(count))


def test_a_gust_is_the_same_alone_and_in_a_batch_and_zero_gust_changes_nothing():
    spec = [{"kind": "gust", "params": {"covariance": SIGMA.tolist(), "time_constant_s": TAU}}]
    assert_alone_as_in_a_batch(ftmas_env.get_scenario("chain3-v0", perturbations=spec), steps=30)
    a = np.random.default_rng(0).uniform(-0.5, 0.5, (2, 6, 4))
    zero = ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust", "params": {"std": 0.0}}])
    clean = ftmas_env.get_scenario("chain3-v0")
    engines = [BatchedFTMAS(s, 2) for s in (zero, clean)]
    for engine in engines:
        engine.reset(np.random.default_rng(1))
    assert engines[0]._fused is not None  # nothing to do at a step: the step stays one kernel
    for _ in range(30):
        got, want = (engine.step(a[:2]) for engine in engines)
        assert all(np.array_equal(g, w) for g, w in zip(got[:4], want[:4]))


@pytest.mark.parametrize("params, match", [
    ({"std": -0.1}, "gust.std must be"), ({"std": 0.1, "time_constant_s": 0.0}, "time_constant_s must be"),
    ({"covariance": [[1.0, 2.0], [2.0, 1.0]]}, "not positive semidefinite"),
    ({"covariance": [[1.0, 0.5], [0.0, 1.0]]}, "must be symmetric"),
    ({"covariance": [[1.0]]}, r"r x r = 2 x 2"), ({"covariance": [[1.0, 0.0], [0.0, "1"]]}, r"r x r = 2 x 2"),
    ({"covariance": [[True, 0.0], [0.0, 1.0]]}, r"r x r = 2 x 2"),
    ({"covariance": [[1.0, 0.0], [0.0, 1.0]], "std": 0.3}, "not both")])
def test_a_bad_gust_is_refused(params, match):
    with pytest.raises(ScenarioError, match=match):
        ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust", "params": params}])


BAND = {"mode": "band_limited", "std": 0.4, "band_hz": [0.2, 2.0], "components": 6}


def test_band_limited_gusts_are_the_sum_of_their_sinusoids_stepped_exactly():
    """x_i of the engine (zero actions, x and w starting at 0) against solve_ivp of x' = A x + F g_i(t) with
    g_i(t) = std sqrt(2 / K) sum_k sin(omega_k t + phi_k), the phases read from the episode's oscillator states."""
    sc = ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust", "params": BAND}])
    engine = BatchedFTMAS(sc, 1)
    still = {"follower_states": np.zeros((sc.n_agents, 3)), "disturbance_states": np.zeros((sc.n_agents, 2))}
    engine.reset(np.random.default_rng(2), initial=still)
    kind = engine.perturbations[0]
    phases = np.arctan2(kind.z[0, :, 0::2], kind.z[0, :, 1::2])  # (N, r K): [sin, cos] per (component, sinusoid)
    K, (low, high) = BAND["components"], BAND["band_hz"]
    omega = 2 * np.pi * (low + (np.arange(K) + 0.5) * (high - low) / K)
    a = np.zeros((1, sc.n_agents, sc.action_dim))
    steps = 300
    xs = np.array([engine.step(a) and engine.x[0].copy() for _ in range(steps)])
    A, F = sc.agent.A, sc.agent.F
    times = sc.dt * np.arange(1, steps + 1)
    for i in range(sc.n_agents):
        phi = phases[i].reshape(2, K)

        def gust(t, phi=phi):
            return BAND["std"] * np.sqrt(2 / K) * np.sin(omega * t + phi).sum(axis=1)

        sol = solve_ivp(lambda t, x, gust=gust: A @ x + F @ gust(t), (0, times[-1]), np.zeros(3), t_eval=times,
                        rtol=1e-11, atol=1e-13, method="DOP853")
        assert np.allclose(xs[:, i], sol.y.T, rtol=0, atol=1e-8)


def test_band_limited_gusts_have_the_variance_asked_for_and_zero_std_changes_nothing():
    sc = ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust", "params": BAND}])
    engine = BatchedFTMAS(sc, 500)
    engine.reset(np.random.default_rng(0))
    kind = engine.perturbations[0]
    K = BAND["components"]
    g = BAND["std"] * np.sqrt(2 / K) * kind.z[..., 0::2].reshape(500, sc.n_agents, 2, K).sum(axis=-1)
    assert np.var(g) == pytest.approx(BAND["std"] ** 2, rel=0.1)
    assert abs(np.mean(g)) < 0.05
    zero = ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust", "params": dict(BAND, std=0.0)}])
    assert BatchedFTMAS(zero, 1)._fused is not None


@pytest.mark.parametrize("params, match", [
    (dict(BAND, band_hz=[2.0, 1.0]), "low < high"), (dict(BAND, band_hz=[1.0]), r"\[low, high\]"),
    (dict(BAND, components=0), "components"), (dict(BAND, components=10**7), "more than 256"),
    (dict(BAND, band_hz=[0.0, 1e300]), "Nyquist"), (dict(BAND, std=1e200), "beyond float64"),
    ({"std": 1e200}, "beyond float64"),
    (dict(BAND, covariance=[[1.0, 0.0], [0.0, 1.0]]), "of mode 'ou'"),
    (dict(BAND, time_constant_s=0.5), "of mode 'ou'"), ({"std": 0.1, "band_hz": [0.1, 1.0]}, "of mode 'band_limited'"),
    (dict(BAND, mode="pink"), "gust.mode must be one of")])
def test_a_bad_band_limited_gust_is_refused(params, match):
    with pytest.raises(ScenarioError, match=match):
        ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust", "params": params}])
