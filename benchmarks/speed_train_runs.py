"""Wall and CPU time of one whole training run of every shipped model's config, one run at a time (README,
the shipped models' table). Writes speed_train_runs.json (where: see ``benchmarks.speed_results``).

Each shipped model ``models/NAME`` is trained again from its config (``ftmas train TRAINER --config NAME``,
seed 0, the command its config's header gives) into a temporary folder, as a process of its own: wall and CPU
seconds of that whole process (imports and the final evaluation included), with the CPU of its children, and
whether its final evaluation equals the shipped model's. Run it alone on the machine; it takes about the sum
of the runs (45 min on 2 cores of an AMD EPYC).

Run: ``python -m benchmarks.speed_train_runs [--models NAME ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.speed_results import options, write_results
from benchmarks.suite import SHIPPED_MODELS
from training.runs import FINAL_FILE, config_path
from training.sb3_policy import shipped_model


def trainer_of(config: Path) -> str:
    """The trainer of a shipped config: the one of the ``ftmas train TRAINER`` its header gives."""
    found = re.search(r"ftmas train (\w+)", config.read_text())
    if found is None:
        raise SystemExit(f"{config} names no 'ftmas train TRAINER' command in its header")
    return found.group(1)


def time_run(name: str, folder: Path) -> dict:
    """Train ``name``'s config into ``folder/name`` as a process of its own; its wall and CPU seconds."""
    config = config_path(name)
    trainer = trainer_of(config)
    out = folder / name
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ftmas_env.cli", "train", trainer, "--config", name, "--no-progress",
                    "--out", str(out)], check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    final = json.loads((out / FINAL_FILE).read_text())
    shipped = json.loads((shipped_model(f"models/{name}") / FINAL_FILE).read_text())
    return {"trainer": trainer, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
            "final_eval_equals_shipped": final == shipped}


def machine() -> str:
    model = ""
    try:
        model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith("model name")), "")
    except OSError:
        pass
    return f"{model or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    names = [m.split("/")[-1] for m in SHIPPED_MODELS]
    p.add_argument("--models", nargs="+", choices=names, default=names, help="the shipped models to train again")
    args = options(__doc__, argv, p)
    results = {"machine": machine(), "how": "one run at a time, alone on the machine, each its own process",
               "runs": {}}
    with tempfile.TemporaryDirectory(prefix="ftmas-train-runs-") as folder:
        for name in args.models:
            results["runs"][name] = time_run(name, Path(folder))
            print(name, results["runs"][name], flush=True)
    write_results("speed_train_runs", results, args.out)


if __name__ == "__main__":
    main()
