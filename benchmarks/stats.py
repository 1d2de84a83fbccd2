"""The statistics of the tables: Wilson intervals of rates, stratified bootstrap intervals of means and
interquartile means (rliable), and paired comparisons on common episode seeds.

Every interval is a 95 % interval. Bootstrap intervals are rliable's stratified percentile bootstrap
(``rliable.library.get_interval_estimates``, ``BOOTSTRAP_REPS`` resamples from a generator seeded for
each call, so a table regenerates to the same digits): episodes are resampled within each column of a score matrix.
The IQM (interquartile mean, rliable's ``aggregate_iqm``: the mean of the middle 50 % of the episodes)
stands beside the mean: one outlying episode moves the mean, not the IQM.

Columns may hold NaN (an episode that did not finish, a metric a policy does not have): each column's
statistics use its finite and infinite values only; an all-NaN column gives NaN.
"""

from __future__ import annotations

import contextlib
import math
import warnings

import numpy as np

LEVEL = 0.95
BOOTSTRAP_REPS = 2000


@contextlib.contextmanager
def _fixed_bootstrap(seed: int):
    """rliable 1.2's StratifiedBootstrap draws its resamples from numpy's global generator (it passes
    ``random_state`` on to arch, but draws with ``np.random.choice``): seed that generator for the call and
    put the caller's state back; arch's deprecation warning and NaN in a resample are silenced."""
    state = np.random.get_state()  # noqa: NPY002 - the generator rliable draws from
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def wilson_interval(successes: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """The Wilson score interval of a rate of ``successes`` in ``n`` trials (scipy's); NaN for n = 0."""
    if n == 0:
        return math.nan, math.nan
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return float(ci.low), float(ci.high)


def column_means(scores: np.ndarray) -> np.ndarray:
    """The mean of each column over its non-NaN entries (NaN for a column of NaN only)."""
    valid = ~np.isnan(scores)
    count = valid.sum(axis=0)
    with np.errstate(invalid="ignore"):
        total = np.where(valid, scores, 0.0).sum(axis=0)
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def column_iqms(scores: np.ndarray) -> np.ndarray:
    """The interquartile mean of each column over its non-NaN entries: ``scipy.stats.trim_mean(values,
    0.25)`` (what ``rliable.metrics.aggregate_iqm`` computes) per column, vectorized."""
    ordered = np.sort(scores, axis=0)  # NaN last
    count = (~np.isnan(scores)).sum(axis=0)
    low = (0.25 * count).astype(int)
    high = count - low
    rank = np.arange(scores.shape[0])[:, None]
    middle = (rank >= low) & (rank < high)
    with np.errstate(invalid="ignore"):
        total = np.where(middle, ordered, 0.0).sum(axis=0)
        return np.where(high > low, total / np.maximum(high - low, 1), np.nan)


def interval_estimates(scores: np.ndarray, seed: int = 0) -> dict[str, np.ndarray]:
    """Means and IQMs of the columns of ``scores`` (episodes, columns), each with its 95 % interval.

    Each column is resampled over its non-NaN episodes only (columns with the same NaN pattern share one
    rliable call); a column of NaN only gives NaN. Returns ``mean``, ``mean_low``, ``mean_high``, ``iqm``,
    ``iqm_low``, ``iqm_high``, arrays (columns,).
    """
    from rliable import library as rly

    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.shape[0] == 0:
        raise ValueError(f"scores must be a non-empty (episodes, columns) matrix, got shape {scores.shape}")
    C = scores.shape[1]
    out = {name: np.full(C, np.nan) for name in ("mean", "mean_low", "mean_high", "iqm", "iqm_low", "iqm_high")}

    def both(sample):
        return np.concatenate([column_means(sample), column_iqms(sample)])

    valid = ~np.isnan(scores)
    for pattern in {tuple(valid[:, j]) for j in range(C)}:
        rows = np.array(pattern)
        cols = np.flatnonzero([tuple(valid[:, j]) == pattern for j in range(C)])
        if not rows.any():
            continue
        sample = scores[rows][:, cols]
        with _fixed_bootstrap(seed):
            _, interval = rly.get_interval_estimates({"s": sample}, both, reps=BOOTSTRAP_REPS,
                                                     confidence_interval_size=LEVEL)
        point, (low, high), k = both(sample), interval["s"], len(cols)
        for name, values in (("mean", point[:k]), ("mean_low", low[:k]), ("mean_high", high[:k]),
                             ("iqm", point[k:]), ("iqm_low", low[k:]), ("iqm_high", high[k:])):
            out[name][cols] = values
    return out


def beats(a: dict, b: dict) -> float:
    """1 if episode ``a`` is better than episode ``b`` of the same seed, 0.5 if neither is, 0 if ``b`` is.

    Better: it keeps the FTB bound where the other does not (an episode that did not finish does not
    keep it); with both kept, the lower tail RMS. Two violations are even."""
    kept_a, kept_b = _kept(a), _kept(b)
    if kept_a != kept_b:
        return float(kept_a)
    if not kept_a:
        return 0.5
    ra, rb = a["tail_rms"], b["tail_rms"]
    return 0.5 if ra == rb else float(ra < rb)


def _kept(row: dict) -> bool:
    return row["status"] == "ok" and bool(row["ftb_satisfied"])


def paired_probabilities(pairs: dict[str, tuple[list[dict], list[dict]]], seed: int = 0) -> dict[str, dict]:
    """For each name, P(A beats B on the same episode) over the seeds both ran, with its 95 % interval.

    ``pairs[name] = (rows of A, rows of B)``; returns ``{name: {"p", "low", "high", "n"}}`` (NaN where no
    seed is common)."""
    columns, out = {}, {}
    for name, (rows_a, rows_b) in pairs.items():
        by_seed = {r["seed"]: r for r in rows_b if r["status"] != "n/a"}
        wins = [beats(r, by_seed[r["seed"]]) for r in rows_a if r["status"] != "n/a" and r["seed"] in by_seed]
        out[name] = {"p": math.nan, "low": math.nan, "high": math.nan, "n": len(wins)}
        if wins:
            columns[name] = np.array(wins)
    if columns:
        longest = max(len(c) for c in columns.values())
        matrix = np.full((longest, len(columns)), np.nan)
        for j, c in enumerate(columns.values()):
            matrix[:len(c), j] = c
        est = interval_estimates(matrix, seed)
        for j, name in enumerate(columns):
            out[name].update(p=float(est["mean"][j]), low=float(est["mean_low"][j]), high=float(est["mean_high"][j]))
    return out


def across_runs(scores: np.ndarray, seed: int = 0) -> dict[str, float]:
    """The mean of a (runs, tasks) matrix with rliable's stratified bootstrap interval: the runs are
    resampled within each task (with one column of per-run scores: whole runs are resampled, the interval
    of a method across its training seeds); NaN entries are skipped."""
    from rliable import library as rly

    scores = np.asarray(scores, dtype=float)

    def mean(sample):
        return np.array([np.nanmean(sample)]) if np.any(~np.isnan(sample)) else np.array([np.nan])

    with _fixed_bootstrap(seed):
        _, interval = rly.get_interval_estimates({"s": scores}, mean, reps=BOOTSTRAP_REPS,
                                                 confidence_interval_size=LEVEL)
    return {"mean": float(mean(scores)[0]), "low": float(interval["s"][0, 0]), "high": float(interval["s"][1, 0])}
