"""float32 on every face; traces from t = 0; one name, one meaning."""


import numpy as np
import pytest

import ftmas_env
from baselines import ZeroPolicy
from ftmas_env.errors import ScenarioError
from ftmas_env.metrics import EPISODE_METRICS
from ftmas_env.policy import rollout

from .test_copies import _faces

# ----- 8. float32 on every face; traces from t = 0; one name, one meaning --------------------------------


def test_every_face_is_float32_and_drives_a_float32_network():
    torch = pytest.importorskip("torch")
    faces = _faces()
    par = faces["parallel"][0]
    net = torch.nn.Linear(par.observation_space("follower_0").shape[0], 5)
    obs = par.step({a: np.zeros(5, np.float32) for a in par.agents})[0]
    assert par.observation_space("follower_0").dtype == np.float32
    assert all(o.dtype == np.float32 and par.observation_space(a).contains(o) for a, o in obs.items())
    net(torch.as_tensor(np.stack(list(obs.values()))))
    aec = faces["aec"][0]
    assert aec.observation_space("follower_0").dtype == np.float32
    net(torch.as_tensor(aec.observe(aec.agent_selection)))
    cen = faces["centralized"][0]
    assert cen.observation_space.dtype == np.float32
    joint = cen.step(np.zeros(cen.action_space.shape, np.float32))[0]
    torch.nn.Linear(joint.shape[0], 2)(torch.as_tensor(joint))
    vec = faces["vec"][0]
    assert vec.observation_space.dtype == np.float32
    vec.step_async(np.zeros((vec.num_envs, 5), np.float32))
    net(torch.as_tensor(vec.step_wait()[0]))
    wide = ftmas_env.parallel_env("paper-rl-v0", observation_dtype="float64")
    assert wide.reset(seed=0)[0]["follower_0"].dtype == np.float64
    with pytest.raises(ScenarioError, match="observation_dtype"):
        ftmas_env.parallel_env("paper-rl-v0", observation_dtype="float16")


def test_rollout_traces_start_at_the_initial_state():
    sc = ftmas_env.get_scenario("paper-rl-v0", horizon=1.0)
    res = rollout(sc, ZeroPolicy(sc), seeds=[4], record_every=5)
    env = ftmas_env.parallel_env(sc)
    env.reset(seed=4)
    assert res.times[0] == 0.0 and np.allclose(res.times[1:], np.arange(5, 21, 5) * sc.dt)
    assert np.array_equal(res.x[0, 0], env.core.x[0]) and np.array_equal(res.x0[0, 0], env.core.x0[0])
    assert res.V[0, 0] == env.core.ftb_value()[0] and np.isnan(res.u[-1]).all()


def test_one_name_one_meaning():
    res = rollout("paper-rl-v0", ZeroPolicy("paper-rl-v0"), seeds=[0], n_steps=5)
    assert list(res.metrics[0]) == list(EPISODE_METRICS)
    env = ftmas_env.parallel_env("paper-rl-v0")
    env.reset(seed=0)
    info = env.step({a: np.zeros(5, np.float32) for a in env.agents})[4]["follower_0"]
    assert info["ftb_margin"] == pytest.approx(1.0 - info["ftb_ratio"])
    from benchmarks import report
    from ftmas_env import metrics

    assert report.AVERAGED_METRICS is metrics.AVERAGED_METRICS
    assert set(metrics.AVERAGED_METRICS) == set(EPISODE_METRICS) - {"ftb_satisfied"}
