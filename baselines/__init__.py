"""Scripted policies: the paper's observer + sliding-mode controller and the reference policies.

Every policy satisfies ``ftmas_env.policy.Policy``; ``make_policy(name, scenario)`` builds one by name.
"""

from baselines.observer_smc import ObserverSMCPolicy
from baselines.oracle import OraclePolicy
from baselines.simple import RandomPolicy, ZeroPolicy
from baselines.static_consensus import StaticConsensusPolicy
from ftmas_env.errors import OptionError, suggest

POLICIES = {"observer-smc": ObserverSMCPolicy, "static-consensus": StaticConsensusPolicy,
            "oracle": OraclePolicy, "zero": ZeroPolicy, "random": RandomPolicy}


def make_policy(name: str, scenario, **kwargs):
    """A baseline policy by name (see ``POLICIES``) for a scenario id or Scenario."""
    if name not in POLICIES:
        raise OptionError(f"unknown policy {name!r}{suggest(name, POLICIES)}; baselines: {', '.join(sorted(POLICIES))}")
    return POLICIES[name](scenario, **kwargs)


__all__ = ["POLICIES", "ObserverSMCPolicy", "OraclePolicy", "RandomPolicy", "StaticConsensusPolicy", "ZeroPolicy",
           "make_policy"]
