"""Open-loop checks of the shipped learned models: each model's actions on observations recorded from its
own closed-loop episode, written to MODEL_DIR/open_loop.npz.

A closed-loop episode amplifies the last-bit differences of torch's float32 kernels between CPUs far
beyond float32 precision, so a learned model's episode metrics differ from one CPU to another; its
actions on given observations agree to float32 precision. ``tests/test_shipped_models.py`` replays the
recorded observations and compares the actions.

A record holds the first steps of one episode per held-out seed, consecutive from the episode's start (a
residual model's base controller keeps state), as many as keep the file small: the float64 observations
(T, B, N, obs_dim) the policy received, the episode_start flags (T, B), the actions (T, B, N, m + k) it
returned, the seeds and the scenario with its overrides. open_loop.npz is not a file the model loads
(``training.sb3_policy.model_files``), so the leaderboard cache does not fingerprint it.

Run: ``python -m benchmarks.record_model_checks [MODEL_DIR ...]`` (default: every finished model folder
under models/, at any depth: one with a model (SB3's model.zip or an exported policy.pt2) and final_eval.json;
a run still training has no final_eval.json yet).
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from benchmarks.cache import PROJECT_ROOT
from ftmas_env.engine.observations import ObservationLayout
from ftmas_env.policy import rollout
from ftmas_env.seeding import HELD_OUT_SEEDS
from training.runs import EXPORTED_FILE, MODEL_FILE
from training.sb3_policy import SB3Policy, model_config

MODELS = PROJECT_ROOT / "models"
RECORD = "open_loop.npz"
SEEDS = tuple(HELD_OUT_SEEDS[:2])
MAX_STEPS = 200
OBS_BYTES = 256 * 1024  # at most this many bytes of observations per record


def model_folders(root: Path = MODELS) -> list[Path]:
    """Every folder under ``root``, at any depth, holding a model (model.zip or policy.pt2)."""
    return sorted({p.parent for name in (MODEL_FILE, EXPORTED_FILE) for p in Path(root).rglob(name)})


def finished_models(root: Path = MODELS) -> list[Path]:
    """Every model folder under ``root`` (``model_folders``) that holds final_eval.json."""
    return [folder for folder in model_folders(root) if (folder / "final_eval.json").is_file()]


def load_model(path: str | Path):
    """The model of ``path`` loaded afresh, on the scenario of its config: an ``SB3Policy``, or an ``ExportedPolicy``
    for a policy.pt2 (the unpickling warning muted: these are the project's own files)."""
    if (Path(path) / EXPORTED_FILE).is_file():
        from training.exported import ExportedPolicy

        return ExportedPolicy(path)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "loading .* unpickles it", UserWarning)
        return SB3Policy(path)


def network(policy):
    """The torch module of a loaded model whose parameters are its weights."""
    return policy.actor if hasattr(policy, "actor") else policy.model.policy


def action_scale(interface) -> np.ndarray:
    """(m + k,) how far one unit of the network's action in [-1, 1] moves each env action column (1 where a
    residual model's base sets the column alone)."""
    scale = np.ones(interface.m + interface.k)
    if interface.base is not None:
        scale[: interface.m] = interface.settings["residual_scale"]
    else:
        scale[interface.m:] = interface.settings["message_scale"]
    return scale


class _Recorder:
    """A policy that keeps what the wrapped policy received and returned at each step."""

    def __init__(self, policy):
        self.policy, self.steps = policy, []

    def reset(self, seeds) -> None:
        self.policy.reset(seeds)

    def act(self, obs, episode_start, state=None):
        actions = self.policy.act(obs, episode_start, state)
        self.steps.append((np.array(obs), np.array(episode_start), np.array(actions)))
        return actions


def n_steps(scenario, n_envs: int, max_steps: int = MAX_STEPS) -> int:
    """How many steps (decisions) a record of ``n_envs`` episodes holds: at most ``max_steps`` and ``OBS_BYTES``."""
    step_bytes = n_envs * scenario.n_agents * ObservationLayout(scenario).dim * np.dtype(np.float64).itemsize
    return max(1, min(max_steps, scenario.n_decisions, OBS_BYTES // step_bytes))


def record(path: str | Path, seeds=SEEDS, max_steps: int = MAX_STEPS) -> dict:
    """The open-loop record (the arrays of open_loop.npz) of the model in ``path``."""
    policy = load_model(path)
    recorder = _Recorder(policy)
    rollout(policy.scenario, recorder, list(seeds), n_steps=n_steps(policy.scenario, len(seeds), max_steps))
    obs, start, actions = (np.stack(a) for a in zip(*recorder.steps))
    config = model_config(path)
    return {"observations": obs, "episode_start": start, "actions": actions, "seeds": np.array(seeds),
            "scenario": np.array(config["scenario"]),
            "overrides": np.array(json.dumps(config.get("overrides", {}), sort_keys=True))}


def replay(policy, data) -> np.ndarray:
    """The actions (T, B, N, m + k) of ``policy``, reset with the recorded seeds, on the recorded steps."""
    policy.reset([int(s) for s in data["seeds"]])
    return np.stack([policy.act(obs, start) for obs, start in zip(data["observations"], data["episode_start"])])


def action_error(policy, data) -> float:
    """The largest difference between ``policy``'s actions on the recorded steps and the recorded ones, in
    units of the network's action in [-1, 1] (``action_scale``)."""
    return float(np.max(np.abs(replay(policy, data) - data["actions"]) / action_scale(policy.interface)))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.record_model_checks", description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="*", type=Path, help="model folders (default: every finished one under models/)")
    args = p.parse_args(argv)
    for folder in args.models or finished_models():
        data = record(folder)
        np.savez_compressed(folder / RECORD, **data)
        print(f"{folder / RECORD}: {data['observations'].shape[0]} steps of seeds {data['seeds'].tolist()}, "
              f"{(folder / RECORD).stat().st_size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
