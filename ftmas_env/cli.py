"""``ftmas`` command line: dispatches to the project's tools, importing each only when it is asked for."""

from __future__ import annotations

import argparse
import json
import os
import sys


def _scenarios(args) -> int:
    from ftmas_env import get_scenario, list_scenarios

    for scenario_id in list_scenarios():
        sc = get_scenario(scenario_id)
        period = f" decision={sc.decision_dt:g}s" if sc.control_period > 1 else ""
        print(f"{scenario_id:22s} N={sc.n_agents:<4d} n={sc.agent.n} dt={sc.dt:g}s{period} horizon={sc.horizon:g}s  "
              f"{sc.description.strip().splitlines()[0]}")
    return 0


def _show(args) -> int:
    from ftmas_env import get_scenario

    print(json.dumps(get_scenario(args.scenario).to_dict(), indent=1))
    return 0


def _matrix(name: str, M) -> str:
    import numpy as np

    rows = np.atleast_2d(np.asarray(M, dtype=float))
    body = "\n".join("    [" + ", ".join(f"{v: .4f}" for v in row) + "]" for row in rows)
    return f"  {name} =\n{body}"


def _design(args) -> int:
    from ftmas_env import get_scenario
    from ftmas_env.design import design_for, printed_gain_report
    from ftmas_env.errors import DesignInfeasibleError

    sc = get_scenario(args.scenario)
    try:
        d = design_for(sc, d1=args.d1, eta=args.eta, theta_error_bound=args.theta_error_bound)
    except DesignInfeasibleError as exc:
        print(f"design of {sc.id} failed: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(d.to_json())
        return 0
    o, s = d.observer, d.sliding
    print(f"# Design of {sc.id} (verified by eigenvalues; solver {o.solver})")
    if not all(g.is_undirected for g in (sc.topology, *sc.communication_graphs)):
        print("\nA graph is directed: Theorem 1 and every certificate below assume an undirected graph (Assumption "
              "2, H symmetric) and do NOT cover it. The gains use the directed-graph reading, min Re lambda(H) and "
              "max |lambda(H)| in place of lambda_min(H) and lambda_max(H); they certify nothing here.")
    print(f"\nObserver, Theorem 1: LMI (12) with kappa = {o.kappa:g}: lambda_max = {o.lmi_max_eig:.3e} (< 0), "
          f"cond(P1) = {o.condition_number:.3g}")
    print(_matrix("P1", o.P1))
    print(_matrix("G = 1/2 P1^-1 C^T", o.G))
    print(f"\nSliding mode, Theorem 2 at alpha = {s.alpha:.4g} (solver {s.solver}); mu (T - T1) = {s.mu_term:.4g}")
    for name, value in s.lmi_max_eig.items():
        print(f"  {name:22s} {value: .3e}")
    print(f"  mu1 = {s.mu1:.4g}, mu2 = {s.mu2:.4g}")
    print(_matrix("P2", s.P2))
    print(_matrix("K = -B^T P2", s.K))
    print(_matrix("L = B^T P2^-1", s.L))
    print(f"\nFTB (c1 = {sc.ftb.c1:g}, delta = {sc.ftb.delta:g}, T = {sc.ftb.T:g} s, T1 = {d.T1_certificate:.3g} s):"
          f" smallest certified c2 = {s.c2:.4g}; the scenario's c2 = {d.c2_spec:g} is "
          f"{'certified' if d.c2_certified else 'NOT certified'} ((41) lambda_max = {d.c2_check_max_eig:.3g})")
    print(f"\nBounds (d1 = {d.d1:g}, eta = {d.eta:g}, ||theta~|| <= {d.theta_error_bound:g}, V1(0) <= {d.V1_0:.4g}):")
    print(f"  d1 condition (31):   d1 > {d.d1_required:.4g} (corrected)   d1 > {d.d1_required_printed:.4g} (printed)")
    print(f"  observer T1 (32):    {d.T1_bound:.4g} s (corrected)   {d.T1_bound_printed:.4g} s (printed)")
    print(f"  reaching time (Th3): {d.reaching_time_bound:.4g} s (corrected)   "
          f"{d.reaching_time_bound_printed:.4g} s (printed), for ||s_i(T1)|| <= {d.s_T1_bound:.3g}")
    if sc.id.startswith("paper") and sc.agent.n == 4:
        from ftmas_env.scenarios.paper import paper_data

        print("\nThe paper's printed gains (Sec. 4):")
        for name, value in printed_gain_report(sc.agent, paper_data()["paper_printed_gains"], sc.ftb.R).items():
            print(f"  {name:48s} {value}")
        print("  The printed P1 is not symmetric, so it is not an LMI solution; G matches it, not its symmetric part.")
    return 0


# Commands implemented in the layers above the core: ``ftmas NAME ARGS`` runs ``module.main(ARGS)``.
DELEGATED = {
    "reproduce": ("baselines.reproduce", "reproduce the paper's Section 4 with the observer + SMC baseline"),
    "train": ("training.train",
              "train a learned policy: ftmas train {ppo,sac,td3,ars,dagger,rllib,benchmarl} ... --out DIR"),
    "evaluate": ("training.evaluate", "metrics (and plots) of a trained model or any baseline"),
    "leaderboard": ("benchmarks.leaderboard", "policies x benchmark suite x seeds -> LEADERBOARD.md"),
    "sweep": ("benchmarks.sweep", "policies over a perturbation intensity grid -> SWEEP.md, plot"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ftmas", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("scenarios", help="list the registered scenarios").set_defaults(func=_scenarios)
    show = sub.add_parser("show", help="print a scenario definition as JSON")
    show.add_argument("scenario")
    show.set_defaults(func=_show)
    design = sub.add_parser("design", help="solve the LMIs of a scenario and print gains, margins and bounds")
    design.add_argument("scenario")
    design.add_argument("--d1", type=float, default=5.0, help="observer sign gain d1 (default 5)")
    design.add_argument("--eta", type=float, default=0.1, help="sliding-mode reaching margin eta (default 0.1)")
    design.add_argument("--theta-error-bound", type=float, default=2.0,
                        help="design-time bound on ||theta_i(T1) - theta0|| (default 2)")
    design.add_argument("--json", action="store_true", help="print the design as JSON")
    design.set_defaults(func=_design)
    for name, (_, text) in DELEGATED.items():
        sub.add_parser(name, help=f"{text} (ftmas {name} --help)", add_help=False)
    return parser


def _dispatch(argv: list[str]) -> int:
    if argv and argv[0] in DELEGATED:
        import importlib

        return importlib.import_module(DELEGATED[argv[0]][0]).main(argv[1:])
    args = build_parser().parse_args(argv)
    return args.func(args)


def main(argv: list[str] | None = None) -> int:
    """Run a command. A user error prints one line, ``ftmas: error: ...``, and exits 2; a closed pipe
    (``ftmas show paper-v0 | head``) ends quietly."""
    from ftmas_env.errors import FTMASError

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        return _dispatch(argv)
    except FTMASError as exc:
        print(f"ftmas: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away: send what is still buffered nowhere, as a shell tool does.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
