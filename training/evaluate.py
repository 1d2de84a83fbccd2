"""``ftmas evaluate --policy PATH_OR_NAME --scenario ID --seeds ...``: metrics of any policy, optional plots.

A policy is given as a baseline name (``observer-smc``, ``oracle``, ...), a trained model (a ``.zip``, an
exported ``policy.pt2``, or its run folder), or ``module:factory`` (a callable ``factory(scenario) ->
Policy``). A model file is unpickled and a module is imported and run with your rights: name only what you trust.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

import numpy as np

from ftmas_env import get_scenario
from ftmas_env.errors import OptionError, suggest
from ftmas_env.metrics import EPISODE_METRICS, format_metric
from ftmas_env.policy import rollout
from ftmas_env.seeding import HELD_OUT_SEEDS


def load_policy(spec: str, scenario):
    """A Policy for ``scenario`` from a baseline name, a model path, or ``module:factory``."""
    from baselines import POLICIES, make_policy

    if spec in POLICIES:
        return make_policy(spec, scenario)
    path = model_path(spec)
    if path is not None:
        from training.sb3_policy import SB3Policy, model_files

        if model_files(path)[0].suffix == ".pt2":
            from training.exported import ExportedPolicy

            return ExportedPolicy(path, scenario)
        return SB3Policy(path, scenario)
    if ":" in spec:
        module, _, attr = spec.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except ModuleNotFoundError as exc:
            raise OptionError(f"entry {spec!r}: module {exc.name!r} is not importable (is its folder on the "
                              "Python path, and is it spelled right?)") from None
        except AttributeError:
            raise OptionError(f"entry {spec!r}: module {module!r} has no attribute {attr!r}") from None
        if not callable(factory):
            raise OptionError(f"entry {spec!r}: {attr!r} is not callable; give a factory(scenario) -> Policy")
        return factory(get_scenario(scenario))
    raise OptionError(f"unknown policy {spec!r}{suggest(spec, POLICIES)}: use a baseline name "
                      f"({', '.join(sorted(POLICIES))}), a model .zip "
                      "or run folder, or module:factory")


def model_path(spec: str) -> Path | None:
    """``spec`` as the path of a trained model (a .zip, a .pt2 or a run folder; a shipped model's
    ``models/<name>`` is found in the installed project when no such folder is here), None for other
    policies."""
    from baselines import POLICIES
    from training.sb3_policy import shipped_model

    if spec in POLICIES:
        return None
    path = Path(spec)
    shipped = None if path.exists() else shipped_model(spec)
    if shipped is not None:
        return shipped
    return path if path.suffix in (".zip", ".pt2") or path.is_dir() else None


def other_scenario_note(spec: str, scenario: str) -> str | None:
    """What to tell of a model evaluated on another scenario (or overrides) than its config.json records."""
    from training.sb3_policy import model_config, trained_on

    path = model_path(spec)
    if path is None:
        return None
    config = model_config(path)
    if config.get("scenario") == scenario and not config.get("overrides"):
        return None
    return f"{spec} was trained on {trained_on(config)}, not on {scenario} (its config.json)"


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
    p.add_argument("--plot", help="folder for trajectory plots")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    args = p.parse_args(argv)
    sc = get_scenario(args.scenario)
    policy = load_policy(args.policy, sc)
    note = other_scenario_note(args.policy, args.scenario)
    if note:
        print(f"note: {note}", file=sys.stderr)
    every = max(1, sc.n_steps // 2000)
    res = rollout(sc, policy, seeds=args.seeds, record_every=every)
    rows = [dict(seed=s, **m) for s, m in zip(args.seeds, res.metrics)]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(f"{args.policy} on {sc.id}")
        print("seed   " + "  ".join(f"{k:>14s}" for k in EPISODE_METRICS))
        for r in rows:
            print(f"{r['seed']:<6d} " + "  ".join(f"{format_metric(r[k], '.4g'):>14s}" for k in EPISODE_METRICS))
    if args.plot:
        for path in plot_trajectories(res, Path(args.plot), args.policy):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
