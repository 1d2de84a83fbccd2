"""``delay``: neighbour outputs and messages arrive late (channel stage).

Params:
  mode       "fixed" (every link ``steps`` late), "random_per_link" (each link's delay drawn once per
             episode, uniform in [min_steps, max_steps]) or "time_varying" (drawn per link and step)
  steps      delay of the fixed mode, in steps of dt (integer >= 0)
  min_steps, max_steps   range of the random modes (integers, 0 <= min <= max)
  leader     also delay the leader's information to pinned agents (by that agent's delay on its first link,
             or ``steps`` in the fixed mode)
A delay of d steps shows, at time t_k, what was sent at t_{k-d} (before the episode: its first value). Each
neighbour slot carries the age of its information in steps (``neighbor_age``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftmas_env.errors import ScenarioError
from ftmas_env.perturbations.base import Perturbation, register_perturbation
from ftmas_env.validation import integer

MAX_DELAY_STEPS = 10_000
MODES = ("fixed", "random_per_link", "time_varying")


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

    @property
    def max_delay(self) -> int:
        return self.params.steps if self.params.mode == "fixed" else self.params.max_steps

    def allocate(self, engine) -> None:
        self._per_link = np.zeros((engine.B, engine.N, engine.layout.D), dtype=np.int64)

    def reset(self, engine, env_ids) -> None:
        if self.params.mode == "random_per_link":
            self._per_link[env_ids] = self._draw(engine, env_ids)

    def _draw(self, engine, env_ids=None) -> np.ndarray:
        p = self.params
        u = engine.uniform(self.stream, (engine.N, engine.layout.D), env_ids)
        return p.min_steps + np.minimum((u * (p.max_steps - p.min_steps + 1)).astype(np.int64),
                                        p.max_steps - p.min_steps)

    def channel(self, engine, link) -> None:
        p = self.params
        if p.mode == "fixed":
            link.delay[...] = p.steps
        elif p.mode == "random_per_link":
            link.delay[...] = self._per_link
        else:
            link.delay[...] = self._draw(engine)
        if p.leader:
            link.leader_delay[...] = link.delay[..., 0] if p.mode != "fixed" else p.steps
