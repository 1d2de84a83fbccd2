"""The native SB3 VecEnv, PPO training, and the SB3Policy adapter."""

import csv
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import VecEnvWrapper  # noqa: E402

import ftmas_env  # noqa: E402
from ftmas_env.centralized import CentralizedFTMASEnv  # noqa: E402
from ftmas_env.errors import FTMASError, OptionError  # noqa: E402
from ftmas_env.policy import rollout  # noqa: E402
from ftmas_env.seeding import training_rng  # noqa: E402
from training import SB3Policy  # noqa: E402
from training.evaluate import main as evaluate_main  # noqa: E402
from training.interface import PolicyInterface  # noqa: E402
from training.rl import DEFAULTS, config_for, train  # noqa: E402
from training.runs import evaluate_model  # noqa: E402


def test_vec_env_shapes_and_contract():
    venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=3, seed=0)
    N = venv.n_agents
    assert venv.num_envs == 3 * N
    obs = venv.reset()
    assert obs.shape == (3 * N,) + venv.observation_space.shape and obs.dtype == np.float32
    obs, rew, dones, infos = venv.step(np.zeros((3 * N,) + venv.action_space.shape, np.float32))
    assert rew.shape == (3 * N,) and dones.shape == (3 * N,) and len(infos) == 3 * N
    assert venv.get_attr("scenario")[0].id == "paper-rl-v0"
    assert venv.env_is_wrapped(object) == [False] * (3 * N)
    venv.set_attr("message_scale", 2.0)
    assert venv.get_attr("message_scale", indices=[0]) == [2.0]
    assert venv.get_attr("n_agents", indices=[1, 2]) == [N, N]


def test_vec_env_matches_the_engine_slot_by_slot():
    venv = ftmas_env.make_vec_env("chain3-v0", num_envs=2, seed=4)
    obs = venv.reset()
    core = ftmas_env.BatchedFTMAS(venv.scenario, batch_size=2)
    for b in range(2):
        core.reset(training_rng(4, b), env_ids=[b])
    assert np.allclose(obs, core.observe().reshape(venv.num_envs, -1).astype(np.float32))


def test_seeding_is_deterministic():
    def run(seed):
        venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=seed)
        out = [venv.reset()]
        rng = np.random.default_rng(0)
        for _ in range(50):
            out.append(venv.step(rng.uniform(-1, 1, (venv.num_envs,) + venv.action_space.shape))[0])
        return np.array(out)

    assert np.array_equal(run(3), run(3))
    assert not np.allclose(run(3)[0], run(4)[0])


def test_terminal_observation_and_time_limit_flags():
    # truncation: the horizon is reached without a violation
    venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=0, horizon=0.5)
    venv.reset()
    zero = np.zeros((venv.num_envs,) + venv.action_space.shape, np.float32)
    for _ in range(10):
        obs, _, dones, infos = venv.step(zero)
    assert dones.all()
    assert all(info["TimeLimit.truncated"] is True for info in infos)
    term_obs = infos[0]["terminal_observation"]
    layout = ftmas_env.parallel_env("paper-rl-v0").observation_layout
    assert np.isclose(layout.unpack(term_obs)["time"][0], 0.5)
    assert np.isclose(layout.unpack(obs[0])["time"][0], 0.0)  # the env copy was reset
    # termination: the open-loop unstable chain violates FTB, which is not a time limit
    venv = ftmas_env.make_vec_env("chain3-v0", num_envs=1, seed=0)
    venv.reset()
    zero = np.zeros((venv.num_envs,) + venv.action_space.shape, np.float32)
    while True:
        _, _, dones, infos = venv.step(zero)
        if dones.any():
            break
    assert dones.all() and all(info["TimeLimit.truncated"] is False for info in infos)
    assert all("terminal_observation" in info for info in infos)


class _Recorder(VecEnvWrapper):
    """Keeps the raw rewards and infos that PPO received."""

    def __init__(self, venv):
        super().__init__(venv)
        self.rewards, self.infos = [], []

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        self.rewards.append(rew.copy())
        self.infos.append(infos)
        return obs, rew, dones, infos


def test_ppo_bootstraps_at_time_limits_and_not_at_violations():
    """A truncated step's reward in the rollout buffer gains gamma V(terminal obs); a terminated one does not."""
    venv = _Recorder(ftmas_env.make_vec_env("chain3-v0", num_envs=2, seed=0, horizon=0.3))
    # learning_rate 0: the update after the rollout leaves V as it was when the rollout was collected
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu", gamma=0.9, learning_rate=0.0)
    model.learn(total_timesteps=1)  # one rollout of 64 steps
    buf = model.rollout_buffer
    truncated_seen = 0
    for t, infos in enumerate(venv.infos[:64]):
        for slot, info in enumerate(infos):
            raw = venv.rewards[t][slot]
            if info.get("TimeLimit.truncated"):
                obs = model.policy.obs_to_tensor(info["terminal_observation"])[0]
                value = model.policy.predict_values(obs).item()
                assert buf.rewards[t, slot] == pytest.approx(raw + 0.9 * value, rel=1e-5, abs=1e-5)
                truncated_seen += 1
            else:
                assert buf.rewards[t, slot] == pytest.approx(raw, rel=1e-6)
    assert truncated_seen > 0
    # and a violation is a plain terminal step: no bootstrap
    venv2 = _Recorder(ftmas_env.make_vec_env("chain3-v0", num_envs=1, seed=0))
    model2 = PPO("MlpPolicy", venv2, n_steps=1024, batch_size=64, seed=0, device="cpu")
    model2.learn(total_timesteps=1)
    ends = [(t, s) for t, infos in enumerate(venv2.infos[:1024]) for s, i in enumerate(infos) if i]
    for t, s in ends:
        if not venv2.infos[t][s]["TimeLimit.truncated"]:
            assert model2.rollout_buffer.rewards[t, s] == pytest.approx(venv2.rewards[t][s], rel=1e-6)


def test_sb3_check_env_on_the_single_agent_view():
    check_env(CentralizedFTMASEnv("paper-rl-v0"), warn=False)


def test_render_through_the_vec_env():
    venv = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=0, render_mode="rgb_array")
    venv.reset()
    venv.step(np.zeros((venv.num_envs,) + venv.action_space.shape, np.float32))
    img = venv.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8


def _quick_cfg(**changes):
    cfg = config_for("ppo")
    cfg.update(scenario="paper-rl-v0", timesteps=40_000, num_envs=8, seed=0, eval_every=10**9,
               eval_seeds=[10_000, 10_001], progress_bar=False, checkpoint_every=20_000)
    cfg.update(changes)
    return cfg


@pytest.mark.slow
def test_short_training_improves_clearly(tmp_path):
    cfg = _quick_cfg()
    sc = ftmas_env.get_scenario("paper-rl-v0")
    untrained = PPO("MlpPolicy", ftmas_env.make_vec_env(sc, 1), seed=0, device="cpu", **DEFAULTS["ppo"])
    before = evaluate_model(untrained, PolicyInterface(sc), None, cfg["eval_seeds"])["return"]
    train(cfg, tmp_path)
    after = json.loads((tmp_path / "final_eval.json").read_text())["return"]
    assert after > before + 0.4 * abs(before), (before, after)
    assert (tmp_path / "learning_curve.png").exists() and (tmp_path / "vecnormalize.pkl").exists()
    assert json.loads((tmp_path / "config.json").read_text())["timesteps"] == 40_000
    # save/load round trip: the loaded policy acts exactly as the one in memory
    loaded = SB3Policy(tmp_path)
    obs = np.random.default_rng(0).standard_normal((2, sc.n_agents, loaded.model.observation_space.shape[0]))
    from stable_baselines3.common.vec_env import VecNormalize

    mem_norm = VecNormalize.load(str(tmp_path / "vecnormalize.pkl"), ftmas_env.make_vec_env(sc, 1))
    mem_norm.training = False
    in_memory = SB3Policy.from_model(PPO.load(tmp_path / "model.zip", device="cpu"), PolicyInterface(sc), mem_norm)
    start = np.ones(2, dtype=bool)
    assert np.array_equal(loaded.act(obs, start), in_memory.act(obs, start))
    # resume from the checkpoint continues the run (in its own folder) to the configured total
    run = tmp_path / "resumed"
    shutil.copytree(tmp_path, run, ignore=shutil.ignore_patterns("resumed"))
    ckpt = sorted((run / "checkpoints").glob("ppo_*_steps.zip"))[0]
    train(dict(cfg, timesteps=ckpt_steps(ckpt) + 2048), run, resume=ckpt)
    assert PPO.load(run / "model.zip").num_timesteps >= ckpt_steps(ckpt) + 2048


def ckpt_steps(path) -> int:
    return int(path.stem.split("_")[-2])


def test_same_seed_same_result(tmp_path):
    cfg = _quick_cfg(timesteps=4096)
    a = train(cfg, tmp_path / "a")
    b = train(cfg, tmp_path / "b")
    for pa, pb in zip(a.policy.parameters(), b.policy.parameters()):
        assert np.array_equal(pa.detach().numpy(), pb.detach().numpy())
    assert (tmp_path / "a" / "final_eval.json").read_text() == (tmp_path / "b" / "final_eval.json").read_text()


def test_sb3_policy_runs_through_the_protocol_and_evaluate_cli(tmp_path, capsys):
    cfg = _quick_cfg(timesteps=2048)
    train(cfg, tmp_path)
    pol = SB3Policy(tmp_path / "model.zip")
    res = rollout("paper-rl-v0", pol, seeds=[1, 2], n_steps=20)
    assert len(res.metrics) == 2
    assert evaluate_main(["--policy", str(tmp_path), "--scenario", "paper-rl-v0", "--seeds", "1",
                          "--plot", str(tmp_path / "plots")]) == 0
    assert evaluate_main(["--policy", "observer-smc", "--scenario", "paper-rl-v0", "--seeds", "1", "--json"]) == 0
    out = capsys.readouterr().out
    assert "tail_rms" in out and list((tmp_path / "plots").glob("*.png"))
    with pytest.raises(OptionError, match="trained on a different scenario"):
        SB3Policy(tmp_path / "model.zip", scenario="chain3-v0")
    with pytest.raises(OptionError, match="no model at"):
        SB3Policy(tmp_path / "nothing.zip")


@pytest.mark.parametrize("seeds", [[20000], [10000, 20003]])
def test_suite_seeds_are_refused_as_eval_seeds_before_anything_is_written(tmp_path, capsys, seeds):
    from ftmas_env.cli import main as ftmas
    from training.runs import check_common

    suite = [s for s in seeds if s >= 20000]
    with pytest.raises(OptionError, match=rf"eval_seeds .* got {re.escape(str(suite))}: .* 10000\.\.19999"):
        check_common(dict(DEFAULTS, eval_seeds=seeds), ("timesteps",))
    cfg = tmp_path / "ars.yaml"
    cfg.write_text(f"scenario: chain3-v0\niterations: 1\ndirections: 2\ntop: 1\neval_seeds: {seeds}\n")
    out = tmp_path / "run"
    assert ftmas(["train", "ars", "--config", str(cfg), "--no-progress", "--out", str(out)]) == 2
    assert "eval_seeds" in capsys.readouterr().err
    assert not out.exists()
    assert check_common(dict(DEFAULTS, eval_seeds=[0, 19999]), ("timesteps",))["eval_seeds"] == [0, 19999]


@pytest.mark.filterwarnings("ignore:loading .* unpickles it")
def test_keep_best_makes_the_runs_model_its_best_evaluated_one_and_a_resume_compares_with_it(tmp_path):
    """Every evaluation that beats the best so far (``selection_key``) is kept in OUT/checkpoints; the run's model
    is the kept one, acting exactly as it did when it was evaluated; a resumed run starts from the recorded best."""
    from training.rl import BEST_METRICS, BestModel
    from training.runs import selection_key

    cfg = _quick_cfg(timesteps=6144, num_envs=2, eval_every=2048, keep_best=True, lr_schedule="linear",
                     checkpoint_every=4096, ppo=dict(DEFAULTS["ppo"], n_steps=64, batch_size=128, n_epochs=1))
    train(cfg, tmp_path)
    rows = list(csv.DictReader((tmp_path / "eval.csv").open()))
    keys = [selection_key({k: float(v) for k, v in row.items()}) for row in rows]
    best = json.loads((tmp_path / "checkpoints" / BEST_METRICS).read_text())
    kept = max(range(len(rows)), key=lambda i: (keys[i], -i))  # the first of the best
    assert best["timesteps"] == int(rows[kept]["timesteps"])
    final = json.loads((tmp_path / "final_eval.json").read_text())
    assert final["kept_timesteps"] == best["timesteps"]
    assert final["return"] == pytest.approx(float(rows[kept]["return"]))
    again = evaluate_model(PPO.load(tmp_path / "model.zip", device="cpu"), PolicyInterface(
        ftmas_env.get_scenario("paper-rl-v0")), SB3Policy(tmp_path).normalizer, cfg["eval_seeds"])
    assert again["return"] == final["return"]
    assert PPO.load(tmp_path / "model.zip", device="cpu").lr_schedule(0.25) == pytest.approx(0.25 * 3e-4)  # linear
    assert BestModel(tmp_path / "checkpoints").record == best  # what a resumed run compares with


@pytest.mark.parametrize("changes, match", [
    ({"keep_best": "yes"}, "keep_best"), ({"lr_schedule": "cosine"}, "'lr_schedule' must be one of"),
    ({"lr_schedule": "linear", "init_from": "models/paper-rl-v0"}, "does not apply to an init_from run")])
def test_bad_keep_best_and_schedule_settings_are_refused_before_anything_is_written(tmp_path, changes, match):
    with pytest.raises(OptionError, match=match):
        train(_quick_cfg(**changes), tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_a_resume_forgets_a_best_model_kept_after_its_checkpoint_and_cannot_start_from_best_zip(tmp_path):
    from training.rl import BEST_METRICS, BEST_MODEL, BestModel

    folder = tmp_path / "checkpoints"
    folder.mkdir()
    (folder / BEST_METRICS).write_text(json.dumps({"metrics": {"ftb_success_rate": 1.0, "tail_rms": 0.1},
                                                   "timesteps": 6144}))
    assert BestModel(folder).record["timesteps"] == 6144  # a fresh look (or a resume from a later checkpoint)
    assert BestModel(folder, resumed_at=8192).record["timesteps"] == 6144
    assert BestModel(folder, resumed_at=2048).record is None  # kept by the continuation the resume abandons
    (folder / BEST_MODEL).write_bytes(b"not a checkpoint")
    (tmp_path / "config.json").write_text("{}")
    (tmp_path / ".ftmas-run").write_text(json.dumps({"trainer": "ppo", "status": "complete"}))
    with pytest.raises(OptionError, match="not a checkpoint to go on from"):
        train(_quick_cfg(), tmp_path, resume=folder / BEST_MODEL)


def test_evaluate_override_changes_the_scenario_as_get_scenario_does(capsys):
    """``--override init_scale=2`` (JSON value): the episodes of static consensus on chain3-rl-v0 with the box twice
    as wide, as a rollout of ``get_scenario(..., init_scale=2)`` gives them, unlike the nominal ones; the last line
    of the table counts the kept episodes."""
    from ftmas_env import get_scenario
    from training.evaluate import load_policy

    seeds = ["10000", "10001"]
    args = ["--policy", "static-consensus", "--scenario", "chain3-rl-v0", "--seeds", *seeds, "--json"]
    assert evaluate_main([*args, "--override", "init_scale=2"]) == 0
    wide = json.loads(capsys.readouterr().out)
    res = rollout(get_scenario("chain3-rl-v0", init_scale=2), load_policy("static-consensus", get_scenario(
        "chain3-rl-v0", init_scale=2)), seeds=[10000, 10001])
    assert [r["return"] for r in wide] == [m["return"] for m in res.metrics]
    assert evaluate_main(args) == 0
    assert [r["return"] for r in json.loads(capsys.readouterr().out)] != [r["return"] for r in wide]
    assert evaluate_main(args[:-1] + ["--override", "init_scale=2"]) == 0
    out = capsys.readouterr().out
    assert 'with {"init_scale": 2}' in out
    kept = sum(r["ftb_satisfied"] for r in wide)
    assert out.strip().splitlines()[-1] == f"FTB kept in {kept} of 2 episodes"


@pytest.mark.parametrize("pairs, match", [
    (["init_scale"], "--override takes KEY=VALUE"),
    (["=2"], "--override takes KEY=VALUE"),
    (["init_scale=2", " init_scale=3"], "init_scale is given twice"),
    (["init_scale=abc"], "init_scale must be a real number"),
    (["init_scale=NaN"], "init_scale must be a finite number"),
    (["no_such_field=1"], "unknown scenario override 'no_such_field'"),
])
def test_evaluate_refuses_a_bad_override_by_name(pairs, match):
    args = ["--policy", "zero", "--scenario", "chain3-rl-v0", "--seeds", "10000"]
    with pytest.raises(FTMASError, match=match):
        evaluate_main([*args, *(x for pair in pairs for x in ("--override", pair))])


def test_a_model_evaluated_off_its_box_gets_a_note():
    from training.entries import Entry
    from training.evaluate import other_scenario_note

    entry = Entry.parse(str(Path(__file__).resolve().parents[1] / "models" / "chain3-rl-mappo-v0"))
    assert other_scenario_note(entry, "chain3-rl-v0") is None
    assert "not on chain3-rl-v0 with overrides {\"init_scale\": 4}" in other_scenario_note(
        entry, "chain3-rl-v0", {"init_scale": 4})
