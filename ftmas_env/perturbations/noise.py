"""``measurement_noise``: Gaussian noise and a constant bias on what an agent measures (sensing stage).

Params (units of the measured quantity; 0 = none):
  std_own, bias_own            the own measurement (x_i or y_i)
  std_neighbor, bias_neighbor  every real neighbour slot's output y_j (padding slots stay 0)
  std_leader, bias_leader      the leader's state or output, for pinned agents only
Each entry gets its own independent N(0, std^2) draw every step. The reward and the FTB termination use
the true error, not the measured one.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ftmas_env.perturbations.base import Perturbation, register_perturbation
from ftmas_env.validation import real_number


@dataclass(frozen=True)
class NoiseParams:
    std_own: float = 0.0
    std_neighbor: float = 0.0
    std_leader: float = 0.0
    bias_own: float = 0.0
    bias_neighbor: float = 0.0
    bias_leader: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = real_number(getattr(self, f.name), f"measurement_noise.{f.name}",
                                minimum=0.0 if f.name.startswith("std") else None)
            object.__setattr__(self, f.name, value)


@register_perturbation
class MeasurementNoise(Perturbation):
    __doc__ = __doc__
    kind = "measurement_noise"
    stage = "sensing"
    Params = NoiseParams

    def allocate(self, engine) -> None:
        """The noisy observation blocks with their std and bias, and where each is drawn from one draw."""
        p, sl = self.params, engine.observer.layout.slices
        self._blocks, width = [], 0
        for name, std, bias in (("own", p.std_own, p.bias_own), ("leader", p.std_leader, p.bias_leader),
                                ("neighbor_output", p.std_neighbor, p.bias_neighbor)):
            if name in sl and (std != 0.0 or bias != 0.0):
                size = sl[name].stop - sl[name].start
                self._blocks.append((name, sl[name], slice(width, width + size), std, bias))
                width += size
        self._width = width
        self._draw = any(std != 0.0 for *_, std, _ in self._blocks)

    def sensing(self, engine, obs: np.ndarray) -> None:
        if not self._blocks:
            return
        normal = engine.normal(self.stream, (engine.N, self._width)) if self._draw else None
        sl, shapes = engine.observer.layout.slices, engine.observer.layout.shapes
        for name, target, part, std, bias in self._blocks:
            noise = bias + std * normal[..., part] if std != 0.0 else np.full(obs[..., target].shape, bias)
            if name == "leader":  # unpinned followers see no leader: no noise there
                noise *= obs[..., sl["pinning_weight"]] > 0
            elif name == "neighbor_output":  # padding slots stay 0
                D, p = shapes["neighbor_output"]
                noise = (noise.reshape(*noise.shape[:2], D, p) * (obs[..., sl["neighbor_mask"], None] > 0)
                         ).reshape(noise.shape)
            obs[..., target] += noise
