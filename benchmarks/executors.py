"""Where the runner's chunks run: isolated local worker processes, or a Ray cluster.

A task is one chunk of a cell (``benchmarks.runner``): its ``seeds`` run as one batched rollout and give
one row per seed. Every chunk runs in a fresh process of its own, outside the process that writes the
table, which ends it from outside when its hard deadline passes: nothing an entry does (catching every
exception, ``SystemExit``, ``os._exit``, a segfault, the OOM killer, changing the runner's own code in its
process) can hang the run, reach another chunk or lose the other chunks. A chunk whose worker dies or is
killed gives a failure row naming the cause for each of its episodes. SIGINT and SIGTERM stop the run:
the workers are killed and joined (no orphans), and every chunk finished so far is already in the cache.

A chunk's deadline is its ``time_limit_s``, counted from the moment it is handed to a worker (loading the
entry included).
"""

from __future__ import annotations

import faulthandler
import math
import multiprocessing as mp
import signal
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import wait


class Stopped(Exception):
    """The run was stopped by SIGINT or SIGTERM; the cells finished so far are cached."""


def describe_exit(exitcode: int | None) -> str:
    """The cause of a worker's death from its exit code (negative: the signal that killed it)."""
    if exitcode is None:
        return "WorkerDied: the worker vanished"
    if exitcode < 0:
        sig = signal.Signals(-exitcode)
        why = {signal.SIGKILL: " (killed from outside, for example by the out-of-memory killer)",
               signal.SIGSEGV: " (a segmentation fault)"}.get(sig, "")
        return f"WorkerDied: the worker was killed by {sig.name}{why}"
    return f"WorkerDied: the entry ended its worker process with exit code {exitcode}"


def failure_rows(task: dict, error: str, seconds: float = math.nan) -> list[dict]:
    """The rows of a chunk that did not finish: one failure row per seed."""
    return [{"policy": task["policy"], "scenario": task["name"], "seed": seed, "status": "failed", "error": error,
             "seconds": seconds} for seed in task["seeds"]]


def timeout_error(task: dict, what: str) -> str:
    return (f"ChunkTimeout: the chunk of {len(task['seeds'])} episode(s) exceeded its time limit of "
            f"{task['time_limit_s']:g} s ({what})")


def _die_with_parent() -> None:
    """Linux: the kernel kills this worker when the parent dies, even by SIGKILL (best effort elsewhere)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker(conn, run_cell) -> None:
    """Run the one chunk the parent sends, send its rows back, and end."""
    faulthandler.disable()  # a crashing entry is reported by its failure row, not by a dump on stderr
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when the run stops
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    try:
        task = conn.recv()
    except EOFError:
        return
    try:
        rows = run_cell(task)
    except BaseException as exc:  # SystemExit or KeyboardInterrupt raised by an entry: a failure, not a stop
        rows = failure_rows(task, f"{type(exc).__name__}: {exc}")
    conn.send(rows)


class _Slot:
    """One worker process and the one chunk it runs."""

    def __init__(self, ctx, run_cell):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker, args=(child, run_cell), daemon=True)
        self.process.start()
        child.close()
        self.task: dict | None = None
        self.started = self.deadline = 0.0

    def give(self, task: dict) -> None:
        self.task = task
        self.started = time.monotonic()
        self.deadline = self.started + task["time_limit_s"]
        self.conn.send(task)

    def collect(self, ready: set) -> list[dict] | None:
        """The chunk's rows once it has ended (finished, died or timed out), else None."""
        elapsed = time.monotonic() - self.started
        ended = self.process.sentinel in ready or not self.process.is_alive()
        if self.conn in ready or ended:
            try:
                if self.conn.poll():  # rows sent before the worker ended are read, whenever it ended
                    return self.conn.recv()
            except (EOFError, OSError):
                ended = True  # the pipe closed without a row
            if ended:
                self.process.join(timeout=5)
                return failure_rows(self.task, describe_exit(self.process.exitcode), elapsed)
        if time.monotonic() > self.deadline:
            return failure_rows(self.task, timeout_error(self.task, "the worker was killed"), elapsed)
        return None

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


def run_local(tasks: list[dict], workers: int, on_done: Callable[[dict, list], None], run_cell) -> None:
    """Run ``tasks`` on ``workers`` isolated processes; ``on_done(task, rows)`` for each, in completion order.

    Raises Stopped after SIGINT or SIGTERM, with every worker killed and joined.
    """
    ctx = mp.get_context("fork")
    pending = list(reversed(tasks))
    slots: list[_Slot | None] = [None] * min(workers, len(tasks))
    stop = {"signal": None}

    def request_stop(signum, frame):
        stop["signal"] = signal.Signals(signum).name

    previous = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread only
        previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while True:
            if stop["signal"]:
                raise Stopped(f"stopped by {stop['signal']}")
            for i, slot in enumerate(slots):
                if slot is None and pending:
                    slots[i] = slot = _Slot(ctx, run_cell)  # every chunk in a fresh process: none sees another
                    slot.give(pending.pop())
            busy = [s for s in slots if s is not None]
            if not busy:
                return
            timeout = max(0.0, min(s.deadline for s in busy) - time.monotonic()) + 0.01
            ready = set(wait([s.conn for s in busy] + [s.process.sentinel for s in busy], timeout=timeout))
            for i, slot in enumerate(slots):
                if slot is None:
                    continue
                row = slot.collect(ready)
                if row is None:
                    continue
                slot.kill()
                slots[i] = None
                on_done(slot.task, row)
    finally:
        for slot in slots:
            if slot is not None:
                slot.kill()
        for s, handler in previous.items():
            signal.signal(s, handler)


def run_ray(tasks: list[dict], address: str | None, on_done: Callable[[dict, list], None], run_cell) -> None:
    """Run ``tasks`` as Ray tasks; a task past its deadline is cancelled (its worker killed) and fails."""
    import ray

    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(max_retries=0)(run_cell)
    pending = {remote.remote(task): (task, time.monotonic() + task["time_limit_s"]) for task in tasks}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in done:
                task, _ = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as exc:  # a crashed worker, or SystemExit and the like raised by an entry
                    row = failure_rows(task, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
                on_done(task, row)
            now = time.monotonic()
            for ref, (task, deadline) in list(pending.items()):
                if now > deadline:
                    ray.cancel(ref, force=True)
                    pending.pop(ref)
                    on_done(task, failure_rows(task, timeout_error(task, "the Ray task was cancelled")))
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
