"""The tables' statistics against closed forms and against rliable called directly."""

import math

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics as rly_metrics
from scipy.stats import trim_mean

from benchmarks import stats


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


@pytest.mark.parametrize("k, n", [(0, 5), (5, 5), (3, 5), (97, 100), (100, 100), (1, 50)])
def test_wilson_interval_is_the_closed_form(k, n):
    assert stats.wilson_interval(k, n) == pytest.approx(_wilson(k, n), abs=1e-12)


def test_five_of_five_cannot_tell_100_from_60_percent():
    low, high = stats.wilson_interval(5, 5)
    assert low < 0.57 and high == pytest.approx(1.0)
    assert math.isnan(stats.wilson_interval(0, 0)[0])


def test_column_statistics_are_rliables_and_skip_nan():
    rng = np.random.default_rng(1)
    scores = rng.normal(size=(37, 4))
    assert stats.column_means(scores) == pytest.approx(scores.mean(axis=0))
    iqm = stats.column_iqms(scores)
    for j in range(4):
        assert iqm[j] == pytest.approx(rly_metrics.aggregate_iqm(scores[:, j:j + 1]))
    holes = scores.copy()
    holes[:5, 1] = np.nan
    holes[:, 3] = np.nan
    assert stats.column_iqms(holes)[1] == pytest.approx(trim_mean(scores[5:, 1], 0.25))
    assert stats.column_means(holes)[1] == pytest.approx(scores[5:, 1].mean())
    assert np.isnan(stats.column_iqms(holes)[3]) and np.isnan(stats.column_means(holes)[3])
    never = np.array([[1.0], [2.0], [np.inf], [3.0]])  # one episode never settles: the IQM stays finite
    assert stats.column_iqms(never)[0] == pytest.approx(2.5) and np.isinf(stats.column_means(never)[0])


def test_interval_estimates_are_rliables_stratified_bootstrap():
    rng = np.random.default_rng(2)
    scores = rng.exponential(size=(100, 1))
    est = stats.interval_estimates(scores, seed=7)
    np.random.seed(7)  # noqa: NPY002 - rliable 1.2 draws from the global generator
    _, direct = rly.get_interval_estimates({"x": scores}, lambda s: np.array([np.mean(s), trim_mean(s, 0.25,
                                                                                                    axis=None)]),
                                           reps=stats.BOOTSTRAP_REPS)
    assert [est["mean_low"][0], est["mean_high"][0]] == pytest.approx(direct["x"][:, 0])
    assert [est["iqm_low"][0], est["iqm_high"][0]] == pytest.approx(direct["x"][:, 1])
    assert est["mean_low"][0] < scores.mean() < est["mean_high"][0]
    state = np.random.get_state()  # noqa: NPY002
    again = stats.interval_estimates(scores, seed=7)
    assert np.array_equal(again["mean_low"], est["mean_low"])  # the same digits every time
    assert np.array_equal(np.random.get_state()[1], state[1])  # noqa: NPY002 - the caller's generator is kept


def _row(seed, kept=True, tail=1.0, status="ok"):
    return {"seed": seed, "status": status, "ftb_satisfied": kept, "tail_rms": tail}


def test_beats_orders_by_the_bound_then_the_tail():
    assert stats.beats(_row(0, True, 5.0), _row(0, False, 0.1)) == 1.0
    assert stats.beats(_row(0, True, 0.1), _row(0, True, 0.2)) == 1.0
    assert stats.beats(_row(0, True, 0.3), _row(0, True, 0.2)) == 0.0
    assert stats.beats(_row(0, False), _row(0, False)) == 0.5
    assert stats.beats(_row(0, status="failed"), _row(0, True)) == 0.0


def test_paired_probabilities_use_common_seeds_only():
    a = [_row(s, tail=0.1) for s in range(10)] + [_row(99, tail=0.0)]
    b = [_row(s, tail=0.2 if s < 7 else 0.05) for s in range(10)] + [_row(98)]
    out = stats.paired_probabilities({"a": (a, b)})["a"]
    assert out["n"] == 10 and out["p"] == pytest.approx(0.7) and out["low"] <= 0.7 <= out["high"]
    assert math.isnan(stats.paired_probabilities({"x": (a[:1], [_row(5)])})["x"]["p"])


def test_across_runs_resamples_runs_within_each_episode():
    runs = np.array([[1, 1, 1, 1], [1, 0, 1, 1], [1, 1, 1, 1.0]])
    out = stats.across_runs(runs)
    assert out["mean"] == pytest.approx(11 / 12) and out["low"] <= out["mean"] <= out["high"] <= 1.0
    assert stats.across_runs(np.ones((3, 5)))["low"] == 1.0  # no spread: a point
