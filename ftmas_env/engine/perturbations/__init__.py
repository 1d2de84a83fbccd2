"""Perturbations beyond the paper's ideal conditions, entering the engine through one seam.

A perturbation is a serializable spec ``{"kind": ..., "params": {...}}`` in a scenario's ``perturbations``
list (JSON/YAML, ``ftmas show``, ``get_scenario(id, perturbations=[...])``). Each kind is one module that
registers a ``Perturbation`` subclass hooking one stage of the fixed step pipeline

    action -> dynamics -> channel -> sensing -> score

Built-in kinds (parameters and units in each class's docstring):

  actuator_fault      action    from an onset time, some followers' actuators lose effectiveness, gain a bias
                                or stick at a value (given or drawn per episode)
  exosystem_mismatch  dynamics  the true exosystem of the disturbances differs from the nominal Phi that every
                                policy keeps (its frequencies scaled, or another matrix); set when the engine is
                                built, no step hook
  gust                dynamics  a stochastic gust through F beside the exosystem's w_i: an Ornstein-Uhlenbeck
                                process (stationary covariance, correlation time) or band-limited noise (random-
                                phase sinusoids in a band), discretized exactly
  gust_event          dynamics  a step or a pulse of disturbance through F on some followers, with onset, duration
                                and amplitude given or drawn per episode; exact on the step grid
  model_mismatch      dynamics  heterogeneous followers: A_i = A + dA_i, B_i = B (1 + db_i), drawn per episode
                                within a norm bound or given; each follower discretized exactly on its own, every
                                policy keeps the nominal model
  measurement_noise   sensing   Gaussian noise (and a constant bias) on the own measurement, the
                                neighbours' outputs and, for pinned agents, the leader's state
  delay               channel   neighbour outputs and messages (and optionally the leader's information)
                                arrive d steps late: fixed, random per link, or time-varying
  packet_loss         channel   Bernoulli or Gilbert-Elliott loss per link and step; the receiver keeps
                                the last delivered value
  switching_topology  channel   a list of graphs on the same agents, switching periodically or as a
                                Markov chain with a minimum dwell time

``docs/PERTURBATIONS.md`` shows how to add a kind.
"""

from ftmas_env.engine.perturbations import (  # noqa: E402,F401  (register the kinds)
    delay,
    exosystem,
    fault,
    gust,
    gust_event,
    loss,
    mismatch,
    noise,
    switching,
)
from ftmas_env.engine.perturbations.base import (
    STAGES,
    Perturbation,
    PerturbationSpec,
    check_perturbations,
    kind_class,
    perturbation_kinds,
    register_perturbation,
)

__all__ = ["STAGES", "Perturbation", "PerturbationSpec", "check_perturbations", "kind_class",
           "perturbation_kinds", "register_perturbation"]
