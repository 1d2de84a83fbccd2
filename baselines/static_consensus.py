"""Classical observer-based tracking with a static coupling gain (the comparison point of the paper).

The distributed observer with a fixed gain and no sign term, and a continuous feedback:

  x^_i' = A x^_i + B Gamma0^T theta_i - c G C eps_i,   theta_i' = -tau Gamma0 B^T P1 eps_i
  u_i   = Gamma0^T theta_i + K (x_i - x^_i)

Its stability needs c lambda_min(H) >= kappa (kappa the output weight of LMI (12)): c must be chosen
from the *global* spectrum of H = L + D, which is exactly what the paper's adaptive law m_i avoids.
It is ObserverSMCPolicy with m_i fixed at c (xi = 0), d1 = 0 and the sliding-mode switch never taken.
Under perturbations it assumes what ObserverSMCPolicy assumes (the last delivered message is current),
and its c comes from the spectrum of the scenario's ``topology``, not of the graph in force at a step.
"""

from __future__ import annotations

import math

from baselines.observer_smc import ObserverSMCPolicy
from ftmas_env import get_scenario
from ftmas_env.design import design_for
from ftmas_env.errors import OptionError


class StaticConsensusPolicy(ObserverSMCPolicy):
    """``coupling`` c; by default c = margin * kappa / lambda_min(H) (margin >= 1 is safe)."""

    def __init__(self, scenario, coupling: float | None = None, margin: float = 1.0, **kwargs):
        sc = get_scenario(scenario)
        for fixed in ("d1", "xi", "m_init", "switch", "before_switch"):
            if fixed in kwargs:
                raise OptionError(f"{fixed!r} is fixed by the static protocol; use ObserverSMCPolicy to change it")
        if coupling is None:
            lam_min = sc.topology.eigenvalues_H()[0]  # global information
            coupling = margin * design_for(sc).observer.kappa / lam_min
        if not (math.isfinite(coupling) and coupling > 0):
            raise OptionError(f"coupling must be a positive finite number, got {coupling!r}")
        self.coupling = float(coupling)
        super().__init__(sc, d1=0.0, xi=0.0, m_init=self.coupling, switch=math.inf,
                         before_switch="feedforward", **kwargs)
