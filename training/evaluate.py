"""``ftmas evaluate --policy PATH_OR_NAME --scenario ID --seeds ...``: metrics of any policy, optional plots.

``--override KEY=VALUE`` (repeatable) changes the scenario as ``get_scenario(ID, KEY=VALUE)`` does, the VALUE
read as JSON (else as text): ``--override init_scale=4`` is the initial box four times wider, c1 and c2 16 times.
The last line counts the episodes that kept the FTB bound.

A policy is given as a baseline name (``observer-smc``, ``oracle``, ...), a trained model (a ``.zip``, an
exported ``policy.pt2``, or its run folder), or ``module:factory`` (a callable ``factory(scenario) ->
Policy``). A model file is unpickled and a module is imported and run with your rights: name only what you trust.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ftmas_env import get_scenario
from ftmas_env.errors import OptionError
from ftmas_env.metrics import EPISODE_METRICS, format_metric
from ftmas_env.policy import rollout
from ftmas_env.seeding import HELD_OUT_SEEDS
from training.entries import Entry


def load_policy(spec: str, scenario):
    """A Policy for ``scenario`` from a baseline name, a model path, or ``module:factory``:
    ``Entry.parse(spec).load(scenario)`` (``training.entries``)."""
    return Entry.parse(spec).load(scenario)


def parse_overrides(pairs: list[str]) -> dict:
    """``--override`` KEY=VALUE pairs -> scenario overrides, each VALUE read as JSON, else kept as text;
    OptionError for a pair without ``=``, an empty key or a key given twice."""
    overrides = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise OptionError(f"--override takes KEY=VALUE (a scenario field, e.g. init_scale=4), got {pair!r}")
        if key in overrides:
            raise OptionError(f"--override {key} is given twice: give each field once")
        try:
            overrides[key] = json.loads(text)
        except json.JSONDecodeError:
            overrides[key] = text
    return overrides


def other_scenario_note(entry: Entry, scenario: str, overrides: dict | None = None) -> str | None:
    """What to tell of a model evaluated on another scenario (or overrides) than its config.json records."""
    from training.sb3_policy import model_config, trained_on

    if not entry.learned:
        return None
    config = model_config(entry.path)
    if config.get("scenario") == scenario and (config.get("overrides") or {}) == (overrides or {}):
        return None
    evaluated = trained_on({"scenario": scenario, "overrides": overrides})
    return f"{entry.name} was trained on {trained_on(config)}, not on {evaluated} (its config.json)"


def plot_trajectories(res, out: Path, label: str) -> list[Path]:
    """Per seed: ||x_i - x_0|| of every agent and V / c2 over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    err = np.linalg.norm(res.x - res.x0[:, :, None, :], axis=-1)  # (K, B, N)
    for b in range(err.shape[1]):
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(res.times, err[:, b], lw=0.8)
        ax.plot(res.times, res.V[:, b] / res.scenario.ftb.c2, "k--", label="V / c2")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("||x_i - x_0||")
        ax.set_title(f"{label} on {res.scenario.id}, env {b}")
        ax.legend()
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out / f"{res.scenario.id}_{label.replace('/', '_').replace(':', '_')}_{b}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ftmas evaluate", description=__doc__.splitlines()[0])
    p.add_argument("--policy", required=True)
    p.add_argument("--scenario", required=True)
    p.add_argument("--seeds", type=int, nargs="+", default=list(HELD_OUT_SEEDS[:3]),
                   help="episode seeds (default: the first three held-out seeds)")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="a scenario field to change, the value as JSON (repeatable; e.g. init_scale=4)")
    p.add_argument("--plot", help="folder for trajectory plots")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    args = p.parse_args(argv)
    overrides = parse_overrides(args.override)
    sc = get_scenario(args.scenario, **overrides)
    entry = Entry.parse(args.policy)
    policy = entry.load(sc)
    note = other_scenario_note(entry, args.scenario, overrides)
    if note:
        print(f"note: {note}", file=sys.stderr)
    every = max(1, sc.n_decisions // 2000)
    res = rollout(sc, policy, seeds=args.seeds, record_every=every)
    rows = [dict(seed=s, **m) for s, m in zip(args.seeds, res.metrics)]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(f"{args.policy} on {sc.id}" + (f" with {json.dumps(overrides)}" if overrides else ""))
        print("seed   " + "  ".join(f"{k:>14s}" for k in EPISODE_METRICS))
        for r in rows:
            print(f"{r['seed']:<6d} " + "  ".join(f"{format_metric(r[k], '.4g'):>14s}" for k in EPISODE_METRICS))
        print(f"FTB kept in {sum(bool(r['ftb_satisfied']) for r in rows)} of {len(rows)} episodes")
    if args.plot:
        for path in plot_trajectories(res, Path(args.plot), args.policy):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
