"""The shipped learned models act as recorded, open loop: on the observations of MODEL_DIR/open_loop.npz
they return the recorded actions to float32 precision, whatever the CPU.

A closed-loop episode metric of a learned model is not compared with a number from another CPU: the
episode amplifies the last-bit differences of torch's float32 kernels (benchmarks/record_model_checks.py).
Re-record after retraining a model: ``python -m benchmarks.record_model_checks MODEL_DIR``.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import torch

from benchmarks.record_model_checks import MODELS, RECORD, action_error, load_model, model_folders, network
from training.sb3_policy import model_config, model_files

# Tolerance on |action - recorded| in units of the network's action in [-1, 1] (the actions are bounded
# by 1, so an absolute tolerance is a relative one of the full range). float32 resolves 2^-24 = 6e-8 at
# that size; another CPU sums a layer's products in another order, with or without FMA, and rounds
# tanh differently, an error of a few float32 ulps per layer that the layers carry to the output.
# Moving every weight by one float32 ulp, all in the same direction (a bias that does not average out
# as rounding does), moves the shipped models' actions by at most 1.7e-6 (the 128x128 imitation
# network; 5e-7 for the others): ATOL leaves a factor of 6 over that, and is 70 times below what
# scaling every weight by 1.001 does (at least 6.8e-4), let alone another model.
ATOL = 1e-5
MAX_BYTES = 1 << 20

RECORDED = sorted(p.parent for p in MODELS.rglob(RECORD))


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: a model acts on a dozen rows, where more threads only wait for each other (and
    for a busy core), 30 times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _name(folder) -> str:
    return str(folder.relative_to(MODELS))


def _record(folder) -> dict:
    with np.load(folder / RECORD) as data:
        return dict(data)


def _changed(folder, change):
    """The model of ``folder`` loaded afresh, every weight of its torch policy w replaced by change(w)."""
    policy = load_model(folder)
    with torch.no_grad():
        for p in network(policy).parameters():
            p.copy_(torch.from_numpy(change(p.detach().numpy())))
    return policy


def _scenario_key(folder) -> str:
    config = model_config(folder)
    return json.dumps([config["scenario"], config.get("overrides", {})], sort_keys=True)


def _same_scenario_pairs() -> list[tuple]:
    """(recorded model, another recorded model on its scenario and overrides) for each such model."""
    ordered = sorted(RECORDED, key=_scenario_key)
    groups = [list(g) for _, g in itertools.groupby(ordered, key=_scenario_key)]
    return [(a, g[(i + 1) % len(g)]) for g in groups if len(g) > 1 for i, a in enumerate(g)]


def test_every_shipped_model_has_a_record():
    shipped = model_folders()
    assert shipped
    missing = [_name(f) for f in shipped if not (f / RECORD).is_file()]
    assert not missing, f"no {RECORD} in {missing}: run python -m benchmarks.record_model_checks"


@pytest.mark.parametrize("folder", RECORDED, ids=_name)
def test_record_describes_its_model(folder):
    data, config = _record(folder), model_config(folder)
    assert str(data["scenario"]) == config["scenario"]
    assert json.loads(str(data["overrides"])) == config.get("overrides", {})
    assert data["observations"].dtype == np.float64 and data["episode_start"][0].all()
    assert not data["episode_start"][1:].any()
    assert (folder / RECORD).stat().st_size < MAX_BYTES
    assert folder / RECORD not in model_files(folder)  # not part of the leaderboard cache's fingerprint


@pytest.mark.parametrize("folder", RECORDED, ids=_name)
def test_actions_as_recorded(folder):
    assert action_error(load_model(folder), _record(folder)) <= ATOL


@pytest.mark.parametrize("folder", RECORDED, ids=_name)
def test_actions_as_recorded_with_weights_one_ulp_off(folder):
    policy = _changed(folder, lambda w: np.nextafter(w, np.float32(np.inf)))
    assert action_error(policy, _record(folder)) <= ATOL


@pytest.mark.parametrize("folder", RECORDED, ids=_name)
def test_scaled_weights_fail(folder):
    policy = _changed(folder, lambda w: w * np.float32(1.001))
    assert action_error(policy, _record(folder)) > ATOL


@pytest.mark.parametrize(("folder", "other"), _same_scenario_pairs(), ids=_name)
def test_another_model_fails(folder, other):
    assert action_error(load_model(other), _record(folder)) > ATOL


RUN_FOLDERS = sorted(p.parent for p in MODELS.rglob("config.json"))


def _training_config(folder):
    """training/configs/NAME.yaml of models/NAME or models/seeds/NAME/seed-S."""
    from training.runs import config_path

    parts = folder.relative_to(MODELS).parts
    return config_path(parts[1] if parts[0] == "seeds" else parts[0])


@pytest.mark.parametrize("folder", RUN_FOLDERS, ids=_name)
def test_a_shipped_run_records_the_trainer_that_made_it(folder):
    """ARS and DAgger save their linear policy as a PPO model: their config says so (model_format) without
    claiming the PPO trainer made them; the trainer is the one the model's training config names."""
    from benchmarks.speed_train_runs import trainer_of

    config = model_config(folder)
    assert config["trainer"] == trainer_of(_training_config(folder))
    if config["trainer"] in ("ars", "dagger"):
        assert config["model_format"] == "ppo" and "algorithm" not in config


def _differences(config: dict, recorded: dict, path: str = "") -> list[str]:
    """Where a run's recorded config (config.json) does not hold a training config's value, key by key inside the
    sections (the run records every default it used as well)."""
    found = []
    for key, value in config.items():
        where = f"{path}{key}"
        if isinstance(value, dict) and isinstance(recorded.get(key), dict):
            found += _differences(value, recorded[key], f"{where}.")
        elif recorded.get(key, "<absent>") != value:
            found.append(f"{where}: config {value!r}, run {recorded.get(key, '<absent>')!r}")
    return found


@pytest.mark.parametrize("folder", RUN_FOLDERS, ids=_name)
def test_a_shipped_run_was_trained_with_the_config_of_its_name(folder):
    """models/NAME and models/seeds/NAME/seed-S hold every value of training/configs/NAME.yaml (the seed aside):
    the config a user retrains the model with is the one that made it."""
    import yaml

    config = yaml.safe_load(_training_config(folder).read_text())
    config.pop("seed")
    assert _differences(config, model_config(folder)) == []


PROBED = sorted(p.parent for p in MODELS.rglob("probes.json"))


@pytest.mark.parametrize("folder", PROBED, ids=_name)
def test_a_probed_run_trained_its_best_probe_and_its_evaluations_begin_as_that_probes(folder):
    """A run with ``probes`` (training.benchmarl_trainer): probes.json names the seed whose best row of probes.csv
    ranks first (FTB rate, then return; the lowest of equals) among the config's probed seeds, and the run's
    eval.csv begins with that probe's periodic evaluations, value for value: the model is that seed's run."""
    import csv

    from training.benchmarl_trainer import PROBE_SEED_STRIDE

    config = model_config(folder)
    with (folder / "probes.csv").open() as f:
        rows = list(csv.DictReader(f))
    seeds = [config["seed"] + PROBE_SEED_STRIDE * k for k in range(config["probes"])]
    assert sorted({int(r["seed"]) for r in rows}) == seeds
    best = {s: max((float(r["ftb_success_rate"]), float(r["return"])) for r in rows if int(r["seed"]) == s)
            for s in seeds}
    trained = json.loads((folder / "probes.json").read_text())["trained_seed"]
    assert trained == max(seeds, key=lambda s: (best[s], -s))
    probe = [{k: v for k, v in r.items() if k != "seed"} for r in rows if int(r["seed"]) == trained][:-1]
    with (folder / "eval.csv").open() as f:
        evaluations = list(csv.DictReader(f))
    assert len(probe) >= 2 and evaluations[:len(probe)] == probe
