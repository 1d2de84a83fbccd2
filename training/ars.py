"""Augmented random search (ARS, Mania et al. 2018) of a linear policy shared by every follower.

From scratch, or (``residual``) as a linear correction of a stabilizing controller: M = 0 is the base.

``ftmas train ars --config training/configs/chain3-ars-v0.yaml --out models/chain3-ars-v0``

RL from scratch that suits an open-loop unstable plant: the policy a_i = clip(M f~_i, -1, 1) is linear in
the normalized features f~_i of follower i's local observation (``PolicyInterface``), and the search
optimizes the env's own episode return, violation penalty included, so that keeping the FTB bound to the
horizon is rewarded however late a violation would come (a policy gradient with discount gamma sees a
violation seconds ahead only faintly). Iteration k draws ``directions`` perturbations delta_j (Gaussian,
the shape of M) and runs the 2 ``directions`` policies M +- ``noise`` delta_j as the env copies of one
batched rollout, each +- pair from the same initial state. With ``randomize`` ({kind, param, values}, a
perturbation parameter, or {override, values}, a scenario override such as ``init_scale``), each iteration
draws one of the values for all its copies: training over a range of intensities or initial boxes. With
r_j^+-, the episode returns (mean per follower; with ``objective: tail``, minus the squared tail RMS, for a
correction meant to improve the steady state), and the ``top`` directions by max(r_j^+, r_j^-),

    M <- M + step_size / (top * sigma_r) * sum_j (r_j^+ - r_j^-) delta_j        (ARS V2-t)

with sigma_r the standard deviation of those 2 ``top`` returns. The feature statistics are updated from
every visited state. With a ``residual`` base, a_i is the correction u_i - u_base,i
(``training.interface``) and M = 0, the start, is the base controller exactly. The result is an SB3 PPO
model with a linear actor (net_arch = []) holding M and a VecNormalize file holding the statistics, so
``SB3Policy`` and the leaderboard load it like any model.
Timesteps count agent-steps of experience: an episode ends at its violation.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from ftmas_env.errors import OptionError
from ftmas_env.metrics import TAIL_FRACTION
from ftmas_env.validation import real_number
from training.runs import (
    COMMON,
    check_common,
    evaluate_model,
    load_config,
    run_from_args,
    start_run,
    trainer_parser,
)

DEFAULTS = {**COMMON, "features": "relative", "messages": "offset", "message_scale": 2.0, "num_envs": 1,
            "iterations": 100, "directions": 16, "top": 8, "step_size": 0.02, "noise": 0.03,
            "eval_every": 200_000, "record_every": 10, "objective": "return", "randomize": None}
OBJECTIVES = ("return", "tail")
SEARCH_STREAM = 10**6  # training_rng(seed, SEARCH_STREAM): the directions; episode starts use copies above it


def check_config(cfg: dict) -> dict:
    cfg = check_common(cfg, ("iterations", "directions", "top", "eval_every", "record_every"))
    if cfg["top"] > cfg["directions"]:
        raise OptionError(f"top must be at most directions ({cfg['directions']}), got {cfg['top']}")
    if cfg["randomize"] is not None:
        spec = cfg["randomize"]
        if (not isinstance(spec, dict) or set(spec) not in ({"kind", "param", "values"}, {"override", "values"})
                or not isinstance(spec["values"], list) or not spec["values"]):
            raise OptionError(f"randomize must be {{kind, param, values: [...]}} (a perturbation parameter and the "
                              f"values to draw it from) or {{override, values: [...]}} (a scenario override such as "
                              f"init_scale), got {spec!r}")
    if cfg["objective"] not in OBJECTIVES:
        raise OptionError(f"objective must be one of {OBJECTIVES}, got {cfg['objective']!r}")
    for key in ("step_size", "noise"):
        cfg[key] = real_number(cfg[key], key, positive=True, error=OptionError)
    return cfg


def episode_returns(core, interface, normalizer, policies: np.ndarray, rngs, seeds, record_every: int,
                    objective: str = "return"):
    """The objective (P,) of the linear policies (P, A, F), copy p run by policy p from ``rngs[p]`` (a
    residual base reset with ``seeds[p]``): the mean-per-follower episode return, or with ``objective =
    "tail"`` minus the mean of V / N over the tail window (the leaderboard's tail RMS, squared), every
    violation scored below every finished episode. Also the raw features of every ``record_every``-th
    step, for the statistics, and the agent-steps of experience (an episode ends at its violation)."""
    sc = interface.scenario
    P = len(policies)
    for p, rng in enumerate(rngs):
        core.reset(rng, env_ids=[p])
    interface.reset(seeds)
    start = np.ones(P, dtype=bool)
    total, tail_V, lived = np.zeros(P), np.zeros(P), 0
    tail_from = int(np.ceil((1.0 - TAIL_FRACTION) * sc.n_decisions))
    alive = np.ones(P, dtype=bool)
    seen = []
    for step in range(sc.n_decisions):
        obs = core.observe()
        feats = interface.features(obs)
        if step % record_every == 0:
            seen.append(feats[alive].reshape(-1, feats.shape[-1]))
        x = normalizer.normalize_obs(feats.reshape(-1, feats.shape[-1])).reshape(feats.shape)
        net = np.clip(np.einsum("pnf,paf->pna", x, policies), -1.0, 1.0)
        _, reward, terminated, _, info = core.step(interface.env_actions(net, obs, start))
        start = np.zeros(P, dtype=bool)
        total += np.where(alive, reward.mean(axis=1), 0.0)
        lived += np.count_nonzero(alive)
        if step + 1 >= tail_from:
            tail_V += np.where(alive, info["ftb_value"], 0.0)
        alive &= ~terminated
        if not alive.any():
            break
    if objective == "tail":  # -(tail RMS)^2, and a violation worse than any finished episode
        failed = -sc.ftb.c2 / sc.n_agents - 1.0  # a finished episode keeps V < c2
        total = np.where(alive, -tail_V / (sc.n_decisions - tail_from + 1) / sc.n_agents, failed)
    return total, seen, lived * sc.n_agents


def training_scenarios(scenario, randomize: dict | None) -> list:
    """The scenarios a run trains on: ``scenario``, or one per value of ``randomize`` (the parameter
    ``param`` of the perturbation ``kind``, or the scenario override ``override``, set to each of ``values``)."""
    from ftmas_env import get_scenario
    from ftmas_env.registry import perturbed_overrides

    if randomize is None:
        return [scenario]
    if "override" in randomize:
        return [get_scenario(scenario, **{randomize["override"]: value}) for value in randomize["values"]]
    return [get_scenario(scenario, **perturbed_overrides(scenario, randomize["kind"], randomize["param"], value))
            for value in randomize["values"]]


def _linear_model(interface, seed: int):
    """An SB3 PPO model whose deterministic action is clip(M f~, -1, 1): a linear actor, M = 0 at first."""
    import torch
    from stable_baselines3 import PPO

    from training.learning_env import LearningVecEnv

    model = PPO("MlpPolicy", LearningVecEnv(interface.scenario, 1, settings=interface.settings), seed=seed,
                device="cpu", policy_kwargs={"net_arch": {"pi": [], "vf": [64, 64]}})
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    return model


def _set_actor(model, M: np.ndarray) -> None:
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.copy_(torch.as_tensor(M, dtype=torch.float32))


def train(cfg: dict, out: str | Path, force: bool = False):
    """Run ARS as configured; returns the model (an SB3 PPO model with a linear actor)."""
    cfg = check_config(cfg)  # before the imports: a bad config is refused on any install
    from stable_baselines3.common.vec_env import VecNormalize

    from ftmas_env.engine.core import BatchedFTMAS
    from ftmas_env.seeding import training_rng
    from training.interface import PolicyInterface
    from training.learning_env import LearningVecEnv

    run, scenario, settings = start_run(cfg, out, "ars", force=force)
    interface = PolicyInterface(scenario, **settings)
    model = _linear_model(interface, cfg["seed"])
    normalizer = VecNormalize(LearningVecEnv(scenario, 1, settings=settings), norm_obs=True, norm_reward=False)
    D, A, F = cfg["directions"], interface.action_dim, interface.feature_dim
    variants = training_scenarios(scenario, cfg["randomize"])
    cores = [BatchedFTMAS(sc, batch_size=2 * D) for sc in variants]
    interfaces = [PolicyInterface(sc, **settings) for sc in variants]
    if any(i.feature_dim != F for i in interfaces):
        raise OptionError(f"randomize {cfg['randomize']}: the values give observations of different layouts; "
                          "randomize a parameter that keeps the layout")
    search = training_rng(cfg["seed"], SEARCH_STREAM)
    M = np.zeros((A, F))
    with run.writing(dict(cfg, model_format="ppo", normalize=True)):
        steps = 0
        for k in range(cfg["iterations"]):
            if run.evaluation_due(steps):
                _set_actor(model, M)
                run.record(steps, evaluate_model(model, interface, normalizer, cfg["eval_seeds"]))
            deltas = search.standard_normal((D, A, F))
            policies = np.empty((2 * D, A, F))
            policies[0::2], policies[1::2] = M + cfg["noise"] * deltas, M - cfg["noise"] * deltas
            starts = [training_rng(cfg["seed"], SEARCH_STREAM + 1 + k * D + j) for j in range(D)]
            rngs = [rng for j in range(D) for rng in (starts[j], copy.deepcopy(starts[j]))]
            seeds = [k * D + j for j in range(D) for _ in range(2)]  # a residual base starts alike in a pair too
            v = int(search.integers(len(variants)))  # this iteration's perturbation intensity
            returns, seen, lived = episode_returns(cores[v], interfaces[v], normalizer, policies, rngs, seeds,
                                            cfg["record_every"], cfg["objective"])
            steps += lived
            plus, minus = returns[0::2], returns[1::2]
            best = np.argsort(np.maximum(plus, minus))[-cfg["top"]:]
            sigma = np.concatenate([plus[best], minus[best]]).std()
            if sigma > 0:
                M = M + cfg["step_size"] / (cfg["top"] * sigma) * np.einsum("j,jaf->af", plus[best] - minus[best],
                                                                           deltas[best])
            normalizer.obs_rms.update(np.concatenate(seen))
            if cfg["progress_bar"]:
                print(f"iteration {k + 1}/{cfg['iterations']}: mean return {returns.mean():.4g}, "
                      f"best {returns.max():.4g}", flush=True)
        _set_actor(model, M)
        model.num_timesteps = steps
        run.finish(evaluate_model(model, interface, normalizer, cfg["eval_seeds"]), model, normalizer, steps)
    return model


def build_parser():
    import sys

    return trainer_parser("ftmas train ars", sys.modules[__name__], [("--iterations", {"type": int})])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = load_config(args.config, DEFAULTS)
    return run_from_args(cfg, args, ("scenario", "iterations", "seed"), train)


if __name__ == "__main__":
    raise SystemExit(main())
