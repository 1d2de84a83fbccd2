"""External leaderboard entries used by the tests (given to the leaderboard as module:factory)."""

import time

import numpy as np

from baselines import ZeroPolicy


class _Broken(ZeroPolicy):
    def act(self, obs, episode_start, state=None):
        raise RuntimeError("this entry is broken on purpose")


class _NaN(ZeroPolicy):
    def act(self, obs, episode_start, state=None):
        return np.full(super().act(obs, episode_start).shape, np.nan)


class _Slow(ZeroPolicy):
    def act(self, obs, episode_start, state=None):
        time.sleep(0.05)
        return super().act(obs, episode_start)


def broken(scenario):
    return _Broken(scenario)


def nan(scenario):
    return _NaN(scenario)


def slow(scenario):
    return _Slow(scenario)


def zero(scenario):
    return ZeroPolicy(scenario)
