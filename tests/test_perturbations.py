"""The perturbation pipeline: specs, each family against its definition, identities, invariance, baselines."""

import copy
import hashlib
import json
import pickle
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

import ftmas_env
import ftmas_env.engine.core as core_module
import ftmas_env.engine.perturbations.base as perturbation_base
from baselines import make_policy
from ftmas_env.engine.perturbations import Perturbation
from ftmas_env.engine.streams import counter_normal, counter_uniform, step_hash
from ftmas_env.errors import ScenarioError
from ftmas_env.policy import rollout
from ftmas_env.registry import perturbed_overrides
from ftmas_env.scenario import load_scenario, scenario_from_dict
from ftmas_env.seeding import episode_rng

PERTURBED = ["paper-noise-v0", "paper-delay-v0", "paper-loss-v0", "paper-switching-v0", "chain3-delay-v0"]
SPLIT = [{"edges": [[0, 1], [2, 3]], "pinning": [1.0, 0.0, 0.0, 0.0]},
         {"edges": [[0, 2], [1, 3]], "pinning": [0.0, 1.0, 0.0, 0.0]}]
ALL_FOUR = [{"kind": "measurement_noise", "params": {"std_own": 0.05, "std_neighbor": 0.05, "std_leader": 0.05}},
            {"kind": "delay", "params": {"mode": "time_varying", "min_steps": 0, "max_steps": 4, "leader": True}},
            {"kind": "packet_loss", "params": {"model": "gilbert_elliott", "p_good_to_bad": 0.1,
                                               "p_bad_to_good": 0.5}},
            {"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov", "dwell_s": 0.2,
                                                      "transition": [[0.5, 0.5], [0.5, 0.5]]}}]


def _engine(scenario, batch=1, seeds=None, **overrides):
    sc = ftmas_env.get_scenario(scenario, **overrides)
    core = ftmas_env.BatchedFTMAS(sc, batch)
    for b, seed in enumerate(seeds or range(batch)):
        core.reset(episode_rng(seed), env_ids=[b])
    return sc, core


def _drive(core, steps, seed=0):
    """Random actions; returns observations (K + 1, B, N, dim), rewards (K, B, N), follower rows (K + 1, ...)."""
    rng = np.random.default_rng(seed)
    obs, rewards, rows = [core.observe()], [], [core.rows.copy()]
    for _ in range(steps):
        o, r, *_ = core.step(rng.uniform(-1, 1, (core.B, core.N, core.act_dim)))
        obs.append(o)
        rewards.append(r)
        rows.append(core.rows.copy())
    return np.array(obs), np.array(rewards), np.array(rows)


# ----- specs ---------------------------------------------------------------------------------------------


def test_specs_round_trip_through_json_yaml_show_and_overrides(tmp_path):
    import yaml

    sc = ftmas_env.get_scenario("paper-rl-v0", perturbations=ALL_FOUR)
    d = sc.to_dict()
    assert [p["kind"] for p in d["perturbations"]] == [p["kind"] for p in ALL_FOUR]
    back = scenario_from_dict(json.loads(json.dumps(d)))
    assert back.to_dict() == d
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    assert load_scenario(path).to_dict() == d
    shown = subprocess.run([sys.executable, "-m", "ftmas_env.cli", "show", "paper-delay-v0"], capture_output=True,
                           text=True, check=True).stdout
    assert json.loads(shown)["perturbations"] == [{"kind": "delay", "params": {"mode": "fixed", "steps": 5,
                                                                                "leader": True}}]
    assert pickle.loads(pickle.dumps(sc)).to_dict() == d


@pytest.mark.parametrize("spec, match", [
    ({"kind": "measurement_noise", "params": {"std_own": -0.1}}, "measurement_noise.std_own must be >= 0"),
    ({"kind": "delay", "params": {"steps": 10**6}}, "longer than the history buffer"),
    ({"kind": "delay", "params": {"min_steps": 3, "max_steps": 1, "mode": "random_per_link"}}, "swap them"),
    ({"kind": "delay", "params": {"steps": 1.5}}, "delay.steps must be an integer"),
    ({"kind": "packet_loss", "params": {"p": 1.5}}, r"probability: give a number in \[0, 1\]"),
    ({"kind": "packet_loss", "params": {"p": float("nan")}}, "finite"),
    ({"kind": "switching_topology", "params": {"graphs": [{"edges": [[0, 5]], "pinning": [1, 0, 0, 0]}]}},
     "N = 4"),
    ({"kind": "switching_topology", "params": {"graphs": [{"edges": [[0, 1]], "pinning": [1, 0, 0]}]}}, "N = 4"),
    ({"kind": "switching_topology", "params": {"graphs": [{"edges": [[0, 1], [2, 3]], "pinning": [1, 0, 0, 0]}]}},
     "cannot be reached"),
    ({"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov", "transition": [[1.0]]}},
     "2 x 2"),
    ({"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov",
                                               "transition": [[1.0], [0.5, 0.5]]}}, "2 x 2 matrix"),
    ({"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov",
                                               "transition": [[0.5, "a"], [0.5, 0.5]]}}, "2 x 2 matrix"),
    ({"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov", "transition": [0.5] * 4}},
     "2 x 2 matrix"),
    ({"kind": "hail", "params": {}},
     "unknown perturbation kind 'hail'.*known kinds: actuator_fault, delay, exosystem_mismatch, gust, gust_event, "
     "measurement_noise"),
    ({"kind": "delays", "params": {}}, "did you mean 'delay'"),
    ({"kind": "delay", "params": {"stepz": 2}}, "did you mean 'steps'"),
])
def test_bad_perturbations_are_clear_errors_and_nothing_is_applied(spec, match):
    base = ftmas_env.get_scenario("paper-rl-v0")
    with pytest.raises(ScenarioError, match=match):
        ftmas_env.get_scenario("paper-rl-v0", perturbations=[spec])
    with pytest.raises(ScenarioError, match="more than once"):
        ftmas_env.get_scenario("paper-rl-v0", perturbations=[ALL_FOUR[0], ALL_FOUR[0]])
    assert base.perturbations == () and ftmas_env.get_scenario("paper-rl-v0").to_dict() == base.to_dict()


# ----- the random streams ----------------------------------------------------------------------------------
M64 = 2**64 - 1


def _splitmix(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def test_uniform_streams_are_the_documented_hashes():
    """Entry e of stream s at step k of an env with key c: splitmix(h ^ splitmix(s M1 + (e + 1) G)) >> 11
    times 2^-53, h = splitmix(c ^ splitmix(k G)), in Python integers."""
    keys, steps = np.array([0, 1, 2**63 + 5, M64], dtype=np.uint64), np.array([0, 1, 499, 10**6])
    hashes = step_hash(keys, steps)
    u = counter_uniform(hashes, 3, (2, 5))
    for b, (c, k) in enumerate(zip(keys.tolist(), steps.tolist())):
        h = _splitmix(c ^ _splitmix((k * 0x9E3779B97F4A7C15) & M64))
        assert int(hashes[b]) == h
        for e in range(10):
            offset = _splitmix((3 * 0xBF58476D1CE4E5B9 + (e + 1) * 0x9E3779B97F4A7C15) & M64)
            assert u[b].ravel()[e] == (_splitmix(h ^ offset) >> 11) * 2.0**-53


def test_normal_streams_are_standard_normal_tails_included():
    from scipy import stats

    z = counter_normal(step_hash(np.arange(20_000, dtype=np.uint64), np.zeros(20_000, dtype=np.int64)), 1, (100,))
    z = z.ravel()
    assert stats.kstest(z, "norm").pvalue > 1e-3
    for c in (1.0, 3.6541528853610088, 4.5):  # inside the base layer, the ziggurat's tail edge r, the tail
        expected = 2 * stats.norm.sf(c)
        assert abs(np.mean(np.abs(z) > c) - expected) < 5 * np.sqrt(expected / z.size)
    assert abs(np.mean(z > 0) - 0.5) < 5 * 0.5 / np.sqrt(z.size)
    assert np.array_equal(z[:100], counter_normal(step_hash(np.zeros(1, np.uint64), np.zeros(1, np.int64)), 1,
                                                  (100,)).ravel())  # an env's numbers, not the batch's


# ----- each family against its definition ----------------------------------------------------------------


def test_noise_has_the_specified_mean_and_variance_and_the_score_uses_the_truth():
    std, bias = 0.2, 0.05
    pert = [{"kind": "measurement_noise", "params": {"std_own": std, "bias_own": bias, "std_neighbor": std,
                                                     "std_leader": std}}]
    sc, core = _engine("paper-distributed-v0", batch=8, perturbations=pert)
    _, clean = _engine("paper-distributed-v0", batch=8)
    obs, rewards, rows = _drive(core, 300)
    _, clean_rewards, clean_rows = _drive(clean, 300)
    assert np.array_equal(rewards, clean_rewards) and np.array_equal(rows, clean_rows)  # reward on the true error
    view = core.observer.layout.unpack(obs)
    residual = (view["own"] - rows[..., :4]).ravel()
    n = residual.size
    assert abs(residual.mean() - bias) < 4 * std / np.sqrt(n)
    assert abs(residual.var() - std**2) < 4 * std**2 * np.sqrt(2 / n)
    assert np.all(view["leader"][:, :, 1:] == 0)  # unpinned followers see no leader, noisy or not
    assert np.all(view["neighbor_output"][..., ~core.layout.neighbors[0][2], :] == 0)  # padding slots stay 0


@pytest.mark.parametrize("d", [0, 1, 3, 7])
def test_a_delay_of_d_steps_delivers_exactly_what_was_sent_d_steps_earlier(d):
    pert = [{"kind": "delay", "params": {"mode": "fixed", "steps": d, "leader": True}}]
    sc, core = _engine("paper-distributed-v0", perturbations=pert)
    rng = np.random.default_rng(0)
    sent, ys, leaders, obs = [], [core.rows[0, :, -2:].copy()], [core.x0[0].copy()], [core.observe()[0]]
    for _ in range(30):
        a = rng.uniform(-1, 1, (1, 4, 5))
        sent.append(a[0, :, 1:])
        obs.append(core.step(a)[0][0])
        ys.append(core.rows[0, :, -2:].copy())
        leaders.append(core.x0[0].copy())
    lay = core.observer.layout
    nbr, _, mask = core.layout.neighbors[0]
    for k in range(31):
        v = lay.unpack(obs[k])
        src = max(k - d, 0)
        assert np.array_equal(v["neighbor_output"][mask], ys[src][nbr[mask]])
        message = sent[src - 1][nbr[mask]] if src >= 1 else np.zeros((mask.sum(), 4))
        assert np.array_equal(v["neighbor_message"][mask], message)
        assert np.all(v["neighbor_age"][mask] == min(d, k))
        assert np.array_equal(v["leader"][0], leaders[src])  # follower 0 is pinned


@pytest.mark.parametrize("mode", ["fixed", "random_per_link", "time_varying"])
def test_the_leader_information_is_delayed_when_no_follower_has_a_neighbour(mode):
    """N = 1: no neighbour slot at all (D = 0), yet the leader link is delayed in every mode."""
    params = {"mode": mode, "steps": 3, "min_steps": 3, "max_steps": 3, "leader": True}
    lone = {"n_agents": 1, "edges": [], "pinning": [1.0]}
    sc, core = _engine("chain3-v0", topology=lone, perturbations=[{"kind": "delay", "params": params}])
    assert core.layout.D == 0
    leaders, seen = [core.x0[0].copy()], []
    for _ in range(8):
        seen.append(core.step(np.zeros((1, 1, sc.action_dim)))[0][0, 0, core.observer.layout.slices["leader"]])
        leaders.append(core.x0[0].copy())
    for k, value in enumerate(seen, start=1):
        assert np.array_equal(value, leaders[max(k - 3, 0)])


def test_the_channel_memory_estimate_is_what_the_channel_allocates():
    for scenario, perts in (("paper-rl-v0", ALL_FOUR), ("chain3-v0", [{"kind": "packet_loss", "params": {"p": 0.1}}])):
        _, core = _engine(scenario, batch=5, perturbations=perts)
        ch = core.channel
        allocated = sum(a.nbytes for a in (ch.ring, ch.sender, ch.receivers))
        assert core.layout.channel_bytes(5, ch.H - 1) == allocated


def test_random_and_time_varying_delays_stay_in_their_range():
    for mode in ("random_per_link", "time_varying"):
        pert = [{"kind": "delay", "params": {"mode": mode, "min_steps": 2, "max_steps": 5}}]
        sc, core = _engine("chain3-v0", batch=4, perturbations=pert)
        obs = _drive(core, 60)[0][10:]
        age = core.observer.layout.unpack(obs)["neighbor_age"][..., core.layout.neighbors[0][2]]
        assert age.min() == 2 and age.max() == 5
        per_step = np.unique(age, axis=0)
        assert (len(per_step) == 1) == (mode == "random_per_link")  # drawn once per episode, or every step


def test_loss_rate_and_burst_lengths_match_their_parameters():
    pert = [{"kind": "packet_loss", "params": {"p": 0.3}}]
    sc, core = _engine("chain3-v0", batch=16, perturbations=pert)
    obs = _drive(core, 400)[0][1:]
    view = core.observer.layout.unpack(obs)
    real = core.layout.neighbors[0][2]
    delivered = view["neighbor_delivered"][..., real]
    n = delivered.size
    assert abs((1 - delivered.mean()) - 0.3) < 4 * np.sqrt(0.3 * 0.7 / n)
    age = view["neighbor_age"][..., real]
    assert np.all(age[delivered == 1] == 0) and np.all(age[delivered == 0] >= 1)
    # the receiver keeps the last delivered value: an undelivered slot repeats its previous value
    out = view["neighbor_output"][..., real, :]
    kept = (delivered[1:] == 0)
    assert np.array_equal(out[1:][kept], out[:-1][kept])
    ge = [{"kind": "packet_loss", "params": {"model": "gilbert_elliott", "p_good_to_bad": 0.05,
                                             "p_bad_to_good": 0.25}}]
    sc, core = _engine("chain3-v0", batch=16, perturbations=ge)
    lost = 1 - core.observer.layout.unpack(_drive(core, 1500)[0][1:])["neighbor_delivered"][..., real]
    runs = []
    for series in lost.reshape(lost.shape[0], -1).T:
        edges = np.diff(np.r_[0, series, 0])
        runs += list(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))
    assert abs(np.mean(runs) - 1 / 0.25) < 0.4  # mean burst 1 / p_bad_to_good
    stationary = 0.05 / (0.05 + 0.25)
    assert abs(lost.mean() - stationary) < 0.03


def test_switching_happens_at_the_specified_times_and_respects_the_dwell():
    periodic = [{"kind": "switching_topology", "params": {"graphs": SPLIT, "period_s": 0.15}}]
    sc, core = _engine("paper-rl-v0", perturbations=periodic)
    graphs = []
    rng = np.random.default_rng(0)
    for _ in range(30):
        core.step(rng.uniform(-1, 1, (1, 4, 5)))
        graphs.append(int(core.graph[0]))
    assert graphs == [((k + 1) // 3) % 2 for k in range(30)]
    markov = [{"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov", "dwell_s": 0.2,
                                                        "transition": [[0.0, 1.0], [1.0, 0.0]]}}]
    sc, core = _engine("paper-rl-v0", perturbations=markov)  # dt = 0.05: 4 steps of dwell, then it must move
    seen = []
    for _ in range(40):
        core.step(np.zeros((1, 4, 5)))
        seen.append(int(core.graph[0]))
    assert seen[:8] == [0, 0, 0, 1, 1, 1, 1, 0]
    random_chain = [{"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "markov", "dwell_s": 0.25,
                                                              "transition": [[0.5, 0.5], [0.5, 0.5]]}}]
    sc, core = _engine("paper-rl-v0", batch=8, perturbations=random_chain)
    ids = [core.graph.copy()]  # the graph of the first observation, t = 0
    for _ in range(300):
        core.step(np.zeros((8, 4, 5)))
        ids.append(core.graph.copy())
    for series in np.array(ids).T:
        change = np.flatnonzero(np.diff(series)) + 1
        runs = np.diff(np.r_[0, change])
        assert change.size > 5 and runs.min() >= 5  # 0.25 s = 5 steps


def test_only_current_neighbours_are_visible_under_switching():
    periodic = [{"kind": "switching_topology", "params": {"graphs": SPLIT, "period_s": 0.05}}]
    sc, core = _engine("paper-rl-v0", perturbations=periodic)
    lay = core.observer.layout
    for step in range(4):
        graph = int(core.graph[0])
        neighbours = {0: [1], 1: [0], 2: [3], 3: [2]} if graph == 0 else {0: [2], 1: [3], 2: [0], 3: [1]}
        for i in range(4):
            strangers = [j for j in range(4) if j != i and j not in neighbours[i]]
            before = core.observe()[0, i].copy()
            saved = core.rows.copy()
            core.rows[0, strangers] += 100.0
            assert np.array_equal(core.observe()[0, i], before), (step, i)
            core.rows[...] = saved
        v = lay.unpack(core.observe()[0])
        assert v["pinning_weight"][:, 0].tolist() == SPLIT[graph]["pinning"]
        core.step(np.zeros((1, 4, 5)))


UNEVEN = [{"edges": [[0, 1], [1, 2], [2, 3]], "pinning": [1.0, 0.0, 0.0, 0.0]},
          {"edges": [[0, 1]], "pinning": [0.0, 0.0, 1.0, 1.0]}]


@pytest.mark.parametrize("channel", [{"kind": "delay", "params": {"mode": "time_varying", "max_steps": 3}},
                                     {"kind": "packet_loss", "params": {"p": 0.4}}])
def test_a_slot_shows_only_what_its_current_neighbour_sent_under_switching(channel):
    """Graphs of different degrees: a slot that is padding in the current graph shows zeros (not what the
    neighbour of the last graph sent), and a real slot shows its current sender's [y_j, m_j] of age steps ago."""
    switching = {"kind": "switching_topology", "params": {"graphs": UNEVEN, "period_s": 0.03}}
    sc, core = _engine("paper-rl-v0", perturbations=[switching, channel])
    lay, f = core.observer.layout, core.layout.row_fields
    p = sc.agent.p
    rng = np.random.default_rng(3)

    def sending():  # what every follower sends now, [y_j, m_j] (N, p + k)
        return np.concatenate([core.rows[0, :, f["y"]:f["y"] + p], core.messages[0]], axis=1)

    sent = [sending()]
    for k in range(1, 40):
        core.step(rng.uniform(-1, 1, (1, 4, core.act_dim)))
        sent.append(sending())
        v = lay.unpack(core.observe()[0])
        senders = core.layout.senders[core.graph[0]]
        shown = np.concatenate([v["neighbor_output"], v["neighbor_message"]], axis=-1)
        padding = senders < 0
        assert not shown[padding].any() and not v["neighbor_age"][padding].any(), k
        assert not v["neighbor_delivered"][padding].any(), k
        for i, d in zip(*np.nonzero(core.channel.sender[0] >= 0)):
            assert core.channel.sender[0, i, d] == senders[i, d], (k, i, d)
            age = int(v["neighbor_age"][i, d])
            assert np.array_equal(shown[i, d], sent[k - age][senders[i, d]]), (k, i, d)


def test_noise_follows_the_current_graph_under_switching():
    """The leader block is noisy for the followers pinned in the current graph and exactly 0 for the others;
    a slot that is padding in the current graph stays exactly 0; real slots and pinned followers are noisy."""
    noise = {"kind": "measurement_noise", "params": {"std_neighbor": 0.1, "std_leader": 0.1, "bias_neighbor": 0.3}}
    switching = {"kind": "switching_topology", "params": {"graphs": UNEVEN, "period_s": 0.03}}
    sc, core = _engine("paper-rl-v0", batch=2, perturbations=[switching, noise])
    lay, f = core.observer.layout, core.layout.row_fields
    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(12):
        core.step(rng.uniform(-1, 1, (2, 4, core.act_dim)))
        for b in range(2):
            g = int(core.graph[b])
            seen.add(g)
            v = lay.unpack(core.observe()[b])
            pinned, mask = core.layout.pinning[g] > 0, core.layout.neighbors[g][2]
            assert np.all(v["leader"][~pinned] == 0) and np.all(v["leader"][pinned] != core.x0[b])
            assert np.all(v["neighbor_output"][~mask] == 0)
            truth = core.rows[b, core.layout.senders[g], f["y"]:f["y"] + sc.agent.p]  # (N, D, p)
            assert np.all(v["neighbor_output"][mask] != truth[mask])
    assert seen == {0, 1}


# ----- identities and invariance --------------------------------------------------------------------------


@pytest.mark.parametrize("zero", [
    {"kind": "measurement_noise", "params": {}}, {"kind": "delay", "params": {"steps": 0}},
    {"kind": "packet_loss", "params": {"p": 0.0}},
    {"kind": "switching_topology", "params": {"graphs": [{"edges": [[0, 1], [0, 2], [1, 3], [2, 3]],
                                                          "pinning": [1.0, 0.0, 0.0, 0.0]}]}},
    {"kind": "actuator_fault", "params": {"rho": 1.0}}, {"kind": "actuator_fault", "params": {"mode": "bias"}},
    {"kind": "exosystem_mismatch", "params": {"frequency_scale": 1.0}},
    {"kind": "exosystem_mismatch", "params": {"mode": "matrix", "Phi": [[0.0, 1.0], [-1.0, 0.0]]}}])
def test_zero_intensity_is_bit_identical_to_the_unperturbed_scenario(zero):
    _, clean = _engine("paper-distributed-v0", batch=3)
    sc, pert = _engine("paper-distributed-v0", batch=3, perturbations=[zero])
    o1, r1, x1 = _drive(clean, 200)
    o2, r2, x2 = _drive(pert, 200)
    assert np.array_equal(r1, r2) and np.array_equal(x1, x2)
    assert np.array_equal(o1, o2[..., : o1.shape[-1]])  # the channel blocks (age, delivered) come last


def test_all_four_families_are_bit_identical_alone_and_in_a_batch_of_64():
    sc, alone = _engine("paper-rl-v0", seeds=[7], perturbations=ALL_FOUR)
    _, batch = _engine("paper-rl-v0", batch=64, seeds=[100 + b if b != 21 else 7 for b in range(64)],
                       perturbations=ALL_FOUR)
    rng = np.random.default_rng(0)
    for _ in range(500):
        a = rng.uniform(-1, 1, (64, 4, 5))
        one, many = alone.step(a[21:22]), batch.step(a)
        assert np.array_equal(one[0][0], many[0][21]) and np.array_equal(one[1][0], many[1][21])


def test_the_channel_and_sensing_stages_give_the_same_in_blocks_of_one_env(monkeypatch):
    seeds = [3, 1, 4, 1, 5, 9, 2, 6]
    _, whole = _engine("paper-rl-v0", batch=8, seeds=seeds, perturbations=ALL_FOUR)
    monkeypatch.setattr(core_module, "BLOCK_BYTES", 1)
    _, split = _engine("paper-rl-v0", batch=8, seeds=seeds, perturbations=ALL_FOUR)
    assert len(split._blocks) == 8 and len(whole._blocks) == 1
    for a, b in zip(_drive(whole, 300), _drive(split, 300)):
        assert np.array_equal(a, b)


@dataclass(frozen=True)
class _JitterParams:
    std: float = 0.0
    bias: float = 0.0


class _Jitter(Perturbation):
    """A kind written in numpy, as a user would add one: noise on the time entry, a bias on every input."""

    kind, stage, Params = "test_jitter", "sensing", _JitterParams

    def sensing(self, ctx):
        column = ctx.observation.slices["time"].start
        ctx.obs[ctx.envs, :, column] += self.params.std * ctx.normal(self.stream, (ctx.agents,))


class _Bias(Perturbation):
    kind, stage, Params = "test_bias", "action", _JitterParams

    def action(self, ctx):
        ctx.u += self.params.bias


def test_a_kind_written_in_numpy_plugs_into_the_seam(monkeypatch):
    for cls in (_Jitter, _Bias):
        monkeypatch.setitem(perturbation_base._KINDS, cls.kind, cls)
    both = [{"kind": "test_jitter", "params": {"std": 0.1}}, {"kind": "test_bias", "params": {"bias": 0.5}}]
    _, clean = _engine("paper-rl-v0", batch=4)
    _, zero = _engine("paper-rl-v0", batch=4, perturbations=[{"kind": "test_jitter", "params": {}}])
    assert all(np.array_equal(a, b) for a, b in zip(_drive(clean, 50), _drive(zero, 50)))
    _, whole = _engine("paper-rl-v0", batch=4, perturbations=both)
    monkeypatch.setattr(core_module, "BLOCK_BYTES", 1)
    _, split = _engine("paper-rl-v0", batch=4, perturbations=both)
    (o1, r1, _), (o2, r2, _) = _drive(whole, 50), _drive(split, 50)
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    time = whole.observer.layout.slices["time"].start
    jitter = o1[1:, :, :, time] - whole.scenario.dt * np.arange(1, 51)[:, None, None]
    assert 0.05 < jitter.std() < 0.2 and len(np.unique(jitter)) == jitter.size  # per env, agent and step
    assert np.array_equal(whole.u_normalized, clean.u_normalized + 0.5)  # the same actions, biased after saturation


def test_an_env_reset_in_the_middle_of_a_batch_keeps_nothing_of_its_last_episode():
    """Ring, receiver slots, loss chains, switching clocks and delays all start anew: env 2 of a running batch,
    reset with seed 7, goes on exactly like a fresh env reset with seed 7."""
    _, batch = _engine("paper-rl-v0", batch=4, seeds=[1, 2, 3, 4], perturbations=ALL_FOUR)
    _drive(batch, 120, seed=5)
    batch.reset(episode_rng(7), env_ids=[2])
    _, fresh = _engine("paper-rl-v0", seeds=[7], perturbations=ALL_FOUR)
    assert np.array_equal(batch.observe()[2], fresh.observe()[0])
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1, 1, (4, 4, 5))
        many, one = batch.step(a), fresh.step(a[2:3])
        assert np.array_equal(many[0][2], one[0][0]) and np.array_equal(many[1][2], one[1][0])


def _digest(scenario_id, perturbations, steps):
    _, core = _engine(scenario_id, batch=2, perturbations=perturbations)
    obs, rewards, _ = _drive(core, steps)
    return hashlib.sha256(obs.tobytes() + rewards.tobytes()).hexdigest()


def test_perturbed_trajectories_are_the_same_in_another_process():
    code = ("import json, sys; from tests.test_perturbations import _digest, ALL_FOUR; "
            "print(_digest('paper-rl-v0', ALL_FOUR, 200))")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert other == _digest("paper-rl-v0", ALL_FOUR, 200)


def test_copies_of_a_perturbed_engine_go_on_exactly_like_the_original():
    _, core = _engine("paper-rl-v0", batch=2, perturbations=ALL_FOUR)
    _drive(core, 17)
    for clone in (copy.deepcopy(core), pickle.loads(pickle.dumps(core))):
        assert np.array_equal(_drive(copy.deepcopy(core), 30)[0], _drive(clone, 30)[0])


# ----- baselines under every family -------------------------------------------------------------------------


@pytest.mark.parametrize("scenario_id", PERTURBED)
@pytest.mark.parametrize("policy", ["observer-smc", "static-consensus", "oracle"])
def test_baselines_run_on_every_perturbed_scenario(scenario_id, policy):
    sc = ftmas_env.get_scenario(scenario_id, horizon=2.0)
    (m,) = rollout(sc, make_policy(policy, sc), seeds=[20_000]).metrics
    assert np.isfinite(m["return"]) and m["episode_length"] > 0
    if policy == "oracle":
        assert m["ftb_satisfied"]  # the ceiling reads the true global state: no perturbation reaches it


def _periodic_graphs(scenario, period_s, steps, **overrides):
    """The graph index of the first observation and after each of ``steps`` steps, read from the engine."""
    switching = [{"kind": "switching_topology", "params": {"graphs": SPLIT, "period_s": period_s}}]
    _, core = _engine(scenario, perturbations=switching, **overrides)
    graphs = [int(core.graph[0])]
    for _ in range(steps):
        core.step(np.zeros((1, core.N, core.act_dim)))
        graphs.append(int(core.graph[0]))
    return graphs


def test_periodic_switching_follows_floor_t_over_period_when_the_period_is_no_whole_number_of_steps():
    graphs = _periodic_graphs("paper-rl-v0", 0.125, 200, dt=0.01)
    assert graphs == [(k * 8 // 100) % 2 for k in range(201)]  # floor(k * 0.01 / 0.125) in exact integers
    assert np.flatnonzero(np.diff(graphs))[:3].tolist() == [12, 24, 37]  # changes at steps 13, 25, 38


def test_periodic_switching_of_whole_steps_is_unchanged():
    graphs = _periodic_graphs("paper-switching-v0", 0.5, 400)
    changes = (np.flatnonzero(np.diff(graphs)) + 1).tolist()
    assert changes == [50, 100, 150, 200, 250, 300, 350, 400]
    assert graphs == [(k // 50) % 2 for k in range(401)]


# ----- specs refused at validation: wrong types, overflowing values, parameters of another mode ------------
MARKOV = {"graphs": SPLIT, "mode": "markov", "transition": [[0.5, 0.5], [0.5, 0.5]]}


@pytest.mark.parametrize("spec, match", [
    ({"kind": ["delay"], "params": {}},
     r"kind must be a string, one of actuator_fault, delay, .*got \['delay'\] \(list\)"),
    ({"kind": 5, "params": {}}, r"kind must be a string.*got 5 \(int\)"),
    ({"kind": None}, r"kind must be a string.*got None \(NoneType\)"),
    ({"kind": "switching_topology", "params": {"graphs": SPLIT, "period_s": 1e300}},
     r"period_s = 1e\+300 s is 2e\+301 steps of dt = 0.05 s, more than a step counter holds"),
    ({"kind": "switching_topology", "params": {**MARKOV, "dwell_s": 1e300}}, r"dwell_s = 1e\+300 s is 2e\+301 steps"),
    ({"kind": "measurement_noise", "params": {"bias_own": 3.5e38}}, r"bias_own = 3.5e\+38 .*half the largest float32"),
    ({"kind": "measurement_noise", "params": {"std_neighbor": 1e308}}, r"std_neighbor = 1e\+308 .*float32"),
    ({"kind": "measurement_noise", "params": {"bias_leader": -1e308}}, r"bias_leader = -1e\+308 .*float32"),
    ({"kind": "switching_topology", "params": {**MARKOV, "transition": [["0.5", "0.5"], ["0.5", "0.5"]]}},
     "transition must be a 2 x 2 matrix"),
    ({"kind": "switching_topology", "params": {**MARKOV, "transition": [[True, False], [False, True]]}},
     "transition must be a 2 x 2 matrix"),
    ({"kind": "delay", "params": {"max_steps": 50}},
     r"\(delay\): max_steps is a parameter of mode 'random_per_link' or 'time_varying', not of mode 'fixed' "
     r"\(the default\): set mode to 'random_per_link' or 'time_varying', or remove max_steps"),
    ({"kind": "delay", "params": {"mode": "fixed", "steps": 2, "min_steps": 0}},
     r"min_steps is a parameter of mode 'random_per_link' or 'time_varying', not of mode 'fixed':"),
    ({"kind": "delay", "params": {"mode": "random_per_link", "steps": 3, "max_steps": 5}},
     r"steps is a parameter of mode 'fixed', not of mode 'random_per_link': set mode to 'fixed', or remove steps"),
    ({"kind": "delay", "params": {"mode": "time_varying", "steps": 0, "max_steps": 3}},
     "steps is a parameter of mode 'fixed', not of mode 'time_varying'"),
    ({"kind": "switching_topology", "params": {"graphs": SPLIT, "transition": [[0.5, 0.5], [0.5, 0.5]]}},
     r"transition is a parameter of mode 'markov', not of mode 'periodic' \(the default\)"),
    ({"kind": "switching_topology", "params": {"graphs": SPLIT, "mode": "periodic", "dwell_s": 0.0}},
     "dwell_s is a parameter of mode 'markov', not of mode 'periodic':"),
    ({"kind": "switching_topology", "params": {**MARKOV, "period_s": 1.0}},
     "period_s is a parameter of mode 'periodic', not of mode 'markov'"),
    ({"kind": "packet_loss", "params": {"p_bad_to_good": 0.5}},
     r"p_bad_to_good is a parameter of model 'gilbert_elliott', not of model 'bernoulli' \(the default\)"),
    ({"kind": "packet_loss", "params": {"model": "bernoulli", "p": 0.1, "loss_bad": 1.0}},
     "loss_bad is a parameter of model 'gilbert_elliott'"),
    ({"kind": "packet_loss", "params": {"model": "gilbert_elliott", "p": 0.2}},
     "p is a parameter of model 'bernoulli', not of model 'gilbert_elliott': set model to 'bernoulli', or remove p"),
])
def test_bad_values_and_parameters_of_another_mode_are_refused_when_the_scenario_is_built(spec, match):
    with pytest.raises(ScenarioError, match=match):
        ftmas_env.get_scenario("paper-rl-v0", perturbations=[spec])


def test_a_parameter_of_another_mode_is_refused_in_a_sweep_before_anything_runs():
    with pytest.raises(ScenarioError, match="max_steps is a parameter of mode 'random_per_link'"):
        perturbed_overrides("chain3-delay-v0", "delay", "max_steps", 5)
    with pytest.raises(ScenarioError, match="p_good_to_bad is a parameter of model 'gilbert_elliott'"):
        perturbed_overrides("chain3-v0", "packet_loss", "p_good_to_bad", 0.2)
    overrides = perturbed_overrides("chain3-v0", "packet_loss", "p", 0.2)  # bernoulli by default
    assert overrides == {"perturbations": [{"kind": "packet_loss", "params": {"p": 0.2}}]}


def test_the_noise_bound_follows_the_observation_dtype_and_what_it_admits_stays_finite():
    loud = [{"kind": "measurement_noise", "params": {"bias_own": 1e37, "std_own": 1e36, "std_leader": 1e36}}]
    _, core = _engine("paper-rl-v0", perturbations=loud)
    assert np.all(np.isfinite(_drive(core, 5)[0].astype(np.float32)))
    louder = [{"kind": "measurement_noise", "params": {"bias_own": 2e38}}]
    with pytest.raises(ScenarioError, match=r"half the largest float32 \(1.7e\+38\)"):
        ftmas_env.get_scenario("paper-rl-v0", perturbations=louder)
    assert ftmas_env.get_scenario("paper-rl-v0", observation_dtype="float64", perturbations=louder).perturbations
    with pytest.raises(ScenarioError, match=r"half the largest float64"):
        ftmas_env.get_scenario("paper-rl-v0", observation_dtype="float64",
                               perturbations=[{"kind": "measurement_noise", "params": {"bias_own": 1e308}}])


def test_every_registered_scenario_and_shipped_sweep_still_builds():
    from benchmarks.sweep import SHIPPED

    for scenario_id in ftmas_env.list_scenarios():
        ftmas_env.get_scenario(scenario_id)
    for spec in SHIPPED:
        for value in spec.values:
            ftmas_env.get_scenario(spec.scenario,
                                   **perturbed_overrides(spec.scenario, spec.kind, spec.param, value))


@pytest.mark.parametrize("edges", [5, "01", [[0, 1], 7]])
def test_switching_edges_that_are_no_edge_list_are_a_scenario_error(edges):
    from ftmas_env.errors import ScenarioError

    graphs = [{"edges": edges, "pinning": [1.0, 1.0, 1.0, 1.0]}]
    with pytest.raises(ScenarioError, match=r"perturbations\[0\]\.params\.graphs\[0\]"):
        ftmas_env.get_scenario("paper-rl-v0", perturbations=[{"kind": "switching_topology", "params": {
            "graphs": graphs, "mode": "periodic", "period_s": 1.0}}])


def test_an_exosystem_mismatch_simulates_the_true_phi_and_leaves_the_policies_the_nominal_one():
    """w_i(t) = e^{s Phi t} w_i(0) at every step, the followers against solve_ivp with the true Phi, the nominal Phi in
    the scenario (what every policy reads), and a scale of 1 bit-identical to the unperturbed scenario."""
    from scipy.integrate import solve_ivp
    from scipy.linalg import expm

    spec = [{"kind": "exosystem_mismatch", "params": {"mode": "frequency", "frequency_scale": 2.0}}]
    sc, core = _engine("chain3-v0", batch=2, perturbations=spec)
    assert np.array_equal(sc.agent.Phi, ftmas_env.get_scenario("chain3-v0").agent.Phi) and core._fused is not None
    a = sc.agent
    w0, x0 = core.w[0, 2].copy(), core.x[0, 2].copy()
    u = 0.3
    for k in range(1, 51):
        core.step(np.full((2, sc.n_agents, sc.action_dim), u / sc.u_max))
        assert np.allclose(core.w[0, 2], expm(2.0 * a.Phi * k * sc.dt) @ w0, rtol=0, atol=1e-12)
    flow = solve_ivp(lambda t, z: np.r_[a.A @ z[:3] + a.B[:, 0] * u + a.F @ z[3:], 2.0 * a.Phi @ z[3:]],
                     (0, 50 * sc.dt), np.r_[x0, w0], rtol=1e-12, atol=1e-12)
    assert np.allclose(core.x[0, 2], flow.y[:3, -1], rtol=0, atol=1e-9)
    same = [{"kind": "exosystem_mismatch", "params": {"frequency_scale": 1.0}}]
    _, mismatched = _engine("chain3-v0", batch=3, perturbations=same)
    _, nominal = _engine("chain3-v0", batch=3)
    rng = np.random.default_rng(1)
    for _ in range(20):
        act = rng.uniform(-1, 1, (3, sc.n_agents, sc.action_dim))
        got, want = mismatched.step(act), nominal.step(act)
        assert all(np.array_equal(g, w) for g, w in zip(got[:4], want[:4]))


@pytest.mark.parametrize("params, match", [
    ({"frequency_scale": 0.0}, "frequency_scale must be"), ({"frequency_scale": -1.0}, "frequency_scale must be"),
    ({"mode": "matrix", "Phi": [[0.0, 1.0]]}, r"Phi must be an r x r = 2 x 2 matrix"),
    ({"mode": "matrix", "Phi": [[0.0, "a"], [1.0, 0.0]]}, r"Phi must be an r x r"),
    ({"mode": "matrix", "Phi": [[0.0, "1"], [-1.0, 0.0]]}, r"Phi must be an r x r"),
    ({"mode": "matrix", "Phi": [[False, 1.0], [-1.0, 0.0]]}, r"Phi must be an r x r"),
    ({"mode": "matrix", "Phi": [[0.1, 0.5], [-0.5, 0.1]]}, "eigenvalue with real part 0.1 > 0"),
    ({"mode": "matrix", "frequency_scale": 2.0, "Phi": [[0.0, 1.0], [-1.0, 0.0]]}, "frequency_scale is a parameter"),
    ({"mode": "spectral"}, "exosystem_mismatch.mode must be one of"), ({"mode": "matrix"}, "mode 'matrix' needs Phi")])
def test_a_bad_exosystem_mismatch_is_refused(params, match):
    with pytest.raises(ScenarioError, match=match):
        ftmas_env.get_scenario("chain3-v0", perturbations=[{"kind": "exosystem_mismatch", "params": params}])
