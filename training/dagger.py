"""Imitation of the oracle with DAgger: a local student learns from a privileged teacher.

``ftmas train dagger --config training/configs/chain3-dagger-v0.yaml --out models/chain3-dagger-v0``

The teacher is the oracle (``baselines.oracle``): it reads the global state. Its messages are the
leader's state x_0, the one thing an omniscient neighbour would tell. The student is the actor of an SB3
PPO model on the ``PolicyInterface`` features of each follower's *local* observation; it never sees the
global state. Iteration k runs ``num_envs`` env copies for ``steps_per_iteration`` steps, each copy
driven by the teacher with probability beta_k = ``beta`` * ``beta_decay``^(k-1) (beta_0 = 1: the first
iteration is the teacher's alone) and by the student otherwise; the teacher takes over a student's
episode once V reaches ``takeover`` * c2 (null: never), so that the data stay near the states worth
learning instead of filling with the wreck of a failed episode. Every visited observation is labelled
with the teacher's action (in the student's action space: ``PolicyInterface.network_labels``) and added
to the dataset, and the iteration fits the student's mean action to all labels so far (mean squared
error, Adam). The student of the iteration that did best on the held-out seeds (``selection_key``) is the result. The
observation statistics are those of the data, saved as a VecNormalize file, so the result is a run
folder like any other: ``SB3Policy`` loads it, the leaderboard evaluates it, and ``ftmas train ppo
--config ... `` with ``init_from`` fine-tunes it with RL.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from ftmas_env.errors import OptionError
from ftmas_env.validation import integer, real_number
from training.runs import (
    COMMON,
    check_common,
    evaluate_model,
    load_config,
    policy_kwargs,
    run_from_args,
    selection_key,
    start_run,
    trainer_parser,
)

DEFAULTS = {**COMMON, "features": "relative", "messages": "offset", "message_scale": 2.0,
            "teacher": "oracle", "iterations": 12, "steps_per_iteration": 2000, "record_every": 2, "beta": 0.5,
            "beta_decay": 0.5, "epochs": 4, "batch_size": 2048, "learning_rate": 1e-3, "net_arch": [128, 128],
            "activation_fn": "tanh", "log_std_init": -2.0, "takeover": 0.2, "label": "imitation of oracle"}


class OracleTeacher:
    """The oracle's control with x_0 as every follower's message, as env actions (B, N, m + k)."""

    def __init__(self, scenario):
        from baselines.oracle import OraclePolicy
        from ftmas_env.engine.layout import state_slices

        self.oracle = OraclePolicy(scenario)
        sc = self.scenario = scenario
        if sc.info.message_size not in (0, sc.agent.n):
            raise OptionError(f"the oracle teacher sends x_0 as its message, so message_size must be 0 or "
                              f"{sc.agent.n}, got {sc.info.message_size}")
        self._x0 = state_slices(sc)["x0"]

    def act(self, obs: np.ndarray, episode_start: np.ndarray, state: np.ndarray) -> np.ndarray:
        actions = self.oracle.act(obs, episode_start, state)
        if self.scenario.info.message_size:
            actions[..., self.scenario.agent.m:] = state[:, None, self._x0]
        return actions


def check_config(cfg: dict) -> dict:
    cfg = check_common(cfg, ("num_envs", "iterations", "steps_per_iteration", "record_every", "epochs",
                             "batch_size"))
    if cfg["teacher"] != "oracle":
        raise OptionError(f"teacher must be 'oracle' (the privileged teacher), got {cfg['teacher']!r}")
    if cfg["residual"] is not None:
        raise OptionError("a DAgger student imitates the teacher directly: set residual to null")
    if cfg["takeover"] is not None:
        cfg["takeover"] = real_number(cfg["takeover"], "takeover", positive=True, error=OptionError)
    for key in ("beta", "beta_decay"):
        cfg[key] = real_number(cfg[key], key, minimum=0.0, error=OptionError)
        if cfg[key] > 1:
            raise OptionError(f"{key} must be in [0, 1], got {cfg[key]}")
    cfg["learning_rate"] = real_number(cfg["learning_rate"], "learning_rate", positive=True, error=OptionError)
    cfg["log_std_init"] = real_number(cfg["log_std_init"], "log_std_init", error=OptionError)
    if not isinstance(cfg["net_arch"], list) or not cfg["net_arch"]:
        raise OptionError(f"net_arch must be a list of layer widths, got {cfg['net_arch']!r}")
    cfg["net_arch"] = [integer(w, "net_arch", minimum=1, error=OptionError) for w in cfg["net_arch"]]
    return cfg


def actor_parameters(model) -> list:
    """The parameters of the student's mean action (the actor of an SB3 PPO model)."""
    policy = model.policy
    return list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())


def _fit(model, optimizer, normalizer, features: np.ndarray, labels: np.ndarray, cfg: dict,
         rng: np.random.Generator) -> float:
    """``epochs`` passes of minibatch MSE between the student's mean action and the labels; the last loss."""
    import torch

    policy = model.policy
    x = torch.as_tensor(normalizer.normalize_obs(features), dtype=torch.float32)
    y = torch.as_tensor(labels, dtype=torch.float32)
    loss = torch.tensor(0.0)
    for _ in range(cfg["epochs"]):
        order = torch.as_tensor(rng.permutation(len(x)))
        for start in range(0, len(x), cfg["batch_size"]):
            idx = order[start: start + cfg["batch_size"]]
            mean = policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(x[idx])))
            loss = torch.mean((mean - y[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    return loss.item()


def train(cfg: dict, out: str | Path, force: bool = False):
    """Run DAgger as configured; returns the student (an SB3 PPO model). Writes everything into ``out``."""
    cfg = check_config(cfg)  # before the imports: a bad config is refused on any install
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from ftmas_env.seeding import training_rng
    from training.learning_env import LearningVecEnv

    run, scenario, settings = start_run(cfg, out, "dagger", force=force, eval_every=1)  # every iteration
    venv = LearningVecEnv(scenario, cfg["num_envs"], seed=cfg["seed"], settings=settings)
    interface = venv.interface
    teacher = OracleTeacher(scenario)
    torch.manual_seed(cfg["seed"])
    model = PPO("MlpPolicy", venv, seed=cfg["seed"], device="cpu", verbose=0,
                policy_kwargs=policy_kwargs({"net_arch": cfg["net_arch"], "log_std_init": cfg["log_std_init"],
                                             "activation_fn": cfg["activation_fn"]}))
    optimizer = torch.optim.Adam(actor_parameters(model), lr=cfg["learning_rate"])
    normalizer = VecNormalize(LearningVecEnv(scenario, 1, settings=settings), norm_obs=True, norm_reward=False)
    rng = training_rng(cfg["seed"], 10**6)  # the mixing and minibatch stream, apart from every env copy's
    with run.writing(dict(cfg, model_format="ppo", normalize=True)):
        B, N = venv.n_copies, venv.n_agents
        flat = venv.reset()
        start = np.ones(B, dtype=bool)
        features, labels = [], []
        collected, best = 0, None
        for k in range(cfg["iterations"]):
            beta = 1.0 if k == 0 else cfg["beta"] * cfg["beta_decay"] ** (k - 1)
            follow = rng.uniform(size=B) < beta
            taken = np.zeros(B, dtype=bool)  # envs the teacher took over in their current episode
            first = len(features)  # this iteration's records start here
            for step in range(cfg["steps_per_iteration"]):
                obs = venv.engine_observations
                label = interface.network_labels(teacher.act(obs, start, venv.core.state()), obs)
                if cfg["takeover"] is not None:
                    taken = (taken & ~start) | (venv.core.ftb_value() >= cfg["takeover"] * scenario.ftb.c2)
                if (follow | taken).all():
                    action = label
                else:
                    student = model.predict(normalizer.normalize_obs(flat), deterministic=True)[0].reshape(B, N, -1)
                    action = np.where((follow | taken)[:, None, None], label, student)
                if step % cfg["record_every"] == 0:
                    features.append(flat.copy())
                    labels.append(label.reshape(B * N, -1).astype(np.float32))
                flat, _, dones, _ = venv.step(action.reshape(B * N, -1).astype(np.float32))
                start = dones.reshape(B, N)[:, 0]
            collected += B * N * cfg["steps_per_iteration"]
            data_x, data_y = np.concatenate(features), np.concatenate(labels)
            normalizer.obs_rms.update(np.concatenate(features[first:]))
            loss = _fit(model, optimizer, normalizer, data_x, data_y, cfg, rng)
            if not run.evaluation_due(k, last=k + 1 == cfg["iterations"]):
                continue
            metrics = evaluate_model(model, interface, normalizer, cfg["eval_seeds"])
            run.record(collected, dict(metrics, imitation_loss=loss, beta=beta))
            if best is None or selection_key(metrics) > best[0]:
                best = (selection_key(metrics), copy.deepcopy(model.policy.state_dict()),
                        copy.deepcopy(normalizer.obs_rms), metrics)
            if cfg["progress_bar"]:
                print(f"iteration {k + 1}/{cfg['iterations']}: beta {beta:.3g}, loss {loss:.3g}, "
                      f"FTB {metrics['ftb_success_rate']:.2f}, tail RMS {metrics['tail_rms']:.4g}", flush=True)
        model.policy.load_state_dict(best[1])
        normalizer.obs_rms = best[2]
        model.num_timesteps = collected
        run.finish(best[3], model, normalizer)  # the model kept and its evaluation
    return model


def build_parser():
    import sys

    return trainer_parser("ftmas train dagger", sys.modules[__name__], [
        ("--iterations", {"type": int}), ("--num-envs", {"type": int, "help": "env copies (each holds N agents)"})])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = load_config(args.config, DEFAULTS)
    return run_from_args(cfg, args, ("scenario", "iterations", "num_envs", "seed"), train)


if __name__ == "__main__":
    raise SystemExit(main())
