"""A rejected call changes nothing."""

import json

import numpy as np
import pytest

import ftmas_env
from ftmas_env.centralized import CentralizedFTMASEnv
from ftmas_env.errors import ActionError, OptionError

from .test_copies import _same

# ----- 5. a rejected call changes nothing ------------------------------------------------------------


@pytest.mark.parametrize("bad", [{"leader_state": "abc"}, {"follower_states": [[1.0, 2.0]]},
                                 {"leader_state": [np.nan, 0, 0, 0]}, 7])
def test_a_rejected_reset_changes_nothing_not_even_the_generator(bad):
    env, ref = ftmas_env.parallel_env("paper-v0"), ftmas_env.parallel_env("paper-v0")
    env.reset(seed=0)
    ref.reset(seed=0)
    before = env.state().copy()
    with pytest.raises(OptionError):
        env.reset(options=bad)
    with pytest.raises(OptionError):
        env.reset(seed=99, options=bad)
    assert np.array_equal(env.state(), before)
    assert _same(env.reset()[0], ref.reset()[0])  # the generator was not drawn from, nor re-seeded
    with pytest.raises(OptionError, match="seed"):
        env.reset(seed=-1)
    cen, cref = CentralizedFTMASEnv("paper-v0"), CentralizedFTMASEnv("paper-v0")
    cen.reset(seed=0)
    cref.reset(seed=0)
    with pytest.raises(OptionError):
        cen.reset(seed=99, options=bad)
    assert np.array_equal(cen.reset()[0], cref.reset()[0])


def test_aec_raises_at_the_agent_that_sent_the_bad_action_and_stays_usable():
    aec = ftmas_env.env("paper-v0")
    par = ftmas_env.parallel_env("paper-v0")
    aec.reset(seed=3)
    par.reset(seed=3)
    with pytest.raises(ActionError, match="follower_0"):
        aec.step(np.full(5, np.nan, np.float32))
    assert aec.agent_selection == "follower_0"
    for _ in range(2):
        for agent in par.possible_agents:
            assert aec.agent_selection == agent
            aec.step(np.full(5, 0.3, np.float32))
        obs = par.step({a: np.full(5, 0.3, np.float32) for a in par.agents})[0]
        assert np.array_equal(aec.observe("follower_2"), obs["follower_2"])


def test_centralized_view_refuses_to_step_past_the_end_and_warns_on_unknown_options():
    env = CentralizedFTMASEnv("paper-rl-v0", horizon=0.1)
    with pytest.raises(ActionError, match="reset"):
        env.step(np.zeros(env.action_space.shape, np.float32))
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        done = term or trunc
    with pytest.raises(ActionError, match="episode is over"):
        env.step(np.zeros(env.action_space.shape, np.float32))
    with pytest.warns(UserWarning, match="not used"):
        env.reset(options={"leader_stat": [0.0] * 4})


def test_training_into_an_existing_run_needs_resume_or_force(tmp_path):
    pytest.importorskip("stable_baselines3")
    from training.rl import DEFAULTS, train

    cfg = json.loads(json.dumps(DEFAULTS))
    run = {k: cfg[k] for k in ("scenario", "overrides", "num_envs", "seed", "eval_every", "eval_seeds")}
    (tmp_path / "config.json").write_text(json.dumps(run))  # a trainer's run
    (tmp_path / "eval.csv").write_text("timesteps\n1\n")
    with pytest.raises(OptionError, match="--force"):
        train(cfg, tmp_path)
    assert (tmp_path / "eval.csv").read_text() == "timesteps\n1\n"
    (tmp_path / "config.json").write_text("{}")  # not a trainer's: refused even with --force
    with pytest.raises(OptionError, match="run marker"):
        train(cfg, tmp_path, force=True)
    assert (tmp_path / "eval.csv").read_text() == "timesteps\n1\n" and (tmp_path / "config.json").read_text() == "{}"


def test_initial_conditions_are_validated_once_per_call(monkeypatch):
    """A rollout of several envs and a face's reset check them once, not again in each engine reset."""
    from baselines import ZeroPolicy
    from ftmas_env.engine.core import BatchedFTMAS
    from ftmas_env.policy import rollout

    sc = ftmas_env.get_scenario("paper-rl-v0")
    calls, validate = [], BatchedFTMAS.validate_initial

    def counted(self, initial, b):
        calls.append(b)
        return validate(self, initial, b)

    monkeypatch.setattr(BatchedFTMAS, "validate_initial", counted)
    rollout(sc, ZeroPolicy(sc), seeds=[1, 2, 3], initial={"leader_state": np.zeros(sc.agent.n)}, n_steps=3)
    assert calls == [1]
    ftmas_env.parallel_env(sc).reset(seed=0, options={"leader_state": np.zeros(sc.agent.n)})
    assert calls == [1, 1]
