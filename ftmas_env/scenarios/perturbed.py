"""Perturbed variants of the paper example and of chain3: where the paper's ideal conditions break.

The paper variants are Section 4 with only follower 1 pinned (the distributed observer matters), at
dt = 0.01 s over 10 s; each adds one perturbation family (``ftmas_env.engine.perturbations``):

  paper-noise-v0      measurement noise, std 0.01 on the own state, the neighbours' outputs and the leader
  paper-delay-v0      every neighbour link and the leader's information 5 steps (0.05 s) late
  paper-loss-v0       Bernoulli packet loss, p = 0.3 per link and step
  paper-switching-v0  the cycle split into two graphs {1-2, 3-4} (follower 1 pinned) and {1-3, 2-4}
                      (follower 2 pinned), switching every 0.5 s: neither graph alone reaches everyone
  paper-fault-v0      followers 2 and 4 lose actuator effectiveness from t = 2 s: rho ~ U(0.3, 0.7) per episode
  chain3-delay-v0     chain3-v0 with every neighbour link and the leader's information 2 steps (0.02 s) late
  chain3-fault-v0     chain3-v0 with every follower's actuator at effectiveness rho ~ U(0.5, 0.9) per episode
                      from t = 1 s
  paper-exo-v0        the disturbances' exosystem 1.5 times as fast as the nominal Phi every policy keeps
  chain3-exo-v0       chain3-v0 with the gust at twice its nominal frequency (1 rad/s instead of 0.5)
  paper-gust-v0       an Ornstein-Uhlenbeck gust through F beside w_i: std 0.2 per component, tau = 0.5 s
  chain3-gust-v0      chain3-v0 with an Ornstein-Uhlenbeck gust: std 0.5 per component, tau = 0.5 s
  paper-mismatch-v0   heterogeneous followers: per episode A_i = A + dA_i with ||dA_i||_2 <= 0.3 and
                      B_i = B (1 + db_i) with |db_i| <= 0.2; every policy keeps the nominal model
  chain3-mismatch-v0  chain3-v0 with heterogeneous followers: ||dA_i||_2 <= 0.2, |db_i| <= 0.2 per episode
  paper-directed-v0   a directed graph: the one-way cycle 1 -> 2 -> 3 -> 4 -> 1, follower 1 pinned (beyond
                      Assumption 2: Theorem 1 does not cover it)
  chain3-directed-v0  chain3-v0 on the one-way path 0 -> 1 -> ... -> 5 (predecessor following), follower 0 pinned
  paper-bandgust-v0   band-limited gusts through F: std 0.2 per component, 8 random-phase sinusoids in 0.1-2 Hz
  chain3-bandgust-v0  chain3-v0 with band-limited gusts: std 0.5 per component, 8 sinusoids in 0.1-2 Hz
  paper-pulse-v0      a gust pulse on followers 2 and 4: onset U(2, 6) s, 0.5 s long, amplitude U(-1, 1) per component
  chain3-pulse-v0     chain3-v0 with a gust pulse on every follower: onset U(2, 15) s, 1 s, amplitude U(-0.5, 0.5)
  paper-unmeasured-v0, chain3-unmeasured-v0   w_i not measured (``info.measure_disturbance = False``, an
                      information model, not a kind): the observer + SMC uses the bound of the nominal exosystem
                      (``baselines.observer_smc.disturbance_bound_of``) instead of cancelling w_i

Any intensity can be changed by override, e.g. ``get_scenario("paper-delay-v0",
perturbations=[{"kind": "delay", "params": {"steps": 10, "leader": True}}])``, or swept with ``ftmas sweep``.
"""

from __future__ import annotations

from ftmas_env import graphs
from ftmas_env.registry import register_scenario
from ftmas_env.scenario import Scenario
from ftmas_env.scenarios.integrator_chain import chain3_v0
from ftmas_env.scenarios.paper import paper_scenario

PAPER_NOISE = {"std_own": 0.01, "std_neighbor": 0.01, "std_leader": 0.01}
PAPER_DELAY_STEPS = 5
PAPER_LOSS = 0.3
PAPER_SWITCHING = {
    "graphs": [{"edges": [[0, 1], [2, 3]], "pinning": [1.0, 0.0, 0.0, 0.0]},
               {"edges": [[0, 2], [1, 3]], "pinning": [0.0, 1.0, 0.0, 0.0]}],
    "mode": "periodic", "period_s": 0.5}
CHAIN3_DELAY_STEPS = 2
PAPER_FAULT = {"mode": "loss_of_effectiveness", "agents": [1, 3], "onset_s": 2.0, "rho": {"uniform": [0.3, 0.7]}}
CHAIN3_FAULT = {"mode": "loss_of_effectiveness", "onset_s": 1.0, "rho": {"uniform": [0.5, 0.9]}}
PAPER_GUST = {"std": 0.2, "time_constant_s": 0.5}
CHAIN3_GUST = {"std": 0.5, "time_constant_s": 0.5}
PAPER_MISMATCH = {"mode": "drawn", "dA_norm": 0.3, "db_max": 0.2}
CHAIN3_MISMATCH = {"mode": "drawn", "dA_norm": 0.2, "db_max": 0.2}
PAPER_BANDGUST = {"mode": "band_limited", "std": 0.2, "band_hz": [0.1, 2.0], "components": 8}
CHAIN3_BANDGUST = {"mode": "band_limited", "std": 0.5, "band_hz": [0.1, 2.0], "components": 8}
PAPER_PULSE = {"shape": "pulse", "agents": [1, 3], "onset_s": {"uniform": [2.0, 6.0]}, "duration_s": 0.5,
               "amplitude": {"uniform": [-1.0, 1.0]}}
CHAIN3_PULSE = {"shape": "pulse", "onset_s": {"uniform": [2.0, 15.0]}, "duration_s": 1.0,
                "amplitude": {"uniform": [-0.5, 0.5]}}
PAPER_EXO_SCALE = 1.5
CHAIN3_EXO_SCALE = 2.0


def _paper(scenario_id: str, kind: str, params: dict, description: str) -> Scenario:
    base = paper_scenario(scenario_id, pinning=[1.0, 0.0, 0.0, 0.0], dt=0.01, horizon=10.0,
                          description=description)
    return base.replace(perturbations=[{"kind": kind, "params": params}])


@register_scenario("paper-noise-v0")
def paper_noise_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, with measurement noise of std 0.01 on every channel."""
    return _paper("paper-noise-v0", "measurement_noise", PAPER_NOISE, paper_noise_v0.__doc__)


@register_scenario("paper-delay-v0")
def paper_delay_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, every link and the leader information 5 steps late."""
    return _paper("paper-delay-v0", "delay", {"mode": "fixed", "steps": PAPER_DELAY_STEPS, "leader": True},
                  paper_delay_v0.__doc__)


@register_scenario("paper-loss-v0")
def paper_loss_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, with Bernoulli packet loss p = 0.3 per link and step."""
    return _paper("paper-loss-v0", "packet_loss", {"model": "bernoulli", "p": PAPER_LOSS}, paper_loss_v0.__doc__)


@register_scenario("paper-switching-v0")
def paper_switching_v0() -> Scenario:
    """Section 4, dt = 0.01 s, 10 s, the cycle split into two graphs (and two pinnings) switching every 0.5 s."""
    return _paper("paper-switching-v0", "switching_topology", PAPER_SWITCHING, paper_switching_v0.__doc__)


@register_scenario("paper-fault-v0")
def paper_fault_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, followers 2 and 4 losing actuator effectiveness from 2 s."""
    return _paper("paper-fault-v0", "actuator_fault", PAPER_FAULT, paper_fault_v0.__doc__)


@register_scenario("chain3-delay-v0")
def chain3_delay_v0() -> Scenario:
    """chain3-v0 with every neighbour link and the leader's information 2 steps (0.02 s) late."""
    return chain3_v0().replace(id="chain3-delay-v0", description=chain3_delay_v0.__doc__, perturbations=[
        {"kind": "delay", "params": {"mode": "fixed", "steps": CHAIN3_DELAY_STEPS, "leader": True}}])


@register_scenario("chain3-fault-v0")
def chain3_fault_v0() -> Scenario:
    """chain3-v0 with every follower's actuator at effectiveness rho ~ U(0.5, 0.9) per episode from t = 1 s."""
    return chain3_v0().replace(id="chain3-fault-v0", description=chain3_fault_v0.__doc__,
                               perturbations=[{"kind": "actuator_fault", "params": CHAIN3_FAULT}])


@register_scenario("paper-exo-v0")
def paper_exo_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, the disturbances' exosystem 1.5 times as fast as nominal."""
    return _paper("paper-exo-v0", "exosystem_mismatch", {"mode": "frequency", "frequency_scale": PAPER_EXO_SCALE},
                  paper_exo_v0.__doc__)


@register_scenario("chain3-exo-v0")
def chain3_exo_v0() -> Scenario:
    """chain3-v0 with the gust's exosystem at twice its nominal frequency (1 rad/s instead of 0.5)."""
    return chain3_v0().replace(id="chain3-exo-v0", description=chain3_exo_v0.__doc__, perturbations=[
        {"kind": "exosystem_mismatch", "params": {"mode": "frequency", "frequency_scale": CHAIN3_EXO_SCALE}}])


@register_scenario("paper-unmeasured-v0")
def paper_unmeasured_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, with w_i not measured (no disturbance block observed)."""
    base = paper_scenario("paper-unmeasured-v0", pinning=[1.0, 0.0, 0.0, 0.0], dt=0.01, horizon=10.0,
                          description=paper_unmeasured_v0.__doc__)
    return base.replace(measure_disturbance=False)


@register_scenario("chain3-unmeasured-v0")
def chain3_unmeasured_v0() -> Scenario:
    """chain3-v0 with w_i not measured (no disturbance block observed)."""
    return chain3_v0().replace(id="chain3-unmeasured-v0", description=chain3_unmeasured_v0.__doc__,
                               measure_disturbance=False)


@register_scenario("paper-gust-v0")
def paper_gust_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, with an Ornstein-Uhlenbeck gust (std 0.2, tau = 0.5 s)."""
    return _paper("paper-gust-v0", "gust", PAPER_GUST, paper_gust_v0.__doc__)


@register_scenario("chain3-gust-v0")
def chain3_gust_v0() -> Scenario:
    """chain3-v0 with an Ornstein-Uhlenbeck gust through F (std 0.5 per component, tau = 0.5 s)."""
    return chain3_v0().replace(id="chain3-gust-v0", description=chain3_gust_v0.__doc__,
                               perturbations=[{"kind": "gust", "params": CHAIN3_GUST}])


@register_scenario("paper-mismatch-v0")
def paper_mismatch_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, heterogeneous followers: A_i = A + dA_i (||dA_i||_2 <= 0.3)
    and B_i = B (1 + db_i) (|db_i| <= 0.2), drawn per episode; every policy keeps the nominal model."""
    return _paper("paper-mismatch-v0", "model_mismatch", PAPER_MISMATCH, paper_mismatch_v0.__doc__)


@register_scenario("chain3-mismatch-v0")
def chain3_mismatch_v0() -> Scenario:
    """chain3-v0 with heterogeneous followers: A_i = A + dA_i (||dA_i||_2 <= 0.2), B_i = B (1 + db_i) (|db_i| <= 0.2),
    drawn per episode; every policy keeps the nominal model."""
    return chain3_v0().replace(id="chain3-mismatch-v0", description=chain3_mismatch_v0.__doc__,
                               perturbations=[{"kind": "model_mismatch", "params": CHAIN3_MISMATCH}])


@register_scenario("paper-directed-v0")
def paper_directed_v0() -> Scenario:
    """Section 4, dt = 0.01 s, 10 s, on the directed cycle 1 -> 2 -> 3 -> 4 -> 1 with follower 1 pinned: each follower
    hears one neighbour (beyond Assumption 2; Theorem 1 does not cover it)."""
    base = paper_scenario("paper-directed-v0", pinning=[1.0, 0.0, 0.0, 0.0], dt=0.01, horizon=10.0,
                          description=paper_directed_v0.__doc__)
    one_way = graphs.from_edges(4, [[0, 1], [1, 2], [2, 3], [3, 0]], pinned=(0,), positions=base.topology.positions,
                                directed=True)
    return base.replace(topology=one_way)


@register_scenario("chain3-directed-v0")
def chain3_directed_v0() -> Scenario:
    """chain3-v0 on the directed path 0 -> 1 -> ... -> 5 (predecessor following), follower 0 pinned (beyond
    Assumption 2; Theorem 1 does not cover it)."""
    base = chain3_v0()
    N = base.n_agents
    one_way = graphs.from_edges(N, [[i, i + 1] for i in range(N - 1)], pinned=(0,), positions=base.topology.positions,
                                directed=True)
    return base.replace(id="chain3-directed-v0", description=chain3_directed_v0.__doc__, topology=one_way)


@register_scenario("paper-bandgust-v0")
def paper_bandgust_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, with band-limited gusts (std 0.2, 8 sinusoids in 0.1-2 Hz)."""
    return _paper("paper-bandgust-v0", "gust", PAPER_BANDGUST, paper_bandgust_v0.__doc__)


@register_scenario("chain3-bandgust-v0")
def chain3_bandgust_v0() -> Scenario:
    """chain3-v0 with band-limited gusts through F (std 0.5 per component, 8 sinusoids in 0.1-2 Hz)."""
    return chain3_v0().replace(id="chain3-bandgust-v0", description=chain3_bandgust_v0.__doc__,
                               perturbations=[{"kind": "gust", "params": CHAIN3_BANDGUST}])


@register_scenario("paper-pulse-v0")
def paper_pulse_v0() -> Scenario:
    """Section 4, follower 1 pinned, dt = 0.01 s, 10 s, a gust pulse on followers 2 and 4 (onset U(2, 6) s, 0.5 s,
    amplitude U(-1, 1) per component)."""
    return _paper("paper-pulse-v0", "gust_event", PAPER_PULSE, paper_pulse_v0.__doc__)


@register_scenario("chain3-pulse-v0")
def chain3_pulse_v0() -> Scenario:
    """chain3-v0 with a gust pulse on every follower (onset U(2, 15) s, 1 s long, amplitude U(-0.5, 0.5))."""
    return chain3_v0().replace(id="chain3-pulse-v0", description=chain3_pulse_v0.__doc__,
                               perturbations=[{"kind": "gust_event", "params": CHAIN3_PULSE}])
