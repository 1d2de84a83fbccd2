"""``ftmas leaderboard``: policies x a versioned suite x seeds, locally or on a Ray cluster.

    ftmas leaderboard                                  # suite-v0, every default entry -> ./leaderboard/
    ftmas leaderboard --quick                          # a smoke run on the suite's quick subset
    ftmas leaderboard --policy mypkg.agents:make_policy --policy runs/ppo/model.zip
    ftmas leaderboard --executor ray --address auto    # on a running Ray cluster

**Submitting an entry.** An entry is anything that satisfies ``ftmas_env.policy.Policy``: give it as
``module:factory`` (``factory(scenario) -> Policy``; the module must be importable) or as a model path
(a stable-baselines3 ``.zip`` or its run folder, which records the scenario it was trained on and is
evaluated there only). An entry is code that runs with your rights, and a model file is unpickled on
load: nothing is loaded that you did not name on the command line.

Each episode is one cell (policy, scenario, seed), run on its own and cached in ``OUT/.cache`` so a
rerun skips finished cells (the key includes the entry's files and the project's source, so a changed
model or code re-runs them); a policy that raises, produces NaN or exceeds the per-episode time limit
gives a failure row and the rest goes on. Results do not depend on the number of workers.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import signal
import sys
import threading
import time
import traceback
from pathlib import Path

import numpy as np

from benchmarks.report import write_outputs
from benchmarks.suite import get_suite
from ftmas_env.errors import OptionError

TRACE_POINTS = 400
PROJECT_ROOT = Path(__file__).resolve().parents[1]  # where the shipped models/ live in a checkout


def resolve_entry(spec: str) -> str:
    """A model path relative to the working directory, else to the project (the suite's shipped models)."""
    if ":" in spec or not ("/" in spec or spec.endswith(".zip")) or Path(spec).exists():
        return spec
    candidate = PROJECT_ROOT / spec
    return str(candidate) if candidate.exists() else spec


class EpisodeTimeout(Exception):
    """The episode exceeded the suite's per-episode time limit."""


def is_model_entry(spec: str) -> bool:
    """A learned model (a .zip or a run folder): its numbers are reproducible to float32 precision only."""
    path = Path(spec)
    return ":" not in spec and (path.suffix == ".zip" or path.is_dir())


def _model_scenario(spec: str) -> str | None:
    """The scenario a model path was trained on (None for baselines, module:factory and unknown files)."""
    from training.sb3_policy import model_files

    if not is_model_entry(spec):
        return None
    try:
        return model_files(spec)[2].get("scenario")
    except OptionError:
        return None  # load_policy reports the missing model as the cell's failure


def run_cell(task: dict) -> dict:
    """One episode of one policy; never raises (a failure is a row with its error)."""
    from ftmas_env import get_scenario
    from ftmas_env.policy import rollout
    from training.evaluate import load_policy

    spec = resolve_entry(task["policy"])
    trained_on = _model_scenario(spec)
    row = {"policy": task["policy"], "scenario": task["scenario"], "seed": task["seed"],
           "arithmetic": "float32" if is_model_entry(spec) else "float64"}
    if trained_on is not None and trained_on != task["scenario"]:
        return dict(row, status="n/a", error=f"trained on {trained_on}")

    def alarm(signum, frame):
        raise EpisodeTimeout(f"exceeded the per-episode time limit of {task['time_limit_s']:g} s")

    timed = threading.current_thread() is threading.main_thread()  # signals work in the main thread only
    if timed:
        previous = signal.signal(signal.SIGALRM, alarm)
        signal.setitimer(signal.ITIMER_REAL, task["time_limit_s"])
    start = time.perf_counter()
    try:
        sc = get_scenario(task["scenario"], **task["overrides"])
        if is_model_entry(spec):
            import torch

            torch.set_num_threads(1)  # the same kernels on every run: numbers depend on the CPU only
        policy = load_policy(spec, sc)
        every = max(1, sc.n_steps // TRACE_POINTS)
        res = rollout(sc, policy, seeds=[task["seed"]], record_every=every)
        metrics = res.metrics[0]
        if not np.isfinite(metrics["return"]):
            raise FloatingPointError("the episode return is not finite")
        row.update(metrics, status="ok", error="", seconds=time.perf_counter() - start)
        if task.get("trace"):
            err = np.sqrt(np.nanmean(np.sum((res.x - res.x0[:, :, None, :]) ** 2, axis=-1), axis=-1))[:, 0]
            row["trace"] = {"t": res.times.tolist(), "rms_error": err.tolist()}
    except Exception as exc:  # a failing entry must not stop the others
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}", seconds=time.perf_counter() - start,
                   traceback=traceback.format_exc(limit=3))
    finally:
        if timed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    return row


def _fingerprint(spec: str) -> str:
    """Content hash of a model entry's files, so that a retrained model is not served from the cache."""
    path = Path(spec)
    files = sorted(path.glob("*")) if path.is_dir() else [path] if path.is_file() else []
    h = hashlib.sha256()
    for f in files:
        if f.is_file() and f.suffix in (".zip", ".pkl", ".json"):
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the project's source (ftmas_env, baselines, training, benchmarks): a code change re-runs cells."""
    h = hashlib.sha256()
    for package in ("ftmas_env", "baselines", "training", "benchmarks"):
        for f in sorted((PROJECT_ROOT / package).rglob("*.py")):
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cell_key(task: dict) -> str:
    blob = json.dumps({k: task[k] for k in ("suite", "policy", "scenario", "overrides", "seed", "trace")},
                      sort_keys=True) + _fingerprint(resolve_entry(task["policy"])) + code_fingerprint()
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def _progress(total: int):
    from tqdm import tqdm

    return tqdm(total=total, desc="episodes", unit="ep", file=sys.stderr)


def run_local(tasks: list[dict], workers: int, on_done) -> None:
    if workers <= 1:
        for task in tasks:
            on_done(task, run_cell(task))
        return
    import multiprocessing as mp

    with mp.get_context("fork").Pool(workers, maxtasksperchild=20) as pool:
        for task, row in zip(tasks, pool.imap(run_cell, tasks)):
            on_done(task, row)


def run_ray(tasks: list[dict], address: str | None, on_done) -> None:
    import ray

    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(run_cell)
    pending = {remote.remote(task): task for task in tasks}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            on_done(pending.pop(ref), ray.get(ref))


def run_leaderboard(suite_id: str = "suite-v0", policies: list[str] | None = None, out: str | Path = "leaderboard",
                    quick: bool = False, workers: int = 1, executor: str = "local", address: str | None = None,
                    time_limit_s: float | None = None, progress: bool = True, command: str = "ftmas leaderboard"):
    """Run (or take from the cache) every cell and write the leaderboard files; returns (rows, aggregates)."""
    suite = get_suite(suite_id)
    out = Path(out)
    cache = out / ".cache"
    cache.mkdir(parents=True, exist_ok=True)
    entries = list(policies or suite.policies)
    limit = suite.time_limit_s if time_limit_s is None else time_limit_s
    tasks = []
    for scenario, overrides, seed in suite.cells(quick):
        for policy in entries:
            tasks.append({"suite": suite.id, "policy": policy, "scenario": scenario, "overrides": overrides,
                          "seed": seed, "trace": seed == suite.seeds[0], "time_limit_s": limit})
    rows: dict[str, dict] = {}
    todo = []
    for task in tasks:
        path = cache / f"{cell_key(task)}.json"
        if path.is_file():
            rows[cell_key(task)] = json.loads(path.read_text())
        else:
            todo.append(task)
    bar = _progress(len(todo)) if progress and todo else None

    def on_done(task, row):
        key = cell_key(task)
        rows[key] = row
        if row["status"] != "failed":  # failures are retried on the next run
            (cache / f"{key}.json").write_text(json.dumps(row))
        if bar is not None:
            bar.update(1)

    if executor == "local":
        run_local(todo, workers, on_done)
    elif executor == "ray":
        run_ray(todo, address, on_done)
    else:
        raise OptionError(f"executor must be 'local' or 'ray', got {executor!r}")
    if bar is not None:
        bar.close()
    ordered = sorted((rows[cell_key(t)] for t in tasks), key=lambda r: (r["scenario"], r["policy"], r["seed"]))
    aggregates = write_outputs(out, suite, ordered, command + (" --quick" if quick else ""))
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
    rows, _ = run_leaderboard(args.suite, args.policy, args.out, args.quick, args.workers, args.executor,
                              args.address, args.time_limit)
    failed = [r for r in rows if r["status"] == "failed"]
    print(f"{len(rows)} episodes, {len(failed)} failed; wrote {Path(args.out) / 'LEADERBOARD.md'}")
    for r in failed[:10]:
        print(f"  failed: {r['policy']} on {r['scenario']} seed {r['seed']}: {r['error']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
