"""ftmas-env: distributed finite-time tracking of disturbed linear multi-agent systems.

Quick start::

    import ftmas_env
    env = ftmas_env.parallel_env("paper-v0")
    obs, infos = env.reset(seed=0)
"""

from ftmas_env.engine.core import BatchedFTMAS
from ftmas_env.env import FTMASParallelEnv, env, parallel_env
from ftmas_env.errors import (
    ActionError,
    DesignInfeasibleError,
    FTMASError,
    ModelError,
    ScenarioError,
    TopologyError,
)
from ftmas_env.registry import get_scenario, list_scenarios, register_scenario
from ftmas_env.scenario import Scenario, load_scenario, scenario_from_dict

__version__ = "0.1.0"


def __getattr__(name: str):
    """``make_vec_env`` and ``FTMASVecEnv`` need stable-baselines3 (the ``rl`` extra): imported on first use."""
    if name in ("make_vec_env", "FTMASVecEnv"):
        from ftmas_env import vector

        return getattr(vector, name)
    raise AttributeError(f"module 'ftmas_env' has no attribute {name!r}")

__all__ = [
    "ActionError", "BatchedFTMAS", "DesignInfeasibleError", "FTMASError", "FTMASParallelEnv",
    "ModelError", "Scenario", "ScenarioError", "TopologyError", "env", "get_scenario",
    "list_scenarios", "load_scenario", "make_vec_env", "parallel_env", "register_scenario", "scenario_from_dict",
]


def _register_with_gymnasium_and_pettingzoo() -> None:
    """``gymnasium.make("ftmas/Paper-v0")`` and, where PettingZoo has a registry, its ``make``."""
    import gymnasium
    import pettingzoo

    from ftmas_env.centralized import gym_id

    for scenario_id in list_scenarios():
        name = gym_id(scenario_id)
        if name not in gymnasium.registry:
            gymnasium.register(name, entry_point="ftmas_env.centralized:CentralizedFTMASEnv",
                               kwargs={"scenario": scenario_id}, disable_env_checker=False)
        if hasattr(pettingzoo, "register") and name not in getattr(pettingzoo, "parallel_registry", {}):
            pettingzoo.register("parallel", name, entry_point="ftmas_env.env:parallel_env",
                                kwargs={"scenario": scenario_id})


_register_with_gymnasium_and_pettingzoo()
