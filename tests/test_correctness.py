"""Right answers or clear errors: copies, the design cache, validation, rejected calls, seeds, the protocol."""

import copy
import json
import pickle
import subprocess
import sys
import warnings

import numpy as np
import pytest

import ftmas_env
from baselines import ObserverSMCPolicy, RandomPolicy, StaticConsensusPolicy, ZeroPolicy
from ftmas_env import design
from ftmas_env.centralized import CentralizedFTMASEnv
from ftmas_env.errors import ActionError, FTMASError, ModelError, OptionError, ScenarioError, TopologyError
from ftmas_env.metrics import EPISODE_METRICS
from ftmas_env.policy import rollout
from ftmas_env.scenario import scenario_from_dict
from ftmas_env.seeding import HELD_OUT_SEEDS, SUITE_SEED_START, episode_rng, training_rng
from ftmas_env.systems import AgentModel, is_stabilizable

# ----- 2. copies and pickles of every face -------------------------------------------------------------


def _same(a, b):
    return json.dumps(a, default=lambda x: np.asarray(x).tolist(), sort_keys=True) == json.dumps(
        b, default=lambda x: np.asarray(x).tolist(), sort_keys=True)


def _drive_parallel(env, k=5):
    out = []
    for step in range(k):
        out.append(env.step({a: np.full(env.action_space(a).shape, 0.1 * step, np.float32) for a in env.agents}))
    return out


def _drive_aec(env, k=12):
    out = []
    for step in range(k):
        env.step(np.full(env.action_space(env.agent_selection).shape, 0.05 * step, np.float32))
        out.append((env.agent_selection, env.observe(env.agent_selection), env.rewards))
    return out


def _drive_centralized(env, k=5):
    return [env.step(np.full(env.action_space.shape, 0.1 * step, np.float32))[:4] for step in range(k)]


def _drive_vec(venv, k=5):
    out = []
    for step in range(k):
        venv.step_async(np.full((venv.num_envs, venv.action_space.shape[0]), 0.1 * step, np.float32))
        out.append(venv.step_wait()[:3])
    return out


def _drive_core(core, k=5):
    return [core.step(np.full((core.B, core.N, core.act_dim), 0.1 * step))[:4] for step in range(k)]


def _faces():
    par = ftmas_env.parallel_env("paper-rl-v0")
    par.reset(seed=0)
    aec = ftmas_env.env("paper-rl-v0")
    aec.reset(seed=0)
    cen = CentralizedFTMASEnv("paper-rl-v0")
    cen.reset(seed=0)
    vec = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=0)
    vec.reset()
    core = ftmas_env.BatchedFTMAS(ftmas_env.get_scenario("paper-rl-v0"), batch_size=3)
    core.reset(np.random.default_rng(0))
    return {"parallel": (par, _drive_parallel), "aec": (aec, _drive_aec), "centralized": (cen, _drive_centralized),
            "vec": (vec, _drive_vec), "batched": (core, _drive_core)}


@pytest.mark.parametrize("face", ["parallel", "aec", "centralized", "vec", "batched"])
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_behave_exactly_like_the_original(face, how):
    env, drive = _faces()[face]
    drive(env, 2)  # a copy taken mid-episode
    clone = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    mine, theirs = drive(env), drive(clone)
    assert _same(mine, theirs)
    if face == "batched":
        assert np.all(clone.time > 0) and np.shares_memory(clone.x, clone.buffer)


# ----- 3. the design cache ----------------------------------------------------------------------------


def test_design_cache_keys_on_the_whole_graph_and_the_solver():
    one = ftmas_env.get_scenario("paper-large-v0", n_agents=2500, seed=1)
    three = ftmas_env.get_scenario("paper-large-v0", n_agents=2500, seed=3)
    # the same weights, another structure
    assert one.topology.adjacency.data.tobytes() == three.topology.adjacency.data.tobytes()
    d1 = design.design_for(one)
    d3 = design.design_for(three)
    design._DESIGNS.clear()
    fresh = design.design_for(three)
    assert d3.T1_bound == fresh.T1_bound != d1.T1_bound
    sc = ftmas_env.get_scenario("paper-v0")
    default = design.design_for(sc)
    named = design.design_for(sc, solver="CLARABEL")
    assert named is not default and named is design.design_for(sc, solver="CLARABEL")
    assert design.design_for(sc.replace(id="renamed-v0")).scenario_id == "renamed-v0"
    with pytest.raises(OptionError, match="solver"):
        design.design_for(sc, solver="MOSEK-9")


def test_cached_designs_are_read_only_and_the_cache_is_bounded(monkeypatch):
    sc = ftmas_env.get_scenario("paper-v0")
    d = design.design_for(sc)
    with pytest.raises(ValueError, match="read-only"):
        d.observer.P1[0, 0] = 1.0
    with pytest.raises(TypeError):
        d.sliding.lmi_max_eig["(39)"] = 1.0
    assert pickle.loads(pickle.dumps(d)).to_dict() == d.to_dict()
    monkeypatch.setattr(design._DESIGNS, "maxsize", 2)
    for eta in (0.1, 0.2, 0.3, 0.4):
        design.design_for(sc, eta=eta)
    assert len(design._DESIGNS) == 2


# ----- 4. validation of scenarios ---------------------------------------------------------------------


def _paper():
    return json.loads(json.dumps(ftmas_env.get_scenario("paper-distributed-v0").to_dict()))


def _set(d, path, value):
    *head, last = path
    for key in head:
        d = d[key]
    d[last] = value


@pytest.mark.parametrize("path, value, match", [
    (("init", "w0", 0), float("nan"), r"init.w0\[0\]"),
    (("ftb", "delta"), float("nan"), "ftb.delta"),
    (("ftb", "T"), float("inf"), "ftb.T"),
    (("reward", "effort_weight"), float("nan"), "reward.effort_weight"),
    (("reward", "violation_penalty"), float("nan"), "reward.violation_penalty"),
    (("init", "follower_halfwidth"), float("inf"), "init.follower_halfwidth"),
    (("agent", "A", 1, 2), float("nan"), r"agent.A\[1\]\[2\]"),
    (("leader", "gamma_map", 0, 1, 0), float("inf"), r"leader.gamma_map\[0\]\[1\]\[0\]"),
    (("topology", "edges", 0, 2), float("nan"), r"topology.edges\[0\]\[2\]"),
    (("topology", "positions", 1, 0), float("nan"), r"topology.positions\[1\]\[0\]"),
    (("dt",), "0.05", "dt must be a real number"),
    (("info", "message_size"), 2.5, "info.message_size must be an integer"),
])
def test_non_finite_and_mistyped_numbers_are_rejected_with_their_path(path, value, match):
    d = _paper()
    _set(d, path, value)
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(d)


def test_unknown_keys_at_every_level_are_named_with_a_close_match():
    d = _paper()
    d["rewards"] = d.pop("reward")
    with pytest.raises(ScenarioError, match=r"'rewards'.*did you mean 'reward'.*valid keys"):
        scenario_from_dict(d)
    d = _paper()
    d["info"]["mesage_size"] = 4
    with pytest.raises(ScenarioError, match=r"'mesage_size' in scenario section 'info'.*'message_size'"):
        scenario_from_dict(d)
    d = _paper()
    d["topology"]["pinnning"] = d["topology"]["pinning"]
    with pytest.raises(ScenarioError, match="pinnning"):
        scenario_from_dict(d)


@pytest.mark.parametrize("section, key", [("topology", "pinning"), ("agent", "Phi"), ("ftb", "c2"), ("", "dt")])
def test_missing_keys_are_named(section, key):
    d = _paper()
    (d[section] if section else d).pop(key)
    with pytest.raises(ScenarioError, match=f"lacks.*'{key}'"):
        scenario_from_dict(d)


def test_duplicate_self_loop_and_non_integer_edges_are_rejected():
    for edges, match in (([[0, 1], [1, 0], [1, 2], [2, 3]], "repeats edge 0"), ([[0, 1], [1, 1]], "self-loop"),
                         ([[0, 1.5], [1, 2]], "integers"), ([[0, "1"]], "integers"), ([[0, 9]], "out of range"),
                         ([[0, 1, -1.0]], "finite number > 0"), ([[0]], r"\[i, j\]")):
        d = _paper()
        d["topology"]["edges"] = edges
        with pytest.raises(TopologyError, match=match):
            scenario_from_dict(d)
    d = _paper()
    d["topology"]["edges"] = [[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]]  # integer-valued floats are integers
    assert scenario_from_dict(d).topology.adjacency.nnz == 6
    with pytest.raises(TopologyError, match="integers"):
        ftmas_env.graphs.from_edges(4, [(0, 1), (1, 2), (2, 3)], pinned=[0.5])


def test_sizes_that_do_not_fit_are_refused_before_allocating():
    with pytest.raises(ScenarioError, match="GiB"):
        ftmas_env.get_scenario("chain3-large-v0", n_agents=10**9)
    with pytest.raises(OptionError, match="GiB.*batch_size"):
        ftmas_env.BatchedFTMAS(ftmas_env.get_scenario("paper-v0"), batch_size=10**9)
    d = _paper()
    d["topology"]["n_agents"] = 10**12
    with pytest.raises(ScenarioError, match="GiB"):
        scenario_from_dict(d)
    with pytest.raises(ScenarioError, match="steps"):
        ftmas_env.get_scenario("paper-v0", dt=1e-12)


def test_parse_errors_name_the_file(tmp_path):
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"dt": 0.1,,}')
    with pytest.raises(ScenarioError, match=r"bad.json is not valid JSON.*line 1"):
        ftmas_env.get_scenario(str(bad_json))
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("dt: [0.1\nhorizon: 2\n")
    with pytest.raises(ScenarioError, match="bad.yaml is not valid YAML"):
        ftmas_env.get_scenario(str(bad_yaml))
    deep = tmp_path / "deep.json"
    d = _paper()
    d["agent"]["F"][1][0] = float("nan")
    deep.write_text(json.dumps(d))
    with pytest.raises(ScenarioError, match=r"deep.json: agent.F\[1\]\[0\]"):
        ftmas_env.parallel_env(str(deep))


def test_unknown_ids_suggest_the_closest_ones():
    with pytest.raises(ScenarioError, match="did you mean 'paper-v0'"):
        ftmas_env.get_scenario("paper-v1")
    with pytest.raises(ScenarioError, match="did you mean 'c2'"):
        ftmas_env.get_scenario("paper-v0", c3=5.0)
    from baselines import make_policy

    with pytest.raises(OptionError, match="did you mean 'observer-smc'"):
        make_policy("observer_smc", "paper-v0")


def test_every_input_error_is_an_ftmas_error():
    for cls in (ActionError, ModelError, OptionError, ScenarioError, TopologyError):
        assert issubclass(cls, FTMASError)
    with pytest.raises(OptionError, match="eta"):
        ObserverSMCPolicy("paper-v0", eta=-1.0)
    with pytest.raises(OptionError, match="scale"):
        RandomPolicy("paper-v0", scale=2.0)


def test_action_errors_name_the_agent_and_the_fix():
    env = ftmas_env.parallel_env("paper-v0")
    env.reset(seed=0)
    actions = {a: np.zeros(5, np.float32) for a in env.agents}
    actions["follower_2"] = [0.0, [1.0, 2.0], 0, 0, 0]
    with pytest.raises(ActionError, match="follower_2"):
        env.step(actions)
    actions["follower_2"] = ["a"] * 5
    with pytest.raises(ActionError, match="follower_2 must be an array of 5 real numbers"):
        env.step(actions)
    actions["follower_2"] = [0.0, 0.0, 2e6, 0.0, 0.0]  # beyond action_bound: found by the engine, named by the face
    with pytest.raises(ActionError, match="^action of follower_2 has the entry 2e[+]06 beyond action_bound; every "
                                          "entry must be finite") as raised:
        env.step(actions)
    assert (raised.value.env, raised.value.agent) == (0, 2)
    joint = CentralizedFTMASEnv("paper-v0")
    joint.reset(seed=0)
    bad = np.zeros(joint.action_space.shape)
    bad[3 * 5 + 1] = np.inf
    with pytest.raises(ActionError, match="^action of the block of follower_3 has a NaN or inf entry"):
        joint.step(bad)
    venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=0)
    venv.reset()
    venv.step_async(np.zeros((3, 5), np.float32))
    with pytest.raises(ActionError, match=r"\(num_envs \* N, 5\) = \(8, 5\)"):
        venv.step_wait()
    with pytest.raises(OptionError, match="record_every"):
        rollout("paper-rl-v0", ZeroPolicy("paper-rl-v0"), seeds=[0], record_every=0)
    with pytest.raises(OptionError, match="seeds"):
        rollout("paper-rl-v0", ZeroPolicy("paper-rl-v0"), seeds=[-1])


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "ftmas_env.cli", *args], capture_output=True, text=True, timeout=300)


def test_cli_user_errors_are_one_line_and_exit_non_zero(tmp_path):
    for args, text in ((["show", "paper-v9"], "did you mean 'paper-v0'"),
                       (["train", "ppo", "--scenario", "paper-rl-v0", "--timesteps", "-5", "--out",
                         str(tmp_path / "a")], "timesteps must be an integer >= 1"),
                       (["train", "ppo", "--resume", str(tmp_path / "missing.zip"), "--out", str(tmp_path / "b")],
                        "no such checkpoint"),
                       (["evaluate", "--policy", "zero", "--scenario", "paper-rl-v0", "--seeds", "-3"], "seeds[0]")):
        proc = _cli(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ftmas: error:") and text in lines[0], (args, proc.stderr)
    assert not (tmp_path / "a").exists()


def test_cli_is_quiet_on_a_closed_pipe():
    proc = subprocess.run(f"{sys.executable} -m ftmas_env.cli show paper-large-v0 | head -n 1", shell=True,
                          capture_output=True, text=True, timeout=300)
    assert proc.stdout.strip() == "{" and proc.stderr == ""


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


# ----- 6. every result depends on its own seed only ----------------------------------------------------


@pytest.mark.parametrize("make", [ObserverSMCPolicy, StaticConsensusPolicy, RandomPolicy])
def test_an_episode_depends_only_on_its_own_seed(make):
    sc = ftmas_env.get_scenario("paper-rl-v0", horizon=2.0)
    alone = rollout(sc, make(sc), seeds=[10_000]).metrics[0]
    batch = rollout(sc, make(sc), seeds=[10_001, 10_000, 10_002]).metrics
    assert batch[1] == alone and batch[0] != alone


@pytest.mark.parametrize("scenario_id", ["paper-rl-v0", "chain3-v0"])
def test_the_engine_is_bit_identical_alone_and_in_a_batch_of_64(scenario_id):
    sc = ftmas_env.get_scenario(scenario_id)
    alone, batch = ftmas_env.BatchedFTMAS(sc, 1), ftmas_env.BatchedFTMAS(sc, 64)
    alone.reset(episode_rng(7))
    for b in range(64):
        batch.reset(episode_rng(7 if b == 37 else 100 + b), env_ids=[b])
    rng = np.random.default_rng(0)
    for _ in range(500):
        actions = rng.uniform(-1, 1, (64, sc.n_agents, sc.action_dim))
        one = alone.step(actions[37:38])
        many = batch.step(actions)
        assert np.array_equal(one[0][0], many[0][37]) and np.array_equal(one[1][0], many[1][37])
    assert np.array_equal(alone.state()[0], batch.state()[37])


def test_training_streams_never_start_like_evaluation_or_suite_episodes():
    from benchmarks.suite import SUITES
    from training.runs import EVAL_SEEDS

    eval_seeds = set(EVAL_SEEDS) | {s for suite in SUITES.values() for s in suite.seeds}
    assert set(EVAL_SEEDS) <= set(HELD_OUT_SEEDS)
    assert all(s >= SUITE_SEED_START for suite in SUITES.values() for s in suite.seeds)
    starts = {tuple(episode_rng(s).uniform(size=4)) for s in list(eval_seeds) + list(HELD_OUT_SEEDS[:200])}
    for run_seed in (0, 1, 10_000, 20_000):
        for b in range(16):
            assert tuple(training_rng(run_seed, b).uniform(size=4)) not in starts
    # the VecEnv draws from exactly these streams
    venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=10_000)
    venv.reset()
    core = ftmas_env.BatchedFTMAS(venv.scenario, batch_size=1)
    core.reset(episode_rng(10_000))
    assert not np.allclose(venv.core.x0[0], core.x0[0])
    core.reset(training_rng(10_000, 0))
    assert np.array_equal(venv.core.x0[0], core.x0[0])


# ----- 7. rank checks scale with the matrices ------------------------------------------------------------


def test_rank_checks_do_not_depend_on_units():
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1e-9]])
    assert is_stabilizable(A, B) and is_stabilizable(A * 1e6, B) and not is_stabilizable(A, np.zeros((3, 1)))
    model = AgentModel(A=A, B=B, C=[[1e-9, 0.0, 0.0]], F=np.zeros((3, 1)), Phi=[[0.0]])
    assert model.n == 3
    with pytest.raises(ModelError, match="not stabilizable"):
        AgentModel(A=np.diag([1.0, 2.0]), B=[[1.0], [0.0]], C=np.eye(2), F=np.zeros((2, 1)), Phi=[[0.0]])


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
