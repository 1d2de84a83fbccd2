"""The engine's one layout owner (``ftmas_env.engine.layout``): its memory estimate is what an engine allocates,
also under switching graphs of another degree than the scenario's topology and with channel state, and its
global state vector is what ``state()`` returns."""

import numpy as np
import pytest

import ftmas_env
from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.engine.layout import engine_bytes, state_slices

STAR = [{"edges": [[0, 1], [0, 2], [0, 3]], "pinning": [1.0, 0.0, 0.0, 0.0]},  # degree 3 > the paper graph's 2
        {"edges": [[0, 1], [2, 3]], "pinning": [1.0, 0.0, 1.0, 0.0]}]
CASES = {
    "paper-v0": [],
    "chain3-v0": [],
    "paper-loss-v0": None,  # the scenario's own perturbations
    "chain3-delay-v0": None,
    "chain3-mismatch-v0": None,
    "paper-switching-v0": None,
    "paper-rl-v0": [{"kind": "switching_topology", "params": {"graphs": STAR, "period_s": 0.05}},
                    {"kind": "delay", "params": {"steps": 2}}],
}


def _scenario(name):
    perturbations = CASES[name]
    return ftmas_env.get_scenario(name) if perturbations is None else ftmas_env.get_scenario(
        name, perturbations=perturbations)


def _allocated(engine: BatchedFTMAS) -> int:
    """Bytes of the arrays an engine holds (its channel state apart) and of one step's observations, float64
    and the float32 copy the faces make."""
    link = sum(v.nbytes for v in engine.link._asdict().values())
    index = engine.observer.index.nbytes + engine.observer.receiver_index.nbytes
    obs = engine.observe()
    models = engine.sim.follower_map_T.nbytes + sum(kind.A.nbytes + kind.B.nbytes for kind in engine.perturbations
                                                    if kind.heterogeneous) if engine._models is not None else 0
    return (engine.buffer.nbytes + index + link + engine._keys.nbytes + engine.step_hashes.nbytes + obs.nbytes
            + obs.astype(np.float32).nbytes + models)


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_memory_estimate_is_what_the_engine_allocates(name):
    sc = _scenario(name)
    engine = BatchedFTMAS(sc, 7)
    assert engine_bytes(sc, 7) == _allocated(engine)
    if engine.channel is not None:
        ch = engine.channel
        assert engine.layout.channel_bytes(7, ch.H - 1) == sum(
            a.nbytes for a in (ch.ring, ch.sender, ch.receivers))


def test_the_neighbour_slots_are_those_of_the_widest_switching_graph():
    sc = _scenario("paper-rl-v0")
    assert sc.topology.max_degree == 2
    engine = BatchedFTMAS(sc, 1)
    assert engine.layout.D == 3 and engine.observer.layout.shapes["neighbor_mask"] == (3,)


@pytest.mark.parametrize("name", sorted(CASES))
def test_state_slices_name_what_state_returns(name):
    sc = _scenario(name)
    engine = BatchedFTMAS(sc, 3)
    engine.reset(np.random.default_rng(0))
    rng = np.random.default_rng(1)
    engine.step(rng.uniform(-1, 1, (3, sc.n_agents, sc.action_dim)))
    state, sl = engine.state(), state_slices(sc)
    assert state.shape == (3, engine.state_dim) and max(s.stop for s in sl.values()) == engine.state_dim
    assert np.array_equal(state[:, sl["x0"]], engine.x0)
    assert np.array_equal(state[:, sl["v"]], engine.z0[:, sc.agent.n:])
    assert np.array_equal(state[:, sl["x"]], engine.x.reshape(3, -1))
    assert np.array_equal(state[:, sl["w"]], engine.w.reshape(3, -1))
    assert np.array_equal(state[:, sl["messages"]], engine.messages.reshape(3, -1))
    assert np.array_equal(state[:, sl["t"]][:, 0], engine.time)
