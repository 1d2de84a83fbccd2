"""Speed of the leaderboard's runner (README, speed table). Writes speed_runner.json (where: see
``benchmarks.speed_results``).

Per cell (an entry on a scenario over the first 100 seeds of suite-v1): episodes per second through the
runner (``benchmarks.runner.run_cells``: a worker process per chunk, loading the entry, the cache files,
the report's rows) against the bare batched rollout of the same seeds in this process (the policy built
once, outside the timing). Goal: the runner at least 0.5 of the bare rollout. With ``--suites``, also the
wall and CPU time of a whole ``ftmas leaderboard`` run of each suite into a fresh folder (minutes).

Run: ``python -m benchmarks.speed_runner [--suites]`` alone on the machine.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

from benchmarks.cache import CellCache
from benchmarks.runner import make_cell, record_every, run_cells, scenario_facts, variant_key
from benchmarks.speed_results import options, write_results
from benchmarks.suite import get_suite
from training.entries import Entry

CELLS = (("observer-smc", "paper-rl-v0"), ("static-consensus", "chain3-v0"), ("observer-smc", "paper-v0"))


def bare_rollout(entry: str, scenario: str, seeds) -> float:
    """Seconds of the batched rollout of ``seeds`` alone (the policy built before the clock starts)."""
    from ftmas_env import get_scenario
    from ftmas_env.policy import rollout
    from training.evaluate import load_policy

    sc = get_scenario(scenario)
    policy = load_policy(entry, sc)
    start = time.perf_counter()
    rollout(sc, policy, seeds=list(seeds), record_every=record_every(sc))
    return time.perf_counter() - start


def through_runner(entry: str, scenario: str, seeds, folder: Path) -> float:
    """Seconds of the same cell through the runner, into an empty cache, on one worker."""
    facts = scenario_facts([(scenario, {})])
    cell = make_cell("speed", Entry.parse(entry), scenario, scenario, {}, seeds, seeds[0], 3600.0,
                     facts[variant_key(scenario, {})])
    start = time.perf_counter()
    rows = run_cells([cell], CellCache(folder), 1, "local", None, progress=False)
    seconds = time.perf_counter() - start
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["status"] != "ok"]
    return seconds


def time_suite(suite_id: str) -> dict:
    """Wall and CPU seconds (with the workers) of ``ftmas leaderboard --suite SUITE`` into a fresh folder."""
    with tempfile.TemporaryDirectory() as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "ftmas_env.cli", "leaderboard", "--suite", suite_id, "--out", out],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        with open(Path(out) / "episodes.csv", newline="") as f:
            episodes = sum(1 for _ in csv.DictReader(f))  # the table's rows (not cells x seeds: some runs skip OOD)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "episodes": episodes, "workers": 2}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suites", action="store_true", help="also time whole suite-v0 and suite-v1 runs (minutes)")
    args = options(__doc__, argv, p)
    warnings.filterwarnings("ignore")
    seeds = list(get_suite("suite-v1").seeds)
    results = {"machine": f"{os.cpu_count()} CPUs", "cells": {}}
    for entry, scenario in CELLS:
        bare = bare_rollout(entry, scenario, seeds)
        with tempfile.TemporaryDirectory() as folder:
            runner = through_runner(entry, scenario, seeds, Path(folder))
        results["cells"][f"{entry} on {scenario}"] = {
            "episodes": len(seeds), "bare_episodes_per_s": round(len(seeds) / bare, 2),
            "runner_episodes_per_s": round(len(seeds) / runner, 2), "runner_over_bare": round(bare / runner, 3)}
    if args.suites:
        results["suites"] = {suite_id: time_suite(suite_id) for suite_id in ("suite-v0", "suite-v1")}
    write_results("speed_runner", results, args.out)


if __name__ == "__main__":
    main()
