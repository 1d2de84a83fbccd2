"""Rank checks scale with the matrices."""


import numpy as np
import pytest

from ftmas_env.errors import ModelError
from ftmas_env.systems import AgentModel, is_stabilizable

# ----- 7. rank checks scale with the matrices ------------------------------------------------------------


def test_rank_checks_do_not_depend_on_units():
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1e-9]])
    assert is_stabilizable(A, B) and is_stabilizable(A * 1e6, B) and not is_stabilizable(A, np.zeros((3, 1)))
    model = AgentModel(A=A, B=B, C=[[1e-9, 0.0, 0.0]], F=np.zeros((3, 1)), Phi=[[0.0]])
    assert model.n == 3
    with pytest.raises(ModelError, match="not stabilizable"):
        AgentModel(A=np.diag([1.0, 2.0]), B=[[1.0], [0.0]], C=np.eye(2), F=np.zeros((2, 1)), Phi=[[0.0]])
