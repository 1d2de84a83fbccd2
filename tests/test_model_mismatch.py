"""The ``model_mismatch`` kind: heterogeneous followers, each discretized exactly with its own (A_i, B_i). An episode
against ``solve_ivp`` per follower, the draws within their bounds, an env alone as in a batch, zero mismatch
bit-identical to the nominal scenario, copies, and bad input."""

import pickle

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ftmas_env
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.errors import ScenarioError
from ftmas_env.systems import stabilizability_radius
from tests.batch_checks import assert_alone_as_in_a_batch

DRAWN = {"mode": "drawn", "dA_norm": 0.4, "db_max": 0.3}


def _mismatched(base="chain3-v0", params=DRAWN, **overrides):
    return ftmas_env.get_scenario(base, perturbations=[{"kind": "model_mismatch", "params": params}], **overrides)


def test_a_heterogeneous_episode_is_each_followers_exact_solution():
    """x_i(k dt) of the engine against solve_ivp of [x_i; w_i]' = [[A_i, F], [0, Phi]] [x_i; w_i] + [B_i; 0] u_i with
    each follower's drawn (A_i, B_i) and a held input."""
    sc = _mismatched()
    engine = BatchedFTMAS(sc, 2)
    engine.reset(np.random.default_rng(3))
    kind = engine.perturbations[0]
    z0 = np.concatenate([engine.x, engine.w], axis=-1).copy()
    actions = np.random.default_rng(4).uniform(-0.5, 0.5, (2, sc.n_agents, sc.action_dim))
    steps = 150
    xs = np.array([engine.step(actions) and engine.x.copy() for _ in range(steps)])
    a, n, r = sc.agent, sc.agent.n, sc.agent.r
    times = sc.dt * np.arange(1, steps + 1)
    for b in range(2):
        for i in range(sc.n_agents):
            A_i, B_i = kind.A[b, i], kind.B[b, i]
            assert not np.allclose(A_i, a.A) and not np.allclose(B_i, a.B)
            u = sc.u_max * np.clip(actions[b, i, : a.m], -1, 1)
            Az = np.block([[A_i, a.F], [np.zeros((r, n)), a.Phi]])
            force = np.concatenate([B_i @ u, np.zeros(r)])
            sol = solve_ivp(lambda t, z, Az=Az, force=force: Az @ z + force, (0, times[-1]), z0[b, i],
                            t_eval=times, rtol=1e-11, atol=1e-12, method="DOP853")
            assert np.allclose(xs[:, b, i], sol.y[:n].T, rtol=0, atol=1e-8)


def test_the_draws_lie_within_their_bounds_and_differ_per_env_and_follower():
    sc = _mismatched()
    engine = BatchedFTMAS(sc, 50)
    engine.reset(np.random.default_rng(0))
    kind = engine.perturbations[0]
    norms = np.linalg.norm(kind.A - sc.agent.A, ord=2, axis=(-2, -1))
    gains = kind.B[..., -1, 0] / sc.agent.B[-1, 0] - 1.0
    assert norms.max() <= DRAWN["dA_norm"] * (1 + 1e-12) and norms.max() > 0.9 * DRAWN["dA_norm"]
    assert np.abs(gains).max() <= DRAWN["db_max"] * (1 + 1e-12) and np.abs(gains).max() > 0.9 * DRAWN["db_max"]
    assert np.unique(norms).size == norms.size and np.unique(gains).size == gains.size
    assert np.allclose(kind.B, sc.agent.B * (1 + gains)[..., None, None], rtol=0, atol=1e-15)
    before = kind.A.copy()
    engine.reset(np.random.default_rng(1), env_ids=[7])
    assert not np.allclose(kind.A[7], before[7]) and np.array_equal(np.delete(kind.A, 7, 0), np.delete(before, 7, 0))


def test_an_env_is_the_same_alone_and_in_a_batch():
    alone, batch = assert_alone_as_in_a_batch(_mismatched())
    assert np.array_equal(alone.perturbations[0].A[0], batch.perturbations[0].A[21])


@pytest.mark.parametrize("base", ["paper-v0", "chain3-v0"])
@pytest.mark.parametrize("params", [{"mode": "drawn"}, {"mode": "given"}, {"mode": "given", "db": [0.0] * 6}],
                         ids=["drawn-zero", "given-default", "given-zero-list"])
def test_zero_mismatch_is_the_nominal_scenario_bit_for_bit(base, params):
    """Also against the nominal's fused step: the heterogeneous step walks the stages."""
    nominal = ftmas_env.get_scenario(base)
    if "db" in params:
        params = dict(params, db=[0.0] * nominal.n_agents)
    outputs = []
    for sc in (nominal, _mismatched(base, params)):
        engine = BatchedFTMAS(sc, 2)
        engine.reset(np.random.default_rng(5))
        rng = np.random.default_rng(1)
        run = []
        for _ in range(200):
            obs, reward, *_, info = engine.step(rng.uniform(-1, 1, (2, sc.n_agents, sc.action_dim)))
            run.append((obs, reward, info["error"]))
        outputs.append(run)
    assert all(np.array_equal(x, y) for mine, theirs in zip(*outputs) for x, y in zip(mine, theirs))


def test_given_models_are_each_followers_own():
    nominal = ftmas_env.get_scenario("chain3-v0")
    N = nominal.n_agents
    dA = [(0.01 * (i + 1) * np.eye(3)).tolist() for i in range(N)]
    db = [0.1 * i - 0.2 for i in range(N)]
    engine = BatchedFTMAS(_mismatched(params={"mode": "given", "dA": dA, "db": db}), 3)
    engine.reset(np.random.default_rng(0))
    kind = engine.perturbations[0]
    assert np.array_equal(kind.A[2], nominal.agent.A + np.array(dA))
    assert np.allclose(kind.B[1, :, -1, 0], 1.0 + np.array(db), rtol=0, atol=1e-15)
    same = BatchedFTMAS(_mismatched(params={"mode": "given", "dA": dA[0], "db": db[0]}), 1).perturbations[0]
    assert np.array_equal(same.given[0], np.broadcast_to(nominal.agent.A + np.array(dA[0]), (N, 3, 3)))


def test_given_models_are_discretized_once_and_a_drawn_mismatch_at_every_reset(monkeypatch):
    """A given mismatch's maps are kept from one reset to the next (the same bits as discretizing again); drawn models
    are discretized at each reset."""
    from ftmas_env.engine.simulator import LinearSimulator

    calls = []
    real = LinearSimulator.follower_maps
    monkeypatch.setattr(LinearSimulator, "follower_maps", lambda self, A, B: calls.append(len(A)) or real(self, A, B))
    given = _mismatched(params={"mode": "given", "dA": (0.02 * np.eye(3)).tolist(), "db": 0.1})
    engine = BatchedFTMAS(given, 3)
    calls.clear()  # the nominal map, when the engine is built
    engine.reset(np.random.default_rng(0))
    first = engine.sim.follower_map_T.copy()
    engine.reset(np.random.default_rng(1))
    engine.reset(np.random.default_rng(2), env_ids=[1])
    assert calls == [3 * given.n_agents] and np.array_equal(engine.sim.follower_map_T, first)
    fresh = BatchedFTMAS(given, 1)
    fresh.reset(np.random.default_rng(5))
    assert np.array_equal(fresh.sim.follower_map_T[0], first[1])
    drawn = BatchedFTMAS(_mismatched(), 2)
    calls.clear()
    drawn.reset(np.random.default_rng(0))
    drawn.reset(np.random.default_rng(1))
    assert calls == [2 * given.n_agents] * 2


def test_a_copy_of_a_heterogeneous_engine_steps_on_as_the_original():
    sc = _mismatched()
    engine = BatchedFTMAS(sc, 3)
    engine.reset(np.random.default_rng(0))
    act = np.full((3, sc.n_agents, sc.action_dim), 0.2)
    for _ in range(10):
        engine.step(act)
    copy = pickle.loads(pickle.dumps(engine))
    for _ in range(50):
        mine, theirs = engine.step(act), copy.step(act)
        assert np.array_equal(mine[0], theirs[0]) and np.array_equal(mine[1], theirs[1])


def test_the_stabilizability_radius_is_the_smallest_singular_value_over_the_right_half_plane():
    sc = ftmas_env.get_scenario("chain3-v0")
    A, B = sc.agent.A, sc.agent.B
    radius = stabilizability_radius(A, B)
    grid = [complex(x, y) for x in np.linspace(0, 3, 121) for y in np.linspace(0, 3, 121)]
    brute = min(np.linalg.svd(np.hstack([A - s * np.eye(3), B]), compute_uv=False)[-1] for s in grid)
    assert radius <= brute + 1e-12 and radius > brute - 1e-3
    assert stabilizability_radius(np.zeros((1, 1)), np.ones((1, 1))) == pytest.approx(1.0, abs=1e-9)


UNSTABILIZABLE = [[1.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]  # A + dA = diag-coupled: x_1' = x_1, no input


@pytest.mark.parametrize("params,match", [
    ({"mode": "drawn", "dA_norm": 0.75}, "stabilizability radius"),
    ({"mode": "drawn", "dA_norm": 0.71, "db_max": 0.5}, "stabilizability radius"),
    ({"mode": "given", "dA": []}, "3 x 3 matrix"),
    ({"mode": "given", "dA": (1e5 * np.eye(3)).tolist()}, "grows beyond float64"),
    ({"mode": "drawn", "db_max": 1.0}, "below 1"),
    ({"mode": "drawn", "dA_norm": -0.1}, "dA_norm"),
    ({"mode": "given", "db": -1.0}, "each must be > -1"),
    ({"mode": "given", "dA": UNSTABILIZABLE}, "follower 0 .* not stabilizable"),
    ({"mode": "given", "dA": [[0.0, 0.0], [0.0, 0.0]]}, "3 x 3 matrix"),
    ({"mode": "given", "dA": [[0.0, "1", 0.0], [0.0] * 3, [0.0] * 3]}, "3 x 3 matrix"),
    ({"mode": "given", "db": [0.1, 0.2]}, "list of N = 6"),
    ({"mode": "given", "db": True}, "a finite real number"),
    ({"mode": "given", "dA_norm": 0.1}, "dA_norm is a parameter of mode 'drawn'"),
    ({"mode": "sampled"}, "mode must be one of"),
])
def test_a_bad_mismatch_is_refused(params, match):
    with pytest.raises(ScenarioError, match=match):
        _mismatched(params=params)


def test_a_mismatch_with_a_gust_is_refused():
    with pytest.raises(ScenarioError, match="cannot be combined"):
        ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "model_mismatch", "params": DRAWN},
                                                           {"kind": "gust", "params": {"std": 0.1}}])


def test_the_exponential_of_a_stack_is_scipys_to_rounding_and_each_matrixs_own():
    from scipy.linalg import expm

    from ftmas_env.linalg import expm_stack

    rng = np.random.default_rng(0)
    for scale in (1e-3, 0.3, 3.0, 30.0):  # no squaring, then up to 7
        X = rng.standard_normal((64, 7, 7)) * scale
        want = expm(X)
        got = expm_stack(X)
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
        assert np.array_equal(expm_stack(X[9:10])[0], got[9])


def test_a_drawn_mismatch_up_to_the_radius_is_stabilizable_whatever_db_max_and_an_array_is_a_matrix():
    """B (1 + db_i) spans what B spans: only dA_norm is bounded by the stabilizability radius (0.707 for chain3)."""
    assert _mismatched(params={"mode": "drawn", "dA_norm": 0.7, "db_max": 0.9}).perturbations
    sc = _mismatched(params={"mode": "given", "dA": 0.01 * np.eye(3)})
    engine = BatchedFTMAS(sc, 1)
    engine.reset(np.random.default_rng(0))
    assert np.array_equal(engine.perturbations[0].A[0, 2], sc.agent.A + 0.01 * np.eye(3))
