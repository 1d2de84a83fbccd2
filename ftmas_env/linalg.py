"""The numerical primitives the engine, the rewards, the baselines and the learned interfaces share: the exact
zero-order-hold pair of a linear system (of one system, or of a stack of them), and a matrix product whose rows do
not depend on the batch."""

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
    """ZOH pair (Ad, Bd) = (e^{A dt}, int_0^dt e^{A s} ds B) from expm([[A, B], [0, 0]] dt), for A (n, n) and B (n, m)
    (scipy's ``expm``), or for a stack A (..., n, n), B (..., n, m) (``expm_stack``)."""
    n, m = B.shape[-2:]
    M = np.zeros((*A.shape[:-2], n + m, n + m))
    M[..., :n, :n] = A
    M[..., :n, n:] = B
    E = expm(M * dt) if M.ndim == 2 else expm_stack(M * dt)
    return E[..., :n, :n], E[..., :n, n:]


#: Higham's (2005) coefficients of the degree-13 Pade approximant of e^X, and the 1-norm up to which it is accurate to
#: double precision
PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
          10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0)
THETA13 = 5.371920351148152


def expm_stack(X: np.ndarray) -> np.ndarray:
    """e^X of each matrix of a stack X (..., k, k), by scaling and squaring with the degree-13 Pade approximant
    (Higham 2005, the algorithm of scipy's ``expm`` without its lower degrees), vectorized over the stack: scipy's
    ``expm`` loops over a stack in Python (about 0.15 ms a matrix). Each matrix's scaling is its own, so its result
    does not depend on the rest of the stack."""
    k = X.shape[-1]
    norms = np.abs(X).sum(axis=-2).max(axis=-1)  # 1-norms (...,)
    squarings = np.maximum(0, np.ceil(np.log2(np.maximum(norms, 1e-300) / THETA13))).astype(int)
    A = X / (2.0 ** squarings)[..., None, None]
    b, eye = PADE13, np.eye(k)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    E = np.linalg.solve(V - U, V + U)
    for step in range(int(squarings.max(initial=0))):
        more = squarings > step
        E[more] = E[more] @ E[more]
    return E
