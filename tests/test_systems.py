import numpy as np
import pytest

from ftmas_env.errors import ModelError
from ftmas_env.systems import AgentModel, Leader, is_detectable, is_stabilizable

A_STABLE = -np.eye(2)
B1 = [[0.0], [1.0]]
C1 = [[1.0, 0.0]]
F1 = [[0.0], [1.0]]
PHI1 = [[0.0]]


def test_valid_model_has_dimensions():
    m = AgentModel(A=[[0, 1], [0, 0]], B=B1, C=C1, F=F1, Phi=PHI1)
    assert (m.n, m.m, m.p, m.r) == (2, 1, 1, 1)
    with pytest.raises(ValueError):
        m.A[0, 0] = 5.0  # matrices are read-only


@pytest.mark.parametrize("kwargs, match", [
    (dict(A=np.zeros((2, 3))), "square"),
    (dict(B=[[1.0], [0.0], [0.0]]), "B has shape"),
    (dict(C=[[1.0, 0.0, 0.0]]), "C has shape"),
    (dict(F=[[1.0]]), "F has shape"),
    (dict(Phi=np.eye(2)), "Phi has shape"),
    (dict(A=[[np.nan, 0], [0, 0]]), "NaN"),
    (dict(A="abc"), "real numeric"),
])
def test_shape_errors(kwargs, match):
    args = dict(A=A_STABLE, B=B1, C=C1, F=F1, Phi=PHI1) | kwargs
    with pytest.raises(ModelError, match=match):
        AgentModel(**args)


def test_assumption_1_violations():
    # unstable mode at +1 in x1 that the input (entering x2 only, decoupled) cannot reach
    A = [[1.0, 0.0], [0.0, -1.0]]
    with pytest.raises(ModelError, match="not stabilizable"):
        AgentModel(A=A, B=B1, C=[[1.0, 0.0]], F=F1, Phi=PHI1)
    with pytest.raises(ModelError, match="not detectable"):
        AgentModel(A=A, B=[[1.0], [0.0]], C=[[0.0, 1.0]], F=F1, Phi=PHI1)
    with pytest.raises(ModelError, match="rank B"):
        AgentModel(A=A_STABLE, B=[[1.0, 2.0], [1.0, 2.0]], C=C1, F=F1, Phi=PHI1)
    with pytest.raises(ModelError, match="rank C"):
        AgentModel(A=A_STABLE, B=B1, C=[[1.0, 0.0], [2.0, 0.0]], F=F1, Phi=PHI1)
    # the same matrices are accepted when the check is switched off
    AgentModel(A=A, B=B1, C=[[1.0, 0.0]], F=F1, Phi=PHI1, check_assumptions=False)


def test_pbh_tests_on_known_pairs():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])  # double integrator
    assert is_stabilizable(A, np.array([[0.0], [1.0]]))
    assert not is_stabilizable(A, np.array([[1.0], [0.0]]))
    assert is_detectable(A, np.array([[1.0, 0.0]]))
    assert not is_detectable(A, np.array([[0.0, 1.0]]))
    # a stable unobservable mode is still detectable
    assert is_detectable(np.diag([-1.0, 0.5]), np.array([[0.0, 1.0]]))


def test_leader_generators_reproduce_their_signals():
    from scipy.linalg import expm

    t = 2.7
    ldr = Leader.sinusoid([0.3, -0.7], omega=2.0)
    v = expm(ldr.S * t) @ ldr.v0
    assert np.allclose(ldr.gamma(v)[0], [np.sin(2 * t), np.cos(2 * t)])
    assert np.isclose(ldr.input_matrix @ v, 0.3 * np.sin(2 * t) - 0.7 * np.cos(2 * t))
    ramp = Leader.ramp([1.5, 0.2])
    assert np.isclose(ramp.input_matrix @ (expm(ramp.S * t) @ ramp.v0), 1.5 + 0.2 * t)
    const = Leader.constant([0.4, -0.1])
    assert np.allclose(const.input_matrix @ (expm(const.S * t) @ const.v0), [0.4, -0.1])


def test_leader_shape_errors():
    with pytest.raises(ModelError, match="theta0"):
        Leader(S=[[0.0, 1.0], [-1.0, 0.0]], v0=[0.0, 1.0], gamma_map=np.eye(2)[None], theta0=[1.0])
    with pytest.raises(ModelError, match="v0"):
        Leader(S=[[0.0, 1.0], [-1.0, 0.0]], v0=[0.0], gamma_map=np.eye(2)[None], theta0=[1.0, 1.0])
