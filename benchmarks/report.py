"""Aggregates over seeds (mean, std, 95 % bootstrap CI, FTB success rate) and the leaderboard files."""

from __future__ import annotations

import csv
import io
import json
import math
import platform
from pathlib import Path

import numpy as np

from benchmarks.cache import library_versions, write_atomic
from ftmas_env.metrics import AVERAGED_METRICS, format_metric

BOOTSTRAP_SAMPLES = 2000
CENTRALIZED_MARK = "[centralized]"


def bootstrap_ci(values: np.ndarray, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean (fixed generator: the same numbers every run)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan, math.nan
    if not np.all(np.isfinite(values)):
        return (math.inf, math.inf) if np.all(np.isinf(values)) else (math.nan, math.nan)
    means = np.random.default_rng(seed).choice(values, (BOOTSTRAP_SAMPLES, values.size)).mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def aggregate(rows: list[dict]) -> list[dict]:
    """One aggregate per (scenario, policy) over its seeds.

    Honest rates: a failed episode (an exception, a crash, NaN, a timeout) counts as an FTB failure and as
    'never' settled, so an entry cannot improve its rate by failing; the other metrics average the episodes
    that finished, and ``failed`` says how many did not.
    """
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["policy"]), []).append(r)
    out = []
    for (scenario, policy), group in sorted(groups.items()):
        ok = [r for r in group if r["status"] == "ok"]
        failed = sum(r["status"] == "failed" for r in group)
        counted = len(ok) + failed
        agg = {"scenario": scenario, "policy": policy, "episodes": len(group), "ok": len(ok), "failed": failed,
               "not_applicable": all(r["status"] == "n/a" for r in group),
               "centralized": any(r.get("centralized", False) for r in group),
               "uses": next((r["uses"] for r in group if r.get("uses")), "")}
        agg["ftb_success_rate"] = sum(bool(r["ftb_satisfied"]) for r in ok) / counted if counted else math.nan
        for key in AVERAGED_METRICS:
            vals = np.array([math.nan if r.get(key) is None else r[key] for r in ok], dtype=float)
            vals = vals[~np.isnan(vals)]
            agg[f"{key}_mean"] = float(vals.mean()) if vals.size else math.nan
            agg[f"{key}_std"] = float(vals.std()) if vals.size > 1 and np.all(np.isfinite(vals)) else math.nan
            agg[f"{key}_ci_low"], agg[f"{key}_ci_high"] = bootstrap_ci(vals)
            agg[f"{key}_never"] = int(np.isinf(vals).sum())
        agg["settling_time_never"] += failed
        out.append(agg)
    return out


def rank_key(a: dict):
    """Local entries first, then centralized ones; within each, FTB success rate, then tail RMS."""
    rate = a["ftb_success_rate"] if not math.isnan(a["ftb_success_rate"]) else -1.0
    rms = a["tail_rms_mean"] if not math.isnan(a["tail_rms_mean"]) else math.inf
    return (a["centralized"], -rate, rms)


def label(a: dict) -> str:
    """The entry's name in tables and plots, marked when it uses the global state."""
    return f"{a['policy']} {CENTRALIZED_MARK}" if a["centralized"] else a["policy"]


def machine_info() -> dict:
    import os

    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
            "versions": library_versions()}


def markdown(suite, aggregates: list[dict], info: dict, command: str, seeds: list[int], problems: list[str]) -> str:
    lines = [f"# Leaderboard: {suite.id}", "",
             f"Regenerate with `{command}`. Episode seeds that ran: {seeds} (disjoint from training: see "
             "`ftmas_env.seeding`).",
             f"Machine: Python {info['python']}, {info['platform']}, {info['cpus']} CPUs; "
             + ", ".join(f"{k} {v}" for k, v in info["versions"].items()) + ".", "",
             "Per scenario, local entries first, sorted by FTB success rate, then tail RMS; entries marked "
             f"{CENTRALIZED_MARK} use the global state (the oracle: a ceiling, not a distributed controller) and "
             "are ranked after the local ones. 'uses' says what an entry is built on: scripted (an analytic "
             "controller), learned (trained from scratch: no base controller, no teacher), residual on <base> (a "
             "learned correction of a scripted controller), imitation of <teacher> (trained to copy a teacher), "
             "user code (a module:factory entry), floor (the zero and random policies), global state "
             "(centralized). FTB success counts every episode that ran: a failed episode (an exception, a crash, "
             "NaN, a timeout) is an FTB failure, and the failed count stands beside the rate. Other cells: mean +-"
             " std [95 % bootstrap CI] over the episodes that finished. max V/c2 = max_ftb_ratio, the peak of V/c2"
             " over [0, T] (< 1 inside the bound); settling time to 0.1 in the max-norm ('never' when it never "
             "settles or the episode failed, counted in brackets); tail RMS over "
             "the last 20 % of the horizon; energy = int ||u||^2 dt; chattering = total variation of u.", "",
             "Reproducibility: scripted entries compute in float64 with numpy and reproduce to 1e-9 relative (bit "
             "for bit on one machine). Learned entries (model files) run torch's float32 kernels with one thread; "
             "those kernels differ between CPUs, so their numbers reproduce to float32 precision (checked to 1e-4 "
             "relative over a whole episode), not to the bit. Each row of episodes.csv says which "
             "(`arithmetic`).", ""]
    if problems:
        lines += ["Notes of this run:", ""] + [f"- {p}" for p in problems] + [""]
    by_scenario: dict[str, list[dict]] = {}
    for a in aggregates:
        by_scenario.setdefault(a["scenario"], []).append(a)
    order = [s for s, _ in suite.scenarios if s in by_scenario]
    for scenario in order:
        rows = sorted((a for a in by_scenario[scenario] if not a["not_applicable"]), key=rank_key)
        lines += [f"## {scenario}", "",
                  "| policy | uses | FTB success (failed) | max V/c2 | tail RMS | settling time [s] | return "
                  "| energy | chattering | episodes (failed) |", "|---|---|---|---|---|---|---|---|---|---|"]
        for a in rows:
            tail = (f"{format_metric(a['tail_rms_mean'], '.4g')} +- {format_metric(a['tail_rms_std'], '.2g')} "
                    f"[{format_metric(a['tail_rms_ci_low'], '.4g')}, {format_metric(a['tail_rms_ci_high'], '.4g')}]")
            settle = format_metric(a["settling_time_mean"]) + (f" ({a['settling_time_never']} never)"
                                                      if a["settling_time_never"] else "")
            cells = [label(a), a["uses"], f"{format_metric(a['ftb_success_rate'], '.0%')} ({a['failed']})",
                     format_metric(a["max_ftb_ratio_mean"]), tail, settle, format_metric(a["return_mean"], ".4g"),
                     format_metric(a["control_energy_mean"]), format_metric(a["chattering_mean"]),
                     f"{a['episodes']} ({a['failed']})"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_outputs(out: Path, suite, rows: list[dict], command: str, seeds: list[int],
                  problems: list[str] = ()) -> list[dict]:
    """LEADERBOARD.md, episodes.csv, aggregates.csv, results.json and plots/ in ``out`` (each written atomically)."""
    out.mkdir(parents=True, exist_ok=True)
    aggregates = aggregate(rows)
    info = machine_info()
    episodes = [{k: v for k, v in r.items() if k != "trace"} for r in rows]
    write_atomic(out / "results.json", json.dumps({"suite": suite.id, "command": command, "seeds": seeds,
                                                   "machine": info, "episodes": episodes, "aggregates": aggregates},
                                                  indent=1, default=str))
    for name, data in (("episodes.csv", episodes), ("aggregates.csv", aggregates)):
        keys = sorted({k for d in data for k in d})
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=keys)
        writer.writeheader()
        writer.writerows(data)
        write_atomic(out / name, buffer.getvalue())
    write_atomic(out / "LEADERBOARD.md", markdown(suite, aggregates, info, command, seeds, list(problems)))
    plot(out / "plots", suite, rows, aggregates)
    return aggregates


def plot(folder: Path, suite, rows: list[dict], aggregates: list[dict]) -> None:
    """Per scenario: tail RMS with CIs per policy, and the tracking-error curves of one seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("*.png"):  # plots of an earlier run must not pass for this run's
        old.unlink()
    for scenario in {a["scenario"] for a in aggregates}:
        aggs = [a for a in aggregates if a["scenario"] == scenario and a["ok"] and a["tail_rms_mean"] > 0
                and math.isfinite(a["tail_rms_mean"])]
        if aggs:
            fig, ax = plt.subplots(figsize=(7, 3.5))
            names = [label(a) for a in aggs]
            mean = np.array([a["tail_rms_mean"] for a in aggs])
            lo = np.array([a["tail_rms_ci_low"] for a in aggs])
            hi = np.array([a["tail_rms_ci_high"] for a in aggs])
            err = [mean - np.nan_to_num(lo, nan=0.0), np.nan_to_num(hi, nan=0.0) - mean]
            ax.bar(np.arange(len(aggs)), mean, yerr=err, capsize=4, color="tab:blue")
            ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
            ax.set_ylabel("tail RMS tracking error")
            ax.set_yscale("log")
            ax.set_title(f"{scenario} ({suite.id}): mean and 95 % CI")
            fig.tight_layout()
            fig.savefig(folder / f"{scenario}_tail_rms.png", dpi=90)
            plt.close(fig)
        traced = [r for r in rows if r["scenario"] == scenario and r.get("trace")]
        if traced:
            fig, ax = plt.subplots(figsize=(7, 3.5))
            for r in traced:
                name = f"{r['policy']} {CENTRALIZED_MARK}" if r.get("centralized") else r["policy"]
                ax.plot(r["trace"]["t"], r["trace"]["rms_error"], lw=1, label=name)
            ax.set_yscale("log")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("RMS tracking error")
            ax.set_title(f"{scenario}, seed {traced[0]['seed']}")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
            fig.tight_layout()
            fig.savefig(folder / f"{scenario}_tracking_error.png", dpi=90)
            plt.close(fig)
