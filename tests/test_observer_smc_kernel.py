"""The compiled observer + SMC step against its numpy formulation, and the BLAS calls the kernels share."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import ftmas_env
from baselines.observer_smc import ObserverSMCPolicy
from baselines.static_consensus import StaticConsensusPolicy
from ftmas_env.engine.blas import NUMPY_BLAS, dot, row_times, strided_dot
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.linalg import rowwise_matmul
from ftmas_env.seeding import episode_rng
from tests.observer_smc_numpy import NumpyObserverSMC


class NumpyStatic(StaticConsensusPolicy, NumpyObserverSMC):
    """Static consensus with the numpy step."""


STATE = ("estimate", "m_gain", "theta", "theta_frozen", "integral", "switched", "switch_times", "calm_since",
         "s_at_switch", "reach_times")
CASES = [  # scenario, static consensus?, options, batch, steps
    ("paper-v0", False, {}, 3, 600),
    ("paper-v0", True, {}, 2, 300),
    ("paper-v0", False, {"switch": "bound"}, 2, 400),
    ("paper-v0", False, {"switch": 0.05, "before_switch": "feedforward", "boundary_layer": 0.05}, 2, 300),
    ("paper-v0", False, {"known_input": True, "xhat_init": "zeros", "gains": "paper"}, 2, 300),
    ("paper-v0", False, {"disturbance_bound": 0.7}, 2, 200),
    ("paper-switching-v0", False, {}, 3, 300),
    ("paper-delay-v0", False, {}, 2, 200),
    ("chain3-v0", False, {}, 4, 600),
    ("chain3-v0", True, {}, 3, 300),
    ("chain4-v0", False, {"observer_dt": 0.01}, 2, 300),
    ("chain3-delay-v0", False, {}, 2, 200),
]


@pytest.mark.parametrize("name, static, options, batch, steps", CASES)
def test_the_kernel_gives_the_numpy_formulation_bit_for_bit(name, static, options, batch, steps):
    """Actions at every step and the whole internal state at the end, with a restart of env 0 half-way through
    and float32 observations on that step."""
    sc = ftmas_env.get_scenario(name)
    kernel = (StaticConsensusPolicy if static else ObserverSMCPolicy)(sc, **options)
    reference = (NumpyStatic if static else NumpyObserverSMC)(sc, **options)
    seeds = list(range(50, 50 + batch))
    engine = BatchedFTMAS(sc, batch)
    for b, seed in enumerate(seeds):
        engine.reset(episode_rng(seed), env_ids=[b])
    kernel.reset(seeds)
    reference.reset(seeds)
    obs, start = engine.observe(), np.ones(batch, dtype=bool)
    for step in range(steps):
        if step == steps // 2:
            engine.reset(episode_rng(99), env_ids=[0])
            obs, start = engine.observe().astype(np.float32), np.eye(batch, dtype=bool)[0]
        got, want = kernel.act(obs, start), reference.act(obs, start)
        assert np.array_equal(got, want), (name, step)
        obs, start = engine.step(got)[0], np.zeros(batch, dtype=bool)
    for attr in STATE:
        assert np.array_equal(getattr(kernel, attr), getattr(reference, attr), equal_nan=True), attr
    assert kernel._all_switched == reference._all_switched and kernel._all_reached == reference._all_reached


def test_the_kernels_call_numpys_own_blas():
    """numpy's wheels have it; without it the kernels' last bits could differ from numpy's (blas docstring)."""
    assert NUMPY_BLAS


@numba.njit
def _rows(S, M, out):
    for r in range(S.shape[0]):
        row_times(S[r], M, out[r])


@numba.njit
def _dots(X, Y, out):
    for r in range(X.shape[0]):
        out[r] = dot(X[r], Y[r])


@numba.njit
def _column_dots(G, P, m, q, out):
    for r in range(G.shape[0]):
        for j in range(q):
            out[r, j] = strided_dot(m, G[r], j, q, P[r], 0, 1)


@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("shape", [(7, 11), (39, 15), (3, 13), (13, 4), (1, 5), (5, 1), (1, 1)])
def test_a_row_product_is_numpys_bit_for_bit(shape, order):
    rng = np.random.default_rng(sum(shape))
    M = np.asarray(rng.standard_normal(shape) * 10 ** rng.uniform(-4, 4, shape), order=order)
    S = rng.standard_normal((64, shape[0])) * 10 ** rng.uniform(-4, 4, (64, shape[0]))
    out = np.empty((64, shape[1]))
    _rows(S, M, out)
    assert np.array_equal(out, rowwise_matmul(S, M))


@pytest.mark.parametrize("m, q", [(1, 1), (1, 2), (2, 2), (3, 5), (4, 3)])
def test_dot_products_are_vecdots_bit_for_bit(m, q):
    rng = np.random.default_rng(10 * m + q)
    G = rng.standard_normal((64, m * q)) * 10 ** rng.uniform(-4, 4, (64, m * q))
    P = rng.standard_normal((64, m))
    out = np.empty((64, q))
    _column_dots(G, P, m, q, out)
    assert np.array_equal(out, np.vecdot(G.reshape(64, m, q), P[:, :, None], axis=-2))
    X, Y = G, G[::-1].copy()
    flat = np.empty(64)
    _dots(X, Y, flat)
    assert np.array_equal(flat, np.vecdot(X, Y))


@pytest.mark.parametrize("obs_shape, start, match", [((4, 30), np.ones(4, bool), "observations must have shape"),
                                                     ((4, 4, 29), np.ones(4, bool), "observations must have shape"),
                                                     ((4, 4, 30), True, "one entry per env"),
                                                     ((4, 4, 30), [1, 1], "one entry per env")])
def test_act_refuses_observations_and_starts_of_the_wrong_shape(obs_shape, start, match):
    from ftmas_env.errors import OptionError

    policy = ObserverSMCPolicy(ftmas_env.get_scenario("paper-rl-v0"))
    policy.reset([0, 1, 2, 3])
    with pytest.raises(OptionError, match=match):
        policy.act(np.zeros(obs_shape), start)
