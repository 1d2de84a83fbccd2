"""The BenchMARL task of a scenario (``training.benchmarl_trainer``): a ``TaskClass`` whose env is
``training.torchrl_env.FTMASTorchEnv``. Its ``config`` holds the scenario (id or file, and overrides), the
``PolicyInterface`` settings, the reward shaping, the discount and the two normalizations; BenchMARL pickles the task
with its run. And the trainer's callback (``EveryBatch``)."""

from __future__ import annotations

from benchmarl.environments.common import TaskClass
from benchmarl.experiment.callback import Callback


class EveryBatch(Callback):
    """Calls ``hook(experiment)`` after each collected batch. BenchMARL pickles its callbacks with the run (to restore
    it): this one is pickled without its hook."""

    def __init__(self, hook):
        super().__init__()
        self.hook = hook

    def on_batch_collected(self, batch):
        self.hook(self.experiment)

    def __getstate__(self):
        return {}


class FTMASTask(TaskClass):
    """config: {"scenario", "overrides", "settings", "shaping", "gamma", "normalize_observation",
    "normalize_reward"}."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        from ftmas_env import get_scenario
        from training.torchrl_env import FTMASTorchEnv

        c = self.config
        scenario = get_scenario(c["scenario"], **c["overrides"])
        return lambda: FTMASTorchEnv(scenario, num_envs, settings=c["settings"], shaping=c["shaping"], gamma=c["gamma"],
                                     normalize_observation=c["normalize_observation"],
                                     normalize_reward=c["normalize_reward"], seed=seed)

    def supports_continuous_actions(self):
        return True

    def supports_discrete_actions(self):
        return False

    def has_render(self, env):
        return False

    def max_steps(self, env):
        return env.scenario.n_decisions

    def group_map(self, env):
        return env.group_map

    def observation_spec(self, env):
        return env.full_observation_spec_unbatched.clone()

    def info_spec(self, env):
        return None

    def state_spec(self, env):
        return None

    def action_spec(self, env):
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env):
        return None

    @staticmethod
    def env_name():
        return "ftmas"
