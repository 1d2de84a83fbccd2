"""``ftmas sweep``: policies over an intensity grid of one perturbation parameter, on the leaderboard's
executors and cache, with a table and a plot of where each controller breaks.

    ftmas sweep --scenario chain3-delay-v0 --perturbation delay --param steps --values 0 1 2 5 10 \\
                --policy observer-smc --policy static-consensus --policy oracle --out runs/delay-sweep
    ftmas sweep --shipped          # regenerate every sweep of leaderboard/sweeps/ (one per family)

Each value v gives the scenario with ``params[NAME] = v`` in its perturbation of kind KIND (the kind is
added with its defaults if the scenario has none). Every (value, policy, seed) is one cell of the
leaderboard runner: isolated, cached, failures counted as FTB failures. Seeds default to the suite's.
Writes ``SWEEP.md``, ``sweep.csv`` (one row per value and policy), ``sweep.json`` (with every episode) and
``sweep.png`` (FTB success rate and tail RMS against the value, 95 % bootstrap CIs).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.cache import CellCache, write_atomic
from benchmarks.executors import Stopped
from benchmarks.report import aggregate, format_seeds, machine_info
from benchmarks.runner import check_options, failure_notes, make_cell, run_cells, scenario_facts, variant_key
from benchmarks.suite import get_suite
from ftmas_env.errors import OptionError
from ftmas_env.metrics import format_metric
from ftmas_env.registry import perturbed_overrides
from ftmas_env.seeding import check_seeds
from training.entries import check_model_support, parse_entries

SWEEP_SUITE = "sweep-v1"
SWEEP_SEEDS = 20  # the first seeds of suite-v1 by default
BASELINES = ("observer-smc", "static-consensus", "oracle")


@dataclass(frozen=True)
class SweepSpec:
    """One sweep: a scenario, the perturbation parameter it varies, the values, and the learned entries
    swept beside the baselines (models whose observation layout the perturbation keeps)."""

    name: str
    scenario: str
    kind: str
    param: str
    values: tuple
    unit: str = ""
    learned: tuple = ()


#: The sweeps shipped in leaderboard/sweeps/, one per perturbation family (``ftmas sweep --shipped``).
SHIPPED = (
    SweepSpec("noise", "chain3-v0", "measurement_noise", "std_own", (0.0, 0.01, 0.03, 0.1, 0.3, 1.0),
              "std of the own-state noise", ("models/chain3-ars-v0",)),
    SweepSpec("delay", "chain3-delay-v0", "delay", "steps", (0, 1, 2, 5, 10, 20), "steps of 0.01 s",
              ("models/chain3-delay-ars-v0",)),
    SweepSpec("loss", "chain3-v0", "packet_loss", "p", (0.0, 0.2, 0.4, 0.6, 0.8, 0.95), "loss probability",
              ("models/chain3-loss-ars-v0",)),
    SweepSpec("switching", "paper-switching-v0", "switching_topology", "period_s", (0.05, 0.2, 0.5, 1.0, 2.0, 5.0),
              "seconds per graph"),
    SweepSpec("fault", "chain3-v0", "actuator_fault", "rho", (1.0, 0.8, 0.6, 0.4, 0.2, 0.1),
              "effectiveness of every actuator from t = 0", ("models/chain3-ars-v0",)),
    SweepSpec("exosystem", "chain3-v0", "exosystem_mismatch", "frequency_scale", (1.0, 1.5, 2.0, 3.0, 5.0, 8.0),
              "true / nominal frequency", ("models/chain3-ars-v0",)),
    SweepSpec("gust", "chain3-v0", "gust", "std", (0.0, 0.25, 0.5, 1.0, 2.0, 4.0),
              "stationary std of the OU gust, tau = 1 s", ("models/chain3-ars-v0",)),
    SweepSpec("mismatch", "chain3-v0", "model_mismatch", "dA_norm", (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.6),
              "bound on the spectral norm of dA_i, db_i = 0", ("models/chain3-ars-v0",)),
)


def run_sweep(scenario: str, kind: str, param: str, values, policies=BASELINES, seeds=None,
              out: str | Path = "sweep", workers: int = 2, executor: str = "local", address: str | None = None,
              time_limit_s: float | None = None, progress: bool = True, unit: str = "", shipped: bool = False):
    """Run every (value, policy) cell over the seeds and write the sweep files into ``out``; returns (rows,
    per-value rows).

    ``shipped``: the entries are the project's own (model paths resolve inside the project)."""
    workers, time_limit_s = check_options(workers, time_limit_s, executor)
    values = distinct_values(values)
    suite = get_suite("suite-v1")
    seeds = list(dict.fromkeys(check_seeds(suite.seeds[:SWEEP_SEEDS] if seeds is None else seeds)))
    limit = suite.time_limit_s if time_limit_s is None else time_limit_s
    entries = parse_entries(policies, shipped)
    check_model_support(entries)
    variants = [(scenario, perturbed_overrides(scenario, kind, param, v)) for v in values]
    facts = scenario_facts(variants)
    cells = [make_cell(SWEEP_SUITE, entry, json.dumps(v), sc, overrides, seeds, None, limit,
                       facts[variant_key(sc, overrides)])
             for v, (sc, overrides) in zip(values, variants) for entry in entries]
    out = Path(out)
    cache = CellCache(out / ".cache")
    rows = run_cells(cells, cache, workers, executor, address, progress)
    for i, row in enumerate(rows):
        row["value"] = values[i // (len(seeds) * len(entries))]
        row["scenario"] = scenario
    table = summarize(rows, values, [e.name for e in entries])
    command = "ftmas sweep --shipped" if shipped else shlex.join([  # --shipped also writes the units
        "ftmas", "sweep", "--scenario", scenario, "--perturbation", kind, "--param", param, "--values",
        *map(json.dumps, values), *[a for e in entries for a in ("--policy", e.name)], "--seeds", *map(str, seeds),
        "--out", str(out)])
    write_sweep(out, rows, table, dict(scenario=scenario, kind=kind, param=param, unit=unit, seeds=seeds,
                                       command=command, problems=cache.problems + failure_notes(rows, at_value(param))))
    return rows, table


def at_value(param: str):
    """Where a sweep's row is, for its failure notes: "at PARAM = VALUE"."""
    return lambda row: f"at {param} = {json.dumps(row['value'])}"


def distinct_values(values) -> list:
    """The values, each once, in order: numbers that are equal (1 and 1.0) are one value, the first given;
    OptionError for an empty list."""
    out: dict[str, object] = {}
    for v in values:
        is_number = isinstance(v, (int, float)) and not isinstance(v, bool)
        out.setdefault(repr(float(v)) if is_number else json.dumps(v, sort_keys=True), v)
    if not out:
        raise OptionError("--values needs at least one value")
    return list(out.values())


def summarize(rows: list[dict], values: list, entries: list[str]) -> list[dict]:
    """One row per (value, policy): the leaderboard's aggregate (its FTB success rate with the Wilson
    interval; a failed episode counts as a failure)."""
    out = []
    for i, value in enumerate(values):
        group = [dict(r, scenario=str(i)) for r in rows if r["value"] is value]
        for agg in aggregate(group):
            agg.update(value=value)
            del agg["scenario"]
            out.append(agg)
    order = {e: i for i, e in enumerate(entries)}
    return sorted(out, key=lambda a: (order.get(a["policy"], 0), _index(values, a["value"])))


def _index(values: list, value) -> int:
    return next(i for i, v in enumerate(values) if v is value)


#: a policy's breaking point when none of its episodes was counted (each cell n/a or failed to run)
NOT_RUN = "n/a"


def breaking_points(table: list[dict]) -> dict[str, object]:
    """Per policy, the first value at which it loses FTB in some episode counted (None: never in the grid; NOT_RUN:
    no episode of the policy was counted, as for a model trained on another scenario)."""
    out, ran = {}, set()
    for a in table:
        out.setdefault(a["policy"], None)
        if not a["counted"]:
            continue
        ran.add(a["policy"])
        if out[a["policy"]] is None and not a["ftb_success_rate"] >= 1.0:
            out[a["policy"]] = a["value"]
    return {policy: value if policy in ran else NOT_RUN for policy, value in out.items()}


def write_sweep(out: Path, rows: list[dict], table: list[dict], meta: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    breaks = breaking_points(table)
    info = machine_info()
    write_atomic(out / "sweep.json", json.dumps({**meta, "machine": info, "breaking_points": breaks,
                                                 "table": table, "episodes": rows}, indent=1, default=str))
    keys = ["value", "policy", "episodes", "failed", "successes", "counted", "ftb_success_rate", "ftb_success_ci_low",
            "ftb_success_ci_high", "tail_rms_mean", "tail_rms_ci_low", "tail_rms_ci_high", "max_ftb_ratio_worst",
            "max_ftb_ratio_mean", "centralized"]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=keys, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(table)
    write_atomic(out / "sweep.csv", buffer.getvalue())
    unit = f" ({meta['unit']})" if meta["unit"] else ""
    lines = [f"# Sweep: {meta['kind']}.{meta['param']} on {meta['scenario']}", "",
             f"Regenerate with `{meta['command']}`. Episode seeds: {format_seeds(meta['seeds'])}.",
             f"Machine: Python {info['python']}, {info['platform']}; "
             + ", ".join(f"{k} {v}" for k, v in info["versions"].items()) + ".", "",
             "FTB kept: episodes that kept the bound out of every episode that ran (a failed episode counts as "
             "not kept), with the Wilson 95 % interval; tail RMS: mean over the episodes that finished, with its "
             "stratified bootstrap 95 % interval (rliable); peak V/c2: the worst episode's / the mean.", ""]
    if meta["problems"]:
        lines += ["Notes of this run:", ""] + [f"- {p}" for p in meta["problems"]] + [""]
    first = [f"{p}: " + ("never in this grid" if v is None else "not run (no episode counted)" if v == NOT_RUN else
                         f"{meta['param']} = {v}") for p, v in breaks.items()]
    lines += ["Where each controller first loses FTB: " + "; ".join(first), "",
              f"| {meta['param']}{unit} | policy | FTB kept [95 % CI] (failed) | tail RMS [CI] | "
              "peak V/c2 worst / mean |",
              "|---|---|---|---|---|"]
    for a in sorted(table, key=lambda a: (_order(a["value"]), a["policy"])):
        lines.append(f"| {a['value']} | {a['policy']}{' [centralized]' if a['centralized'] else ''} | "
                     f"{a['successes']}/{a['counted']} [{format_metric(a['ftb_success_ci_low'], '.0%')}, "
                     f"{format_metric(a['ftb_success_ci_high'], '.0%')}] ({a['failed']}) | "
                     f"{format_metric(a['tail_rms_mean'], '.4g')} [{format_metric(a['tail_rms_ci_low'], '.4g')}, "
                     f"{format_metric(a['tail_rms_ci_high'], '.4g')}] | {format_metric(a['max_ftb_ratio_worst'])} / "
                     f"{format_metric(a['max_ftb_ratio_mean'])} |")
    write_atomic(out / "SWEEP.md", "\n".join(lines) + "\n")
    plot_sweep(out / "sweep.png", table, meta)


def plot_sweep(path: Path, table: list[dict], meta: dict) -> None:
    """FTB success rate and tail RMS against the value, one series per policy with its 95 % intervals; a
    series without a finite point in a panel is left out of it (a policy whose episodes all failed has no
    tail RMS); values that are not numbers are placed in order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = list(dict.fromkeys(json.dumps(a["value"], sort_keys=True) for a in table))
    numeric = all(_order(json.loads(v))[0] == 0 for v in values)

    def position(value) -> float:
        return float(value) if numeric else float(values.index(json.dumps(value, sort_keys=True)))

    fig, (ax_f, ax_r) = plt.subplots(1, 2, figsize=(10, 3.8))
    for policy in dict.fromkeys(a["policy"] for a in table):
        aggs = [a for a in table if a["policy"] == policy]
        x = np.array([position(a["value"]) for a in aggs])
        label = policy + (" [centralized]" if aggs[0]["centralized"] else "")
        for ax, key, low, high in ((ax_f, "ftb_success_rate", "ftb_success_ci_low", "ftb_success_ci_high"),
                                   (ax_r, "tail_rms_mean", "tail_rms_ci_low", "tail_rms_ci_high")):
            y = np.array([a[key] for a in aggs], dtype=float)
            shown = np.isfinite(y)
            if not shown.any():
                continue
            below = np.clip(np.nan_to_num(y - np.array([a[low] for a in aggs], dtype=float)), 0, None)
            above = np.clip(np.nan_to_num(np.array([a[high] for a in aggs], dtype=float) - y), 0, None)
            ax.errorbar(x[shown], y[shown], yerr=[below[shown], above[shown]], marker="o", capsize=3, label=label)
    xlabel = f"{meta['kind']}.{meta['param']}" + (f" ({meta['unit']})" if meta["unit"] else "")
    positive = sorted({position(a["value"]) for a in table if position(a["value"]) > 0})
    for ax in (ax_f, ax_r):
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        if not numeric:
            ax.set_xticks(range(len(values)), values, rotation=30, ha="right", fontsize=7)
        elif positive and len(positive) == len(values):
            ax.set_xscale("log")
        elif len(positive) > 1:
            ax.set_xscale("symlog", linthresh=positive[0])
    ax_f.set_ylim(-0.05, 1.05)
    ax_f.set_ylabel("FTB success rate")
    ax_r.set_ylabel("tail RMS tracking error")
    if ax_r.has_data():
        ax_r.set_yscale("log")
    if ax_f.has_data():
        ax_f.legend(fontsize=7)
    fig.suptitle(f"{meta['scenario']}: {meta['kind']}.{meta['param']}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _order(value) -> tuple:
    """Numbers in numeric order (1 and 1.5 together), then anything else by its text."""
    is_number = isinstance(value, (int, float)) and not isinstance(value, bool)
    return (0, float(value), "") if is_number else (1, 0.0, json.dumps(value, sort_keys=True))


def _value(text: str):
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return text
    if isinstance(value, float) and not math.isfinite(value):
        raise OptionError(f"--values: {text} is not a finite number")
    return value


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ftmas sweep", description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--shipped", action="store_true", help="regenerate every shipped sweep into leaderboard/sweeps/")
    p.add_argument("--scenario")
    p.add_argument("--perturbation", help="the perturbation kind whose parameter is swept")
    p.add_argument("--param", help="the parameter of that kind")
    p.add_argument("--values", nargs="+", help="the values (numbers, or JSON)")
    p.add_argument("--policy", action="append", help="an entry (repeatable; default: the three baselines)")
    p.add_argument("--seeds", type=int, nargs="+", help="episode seeds (default: the suite's)")
    p.add_argument("--out", help="output folder (default: sweep; --shipped: leaderboard/sweeps)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address")
    p.add_argument("--time-limit", type=float)
    args = p.parse_args(argv)
    options = dict(workers=args.workers, executor=args.executor, address=args.address, time_limit_s=args.time_limit)
    try:
        if args.shipped:
            root = Path(args.out or "leaderboard/sweeps")
            for spec in SHIPPED:
                _, table = run_sweep(spec.scenario, spec.kind, spec.param, spec.values, out=root / spec.name,
                                     policies=BASELINES + spec.learned, unit=spec.unit, shipped=True, **options)
                print(f"{spec.name}: first FTB loss {breaking_points(table)}; wrote {root / spec.name / 'SWEEP.md'}")
            return 0
        missing = [f"--{n}" for n in ("scenario", "perturbation", "param", "values") if not getattr(args, n)]
        if missing:
            raise OptionError(f"ftmas sweep needs {', '.join(missing)} (or --shipped)")
        rows, table = run_sweep(args.scenario, args.perturbation, args.param, [_value(v) for v in args.values],
                                policies=args.policy or BASELINES, seeds=args.seeds, out=args.out or "sweep",
                                **options)
    except Stopped as exc:
        print(f"ftmas sweep: {exc}; the finished episodes are cached: run the same command again to resume",
              file=sys.stderr)
        return 130
    print(f"first FTB loss per policy: {breaking_points(table)}; wrote {Path(args.out or 'sweep') / 'SWEEP.md'}")
    for note in failure_notes(rows, at_value(args.param))[:10]:
        print(f"  failed: {note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
