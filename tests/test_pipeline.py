"""The declared step pipeline (``ftmas_env.engine.pipeline``): one hook signature, and a dynamics-stage kind
that changes x, added here alone (as a user would), whose changed outputs the neighbours see in the same step."""

from dataclasses import dataclass

import numpy as np
import pytest

import ftmas_env
import ftmas_env.engine.perturbations.base as perturbation_base
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.engine.perturbations import Perturbation
from ftmas_env.engine.pipeline import STAGES, StepContext


@dataclass(frozen=True)
class _KickParams:
    kick: float = 0.0


class _Kick(Perturbation):
    """Adds ``kick`` to every state entry of follower 0 after each exact step."""

    kind, stage, Params = "test_kick", "dynamics", _KickParams

    def dynamics(self, ctx):
        ctx.x[:, 0] += self.params.kick


class _Recorder(Perturbation):
    """Records what each of its hooks is called with."""

    kind, stage, Params, calls = "test_recorder", "sensing", _KickParams, []

    def allocate(self, *args):
        self.calls.append(("allocate", args))

    def reset(self, *args):
        self.calls.append(("reset", args))

    def sensing(self, *args):
        self.calls.append(("sensing", args))


@pytest.fixture
def kinds(monkeypatch):
    for cls in (_Kick, _Recorder):
        monkeypatch.setitem(perturbation_base._KINDS, cls.kind, cls)


def _engine(perturbations, batch=2):
    sc = ftmas_env.get_scenario("paper-rl-v0", perturbations=perturbations)
    engine = BatchedFTMAS(sc, batch)
    engine.reset(np.random.default_rng(0))
    return sc, engine


def test_the_stages_are_declared_in_the_order_a_step_runs_them():
    assert STAGES == ("action", "dynamics", "channel", "sensing")


def test_neighbours_see_the_outputs_of_the_state_a_dynamics_kind_changed(kinds):
    sc, clean = _engine([])
    _, kicked = _engine([{"kind": "test_kick", "params": {"kick": 0.5}}])
    actions = np.random.default_rng(1).uniform(-1, 1, (2, sc.n_agents, sc.action_dim))
    obs_clean, reward_clean, *_ = clean.step(actions)
    obs, reward, *_ = kicked.step(actions)
    assert np.array_equal(kicked.x[:, 0], clean.x[:, 0] + 0.5) and np.array_equal(kicked.x[:, 1:], clean.x[:, 1:])
    C = sc.agent.C
    assert np.allclose(kicked.y, kicked.x @ C.T, rtol=0, atol=1e-12)  # y = C x of the changed state
    lay = kicked.observer.layout
    nbr, _, mask = kicked.layout.neighbors[0]
    seen = lay.unpack(obs)["neighbor_output"]  # (B, N, D, p)
    for i, d in zip(*np.nonzero(mask & (nbr == 0))):  # every slot that hears from follower 0
        assert np.allclose(seen[:, i, d], kicked.x[:, 0] @ C.T, rtol=0, atol=1e-12)
        assert not np.allclose(seen[:, i, d], lay.unpack(obs_clean)["neighbor_output"][:, i, d])
    assert not np.array_equal(reward, reward_clean)  # the score is that of the changed state


def test_a_kind_that_changes_nothing_keeps_every_number(kinds):
    _, clean = _engine([])
    _, zero = _engine([{"kind": "test_kick", "params": {"kick": 0.0}}])
    rng = np.random.default_rng(2)
    for _ in range(20):
        a = rng.uniform(-1, 1, (2, clean.N, clean.act_dim))
        for got, want in zip(zero.step(a)[:4], clean.step(a)[:4]):
            assert np.array_equal(got, want)


def test_every_hook_gets_the_one_step_context_and_nothing_else(kinds):
    _Recorder.calls.clear()
    sc, engine = _engine([{"kind": "test_recorder", "params": {}}], batch=3)
    engine.step(np.zeros((3, sc.n_agents, sc.action_dim)))
    names = [name for name, _ in _Recorder.calls]
    assert names == ["allocate", "reset", "sensing"]
    for name, args in _Recorder.calls:
        assert len(args) == 1 and isinstance(args[0], StepContext), name
    ctx = _Recorder.calls[0][1][0]
    assert ctx.batch == 3 and ctx.agents == sc.n_agents and ctx.envs == slice(0, 3) and ctx.obs is None
    assert np.shares_memory(ctx.x, engine.buffer) and np.shares_memory(ctx.u, engine.buffer)
