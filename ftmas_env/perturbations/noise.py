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

from ftmas_env.compiled import kernel
from ftmas_env.perturbations.base import Perturbation, register_perturbation
from ftmas_env.seeding import entry_offsets, normals_at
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


@kernel
def _add_noise(obs, step_hashes, stream, columns, std, bias, gate, start, stop):
    """obs[b, i, columns[j]] += bias[j] + std[j] * normal, entry i * W + j of the stream (W = len(columns)),
    where gate[j] < 0 or obs[b, i, gate[j]] > 0, for start <= b < stop. Each env draws all its N W normals
    at once (``normals_at``), the gated-off ones too: an entry's number does not depend on the others."""
    W = columns.shape[0]
    N = obs.shape[1]
    offsets = entry_offsets(stream, N * W)
    hashes, normal = np.empty(N * W, dtype=np.uint64), np.empty(N * W)
    for b in range(start, stop):
        normals_at(step_hashes[b], offsets, hashes, normal)
        for i in range(N):
            for j in range(W):
                if gate[j] >= 0 and not obs[b, i, gate[j]] > 0:
                    continue
                obs[b, i, columns[j]] += bias[j] + std[j] * normal[i * W + j]


@register_perturbation
class MeasurementNoise(Perturbation):
    __doc__ = __doc__
    kind = "measurement_noise"
    stage = "sensing"
    Params = NoiseParams

    def allocate(self, engine) -> None:
        """Per noisy observation column: its std, its bias and the column that gates it (the leader block
        counts for pinned followers only, a neighbour slot's output for real slots only; -1: always)."""
        p, layout = self.params, engine.observer.layout
        sl = layout.slices
        columns, std, bias, gate = [], [], [], []
        for name, s, b in (("own", p.std_own, p.bias_own), ("leader", p.std_leader, p.bias_leader),
                           ("neighbor_output", p.std_neighbor, p.bias_neighbor)):
            if name not in sl or (s == 0.0 and b == 0.0):
                continue
            cols = np.arange(sl[name].start, sl[name].stop)
            if name == "own":
                gates = np.full(cols.size, -1)
            elif name == "leader":
                gates = np.full(cols.size, sl["pinning_weight"].start)
            else:
                D, width = layout.shapes["neighbor_output"]
                gates = np.repeat(sl["neighbor_mask"].start + np.arange(D), width)
            columns.append(cols)
            gate.append(gates)
            std.append(np.full(cols.size, s))
            bias.append(np.full(cols.size, b))
        self._columns, self._std, self._bias, self._gate = (
            np.concatenate(v) if v else np.zeros(0, dtype=dt)
            for v, dt in ((columns, np.intp), (std, float), (bias, float), (gate, np.intp)))

    def sensing(self, engine, obs: np.ndarray, envs: slice) -> None:
        if self._columns.size:
            _add_noise(obs, engine.step_hashes, self.stream, self._columns, self._std, self._bias, self._gate,
                       envs.start, envs.stop)
