"""Reproduce Section 4 of the paper with the observer + sliding-mode baseline.

``ftmas reproduce [--out DIR]`` (or ``python -m baselines.reproduce``) runs paper-v0,
paper-distributed-v0 and paper-matched-v0 and writes, per scenario, Figure 2 (x^_ij against x_0j) and
Figure 3 (x_ij against x_0j) as PNG files, and one comparison table (``reproduction.md`` and
``reproduction.json``) next to the paper's reported 0.32 s and 89.39 s.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from baselines.observer_smc import ObserverSMCPolicy
from ftmas_env import get_scenario
from ftmas_env.design import design_for, reaching_time_bound
from ftmas_env.metrics import SETTLING_EPS, TAIL_FRACTION, format_metric
from ftmas_env.policy import rollout
from ftmas_env.scenarios.paper import paper_data

SCENARIOS = ("paper-v0", "paper-distributed-v0", "paper-matched-v0")
PAPER_OBSERVER_S, PAPER_TRACKING_S = 0.32, 89.39

EXPLANATION = {
    "paper-v0": (
        "Every follower is pinned (D = I), so each sees x_0 and the observer converges in a fraction of a "
        "second, in line with the paper's 0.32 s. The tracking error does not fall below 0.1: the disturbance "
        "on x2 is unmatched (B[1] = 0, F[1] = 1.1), so (I - B (L B)^-1 L) F w stays in the sliding dynamics "
        "(38) and the x2 error settles near 1.1 / sqrt(5) = 0.49 whatever K, L, eta or d1 are. The paper's "
        "'< 0.1 after 89.39 s' cannot hold for the system as printed (docs/MODEL.md section 8.1); boundedness "
        "(FTB) is what holds."),
    "paper-distributed-v0": (
        "Only follower 1 sees the leader; the others learn x_0 through the distributed observer, which "
        "therefore settles somewhat later than with D = I. The tracking error has the same unmatched floor "
        "as paper-v0."),
    "paper-matched-v0": (
        "With F replaced by its matched part the sliding mode rejects the whole disturbance and the tracking "
        "error falls below 0.1 within seconds: the paper's qualitative claim holds for a matched disturbance."),
}


def run_scenario(scenario_id: str, seed: int, out: Path, horizon: float | None = None, **policy_kwargs) -> dict:
    """One episode, its two figures, and its row of the comparison table (``horizon`` shortens it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = get_scenario(scenario_id) if horizon is None else get_scenario(scenario_id, horizon=horizon)
    pol = ObserverSMCPolicy(sc, **policy_kwargs)
    res = rollout(sc, pol, seeds=[seed], record_every=10)
    m = res.metrics[0]
    t, x, x0, xh = res.times, res.x[:, 0], res.x0[:, 0], res.estimate[:, 0]
    n = sc.agent.n
    for fig_no, (values, label, horizon) in enumerate(((xh, r"\hat x", 3.0), (x, "x", sc.horizon)), start=2):
        fig, axes = plt.subplots(n, 1, figsize=(8, 2.0 * n), sharex=True)
        show = t <= horizon
        for j, ax in enumerate(axes):
            ax.plot(t[show], x0[show, j], "k--", lw=1.5, label=f"$x_{{0{j + 1}}}$")
            for i in range(sc.n_agents):
                ax.plot(t[show], values[show, i, j], lw=0.9, label=f"${label}_{{{i + 1}{j + 1}}}$")
            ax.set_ylabel(f"state {j + 1}")
            ax.legend(loc="upper right", fontsize=7, ncol=sc.n_agents + 1)
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(f"{scenario_id}: Figure {fig_no} ({'observer' if fig_no == 2 else 'tracking'}), seed {seed}")
        fig.tight_layout()
        fig.savefig(out / f"{scenario_id}_figure{fig_no}.png", dpi=90)
        plt.close(fig)
    tail = t >= (1 - TAIL_FRACTION) * sc.horizon
    tail_err = np.abs(x[tail] - x0[tail, None, :]).max(axis=(0, 1))
    d = design_for(sc, d1=pol.params["d1"], eta=pol.params["eta"],
                   theta_error_bound=pol.params["theta_error_bound"])
    s_T1 = pol.s_at_switch[0]
    reach_bound = reaching_time_bound(s_T1, sc.agent.B, pol.P2, pol.params["eta"])
    reach_bound_printed = reaching_time_bound(s_T1, sc.agent.B, pol.P2, pol.params["eta"], form="printed")
    reach_measured = float(np.max(pol.reach_times[0] - pol.switch_times[0]))
    return {
        "scenario": scenario_id, "seed": seed,
        "observer_settling_time_s": m["observer_settling_time"],
        "tracking_settling_time_s": m["settling_time"],
        "tail_max_abs_error_per_state": tail_err.tolist(),
        "tail_rms": m["tail_rms"],
        "switch_time_T1_measured_s": float(np.max(pol.switch_times[0])),
        "T1_bound_s": d.T1_bound, "T1_bound_printed_s": d.T1_bound_printed,
        "reaching_time_measured_s": reach_measured,
        "reaching_time_bound_s": reach_bound, "reaching_time_bound_printed_s": reach_bound_printed,
        "ftb_satisfied": m["ftb_satisfied"], "max_ftb_ratio": m["max_ftb_ratio"],
        "paper_observer_s": PAPER_OBSERVER_S, "paper_tracking_s": PAPER_TRACKING_S,
        "explanation": EXPLANATION.get(scenario_id, ""),
    }


def markdown(rows: list[dict]) -> str:
    lines = [
        "# Reproduction of Section 4 (observer + sliding-mode baseline)", "",
        f"Settling times to {SETTLING_EPS} in the max-norm over agents and states, as in the paper; tail = the "
        f"last {int(TAIL_FRACTION * 100)} % of the horizon. Bounds are the corrected forms of docs/MODEL.md "
        "(printed forms in brackets).", "",
        "| scenario | observer settle [s] (paper 0.32) | tracking settle [s] (paper 89.39) "
        "| tail max abs error per state | T1 measured / bound [s] | reaching measured / bound [s] | FTB |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        tail = ", ".join(f"{v:.3f}" for v in r["tail_max_abs_error_per_state"])
        lines.append(
            f"| {r['scenario']} | {format_metric(r['observer_settling_time_s'])} "
            f"| {format_metric(r['tracking_settling_time_s'])} "
            f"| {tail} | {format_metric(r['switch_time_T1_measured_s'])} / {format_metric(r['T1_bound_s'])} "
            f"({format_metric(r['T1_bound_printed_s'])}) | {format_metric(r['reaching_time_measured_s'])} / "
            f"{format_metric(r['reaching_time_bound_s'])} ({format_metric(r['reaching_time_bound_printed_s'])}) "
            f"| {'holds' if r['ftb_satisfied'] else 'violated'} (max V/c2 = {format_metric(r['max_ftb_ratio'])}) |")
    lines += ["", "## Why the numbers differ from the paper", ""]
    lines += [f"- **{r['scenario']}**: {r['explanation']}" for r in rows]
    lines += ["", "The paper does not give theta0, d1, eta, the initial conditions or the FTB constants; the values "
              "used here are the documented defaults of the scenarios and of ObserverSMCPolicy "
              f"(theta0 = {paper_data()['theta0']}, d1 = 5, eta = 0.1, xi = 3, tau = 1).", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ftmas reproduce", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reproduction", help="output folder (default ./reproduction)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--horizon", type=float, help="a shorter horizon in s, for a quick look (default: 100 s)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for sid in args.scenarios:
        print(f"running {sid} ...", flush=True)
        rows.append(run_scenario(sid, args.seed, out, args.horizon))
    (out / "reproduction.json").write_text(json.dumps(rows, indent=2))
    (out / "reproduction.md").write_text(markdown(rows))
    print(markdown(rows))
    print(f"figures and tables written to {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
