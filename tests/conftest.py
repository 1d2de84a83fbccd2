import numpy as np
import pytest

import ftmas_env


@pytest.fixture(autouse=True, scope="session")
def _sb3_log_folder(tmp_path_factory):
    """stable-baselines3's ``learn`` without a log folder makes an empty SB3-<date> folder in the system's temporary
    folder (its ``configure``); the tests' models log into the session's temporary folder instead."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3")))
        yield


@pytest.fixture
def paper():
    return ftmas_env.get_scenario("paper-v0")


def zero_actions(env):
    return {agent: np.zeros(env.action_space(agent).shape, dtype=np.float32) for agent in env.agents}


# The large-N generators at a small N to keep the tests quick.
SMALL_OVERRIDES = {"paper-large-v0": {"n_agents": 30}, "chain3-large-v0": {"n_agents": 30}}
