"""The two numerical primitives the engine, the rewards, the baselines and the learned interfaces share: the
exact zero-order-hold pair of a linear system, and a matrix product whose rows do not depend on the batch."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm


def rowwise_matmul(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """X (..., j) @ M (j, k), each row computed on its own: the result of a row does not depend on how many
    rows there are. A plain ``X @ M`` hands all rows to one BLAS call, whose blocking makes a row's last
    bits depend on the batch size; a stack of one-row products does not. This is what makes an env's
    trajectory bit-identical whether it runs alone or in a batch."""
    return (X[..., None, :] @ M)[..., 0, :]


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH pair (Ad, Bd) = (e^{A dt}, int_0^dt e^{A s} ds B) from expm([[A, B], [0, 0]] dt), for A (..., n, n) and
    B (..., n, m): a stack of pairs is discretized pair by pair."""
    n, m = B.shape[-2:]
    M = np.zeros((*A.shape[:-2], n + m, n + m))
    M[..., :n, :n] = A
    M[..., :n, n:] = B
    E = expm(M * dt)
    return E[..., :n, :n], E[..., :n, n:]
