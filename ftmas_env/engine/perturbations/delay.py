"""``delay``: neighbour outputs and messages arrive late (channel stage).

Params:
  mode       "fixed" (every link ``steps`` late), "random_per_link" (each link's delay drawn once per
             episode, uniform in [min_steps, max_steps]) or "time_varying" (drawn per link and step)
  steps      delay of the fixed mode, in steps of dt (integer >= 0)
  min_steps, max_steps   range of the random modes (integers, 0 <= min <= max)
  leader     also delay the leader's information to pinned agents (by that agent's delay on its first
             neighbour slot, or ``steps`` in the fixed mode; without any neighbour slot, by a delay drawn
             for the leader link alone)
A parameter of another mode (``steps`` in a random mode, ``min_steps`` or ``max_steps`` in the fixed one) is
an error unless steps = min_steps = max_steps. A delay of d steps shows, at time t_k, what was sent at
t_{k-d} (before the episode: its first value). Each neighbour slot carries the age of its information in
steps (``neighbor_age``).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ftmas_env.engine.compiled import inline, kernel
from ftmas_env.engine.draws import register_draw
from ftmas_env.engine.perturbations.base import Perturbation, register_perturbation
from ftmas_env.engine.streams import entry_offsets, uniform_at
from ftmas_env.errors import ScenarioError
from ftmas_env.validation import integer

MAX_DELAY_STEPS = 10_000
RANDOM_MODES = ("random_per_link", "time_varying")
MODES = ("fixed", *RANDOM_MODES)


@dataclass(frozen=True)
class DelayParams:
    mode: str = "fixed"
    steps: int = 0
    min_steps: int = 0
    max_steps: int = 0
    leader: bool = False

    def __post_init__(self):
        if self.mode not in MODES:
            raise ScenarioError(f"delay.mode must be one of {MODES}, got {self.mode!r}")
        for name in ("steps", "min_steps", "max_steps"):
            value = integer(getattr(self, name), f"delay.{name}", minimum=0)
            if value > MAX_DELAY_STEPS:
                raise ScenarioError(f"delay.{name} = {value} steps is longer than the history buffer allows "
                                    f"({MAX_DELAY_STEPS} steps): lower it or raise dt")
            object.__setattr__(self, name, value)
        if self.min_steps > self.max_steps:
            raise ScenarioError(f"delay.min_steps = {self.min_steps} > max_steps = {self.max_steps}: swap them")
        if not isinstance(self.leader, (bool, np.bool_)):
            raise ScenarioError(f"delay.leader must be true or false, got {self.leader!r}")


@register_perturbation
class Delay(Perturbation):
    __doc__ = __doc__
    kind = "delay"
    stage = "channel"
    order = 1
    Params = DelayParams
    uses_channel_state = True
    reads_state = False
    mode_field = "mode"
    mode_params = MappingProxyType({"steps": ("fixed",), "min_steps": RANDOM_MODES, "max_steps": RANDOM_MODES})

    @classmethod
    def agrees(cls, name: str, params) -> bool:
        """A fixed delay of ``steps`` and a random one in [min_steps, max_steps] agree when all three are equal."""
        return params.steps == params.min_steps == params.max_steps

    @property
    def per_step(self) -> bool:
        """Fixed and per-episode delays are set at reset; only time-varying ones are drawn every step."""
        return self.params.mode == "time_varying"

    @property
    def max_delay(self) -> int:
        return self.params.steps if self.params.mode == "fixed" else self.params.max_steps

    def reset(self, ctx) -> None:
        """The fixed and per-episode delays are set once per episode; time-varying ones every step."""
        p, link, env_ids = self.params, ctx.link, ctx.env_ids
        if p.mode == "fixed":
            link.delay[env_ids] = p.steps
            link.leader_delay[env_ids] = p.steps if p.leader else 0
        elif p.mode == "random_per_link":
            drawn, leader = link.delay[env_ids], link.leader_delay[env_ids]
            _draw_delays(ctx.step_hashes[env_ids], self.stream, p.min_steps, p.max_steps, p.leader, drawn, leader,
                         0, len(drawn))
            link.delay[env_ids], link.leader_delay[env_ids] = drawn, leader

    def allocate(self, ctx) -> None:
        """A time-varying delay is drawn at every step: its draw (``ftmas_env.engine.draws``)."""
        p = self.params
        if p.mode == "time_varying":
            self.draw = (int(self.stream), int(p.min_steps), int(p.max_steps), bool(p.leader))


@kernel
def _draw_delays(step_hashes, stream, low, high, leader, delay, leader_delay, start, stop):
    """delay[b, i, d] = low + floor(u (high - low + 1)) (at most high), u entry i * D + d of the stream;
    with ``leader``, leader_delay[b, i] = delay[b, i, 0], or with D = 0 drawn alike from entry i; for
    start <= b < stop."""
    _, N, D = delay.shape
    span = high - low
    offsets = entry_offsets(stream, N * max(D, 1))
    for b in range(start, stop):
        for i in range(N):
            for d in range(D):
                delay[b, i, d] = low + _below(uniform_at(step_hashes[b], offsets[i * D + d]), span)
            if leader:
                leader_delay[b, i] = delay[b, i, 0] if D else low + _below(uniform_at(step_hashes[b], offsets[i]),
                                                                            span)


@inline
def _below(u, span):
    """A uniform u in [0, 1) as an integer in 0 .. span (each with probability 1 / (span + 1))."""
    return min(np.int64(u * (span + 1)), span)


def _draw_time_varying(draw, step_hashes, link, start, stop):
    """The draw of a time-varying delay, ``(stream, min_steps, max_steps, leader)``: ``_draw_delays`` into the
    link."""
    stream, low, high, leader = draw
    _, delay, _, leader_delay, _ = link  # Link
    _draw_delays(step_hashes, stream, low, high, leader, delay, leader_delay, start, stop)


register_draw((0, 0, 0, False), _draw_time_varying)
