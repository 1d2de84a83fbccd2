"""What an installed wheel needs beyond the checkout: shipped configs by name, shipped models found from
any folder, and both in the package data (the CI stage .ci/wheel installs the wheel and runs the commands)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ftmas_env.errors import OptionError
from training.entries import Entry
from training.runs import CONFIGS, config_path

ROOT = Path(__file__).resolve().parents[1]


def test_a_shipped_config_is_found_by_its_name_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert config_path("chain3-ars-v0") == CONFIGS / "chain3-ars-v0.yaml"
    assert config_path("chain3-ars-v0.yaml") == CONFIGS / "chain3-ars-v0.yaml"
    (tmp_path / "chain3-ars-v0.yaml").write_text("seed: 3\n")
    assert config_path("chain3-ars-v0.yaml") == Path("chain3-ars-v0.yaml")  # a file here is the one named
    proc = subprocess.run([sys.executable, "-m", "ftmas_env.cli", "train", "ars", "--config", "no-such-config",
                           "--out", str(tmp_path / "run")], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and "chain3-ars-v0" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_a_shipped_model_is_found_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert Entry.parse("models/chain3-ars-v0").path == str(ROOT / "models" / "chain3-ars-v0")
    with pytest.raises(OptionError, match="no shipped model of that name"):
        Entry.parse("models/../models/chain3-ars-v0")  # only the project's own folder names
    assert Entry.parse("models/chain3-ars-v0/model.zip").path == str(ROOT / "models" / "chain3-ars-v0" / "model.zip")
    (tmp_path / "models" / "chain3-ars-v0").mkdir(parents=True)
    shutil.copy(ROOT / "models" / "chain3-ars-v0" / "model.zip", tmp_path / "models" / "chain3-ars-v0")
    assert Entry.parse("models/chain3-ars-v0").path == "models/chain3-ars-v0"  # a model folder here comes first


def test_the_package_data_holds_every_shipped_model_file_and_config():
    import fnmatch

    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    tracked = subprocess.run(["git", "ls-files", "models", "training/configs"], capture_output=True, text=True,
                             cwd=ROOT).stdout.split()
    if not tracked:
        pytest.skip("not a git checkout")
    needed = [f for f in tracked if not f.endswith(".png")]  # the curves are documentation, not model files
    for name in needed:
        package, _, rest = name.partition("/")
        patterns = data.get(package, [])
        assert any(fnmatch.fnmatch(rest, pattern) for pattern in patterns), name
    assert json.loads((ROOT / "models" / "chain3-ars-v0" / "config.json").read_text())["scenario"] == "chain3-v0"


def test_a_command_that_needs_an_extra_names_it_in_one_line(tmp_path):
    """Without stable-baselines3 (blocked in a subprocess) the trainers say which extra to install, after
    checking their own config; without Ray, --executor ray says so before anything runs."""
    block = "import sys; sys.modules['stable_baselines3'] = None; sys.modules['ray'] = None; " \
            "from ftmas_env.cli import main; raise SystemExit(main(sys.argv[1:]))"
    bad = tmp_path / "bad.yaml"
    bad.write_text("iterations: -1\n")
    cases = ((["train", "ars", "--config", "chain3-ars-v0", "--iterations", "1", "--out", "r1"], "rl extra"),
             (["train", "ars", "--config", str(bad), "--out", "r2"], "iterations"),
             (["leaderboard", "--quick", "--policy", "zero", "--executor", "ray", "--out", "b"], "ray extra"))
    for args, text in cases:
        proc = subprocess.run([sys.executable, "-c", block, *args], capture_output=True, text=True, cwd=tmp_path,
                              timeout=300)
        assert proc.returncode == 2 and text in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, \
            (args, proc.stderr)
