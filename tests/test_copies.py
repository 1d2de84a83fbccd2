"""Copies and pickles of every face run exactly like the original."""

import copy
import json
import pickle

import numpy as np
import pytest

import ftmas_env
from ftmas_env.centralized import CentralizedFTMASEnv

# ----- 2. copies and pickles of every face -------------------------------------------------------------


def _same(a, b):
    return json.dumps(a, default=lambda x: np.asarray(x).tolist(), sort_keys=True) == json.dumps(
        b, default=lambda x: np.asarray(x).tolist(), sort_keys=True)


def _drive_parallel(env, k=5):
    out = []
    for step in range(k):
        out.append(env.step({a: np.full(env.action_space(a).shape, 0.1 * step, np.float32) for a in env.agents}))
    return out


def _drive_aec(env, k=12):
    out = []
    for step in range(k):
        env.step(np.full(env.action_space(env.agent_selection).shape, 0.05 * step, np.float32))
        out.append((env.agent_selection, env.observe(env.agent_selection), env.rewards))
    return out


def _drive_centralized(env, k=5):
    return [env.step(np.full(env.action_space.shape, 0.1 * step, np.float32))[:4] for step in range(k)]


def _drive_vec(venv, k=5):
    out = []
    for step in range(k):
        venv.step_async(np.full((venv.num_envs, venv.action_space.shape[0]), 0.1 * step, np.float32))
        out.append(venv.step_wait()[:3])
    return out


def _drive_core(core, k=5):
    return [core.step(np.full((core.B, core.N, core.act_dim), 0.1 * step))[:4] for step in range(k)]


def _faces():
    par = ftmas_env.parallel_env("paper-rl-v0")
    par.reset(seed=0)
    aec = ftmas_env.env("paper-rl-v0")
    aec.reset(seed=0)
    cen = CentralizedFTMASEnv("paper-rl-v0")
    cen.reset(seed=0)
    vec = ftmas_env.make_vec_env("paper-rl-v0", num_envs=2, seed=0)
    vec.reset()
    core = ftmas_env.BatchedFTMAS(ftmas_env.get_scenario("paper-rl-v0"), batch_size=3)
    core.reset(np.random.default_rng(0))
    return {"parallel": (par, _drive_parallel), "aec": (aec, _drive_aec), "centralized": (cen, _drive_centralized),
            "vec": (vec, _drive_vec), "batched": (core, _drive_core)}


@pytest.mark.parametrize("face", ["parallel", "aec", "centralized", "vec", "batched"])
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_behave_exactly_like_the_original(face, how):
    env, drive = _faces()[face]
    drive(env, 2)  # a copy taken mid-episode
    clone = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    mine, theirs = drive(env), drive(clone)
    assert _same(mine, theirs)
    if face == "batched":
        assert np.all(clone.time > 0) and np.shares_memory(clone.x, clone.buffer)
