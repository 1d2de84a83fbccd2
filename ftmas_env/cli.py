"""``ftmas`` command line: dispatches to the project's tools, importing each only when it is asked for."""

from __future__ import annotations

import argparse
import json
import sys


def _scenarios(args) -> int:
    from ftmas_env import get_scenario, list_scenarios

    for scenario_id in list_scenarios():
        sc = get_scenario(scenario_id)
        print(f"{scenario_id:22s} N={sc.n_agents:<4d} n={sc.agent.n} dt={sc.dt:g}s horizon={sc.horizon:g}s  "
              f"{sc.description.strip().splitlines()[0]}")
    return 0


def _show(args) -> int:
    from ftmas_env import get_scenario

    print(json.dumps(get_scenario(args.scenario).to_dict(), indent=1))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ftmas", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("scenarios", help="list the registered scenarios").set_defaults(func=_scenarios)
    show = sub.add_parser("show", help="print a scenario definition as JSON")
    show.add_argument("scenario")
    show.set_defaults(func=_show)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
