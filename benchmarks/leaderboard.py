"""``ftmas leaderboard``: policies x a versioned suite x seeds, locally or on a Ray cluster.

    ftmas leaderboard                                  # suite-v0, every default entry -> ./leaderboard/
    ftmas leaderboard --quick                          # a smoke run on the suite's quick subset
    ftmas leaderboard --policy mypkg.agents:make_policy --policy runs/ppo/model.zip
    ftmas leaderboard --executor ray --address auto    # on a running Ray cluster

**Submitting an entry.** An entry is anything that satisfies ``ftmas_env.policy.Policy``: give it as
``module:factory`` (``factory(scenario) -> Policy``; the module must be importable) or as a model path
(a stable-baselines3 ``.zip`` or its run folder, which records the scenario it was trained on and is
evaluated there only). **What runs with your rights**: the module of a ``module:factory`` entry you name
(imported, and its factory and policy called), and the pickles of a model you name (``model.zip``,
``vecnormalize.pkl``; unpickling can run any code). The default entries are the project's baselines and
the models shipped with the project; nothing is looked up in the working directory unless you name it.

Each episode is one cell (policy, scenario, seed). It runs in a worker process that the runner kills at
the per-episode time limit, so no entry can hang the run, and a cell whose entry raises, exits, crashes,
returns NaN or times out is a failure row that counts as an FTB failure. Finished cells are cached in
``OUT/.cache`` under a key that covers everything their result depends on (``benchmarks.cache``), so a
rerun, or a run resumed after SIGINT/SIGTERM, only runs what is missing. Results do not depend on the
number of workers.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from benchmarks.cache import PROJECT_ROOT, CellCache, NotFingerprintable, cell_key, scenario_digest
from benchmarks.executors import Stopped, run_local, run_ray
from benchmarks.report import write_outputs
from benchmarks.suite import get_suite
from ftmas_env.errors import OptionError, suggest
from ftmas_env.validation import integer, real_number

TRACE_POINTS = 400


def is_model_entry(path: str | None) -> bool:
    """A learned model (a .zip or a run folder): its numbers are reproducible to float32 precision only."""
    return path is not None


def resolve_entry(spec: str, shipped: bool = False) -> str | None:
    """The file path an entry loads (None for a baseline or ``module:factory``).

    A shipped default entry resolves only to the project's own files; an entry the user names is a path
    relative to the working directory, and must exist.
    """
    from baselines import POLICIES

    if spec in POLICIES or ":" in spec:
        return None
    path = PROJECT_ROOT / spec if shipped else Path(spec)
    if not path.exists() and not shipped:  # a missing shipped model gives failure rows naming it
        raise OptionError(f"entry {spec!r} is not a baseline{suggest(spec, POLICIES)}, not module:factory, and "
                          f"{path} does not exist: give a baseline name ({', '.join(sorted(POLICIES))}), "
                          "package.module:factory, or a model .zip or run folder")
    return str(path)


def run_cell(task: dict) -> dict:
    """One episode of one policy; never raises (a failure is a row with its error)."""
    from ftmas_env import get_scenario
    from ftmas_env.policy import rollout, uses_global_state
    from training.evaluate import load_policy

    row = {"policy": task["policy"], "scenario": task["scenario"], "seed": task["seed"],
           "arithmetic": "float32" if is_model_entry(task["path"]) else "float64", "centralized": False}
    start = time.perf_counter()
    try:
        if task["path"] is not None:
            from training.runs import default_label
            from training.sb3_policy import model_config

            config = model_config(task["path"])
            trained_on = config.get("scenario")
            if trained_on is not None and trained_on != task["scenario"]:
                return dict(row, status="n/a", error=f"trained on {trained_on}")
            row["uses"] = default_label(config)
            import torch

            torch.set_num_threads(1)  # the same kernels on every run: numbers depend on the CPU only
        sc = get_scenario(task["scenario"], **task["overrides"])
        policy = load_policy(task["path"] or task["policy"], sc)
        row["centralized"] = uses_global_state(policy)
        if task["path"] is None:
            row["uses"] = ("global state" if row["centralized"] else "user code" if ":" in task["policy"]
                           else getattr(policy, "uses", "scripted"))
        every = max(1, sc.n_steps // TRACE_POINTS)
        res = rollout(sc, policy, seeds=[task["seed"]], record_every=every)
        metrics = res.metrics[0]
        if not np.isfinite(metrics["return"]):
            raise FloatingPointError("the episode return is not finite (NaN or inf in the actions or the state)")
        row.update(metrics, status="ok", error="", seconds=time.perf_counter() - start)
        if task.get("trace"):
            err = np.sqrt(np.nanmean(np.sum((res.x - res.x0[:, :, None, :]) ** 2, axis=-1), axis=-1))[:, 0]
            row["trace"] = {"t": res.times.tolist(), "rms_error": err.tolist()}
    except Exception as exc:  # a failing entry must not stop the others
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}", seconds=time.perf_counter() - start,
                   traceback=traceback.format_exc(limit=3))
    return row


def _progress(total: int):
    from tqdm import tqdm

    return tqdm(total=total, desc="episodes", unit="ep", file=sys.stderr)


def regenerate_command(suite_id: str, entries: list[str] | None, out: Path, quick: bool) -> str:
    """The command line that makes this table again."""
    parts = ["ftmas", "leaderboard", "--suite", suite_id]
    if quick:
        parts.append("--quick")
    for entry in entries or ():
        parts += ["--policy", entry]
    parts += ["--out", str(out)]
    return shlex.join(parts)


def check_options(workers, time_limit_s, executor: str) -> tuple[int, float | None]:
    """--workers a positive integer, --time-limit a positive finite number of seconds, a known executor."""
    workers = integer(workers, "--workers", minimum=1, error=OptionError)
    if time_limit_s is not None:
        time_limit_s = real_number(time_limit_s, "--time-limit (seconds per episode)", positive=True,
                                   error=OptionError)
    if executor not in ("local", "ray"):
        raise OptionError(f"executor must be 'local' or 'ray', got {executor!r}")
    return workers, time_limit_s


def make_task(suite_id: str, entry: str, path: str | None, scenario: str, overrides: dict, seed: int, trace: bool,
              time_limit_s: float, digest: str) -> dict:
    """One cell: everything a worker needs to run it, and everything its cache key covers."""
    return {"suite": suite_id, "policy": entry, "path": path, "scenario": scenario, "overrides": overrides,
            "seed": seed, "trace": trace, "time_limit_s": time_limit_s, "scenario_digest": digest}


def run_tasks(tasks: list[dict], cache: CellCache, workers: int, executor: str, address: str | None,
              progress: bool) -> list[dict]:
    """The row of every task, from the cache or run on the executor (rows in the order of ``tasks``).

    Raises Stopped if SIGINT or SIGTERM ends the run (the finished cells are cached: rerun to resume).
    """
    rows: dict[int, dict] = {}
    keys: dict[int, str | None] = {}
    todo = []
    for i, task in enumerate(tasks):
        try:
            keys[i] = cell_key(task)
        except NotFingerprintable as exc:
            keys[i] = None
            note = f"{task['policy']} is not cached (its cells run every time): {exc}"
            if note not in cache.problems:
                cache.problems.append(note)
        row = cache.get(keys[i], task) if keys[i] else None
        if row is None:
            todo.append(i)
        else:
            rows[i] = row
    bar = _progress(len(todo)) if progress and todo else None
    index = {id(tasks[i]): i for i in todo}

    def on_done(task, row):
        i = index[id(task)]
        rows[i] = row
        if row["status"] != "failed" and keys[i]:  # failures are retried on the next run
            cache.put(keys[i], task, row)
        if bar is not None:
            bar.update(1)

    _warm_imports([tasks[i] for i in todo])
    try:
        if executor == "local":
            run_local([tasks[i] for i in todo], workers, on_done, run_cell)
        else:
            run_ray([tasks[i] for i in todo], address, on_done, run_cell)
    finally:
        if bar is not None:
            bar.close()
    return [rows[i] for i in range(len(tasks))]


def _warm_imports(tasks: list[dict]) -> None:
    """Import once, before the workers fork, what every cell imports (torch too if a model runs), so that a
    fresh process per cell starts in milliseconds."""
    import baselines  # noqa: F401
    import training.evaluate  # noqa: F401

    if any(t["path"] is not None for t in tasks):
        import torch  # noqa: F401

        import training.sb3_policy  # noqa: F401


def entry_list(policies) -> list[str]:
    """The entries named, each once, in order; OptionError for an empty list or a non-string entry."""
    if isinstance(policies, str) or not policies or not all(isinstance(p, str) and p for p in policies):
        raise OptionError(f"give the entries as a non-empty list of names, paths or module:factory, got "
                          f"{policies!r}")
    return list(dict.fromkeys(policies))


def scenario_digests(cells) -> dict:
    """The digest of every (scenario, overrides) of ``cells``, keyed by their JSON."""
    from ftmas_env import get_scenario

    out = {}
    for scenario, overrides, *_ in cells:
        key = json.dumps([scenario, overrides], sort_keys=True)
        if key not in out:
            out[key] = scenario_digest(get_scenario(scenario, **overrides))
    return out


def run_leaderboard(suite_id: str = "suite-v0", policies: list[str] | None = None, out: str | Path = "leaderboard",
                    quick: bool = False, workers: int = 2, executor: str = "local", address: str | None = None,
                    time_limit_s: float | None = None, progress: bool = True):
    """Run (or take from the cache) every cell and write the leaderboard files; returns (rows, aggregates).

    Raises Stopped if SIGINT or SIGTERM ends the run (the finished cells are cached: rerun to resume).
    """
    workers, time_limit_s = check_options(workers, time_limit_s, executor)
    suite = get_suite(suite_id)
    out = Path(out)
    shipped = policies is None
    entries = entry_list(suite.policies if shipped else policies)
    paths = {entry: resolve_entry(entry, shipped) for entry in entries}
    limit = suite.time_limit_s if time_limit_s is None else time_limit_s
    cache = CellCache(out / ".cache")
    cells = suite.cells(quick)
    digests = scenario_digests(cells)
    tasks = [make_task(suite.id, entry, paths[entry], scenario, overrides, seed, seed == cells[0][2], limit,
                       digests[json.dumps([scenario, overrides], sort_keys=True)])
             for scenario, overrides, seed in cells for entry in entries]
    rows = run_tasks(tasks, cache, workers, executor, address, progress)
    ordered = sorted(rows, key=lambda r: (r["scenario"], r["policy"], r["seed"]))
    seeds = sorted({seed for _, _, seed in cells})
    command = regenerate_command(suite.id, None if shipped else entries, out, quick)
    aggregates = write_outputs(out, suite, ordered, command, seeds, cache.problems)
    return ordered, aggregates


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ftmas leaderboard", description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="suite-v0")
    p.add_argument("--policy", action="append", help="an entry (repeatable): a baseline name, a model path, or "
                   "module:factory; default: the suite's entries")
    p.add_argument("--out", default="leaderboard", help="output folder (default ./leaderboard)")
    p.add_argument("--quick", action="store_true", help="the suite's quick subset, a smoke run")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray runtime)")
    p.add_argument("--time-limit", type=float, help="seconds per episode (default: the suite's)")
    args = p.parse_args(argv)
    try:
        rows, _ = run_leaderboard(args.suite, args.policy, args.out, args.quick, args.workers, args.executor,
                                  args.address, args.time_limit)
    except Stopped as exc:
        print(f"ftmas leaderboard: {exc}; the finished episodes are cached in {Path(args.out) / '.cache'}: run the "
              "same command again to resume", file=sys.stderr)
        return 130
    failed = [r for r in rows if r["status"] == "failed"]
    print(f"{len(rows)} episodes, {len(failed)} failed; wrote {Path(args.out) / 'LEADERBOARD.md'}")
    for r in failed[:10]:
        print(f"  failed: {r['policy']} on {r['scenario']} seed {r['seed']}: {r['error']}")
    return 0

