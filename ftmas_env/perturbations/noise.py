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

    def sensing(self, engine, obs: np.ndarray) -> None:
        p, layout = self.params, engine.observer.layout
        sl, view = layout.slices, layout.unpack(obs)
        pinned = view["pinning_weight"] > 0  # (B, N, 1): the leader block is seen by pinned agents only
        targets = [("own", p.std_own, p.bias_own, None), ("leader", p.std_leader, p.bias_leader, pinned)]
        if "neighbor_output" in sl:  # real neighbour slots only
            real = np.repeat(view["neighbor_mask"] > 0, layout.shapes["neighbor_output"][1], axis=-1)
            targets.append(("neighbor_output", p.std_neighbor, p.bias_neighbor, real))
        for j, (name, std, bias, mask) in enumerate(targets):
            if std == 0.0 and bias == 0.0:
                continue
            width = sl[name].stop - sl[name].start
            noise = bias + std * engine.normal(self.stream * 8 + j, (engine.N, width)) if std \
                else np.full((engine.B, engine.N, width), bias)
            obs[..., sl[name]] += noise if mask is None else np.where(mask, noise, 0.0)
