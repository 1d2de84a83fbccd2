"""Learning curves of several runs in one figure: FTB success rate and tail RMS on the held-out seeds.

``python -m training.curves --out docs/learning/chain3-v0.png --title chain3-v0 ARS=runs/ars/eval.csv
PPO=runs/ppo/eval.csv`` (each curve LABEL=PATH of a run's ``eval.csv``; agent-steps on a log axis, the
untrained start at ``START``).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from ftmas_env.errors import OptionError

START = 10**4  # where the untrained start (0 agent-steps) is drawn on the log axis


def read_curve(path: str | Path) -> tuple[list[int], list[float], list[float]]:
    """(agent-steps, FTB success rate, tail RMS) of an ``eval.csv``."""
    try:
        rows = list(csv.DictReader(Path(path).open()))
    except OSError as exc:
        raise OptionError(f"{path}: cannot be read ({exc.strerror})") from None
    if not rows or not {"timesteps", "ftb_success_rate", "tail_rms"} <= set(rows[0]):
        raise OptionError(f"{path} is not a run's eval.csv (timesteps, ftb_success_rate, tail_rms, ...)")
    return ([max(int(r["timesteps"]), START) for r in rows], [float(r["ftb_success_rate"]) for r in rows],
            [float(r["tail_rms"]) for r in rows])


def plot_curves(curves: dict[str, str | Path], out: str | Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for label, path in curves.items():
        steps, rate, rms = read_curve(path)
        top.plot(steps, rate, "o-", ms=3, label=label)
        bottom.plot(steps, [v if math.isfinite(v) else float("nan") for v in rms], "o-", ms=3, label=label)
    top.set_ylabel("FTB success rate")
    top.set_ylim(-0.05, 1.05)
    bottom.set_ylabel("tail RMS")
    bottom.set_yscale("log")
    bottom.set_xscale("log")
    bottom.set_xlabel(f"agent-steps of experience (the untrained start drawn at {START:.0e})")
    top.set_title(title)
    top.legend(fontsize=7, loc="best")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.curves", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--title", default="")
    p.add_argument("curves", nargs="+", help="LABEL=PATH of an eval.csv (the last = splits)")
    args = p.parse_args(argv)
    curves = {}
    for item in args.curves:
        label, sep, path = item.rpartition("=")
        if not sep:
            raise OptionError(f"curve {item!r}: give LABEL=PATH")
        curves[label] = path
    print(plot_curves(curves, args.out, args.title))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
