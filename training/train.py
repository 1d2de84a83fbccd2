"""``ftmas train ALGORITHM ...``: dispatch to the trainer of an algorithm.

ppo, sac, td3: reinforcement learning with stable-baselines3 (``training.rl``), from scratch or residual;
ars: random search of a linear policy from scratch (``training.ars``); dagger: imitation of the oracle
(``training.dagger``); rllib: multi-agent PPO with a centralized critic on Ray (``training.rllib``); benchmarl:
BenchMARL's MAPPO, IPPO or MASAC on TorchRL (``training.benchmarl_trainer``).
"""

from __future__ import annotations

import sys

EXTRAS = {"stable_baselines3": "rl", "torch": "rl", "tensorboard": "rl", "tqdm": "rl", "rich": "rl", "ray": "ray",
          "benchmarl": "marl", "torchrl": "marl", "tensordict": "marl"}
TRAINERS = {"ppo": "training.rl", "sac": "training.rl", "td3": "training.rl", "ars": "training.ars",
            "dagger": "training.dagger", "rllib": "training.rllib", "benchmarl": "training.benchmarl_trainer"}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] not in TRAINERS:
        print(f"usage: ftmas train {{{','.join(TRAINERS)}}} ...   (ftmas train ppo --help)", file=sys.stderr)
        return 2
    import importlib

    module = importlib.import_module(TRAINERS[argv[0]])
    try:
        if TRAINERS[argv[0]] == "training.rl":
            return module.main(argv[1:], algorithm=argv[0])
        return module.main(argv[1:])
    except ModuleNotFoundError as exc:  # the trainers check their config first, then import what they need
        extra = EXTRAS.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"ftmas train {argv[0]} needs {exc.name}, from the {extra} extra: pip install \"torch==2.13.0\" "
              f"\"ftmas-env[{extra}]\"", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
