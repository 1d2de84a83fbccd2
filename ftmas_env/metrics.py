"""Episode metrics of tracking control, computed from full-resolution traces (one value per env).

With e_i = x_i - x_0, V = e^T (I (x) R) e and the step times t_k = k dt (k = 1 .. K), the per-episode
metrics are the keys of ``EPISODE_METRICS`` (the one list that tables, evaluation and training read):
"""

from __future__ import annotations

import math

import numpy as np

EPISODE_METRICS = {
    "return": "sum over steps and agents of the reward",
    "ftb_satisfied": "V(t) < c2 for every t <= T (and the episode was not terminated)",
    "max_ftb_ratio": "max over t <= T of V(t) / c2 (< 1 inside the bound; the env's infos give V / c2 per step "
                     "as ftb_ratio and 1 - V / c2 as ftb_margin)",
    "settling_time": "first t after which max_ij |e_ij| < SETTLING_EPS for good (inf: 'never')",
    "observer_settling_time": "the same for max_ij |x^_ij - x_0j|, where the policy reports an estimate x^",
    "tail_rms": "sqrt(mean over the last TAIL_FRACTION of the horizon of V / N)",
    "control_energy": "int ||u||^2 dt, summed over agents",
    "chattering": "total variation sum_k ||u(t_k) - u(t_{k-1})||_1, summed over agents",
    "episode_length": "number of steps taken",
}
__doc__ += "\n".join(f"  {name:24s}{text}" for name, text in EPISODE_METRICS.items())
#: The metrics that are averaged over episodes (``ftb_satisfied`` becomes the FTB success rate instead).
AVERAGED_METRICS = tuple(name for name in EPISODE_METRICS if name != "ftb_satisfied")

TAIL_FRACTION = 0.2
SETTLING_EPS = 0.1


def format_metric(x, fmt: str = ".3g") -> str:
    """A metric for a table: '-' for missing (None, NaN), 'never' for an infinite time, else ``fmt``."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "never"
    return format(x, fmt) if isinstance(x, float) else str(x)


def settling_time(times: np.ndarray, err: np.ndarray, eps: float = SETTLING_EPS) -> np.ndarray:
    """First time after which err < eps for the rest of the trace; inf if it ends above eps.

    times (K,), err (K, B) -> (B,). A trace that starts and stays below eps settles at times[0].
    """
    above = err >= eps
    K = len(times)
    any_above = above.any(axis=0)
    last = K - 1 - np.argmax(above[::-1], axis=0)
    out = np.where(any_above, times[np.minimum(last + 1, K - 1)], times[0])
    out = np.where(any_above & (last == K - 1), np.inf, out)
    return out


def time_sum(x: np.ndarray) -> np.ndarray:
    """Sum over time of a trace (K, B) -> (B,), NaN skipped, in an order that does not depend on B: each env's
    column is summed on its own (a reduction over axis 0 of a (K, B) array would add in another order for
    B = 1 than for B > 1, and change the last bits of an env's metrics with the batch it ran in)."""
    return np.nansum(np.ascontiguousarray(x.T), axis=-1)


def tail_rms(times: np.ndarray, V: np.ndarray, n_agents: int, horizon: float,
             fraction: float = TAIL_FRACTION) -> np.ndarray:
    """sqrt(mean of V / N over t >= (1 - fraction) horizon); NaN where the episode ended before."""
    tail = times >= (1.0 - fraction) * horizon - 1e-12
    Vt = V[tail]
    count = np.sum(np.isfinite(Vt), axis=0)
    total = time_sum(Vt)
    return np.where(count > 0, np.sqrt(total / np.maximum(count, 1) / n_agents), np.nan)


def episode_metrics(times: np.ndarray, err_inf: np.ndarray, V: np.ndarray, u: np.ndarray,
                    reward: np.ndarray, length: np.ndarray, terminated: np.ndarray, scenario,
                    est_err_inf: np.ndarray | None = None, V_peak: np.ndarray | None = None) -> list[dict]:
    """Metrics per env from traces: times (K,), err_inf (K,B), V (K,B), u (K,B,N,m), reward (K,B),
    length (B,) steps taken, terminated (B,) bool, at the decisions; V_peak (K,B): the largest V of each
    decision's engine steps (default V: one engine step a decision). Entries past an env's length must be NaN."""
    sc = scenario
    within_T = times <= sc.ftb.T + 1e-12
    peak = np.nanmax(np.where(within_T[:, None], V if V_peak is None else V_peak, np.nan), axis=0) / sc.ftb.c2
    du = np.abs(np.diff(np.nan_to_num(u), axis=0)).sum(axis=(2, 3))
    valid_du = np.arange(1, len(times))[:, None] < length[None, :]
    chatter = time_sum(np.where(valid_du, du, 0.0))
    energy = time_sum((u**2).sum(axis=(2, 3))) * sc.decision_dt
    returns = time_sum(reward)
    settle = settling_time(times, np.nan_to_num(err_inf, nan=np.inf))
    rms = tail_rms(times, V, sc.n_agents, sc.horizon)
    obs_settle = None if est_err_inf is None else settling_time(times, np.nan_to_num(est_err_inf, nan=np.inf))
    out = []
    for b in range(V.shape[1]):
        out.append({
            "return": float(returns[b]),
            "ftb_satisfied": bool(peak[b] < 1.0 and not terminated[b]),
            "max_ftb_ratio": float(peak[b]),
            "settling_time": float(settle[b]),
            "observer_settling_time": None if obs_settle is None else float(obs_settle[b]),
            "tail_rms": float(rms[b]),
            "control_energy": float(energy[b]),
            "chattering": float(chatter[b]),
            "episode_length": int(length[b]),
        })
    return out


def mean_metrics(episodes: list[dict]) -> dict:
    """FTB success rate and the mean of every averaged metric over ``episodes`` (missing values skipped)."""
    out = {"ftb_success_rate": float(np.mean([m["ftb_satisfied"] for m in episodes]))}
    for key in AVERAGED_METRICS:
        values = [m[key] for m in episodes if m.get(key) is not None]
        out[key] = float(np.mean(values)) if values else math.nan
    return out
