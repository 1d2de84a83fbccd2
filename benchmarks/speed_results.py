"""Shared by the speed scripts: where their results go."""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def write_results(name: str, results: dict) -> Path:
    """Write ``results`` to benchmarks/results/NAME.json and print them."""
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{name}.json"
    text = json.dumps(results, indent=2, default=str)
    path.write_text(text)
    print(text)
    return path
