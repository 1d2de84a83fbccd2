"""``exosystem_mismatch``: the followers' disturbances come from another exosystem than the nominal one (a change of
the true plant, made when an engine is built; no step hook).

Params:
  mode             "frequency": the true exosystem is w' = frequency_scale * Phi w (every frequency of the nominal
                   exosystem scaled: 1.1 is 10 % faster); "matrix": the true w' = Phi_true w
  frequency_scale  > 0 (mode "frequency"; default 1: the nominal exosystem)
  Phi              the true exosystem matrix, r x r (mode "matrix"); no eigenvalue with a positive real part (a
                   growing disturbance leaves every FTB bound on w)
The true w_i(t) = e^{Phi_true t} w_i(0) enters through F as before and is discretized exactly with the rest of the
plant. Every policy keeps the nominal model ``scenario.agent`` (the observer + SMC's design, the oracle, the
training interface). With w_i measured (``info.measure_disturbance``) the observer + SMC cancels the measured
disturbance through (L B)^-1 L F w_i, so it does not use Phi; a policy that predicts w_i from Phi does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ftmas_env.engine.perturbations.base import Perturbation, plain, register_perturbation
from ftmas_env.errors import ScenarioError
from ftmas_env.validation import real_matrix, real_number

MODES = ("frequency", "matrix")
#: the largest real part an eigenvalue of the true Phi may have (relative to its norm): a neutral mode's rounding
GROWTH_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ExosystemParams:
    mode: str = "frequency"
    frequency_scale: float = 1.0
    Phi: tuple = ()

    def __post_init__(self):
        if self.mode not in MODES:
            raise ScenarioError(f"exosystem_mismatch.mode must be one of {MODES}, got {self.mode!r}")
        object.__setattr__(self, "frequency_scale", real_number(self.frequency_scale,
                                                                "exosystem_mismatch.frequency_scale", positive=True))


@register_perturbation
class ExosystemMismatch(Perturbation):
    __doc__ = __doc__
    kind = "exosystem_mismatch"
    stage = "dynamics"
    Params = ExosystemParams
    mode_field = "mode"
    mode_params = MappingProxyType({"frequency_scale": ("frequency",), "Phi": ("matrix",)})

    def __init__(self, params, scenario, stream: int, where: str):
        """The true Phi: r x r real, with no growing mode."""
        super().__init__(params, scenario, stream, where)
        nominal = scenario.agent.Phi
        if params.mode == "frequency":
            true = params.frequency_scale * nominal
        elif not params.Phi:
            raise ScenarioError(f"{where}: mode 'matrix' needs Phi, the true exosystem matrix (r x r = "
                                f"{nominal.shape[0]} x {nominal.shape[1]})")
        else:
            true = real_matrix(params.Phi, nominal.shape[0])
            if true is None:
                raise ScenarioError(f"{where}.params.Phi must be an r x r = {nominal.shape[0]} x {nominal.shape[1]} "
                                    f"matrix of real numbers (the scenario's r), got {plain(params.Phi)!r}")
        growth = np.linalg.eigvals(true).real.max() if true.size else 0.0
        if growth > GROWTH_TOLERANCE * max(1.0, np.linalg.norm(true)):
            raise ScenarioError(f"{where}: the true exosystem has an eigenvalue with real part {growth:.3g} > 0: its "
                                "disturbance grows without bound, beyond every FTB bound delta on w; give a Phi whose "
                                "eigenvalues have real parts <= 0")
        #: the exosystem matrix the engine simulates (r, r)
        self.true_Phi = true

    @property
    def per_step(self) -> bool:
        """Nothing to do at a step: the change is in the plant the engine discretizes (``plant``)."""
        return False

    def plant(self, agent):
        return dataclasses.replace(agent, Phi=self.true_Phi)
