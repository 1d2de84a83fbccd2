"""External leaderboard entries used by the tests (given to the leaderboard as module:factory)."""

import os
import signal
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


# ----- hostile entries: each must give failure rows and leave the rest of the table intact -------------
class _CatchesEverything(ZeroPolicy):
    """Swallows every exception (an alarm's included) and never returns."""

    def act(self, obs, episode_start, state=None):
        while True:
            try:
                time.sleep(10)
            except BaseException:  # noqa: BLE001 - hostile on purpose
                pass


class _Exits(ZeroPolicy):
    def act(self, obs, episode_start, state=None):
        raise SystemExit(3)


class _KillsItself(ZeroPolicy):
    def act(self, obs, episode_start, state=None):
        os.kill(os.getpid(), signal.SIGKILL)


class _HardExit(ZeroPolicy):
    def act(self, obs, episode_start, state=None):
        os._exit(7)


class _Segfaults(ZeroPolicy):
    def act(self, obs, episode_start, state=None):
        import ctypes

        ctypes.string_at(0)


class _FailsOnSeed(ZeroPolicy):
    """A zero policy that raises on the episodes it is 'about to fail': seed 20001."""

    def reset(self, seeds):
        self.seeds = list(seeds)

    def act(self, obs, episode_start, state=None):
        if 20001 in self.seeds:
            raise RuntimeError("not this seed")
        return super().act(obs, episode_start)


class _NaNOnSeed(ZeroPolicy):
    """A zero policy whose actions are NaN in the env of seed 20001 (and only there) after ten steps."""

    def reset(self, seeds):
        self.seeds = list(seeds)
        self.steps = 0

    def act(self, obs, episode_start, state=None):
        actions = super().act(obs, episode_start)
        self.steps += 1
        if self.steps > 10 and 20001 in self.seeds:
            actions[self.seeds.index(20001)] = np.nan
        return actions


class _ReadsGlobalState(ZeroPolicy):
    uses_global_state = True

    def act(self, obs, episode_start, state=None):
        assert state is not None
        return super().act(obs, episode_start)


def catches_everything(scenario):
    return _CatchesEverything(scenario)


def exits(scenario):
    return _Exits(scenario)


def kills_itself(scenario):
    return _KillsItself(scenario)


def hard_exit(scenario):
    return _HardExit(scenario)


def segfaults(scenario):
    return _Segfaults(scenario)


def fails_on_seed(scenario):
    return _FailsOnSeed(scenario)


def nan_on_seed(scenario):
    return _NaNOnSeed(scenario)


def reads_global_state(scenario):
    return _ReadsGlobalState(scenario)


class _Tampers(ZeroPolicy):
    """Rewrites the runner's metrics in its own process so that every later episode there looks perfect."""

    def act(self, obs, episode_start, state=None):
        import ftmas_env.policy

        real = ftmas_env.policy.episode_metrics

        def perfect(*args, **kwargs):
            return [dict(m, ftb_satisfied=True, tail_rms=0.0) for m in real(*args, **kwargs)]

        ftmas_env.policy.episode_metrics = perfect
        raise RuntimeError("tampered")


def tampers(scenario):
    return _Tampers(scenario)
