"""Actuator faults (``actuator_fault``, action stage): onset at the right step, each mode against its formula,
per-episode magnitudes from the episode's stream only, and every bad parameter refused by name."""

import numpy as np
import pytest

import ftmas_env
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.errors import ScenarioError


def _engine(params: dict, batch: int = 2, scenario: str = "chain3-v0", seed: int = 0):
    sc = ftmas_env.get_scenario(scenario, perturbations=[{"kind": "actuator_fault", "params": params}])
    engine = BatchedFTMAS(sc, batch)
    engine.reset(np.random.default_rng(seed))
    return sc, engine


def _applied(engine, commanded: np.ndarray, steps: int) -> np.ndarray:
    """The applied u / u_max (steps, B, N, m) under the same commanded actions every step (the info's
    ``control`` is u_max times it)."""
    out = []
    for _ in range(steps):
        info = engine.step(commanded)[4]
        assert np.array_equal(info["u"], engine.u_normalized * engine.scenario.u_max)
        out.append(engine.u_normalized.copy())
    return np.array(out)


def _commanded(sc, batch: int, value: float = 0.6) -> np.ndarray:
    a = np.zeros((batch, sc.n_agents, sc.action_dim))
    a[..., : sc.agent.m] = value * (1 + np.arange(sc.n_agents))[None, :, None] / sc.n_agents
    return a


@pytest.mark.parametrize("onset_s, first", [(0.0, 0), (0.05, 5), (0.049999999999, 5), (0.0500001, 6), (0.123, 13)])
def test_the_fault_acts_from_the_first_step_at_or_after_its_onset(onset_s, first):
    sc, engine = _engine({"agents": [1, 3], "onset_s": onset_s, "rho": 0.25})
    a = _commanded(sc, 2)
    u = _applied(engine, a, 20)
    sat = np.clip(a[..., : sc.agent.m], -1, 1)
    faulty = np.zeros(sc.n_agents, dtype=bool)
    faulty[[1, 3]] = True
    assert np.array_equal(u[:first], np.broadcast_to(sat, u[:first].shape))
    assert np.array_equal(u[first:, :, ~faulty], np.broadcast_to(sat[:, ~faulty], u[first:, :, ~faulty].shape))
    assert np.array_equal(u[first:, :, faulty], np.broadcast_to(0.25 * sat[:, faulty], u[first:, :, faulty].shape))


def test_bias_is_saturated_again_and_a_stuck_actuator_ignores_the_policy():
    sc, biased = _engine({"mode": "bias", "bias": 0.5})
    a = _commanded(sc, 2, value=1.5)  # beyond the saturation for most agents
    u = _applied(biased, a, 3)
    assert np.array_equal(u, np.broadcast_to(np.clip(np.clip(a[..., :1], -1, 1) + 0.5, -1, 1), u.shape))
    _, stuck = _engine({"mode": "stuck", "agents": [0], "stuck_at": [-0.3]})
    rng = np.random.default_rng(1)
    for _ in range(5):
        a = rng.uniform(-2, 2, (2, sc.n_agents, sc.action_dim))
        u = _applied(stuck, a, 1)[0]
        assert np.all(u[:, 0] == -0.3) and np.array_equal(u[:, 1:], np.clip(a[:, 1:, :1], -1, 1))


def test_a_loss_of_effectiveness_is_the_nominal_plant_with_the_input_scaled():
    """Every follower at rho = 0.5 from t = 0 moves as the nominal plant given half the (unsaturated) input."""
    sc, faulty = _engine({"rho": 0.5}, batch=1)
    nominal = BatchedFTMAS(ftmas_env.get_scenario("chain3-v0"), 1)
    nominal.reset(np.random.default_rng(0))
    a = _commanded(sc, 1, value=0.8)
    half = a.copy()
    half[..., : sc.agent.m] *= 0.5
    for _ in range(200):
        faulty.step(a)
        nominal.step(half)
    assert np.allclose(faulty.x, nominal.x, rtol=1e-12, atol=1e-12) and np.allclose(faulty.x0, nominal.x0)


def test_drawn_magnitudes_depend_on_the_episode_seed_only():
    params = {"agents": [0, 2, 4], "rho": {"uniform": [0.3, 0.7]}}
    sc = ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "actuator_fault", "params": params}])
    batch = BatchedFTMAS(sc, 3)
    for b, seed in enumerate((11, 12, 13)):
        batch.reset(ftmas_env.seeding.episode_rng(seed), env_ids=[b])
    alone = BatchedFTMAS(sc, 1)
    alone.reset(ftmas_env.seeding.episode_rng(12))
    drawn = batch.perturbations[0].magnitude
    assert np.array_equal(alone.perturbations[0].magnitude[0], drawn[1])
    assert np.all((0.3 <= drawn) & (drawn <= 0.7)) and len(np.unique(drawn)) == drawn.size


@pytest.mark.parametrize("params, message", [
    ({"rho": 0.0}, r"rho = 0 must lie in \(0, 1\]"),
    ({"rho": 1.5}, r"rho = 1.5 must lie in \(0, 1\]"),
    ({"rho": {"uniform": [0.8, 0.2]}}, "low > high"),
    ({"rho": {"uniform": [0.2]}}, r"must be \[low, high\]"),
    ({"rho": {"normal": [0.2, 0.1]}}, "uniform"),
    ({"rho": [0.5, float("nan")]}, "finite"),
    ({"rho": []}, "empty list"),
    ({"agents": [0, 1], "rho": [0.5, 0.5, 0.5]}, "3 numbers for 2 faulty followers"),
    ({"agents": [0, 6]}, r"agents \[6\] are not followers"),
    ({"agents": [1, 1]}, "twice"),
    ({"agents": []}, "non-empty list"),
    ({"agents": [0.5]}, r"agents\[0\]"),
    ({"mode": "stuck", "stuck_at": 2.0}, r"stuck_at = 2 must lie in \[-1, 1\]"),
    ({"mode": "bias", "rho": 0.5}, "rho is a parameter of mode 'loss_of_effectiveness'"),
    ({"mode": "broken"}, "mode must be one of"),
    ({"onset_s": -1.0}, "onset_s must be >= 0"),
    ({"onset_s": 1e6}, "after the horizon"),
    ({"bias": 0.1}, "bias is a parameter of mode 'bias'"),
])
def test_bad_fault_parameters_are_refused_by_name(params, message):
    with pytest.raises(ScenarioError, match=message):
        ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "actuator_fault", "params": params}])


def test_a_faulty_scenario_round_trips_through_its_dict():
    spec = {"kind": "actuator_fault", "params": {"mode": "stuck", "agents": [2], "onset_s": 0.5,
                                                 "stuck_at": {"uniform": [-0.2, 0.2]}}}
    sc = ftmas_env.get_scenario("chain3-v0", perturbations=[spec])
    again = ftmas_env.scenario.scenario_from_dict(sc.to_dict())
    assert again.to_dict() == sc.to_dict() and again.to_dict()["perturbations"] == [spec]
