"""``gust_event``: a step or a pulse of disturbance on some followers, from a random onset (dynamics stage).

Params:
  shape        "step" (from the onset to the end of the episode) or "pulse" (from the onset for duration_s)
  agents       the followers hit (indices 0 .. N - 1; default every follower)
  onset_s      the onset (s, >= 0): a number, or {"uniform": [low, high]} drawn per episode and follower
  duration_s   pulse: how long it lasts (s, > 0): a number, or {"uniform": [low, high]} per episode and follower
  amplitude    the event d_i (r components): one number for every component, a list of r numbers, or
               {"uniform": [low, high]} drawn per episode, follower and component
Follower i's disturbance input becomes F (w_i + d_i(t)), with d_i(t) = amplitude on the steps k with
onset_step <= k < end_step (onset_step the first step at or after the onset, to 1e-9 of a step; end_step =
onset_step + the duration's steps rounded up, both at most one step beyond the horizon; a step's end_step is beyond
the horizon) and 0 elsewhere: the event
switches on and off on the step grid, where it is held, so its effect over a step, Gamma_d d_i with
Gamma_d = int_0^dt e^{A s} ds F, is exact. The event is not part of w_i: it is not measured, not bounded by delta,
and no policy's model contains it. The step uses the nominal A, so it cannot be combined with ``model_mismatch``.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ftmas_env.engine.draws import register_draw
from ftmas_env.engine.perturbations.base import (
    Perturbation,
    drawn_spec,
    follower_indices,
    followers_of,
    register_perturbation,
)
from ftmas_env.errors import ScenarioError
from ftmas_env.linalg import discretize, rowwise_matmul
from ftmas_env.validation import real_number

SHAPES = ("step", "pulse")


def _seconds(field: str, positive: bool):
    return lambda v: real_number(v, f"gust_event.{field}", minimum=0.0, positive=positive)


@dataclass(frozen=True)
class GustEventParams:
    shape: str = "step"
    agents: tuple | None = None
    onset_s: object = 0.0
    duration_s: object = 1.0
    amplitude: object = 0.0

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise ScenarioError(f"gust_event.shape must be one of {SHAPES}, got {self.shape!r}")
        object.__setattr__(self, "agents", follower_indices(self.agents, "gust_event.agents"))
        object.__setattr__(self, "onset_s", drawn_spec(self.onset_s, "gust_event.onset_s",
                                                       _seconds("onset_s", False), "follower"))
        object.__setattr__(self, "duration_s", drawn_spec(self.duration_s, "gust_event.duration_s",
                                                          _seconds("duration_s", True), "follower"))
        object.__setattr__(self, "amplitude", drawn_spec(self.amplitude, "gust_event.amplitude",
                                                         lambda v: real_number(v, "gust_event.amplitude"), "component"))
        for field in ("onset_s", "duration_s"):
            if getattr(self, field)[0] == "given":
                raise ScenarioError(f"gust_event.{field} must be one number or {{\"uniform\": [low, high]}}, not a "
                                    "list")


@register_perturbation
class GustEvent(Perturbation):
    __doc__ = __doc__
    kind = "gust_event"
    stage = "dynamics"
    Params = GustEventParams
    needs_nominal_plant = True  # Gamma_d comes from the nominal A
    mode_field = "shape"
    mode_params = MappingProxyType({"duration_s": ("pulse",)})

    def __init__(self, params, scenario, stream: int, where: str):
        """The followers must exist, the amplitude list must have r entries, the onset must come before the
        horizon."""
        super().__init__(params, scenario, stream, where)
        a = scenario.agent
        self._agents = np.array(followers_of(params.agents, scenario.n_agents, where, "gust_event.agents"))
        if params.amplitude[0] == "given" and len(params.amplitude[1]) != a.r:
            raise ScenarioError(f"{where}: gust_event.amplitude lists {len(params.amplitude[1])} numbers for r = {a.r} "
                                "disturbance components: give one per component (or one number for all)")
        earliest = params.onset_s[1]
        if earliest >= scenario.horizon:
            raise ScenarioError(f"{where}: gust_event.onset_s = {earliest:g} s is not before the horizon "
                                f"({scenario.horizon:g} s): the event would never act")
        #: a step count beyond the horizon: an onset or an end there is never reached
        self._dt, self._r, self._never = scenario.dt, a.r, scenario.n_steps + 1
        #: the effect on x of a disturbance held over a step, (n, r)
        self.Gamma_d = discretize(a.A, a.F, scenario.dt)[1]

    @property
    def per_step(self) -> bool:
        """An event of zero amplitude does nothing."""
        spec = self.params.amplitude
        return any(spec[1:]) if spec[0] != "given" else any(spec[1])

    def allocate(self, ctx) -> None:
        M = len(self._agents)
        self.window = np.zeros((ctx.batch, M, 2), dtype=np.int64)  # each hit follower's [onset_step, end_step)
        self.effect = np.zeros((ctx.batch, M, ctx.x.shape[-1]))  # Gamma_d d_i of each hit follower (B, M, n)
        self.draw = (self._agents, self.window, self.effect)  # the draw (``ftmas_env.engine.draws``)
        register_draw(self.draw, _event_step)

    def reset(self, ctx) -> None:
        """The onsets, durations and amplitudes of the envs ``ctx.env_ids``: given, or drawn from the stream."""
        M, r, p = len(self._agents), self._r, self.params
        u = ctx.uniform(self.stream, (M, 2 + r))
        # in steps, as floats clipped beyond the horizon (self._never) before the cast: a draw of 1e17 s is never
        start = np.minimum(np.ceil(_value(p.onset_s, u[..., 0]) / self._dt - 1e-9), self._never)
        if p.shape == "pulse":
            end = np.minimum(start + np.ceil(_value(p.duration_s, u[..., 1]) / self._dt - 1e-9), self._never)
        else:
            end = np.full_like(start, self._never)
        self.window[ctx.env_ids] = np.stack([start, end], axis=-1).astype(np.int64)
        amplitude = _value(p.amplitude, u[..., 2:])
        self.effect[ctx.env_ids] = rowwise_matmul(amplitude, self.Gamma_d.T)



def _event_step(draw, b, step, step_hash, x):
    """The draw of env b: x_i += Gamma_d d_i for the hit followers whose event is on at this step (onset_step <= step
    < end_step, ``step`` the steps taken before this one)."""
    agents, window, effect = draw
    for h in range(agents.shape[0]):
        if window[b, h, 0] <= step < window[b, h, 1]:
            i = agents[h]
            for c in range(x.shape[1]):
                x[i, c] += effect[b, h, c]


def _value(spec: tuple, uniform: np.ndarray) -> np.ndarray:
    """A drawn_spec's values with the shape of ``uniform`` (uniform numbers in [0, 1) of the stream)."""
    if spec[0] == "uniform":
        return spec[1] + (spec[2] - spec[1]) * uniform
    return np.broadcast_to(np.asarray(spec[1], dtype=float), uniform.shape).copy()
