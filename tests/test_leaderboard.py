"""The leaderboard: reproducible numbers, batched cells, failure rows, caching, worker-independence, the
statistics, the Ray executor."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import benchmarks.leaderboard as lb
import benchmarks.runner as runner
from benchmarks.report import aggregate
from benchmarks.suite import get_suite
from training import sb3_policy
from training.entries import Entry

ROOT = Path(__file__).resolve().parents[1]
CHECKED_IN = {"suite-v2": ROOT / "leaderboard" / "results.json",
              "suite-v1": ROOT / "leaderboard" / "suite-v1" / "results.json",
              "suite-v0": ROOT / "leaderboard" / "suite-v0" / "results.json"}
VOLATILE = {"seconds", "traceback", "trace"}


def _episodes(rows):
    return {(r["policy"], r["scenario"], r["seed"]): {k: v for k, v in r.items() if k not in VOLATILE} for r in rows}


def _assert_reproduces(row: dict, ref: dict, key) -> None:
    """A float64 episode row (without VOLATILE fields) against its checked-in one: floats to 1e-6 relative, NaN equal
    to NaN (the tolerance of test_quick_run_reproduces_the_checked_in_leaderboard), the rest exactly."""
    for name, value in row.items():
        expected = ref[name]
        if isinstance(value, float):
            assert value == pytest.approx(expected, rel=1e-6, abs=1e-12) or (np.isnan(value) and np.isnan(expected)), \
                (key, name)
        else:
            assert value == expected, (key, name)


def _same(a: dict, b: dict) -> bool:
    """Equal episode tables, NaN equal to NaN (their JSON texts compare)."""
    return json.dumps(sorted(a.items(), key=str), sort_keys=True) == json.dumps(sorted(b.items(), key=str),
                                                                                 sort_keys=True)


@pytest.mark.slow
@pytest.mark.parametrize("suite_id", ["suite-v2", "suite-v1", "suite-v0"])
def test_quick_run_reproduces_the_checked_in_leaderboard(tmp_path, suite_id):
    """The scripted entries' episodes of the checked-in tables (suite-v0's were run one episode per
    process, so this also checks the batched cells against them). Float64 closed loops reproduce bit for
    bit on one machine, but libm and BLAS round the last bit differently on other CPUs and the unstable
    chains amplify it: up to 4e-9 relative between an AMD EPYC and the machine that wrote suite-v0, so the
    tolerance is 1e-6, far below any change of a controller. A learned entry's closed-loop numbers depend
    on the CPU's float32 kernels far beyond that; its actions on recorded observations are checked in
    tests/test_shipped_models.py, so here only its status is."""
    rows, _ = lb.run_leaderboard(suite_id, quick=True, out=tmp_path, workers=2, progress=False)
    assert all(r["status"] in ("ok", "n/a") for r in rows), [(r["policy"], r["scenario"], r["seed"], r["error"])
                                                             for r in rows if r["status"] not in ("ok", "n/a")]
    checked = _episodes(json.loads(CHECKED_IN[suite_id].read_text())["episodes"])
    mine = _episodes(rows)
    assert set(mine) <= set(checked)
    for key, row in mine.items():
        if row["arithmetic"] == "float32":
            assert row["status"] == checked[key]["status"], key
            continue
        _assert_reproduces(row, checked[key], key)
    md = (tmp_path / "LEADERBOARD.md").read_text()
    assert "## paper-rl-v0" in md and "Python" in md and (tmp_path / "episodes.csv").exists()
    assert list((tmp_path / "plots").glob("*_tail_rms.png")) and list((tmp_path / "plots").glob("*_tracking_error.png"))


def _cell(entry, path=None, scenario="chain3-v0", seeds=(20000, 20001, 20002), overrides=None):
    overrides = overrides or {}
    facts = runner.scenario_facts([(scenario, overrides)])
    parsed = Entry.parse(entry) if path is None else Entry(entry, "model", path)
    return runner.make_cell("test", parsed, scenario, scenario, overrides, seeds, None, 600.0,
                            facts[runner.variant_key(scenario, overrides)])


@pytest.mark.parametrize("entry, path", [
    ("observer-smc", None), ("static-consensus", None), ("random", None), ("oracle", None),
    ("models/chain3-dagger-v0", ROOT / "models/chain3-dagger-v0"),
    ("models/chain3-residual-v0", ROOT / "models/chain3-residual-v0")])
def test_a_batched_cell_gives_the_numbers_of_one_episode_at_a_time(entry, path):
    """Bit for bit for scripted entries; to float32 precision for learned ones (torch may round a batch
    differently from a single row)."""
    cell = _cell(entry, None if path is None else str(path))
    batch = runner.run_cell(cell)
    alone = [runner.run_cell(dict(cell, seeds=[seed]))[0] for seed in cell["seeds"]]
    assert [r["seed"] for r in batch] == list(cell["seeds"]) and all(r["status"] == "ok" for r in batch)
    for a, b in zip(batch, alone):
        for name, value in a.items():
            if name in VOLATILE:
                continue
            if isinstance(value, float) and a["arithmetic"] == "float32":
                assert value == pytest.approx(b[name], rel=1e-4, abs=1e-9) or (math.isnan(value) and math.isnan(
                    b[name])), name
            else:
                assert json.dumps(value) == json.dumps(b[name]), name


@pytest.mark.slow
def test_cells_run_in_chunks_give_the_same_table(tmp_path, monkeypatch):
    entries = ["observer-smc", "tests.lb_entries:fails_on_seed"]
    whole, _ = lb.run_leaderboard("suite-v0", policies=entries, out=tmp_path / "a", quick=True, workers=1,
                                  progress=False)
    monkeypatch.setattr(runner, "CHUNK_BYTES", 1)  # one env per chunk
    split, _ = lb.run_leaderboard("suite-v0", policies=entries, out=tmp_path / "b", quick=True, workers=2,
                                  progress=False)
    assert _same(_episodes(whole), _episodes(split))


def test_an_episode_that_fails_in_a_chunk_fails_alone():
    """A NaN action in one env of the batch: the entry is re-run episode by episode, only that one fails."""
    rows = runner.run_cell(_cell("tests.lb_entries:nan_on_seed", scenario="paper-rl-v0"))
    status = {r["seed"]: r["status"] for r in rows}
    assert status == {20000: "ok", 20001: "failed", 20002: "ok"}
    assert "ActionError" in rows[1]["error"]
    ok = runner.run_cell(_cell("zero", scenario="paper-rl-v0"))
    assert json.dumps(rows[0]["return"]) == json.dumps(ok[0]["return"])


def test_a_shipped_entry_that_is_missing_is_an_error_up_front(monkeypatch, tmp_path):
    from ftmas_env.errors import OptionError

    monkeypatch.setattr(sb3_policy, "SHIPPED_ROOT", tmp_path)
    with pytest.raises(OptionError, match="missing from this installation"):
        Entry.parse("models/chain3-ars-v0", shipped=True)


def test_failing_entries_give_failure_rows_and_the_rest_goes_on(tmp_path):
    entries = ["tests.lb_entries:broken", "tests.lb_entries:nan", "tests.lb_entries:slow", "tests.lb_entries:zero"]
    rows, aggs = lb.run_leaderboard(policies=entries, out=tmp_path, quick=True, workers=2, time_limit_s=1.0,
                                    progress=False)
    by = {}
    for r in rows:
        by.setdefault(r["policy"], []).append(r)
    assert all(r["status"] == "failed" and "broken on purpose" in r["error"] for r in by["tests.lb_entries:broken"])
    assert all(r["status"] == "failed" and "NaN" in r["error"] for r in by["tests.lb_entries:nan"])
    assert all(r["status"] == "failed" and "time limit" in r["error"] for r in by["tests.lb_entries:slow"])
    assert all(r["status"] == "ok" for r in by["tests.lb_entries:zero"])
    assert {a["policy"]: a["failed"] for a in aggs if a["scenario"] == "chain3-v0"}["tests.lb_entries:nan"] == 2


@pytest.mark.slow
def test_finished_cells_are_cached_and_workers_do_not_change_results(tmp_path, monkeypatch):
    entries = ["zero", "observer-smc"]
    one, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "a", quick=True, workers=1, progress=False)
    two, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "b", quick=True, workers=2, progress=False)
    assert _same(_episodes(one), _episodes(two))
    calls = []
    monkeypatch.setattr(runner, "run_cell", lambda task: calls.append(task))
    again, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "a", quick=True, workers=1, progress=False)
    assert calls == [] and _same(_episodes(again), _episodes(one))


def test_model_entries_run_only_where_they_were_trained(tmp_path):
    rows, _ = lb.run_leaderboard(policies=[str(ROOT / "models/paper-rl-v0")], out=tmp_path, quick=True, workers=1,
                                 progress=False)
    status = {r["scenario"]: r["status"] for r in rows}
    assert status == {"paper-rl-v0": "ok", "chain3-v0": "n/a"}


def test_aggregates():
    rows = [{"scenario": "s", "policy": "p", "seed": i, "status": "ok", "ftb_satisfied": i < 3, "return": -i,
             "max_ftb_ratio": 0.1 * i, "tail_rms": 0.1 * i, "settling_time": np.inf if i == 0 else 1.0,
             "observer_settling_time": None, "control_energy": 1.0, "chattering": 0.0, "episode_length": 10}
            for i in range(4)]
    (agg,) = aggregate(rows)
    assert agg["ftb_success_rate"] == 0.75 and agg["settling_time_never"] == 1
    assert (agg["successes"], agg["counted"]) == (3, 4)
    assert agg["tail_rms_mean"] == pytest.approx(0.15) and agg["tail_rms_ci_low"] <= 0.15 <= agg["tail_rms_ci_high"]
    assert agg["max_ftb_ratio_worst"] == pytest.approx(0.3) and agg["max_ftb_ratio_mean"] == pytest.approx(0.15)
    assert agg["tail_rms_iqm"] == pytest.approx(0.15)  # the middle two of 0, 0.1, 0.2, 0.3
    assert math.isnan(agg["observer_settling_time_mean"]) and math.isnan(agg["observer_settling_time_ci_low"])
    assert json.dumps(agg) == json.dumps(aggregate(rows)[0])  # the bootstrap's generator is fixed
    with pytest.raises(ValueError, match="unknown suite"):
        get_suite("suite-v9")


@pytest.mark.slow
def test_ray_executor_gives_the_local_table(tmp_path):
    ray = pytest.importorskip("ray")
    entries = ["zero", "oracle"]
    local, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "local", quick=True, workers=1, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "ray", quick=True, executor="ray",
                                       progress=False)
    finally:
        ray.shutdown()
    assert _same(_episodes(remote), _episodes(local))


@pytest.mark.parametrize("suite_id", ["suite-v0", "suite-v1", "suite-v2"])
def test_suite_seeds_are_test_data_only(suite_id):
    from ftmas_env import get_scenario
    from ftmas_env.seeding import HELD_OUT_SEEDS, SUITE_SEED_START
    from training.runs import EVAL_SEEDS, check_eval_seeds

    suite = get_suite(suite_id)
    assert min(suite.seeds) >= SUITE_SEED_START and not set(suite.seeds) & set(HELD_OUT_SEEDS)
    assert set(suite.quick_seeds) <= set(suite.seeds) and not set(EVAL_SEEDS) & set(suite.seeds)
    with pytest.raises(ValueError, match="eval_seeds"):
        check_eval_seeds(list(suite.seeds[:3]))
    for variant in suite.variants:
        get_scenario(variant.scenario, **dict(variant.overrides))  # every variant builds
    if suite_id != "suite-v0":
        assert len(suite.seeds) >= 100 and all((ROOT / run).parent.parent.name == "seeds"
                                               for _, runs in suite.training_runs for run in runs)


@pytest.mark.parametrize("label", ["chain3-v0+gust", "chain3-v0+pulse", "chain3-v0+mismatch", "chain3-directed-v0",
                                   "chain3-rl-v0"])
def test_a_cell_that_suite_v2_adds_reproduces_its_checked_in_episodes(label):
    """The observer + SMC's first two episodes of each kind of scenario suite-v2 adds (the quick subset has suite-v1's
    two), against leaderboard/results.json, to the tolerance of the quick run's test."""
    variant = get_suite("suite-v2").variant(label)
    cell = _cell("observer-smc", scenario=variant.scenario, seeds=(20100, 20101), overrides=dict(variant.overrides))
    cell["name"] = label
    checked = _episodes(json.loads(CHECKED_IN["suite-v2"].read_text())["episodes"])
    for row in _episodes(runner.run_cell(cell)).values():
        _assert_reproduces(row, checked[("observer-smc", label, row["seed"])], label)


def test_suite_v2_keeps_suite_v1_and_adds_each_family_as_its_registered_scenario():
    """suite-v2 keeps suite-v1's scenarios, seeds and entries; a family variant is chain3-v0 with the perturbations
    of the registered scenario of that family, the same scenario but for its id and description."""
    from ftmas_env import get_scenario

    v1, v2 = get_suite("suite-v1"), get_suite("suite-v2")
    assert v2.variants[:len(v1.variants)] == v1.variants and v2.seeds == v1.seeds
    assert set(v1.entries()) < set(v2.entries())
    labels = [v.label for v in v2.variants]
    assert len(set(labels)) == len(labels)
    for family in ("exo", "gust", "bandgust", "pulse", "fault", "mismatch"):
        variant = v2.variant(f"chain3-v0+{family}")
        assert variant.out_of_distribution and variant.scenario == "chain3-v0"
        mine = get_scenario(variant.scenario, **dict(variant.overrides)).to_dict()
        registered = get_scenario(f"chain3-{family}-v0").to_dict()
        for field in ("id", "description"):
            mine.pop(field), registered.pop(field)
        assert mine == registered, family
    for scenario in ("chain3-unmeasured-v0", "chain3-directed-v0", "chain3-rl-v0", "chain4-rl-v0"):
        assert v2.variant(scenario).overrides == ()


def test_a_model_on_a_variant_of_another_layout_is_not_applicable():
    """chain3-v0 with two agents on a path has max degree 1: the models trained at degree 2 cannot act."""
    rows = runner.run_cell(_cell("models/chain3-ars-v0", str(ROOT / "models/chain3-ars-v0"), seeds=(20000,),
                                 overrides={"n_agents": 2}))
    assert rows[0]["status"] == "n/a" and "layout" in rows[0]["error"]


def test_model_entries_without_the_rl_extra_are_an_error_up_front(monkeypatch, tmp_path):
    import importlib.util

    from ftmas_env.errors import OptionError

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "stable_baselines3"
                        else real(name, *a))
    with pytest.raises(OptionError, match=r"rl extra"):
        lb.run_leaderboard(policies=["zero", str(ROOT / "models/chain3-ars-v0")], out=tmp_path, quick=True,
                           progress=False)
    assert not (tmp_path / "LEADERBOARD.md").exists()
    lb.run_leaderboard(policies=["zero"], out=tmp_path, quick=True, workers=1, progress=False)  # baselines run
