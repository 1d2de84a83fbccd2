"""The speed scripts write where the user can find their results (``benchmarks.speed_results``), and speed_env
runs against either name of mpe2's simple_spread. No benchmark is timed here."""

import importlib
import json
import sys
from pathlib import Path

import pytest

import ftmas_env
from benchmarks import speed_env, speed_results
from benchmarks.speed_results import options, results_dir, write_results
from ftmas_env.errors import OptionError

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ("speed_baseline", "speed_design", "speed_env", "speed_perturbations", "speed_ppo", "speed_runner",
           "speed_train_runs", "speed_training")


def test_write_results_goes_to_the_folder_named_by_out(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = options(speed_env.__doc__, ["--out", str(tmp_path / "mine" / "results")])
    path = write_results("speed_test", {"rate": 1.5}, args.out)
    assert path == tmp_path / "mine" / "results" / "speed_test.json"
    assert json.loads(path.read_text()) == {"rate": 1.5}
    assert f"results written to {path.resolve()}" in capsys.readouterr().out


def test_without_out_results_go_to_a_checkouts_results_folder_else_the_current_one(tmp_path, monkeypatch):
    beside_package = Path(speed_results.__file__).parent / "results" / "speed_test.json"
    monkeypatch.chdir(tmp_path)  # not a checkout: the current folder
    assert write_results("speed_test", {}).resolve() == tmp_path / "speed_test.json"
    (tmp_path / "benchmarks" / "results").mkdir(parents=True)  # a checkout's folder of results
    assert write_results("speed_test", {}).resolve() == tmp_path / "benchmarks" / "results" / "speed_test.json"
    assert not beside_package.exists()


def test_out_naming_a_file_is_an_option_error(tmp_path):
    (tmp_path / "taken").write_text("")
    with pytest.raises(OptionError, match="--out .*taken is a file: name a folder"):
        results_dir(tmp_path / "taken")


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_speed_script_refuses_an_out_that_is_a_file_before_measuring(script, tmp_path, capsys):
    module = importlib.import_module(f"benchmarks.{script}")
    (tmp_path / "taken").write_text("")
    with pytest.raises(SystemExit) as stop:
        module.main(["--out", str(tmp_path / "taken")])
    assert stop.value.code == 2 and "taken is a file: name a folder" in capsys.readouterr().err


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_speed_script_takes_out(script, capsys):
    module = importlib.import_module(f"benchmarks.{script}")
    with pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code == 0 and "--out" in capsys.readouterr().out


def fake_mpe2(root: Path, version: str, names) -> None:
    """An mpe2 package of ``version`` in ``root`` whose simple_spread modules are ``names``."""
    package = root / "mpe2"
    package.mkdir()
    (package / "__init__.py").write_text("")
    for name in names:
        (package / f"{name}.py").write_text("def parallel_env(**kwargs):\n    return Env()\n\n\nclass Env:\n"
                                            "    agents = ['agent_0']\n\n    def reset(self, seed=None):\n"
                                            "        pass\n\n    def action_space(self, agent):\n"
                                            "        import gymnasium\n"
                                            "        return gymnasium.spaces.Box(0.0, 1.0, (5,))\n\n"
                                            "    def step(self, actions):\n        pass\n")
    info = root / f"mpe2-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: mpe2\nVersion: {version}\n")


@pytest.fixture
def mpe2_at(tmp_path, monkeypatch):
    """Install a fake mpe2 (``fake_mpe2``'s arguments) for this test only."""
    for name in [m for m in sys.modules if m == "mpe2" or m.startswith("mpe2.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    return lambda version, names: fake_mpe2(tmp_path, version, names)


@pytest.mark.parametrize("version, names, used", [("1.1.1", ["simple_spread_v3"], "simple_spread_v3"),
                                                  ("1.2.0", ["simple_spread_v4"], "simple_spread_v4")])
def test_speed_env_runs_against_either_simple_spread_and_says_which(mpe2_at, monkeypatch, version, names, used):
    mpe2_at(version, names)
    monkeypatch.setattr(speed_env, "best_rates", lambda fns, n, repeats: {name: 2.0 for name in fns})
    out = speed_env.parallel_env_vs_mpe()
    assert out["mpe2_env"] == used and out["mpe2_version"] == version and out[f"mpe2_{used}_steps_per_s"] == 2.0


def test_speed_env_without_simple_spread_names_the_bench_extra(mpe2_at):
    mpe2_at("9.0.0", [])
    with pytest.raises(OptionError, match=r"mpe2 9.0.0 has none of simple_spread_v3, simple_spread_v4.*\[bench\]"):
        speed_env.simple_spread()


def test_the_bench_extra_pins_the_mpe2_of_the_readme_table():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    bench = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["bench"]
    assert "mpe2==1.1.1" in bench
    assert "mpe2 1.1.1" in (ROOT / "README.md").read_text()


def test_every_shipped_model_config_names_the_trainer_that_retrains_it():
    from benchmarks.speed_train_runs import trainer_of
    from benchmarks.suite import SHIPPED_MODELS
    from training.runs import config_path

    trainers = {m.split("/")[-1]: trainer_of(config_path(m.split("/")[-1])) for m in SHIPPED_MODELS}
    assert trainers == {"paper-rl-v0": "ppo", "chain3-ars-v0": "ars", "chain4-ars-v0": "ars",
                        "chain3-residual-v0": "ars", "chain4-residual-v0": "ars", "chain3-dagger-v0": "dagger",
                        "chain4-dagger-v0": "dagger", "chain3-large-ars-v0": "ars"}


@pytest.mark.parametrize("config", sorted((ROOT / "training" / "configs").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_config_is_a_valid_config_of_the_trainer_its_header_names(config):
    """Each experiment's config (docs/LEARNING.md) loads and checks as its trainer would before a run, and its
    scenario (with the config's overrides) builds."""
    import importlib

    from benchmarks.speed_train_runs import trainer_of
    from training.runs import load_config
    from training.train import TRAINERS

    trainer = trainer_of(config)
    if trainer == "rllib":
        pytest.importorskip("ray")  # the rllib trainer imports Ray (the ray extra; CI's Ray stage has it)
    if trainer == "benchmarl":
        pytest.importorskip("benchmarl")  # the marl extra (CI's last stage has it)
    if trainer in ("ppo", "sac", "td3"):
        rl = importlib.import_module("training.rl")
        cfg = rl.check_config(rl.config_for(trainer, config))
    else:
        module = importlib.import_module(TRAINERS[trainer])
        sections = {"rllib": ("ppo",), "benchmarl": getattr(module, "SECTIONS", ())}.get(trainer, ())
        cfg = module.check_config(load_config(config, module.DEFAULTS, sections=sections))
    assert ftmas_env.get_scenario(cfg["scenario"], **cfg["overrides"]).id == cfg["scenario"]
