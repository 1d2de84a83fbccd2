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
from ftmas_env.errors import ActionError


@dataclass(frozen=True)
class _KickParams:
    kick: float = 0.0


class _Kick(Perturbation):
    """Adds ``kick`` to every state entry of follower 0 after each exact step."""

    kind, stage, Params = "test_kick", "dynamics", _KickParams

    def dynamics(self, ctx):
        ctx.x[:, 0] += self.params.kick


class _Counted(Perturbation):
    """Counts its constructions and keeps a per-env array."""

    kind, stage, Params, built = "test_counted", "action", _KickParams, []

    def __init__(self, params, scenario, stream, where):
        super().__init__(params, scenario, stream, where)
        self.built.append(where)
        self.derived = np.arange(3.0)  # what the constructor derives: shared by the engines

    def allocate(self, ctx):
        self.since = np.zeros(ctx.batch)


class _Gate(Perturbation):
    """A channel kind that reads the state (``reads_state`` stays True): a follower's messages are delivered only
    while its output y_j is below ``kick`` (event-triggered communication)."""

    kind, stage, order, Params, uses_channel_state = "test_gate", "channel", 5, _KickParams, True
    seen: list = []  # the outputs each call saw
    closed = [0]  # real links the gate closed

    def channel(self, ctx):
        self.seen.append(ctx.y.copy())
        senders = ctx.layout.senders[ctx.link.graph[ctx.envs]]  # (b, N, D)
        quiet = np.abs(ctx.y[ctx.envs, :, 0]) < self.params.kick  # (b, N)
        sent = np.take_along_axis(quiet[:, None, :].repeat(senders.shape[1], axis=1), np.maximum(senders, 0), axis=2)
        ctx.link.delivered[ctx.envs] = sent & (senders >= 0)
        self.closed[0] += int(np.count_nonzero(~sent & (senders >= 0)))


class _Drop(Perturbation):
    """A channel kind that reads no state, with a Python hook and no compiled draw: each link delivers with
    probability ``kick``, from the step's stream."""

    kind, stage, order, Params, uses_channel_state, reads_state = "test_drop", "channel", 6, _KickParams, True, False

    def channel(self, ctx):
        ctx.link.delivered[ctx.envs] = ctx.uniform(self.stream, ctx.link.delivered.shape[1:]) < self.params.kick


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
    for cls in (_Kick, _Recorder, _Counted, _Gate, _Drop):
        monkeypatch.setitem(perturbation_base._KINDS, cls.kind, cls)


def _engine(perturbations, batch=2):
    sc = ftmas_env.get_scenario("paper-rl-v0", perturbations=perturbations)
    engine = BatchedFTMAS(sc, batch)
    engine.reset(np.random.default_rng(0))
    return sc, engine


def test_a_scenario_builds_each_kind_once_and_every_engine_copies_it(kinds):
    _Counted.built.clear()
    sc = ftmas_env.get_scenario("paper-rl-v0", perturbations=[{"kind": "test_counted", "params": {"kick": 1.0}}])
    assert sc.communication_graphs == (sc.topology,)
    first, second = BatchedFTMAS(sc, 2), BatchedFTMAS(sc, 3)
    assert _Counted.built == ["perturbations[0]"]
    a, b = first.perturbations[0], second.perturbations[0]
    assert a is not b and a is not sc.perturbation_kinds[0]
    assert a.derived is b.derived and a.since.shape == (2,) and b.since.shape == (3,)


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


#: every kind in a mode whose hook acts at every step (a time-varying delay, Markov switching, ...)
EVERY_STEP = [
    {"kind": "measurement_noise", "params": {"std_own": 0.01, "std_neighbor": 0.02, "bias_leader": 0.01}},
    {"kind": "delay", "params": {"mode": "time_varying", "min_steps": 0, "max_steps": 4, "leader": True}},
    {"kind": "packet_loss", "params": {"model": "gilbert_elliott", "p_good_to_bad": 0.1, "p_bad_to_good": 0.3}},
    {"kind": "switching_topology", "params": {"mode": "markov", "dwell_s": 0.005,
                                              "transition": [[0.5, 0.5], [0.5, 0.5]],
                                              "graphs": [{"edges": [[0, 1], [2, 3]], "pinning": [1, 0, 0, 0]},
                                                         {"edges": [[0, 2], [1, 3]], "pinning": [0, 1, 0, 0]}]}},
]
#: the kinds of the dynamics stage that act at each step (their draws run in the fused kernel)
STEPPED_DYNAMICS = [{"kind": "gust", "params": {"std": 0.3, "time_constant_s": 0.2}},
                    {"kind": "gust_event", "params": {"shape": "pulse", "onset_s": {"uniform": [0.0, 0.3]},
                                                      "duration_s": 0.2, "amplitude": {"uniform": [-1.0, 1.0]}}},
                    {"kind": "gust", "params": {"mode": "band_limited", "std": 0.2, "band_hz": [0.5, 3.0]}}]
#: every registered scenario, the kinds above with an actuator fault, and the dynamics kinds together and with
#: every channel kind
VARIANTS = [(name, None) for name in ftmas_env.list_scenarios()] + [
    ("paper-rl-v0", EVERY_STEP), ("paper-rl-v0", EVERY_STEP[1:2]),
    ("paper-rl-v0", EVERY_STEP + [{"kind": "actuator_fault", "params": {"mode": "bias", "agents": [1, 2],
                                                                        "bias": {"uniform": [-0.5, 0.5]}}}]),
    ("paper-rl-v0", STEPPED_DYNAMICS[:2]), ("chain3-v0", STEPPED_DYNAMICS[1:]),
    ("paper-rl-v0", STEPPED_DYNAMICS[:2] + EVERY_STEP)]


@pytest.mark.parametrize("name, perturbations", VARIANTS)
def test_the_fused_step_gives_the_numbers_of_the_stage_walk_bit_for_bit(name, perturbations):
    """Every output of every step, over an episode's first steps with actions beyond the saturation, float32
    actions, and one env started beyond c2 (an FTB termination and its penalty); with channel kinds, whose hooks
    the fused step calls before its kernel (they read no state)."""
    sc = ftmas_env.get_scenario(name, **({} if perturbations is None else {"perturbations": perturbations}))
    batch = max(1, 128 // sc.n_agents)
    fused, walked = BatchedFTMAS(sc, batch), BatchedFTMAS(sc, batch)
    assert fused._fused is not None
    walked._fused = None
    far = {"follower_states": np.full((sc.n_agents, sc.agent.n), 2 * np.sqrt(sc.ftb.c2))}  # V >= c2 at once
    for engine in (fused, walked):
        engine.reset(np.random.default_rng(4))
        engine.reset(np.random.default_rng(6), env_ids=[0], initial=far)
    rng = np.random.default_rng(5)
    terminated = 0
    for step in range(60):
        a = rng.uniform(-3, 3, (batch, sc.n_agents, sc.action_dim)) * min(1.0, sc.info.action_bound / 3)
        a = a.astype(np.float32) if step % 2 else a
        got, want = fused.step(a), walked.step(a)
        for g, w in zip(got[:4], want[:4]):
            assert np.array_equal(g, w), (step, name)
        assert all(np.array_equal(got[4][key], want[4][key]) for key in want[4]), step
        terminated += int(got[2].sum())
    assert terminated >= 1  # the penalty path ran
    assert np.array_equal(fused.buffer, walked.buffer) and np.array_equal(fused.state(), walked.state())


def test_the_fused_step_is_used_only_where_it_is_faster():
    from ftmas_env.engine.core import FUSED_MAX_ROWS

    sc = ftmas_env.get_scenario("paper-v0")
    assert BatchedFTMAS(sc, FUSED_MAX_ROWS // sc.n_agents)._fused is not None
    assert BatchedFTMAS(sc, FUSED_MAX_ROWS // sc.n_agents + 1)._fused is None
    assert BatchedFTMAS(ftmas_env.get_scenario("paper-noise-v0"), 1)._fused is not None  # a sensing kind


def test_the_fused_step_checks_actions_as_the_stage_walk_does():
    """The same actions refused with the same error and nothing changed, in float32 (compared with the bound in
    float32, as numpy compares: float32(1.1) > 1.1 is accepted) and float64."""
    base = ftmas_env.get_scenario("chain3-v0")
    sc = ftmas_env.get_scenario("chain3-v0", info=dict(base.to_dict()["info"], action_bound=1.1))
    fused, walked = BatchedFTMAS(sc, 2), BatchedFTMAS(sc, 2)
    walked._fused = None
    for engine in (fused, walked):
        engine.reset(np.random.default_rng(0))
    edge = np.zeros((2, sc.n_agents, sc.action_dim), dtype=np.float32)
    edge[1, 2, -1] = np.float32(1.1)  # above 1.1 in float64, equal to the float32 bound
    for bad in (edge.astype(np.float64), np.where(edge > 0, np.float32(np.nan), edge), np.full_like(edge, 2.0),
                np.full(edge.shape, 3, dtype=np.int64)):
        errors = []
        for engine in (fused, walked):
            before = engine.buffer.copy()
            with pytest.raises(ActionError) as exc:
                engine.step(bad)
            assert np.array_equal(engine.buffer, before, equal_nan=True)
            errors.append((str(exc.value), exc.value.env, exc.value.agent))
        assert errors[0] == errors[1]
    got, want = fused.step(edge), walked.step(edge)
    assert all(np.array_equal(g, w) for g, w in zip(got[:4], want[:4]))


def test_a_rejected_step_calls_no_channel_hook():
    """The fused step calls the channel hooks before its kernel, after the action check: a refused action leaves
    every per-env state of the kinds (the loss chains, the switching dwell) and the link as they were."""
    sc = ftmas_env.get_scenario("paper-rl-v0", perturbations=EVERY_STEP)
    engine = BatchedFTMAS(sc, 3)
    assert engine._fused is not None and engine._channel_first
    engine.reset(np.random.default_rng(1))
    rng = np.random.default_rng(2)
    for _ in range(5):
        engine.step(rng.uniform(-1, 1, (3, sc.n_agents, sc.action_dim)))
    before = {name: value.copy() for name, value in engine._dynamic_arrays().items()}
    bad = rng.uniform(-1, 1, (3, sc.n_agents, sc.action_dim))
    bad[2, 1, 0] = np.nan
    with pytest.raises(ActionError):
        engine.step(bad)
    assert all(np.array_equal(engine._dynamic_arrays()[name], value) for name, value in before.items())


def test_a_channel_kind_that_reads_the_state_sees_it_after_the_dynamics(kinds):
    """Its hook runs after the dynamics kernel (the outputs y of the step just taken), in the fused step as in the
    stage walk, with the same numbers; the built-in channel kinds say they read no state."""
    _Gate.seen.clear()
    _Gate.closed[0] = 0
    sc, fused = _engine([{"kind": "test_gate", "params": {"kick": 0.4}}], batch=3)
    _, walked = _engine([{"kind": "test_gate", "params": {"kick": 0.4}}], batch=3)
    walked._fused = None
    assert fused._fused is not None and not fused._channel_first
    rng = np.random.default_rng(3)
    for _ in range(30):
        a = rng.uniform(-1, 1, (3, sc.n_agents, sc.action_dim))
        got, want = fused.step(a), walked.step(a)
        assert all(np.array_equal(g, w) for g, w in zip(got[:4], want[:4]))
        assert np.array_equal(_Gate.seen[-2], fused.y) and np.array_equal(_Gate.seen[-1], walked.y)
    assert _Gate.closed[0] > 0  # the gate decided something
    built_in = ftmas_env.get_scenario("paper-rl-v0", perturbations=EVERY_STEP).perturbation_kinds
    assert all(not kind.reads_state for kind in built_in if kind.stage == "channel")


def test_the_built_in_channel_kinds_run_in_the_kernel_and_a_python_hook_before_it(kinds):
    """Every built-in channel kind has a compiled draw, which the fused kernel runs; a kind that reads no state with
    a Python hook (here beside a time-varying delay) is called before the kernel instead, on the step's stream
    hashes: both as in the stage walk, bit for bit."""
    assert BatchedFTMAS(ftmas_env.get_scenario("paper-rl-v0", perturbations=EVERY_STEP), 2)._draws is not None
    drop = [EVERY_STEP[1], {"kind": "test_drop", "params": {"kick": 0.6}}]
    sc, fused = _engine(drop, batch=3)
    _, walked = _engine(drop, batch=3)
    walked._fused = None
    assert fused._fused is not None and fused._draws is None and fused._channel_in_kernel
    rng = np.random.default_rng(7)
    for _ in range(30):
        a = rng.uniform(-1, 1, (3, sc.n_agents, sc.action_dim))
        got, want = fused.step(a), walked.step(a)
        assert all(np.array_equal(g, w) for g, w in zip(got[:4], want[:4]))
    assert not fused.link.delivered.all() and fused.link.delivered.any()


def test_a_draw_type_is_registered_once_and_an_unregistered_one_is_refused(kinds, monkeypatch):
    from ftmas_env.engine import draws
    from ftmas_env.errors import OptionError

    with pytest.raises(TypeError, match="already registered"):
        draws.register_draw((0, 0, 0, False), lambda draw, step_hashes, link, start, stop: None)
    monkeypatch.setattr(_Drop, "draw", (0.5, 0.5, 0.5, 0.5, 0.5), raising=False)  # a type nobody registered
    with pytest.raises(OptionError, match="'test_drop' has a draw of numba type .* no registered function"):
        _engine([{"kind": "test_drop", "params": {"kick": 0.6}}])


def test_a_kind_with_nothing_to_do_at_a_step_is_not_called():
    """A fixed delay is set at reset (``per_step`` False): no step calls its hook; a time-varying one is drawn at
    every step."""
    fixed = BatchedFTMAS(ftmas_env.get_scenario("paper-delay-v0"), 2)
    varying = BatchedFTMAS(ftmas_env.get_scenario("paper-rl-v0", perturbations=EVERY_STEP[1:2]), 2)
    assert [p.kind for p in fixed.perturbations] == ["delay"] and fixed._stages["channel"] == []
    assert [p.kind for p in varying._stages["channel"]] == ["delay"]


def test_a_kind_of_the_dynamics_stage_without_a_draw_walks_the_stages(kinds):
    """A Python dynamics hook (the test kind) makes the step walk the stages; the built-in dynamics kinds have
    compiled draws and fuse, alone and with the test kind they walk with it."""
    assert _engine([{"kind": "test_kick", "params": {"kick": 0.0}}])[1]._fused is None
    for spec in STEPPED_DYNAMICS:
        assert _engine([spec])[1]._fused is not None, spec
        assert _engine([spec, {"kind": "test_kick", "params": {"kick": 0.0}}])[1]._fused is None
