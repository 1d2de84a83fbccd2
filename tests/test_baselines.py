"""The paper's observer + SMC and the reference policies through the common Policy protocol."""

import numpy as np
import pytest
from scipy.linalg import expm

import ftmas_env
from baselines import POLICIES, ObserverSMCPolicy, OraclePolicy, StaticConsensusPolicy, make_policy
from ftmas_env.design import design_for
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.metrics import TAIL_FRACTION
from ftmas_env.policy import Policy, rollout

from .conftest import SMALL_OVERRIDES

SEEDS = [0, 1, 2]


@pytest.mark.parametrize("scenario_id", ftmas_env.list_scenarios())
@pytest.mark.parametrize("name", sorted(POLICIES))
def test_every_policy_runs_on_every_scenario(scenario_id, name):
    sc = ftmas_env.get_scenario(scenario_id, **SMALL_OVERRIDES.get(scenario_id, {}))
    pol = make_policy(name, sc)
    assert isinstance(pol, Policy)
    res = rollout(sc, pol, seeds=[0, 1], n_steps=30)
    assert len(res.metrics) == 2 and all(np.isfinite(m["return"]) for m in res.metrics)


@pytest.mark.parametrize("scenario_id", ["paper-v0", "paper-distributed-v0"])
def test_observer_settles_within_the_T1_bound(scenario_id):
    sc = ftmas_env.get_scenario(scenario_id, horizon=3.0)
    pol = ObserverSMCPolicy(sc)
    res = rollout(sc, pol, seeds=SEEDS, record_every=100)
    bound = design_for(sc).T1_bound
    for m in res.metrics:
        assert m["observer_settling_time"] <= bound
    assert np.all(pol.switch_times <= bound)


def test_matched_disturbance_is_tracked_in_finite_time():
    sc = ftmas_env.get_scenario("paper-matched-v0", horizon=10.0)
    res = rollout(sc, ObserverSMCPolicy(sc), seeds=SEEDS, record_every=100)
    for m in res.metrics:
        assert m["settling_time"] < 5.0 and m["ftb_satisfied"]


def test_unmatched_disturbance_keeps_the_x2_error_near_its_floor():
    sc = ftmas_env.get_scenario("paper-v0", horizon=20.0)
    res = rollout(sc, ObserverSMCPolicy(sc), seeds=[0], record_every=10)
    tail = res.times >= 16.0
    err = np.abs(res.x[tail] - res.x0[tail][:, :, None, :]).max(axis=(0, 1, 2))
    assert 0.4 < err[1] < 0.6 and err[0] < 0.1  # x2 unmatched: 1.1 / sqrt(5) ~ 0.49
    assert res.metrics[0]["settling_time"] == np.inf and res.metrics[0]["ftb_satisfied"]


def test_adaptive_gain_succeeds_where_a_static_gain_without_the_spectrum_fails():
    """chain3-v0: open-loop unstable, a path with one pinned follower, lambda_min(H) ~ 0.06."""
    sc = ftmas_env.get_scenario("chain3-v0")
    adaptive = rollout(sc, ObserverSMCPolicy(sc), seeds=SEEDS, record_every=1000)
    naive = rollout(sc, StaticConsensusPolicy(sc, coupling=1.0), seeds=SEEDS, record_every=1000)
    informed = StaticConsensusPolicy(sc)  # c from the global spectrum
    assert informed.coupling > 100
    informed_run = rollout(sc, informed, seeds=SEEDS, record_every=1000)
    assert all(m["ftb_satisfied"] for m in adaptive.metrics)
    assert not any(m["ftb_satisfied"] for m in naive.metrics)
    assert all(m["ftb_satisfied"] for m in informed_run.metrics)


@pytest.mark.parametrize("name", ["observer-smc", "static-consensus", "zero", "random"])
def test_actions_depend_only_on_the_agents_own_observation(name):
    sc = ftmas_env.get_scenario("paper-distributed-v0")
    core = BatchedFTMAS(sc, batch_size=2)
    core.reset(np.random.default_rng(0))
    a, b = make_policy(name, sc), make_policy(name, sc)
    a.reset([5, 6])
    b.reset([5, 6])
    obs = core.observe()
    rng = np.random.default_rng(1)
    for k in range(20):
        other = obs.copy()
        other[:, 1:] += rng.standard_normal(other[:, 1:].shape)  # everyone but follower 0
        start = np.full(2, k == 0)
        act_a, act_b = a.act(obs, start), b.act(other, start)
        assert np.array_equal(act_a[:, 0], act_b[:, 0])
        obs, *_ = core.step(act_a)


def _direct_optimum(sc, zeta0, K_samples=4000):
    """Least squares over U of the tail mean of e^T R e, e from a time-domain simulation (no Sylvester)."""
    a, ldr = sc.agent, sc.leader
    S_z = np.block([[ldr.S, np.zeros((ldr.s, a.r))], [np.zeros((a.r, ldr.s)), a.Phi]])
    d = S_z.shape[0]
    E = np.hstack([-a.B @ ldr.input_matrix, a.F])
    T, t0 = sc.horizon, (1 - TAIL_FRACTION) * sc.horizon
    dt = T / K_samples

    def response(U):  # e' = A e + (B U + E) zeta, e(0) = 0, exact over each step
        Mz = np.block([[a.A, a.B @ U + E], [np.zeros((d, a.n)), S_z]])
        step = expm(Mz * dt)
        z = np.r_[np.zeros(a.n), zeta0]
        out = []
        for k in range(K_samples):
            z = step @ z
            if (k + 1) * dt >= t0:
                out.append(z[: a.n].copy())
        return np.array(out)

    base = response(np.zeros((a.m, d)))
    cols = [response(np.eye(a.m * d)[k].reshape(a.m, d)) - base for k in range(a.m * d)]
    Amat = np.stack([c.ravel() for c in cols], axis=1)
    u, *_ = np.linalg.lstsq(Amat, -base.ravel(), rcond=None)
    resid = base.ravel() + Amat @ u
    return float(np.sqrt(resid @ resid / (len(base))))


@pytest.mark.slow
@pytest.mark.parametrize("scenario_id, overrides", [("paper-v0", {"horizon": 40.0}),
                                                     ("paper-distributed-v0", {"horizon": 40.0}),
                                                     ("paper-matched-v0", {"horizon": 40.0}),
                                                     ("paper-rl-v0", {})])
def test_oracle_is_the_ceiling(scenario_id, overrides):
    sc = ftmas_env.get_scenario(scenario_id, **overrides)
    oracle = OraclePolicy(sc)
    best = rollout(sc, oracle, seeds=[0], record_every=1000).metrics[0]["tail_rms"]
    # the realized tail RMS is the least-squares optimum, computed independently in the time domain
    direct = _direct_optimum(sc, np.r_[sc.leader.v0, sc.init.w0])
    assert best == pytest.approx(direct, rel=0.02, abs=1e-3)
    for name in ("observer-smc", "static-consensus", "zero", "random"):
        other = rollout(sc, make_policy(name, sc), seeds=[0], record_every=1000).metrics[0]["tail_rms"]
        # the oracle acts through the same zero-order hold; 0.1 % covers the discretization of its optimum
        assert best <= other * 1.001 + 1e-6, name


@pytest.mark.parametrize("kwargs, match", [
    (dict(d1=-1.0), "d1"), (dict(eta=0.0), "eta"), (dict(xhat_init="ones"), "xhat_init"),
    (dict(switch="sometimes"), "switch"), (dict(gains="mine"), "gains"), (dict(before_switch="x"), "before_switch"),
    (dict(xi=np.nan), "xi"),
])
def test_bad_parameters_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ObserverSMCPolicy("paper-v0", **kwargs)


def test_information_model_requirements():
    with pytest.raises(ValueError, match="message_size"):
        ObserverSMCPolicy(ftmas_env.get_scenario("paper-v0", message_size=0))
    blind = ftmas_env.get_scenario("paper-v0", measure_disturbance=False)
    with pytest.raises(ValueError, match="disturbance_bound must be a finite number >= 0"):
        ObserverSMCPolicy(blind, disturbance_bound=-0.1)
    assert ObserverSMCPolicy(blind, disturbance_bound=0.2).params["disturbance_bound"] == 0.2
    with pytest.raises(ValueError, match="paper scenarios"):
        ObserverSMCPolicy("chain3-v0", gains="paper")
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("pid", "paper-v0")
    with pytest.raises(ValueError, match="global state"):
        OraclePolicy("paper-v0").act(np.zeros((1, 4, 30)), np.ones(1, bool))
    with pytest.raises(ValueError, match="fixed by the static protocol"):
        StaticConsensusPolicy("paper-v0", d1=3.0)


def test_paper_printed_gains_and_options_run():
    sc = ftmas_env.get_scenario("paper-v0", horizon=2.0)
    for kw in (dict(gains="paper"), dict(gains="paper-symmetrized"), dict(boundary_layer=0.05),
               dict(known_input=True), dict(switch="bound"), dict(switch=0.5, before_switch="feedforward")):
        m = rollout(sc, ObserverSMCPolicy(sc, **kw), seeds=[0], record_every=100).metrics[0]
        assert m["ftb_satisfied"], kw
    smooth = rollout(sc, ObserverSMCPolicy(sc, boundary_layer=0.05), seeds=[0], record_every=100).metrics[0]
    sharp = rollout(sc, ObserverSMCPolicy(sc), seeds=[0], record_every=100).metrics[0]
    assert smooth["chattering"] < 0.5 * sharp["chattering"]  # the observer sign term still chatters through e


@pytest.mark.parametrize("ahead_bytes", [1, 8 * 3 * 4 * 5, 2**22])
def test_random_draws_ahead_what_it_would_draw_step_by_step(monkeypatch, ahead_bytes):
    """The action of env b at step t is the t-th draw U(-scale, scale)^(N, m) of policy_rng(seeds[b]), whatever
    the size of the blocks it draws ahead (across their boundaries too)."""
    import baselines.simple
    from ftmas_env.seeding import policy_rng

    monkeypatch.setattr(baselines.simple, "DRAW_AHEAD_BYTES", ahead_bytes)
    sc = ftmas_env.get_scenario("paper-rl-v0")
    policy = make_policy("random", sc, scale=0.5)
    seeds = [3, 20100, 7]
    policy.reset(seeds)
    obs = np.zeros((3, sc.n_agents, 1))
    streams = [policy_rng(s) for s in seeds]
    for _ in range(12):
        a = policy.act(obs, np.zeros(3, dtype=bool))
        want = np.stack([rng.uniform(-0.5, 0.5, (sc.n_agents, sc.agent.m)) for rng in streams])
        assert np.array_equal(a[..., : sc.agent.m], want) and not a[..., sc.agent.m:].any()


@pytest.mark.parametrize("scenario_id", ["paper-unmeasured-v0", "chain3-unmeasured-v0"])
def test_without_a_measured_disturbance_the_smc_takes_the_bound_of_the_nominal_exosystem(scenario_id):
    """The bound is max ||(L B)^-1 L F e^{Phi t_k} w(0)|| over the engine's steps and the corners of the initial box,
    computed here with the matrix exponential at every step."""
    from scipy.linalg import expm

    sc = ftmas_env.get_scenario(scenario_id)
    policy = ObserverSMCPolicy(sc)
    a, init = sc.agent, sc.init
    M = np.linalg.solve(policy.L @ a.B, policy.L @ a.F)
    corners = [np.asarray(init.w0) + init.w_spread * (2 * np.array(s) - 1) for s in np.ndindex(*(2,) * a.r)]
    want = max(np.linalg.norm(M @ expm(a.Phi * k * sc.dt) @ w) for k in range(sc.n_steps + 1) for w in corners)
    assert policy.params["disturbance_bound"] == pytest.approx(want, rel=1e-9)
    assert "disturbance" not in policy.layout.slices
