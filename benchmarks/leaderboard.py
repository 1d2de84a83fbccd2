"""``ftmas leaderboard``: policies x a versioned suite x seeds, locally or on a Ray cluster.

    ftmas leaderboard                                  # suite-v2, every default entry -> ./leaderboard/
    ftmas leaderboard --suite suite-v1 --out lb-v1     # an earlier suite (suite-v0: 5 seeds per cell), as it was
    ftmas leaderboard --quick                          # a smoke run on the suite's quick subset
    ftmas leaderboard --policy mypkg.agents:make_policy --policy runs/ppo/model.zip
    ftmas leaderboard --executor ray --address auto    # on a running Ray cluster

**Submitting an entry.** An entry is anything that satisfies ``ftmas_env.policy.Policy``: give it as
``module:factory`` (``factory(scenario) -> Policy``; the module must be importable) or as a model path
(a stable-baselines3 ``.zip`` or its run folder, which records the scenario it was trained on and is
evaluated there only: on its variants too, where its observation layout allows). **What runs with your
rights**: the module of a ``module:factory`` entry you name (imported, and its factory and policy called),
and the pickles of a model you name (``model.zip``, ``vecnormalize.pkl``; unpickling can run any code).
The default entries are the project's baselines and the models shipped with the project (and the other
training seeds of each); nothing is looked up in the working directory unless you name it.

A cell is one entry on one scenario over the suite's seeds; it runs as batched rollouts of chunks of
seeds, each chunk in a worker process that the runner kills at its deadline (``benchmarks.runner`` says
what a failing chunk gives), so no entry can hang the run, and an episode whose entry raises, exits,
crashes, returns NaN or times out is a failure row that counts as an FTB failure. Finished episodes are
cached in ``OUT/.cache`` under a key that covers everything their result depends on
(``benchmarks.cache``), so a rerun, or a run resumed after SIGINT/SIGTERM, only runs what is missing.
Results do not depend on the number of workers.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from benchmarks.cache import CellCache
from benchmarks.executors import Stopped
from benchmarks.report import write_outputs
from benchmarks.runner import check_options, failure_notes, make_cell, run_cells, scenario_facts, variant_key
from benchmarks.suite import get_suite
from training.entries import check_model_support, parse_entries


def regenerate_command(suite_id: str, entries: list[str] | None, out: Path, quick: bool) -> str:
    """The command line that makes this table again."""
    parts = ["ftmas", "leaderboard", "--suite", suite_id]
    if quick:
        parts.append("--quick")
    for entry in entries or ():
        parts += ["--policy", entry]
    parts += ["--out", str(out)]
    return shlex.join(parts)


def run_leaderboard(suite_id: str = "suite-v2", policies: list[str] | None = None, out: str | Path = "leaderboard",
                    quick: bool = False, workers: int = 2, executor: str = "local", address: str | None = None,
                    time_limit_s: float | None = None, progress: bool = True):
    """Run (or take from the cache) every cell and write the leaderboard files; returns (rows, aggregates).

    Raises Stopped if SIGINT or SIGTERM ends the run (the finished chunks are cached: rerun to resume).
    """
    workers, time_limit_s = check_options(workers, time_limit_s, executor)
    suite = get_suite(suite_id)
    out = Path(out)
    shipped = policies is None
    entries = parse_entries(suite.entries() if shipped else policies, shipped)
    check_model_support(entries)
    limit = suite.time_limit_s if time_limit_s is None else time_limit_s
    cache = CellCache(out / ".cache")
    plan = suite.cells(quick)
    facts = scenario_facts((v.scenario, dict(v.overrides)) for v, _ in plan)
    skip = suite.other_runs() if shipped else set()
    cells = [make_cell(suite.id, entry, v.label, v.scenario, dict(v.overrides), seeds, seeds[0], limit,
                       facts[variant_key(v.scenario, dict(v.overrides))])
             for v, seeds in plan for entry in entries if not (v.out_of_distribution and entry.name in skip)]
    rows = run_cells(cells, cache, workers, executor, address, progress)
    ordered = sorted(rows, key=lambda r: (r["scenario"], r["policy"], r["seed"]))
    seeds = sorted({seed for _, s in plan for seed in s})
    command = regenerate_command(suite.id, None if shipped else [e.name for e in entries], out, quick)
    aggregates = write_outputs(out, suite, ordered, command, seeds, cache.problems)
    return ordered, aggregates


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ftmas leaderboard", description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="suite-v2", help="suite-v2 (default), suite-v1 or suite-v0")
    p.add_argument("--policy", action="append", help="an entry (repeatable): a baseline name, a model path, or "
                   "module:factory; default: the suite's entries")
    p.add_argument("--out", default="leaderboard", help="output folder (default ./leaderboard)")
    p.add_argument("--quick", action="store_true", help="the suite's quick subset, a smoke run")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray runtime)")
    p.add_argument("--time-limit", type=float, help="seconds per chunk of a cell (default: the suite's)")
    args = p.parse_args(argv)
    try:
        rows, _ = run_leaderboard(args.suite, args.policy, args.out, args.quick, args.workers, args.executor,
                                  args.address, args.time_limit)
    except Stopped as exc:
        print(f"ftmas leaderboard: {exc}; the finished episodes are cached in {Path(args.out) / '.cache'}: run the "
              "same command again to resume", file=sys.stderr)
        return 130
    failed = sum(r["status"] == "failed" for r in rows)
    print(f"{len(rows)} episodes, {failed} failed; wrote {Path(args.out) / 'LEADERBOARD.md'}")
    for note in failure_notes(rows)[:10]:
        print(f"  failed: {note}")
    return 0

