"""Model folders load right or fail in one line; training runs never destroy what they did not write."""

import json
import pickle
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from ftmas_env import get_scenario  # noqa: E402
from ftmas_env.cli import main as ftmas  # noqa: E402
from ftmas_env.errors import OptionError  # noqa: E402
from training.evaluate import load_policy  # noqa: E402
from training.runs import MARKER, foreign_reason  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
ARS = "scenario: chain3-v0\noverrides: {horizon: 1.0}\nfeatures: relative\nmessages: offset\niterations: 2\n" \
      "directions: 2\ntop: 1\neval_seeds: [10000]\n"
PPO = "scenario: chain3-v0\noverrides: {horizon: 1.0}\ntimesteps: 1536\nnum_envs: 2\ncheckpoint_every: 512\n" \
      "eval_every: 1000000000\neval_seeds: [10000]\nppo: {n_steps: 64, batch_size: 256, n_epochs: 1}\n"


@pytest.fixture(autouse=True)
def _quiet_unpickle_warning(recwarn):
    """Loading a model warns that it unpickles (tested in test_leaderboard_trust)."""


def _copy(name: str, dest: Path, skip=()) -> Path:
    """The files a model entry loads of models/NAME, copied to ``dest``, less ``skip``."""
    dest.mkdir()
    for file in ("model.zip", "vecnormalize.pkl", "config.json"):
        if file not in skip:
            shutil.copy(MODELS / name / file, dest / file)
    return dest


def _error(capsys, args) -> str:
    """The one line on stderr of an ftmas command that must fail with exit status 2."""
    assert ftmas(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ftmas: error: "), lines
    return lines[0]


def _evaluate(folder, scenario="paper-rl-v0") -> list[str]:
    return ["evaluate", "--policy", str(folder), "--scenario", scenario, "--seeds", "10000"]


def _foreign_zip(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("notes.txt", "not a model")


DAMAGES = {
    "truncated model": ("model.zip", lambda p: p.write_bytes(p.read_bytes()[:1000])),
    "empty model": ("model.zip", lambda p: p.write_bytes(b"")),
    "foreign model": ("model.zip", _foreign_zip),
    "truncated statistics": ("vecnormalize.pkl", lambda p: p.write_bytes(p.read_bytes()[:100])),
    "empty statistics": ("vecnormalize.pkl", lambda p: p.write_bytes(b"")),
    "foreign statistics": ("vecnormalize.pkl", lambda p: p.write_bytes(pickle.dumps({"mean": 0.0}))),
    "another run's statistics": ("vecnormalize.pkl",
                                 lambda p: shutil.copy(MODELS / "chain3-ars-v0" / "vecnormalize.pkl", p)),
}


@pytest.mark.parametrize("damage", DAMAGES)
def test_a_damaged_model_file_is_named_in_one_line(tmp_path, capsys, damage):
    name, spoil = DAMAGES[damage]
    folder = _copy("paper-rl-v0", tmp_path / "m")
    spoil(folder / name)
    line = _error(capsys, _evaluate(folder))
    assert str(folder / name) in line and "Traceback" not in line
    with pytest.raises(OptionError, match=name):  # the leaderboard's loader
        load_policy(str(folder), get_scenario("paper-rl-v0"))


@pytest.mark.parametrize("name", ["paper-rl-v0", "chain3-ars-v0", "chain3-dagger-v0"])
def test_missing_statistics_of_a_normalized_model_are_an_error(tmp_path, capsys, name):
    folder = _copy(name, tmp_path / "m", skip=("vecnormalize.pkl",))
    scenario = json.loads((folder / "config.json").read_text())["scenario"]
    line = _error(capsys, _evaluate(folder, scenario))
    assert f"{folder / 'vecnormalize.pkl'} is missing" in line
    assert ("normalize: true" in line) == (name == "paper-rl-v0")  # the shipped ARS, DAgger configs predate the key


def test_statistics_follow_what_the_config_says(tmp_path, capsys):
    folder = _copy("paper-rl-v0", tmp_path / "m")
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps(dict(config, normalize=False)))
    assert "trained on raw observations" in _error(capsys, _evaluate(folder))
    (folder / "config.json").write_text(json.dumps(dict(config, normalize="yes")))
    assert "'normalize' must be true or false" in _error(capsys, _evaluate(folder))
    (folder / "vecnormalize.pkl").unlink()
    (folder / "config.json").write_text(json.dumps({"scenario": "paper-rl-v0"}))  # silent: raw observations
    assert load_policy(str(folder), get_scenario("paper-rl-v0")).normalizer is None


def test_a_missing_config_is_named(tmp_path, capsys):
    folder = _copy("chain3-ars-v0", tmp_path / "m", skip=("config.json",))
    line = _error(capsys, _evaluate(folder, "chain3-v0"))
    assert f"no config.json beside {folder / 'model.zip'}" in line and "layout" not in line


def test_another_scenario_than_the_models_is_said(capsys):
    folder = MODELS / "chain3-ars-v0"
    line = _error(capsys, _evaluate(folder, "paper-rl-v0"))
    assert "different scenario layout (chain3-v0, as its config.json records)" in line and "paper-rl-v0" in line
    assert ftmas(_evaluate(folder, "chain3-pinned-v0")) == 0  # the same layout: it runs, and says so
    assert "was trained on chain3-v0, not on chain3-pinned-v0" in capsys.readouterr().err


# ----- run folders --------------------------------------------------------------------------------


def _config(tmp_path, text=ARS, name="run.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _train(tmp_path, out, *extra, trainer="ars", text=ARS) -> int:
    return ftmas(["train", trainer, "--config", _config(tmp_path, text, f"{trainer}.yaml"), "--no-progress",
                  "--out", str(out), *extra])


def _marker(folder) -> dict:
    return json.loads((folder / MARKER).read_text())


def _snapshot(folder) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_shipped_runs_are_recognised_and_a_users_folder_is_not(tmp_path):
    assert all(foreign_reason(folder) is None for folder in MODELS.glob("*-v0"))
    user = tmp_path / "user"
    (user / "checkpoints").mkdir(parents=True)
    (user / "config.json").write_text(json.dumps({"scenario": "chain3-v0", "iterations": 2}))
    (user / "checkpoints" / "ppo_100_steps.zip").write_bytes(b"mine")
    assert "no run marker" in foreign_reason(user)
    legacy = tmp_path / "legacy"
    shutil.copytree(MODELS / "chain3-ars-v0", legacy)
    assert foreign_reason(legacy) is None
    (legacy / "notes.txt").write_text("mine")
    assert "files no trainer writes (notes.txt)" in foreign_reason(legacy)


def test_force_refuses_a_folder_no_trainer_wrote(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "checkpoints").mkdir(parents=True)
    (out / "config.json").write_text(json.dumps({"scenario": "chain3-v0", "timesteps": 100}))
    (out / "checkpoints" / "ppo_100_steps.zip").write_bytes(b"mine")
    before = _snapshot(out)
    for trainer in ("ars", "ppo"):
        assert _train(tmp_path, out, "--force", trainer=trainer, text=ARS if trainer == "ars" else PPO) == 2
        line = capsys.readouterr().err.strip()
        assert len(line.splitlines()) == 1 and "a trainer replaces only a run folder it wrote" in line
    assert _snapshot(out) == before


def test_out_naming_a_file_is_an_error(tmp_path, capsys):
    file = tmp_path / "file"
    file.write_text("mine")
    for out in (file, file / "run"):
        assert _train(tmp_path, out) == 2
        assert f"{file} is a file, not a folder" in capsys.readouterr().err
        assert _train(tmp_path, out, "--seeds", "1", "2") == 2
        assert f"{file} is a file, not a folder" in capsys.readouterr().err
    assert file.read_text() == "mine"


def test_force_writes_beside_the_run_and_swaps_only_when_complete(tmp_path, capsys, monkeypatch):
    import training.ars

    out = tmp_path / "out"
    assert _train(tmp_path, out) == 0
    assert _marker(out) == {"trainer": "ars", "status": "complete"}
    assert json.loads((out / "config.json").read_text())["normalize"] is True
    assert (out / "train_time.json").is_file()
    assert _train(tmp_path, out) == 2
    refusal = capsys.readouterr().err
    assert "already holds a run (ars, complete)" in refusal and "--force" in refusal and "--resume" not in refusal
    before = _snapshot(out)

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(training.runs.RunFolder, "finish", interrupt)
    assert _train(tmp_path, out, "--force") == 130
    line = capsys.readouterr().err.strip()
    new = tmp_path / "out.new"
    assert line == (f"ftmas train: interrupted: {out} still holds the earlier run and the new one, incomplete, is "
                    f"in {new}; ars runs cannot resume, so train it again with --force --out {out}")
    assert _snapshot(out) == before and _marker(new)["status"] == "incomplete"
    monkeypatch.undo()
    (tmp_path / "out.old").mkdir()  # where the old run goes at the swap: taken by something else
    assert _train(tmp_path, out, "--force") == 2
    assert f"{tmp_path / 'out.old'} is in the way" in capsys.readouterr().err
    (tmp_path / "out.old").rmdir()
    assert _train(tmp_path, out, "--force", "--seed", "3") == 0  # the stopped try in out.new is replaced
    assert _marker(out)["status"] == "complete" and json.loads((out / "config.json").read_text())["seed"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ars.yaml", "out"]


def test_seeds_train_one_run_folder_each(tmp_path):
    assert _train(tmp_path, tmp_path / "out", "--seeds", "1", "2") == 0
    for seed in (1, 2):
        folder = tmp_path / "out" / f"seed-{seed}"
        assert _marker(folder)["status"] == "complete" and foreign_reason(folder) is None
        assert json.loads((folder / "config.json").read_text())["seed"] == seed


def test_sigint_stops_cleanly_and_marks_the_run_incomplete(tmp_path):
    out = tmp_path / "out"
    config = _config(tmp_path, ARS.replace("iterations: 2", "iterations: 100000"))
    # started as a foreground command is: where the tests run in the background (SIGINT ignored, which a child
    # inherits), Ctrl-C would otherwise not reach the run at all
    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-m", "ftmas_env.cli", "train", "ars", "--config",
                             config, "--no-progress", "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 180
    while not (out / "eval.csv").is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip() == (f"ftmas train: interrupted: {out} holds an incomplete run (its {MARKER} says so); ars "
                           f"runs cannot resume, so train it again with --force --out {out}")
    assert _marker(out) == {"trainer": "ars", "status": "incomplete"} and not (out / "model.zip").exists()


def test_sb3_runs_resume_only_their_own_checkpoints(tmp_path, capsys, monkeypatch):
    import training.rl

    out = tmp_path / "a"

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(training.runs.RunFolder, "finish", interrupt)
    assert _train(tmp_path, out, trainer="ppo", text=PPO) == 130
    monkeypatch.undo()
    line = capsys.readouterr().err.strip()
    checkpoint = max((out / "checkpoints").glob("ppo_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    assert line == (f"ftmas train: interrupted: {out} holds an incomplete run (its {MARKER} says so); continue it "
                    f"with --resume {checkpoint} --out {out}")
    assert _train(tmp_path, out, trainer="ppo", text=PPO) == 2
    assert "--resume OUT/checkpoints/CHECKPOINT.zip to continue it" in capsys.readouterr().err
    other = tmp_path / "b"
    shutil.copytree(out, other)
    before = _snapshot(other)
    line = _error(capsys, ["train", "ppo", "--config", str(tmp_path / "ppo.yaml"), "--resume", str(checkpoint),
                           "--out", str(other)])
    assert f"is a checkpoint of the run in {out}, not of --out {other}" in line and _snapshot(other) == before
    fresh = tmp_path / "fresh"  # a new folder is no way around it: that run's files would be continued there
    line = _error(capsys, ["train", "ppo", "--config", str(tmp_path / "ppo.yaml"), "--resume", str(checkpoint),
                           "--out", str(fresh)])
    assert f"is a checkpoint of the run in {out}, not of --out {fresh}: continue that run with --out {out}" in line
    assert f"init_from: {out}" in line and not fresh.exists()
    before = _snapshot(out)
    elsewhere = _config(tmp_path, PPO.replace("horizon: 1.0", "horizon: 2.0"), "other.yaml")  # equal spaces
    line = _error(capsys, ["train", "ppo", "--config", elsewhere, "--resume", str(checkpoint), "--out", str(out)])
    assert 'its run has overrides = {"horizon": 1.0}, this one {"horizon": 2.0}' in line
    line = _error(capsys, ["train", "ppo", "--config", str(tmp_path / "ppo.yaml"), "--resume", str(checkpoint),
                           "--seeds", "0", "1", "--out", str(out)])
    assert "--resume continues one run" in line and _snapshot(out) == before
    assert ftmas(["train", "ppo", "--config", str(tmp_path / "ppo.yaml"), "--no-progress", "--resume",
                  str(checkpoint), "--out", str(out)]) == 0
    assert _marker(out) == {"trainer": "ppo", "status": "complete"} and (out / "model.zip").is_file()


@pytest.mark.parametrize("algorithm, section, field", [
    ("ppo", "{learning_rate: 3e-4}", "ppo.learning_rate must be a number, got the text '3e-4'"),
    ("ppo", "{batch_size: 0}", "ppo.batch_size must be an integer >= 1"),
    ("ppo", "{batch_size: 1}", "ppo.batch_size must be at least 2"),
    ("ppo", "{policy_kwargs: {net_arch: [64, -8]}}", "ppo.policy_kwargs.net_arch[1] must be an integer >= 1"),
    ("ppo", "{gamma: 0.0}", "ppo.gamma must be in (0, 1]"),
    ("ppo", "{gamma: 1.5}", "ppo.gamma must be in (0, 1]"),
    ("sac", "{buffer_size: 10000000000000}", "sac.buffer_size = 10000000000000 transitions"),
])
def test_bad_sb3_sections_are_one_line_before_anything_is_written(tmp_path, capsys, algorithm, section, field):
    out = tmp_path / "out"
    text = f"scenario: chain3-v0\n{algorithm}: {section}\n"
    line = _error(capsys, ["train", algorithm, "--config", _config(tmp_path, text), "--out", str(out)])
    assert field in line
    assert not out.exists()


# ----- the run skeleton -----------------------------------------------------------------------------------


def test_every_trainer_evaluates_on_one_schedule_rule():
    from training.runs import EvaluationSchedule

    schedule = EvaluationSchedule(100)
    due = [p for p in (0, 40, 99, 100, 150, 199, 200, 260, 310, 311) if schedule.due(p)]
    assert due == [0, 100, 200, 310]  # the first check, then the first after 100 more
    assert schedule.due(320, last=True) and schedule.next == 420  # and the last one
    every = EvaluationSchedule(1)
    assert all(every.due(k) for k in range(5))  # DAgger: every iteration


@pytest.mark.parametrize("trainer", ["ars", "ppo"])
def test_a_run_writes_the_format_the_run_folder_owns(tmp_path, trainer):
    """config.json with its trainer and label, eval.csv ending with the final evaluation, final_eval.json, the
    learning curve, the times and the marker: the same skeleton for every trainer."""
    import csv

    from training.runs import CONFIG_FILE, CURVE_FILE, EVAL_FILE, FINAL_FILE, MODEL_FILE, TIMES_FILE

    config = tmp_path / "c.yaml"
    config.write_text(ARS if trainer == "ars" else PPO)
    out = tmp_path / "run"
    assert ftmas(["train", trainer, "--config", str(config), "--out", str(out), "--no-progress"]) == 0
    recorded = json.loads((out / CONFIG_FILE).read_text())
    assert recorded["trainer"] == trainer and recorded["label"] == "learned"
    rows = list(csv.DictReader((out / EVAL_FILE).open()))
    final = json.loads((out / FINAL_FILE).read_text())
    assert rows[0]["timesteps"] == "0" if trainer == "ars" else int(rows[0]["timesteps"]) > 0
    assert {k: float(v) for k, v in rows[-1].items() if k != "timesteps"} == pytest.approx(final, nan_ok=True)
    for name in (MODEL_FILE, CURVE_FILE, TIMES_FILE):
        assert (out / name).is_file(), name
    assert json.loads((out / MARKER).read_text()) == {"trainer": trainer, "status": "complete"}


def test_a_run_resumed_from_an_earlier_checkpoint_drops_the_rows_after_it(tmp_path):
    """A complete PPO run, resumed from its first checkpoint: eval.csv goes on from that checkpoint's step, so its
    rows keep increasing; and the run's own config.json serves as --config."""
    import csv

    out = tmp_path / "a"
    assert _train(tmp_path, out, trainer="ppo", text=PPO.replace("eval_every: 1000000000", "eval_every: 500")) == 0
    first = min((out / "checkpoints").glob("ppo_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    assert ftmas(["train", "ppo", "--config", str(out / "config.json"), "--no-progress", "--resume", str(first),
                  "--out", str(out)]) == 0
    steps = [int(r["timesteps"]) for r in csv.DictReader((out / "eval.csv").open())]
    assert steps == sorted(steps) and len(steps) == len(set(steps))


def test_a_runs_config_json_is_a_config_of_its_trainer(tmp_path):
    out = tmp_path / "a"
    assert _train(tmp_path, out) == 0  # ARS: its config.json holds trainer, model_format and normalize too
    assert ftmas(["train", "ars", "--config", str(out / "config.json"), "--no-progress", "--out",
                  str(tmp_path / "b")]) == 0
    assert json.loads((tmp_path / "b" / "config.json").read_text())["seed"] == json.loads(
        (out / "config.json").read_text())["seed"]
