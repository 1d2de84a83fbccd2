"""Multi-agent PPO with a centralized critic on RLlib (Ray): the route for users who outgrow one machine.

``ftmas train rllib --scenario chain3-v0 --num-env-runners 2 [--address ADDR] --iterations 50 --out OUT``

Every follower acts with one shared actor on its *local* features (``training.interface``); the critic
reads the global state in the leader's frame (``training.interface_env.critic_state``): centralized
training, decentralized execution (MAPPO). The env reaches RLlib as PettingZoo through RLlib's own
``ParallelPettingZooEnv`` wrapper, sampled by ``--num-env-runners`` Ray workers (0: in the driver) on a
local Ray runtime or the cluster at ``--address``. The actor is exported with ``torch.export``
(``OUT/policy.pt2``: features -> deterministic action) beside ``OUT/config.json``; ``ExportedPolicy``
(``training.exported``) runs it through the Policy protocol without Ray, so the leaderboard evaluates it
like any model. ``OUT/eval.csv`` holds the held-out metrics after the first iteration, then after every
``eval_every`` more iterations and after the last (``training.runs.EvaluationSchedule``).
"""

from __future__ import annotations

from pathlib import Path

from ftmas_env.errors import OptionError
from training.runs import (
    COMMON,
    EXPORTED_FILE,
    check_common,
    evaluate_policy,
    load_config,
    run_from_args,
    start_run,
    trainer_parser,
)

DEFAULTS = {**COMMON, "features": "relative", "messages": "offset", "message_scale": 2.0, "iterations": 20,
            "num_env_runners": 1, "address": None, "eval_every": 5, "hidden": [64, 64],
            "ppo": {"lr": 3e-4, "gamma": 0.99, "lambda_": 0.95, "train_batch_size_per_learner": 4000,
                    "minibatch_size": 1000, "num_epochs": 5, "clip_param": 0.2, "entropy_coeff": 0.0},
            "log_std_init": -2.0}
ENV_NAME = "ftmas_interface"
SAMPLE_TIMEOUT_S = 600.0  # a loaded machine samples slowly; RLlib's 60 s default then returns no samples


def central_critic_module():
    """The RLModule class: actor on obs["obs"] (local), value function on obs["state"] (global)."""
    import torch
    from ray.rllib.core.columns import Columns
    from ray.rllib.core.rl_module.apis import ValueFunctionAPI
    from ray.rllib.core.rl_module.torch import TorchRLModule

    def mlp(sizes, out):
        layers, last = [], sizes[0]
        for width in sizes[1:]:
            layers += [torch.nn.Linear(last, width), torch.nn.Tanh()]
            last = width
        return torch.nn.Sequential(*layers, torch.nn.Linear(last, out))

    class CentralCriticModule(TorchRLModule, ValueFunctionAPI):
        def setup(self):
            hidden = list(self.model_config.get("hidden", [64, 64]))
            feats = self.observation_space["obs"].shape[0]
            state = self.observation_space["state"].shape[0]
            act = self.action_space.shape[0]
            self.actor = mlp([feats, *hidden], act)
            self.log_std = torch.nn.Parameter(torch.full((act,), float(self.model_config.get("log_std_init", -2.0))))
            self.critic = mlp([state, *hidden], 1)

        def _forward(self, batch, **kwargs):
            mean = self.actor(batch[Columns.OBS]["obs"])
            return {Columns.ACTION_DIST_INPUTS: torch.cat([mean, self.log_std.expand_as(mean)], dim=-1)}

        def compute_values(self, batch, embeddings=None):
            return self.critic(batch[Columns.OBS]["state"]).squeeze(-1)

    return CentralCriticModule


def check_config(cfg: dict) -> dict:
    cfg = check_common(cfg, ("iterations", "eval_every"))
    from ftmas_env.validation import integer

    cfg["num_env_runners"] = integer(cfg["num_env_runners"], "num_env_runners", minimum=0, error=OptionError)
    if cfg["residual"] is not None:
        raise OptionError("the RLlib route learns from scratch: set residual to null")
    if not isinstance(cfg["ppo"], dict):
        raise OptionError(f"config key 'ppo' must be a mapping of RLlib PPO training arguments, got {cfg['ppo']!r}")
    from ray.rllib.algorithms.ppo import PPOConfig

    try:
        PPOConfig().training(**cfg["ppo"])
    except TypeError as exc:
        raise OptionError(f"config section 'ppo' holds an argument RLlib's PPO does not take: {exc}") from None
    return cfg


def export_actor(module, path: Path) -> None:
    """``torch.export`` program of features (B, F) -> clip(actor mean, -1, 1) (B, A), any B, at ``path``."""
    import torch

    from training.exported import save_actor

    class Actor(torch.nn.Module):
        def __init__(self, actor):
            super().__init__()
            self.actor = actor

        def forward(self, features: torch.Tensor) -> torch.Tensor:
            return torch.clamp(self.actor(features), -1.0, 1.0)

    save_actor(Actor(module.actor), module.actor[0].in_features, path)


def train(cfg: dict, out: str | Path, force: bool = False):
    """Train as configured on a Ray runtime (started locally unless ``address``); returns the RLModule."""
    cfg = check_config(cfg)  # before the imports: a bad config is refused on any install
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    from training.exported import ExportedPolicy
    from training.interface_env import InterfaceParallelEnv

    run, _, settings = start_run(cfg, out, "rllib", force=force)
    scenario, overrides = cfg["scenario"], cfg["overrides"]

    def make_env(env_config):
        from ftmas_env import get_scenario

        return ParallelPettingZooEnv(InterfaceParallelEnv(get_scenario(scenario, **overrides), settings))

    started = not ray.is_initialized()
    if started:
        ray.init(address=cfg["address"], include_dashboard=False, log_to_driver=False,
                 **({} if cfg["address"] else {"num_cpus": max(cfg["num_env_runners"], 1) + 1}))
    try:
        register_env(ENV_NAME, make_env)
        module = RLModuleSpec(module_class=central_critic_module(),
                              model_config={"hidden": cfg["hidden"], "log_std_init": cfg["log_std_init"]})
        config = (PPOConfig().environment(ENV_NAME).framework("torch")
                  .env_runners(num_env_runners=cfg["num_env_runners"], sample_timeout_s=SAMPLE_TIMEOUT_S)
                  .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared")
                  .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"shared": module}))
                  .training(**cfg["ppo"])
                  .debugging(seed=cfg["seed"]))
        algo = config.build_algo()
        with run.writing(dict(cfg, algorithm="rllib-mappo", normalize=False)) as out:
            steps = 0
            for k in range(cfg["iterations"]):
                result = algo.train()
                steps = int(result.get("num_env_steps_sampled_lifetime", steps) or steps)
                if run.evaluation_due(k + 1, last=k + 1 == cfg["iterations"]):  # iterations done
                    export_actor(algo.get_module("shared"), out / EXPORTED_FILE)
                    policy = ExportedPolicy(out)
                    metrics = evaluate_policy(policy, cfg["eval_seeds"])
                    run.record(steps * policy.scenario.n_agents, metrics)
                    if cfg["progress_bar"]:
                        print(f"iteration {k + 1}/{cfg['iterations']}: FTB {metrics['ftb_success_rate']:.2f}, "
                              f"return {metrics['return']:.4g}", flush=True)
            module = algo.get_module("shared")
            run.finish(metrics)  # the last iteration's evaluation, of the exported policy.pt2
        algo.stop()
        return module
    finally:
        if started:
            ray.shutdown()


def build_parser():
    import sys

    return trainer_parser("ftmas train rllib", sys.modules[__name__], [
        ("--iterations", {"type": int}),
        ("--num-env-runners", {"type": int, "help": "Ray sampling workers (0: sample in the driver)"}),
        ("--address", {"help": "a running Ray cluster (default: start a local runtime)"})])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = load_config(args.config, DEFAULTS, sections=("ppo",))
    return run_from_args(cfg, args, ("scenario", "iterations", "num_env_runners", "address", "seed"), train)


if __name__ == "__main__":
    raise SystemExit(main())
