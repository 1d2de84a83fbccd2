"""The ``gust_event`` kind: a step or a pulse of disturbance through F from a random onset. Its onset and end on the
step grid, its effect against ``solve_ivp``, its draws, an env alone as in a batch, zero amplitude bit-identical, and
bad input."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ftmas_env
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.errors import ScenarioError
from tests.batch_checks import assert_alone_as_in_a_batch

PULSE = {"shape": "pulse", "agents": [1, 3], "onset_s": {"uniform": [0.5, 1.0]}, "duration_s": 0.3,
         "amplitude": [0.5, -0.2]}


def _engines(params, batch=2, seed=0):
    nominal = ftmas_env.get_scenario("chain3-v0")
    sc = ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust_event", "params": params}])
    engines = [BatchedFTMAS(s, batch) for s in (nominal, sc)]
    for engine in engines:
        engine.reset(np.random.default_rng(seed))
    return sc, engines


def test_a_pulse_acts_from_its_onset_step_for_its_duration_and_its_effect_is_exact():
    """With zero actions the difference from the nominal run is the plant's response to the pulse alone:
    dx' = A dx + F d(t), d the amplitude on [onset, end) of the step grid, against solve_ivp."""
    sc, (nominal, hit) = _engines(PULSE)
    kind = hit.perturbations[0]
    window = kind.window.copy()
    assert np.all(window[..., 1] - window[..., 0] == 30)  # 0.3 s at dt = 0.01 s
    assert np.all((window[..., 0] >= 50) & (window[..., 0] <= 100))
    a = np.zeros((2, sc.n_agents, sc.action_dim))
    steps = 250
    diff = np.array([nominal.step(a) and hit.step(a) and hit.x - nominal.x for _ in range(steps)])  # (steps, B, N, n)
    A, F, dt = sc.agent.A, sc.agent.F, sc.dt
    d = np.array(PULSE["amplitude"])
    for b in range(2):
        for slot, i in enumerate(PULSE["agents"]):
            start, end = window[b, slot]
            assert np.all(diff[:start, b, i] == 0) and np.any(diff[start, b, i] != 0)
            times = dt * np.arange(1, steps + 1)
            sol = solve_ivp(lambda t, x, s=start * dt, e=end * dt: A @ x + F @ d * (s <= t < e), (0, times[-1]),
                            np.zeros(3), t_eval=times, rtol=1e-11, atol=1e-13, method="DOP853",
                            max_step=dt / 4)
            assert np.allclose(diff[:, b, i], sol.y.T, rtol=0, atol=1e-6)
        others = [j for j in range(sc.n_agents) if j not in PULSE["agents"]]
        assert np.all(diff[:, b, others] == 0)


def test_a_step_event_stays_on_and_its_draws_lie_within_their_bounds():
    params = {"shape": "step", "onset_s": {"uniform": [1.0, 2.0]}, "amplitude": {"uniform": [-0.5, 0.5]}}
    sc, (_, hit) = _engines(params, batch=40)
    kind = hit.perturbations[0]
    onsets = kind.window[..., 0]
    assert onsets.min() >= 100 and onsets.max() <= 200 and np.unique(onsets).size > 30
    assert np.all(kind.window[..., 1] == sc.n_steps + 1)  # beyond the horizon
    amplitude = kind.effect @ np.linalg.pinv(kind.Gamma_d).T  # back from Gamma_d d
    assert np.abs(amplitude).max() <= 0.5 + 1e-9 and np.abs(amplitude).max() > 0.45


def test_an_env_is_the_same_alone_and_in_a_batch_and_zero_amplitude_changes_nothing():
    assert_alone_as_in_a_batch(ftmas_env.get_scenario("chain3-v0", perturbations=[
        {"kind": "gust_event", "params": PULSE}]), batch=16, at=5, steps=120)
    act = np.random.default_rng(0).uniform(-1, 1, (2, 6, 4))
    _, engines = _engines({"shape": "pulse", "onset_s": 0.1, "amplitude": 0.0})
    assert engines[1]._fused is not None  # nothing to do at a step
    for _ in range(50):
        got, want = (engine.step(act[:2]) for engine in engines)
        assert all(np.array_equal(g, w) for g, w in zip(got[:4], want[:4]))


@pytest.mark.parametrize("params, match", [
    ({"shape": "ramp"}, "shape must be one of"),
    ({"shape": "step", "duration_s": 1.0}, "duration_s is a parameter of shape 'pulse'"),
    ({"shape": "pulse", "duration_s": 0.0, "amplitude": 1.0}, "duration_s must be positive"),
    ({"onset_s": -1.0, "amplitude": 1.0}, "onset_s must be"),
    ({"onset_s": 50.0, "amplitude": 1.0}, "not before the horizon"),
    ({"onset_s": 20.0, "amplitude": 1.0}, "not before the horizon"),
    ({"onset_s": [1.0, 2.0], "amplitude": 1.0}, "onset_s must be one number"),
    ({"onset_s": {"uniform": [2.0, 1.0]}, "amplitude": 1.0}, "low > high"),
    ({"amplitude": [1.0, 2.0, 3.0]}, "3 numbers for r = 2"),
    ({"amplitude": "big"}, "gust_event.amplitude must be a real number"),
    ({"agents": [7], "amplitude": 1.0}, r"agents \[7\] are not followers"),
    ({"agents": [1, 1], "amplitude": 1.0}, "lists a follower twice"),
])
def test_a_bad_event_is_refused(params, match):
    with pytest.raises(ScenarioError, match=match):
        ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "gust_event", "params": params}])


def test_an_event_with_a_model_mismatch_is_refused():
    with pytest.raises(ScenarioError, match="cannot be combined"):
        ftmas_env.get_scenario("chain3-v0", perturbations=[
            {"kind": "gust_event", "params": {"amplitude": 1.0}},
            {"kind": "model_mismatch", "params": {"mode": "drawn", "dA_norm": 0.1}}])


def test_an_onset_or_a_duration_far_beyond_the_horizon_is_never_reached():
    """Onsets and ends are clipped beyond the horizon before they become step counts (1e17 s overflowed int64)."""
    late = {"shape": "pulse", "onset_s": {"uniform": [19.0, 1e17]}, "duration_s": 1e300, "amplitude": 1.0}
    sc, (nominal, hit) = _engines(late, batch=8)
    window = hit.perturbations[0].window
    assert np.all(window >= 1900) and np.all(window <= sc.n_steps + 1) and np.all(window[..., 1] >= window[..., 0])
    a = np.zeros((8, sc.n_agents, sc.action_dim))
    for _ in range(100):
        nominal.step(a), hit.step(a)
    assert np.array_equal(nominal.x, hit.x)  # nothing before 19 s
