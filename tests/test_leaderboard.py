"""The leaderboard: reproducible numbers, failure rows, caching, worker-independence, the Ray executor."""

import json
from pathlib import Path

import numpy as np
import pytest

import benchmarks.leaderboard as lb
from benchmarks.report import aggregate, bootstrap_ci
from benchmarks.suite import get_suite

CHECKED_IN = Path(__file__).resolve().parents[1] / "leaderboard" / "results.json"
VOLATILE = {"seconds", "traceback", "trace"}


def _episodes(rows):
    return {(r["policy"], r["scenario"], r["seed"]): {k: v for k, v in r.items() if k not in VOLATILE} for r in rows}


def _same(a: dict, b: dict) -> bool:
    """Equal episode tables, NaN equal to NaN (their JSON texts compare)."""
    return json.dumps(sorted(a.items(), key=str), sort_keys=True) == json.dumps(sorted(b.items(), key=str),
                                                                                 sort_keys=True)


def test_quick_run_reproduces_the_checked_in_leaderboard(tmp_path):
    rows, _ = lb.run_leaderboard(quick=True, out=tmp_path, workers=2, progress=False)
    assert all(r["status"] in ("ok", "n/a") for r in rows), [(r["policy"], r["scenario"], r["seed"], r["error"])
                                                             for r in rows if r["status"] not in ("ok", "n/a")]
    checked = _episodes(json.loads(CHECKED_IN.read_text())["episodes"])
    mine = _episodes(rows)
    assert set(mine) <= set(checked)
    for key, row in mine.items():
        # Scripted entries run numpy in float64 and reproduce to 1e-9; a learned entry runs torch's float32
        # kernels, which differ between CPUs, so its numbers reproduce to float32 precision (run through
        # the closed loop of a whole episode).
        rel = 1e-4 if row["arithmetic"] == "float32" else 1e-9
        for name, value in row.items():
            ref = checked[key][name]
            if isinstance(value, float):
                assert value == pytest.approx(ref, rel=rel, abs=1e-12) or (np.isnan(value) and np.isnan(ref)), \
                    (key, name)
            else:
                assert value == ref, (key, name)
    md = (tmp_path / "LEADERBOARD.md").read_text()
    assert "## paper-rl-v0" in md and "Python" in md and (tmp_path / "episodes.csv").exists()
    assert list((tmp_path / "plots").glob("*_tail_rms.png")) and list((tmp_path / "plots").glob("*_tracking_error.png"))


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


def test_finished_cells_are_cached_and_workers_do_not_change_results(tmp_path, monkeypatch):
    entries = ["zero", "observer-smc"]
    one, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "a", quick=True, workers=1, progress=False)
    two, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "b", quick=True, workers=2, progress=False)
    assert _same(_episodes(one), _episodes(two))
    calls = []
    monkeypatch.setattr(lb, "run_cell", lambda task: calls.append(task))
    again, _ = lb.run_leaderboard(policies=entries, out=tmp_path / "a", quick=True, workers=1, progress=False)
    assert calls == [] and _same(_episodes(again), _episodes(one))


def test_model_entries_run_only_where_they_were_trained(tmp_path):
    rows, _ = lb.run_leaderboard(policies=["models/paper-rl-v0"], out=tmp_path, quick=True, workers=1,
                                 progress=False)
    status = {r["scenario"]: r["status"] for r in rows}
    assert status == {"paper-rl-v0": "ok", "chain3-v0": "n/a"}


def test_aggregates_and_bootstrap():
    lo, hi = bootstrap_ci(np.array([1.0, 2.0, 3.0, 4.0]))
    assert lo < 2.5 < hi and bootstrap_ci(np.array([1.0, 2.0])) == bootstrap_ci(np.array([1.0, 2.0]))
    rows = [{"scenario": "s", "policy": "p", "seed": i, "status": "ok", "ftb_satisfied": i < 3, "return": -i,
             "max_ftb_ratio": 0.5, "tail_rms": 0.1 * i, "settling_time": np.inf if i == 0 else 1.0,
             "observer_settling_time": None, "control_energy": 1.0, "chattering": 0.0, "episode_length": 10}
            for i in range(4)]
    (agg,) = aggregate(rows)
    assert agg["ftb_success_rate"] == 0.75 and agg["settling_time_never"] == 1
    assert agg["tail_rms_mean"] == pytest.approx(0.15) and agg["tail_rms_ci_low"] <= 0.15 <= agg["tail_rms_ci_high"]
    with pytest.raises(ValueError, match="unknown suite"):
        get_suite("suite-v9")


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
