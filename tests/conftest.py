import numpy as np
import pytest

import ftmas_env


@pytest.fixture
def paper():
    return ftmas_env.get_scenario("paper-v0")


def zero_actions(env):
    return {agent: np.zeros(env.action_space(agent).shape, dtype=np.float32) for agent in env.agents}


# The large-N generators at a small N to keep the tests quick.
SMALL_OVERRIDES = {"paper-large-v0": {"n_agents": 30}, "chain3-large-v0": {"n_agents": 30}}
