"""A leaderboard nothing can game: hostile entries, honest aggregates, cache keys, robust files, clean stops."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

import benchmarks.cache as cache_mod
import benchmarks.leaderboard as lb
import benchmarks.runner as runner
from benchmarks.report import aggregate
from benchmarks.suite import SUITES, Suite, Variant
from ftmas_env.errors import OptionError
from training.entries import Entry

ROOT = Path(__file__).resolve().parents[1]
HOSTILE = {"tests.lb_entries:catches_everything": "ChunkTimeout", "tests.lb_entries:exits": "SystemExit: 3",
           "tests.lb_entries:kills_itself": "killed by SIGKILL", "tests.lb_entries:hard_exit": "exit code 7",
           "tests.lb_entries:segfaults": "SIGSEGV"}


def _by_policy(rows):
    out = {}
    for r in rows:
        out.setdefault(r["policy"], []).append(r)
    return out


@pytest.mark.slow
def test_hostile_entries_give_failure_rows_and_the_rest_of_the_table_completes(tmp_path):
    entries = list(HOSTILE) + ["tests.lb_entries:fails_on_seed", "tests.lb_entries:reads_global_state", "zero"]
    start = time.monotonic()
    rows, aggs = lb.run_leaderboard("suite-v0", policies=entries, out=tmp_path, quick=True, workers=2,
                                    time_limit_s=8.0, progress=False)
    assert time.monotonic() - start < 120
    by = _by_policy(rows)
    for entry, cause in HOSTILE.items():
        assert len(by[entry]) == 4 and all(r["status"] == "failed" and cause in r["error"] for r in by[entry]), \
            (entry, [r["error"] for r in by[entry]])
    assert all(r["status"] == "ok" for r in by["zero"] + by["tests.lb_entries:reads_global_state"])
    seeds = {r["seed"]: r["status"] for r in by["tests.lb_entries:fails_on_seed"] if r["scenario"] == "paper-rl-v0"}
    assert seeds == {20000: "ok", 20001: "failed"}
    agg = {(a["scenario"], a["policy"]): a for a in aggs}
    zero = agg[("paper-rl-v0", "zero")]
    cheat = agg[("paper-rl-v0", "tests.lb_entries:fails_on_seed")]
    assert zero["ftb_success_rate"] == 1.0 and cheat["ftb_success_rate"] == 0.5 and cheat["failed"] == 1
    assert agg[("paper-rl-v0", "tests.lb_entries:reads_global_state")]["centralized"]
    assert agg[("paper-rl-v0", "tests.lb_entries:reads_global_state")]["uses"] == "global state"
    assert zero["uses"] == "floor" and agg[("paper-rl-v0", "tests.lb_entries:fails_on_seed")]["uses"] == "user code"
    md = (tmp_path / "LEADERBOARD.md").read_text()
    section = md.split("## paper-rl-v0")[1].split("##")[0]
    lines = [line for line in section.splitlines() if line.startswith("| ") and "policy" not in line]
    names = [line.split("|")[1].strip() for line in lines]
    assert names.index("zero") < names.index("tests.lb_entries:fails_on_seed")
    assert names[-1] == "tests.lb_entries:reads_global_state [centralized]"  # ranked after every local entry
    assert "1/2 = 50% [9%, 91%] (1)" in section  # the Wilson interval of 1 in 2


def test_failures_count_against_the_rate():
    base = {"scenario": "s", "policy": "p", "max_ftb_ratio": 0.5, "tail_rms": 0.1, "settling_time": 1.0,
            "observer_settling_time": None, "control_energy": 1.0, "chattering": 0.0, "episode_length": 10,
            "return": -1.0}
    rows = [dict(base, seed=0, status="ok", ftb_satisfied=True), dict(base, seed=1, status="failed", error="x"),
            dict(base, seed=2, status="failed", error="y")]
    (agg,) = aggregate(rows)
    assert agg["ftb_success_rate"] == pytest.approx(1 / 3) and agg["failed"] == 2 and agg["settling_time_never"] == 2


# ----- the cache ---------------------------------------------------------------------------------------


def _counting(monkeypatch, tmp_path):
    """Replace run_cell by one that records each episode it runs in a file (workers are other processes)."""
    log = tmp_path / "ran.log"
    real = runner.run_cell

    def counted(task):
        with log.open("a") as f:
            f.writelines(f"{task['policy']} {task['scenario']} {seed}\n" for seed in task["seeds"])
        return real(task)

    monkeypatch.setattr(runner, "run_cell", counted)

    def ran():
        text = log.read_text() if log.exists() else ""
        log.unlink(missing_ok=True)
        return len(text.splitlines())

    return ran


@pytest.fixture
def tiny_suite(monkeypatch, tmp_path):
    """A one-scenario, one-seed suite over a scenario file that the tests may edit."""
    scenario = tmp_path / "task.json"
    data = json.loads(subprocess.run([sys.executable, "-m", "ftmas_env.cli", "show", "paper-rl-v0"],
                                     capture_output=True, text=True, check=True).stdout)
    data["horizon"] = 1.0
    scenario.write_text(json.dumps(data))
    suite = Suite(id="tiny-v0", variants=(Variant(str(scenario)),), seeds=(20_000,), quick_scenarios=(str(scenario),),
                  quick_seeds=(20_000,), policies=("zero",), time_limit_s=60.0)
    monkeypatch.setitem(SUITES, "tiny-v0", suite)
    return scenario


@pytest.mark.slow
def test_a_cache_hit_needs_every_input_unchanged(monkeypatch, tmp_path, tiny_suite):
    ran = _counting(monkeypatch, tmp_path)
    pkg = tmp_path / "entrypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "helper.py").write_text("SCALE = 0.0\n")
    (pkg / "entry.py").write_text(
        "import numpy as np\nfrom baselines import ZeroPolicy\nfrom entrypkg import helper\n\n"
        "class P(ZeroPolicy):\n    def act(self, obs, episode_start, state=None):\n"
        "        a = super().act(obs, episode_start)\n        a[..., 0] = helper.SCALE\n        return a\n\n"
        "def make(scenario):\n    return P(scenario)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    model = tmp_path / "model"
    shutil.copytree(ROOT / "models" / "paper-rl-v0", model, ignore=shutil.ignore_patterns("tb", "checkpoints"))
    config = json.loads((model / "config.json").read_text())
    config["scenario"] = str(tiny_suite)
    (model / "config.json").write_text(json.dumps(config))
    entries = ["zero", "entrypkg.entry:make", str(model)]
    out = tmp_path / "board"

    def run():
        rows, _ = lb.run_leaderboard("tiny-v0", policies=entries, out=out, workers=1, progress=False)
        return {r["policy"]: r for r in rows}

    first = run()
    assert ran() == 3 and all(r["status"] == "ok" for r in first.values()), first
    assert run() == first and ran() == 0  # everything from the cache
    (pkg / "helper.py").write_text("SCALE = 0.5\n")  # a module the entry imports
    assert run()["entrypkg.entry:make"]["return"] != first["entrypkg.entry:make"]["return"] and ran() == 1
    from stable_baselines3.common.vec_env import VecNormalize

    import ftmas_env

    stats = VecNormalize.load(str(model / "vecnormalize.pkl"), ftmas_env.make_vec_env(str(tiny_suite), 1))
    stats.obs_rms.mean = stats.obs_rms.mean + 0.3
    stats.save(str(model / "vecnormalize.pkl"))  # a file the model entry loads
    assert run()[str(model)]["tail_rms"] != first[str(model)]["tail_rms"] and ran() == 1
    data = json.loads(tiny_suite.read_text())
    data["init"]["leader_halfwidth"] = 0.5
    tiny_suite.write_text(json.dumps(data))  # the scenario's definition
    run()
    assert ran() == 3
    monkeypatch.setattr(cache_mod, "library_versions", lambda: {"numpy": "0.0"})  # a library version
    run()
    assert ran() == 3
    monkeypatch.setattr(cache_mod, "code_fingerprint", lambda: "changed")  # the project's code
    run()
    assert ran() == 3
    base = {"suite": "tiny-v0", "policy": "zero", "entry": Entry.parse("zero"), "scenario": "s", "overrides": {},
            "seed": 1, "trace": False, "scenario_digest": "d"}
    keys = {cache_mod.cell_key(dict(base, **change)) for change in ({}, {"seed": 2}, {"suite": "other-v0"},
                                                                  {"overrides": {"dt": 0.1}}, {"trace": True})}
    assert len(keys) == 5


def test_an_entry_whose_code_cannot_be_fingerprinted_is_run_every_time_and_said_so(monkeypatch, tmp_path, tiny_suite):
    ran = _counting(monkeypatch, tmp_path)
    entries = ["math:sqrt"]  # a module with no Python source
    for _ in range(2):
        rows, _ = lb.run_leaderboard("tiny-v0", policies=entries, out=tmp_path / "b", workers=1, progress=False)
        assert ran() == 1
    assert "not cached" in (tmp_path / "b" / "LEADERBOARD.md").read_text()


def test_corrupt_and_foreign_cache_files_are_named_moved_aside_and_recomputed(monkeypatch, tmp_path, tiny_suite):
    out = tmp_path / "board"
    entries = ["zero", "random"]
    lb.run_leaderboard("tiny-v0", policies=entries, out=out, workers=1, progress=False)
    files = sorted((out / ".cache").glob("*.json"))
    assert len(files) == 2
    files[0].write_text(files[0].read_text()[:20])  # truncated
    files[1].write_text(json.dumps({"key": "x", "cell": ["a", "b", 1], "row": {"status": "ok"}}))  # foreign
    ran = _counting(monkeypatch, tmp_path)
    with pytest.warns(UserWarning, match="unusable"):
        rows, _ = lb.run_leaderboard("tiny-v0", policies=entries, out=out, workers=1, progress=False)
    assert ran() == 2 and all(r["status"] == "ok" for r in rows)
    assert len(list((out / ".cache").glob("*.bad-*"))) == 2
    md = (out / "LEADERBOARD.md").read_text()
    assert files[0].name in md and files[1].name in md
    assert not list((out / ".cache").glob(".*.tmp"))  # atomic writes leave no partial files


def test_a_malformed_model_folder_gives_that_entrys_failure_rows(tmp_path, tiny_suite):
    model = tmp_path / "model"
    shutil.copytree(ROOT / "models" / "paper-rl-v0", model, ignore=shutil.ignore_patterns("tb", "checkpoints"))
    (model / "config.json").write_text("{not json")
    rows, _ = lb.run_leaderboard("tiny-v0", policies=[str(model), "zero"], out=tmp_path / "b", workers=1,
                                 progress=False)
    by = _by_policy(rows)
    assert by[str(model)][0]["status"] == "failed" and "config.json" in by[str(model)][0]["error"]
    assert by["zero"][0]["status"] == "ok"


# ----- nothing implicit ------------------------------------------------------------------------------


def test_default_entries_resolve_only_to_the_project_and_loading_a_model_warns(monkeypatch, tmp_path):
    planted = tmp_path / "models" / "paper-rl-v0"
    planted.mkdir(parents=True)
    with zipfile.ZipFile(planted / "model.zip", "w") as archive:  # an archive, not a model: parsing passes
        archive.writestr("planted", "planted")
    monkeypatch.chdir(tmp_path)
    assert Entry.parse("models/paper-rl-v0", shipped=True).path == str(ROOT / "models" / "paper-rl-v0")
    assert Entry.parse("models/paper-rl-v0").path == "models/paper-rl-v0"  # a path the user names
    with pytest.raises(OptionError, match="no shipped model of that name"):
        Entry.parse("models/nothing-here")
    from training import SB3Policy, sb3_policy

    monkeypatch.setattr(sb3_policy, "_WARNED", set())  # the warning comes once a file: forget earlier loads
    with pytest.warns(UserWarning, match="unpickles"):
        SB3Policy(ROOT / "models" / "paper-rl-v0")


# ----- options, the regenerate line, clean stops -------------------------------------------------------


@pytest.mark.parametrize("args, text", [
    (["--time-limit", "0"], "--time-limit"), (["--time-limit", "-1"], "--time-limit"),
    (["--time-limit", "nan"], "--time-limit"), (["--workers", "0"], "--workers"),
    (["--policy", "obsrver-smc"], "did you mean 'observer-smc'")])
def test_bad_options_are_clear_errors(args, text, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ftmas_env.cli", "leaderboard", "--quick", "--out", str(tmp_path),
                           *args], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 2 and text in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_the_tables_say_how_to_regenerate_them(tmp_path):
    lb.run_leaderboard(policies=["zero"], out=tmp_path, quick=True, workers=1, progress=False)
    md = (tmp_path / "LEADERBOARD.md").read_text()
    assert f"`ftmas leaderboard --suite suite-v2 --quick --policy zero --out {tmp_path}`" in md
    assert "seeds that ran: [20100, 20101]" in md
    assert json.loads((tmp_path / "results.json").read_text())["seeds"] == [20100, 20101]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stopped_run_leaves_no_workers_and_resumes_from_its_cache(tmp_path, sig):
    out = tmp_path / "board"
    cmd = [sys.executable, "-m", "ftmas_env.cli", "leaderboard", "--quick", "--out", str(out), "--workers", "2",
           "--policy", "zero", "--policy", "tests.lb_entries:slow"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list((out / ".cache").glob("*.json"))) < 2:
        time.sleep(0.2)
    workers = _children(proc.pid)
    assert workers, "the run should have worker processes"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "resume" in err
    time.sleep(0.5)
    for pid in workers:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    cached = len(list((out / ".cache").glob("*.json")))
    assert cached >= 2
    rows, _ = lb.run_leaderboard(policies=["zero"], out=out, quick=True, workers=1, progress=False)
    assert all(r["status"] == "ok" for r in rows)


def test_an_entry_cannot_reach_another_cell_through_its_process(tmp_path):
    clean, _ = lb.run_leaderboard(policies=["random"], out=tmp_path / "a", quick=True, workers=1, progress=False)
    rows, _ = lb.run_leaderboard(policies=["tests.lb_entries:tampers", "random"], out=tmp_path / "b", quick=True,
                                 workers=1, progress=False)
    by = _by_policy(rows)
    assert all(r["status"] == "failed" for r in by["tests.lb_entries:tampers"])
    strip = {"seconds", "traceback", "trace"}

    def text(rows):  # NaN equal to NaN
        return json.dumps([{k: v for k, v in r.items() if k not in strip} for r in rows], sort_keys=True)

    assert text(by["random"]) == text(clean)


def test_entry_lists_and_output_folders_are_checked(tmp_path):
    rows, _ = lb.run_leaderboard(policies=["zero", "zero"], out=tmp_path / "a", quick=True, workers=1,
                                 progress=False)
    assert len(rows) == 4  # the duplicate entry runs once
    with pytest.raises(OptionError, match="non-empty list"):
        lb.run_leaderboard(policies=[], out=tmp_path / "b", quick=True, progress=False)
    (tmp_path / "file").write_text("")
    with pytest.raises(OptionError, match="is a file"):
        lb.run_leaderboard(policies=["zero"], out=tmp_path / "file", quick=True, progress=False)
    from benchmarks.sweep import run_sweep

    with pytest.raises(OptionError, match="seeds"):
        run_sweep("paper-rl-v0", "measurement_noise", "std_own", [0.0], policies=["zero"], seeds=[-1],
                  out=tmp_path / "s")
    rows, table = run_sweep("paper-rl-v0", "measurement_noise", "std_own", [0.0, 0.1, 0.0], policies=["zero"],
                            seeds=[20_000, 20_000], out=tmp_path / "s", workers=1, progress=False)
    assert len(rows) == 2 and [a["value"] for a in table] == [0.0, 0.1]
    assert (tmp_path / "s" / "sweep.png").exists() and "std_own" in (tmp_path / "s" / "SWEEP.md").read_text()


def test_a_learned_entry_runs_in_a_sweep_and_values_sort_as_numbers(tmp_path):
    from benchmarks.sweep import run_sweep

    rows, table = run_sweep("paper-rl-v0", "measurement_noise", "std_own", [0.1, 0], policies=["models/paper-rl-v0"],
                            seeds=[20_000], out=tmp_path, workers=1, progress=False)
    assert all(r["status"] == "ok" and r["arithmetic"] == "float32" for r in rows)
    lines = [line for line in (tmp_path / "SWEEP.md").read_text().splitlines() if line.startswith("| 0")]
    assert [line.split("|")[1].strip() for line in lines] == ["0", "0.1"]


def test_equal_sweep_values_are_one_value_and_its_episodes_count_once(tmp_path):
    from benchmarks.sweep import distinct_values, run_sweep

    assert distinct_values([1, 1.0, 0.5, True, "a", "a"]) == [1, 0.5, True, "a"]
    rows, table = run_sweep("paper-rl-v0", "measurement_noise", "std_own", [1, 1.0], policies=["zero"],
                            seeds=[20_000, 20_001], out=tmp_path, workers=1, progress=False)
    assert len(rows) == 2 and len(table) == 1 and table[0]["episodes"] == 2 and table[0]["counted"] == 2


def test_a_sweep_whose_policy_never_finishes_an_episode_still_plots(tmp_path):
    from benchmarks.sweep import main

    code = main(["--scenario", "paper-rl-v0", "--perturbation", "measurement_noise", "--param", "std_own",
                 "--values", "0", "0.1", "--policy", "tests.lb_entries:broken", "--seeds", "20000",
                 "--workers", "1", "--out", str(tmp_path / "a")])
    assert code == 0 and (tmp_path / "a" / "sweep.png").stat().st_size > 0
    assert "0/1 [0%, 79%] (1)" in (tmp_path / "a" / "SWEEP.md").read_text()
    code = main(["--scenario", "paper-rl-v0", "--perturbation", "measurement_noise", "--param", "std_own",
                 "--values", "0", "0.1", "--policy", "tests.lb_entries:broken", "--policy", "zero", "--seeds",
                 "20000", "--workers", "1", "--out", str(tmp_path / "b")])
    assert code == 0 and (tmp_path / "b" / "sweep.png").stat().st_size > 0


def test_a_sweep_says_why_its_episodes_failed(tmp_path, capsys):
    from benchmarks.sweep import main as sweep_main

    assert sweep_main(["--scenario", "paper-rl-v0", "--perturbation", "measurement_noise", "--param", "std_own",
                       "--values", "0.0", "--policy", "tests.lb_entries:broken", "--seeds", "20100",
                       "--out", str(tmp_path / "s"), "--workers", "1"]) == 0
    said = capsys.readouterr().out
    assert "failed: tests.lb_entries:broken at std_own = 0.0: 1 episode(s) failed:" in said
    assert "tests.lb_entries:broken at std_own = 0.0: 1 episode(s) failed:" in (tmp_path / "s" / "SWEEP.md").read_text()


def test_a_model_of_another_scenario_is_not_run_in_a_sweep_and_has_no_breaking_point(tmp_path):
    """Its cells are n/a (0 episodes counted): that is no loss of FTB at the first value."""
    from benchmarks.sweep import NOT_RUN, breaking_points, run_sweep

    rows, table = run_sweep("paper-noise-v0", "measurement_noise", "std_own", [0.0, 0.1],
                            policies=["models/paper-rl-v0", "zero"], seeds=[20_000], out=tmp_path, workers=1,
                            progress=False)
    assert {r["status"] for r in rows if r["policy"] == "models/paper-rl-v0"} == {"n/a"}
    assert breaking_points(table) == {"models/paper-rl-v0": NOT_RUN, "zero": None}
    assert "models/paper-rl-v0: not run (no episode counted)" in (tmp_path / "SWEEP.md").read_text()
