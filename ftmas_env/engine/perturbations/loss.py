"""``packet_loss``: neighbour links drop packets (channel stage); the receiver keeps the last delivered value.

Params:
  model          "bernoulli" (each link and step lost with probability ``p``) or "gilbert_elliott" (a
                 two-state Markov chain per link: good -> bad with p_good_to_bad, bad -> good with
                 p_bad_to_good each step; a packet is lost with probability loss_good in the good state and
                 loss_bad in the bad state; links start in the good state)
  p, p_good_to_bad, p_bad_to_good, loss_good, loss_bad   probabilities in [0, 1] (p of the bernoulli model,
                 the others of gilbert_elliott: a parameter of the other model is an error)
Each neighbour slot carries a delivered flag (``neighbor_delivered``) and the age of the value it holds.
The mean burst length of the bad state is 1 / p_bad_to_good steps.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import MappingProxyType

import numpy as np

from ftmas_env.engine.compiled import kernel
from ftmas_env.engine.draws import register_draw
from ftmas_env.engine.perturbations.base import Perturbation, register_perturbation
from ftmas_env.engine.streams import entry_offsets, uniform_at
from ftmas_env.errors import ScenarioError
from ftmas_env.validation import real_number

MODELS = ("bernoulli", "gilbert_elliott")
GE_PARAMS = ("p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad")


@dataclass(frozen=True)
class LossParams:
    model: str = "bernoulli"
    p: float = 0.0
    p_good_to_bad: float = 0.0
    p_bad_to_good: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self):
        if self.model not in MODELS:
            raise ScenarioError(f"packet_loss.model must be one of {MODELS}, got {self.model!r}")
        for f in fields(self):
            if f.name == "model":
                continue
            value = real_number(getattr(self, f.name), f"packet_loss.{f.name}", minimum=0.0)
            if value > 1.0:
                raise ScenarioError(f"packet_loss.{f.name} = {value} is a probability: give a number in [0, 1]")
            object.__setattr__(self, f.name, value)


@register_perturbation
class PacketLoss(Perturbation):
    __doc__ = __doc__
    kind = "packet_loss"
    stage = "channel"
    order = 2
    Params = LossParams
    uses_channel_state = True
    reads_state = False
    mode_field = "model"
    mode_params = MappingProxyType({"p": ("bernoulli",), **{name: ("gilbert_elliott",) for name in GE_PARAMS}})

    def allocate(self, ctx) -> None:
        """The Gilbert-Elliott states of the links, and the draw of the model (``ftmas_env.engine.draws``)."""
        p = self.params
        self.bad = np.zeros((ctx.batch, ctx.agents, ctx.layout.D), dtype=bool)
        if p.model == "bernoulli":
            self.draw = (int(self.stream), float(p.p))
        else:
            chain = tuple(float(getattr(p, name)) for name in GE_PARAMS)  # as _gilbert_elliott reads it
            self.draw = (int(self.stream), chain, self.bad)

    def reset(self, ctx) -> None:
        self.bad[ctx.env_ids] = False


@kernel
def _bernoulli(step_hashes, stream, p, delivered, start, stop):
    """delivered[b, i, d] = u >= p, u entry i * D + d of the stream, for start <= b < stop."""
    _, N, D = delivered.shape
    offsets = entry_offsets(stream, N * D)
    for b in range(start, stop):
        for i in range(N):
            for d in range(D):
                delivered[b, i, d] = uniform_at(step_hashes[b], offsets[i * D + d]) >= p


@kernel
def _gilbert_elliott(step_hashes, stream, chain, bad, delivered, start, stop):
    """Each link's chain moves first (entry N D + i D + d of the stream decides), then its packet is lost
    with the loss probability of the new state (entry i D + d); for start <= b < stop. ``chain`` is
    (p_good_to_bad, p_bad_to_good, loss_good, loss_bad)."""
    p_good_to_bad, p_bad_to_good, loss_good, loss_bad = chain
    _, N, D = delivered.shape
    offsets = entry_offsets(stream, 2 * N * D)
    for b in range(start, stop):
        for i in range(N):
            for d in range(D):
                e = i * D + d
                flip = uniform_at(step_hashes[b], offsets[N * D + e])
                bad[b, i, d] = flip >= p_bad_to_good if bad[b, i, d] else flip < p_good_to_bad
                loss = loss_bad if bad[b, i, d] else loss_good
                delivered[b, i, d] = uniform_at(step_hashes[b], offsets[e]) >= loss


def _draw_bernoulli(draw, step_hashes, link, start, stop):
    """The draw of the Bernoulli model, ``(stream, p)``."""
    stream, p = draw
    _, _, delivered, _, _ = link  # Link
    _bernoulli(step_hashes, stream, p, delivered, start, stop)


def _draw_gilbert_elliott(draw, step_hashes, link, start, stop):
    """The draw of the Gilbert-Elliott model, ``(stream, chain, bad)``."""
    stream, chain, bad = draw
    _, _, delivered, _, _ = link  # Link
    _gilbert_elliott(step_hashes, stream, chain, bad, delivered, start, stop)


register_draw((0, 0.0), _draw_bernoulli)
register_draw((0, (0.0, 0.0, 0.0, 0.0), np.zeros((1, 1, 1), dtype=bool)), _draw_gilbert_elliott)
