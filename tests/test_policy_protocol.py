"""The Policy protocol."""

import copy
import warnings

import numpy as np
import pytest

import ftmas_env
from baselines import ObserverSMCPolicy, ZeroPolicy
from ftmas_env import design
from ftmas_env.errors import OptionError
from ftmas_env.policy import rollout
from ftmas_env.scenario import scenario_from_dict

from .test_input_errors import _paper

# ----- 9. the Policy protocol ---------------------------------------------------------------------------


def _weighted(scale):
    d = _paper()
    d["id"] = f"weighted-{scale}-v0"
    d["topology"]["edges"] = [[i, j, w * scale] for i, j, w in d["topology"]["edges"]]
    d["topology"]["pinning"] = [2.0 * scale, 0.0, 0.0, 0.0]
    return scenario_from_dict(d)


def test_observer_smc_reads_the_graph_of_each_env_at_every_step():
    """Env 1 has other weights and pinning than env 0: its actions must be those it gets when alone."""
    base, other = ftmas_env.get_scenario("paper-distributed-v0"), _weighted(3.0)
    cores = [ftmas_env.BatchedFTMAS(sc) for sc in (base, other)]
    for core in cores:
        core.reset(np.random.default_rng(1))
    together, alone = ObserverSMCPolicy(base), ObserverSMCPolicy(base)
    together.reset([5, 6])
    alone.reset([6])
    for k in range(40):
        obs = np.concatenate([core.observe() for core in cores])
        start = np.full(2, k == 0)
        both = together.act(obs, start)
        single = alone.act(obs[1:], start[1:])
        assert np.array_equal(both[1], single[0])
        for b, core in enumerate(cores):
            core.step(both[b:b + 1])
    frozen = ObserverSMCPolicy(base)  # a policy that kept env 0's graph would act differently on env 1
    frozen.reset([6])
    first = np.concatenate([cores[0].observe()[:, :, :], cores[1].observe()])
    assert not np.array_equal(frozen.act(first[:1], np.ones(1, bool)), frozen.act(first[1:], np.ones(1, bool)))


def test_episode_start_is_given_not_inferred_from_time():
    sc = ftmas_env.get_scenario("paper-rl-v0")
    core = ftmas_env.BatchedFTMAS(sc)
    core.reset(np.random.default_rng(0))
    obs0 = core.observe()
    pol = ObserverSMCPolicy(sc)
    pol.reset([1])
    pol.act(obs0, np.ones(1, bool))
    estimate = pol.estimate.copy()
    pol.act(obs0, np.zeros(1, bool))  # t = 0 again, but not a start: the estimate goes on from where it was
    fresh = ObserverSMCPolicy(sc)
    fresh.reset([1])
    fresh.act(obs0, np.ones(1, bool))
    assert np.array_equal(fresh.estimate, estimate) and not np.array_equal(pol.estimate, estimate)
    again = copy.deepcopy(pol)
    again.act(obs0, np.ones(1, bool))  # a start mid-run re-initializes from the env's stream
    assert not np.array_equal(again.estimate, pol.estimate)


def test_entries_that_do_not_follow_the_protocol_are_refused_clearly():
    class OldStyle:
        def reset(self, seed=None):
            pass

        def act(self, obs, state=None):
            return np.zeros(obs.shape[:2] + (5,))

    with pytest.raises(OptionError, match="episode_start"):
        rollout("paper-rl-v0", OldStyle(), seeds=[0])

    class Sneaky(ZeroPolicy):
        uses_global_state = "yes"

    with pytest.raises(OptionError, match="uses_global_state must be True or False"):
        rollout("paper-rl-v0", Sneaky("paper-rl-v0"), seeds=[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert isinstance(ZeroPolicy("paper-v0"), ftmas_env.policy.Policy)


def test_design_and_training_seeds_refuse_bad_numbers():
    sc = ftmas_env.get_scenario("paper-v0")
    for kwargs, name in (({"theta_error_bound": float("inf")}, "theta_error_bound"), ({"eta": 0.0}, "eta"),
                         ({"d1": float("nan")}, "d1"), ({"m_tilde": -1.0}, "m_tilde")):
        with pytest.raises(OptionError, match=name):
            design.design_for(sc, **kwargs)
    venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2)
    with pytest.raises(OptionError, match="seed"):
        venv.seed(-1)
