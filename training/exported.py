"""An exported actor (``torch.export`` program ``policy.pt2``: features -> action) as a Policy, without its
trainer.

The run folder's ``config.json`` gives the scenario and the ``PolicyInterface`` settings; the actor maps
the interface's features (B * N, F) to network actions (B * N, A) in [-1, 1]. Loading it runs the saved
graph: load only files you trust.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ftmas_env.errors import OptionError
from training.sb3_policy import layout_mismatch, load_run


class ExportedPolicy:
    """Policy protocol over ``OUT/policy.pt2``; ``scenario`` defaults to the one recorded at training."""

    def __init__(self, path: str | Path, scenario=None):
        import torch

        model, _, config, self.interface = load_run(path, scenario)
        try:
            self.actor = torch.export.load(str(model)).module()
        except Exception as exc:  # a foreign or broken file: torch raises many kinds
            raise OptionError(f"{model} is not an exported actor (torch.export): "
                              f"{' '.join(str(exc).split())[:200]}") from None
        with torch.no_grad():
            try:
                out = self.actor(torch.zeros(2, self.interface.feature_dim))
            except Exception:  # a program traced for other shapes refuses them
                out = None
        if out is None or tuple(out.shape) != (2, self.interface.action_dim):
            raise layout_mismatch(model, f"does not map its interface's ({self.interface.feature_dim},) features "
                                  f"to ({self.interface.action_dim},) actions", self.interface, config)

    @property
    def scenario(self):
        return self.interface.scenario

    def reset(self, seeds) -> None:
        self.interface.reset(seeds)

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        import torch

        B, N = obs.shape[:2]
        feats = torch.as_tensor(self.interface.features(obs).reshape(B * N, -1))
        with torch.no_grad():
            net = self.actor(feats).numpy().astype(np.float64).reshape(B, N, -1)
        return self.interface.env_actions(net, obs, episode_start, state)


def save_actor(actor, feature_dim: int, path) -> None:
    """Save ``actor`` (a torch module: features (B, F) -> network actions (B, A), any B) as the ``torch.export``
    program that ``ExportedPolicy`` loads, without the stack traces torch records in its nodes."""
    import torch

    example = torch.zeros(2, feature_dim)
    program = torch.export.export(actor.eval(), (example,),
                                  dynamic_shapes={"features": {0: torch.export.Dim("batch")}})
    for node in program.graph_module.graph.nodes:  # torch's stack traces name this machine's files by absolute path
        node.meta.pop("stack_trace", None)
    torch.export.save(program, str(path))
