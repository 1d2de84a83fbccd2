"""``ftmas train ALGORITHM ...``: dispatch to the training script of an algorithm (PPO for now)."""

from __future__ import annotations

import sys

ALGORITHMS = {"ppo": "training.ppo"}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] not in ALGORITHMS:
        print(f"usage: ftmas train {{{','.join(ALGORITHMS)}}} ...   (ftmas train ppo --help)", file=sys.stderr)
        return 2
    import importlib

    return importlib.import_module(ALGORITHMS[argv[0]]).main(argv[1:])


if __name__ == "__main__":
    raise SystemExit(main())
