"""The one runner of the leaderboard and the sweeps: cells evaluated as batched rollouts in isolated workers.

A **cell** is one entry on one scenario (a registered id with overrides, shown under its ``name``) over
a list of episode seeds. The runner takes every episode it can from the cache (``benchmarks.cache``, one
file per episode), splits the seeds left of each cell into **chunks** of at most ``chunk_envs`` envs (the
rollout's traces of a chunk fit in ``CHUNK_BYTES``) and runs each chunk as ONE batched rollout
(``ftmas_env.policy.rollout``) in a worker process of its own (``benchmarks.executors``), where the
chunk's deadline (``time_limit_s``, loading the entry included) is enforced from outside.

What a chunk gives, episode by episode:
  - an entry that cannot run the scenario (a model trained on another scenario, or on another
    observation layout) gives "n/a" rows with the reason: neither a success nor a failure;
  - an episode whose return is not finite is a failure row (the others of the chunk stand);
  - an entry that raises during the batched rollout is re-run episode by episode in the same worker,
    so that only the episodes that raise alone become failure rows, each naming its exception;
  - a worker that dies (a crash, ``os._exit``, the OOM killer) or passes the chunk's deadline makes
    every episode of the chunk a failure row naming the cause.
Every env's trajectory is the same in a batch as alone (the engine and the baselines compute row by row),
so a scripted entry's numbers do not depend on the chunking; a learned entry's torch kernels may round
differently with the batch size, so its numbers agree to float32 precision.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
import warnings

import numpy as np

from benchmarks.cache import CellCache, NotFingerprintable, cell_key, scenario_digest
from benchmarks.executors import run_local, run_ray
from ftmas_env.errors import OptionError
from ftmas_env.policy import rollout_bytes
from ftmas_env.validation import integer, real_number
from training.entries import Entry

TRACE_POINTS = 400
CHUNK_BYTES = 2 << 30  # the rollout traces of one chunk, per worker (2 GiB: 130 envs of paper-v0)


def failure_notes(rows: list[dict], where=lambda row: f"on {row['scenario']}") -> list[str]:
    """One line per (policy, ``where`` the cell is, error) of the failed episodes: what failed, how often, why."""
    counts: dict[tuple[str, str, str], int] = {}
    for r in rows:
        if r["status"] == "failed":
            key = (r["policy"], where(r), r.get("error", ""))
            counts[key] = counts.get(key, 0) + 1
    return [f"{policy} {place}: {n} episode(s) failed: {error}" for (policy, place, error), n in counts.items()]


def check_options(workers, time_limit_s, executor: str) -> tuple[int, float | None]:
    """--workers a positive integer, --time-limit a positive finite number of seconds, a known executor."""
    workers = integer(workers, "--workers", minimum=1, error=OptionError)
    if time_limit_s is not None:
        time_limit_s = real_number(time_limit_s, "--time-limit (seconds per chunk of a cell)", positive=True,
                                   error=OptionError)
    if executor not in ("local", "ray"):
        raise OptionError(f"executor must be 'local' or 'ray', got {executor!r}")
    import importlib.util

    if executor == "ray" and importlib.util.find_spec("ray") is None:
        raise OptionError('--executor ray needs the ray extra: pip install "torch==2.13.0" "ftmas-env[rl,ray]"')
    return workers, time_limit_s


def record_every(scenario) -> int:
    """The decisions between two recorded states of a cell's rollout: about TRACE_POINTS of them an episode."""
    return max(1, scenario.n_decisions // TRACE_POINTS)


def chunk_envs(scenario) -> int:
    """The most envs of ``scenario`` whose rollout traces (``rollout_bytes``, which grows with the envs) fit in
    ``CHUNK_BYTES`` (at least 1)."""
    every = record_every(scenario)
    fits = lambda envs: rollout_bytes(scenario, envs, every) <= CHUNK_BYTES  # noqa: E731
    high = 2
    while fits(high):
        high *= 2
    low = high // 2  # fits, or is 1
    while high - low > 1:  # low fits (or is 1), high does not
        middle = (low + high) // 2
        low, high = (middle, high) if fits(middle) else (low, middle)
    return low


def make_cell(suite_id: str, entry: Entry, name: str, scenario: str, overrides: dict, seeds,
              trace_seed: int | None, time_limit_s: float, built: dict) -> dict:
    """One cell: everything a worker needs to run it and everything its episodes' cache keys cover.

    ``built``: what ``scenario_facts`` gives for (scenario, overrides)."""
    return {"suite": suite_id, "entry": entry, "policy": entry.name, "name": name, "scenario": scenario,
            "overrides": overrides, "seeds": list(seeds), "trace_seed": trace_seed, "time_limit_s": time_limit_s,
            "scenario_digest": built["digest"], "chunk_envs": built["chunk_envs"]}


def scenario_facts(variants) -> dict:
    """The digest and chunk size of every (scenario, overrides) in ``variants``, keyed by ``variant_key``."""
    from ftmas_env import get_scenario

    out = {}
    for scenario, overrides in variants:
        key = variant_key(scenario, overrides)
        if key not in out:
            sc = get_scenario(scenario, **overrides)
            out[key] = {"digest": scenario_digest(sc), "chunk_envs": chunk_envs(sc)}
    return out


def variant_key(scenario: str, overrides: dict) -> str:
    return json.dumps([scenario, overrides], sort_keys=True)


def episode_task(cell: dict, seed: int) -> dict:
    """The fields of one episode of a cell that its cache key and cache file name."""
    return {"suite": cell["suite"], "policy": cell["policy"], "entry": cell["entry"], "scenario": cell["name"],
            "overrides": cell["overrides"], "seed": seed, "trace": seed == cell["trace_seed"],
            "scenario_digest": cell["scenario_digest"]}


# ----- in the worker -------------------------------------------------------------------------------------


def run_cell(task: dict) -> list[dict]:
    """The rows of one chunk (one per seed, in order); never raises (a failure is a row with its error)."""
    from ftmas_env import get_scenario
    from ftmas_env.policy import uses_global_state
    from training.sb3_policy import LayoutMismatch

    seeds, entry = task["seeds"], task["entry"]
    base = {"policy": entry.name, "scenario": task["name"],
            "arithmetic": "float32" if entry.learned else "float64", "centralized": False}
    start = time.perf_counter()
    try:
        if entry.learned:
            from training.runs import default_label
            from training.sb3_policy import model_config

            config = model_config(entry.path)
            trained_on = config.get("scenario")
            if trained_on is not None and trained_on != task["scenario"]:
                return [dict(base, seed=s, status="n/a", error=f"trained on {trained_on}") for s in seeds]
            base["uses"] = default_label(config)
            import torch

            torch.set_num_threads(1)  # the same kernels on every run: numbers depend on the CPU only
        sc = get_scenario(task["scenario"], **task["overrides"])
        try:
            policy = entry.load(sc)
        except LayoutMismatch as exc:
            return [dict(base, seed=s, status="n/a", error=str(exc)) for s in seeds]
        base["centralized"] = uses_global_state(policy)
        if not entry.learned:
            base["uses"] = ("global state" if base["centralized"] else "user code" if entry.kind == "factory"
                            else getattr(policy, "uses", "scripted"))
    except Exception as exc:  # a failing entry must not stop the others
        return [_failed(base, s, exc, (time.perf_counter() - start) / len(seeds)) for s in seeds]
    try:
        return _episodes(sc, policy, seeds, task, base, start)
    except Exception:  # one episode may be at fault: run each alone, so the others stand
        rows = []
        for s in seeds:
            alone = time.perf_counter()
            try:
                rows += _episodes(sc, policy, [s], task, base, alone)
            except Exception as exc:
                rows.append(_failed(base, s, exc, time.perf_counter() - alone))
        return rows


def _failed(base: dict, seed: int, exc: Exception, seconds: float) -> dict:
    return dict(base, seed=seed, status="failed", error=f"{type(exc).__name__}: {exc}", seconds=seconds,
                traceback=traceback.format_exc(limit=3))


def _episodes(sc, policy, seeds, task, base, start) -> list[dict]:
    """One batched rollout of ``seeds``: a row per env (a failure row where its return is not finite)."""
    from ftmas_env.policy import rollout

    res = rollout(sc, policy, seeds=list(seeds), record_every=record_every(sc))
    seconds = (time.perf_counter() - start) / len(seeds)  # the chunk's time, shared
    rows = []
    for b, (seed, metrics) in enumerate(zip(seeds, res.metrics)):
        if not np.isfinite(metrics["return"]):
            rows.append(dict(base, seed=seed, status="failed", seconds=seconds,
                             error="FloatingPointError: the episode return is not finite (NaN or inf in the "
                                   "actions or the state)"))
            continue
        row = dict(base, seed=seed, **metrics, status="ok", error="", seconds=seconds)
        if seed == task["trace_seed"]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # NaN after the episode's end
                err = np.sqrt(np.nanmean(np.sum((res.x[:, b] - res.x0[:, b, None, :]) ** 2, axis=-1), axis=-1))
            row["trace"] = {"t": res.times.tolist(), "rms_error": err.tolist()}
        rows.append(row)
    return rows


# ----- in the parent -------------------------------------------------------------------------------------


def _progress(total: int):
    """A progress bar over episodes (tqdm, where installed; None otherwise)."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc="episodes", unit="ep", file=sys.stderr)


def run_cells(cells: list[dict], cache: CellCache, workers: int, executor: str, address: str | None,
              progress: bool) -> list[dict]:
    """The row of every episode of every cell (cells in order, each in the order of its seeds), from the
    cache or run in chunks on the executor.

    Raises Stopped if SIGINT or SIGTERM ends the run (the finished chunks are cached: rerun to resume).
    """
    rows: dict[tuple[int, int], dict] = {}
    keys: dict[tuple[int, int], str | None] = {}
    chunks = []
    for ci, cell in enumerate(cells):
        missing = []
        for seed in cell["seeds"]:
            episode = episode_task(cell, seed)
            try:
                keys[ci, seed] = cell_key(episode)
            except NotFingerprintable as exc:
                keys[ci, seed] = None
                note = f"{cell['policy']} is not cached (its cells run every time): {exc}"
                if note not in cache.problems:
                    cache.problems.append(note)
            row = cache.get(keys[ci, seed], episode) if keys[ci, seed] else None
            if row is None:
                missing.append(seed)
            else:
                rows[ci, seed] = row
        size = cell["chunk_envs"]
        chunks += [dict(cell, seeds=missing[i:i + size], cell_index=ci) for i in range(0, len(missing), size)]
    bar = _progress(sum(len(c["seeds"]) for c in chunks)) if progress and chunks else None

    def on_done(chunk, chunk_rows):
        ci = chunk["cell_index"]
        for seed, row in zip(chunk["seeds"], chunk_rows):
            rows[ci, seed] = row
            if row["status"] != "failed" and keys[ci, seed]:  # failures are retried on the next run
                cache.put(keys[ci, seed], episode_task(cells[ci], seed), row)
        if bar is not None:
            bar.update(len(chunk_rows))

    _warm_imports(chunks)
    # the longest first, so that the workers finish together: a chunk's share of CHUNK_BYTES stands for its steps
    chunks.sort(key=lambda c: -len(c["seeds"]) / c["chunk_envs"])
    try:
        if executor == "local":
            run_local(chunks, workers, on_done, run_cell)
        else:
            run_ray(chunks, address, on_done, run_cell)
    finally:
        if bar is not None:
            bar.close()
    return [rows[ci, seed] for ci, cell in enumerate(cells) for seed in cell["seeds"]]



def _warm_imports(chunks: list[dict]) -> None:
    """Import once, before the workers fork, what every chunk imports (torch too if a model runs), so that
    a fresh process per chunk starts in milliseconds."""
    import baselines  # noqa: F401
    import training.evaluate  # noqa: F401

    if any(c["entry"].learned for c in chunks):
        import torch  # noqa: F401

        import training.sb3_policy  # noqa: F401

