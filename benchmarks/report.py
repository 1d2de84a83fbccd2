"""Aggregates over episodes (rates with Wilson intervals, means and IQMs with bootstrap intervals, paired
comparisons, the spread of a learned method across training seeds) and the leaderboard files."""

from __future__ import annotations

import csv
import io
import json
import math
import platform
from pathlib import Path

import numpy as np

from benchmarks.cache import library_versions, write_atomic
from benchmarks.stats import across_runs, interval_estimates, paired_probabilities, wilson_interval
from ftmas_env.metrics import AVERAGED_METRICS, format_metric

CENTRALIZED_MARK = "[centralized]"
REFERENCE = "observer-smc"  # the paper's controller: every entry is compared with it on common seeds


def aggregate(rows: list[dict]) -> list[dict]:
    """One aggregate per (scenario, policy) over its episodes.

    Honest rates: a failed episode (an exception, a crash, NaN, a timeout) counts as an FTB failure and as
    'never' settled, so an entry cannot improve its rate by failing; the rate comes with its n and its
    Wilson 95 % interval. Every other metric: mean, std, IQM and bootstrap 95 % intervals of the mean and
    of the IQM over the episodes that finished (``failed`` says how many did not); the peak of V/c2 also
    as the worst episode's (``max_ftb_ratio_worst``).
    """
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["policy"]), []).append(r)
    out = []
    for (scenario, policy), group in sorted(groups.items()):
        ok = [r for r in group if r["status"] == "ok"]
        failed = sum(r["status"] == "failed" for r in group)
        counted = len(ok) + failed
        successes = sum(bool(r["ftb_satisfied"]) for r in ok)
        na = [r for r in group if r["status"] == "n/a"]
        agg = {"scenario": scenario, "policy": policy, "episodes": len(group), "ok": len(ok), "failed": failed,
               "not_applicable": len(na) == len(group), "na_reason": na[0].get("error", "") if na else "",
               "centralized": any(r.get("centralized", False) for r in group),
               "uses": next((r["uses"] for r in group if r.get("uses")), ""),
               "successes": successes, "counted": counted,
               "ftb_success_rate": successes / counted if counted else math.nan}
        agg["ftb_success_ci_low"], agg["ftb_success_ci_high"] = wilson_interval(successes, counted)
        scores = np.array([[math.nan if r.get(key) is None else r[key] for key in AVERAGED_METRICS] for r in ok],
                          dtype=float).reshape(len(ok), len(AVERAGED_METRICS))
        est = interval_estimates(scores) if ok else None
        for j, key in enumerate(AVERAGED_METRICS):
            vals = scores[:, j][~np.isnan(scores[:, j])]
            agg[f"{key}_std"] = float(vals.std()) if vals.size > 1 and np.all(np.isfinite(vals)) else math.nan
            agg[f"{key}_never"] = int(np.isinf(vals).sum())
            for name, field in (("mean", "mean"), ("ci_low", "mean_low"), ("ci_high", "mean_high"), ("iqm", "iqm"),
                                ("iqm_ci_low", "iqm_low"), ("iqm_ci_high", "iqm_high")):
                agg[f"{key}_{name}"] = float(est[field][j]) if est is not None else math.nan
        peaks = scores[:, AVERAGED_METRICS.index("max_ftb_ratio")]
        agg["max_ftb_ratio_worst"] = float(np.nanmax(peaks)) if np.any(~np.isnan(peaks)) else math.nan
        agg["settling_time_never"] += failed
        out.append(agg)
    return out


def add_paired(aggregates: list[dict], rows: list[dict], reference: str = REFERENCE) -> None:
    """Each aggregate gains ``beats_reference`` (P(the entry beats ``reference`` on the same episode)),
    its interval and n, per scenario (NaN where the reference did not run)."""
    by_cell: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        by_cell.setdefault((r["scenario"], r["policy"]), []).append(r)
    for scenario in dict.fromkeys(a["scenario"] for a in aggregates):
        ref = by_cell.get((scenario, reference), [])
        aggs = [a for a in aggregates if a["scenario"] == scenario]
        pairs = {a["policy"]: (by_cell[scenario, a["policy"]], ref) for a in aggs if a["policy"] != reference}
        paired = paired_probabilities(pairs) if ref else {}
        for a in aggs:
            p = paired.get(a["policy"], {"p": math.nan, "low": math.nan, "high": math.nan, "n": 0})
            a.update(beats_reference=p["p"], beats_reference_ci_low=p["low"], beats_reference_ci_high=p["high"],
                     beats_reference_n=p["n"])


def training_spread(suite, rows: list[dict]) -> list[dict]:
    """Per shipped model with other training runs and per scenario: the method across its runs.

    Each run's FTB success rate and mean tail RMS on the episode seeds every run ran; their mean over the
    runs with rliable's bootstrap interval over the runs (a run is resampled whole: the interval says how
    much the method varies from training seed to training seed, wide with three runs), each run's rate,
    the worst run, and the shipped model's rate."""
    by_cell: dict[tuple[str, str], dict[int, dict]] = {}
    for r in rows:
        by_cell.setdefault((r["scenario"], r["policy"]), {})[r["seed"]] = r
    out = []
    for model, others in suite.training_runs:
        runs = (model, *others)
        for scenario in dict.fromkeys(r["scenario"] for r in rows):
            cells = [by_cell.get((scenario, run), {}) for run in runs]
            if not all(cells) or any(r["status"] == "n/a" for c in cells for r in c.values()):
                continue
            seeds = sorted(set.intersection(*(set(c) for c in cells)))
            kept = np.array([[float(c[s]["status"] == "ok" and bool(c[s]["ftb_satisfied"])) for s in seeds]
                             for c in cells])
            tail = np.array([[c[s].get("tail_rms", math.nan) if c[s]["status"] == "ok" else math.nan for s in seeds]
                             for c in cells], dtype=float)
            per_run = kept.mean(axis=1)
            with np.errstate(all="ignore"):
                tails = np.array([np.nanmean(t) if np.any(~np.isnan(t)) else np.nan for t in tail])
            rate, tail_est = across_runs(per_run[:, None]), across_runs(tails[:, None])
            out.append({"model": model, "scenario": scenario, "runs": len(runs), "episodes": len(seeds),
                        "run_entries": list(runs), "ftb_success_per_run": per_run.tolist(),
                        "ftb_success_mean": rate["mean"], "ftb_success_ci_low": rate["low"],
                        "ftb_success_ci_high": rate["high"], "ftb_success_worst_run": float(per_run.min()),
                        "worst_run": runs[int(np.argmin(per_run))], "shipped_ftb_success": float(per_run[0]),
                        "tail_rms_mean": tail_est["mean"], "tail_rms_ci_low": tail_est["low"],
                        "tail_rms_ci_high": tail_est["high"]})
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


def format_seeds(seeds: list[int]) -> str:
    """A list of seeds for a table: written out when short, as a range when consecutive."""
    if len(seeds) > 10 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}..{seeds[-1]} ({len(seeds)} seeds)"
    return str(seeds)


def _interval(a: dict, metric: str, statistic: str, fmt: str) -> str:
    """'value [low, high]' of ``metric``'s ``statistic`` (mean or iqm)."""
    prefix = f"{metric}_" if statistic == "mean" else f"{metric}_iqm_"
    return (f"{format_metric(a[f'{metric}_{statistic}'], fmt)} [{format_metric(a[prefix + 'ci_low'], fmt)}, "
            f"{format_metric(a[prefix + 'ci_high'], fmt)}]")


def _rate(a: dict) -> str:
    return (f"{a['successes']}/{a['counted']} = {format_metric(a['ftb_success_rate'], '.0%')} "
            f"[{format_metric(a['ftb_success_ci_low'], '.0%')}, {format_metric(a['ftb_success_ci_high'], '.0%')}] "
            f"({a['failed']})")


def _row(a: dict) -> str:
    paired = "" if a["policy"] == REFERENCE or not a.get("beats_reference_n") else (
        f"{format_metric(a['beats_reference'], '.2f')} [{format_metric(a['beats_reference_ci_low'], '.2f')}, "
        f"{format_metric(a['beats_reference_ci_high'], '.2f')}]")
    settle = format_metric(a["settling_time_iqm"]) + (f" ({a['settling_time_never']} never)"
                                                      if a["settling_time_never"] else "")
    cells = [label(a), a["uses"], _rate(a),
             f"{format_metric(a['max_ftb_ratio_worst'])} / {format_metric(a['max_ftb_ratio_mean'])}",
             _interval(a, "tail_rms", "mean", ".4g"), _interval(a, "tail_rms", "iqm", ".4g"), settle,
             _interval(a, "return", "mean", ".4g"), format_metric(a["control_energy_mean"]),
             format_metric(a["chattering_mean"]), paired]
    return "| " + " | ".join(cells) + " |"


EXPLANATION = (
    "Per scenario, local entries first, sorted by FTB success rate, then mean tail RMS; entries marked "
    f"{CENTRALIZED_MARK} use the global state (the oracle: a ceiling, not a distributed controller) and are "
    "ranked after the local ones. 'uses' says what an entry is built on: scripted (an analytic controller), "
    "learned (trained from scratch: no base controller, no teacher), residual on <base> (a learned correction "
    "of a scripted controller), imitation of <teacher> (trained to copy a teacher), user code (a "
    "module:factory entry), floor (the zero and random policies), global state (centralized).\n\n"
    "FTB kept: episodes that kept V < c2 over [0, T] out of every episode that ran, with the Wilson 95 % "
    "interval; a failed episode (an exception, a crash, NaN, a timeout) counts as not kept, and the failed "
    "count is in brackets. Peak V/c2: the worst episode's peak / the mean of the episodes' peaks (< 1 inside "
    "the bound). Tail RMS over the last 20 % of the horizon: mean and IQM (the mean of the middle 50 % of "
    "the episodes), each with its stratified bootstrap 95 % interval (rliable, 2000 resamples). Settling "
    "time to 0.1 in the max-norm: IQM, with the episodes that never settle (or failed) counted in brackets. "
    "Return: mean [95 % interval]; energy = int ||u||^2 dt and chattering = total variation of u, means. "
    f"P(beats {REFERENCE}): the probability that the entry does better than the paper's controller on the "
    "same episode seed (it keeps the bound where the other does not; both keeping it, the lower tail RMS; "
    "ties count half), with its bootstrap 95 % interval. An entry that cannot run a scenario's variant (its "
    "observation layout differs) is listed as n/a with the reason: neither a success nor a failure.\n\n"
    "Reproducibility: scripted entries compute in float64 with numpy and reproduce to 1e-9 relative (bit for "
    "bit on one machine, whatever the chunking of a cell). Learned entries (model files) run torch's float32 "
    "kernels with one thread; those kernels differ between CPUs, and a closed loop amplifies the last bits, "
    "so their closed-loop numbers can differ on another CPU; their actions on recorded observations are "
    "checked to float32 precision (tests/test_shipped_models.py). Each row of episodes.csv says which "
    "(`arithmetic`).")


def markdown(suite, aggregates: list[dict], spread: list[dict], info: dict, command: str, seeds: list[int],
             problems: list[str]) -> str:
    lines = [f"# Leaderboard: {suite.id}", "",
             f"Regenerate with `{command}`. Episode seeds that ran: {format_seeds(seeds)} (disjoint from training "
             "and its held-out evaluation: see `ftmas_env.seeding`).",
             f"Machine: Python {info['python']}, {info['platform']}, {info['cpus']} CPUs; "
             + ", ".join(f"{k} {v}" for k, v in info["versions"].items()) + ".", "", EXPLANATION, ""]
    if problems:
        lines += ["Notes of this run:", ""] + [f"- {p}" for p in problems] + [""]
    hidden = suite.other_runs()  # in the training-seed table
    by_scenario: dict[str, list[dict]] = {}
    for a in aggregates:
        if a["policy"] not in hidden:
            by_scenario.setdefault(a["scenario"], []).append(a)
    about = {v.label: v.about for v in suite.variants}
    for scenario in [v.label for v in suite.variants if v.label in by_scenario]:
        ranked = sorted((a for a in by_scenario[scenario] if not a["not_applicable"]), key=rank_key)
        unable = [a for a in by_scenario[scenario]
                  if a["not_applicable"] and not a["na_reason"].startswith("trained on")]
        title = f"## {scenario}" + (f" ({about[scenario]})" if about.get(scenario) else "")
        lines += [title, "",
                  f"| policy | uses | FTB kept [95 % CI] (failed) | peak V/c2 worst / mean | tail RMS mean [CI] | "
                  f"tail RMS IQM [CI] | settling time IQM [s] | return mean [CI] | energy | chattering | "
                  f"P(beats {REFERENCE}) [CI] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        lines += [_row(a) for a in ranked]
        lines += [f"| {label(a)} | {a['uses']} | n/a: {a['na_reason']} |" + " |" * 8 for a in unable]
        lines.append("")
    if spread:
        lines += ["## Learned methods across training seeds", "",
                  "Each shipped model is the run with seed 0 of its config (the only run when it was shipped: it "
                  "was not selected among several); the same config was trained again with seeds 1 and 2 "
                  "(`models/seeds/`). Per scenario the runs were trained for: the mean over the runs of their FTB "
                  "rates, with rliable's bootstrap 95 % interval over the runs (a run resampled whole, so with "
                  "three runs the interval is wide where they differ), each run's rate (seed 0, 1, 2), the worst "
                  "run, and the mean over the runs of their mean tail RMS (NaN where a run kept no episode).", "",
                  "| method (shipped model) | scenario | runs x episodes | FTB kept, mean of runs [CI] | per run "
                  "(seed 0, 1, 2) | worst run | tail RMS, mean of runs [CI] |", "|---|---|---|---|---|---|---|"]
        for t in spread:
            per_run = ", ".join(format_metric(x, ".0%") for x in t["ftb_success_per_run"])
            lines.append(f"| {t['model']} | {t['scenario']} | {t['runs']} x {t['episodes']} | "
                         f"{format_metric(t['ftb_success_mean'], '.1%')} "
                         f"[{format_metric(t['ftb_success_ci_low'], '.1%')}, "
                         f"{format_metric(t['ftb_success_ci_high'], '.1%')}] | {per_run} | "
                         f"{format_metric(t['ftb_success_worst_run'], '.0%')} ({t['worst_run']}) | "
                         f"{format_metric(t['tail_rms_mean'], '.4g')} [{format_metric(t['tail_rms_ci_low'], '.4g')}, "
                         f"{format_metric(t['tail_rms_ci_high'], '.4g')}] |")
        lines.append("")
    return "\n".join(lines)


def write_outputs(out: Path, suite, rows: list[dict], command: str, seeds: list[int],
                  problems: list[str] = ()) -> list[dict]:
    """LEADERBOARD.md, episodes.csv, aggregates.csv, training_seeds.csv, results.json and plots/ in ``out``
    (each written atomically)."""
    out.mkdir(parents=True, exist_ok=True)
    aggregates = aggregate(rows)
    add_paired(aggregates, rows)
    spread = training_spread(suite, rows)
    info = machine_info()
    episodes = [{k: v for k, v in r.items() if k != "trace"} for r in rows]
    write_atomic(out / "results.json", json.dumps({"suite": suite.id, "command": command, "seeds": seeds,
                                                   "machine": info, "episodes": episodes, "aggregates": aggregates,
                                                   "training_seeds": spread}, indent=1, default=str))
    for name, data in (("episodes.csv", episodes), ("aggregates.csv", aggregates), ("training_seeds.csv", spread)):
        keys = sorted({k for d in data for k in d})
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=keys)
        writer.writeheader()
        writer.writerows(data)
        write_atomic(out / name, buffer.getvalue())
    write_atomic(out / "LEADERBOARD.md", markdown(suite, aggregates, spread, info, command, seeds, list(problems)))
    plot(out / "plots", suite, rows, [a for a in aggregates if a["policy"] not in suite.other_runs()])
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
            err = np.clip(np.nan_to_num([mean - lo, hi - mean]), 0, None)  # no interval: none drawn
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
