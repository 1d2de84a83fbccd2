"""Shared by the speed scripts: where their results go, and the ``--out`` option that names it.

A script writes NAME.json to the folder given with ``--out``; without it, to ``./benchmarks/results`` when run
from a checkout (the folder of the checked-in results is there), else to the current folder: never beside an
installed package. It says where it wrote.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ftmas_env.errors import OptionError

CHECKOUT_RESULTS = Path("benchmarks") / "results"


def options(doc: str, argv=None, parser: argparse.ArgumentParser | None = None) -> argparse.Namespace:
    """The command line of a speed script: ``parser``'s options (default: none, described by the first paragraph
    of ``doc``) and ``--out``."""
    parser = parser or argparse.ArgumentParser(description=" ".join(doc.split("\n\n")[0].split()))
    parser.add_argument("--out", type=Path, help=f"the folder for the results (default: ./{CHECKOUT_RESULTS} in a "
                                                 "checkout, else the current folder)")
    args = parser.parse_args(argv)
    try:
        results_dir(args.out)  # a file named by --out is refused before the measurements, not after them
    except OptionError as exc:
        parser.error(str(exc))
    return args


def results_dir(out: str | Path | None = None) -> Path:
    """``out`` if given, else ./benchmarks/results where it exists (a checkout), else the current folder."""
    if out is not None:
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise OptionError(f"--out {out} is a file: name a folder for the results")
        return out
    return CHECKOUT_RESULTS if CHECKOUT_RESULTS.is_dir() else Path(".")


def write_results(name: str, results: dict, out: str | Path | None = None) -> Path:
    """Write ``results`` to NAME.json in ``results_dir(out)`` (made if missing), print them and where they went."""
    folder = results_dir(out)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    text = json.dumps(results, indent=2, default=str)
    path.write_text(text)
    print(text)
    print(f"results written to {path.resolve()}")
    return path
