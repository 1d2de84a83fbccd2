"""Validation of scenarios and inputs: every bad input is an FTMASError naming the field and the fix."""

import json
import subprocess
import sys

import numpy as np
import pytest

import ftmas_env
from baselines import ObserverSMCPolicy, RandomPolicy, ZeroPolicy
from ftmas_env.centralized import CentralizedFTMASEnv
from ftmas_env.errors import ActionError, FTMASError, ModelError, OptionError, ScenarioError, TopologyError
from ftmas_env.policy import rollout
from ftmas_env.scenario import scenario_from_dict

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


@pytest.mark.parametrize("where", ["dt", "pinning"])
def test_an_integer_beyond_float64_is_named_not_a_traceback(where):
    d = ftmas_env.get_scenario("paper-v0").to_dict()
    if where == "dt":
        d["dt"] = 10**400
    else:
        d["topology"]["pinning"][2] = 10**400
    field = "dt" if where == "dt" else r"topology.pinning\[2\]"
    with pytest.raises(ScenarioError, match=rf"{field} is an integer of 401 digits, beyond float64"):
        scenario_from_dict(d)
