"""The BenchMARL networks of ``training.benchmarl_trainer``: BenchMARL's ``Mlp`` with stable-baselines3's choices.

BenchMARL's continuous actors read the loc and the scale of each action from one network's outputs (..., N, 2 A):
the scale is a function of the features, and the output layer has torch's default initialization, so an untrained
linear actor on normalized features already pushes its inputs to the bounds. ``ActorMlp`` offers, each on its own:

- ``free_scale``: the network has A outputs, the loc, and one free parameter per action (per follower without
  BenchMARL's ``share_policy_params``, which the trainer refuses) takes the place of the other A. BenchMARL's
  ``scale_mapping`` turns it into the scale, so ``biased_softplus_S`` starts every action at scale S whatever the
  features, and the gradient moves the scale of an action alone, as SB3's ``log_std`` (the ``exp`` mapping of such
  a parameter).
- ``output_gain``: the loc rows of the output layer initialized orthogonally with this gain and a zero bias (SB3's
  ``ortho_init`` of its action net: gain 0.01, so the untrained mean action is near 0); None keeps torch's default.

``CriticMlp`` is the critic initialized as SB3's value network (the trainer's ``critic_orthogonal``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from benchmarl.models.mlp import Mlp, MlpConfig
from tensordict import TensorDictBase
from torchrl.data import Unbounded


def orthogonal(layer, gain: float, rows: int | None = None) -> None:
    """Orthogonal weights with ``gain`` and zero biases for the first ``rows`` outputs (all if None) of one linear
    layer of a MultiAgentMLP's parameters (``layer["weight"]`` (..., out, in), one matrix per parameter set)."""
    rows = layer["weight"].shape[-2] if rows is None else rows
    with torch.no_grad():
        for weight in layer["weight"].reshape(-1, *layer["weight"].shape[-2:]):
            weight[:rows].copy_(torch.nn.init.orthogonal_(torch.empty_like(weight[:rows]), gain=gain))
        layer["bias"][..., :rows] = 0.0


class ActorMlp(Mlp):
    """``Mlp`` whose outputs (..., N, 2 A) are [loc (..., N, A), scale input (..., N, A)]; see the module."""

    def __init__(self, **kwargs):
        self.free_scale, output_gain = kwargs.pop("free_scale"), kwargs.pop("output_gain")
        output_spec = kwargs["output_spec"]
        out_key = list(output_spec.keys(True, True))[0]
        leaf = output_spec[out_key]
        self.action_dim = leaf.shape[-1] // 2
        if self.free_scale:
            loc_spec = output_spec.clone()
            loc_spec[out_key] = Unbounded(shape=(*leaf.shape[:-1], self.action_dim), device=leaf.device)
            kwargs["output_spec"] = loc_spec
        super().__init__(**kwargs)
        self.output_spec, self.output_leaf_spec = output_spec, leaf
        if self.free_scale:
            shape = (self.action_dim,) if self.share_params else (self.n_agents, self.action_dim)
            self.scale_parameter = torch.nn.Parameter(torch.zeros(shape, device=self.device))
        if output_gain is not None:
            self._initialize_loc(float(output_gain))

    def _initialize_loc(self, gain: float) -> None:
        layers = self.mlp.params  # the actor's input has the agent dimension: a MultiAgentMLP
        orthogonal(layers[max(layers.keys(), key=int)], gain, rows=self.action_dim)  # the output layer

    def _forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self.free_scale:
            return super()._forward(tensordict)
        loc = super()._forward(tensordict).get(self.out_key)
        tensordict.set(self.out_key, torch.cat([loc, self.scale_parameter.expand_as(loc)], dim=-1))
        return tensordict


@dataclass
class ActorMlpConfig(MlpConfig):
    """Dataclass config of an ``ActorMlp``: BenchMARL's ``MlpConfig`` fields, ``free_scale`` and ``output_gain``."""

    free_scale: bool = False
    output_gain: float | None = None

    @staticmethod
    def associated_class():
        return ActorMlp


class CriticMlp(Mlp):
    """``Mlp`` initialized as stable-baselines3's value network (``ortho_init``): every layer orthogonal with zero
    biases, gain sqrt(2) for the hidden layers and 1 for the output."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        layers = self.mlp.params  # a MultiAgentMLP: with no global state, a critic reads the followers' features
        keys = sorted(layers.keys(), key=int)
        for key in keys:
            orthogonal(layers[key], 1.0 if key == keys[-1] else 2.0 ** 0.5)


@dataclass
class CriticMlpConfig(MlpConfig):
    """Dataclass config of a ``CriticMlp``: BenchMARL's ``MlpConfig`` fields."""

    @staticmethod
    def associated_class():
        return CriticMlp
