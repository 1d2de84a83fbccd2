"""``actuator_fault``: the actuators of some followers fail from an onset time (action stage).

Params:
  mode      "loss_of_effectiveness" (applied u_i = rho_i u_i), "bias" (u_i + b_i, saturated again to the
            actuator's limit) or "stuck" (u_i = s_i whatever the policy asks)
  agents    the faulty followers (indices 0 .. N - 1; default every follower)
  onset_s   the time from which the fault acts (s, >= 0, at most the horizon): every step k with
            k dt >= onset_s (to 1e-9 of a step)
  rho       loss_of_effectiveness: each faulty actuator's effectiveness, in (0, 1] (default 1: none)
  bias      bias: each faulty actuator's bias, in units of u_max (finite; default 0)
  stuck_at  stuck: each faulty actuator's stuck input, in units of u_max, in [-1, 1] (default 0)
Each of rho, bias and stuck_at is a number (every faulty follower alike), a list with one number per faulty
follower (in the order of ``agents``), or ``{"uniform": [low, high]}``: drawn per episode and faulty follower
from the episode's stream. The fault acts on the saturated input u_i / u_max, on every one of its m entries;
the policies are not told. The reward's effort term and the info's ``control`` are the applied input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ftmas_env.engine.compiled import kernel
from ftmas_env.engine.perturbations.base import (
    Perturbation,
    drawn_spec,
    follower_indices,
    followers_of,
    register_perturbation,
)
from ftmas_env.errors import ScenarioError
from ftmas_env.validation import real_number

MODES = ("loss_of_effectiveness", "bias", "stuck")
#: the parameter that gives each mode's magnitude, and the interval it must lie in (closed, but rho > 0)
MAGNITUDE = {"loss_of_effectiveness": "rho", "bias": "bias", "stuck": "stuck_at"}
DOMAIN = {"rho": (0.0, 1.0), "bias": (-math.inf, math.inf), "stuck_at": (-1.0, 1.0)}


def _number(value, field: str) -> float:
    """One magnitude, finite and in the field's DOMAIN (rho > 0)."""
    low, high = DOMAIN[field]
    x = real_number(value, f"actuator_fault.{field}")
    if not (low <= x <= high) or (field == "rho" and x <= 0.0):
        where = "(0, 1]" if field == "rho" else f"[{low:g}, {high:g}]"
        raise ScenarioError(f"actuator_fault.{field} = {x:g} must lie in {where}")
    return x


def magnitude_spec(value, field: str) -> tuple:
    """A magnitude spec as ("same", x), ("given", (x, ...)) or ("uniform", low, high), checked."""
    return drawn_spec(value, f"actuator_fault.{field}", lambda v: _number(v, field), "faulty follower")


@dataclass(frozen=True)
class FaultParams:
    mode: str = "loss_of_effectiveness"
    agents: tuple | None = None
    onset_s: float = 0.0
    rho: object = 1.0
    bias: object = 0.0
    stuck_at: object = 0.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise ScenarioError(f"actuator_fault.mode must be one of {MODES}, got {self.mode!r}")
        object.__setattr__(self, "agents", follower_indices(self.agents, "actuator_fault.agents"))
        object.__setattr__(self, "onset_s", real_number(self.onset_s, "actuator_fault.onset_s", minimum=0.0))
        field = MAGNITUDE[self.mode]
        object.__setattr__(self, field, magnitude_spec(getattr(self, field), field))


@register_perturbation
class ActuatorFault(Perturbation):
    __doc__ = __doc__
    kind = "actuator_fault"
    stage = "action"
    Params = FaultParams
    mode_field = "mode"
    mode_params = MappingProxyType({field: (mode,) for mode, field in MAGNITUDE.items()})

    def __init__(self, params, scenario, stream: int, where: str):
        """The faulty followers must exist, a list of magnitudes must have one per faulty follower, and the
        onset must come before the horizon."""
        super().__init__(params, scenario, stream, where)
        N = scenario.n_agents
        agents = followers_of(params.agents, N, where, "actuator_fault.agents")
        field = MAGNITUDE[params.mode]
        spec = getattr(params, field)
        if spec[0] == "given" and len(spec[1]) != len(agents):
            raise ScenarioError(f"{where}: actuator_fault.{field} lists {len(spec[1])} numbers for {len(agents)} "
                                "faulty followers: give one per follower of agents (or one number for all)")
        if params.onset_s > scenario.horizon:
            raise ScenarioError(f"{where}: actuator_fault.onset_s = {params.onset_s:g} s is after the horizon "
                                f"({scenario.horizon:g} s): the fault would never act")
        self._agents = np.array(agents, dtype=np.int64)
        self._onset_step = int(math.ceil(params.onset_s / scenario.dt - 1e-9))
        self._mode = MODES.index(params.mode)
        self._spec = spec

    def allocate(self, ctx) -> None:
        self.magnitude = np.zeros((ctx.batch, len(self._agents)))  # each faulty follower's rho, bias or s

    def reset(self, ctx) -> None:
        """The magnitudes of the envs ``ctx.env_ids``: given, or drawn from the episode's stream."""
        spec, ids = self._spec, ctx.env_ids
        if spec[0] == "uniform":
            low, high = spec[1], spec[2]
            self.magnitude[ids] = low + (high - low) * ctx.uniform(self.stream, (len(self._agents),))
        else:
            self.magnitude[ids] = spec[1]

    def action(self, ctx) -> None:
        _apply_fault(ctx.u, ctx.link.step, self._onset_step, self._agents, self.magnitude, self._mode)


@kernel
def _apply_fault(u, steps, onset_step, agents, magnitude, mode):
    """For every env b whose step steps[b] (the steps taken before this one) is at least ``onset_step``, the
    inputs u[b, agents[j]] (B, N, m) become rho u (mode 0), clip(u + bias, -1, 1) (mode 1) or s (mode 2), with
    magnitude[b, j] the rho, bias or s."""
    B, _, m = u.shape
    for b in range(B):
        if steps[b] < onset_step:
            continue
        for j in range(agents.shape[0]):
            i, x = agents[j], magnitude[b, j]
            for c in range(m):
                if mode == 0:
                    u[b, i, c] = x * u[b, i, c]
                elif mode == 1:
                    v = u[b, i, c] + x
                    u[b, i, c] = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
                else:
                    u[b, i, c] = x
