"""Control design of Xu et al. (Symmetry 2025, 17, 2061): the LMIs, the gains and the certified bounds.

Pure functions of the agent model, the topology and the FTB spec (no env code). Every matrix a solver
returns is verified afterwards by eigenvalues; what fails verification raises DesignInfeasibleError.

Observer (Theorem 1):      LMI (12)  A^T P1 + P1 A - kappa C^T C + I < 0, P1 > 0;  G = 1/2 P1^{-1} C^T (20)
                            (kappa = 1 is the paper's LMI; the adaptive gain m_i reaches kappa / lambda_min(H))
Sliding mode (Theorem 2):  LMIs (39)-(41) in Q2 = P2^{-1}, Q3 = P3^{-1}, mu1, mu2 for fixed alpha and L;
                            K = -B^T P2 (42); the controller uses L = B^T P2^{-1} (Theorem 3).
Bounds:                     d1 condition (31), observer settling bound T1 (32), reaching time (Theorem 3),
                            each in the printed form and in the corrected form of docs/MODEL.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import cvxpy as cp
import numpy as np

from ftmas_env.errors import DesignInfeasibleError, OptionError
from ftmas_env.graphs import Topology
from ftmas_env.rewards import FTBSpec
from ftmas_env.systems import AgentModel
from ftmas_env.validation import real_number

SOLVERS = ("CLARABEL", "SCS")
#: Options of a solver the caller names: SCS at its default accuracy (1e-4) returns points of these LMIs that
#: fail verification, or none, where Clarabel certifies a design.
SOLVER_OPTIONS = {"SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 20_000}}
#: Options of SCS as Clarabel's fallback: bounded, as an unverifiable answer is rejected anyway (the designs of
#: the registered scenarios are made with them).
FALLBACK_OPTIONS = {"SCS": {"max_iters": 2000}}
CACHE_SIZE = 64  # designs (and sliding-mode problems) kept per process, the most recently used
LMI_MARGIN = 1e-6  # every strict LMI "X < 0" is solved as X <= -LMI_MARGIN I and verified as lambda_max(X) < 0


class _BoundedCache(OrderedDict):
    """A dict that keeps the ``maxsize`` most recently used entries."""

    def __init__(self, maxsize: int):
        super().__init__()
        self.maxsize = maxsize

    def get_recent(self, key):
        if key in self:
            self.move_to_end(key)
            return self[key]
        return None

    def put(self, key, value) -> None:
        self[key] = value
        self.move_to_end(key)
        while len(self) > self.maxsize:
            self.popitem(last=False)


# ----- results ------------------------------------------------------------------------------------
def _jsonable(value):
    if isinstance(value, _Result):
        return value.to_dict()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


class _Result:
    """Frozen result with ``to_dict`` / ``to_json`` (arrays as nested lists).

    Results are shared through the design cache, so they are read-only all the way down: arrays are
    not writeable and mappings are read-only views.
    """

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value = np.array(value)
                value.setflags(write=False)
                object.__setattr__(self, f.name, value)
            elif isinstance(value, dict):
                object.__setattr__(self, f.name, MappingProxyType(dict(value)))

    def __getstate__(self) -> dict:
        return {k: dict(v) if isinstance(v, MappingProxyType) else v for k, v in self.__dict__.items()}

    def __setstate__(self, state: dict) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)
        self.__post_init__()

    def to_dict(self) -> dict:
        return {f.name: _jsonable(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


@dataclass(frozen=True, eq=False)
class ObserverDesign(_Result):
    """P1 (n, n) > 0 and G = 1/2 P1^{-1} C^T (n, p) of Theorem 1; lmi_max_eig = lambda_max of LMI (12)."""

    P1: np.ndarray
    G: np.ndarray
    kappa: float
    lmi_max_eig: float
    condition_number: float
    solver: str


@dataclass(frozen=True, eq=False)
class SlidingModeDesign(_Result):
    """Theorem 2 for one alpha: P2, P3, mu1, mu2, K = -B^T P2, L = B^T P2^{-1}, the smallest certified c2.

    ``lmi_max_eig`` holds lambda_max of (39) (with the L the controller uses), (40) and (41) (at c2).
    ``mu_term`` = mu (T - T1), the parameter-error term of (55) kept in (41).
    """

    P2: np.ndarray
    P3: np.ndarray
    mu1: float
    mu2: float
    K: np.ndarray
    L: np.ndarray
    alpha: float
    c2: float
    mu_term: float
    lmi_max_eig: dict
    solver: str


# ----- helpers --------------------------------------------------------------------------------------
def _sym(X: np.ndarray) -> np.ndarray:
    return (X + X.T) / 2


def max_eig(X: np.ndarray) -> float:
    """lambda_max of the symmetric part of X.

    Parameters
    ----------
    X : array_like (k, k)
        A square matrix (an LMI's left-hand side).

    Returns
    -------
    float
        The largest eigenvalue of (X + X^T) / 2: an LMI X < 0 holds iff it is negative.
    """
    return float(np.linalg.eigvalsh(_sym(np.asarray(X, dtype=float)))[-1])


class _ProvenInfeasible(DesignInfeasibleError):
    """A solver's certificate (status "infeasible") that an LMI has no solution."""


def _solve(problem: cp.Problem, lmi: str, solver: str | None) -> str:
    """Solve with the named solver (SOLVER_OPTIONS), else Clarabel with SCS as the fallback (FALLBACK_OPTIONS)
    when Clarabel fails to return a point (a clear "infeasible" from Clarabel is final). An inaccurate optimum
    is returned too: every caller verifies the point by eigenvalues, which is what decides. Returns the
    solver used; _ProvenInfeasible on a certificate of infeasibility, DesignInfeasibleError on anything
    else (a solver error, an inaccurate status), which proves nothing."""
    tried, options = [], SOLVER_OPTIONS if solver else FALLBACK_OPTIONS
    for name in ([solver] if solver else SOLVERS):
        try:
            with warnings.catch_warnings():  # "solution may be inaccurate": the verification decides
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=name, **options.get(name, {}))
        except cp.error.SolverError as exc:
            tried.append(f"{name}: {exc}")
            continue
        tried.append(f"{name}: status {problem.status}")
        if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return name
        if problem.status == cp.INFEASIBLE:
            raise _ProvenInfeasible(f"{lmi} is infeasible ({'; '.join(tried)})")
    raise DesignInfeasibleError(f"{lmi}: no solver returned a point ({'; '.join(tried)}), which is no proof of "
                                f"infeasibility{_hint(solver)}")


def _hint(solver: str | None, message: str = "") -> str:
    """The advice after a failure that proves nothing, unless ``message`` has it: Clarabel, where it was not
    tried."""
    hint = "; Clarabel certifies these LMIs more reliably: give solver=None or 'CLARABEL'"
    return hint if solver == "SCS" and hint not in message else ""


def _no_solution(what: str, failures: list, solver: str | None, cause: str = "") -> DesignInfeasibleError:
    """The error of a search whose every try failed: ``what`` is infeasible if each failure is a solver's
    certificate (then ``cause`` says why it may be), else nothing is proven (an inaccurate status, a solver
    error or a point that fails verification)."""
    solvers = ", ".join([solver] if solver else SOLVERS)
    unproven = sum(not isinstance(f, _ProvenInfeasible) for f in failures)
    if not unproven:
        return _ProvenInfeasible(f"{what}: infeasible (solvers {solvers}){cause}")
    last = str(failures[-1])
    return DesignInfeasibleError(f"{what}: no verified solution (solvers {solvers}), which is no proof of "
                                 f"infeasibility: {unproven} of {len(failures)} tries failed in the solver or in "
                                 f"verification (the last: {last}){_hint(solver, last)}")


def _verify(lmi: str, value: float, solver: str, what: str = "lambda_max") -> None:
    if not value < 0:
        raise DesignInfeasibleError(f"{lmi}: the solver {solver} returned a point that fails verification "
                                    f"({what} = {value:.3e} is not < 0)")


# ----- observer (Theorem 1) -------------------------------------------------------------------------
def lmi12(A: np.ndarray, C: np.ndarray, P1: np.ndarray, kappa: float = 1.0) -> np.ndarray:
    """Left side of LMI (12): A^T P1 + P1 A - kappa C^T C + I (evaluated with the symmetric part of P1).

    Parameters
    ----------
    A : ndarray (n, n)
    C : ndarray (p, n)
    P1 : ndarray (n, n)
        The candidate; its symmetric part is used.
    kappa : float
        The scale of C^T C (1 = the paper).

    Returns
    -------
    ndarray (n, n)
        The left-hand side; (12) holds iff its ``max_eig`` is negative.
    """
    P = _sym(P1)
    return A.T @ P + P @ A - kappa * C.T @ C + np.eye(A.shape[0])


KAPPA_LADDER = (1.0, 10.0, 100.0, 1000.0)


def design_observer(agent: AgentModel, kappa: float | None = None, solver: str | None = None,
                    max_condition: float = 1e6) -> ObserverDesign:
    """Best-conditioned P1 of LMI (12): the smallest kappa_P = lambda_max/lambda_min found by bisection.

    A bare trace minimization drives lambda_min(P1) to zero and G = 1/2 P1^{-1} C^T to huge values;
    bounding the condition number keeps G moderate.

    Parameters
    ----------
    agent : AgentModel
        The follower model; (A, C) is used.
    kappa : float >= 1 or None
        Scales C^T C in (12) (1 = the paper). None: the first feasible value of KAPPA_LADDER (LMI (12) with
        kappa = 1 is infeasible for some detectable pairs, e.g. integrator chains measured by position).
    solver : str or None
        A cvxpy solver of SOLVERS; None tries them in turn.
    max_condition : float
        The largest condition number of P1 searched.

    Returns
    -------
    ObserverDesign
        P1 (n, n) > 0, G = 1/2 P1^{-1} C^T (n, p), kappa, the verified lambda_max of (12) and cond(P1).

    Raises
    ------
    DesignInfeasibleError
        No verified solution (infeasible, or every solver's point failed the eigenvalue check).
    OptionError
        kappa < 1.
    """
    if kappa is None:
        errors = []
        for k in KAPPA_LADDER:
            try:
                return design_observer(agent, k, solver, max_condition)
            except DesignInfeasibleError as exc:
                errors.append(exc)
        proven = all(isinstance(e, _ProvenInfeasible) for e in errors)
        raise (_ProvenInfeasible if proven else DesignInfeasibleError)(
            f"LMI (12) {'is infeasible for every' if proven else 'has no verified solution for any'} kappa in "
            f"{KAPPA_LADDER}: {errors[-1]}")
    A, C = agent.A, agent.C
    n = agent.n
    if kappa < 1:
        raise OptionError(f"kappa must be >= 1 (the adaptive gain only grows), got {kappa}")
    P = cp.Variable((n, n), symmetric=True)
    s = cp.Variable()
    cond = cp.Parameter(nonneg=True)
    cons = [A.T @ P + P @ A - kappa * C.T @ C + np.eye(n) << -LMI_MARGIN * np.eye(n),
            P >> s * np.eye(n), P << cond * s * np.eye(n), s >= LMI_MARGIN]
    problem = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    failures = []

    def feasible(c: float) -> bool:
        cond.value = c
        try:
            used = _solve(problem, "LMI (12)", solver)
        except DesignInfeasibleError as exc:
            failures.append(exc)
            return False
        margin, low = max_eig(lmi12(A, C, P.value, kappa)), np.linalg.eigvalsh(_sym(P.value))[0]
        if not (margin < 0 and low > 0):
            failures.append(DesignInfeasibleError(f"the point of {used} fails verification (lambda_max = "
                                                  f"{margin:.3e}, lambda_min(P1) = {low:.3e})"))
        return margin < 0 and low > 0

    lo, hi = 1.0, min(1e3, max_condition)
    while not feasible(hi) and hi < max_condition:
        lo, hi = hi, min(hi * 1e3, max_condition)
    if not feasible(hi):
        raise _no_solution(f"LMI (12) A^T P1 + P1 A - {kappa:g} C^T C + I < 0 with cond(P1) <= {max_condition:g}",
                           failures, solver, ": (A, C) may be undetectable; a larger kappa may help")
    for _ in range(12):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    feasible(hi * 1.05)
    used = _solve(problem, "LMI (12)", solver)
    P1 = _sym(P.value)
    eig = np.linalg.eigvalsh(P1)
    _verify("LMI (12) (P1 > 0)", -eig[0], used, "-lambda_min(P1)")
    margin = max_eig(lmi12(A, C, P1, kappa))
    _verify("LMI (12)", margin, used)
    return ObserverDesign(P1=P1, G=0.5 * np.linalg.solve(P1, C.T), kappa=float(kappa), lmi_max_eig=margin,
                          condition_number=float(eig[-1] / eig[0]), solver=used)


# ----- sliding mode (Theorem 2) ---------------------------------------------------------------------
def unmatched_projector(B: np.ndarray, L: np.ndarray) -> np.ndarray:
    """I - B (L B)^{-1} L: the part of a disturbance the sliding mode cannot reject (eq. 38).

    Parameters
    ----------
    B : ndarray (n, m)
        The input matrix.
    L : ndarray (m, n)
        The sliding-surface matrix.

    Returns
    -------
    ndarray (n, n)
        The projector.

    Raises
    ------
    DesignInfeasibleError
        L B is singular.
    """
    LB = L @ B
    if abs(np.linalg.det(LB)) < 1e-12:
        raise DesignInfeasibleError("L B is singular: choose L with L B nonsingular (e.g. L = B^T X, X > 0)")
    return np.eye(B.shape[0]) - B @ np.linalg.solve(LB, L)


def lmi39(agent: AgentModel, Q2, Q3, alpha: float, L: np.ndarray):
    """Left side of (39) in Q2 = P2^{-1}, Q3 = P3^{-1} (numpy arrays or cvxpy expressions).

    Parameters
    ----------
    agent : AgentModel
        A, B, F and Phi are used.
    Q2 : ndarray (n, n) or cvxpy expression
    Q3 : ndarray (r, r) or cvxpy expression
    alpha : float
        The decay rate, 1/s.
    L : ndarray (m, n)
        The sliding-surface matrix (through ``unmatched_projector``).

    Returns
    -------
    ndarray or cvxpy expression (n + r, n + r)
        The block matrix [[Q2 A^T + A Q2 - B B^T - alpha Q2, E Q3], [(E Q3)^T, Q3 Phi^T + Phi Q3 - alpha Q3]],
        E = (I - B (L B)^{-1} L) F.
    """
    A, B, F, Phi = agent.A, agent.B, agent.F, agent.Phi
    E = unmatched_projector(B, L) @ F
    top = Q2 @ A.T + A @ Q2 - B @ B.T - alpha * Q2
    bottom = Q3 @ Phi.T + Phi @ Q3 - alpha * Q3
    if isinstance(Q2, np.ndarray):
        return np.block([[top, E @ Q3], [(E @ Q3).T, bottom]])
    return cp.bmat([[top, E @ Q3], [(E @ Q3).T, bottom]])


def lmi41(c1: float, c2: float, delta: float, mu1: float, mu2: float, decay: float, mu_term: float) -> np.ndarray:
    """(41) with the mu (T - T1) term of (55): [[-decay c2/2 + mu_term, sqrt c1, sqrt delta], ...] < 0.

    Parameters
    ----------
    c1, c2, delta : float
        The FTB bounds.
    mu1, mu2 : float
        The multipliers of (40).
    decay : float
        exp(-alpha (T - T1)).
    mu_term : float
        mu (T - T1), kept from (55).

    Returns
    -------
    ndarray (3, 3)
        The left-hand side; (41) holds iff its ``max_eig`` is negative.
    """
    return np.array([[-decay * c2 / 2 + mu_term, math.sqrt(c1), math.sqrt(delta)],
                     [math.sqrt(c1), -mu1, 0.0], [math.sqrt(delta), 0.0, -mu2]])


class _SlidingProblem:
    """(39)-(41) for a fixed L as one parametrized cvxpy problem (compiled once, re-solved per alpha)."""

    def __init__(self, agent: AgentModel, ftb: FTBSpec, L: np.ndarray):
        n, r = agent.n, agent.r
        Rinv = np.linalg.inv(ftb.R)
        self.Q2 = Q2 = cp.Variable((n, n), symmetric=True)
        self.Q3 = Q3 = cp.Variable((r, r), symmetric=True)
        self.mu1, self.mu2, self.c2 = mu1, mu2, c2 = cp.Variable(), cp.Variable(), cp.Variable()
        self.alpha = cp.Parameter(nonneg=True)
        self.decay, self.mu_term = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
        eps = LMI_MARGIN
        sc1, sd = math.sqrt(ftb.c1), math.sqrt(ftb.delta)
        c41 = cp.bmat([[-self.decay * c2 / 2 + self.mu_term, sc1, sd], [sc1, -mu1, 0.0], [sd, 0.0, -mu2]])
        cons = [
            lmi39(agent, Q2, Q3, self.alpha, L) << -eps * np.eye(n + r),
            mu1 * Rinv - Q2 << -eps * np.eye(n), Q2 - 2 * Rinv << -eps * np.eye(n),
            mu2 * np.eye(r) - Q3 << -eps * np.eye(r), c41 << -eps * np.eye(3), mu1 >= eps, mu2 >= eps,
        ]
        self.problem = cp.Problem(cp.Minimize(c2), cons)


def _check_sliding(agent, ftb, Q2, Q3, mu1, mu2, c2, alpha, decay, mu_term, L) -> dict:
    Rinv = np.linalg.inv(ftb.R)
    return {
        "(39)": max_eig(lmi39(agent, Q2, Q3, alpha, L)),
        "(40)": max(max_eig(mu1 * Rinv - Q2), max_eig(Q2 - 2 * Rinv), max_eig(mu2 * np.eye(agent.r) - Q3)),
        "(41)": max_eig(lmi41(ftb.c1, c2, ftb.delta, mu1, mu2, decay, mu_term)),
        "P2 > 0 (-lambda_min)": -float(np.linalg.eigvalsh(Q2)[0]),
        "P3 > 0 (-lambda_min)": -float(np.linalg.eigvalsh(Q3)[0]),
    }


_PROBLEMS = _BoundedCache(CACHE_SIZE)


def _sliding_problem(agent: AgentModel, ftb: FTBSpec, L: np.ndarray) -> _SlidingProblem:
    """The compiled problem for (agent, ftb, L), reused across alphas."""
    key = _fingerprint(agent.A, agent.B, agent.F, agent.Phi, ftb.R, [ftb.c1, ftb.delta], L)
    problem = _PROBLEMS.get_recent(key)
    if problem is None:
        problem = _SlidingProblem(agent, ftb, L)
        _PROBLEMS.put(key, problem)
    return problem


def _fingerprint(*parts) -> bytes:
    """Hash of arrays, numbers and strings with their dtypes and shapes (None hashes as itself)."""
    h = hashlib.sha256()
    for part in parts:
        if part is None or isinstance(part, str):
            h.update(repr(part).encode())
            continue
        arr = np.ascontiguousarray(part)
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.digest()




def design_sliding_mode(agent: AgentModel, ftb: FTBSpec, alpha: float, T1: float = 0.0, mu: float = 0.0,
                        L: np.ndarray | None = None, solver: str | None = None) -> SlidingModeDesign:
    """Theorem 2 at one alpha: minimize c2 subject to (39)-(41) with L fixed (default B^T), then verify.

    The term mu (T - T1) is kept in (41), which the paper drops in (56), so that the certificate is
    sufficient. The returned L is the one the controller uses, B^T P2^{-1}; (39) is re-checked with it and,
    if it fails, re-solved with it fixed.

    Parameters
    ----------
    agent : AgentModel
        The follower model (A, B, F, Phi).
    ftb : FTBSpec
        c1, delta, T and R of the bound; its c2 is not used (it is minimized).
    alpha : float > 0
        The decay rate of (39)-(41), 1/s.
    T1 : float in [0, T)
        The switch time, s: the certificate covers [T1, T].
    mu : float >= 0
        Bound on ||theta(T1) - 1 (x) theta0||^2 ||Gamma0||^2, eq. (55).
    L : ndarray (m, n) or None
        The sliding-surface matrix held fixed while solving (None: B^T).
    solver : str or None
        A cvxpy solver of SOLVERS; None tries them in turn.

    Returns
    -------
    SlidingModeDesign
        P2, P3, mu1, mu2, K = -B^T P2, L = B^T P2^{-1}, alpha, the smallest certified c2 and the verified
        lambda_max of each LMI.

    Raises
    ------
    DesignInfeasibleError
        No solution, or its point fails verification with L = B^T P2^{-1}.
    OptionError
        alpha <= 0 or T1 outside [0, T).
    """
    if not alpha > 0:
        raise OptionError(f"alpha must be > 0, got {alpha}")
    if not 0 <= T1 < ftb.T:
        raise OptionError(f"T1 must lie in [0, T) = [0, {ftb.T}), got {T1}")
    L_fixed = agent.B.T.copy() if L is None else np.asarray(L, dtype=float)
    decay, mu_term = math.exp(-alpha * (ftb.T - T1)), mu * (ftb.T - T1)
    for _ in range(3):
        prob = _sliding_problem(agent, ftb, L_fixed)
        prob.alpha.value, prob.decay.value, prob.mu_term.value = alpha, decay, mu_term
        used = _solve(prob.problem, f"LMIs (39)-(41) at alpha = {alpha:g}", solver)
        Q2v, Q3v = _sym(prob.Q2.value), _sym(prob.Q3.value)
        mu1, mu2, c2 = float(prob.mu1.value), float(prob.mu2.value), float(prob.c2.value)
        L_ctrl = agent.B.T @ Q2v  # L = B^T P2^{-1}
        checks = _check_sliding(agent, ftb, Q2v, Q3v, mu1, mu2, c2, alpha, decay, mu_term, L_ctrl)
        if all(v < 0 for v in checks.values()) or checks["(39)"] < 0:
            P2 = _sym(np.linalg.inv(Q2v))
            if not all(v < 0 for v in checks.values()):
                break  # (40)/(41) do not depend on L: another L would not help
            return SlidingModeDesign(P2=P2, P3=_sym(np.linalg.inv(Q3v)), mu1=mu1, mu2=mu2, K=-agent.B.T @ P2,
                                     L=L_ctrl, alpha=float(alpha), c2=c2, mu_term=mu_term, lmi_max_eig=checks,
                                     solver=used)
        L_fixed = L_ctrl
    bad = {k: v for k, v in checks.items() if not v < 0}
    raise DesignInfeasibleError(f"LMIs (39)-(41) at alpha = {alpha:g}: the solution of {used} fails verification "
                                f"with L = B^T P2^{{-1}}: {bad}{_hint(solver)}")


def certify_c2(agent: AgentModel, ftb: FTBSpec, T1: float = 0.0, mu: float = 0.0,
               alphas: np.ndarray | None = None, solver: str | None = None) -> SlidingModeDesign:
    """The smallest certified c2 over alpha: a log grid (default 1e-3 .. 1) refined by golden section.

    Parameters
    ----------
    agent, ftb, T1, mu, solver
        As for ``design_sliding_mode``; ``ftb.c2`` is not used (see ``check_c2`` for a given c2).
    alphas : ndarray or None
        The grid of alpha (1/s) searched before the refinement; None: 13 points from 1e-3 to 1.

    Returns
    -------
    SlidingModeDesign
        The design of the alpha with the smallest c2.

    Raises
    ------
    DesignInfeasibleError
        No alpha of the grid gives a verified design.
    """
    grid = np.geomspace(1e-3, 1.0, 13) if alphas is None else np.asarray(alphas, dtype=float)
    results, failures = {}, []
    for a in grid:
        try:
            results[float(a)] = design_sliding_mode(agent, ftb, float(a), T1, mu, solver=solver)
        except DesignInfeasibleError as exc:
            failures.append(exc)
    if not results:
        raise _no_solution(f"LMIs (39)-(41) at each alpha in [{grid[0]:g}, {grid[-1]:g}]", failures, solver)
    best = min(results.values(), key=lambda d: d.c2)
    keys = sorted(results)
    i = keys.index(best.alpha)
    lo, hi = math.log(keys[max(i - 1, 0)]), math.log(keys[min(i + 1, len(keys) - 1)])
    golden = (math.sqrt(5) - 1) / 2
    for _ in range(8 if hi > lo else 0):
        a1, a2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
        trial = []
        for la in (a1, a2):
            try:
                trial.append(design_sliding_mode(agent, ftb, math.exp(la), T1, mu, solver=solver))
            except DesignInfeasibleError:
                trial.append(None)
        c_a1 = trial[0].c2 if trial[0] else math.inf
        c_a2 = trial[1].c2 if trial[1] else math.inf
        best = min([best] + [t for t in trial if t], key=lambda d: d.c2)
        lo, hi = (lo, a2) if c_a1 <= c_a2 else (a1, hi)
    return best


def check_c2(design: SlidingModeDesign, ftb: FTBSpec, T1: float = 0.0) -> tuple[bool, float]:
    """Whether ftb.c2 is certified by ``design``: LMI (41) at c2 = ftb.c2.

    Parameters
    ----------
    design : SlidingModeDesign
        mu1, mu2, alpha and the mu term of a Theorem 2 design.
    ftb : FTBSpec
        c1, c2, delta and T of the bound to certify.
    T1 : float
        The switch time, s.

    Returns
    -------
    (bool, float)
        Whether (41) holds (its lambda_max < 0), and that lambda_max.
    """
    value = max_eig(lmi41(ftb.c1, ftb.c2, ftb.delta, design.mu1, design.mu2,
                          math.exp(-design.alpha * (ftb.T - T1)), design.mu_term))
    return value < 0, value


# ----- bounds -----------------------------------------------------------------------------------------
def observer_V1_bound(P1: np.ndarray, topology: Topology, halfwidth: float, n: int) -> float:
    """sup V1(0) = e^(0)^T (H (x) P1) e^(0) when x^_i(0) - x_0(0) lies in [-halfwidth, halfwidth]^n.

    Parameters
    ----------
    P1 : ndarray (n, n)
        The observer's Lyapunov matrix of LMI (12).
    topology : Topology
        The graph; H = L + G is its leader-augmented Laplacian.
    halfwidth : float
        Half-width of the box of the initial estimate errors x^_i(0) - x_0(0).
    n : int
        The state dimension.

    Returns
    -------
    float
        lambda_max(H) lambda_max(P1) N n halfwidth^2.
    """
    _, h_max = topology.eigenvalues_H()
    return h_max * float(np.linalg.eigvalsh(_sym(P1))[-1]) * topology.n_agents * n * halfwidth**2


def _eigs(P1: np.ndarray, topology: Topology) -> tuple[float, float, float, float]:
    h_min, h_max = topology.eigenvalues_H()
    eig = np.linalg.eigvalsh(_sym(P1))
    return h_min, h_max, float(eig[0]), float(eig[-1])


def d1_condition(P1: np.ndarray, topology: Topology, agent: AgentModel, V1_0: float, m_tilde: float,
                 theta_tilde: float, gamma_norm: float = 1.0, form: str = "corrected") -> float:
    """Lower bound on d1 of (31): (m~ h1 V1(0)^{1/2} + h2) / k, with k = lambda_min(H) lambda_min(P1).

    h1 = lambda_max(H^2) lambda_max(C^T C) / k, h2 = theta~ ||Gamma0 B^T|| lambda_max(H) lambda_max(P1) / lambda_min(H).

    Parameters
    ----------
    P1 : ndarray (n, n)
        The observer's Lyapunov matrix.
    topology : Topology
        The graph (H = L + G).
    agent : AgentModel
        B and C are used.
    V1_0 : float
        A bound on V1(0) (``observer_V1_bound``).
    m_tilde, theta_tilde : float
        Bounds on the adaptive gain's error and on ||theta_i - theta0||.
    gamma_norm : float
        sup_t ||Gamma0(t)|| (``gamma_sup_norm``).
    form : {"corrected", "printed"}
        "printed" uses k as printed; "corrected" k = sqrt(lambda_min(H) lambda_min(P1)), the radical that
        (25)-(26) need (docs/MODEL.md section 2).

    Returns
    -------
    float
        The smallest d1 that (31) allows.

    Raises
    ------
    OptionError
        An unknown ``form``.
    """
    h_min, h_max, p_min, p_max = _eigs(P1, topology)
    k = h_min * p_min if form == "printed" else math.sqrt(h_min * p_min)
    if form not in ("printed", "corrected"):
        raise OptionError(f"form must be 'printed' or 'corrected', got {form!r}")
    h1 = h_max**2 * float(np.linalg.eigvalsh(agent.C.T @ agent.C)[-1]) / k
    h2 = theta_tilde * gamma_norm * float(np.linalg.norm(agent.B, 2)) * h_max * p_max / h_min
    return (m_tilde * h1 * math.sqrt(V1_0) + h2) / k


def observer_settling_bound(P1: np.ndarray, topology: Topology, d1: float, V1_0: float,
                            form: str = "corrected") -> float:
    """T1 of (32) from Lemma 5 with lambda1 = 1/lambda_max(P1), a = 1/2:

    T1 = 2 lambda_max(P1) ln((V1(0)^{1/2} / lambda_max(P1) + lambda2) / lambda2), lambda2 = d1 lambda_min(H)
    lambda_min(P1) as printed, or 2 d1 sqrt(lambda_min(H) lambda_min(P1)) in the corrected form.

    Parameters
    ----------
    P1 : ndarray (n, n)
        The observer's Lyapunov matrix.
    topology : Topology
        The graph (H = L + G).
    d1 : float >= 0
        The observer's sign gain of (11).
    V1_0 : float
        A bound on V1(0).
    form : {"corrected", "printed"}
        Which lambda2.

    Returns
    -------
    float
        The settling-time bound in seconds; inf for d1 = 0.

    Raises
    ------
    OptionError
        d1 < 0 or an unknown ``form``.
    """
    if form not in ("printed", "corrected"):
        raise OptionError(f"form must be 'printed' or 'corrected', got {form!r}")
    if not d1 >= 0:
        raise OptionError(f"d1 must be >= 0, got {d1}")
    if d1 == 0:
        return math.inf  # without the sign term Lemma 5 gives no finite settling time
    h_min, _, p_min, p_max = _eigs(P1, topology)
    lam2 = d1 * h_min * p_min if form == "printed" else 2 * d1 * math.sqrt(h_min * p_min)
    return 2 * p_max * math.log((math.sqrt(V1_0) / p_max + lam2) / lam2)


def reaching_time_bound(s_T1: np.ndarray, B: np.ndarray, P2: np.ndarray, eta: float,
                        form: str = "corrected") -> float:
    """Theorem 3 reaching time from s(T1) (N, m).

    corrected: max_i ||s_i(T1)|| lambda_max((B^T P2^{-1} B)^{-1}) / eta (from V' <= -eta ||s||_1);
    printed:   2 ||s(T1)|| / (lambda_max((B^T P2^{-1} B)^{-1}) eta) (the literal reading of the text).

    Parameters
    ----------
    s_T1 : ndarray (N, m) or (m,)
        The sliding variables at the switch time.
    B : ndarray (n, m)
        The input matrix.
    P2 : ndarray (n, n)
        The sliding-mode design's P2.
    eta : float > 0
        The reaching margin of (58).
    form : {"corrected", "printed"}
        Which reading of the theorem.

    Returns
    -------
    float
        The reaching-time bound in seconds after T1.

    Raises
    ------
    OptionError
        eta <= 0 or an unknown ``form``.
    """
    if not eta > 0:
        raise OptionError(f"eta must be > 0, got {eta}")
    lam = float(np.linalg.eigvalsh(np.linalg.inv(B.T @ np.linalg.solve(P2, B)))[-1])
    s = np.atleast_2d(np.asarray(s_T1, dtype=float))
    if form == "corrected":
        return float(np.linalg.norm(s, axis=-1).max()) * lam / eta
    if form == "printed":
        return 2 * float(np.linalg.norm(s)) / (lam * eta)
    raise OptionError(f"form must be 'printed' or 'corrected', got {form!r}")


# ----- the whole design of a scenario ------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ScenarioDesign(_Result):
    """Gains and certified bounds of one scenario for the observer + sliding-mode controller.

    Assumptions (design-time constants, never seen by an agent): ||theta_i(T1) - theta0|| <= theta_error_bound,
    m~ = m_tilde in (31); x^_i(0) in the followers' initial box; d1 and eta as given.
    """

    scenario_id: str
    observer: ObserverDesign
    sliding: SlidingModeDesign
    d1: float
    eta: float
    theta_error_bound: float
    gamma_norm: float
    mu: float
    V1_0: float
    T1_bound: float
    T1_bound_printed: float
    T1_certificate: float
    d1_required: float
    d1_required_printed: float
    c2_spec: float
    c2_certified: bool
    c2_check_max_eig: float
    s_T1_bound: float
    reaching_time_bound: float
    reaching_time_bound_printed: float


def gamma_sup_norm(leader, T: float, samples: int = 4001) -> float:
    """sup over t in [0, T] of ||Gamma0(t)^T||_2, sampled exactly along the exosystem.

    Parameters
    ----------
    leader : Leader
        The leader's exosystem (S, v0) and its regressor map Gamma0(v).
    T : float
        The horizon, s.
    samples : int
        The number of equally spaced times of [0, T] (each reached by the exact transition e^{S dt}).

    Returns
    -------
    float
        The largest spectral norm of Gamma0(t)^T over the samples.
    """
    from scipy.linalg import expm

    ts = np.linspace(0.0, T, samples)
    step = expm(leader.S * (ts[1] - ts[0]))
    v, best = leader.v0.copy(), 0.0
    for _ in ts:
        best = max(best, float(np.linalg.norm(leader.gamma(v), 2)))
        v = step @ v
    return best


_DESIGNS = _BoundedCache(CACHE_SIZE)


def design_for(scenario, d1: float = 5.0, eta: float = 0.1, theta_error_bound: float = 2.0, m_tilde: float = 1.0,
               solver: str | None = None) -> ScenarioDesign:
    """The full design of a Scenario, cached: building an env or a policy twice solves no LMI twice.

    T1 in Theorem 2 (``T1_certificate``) is the corrected Theorem 1 bound, capped at T/2;
    mu = N theta_error_bound^2 sup||Gamma0||^2.

    Parameters
    ----------
    scenario : Scenario
        The agent, leader, topology, FTB bounds and initial box.
    d1 : float >= 0
        The observer's sign gain of (11).
    eta : float > 0
        The reaching margin of (58).
    theta_error_bound : float >= 0
        The bound on ||theta_i(T1) - theta0|| used in d2 and mu.
    m_tilde : float > 0
        The bound on the adaptive gain's error in the d1 condition.
    solver : str or None
        A cvxpy solver of SOLVERS; None tries them in turn.

    Returns
    -------
    ScenarioDesign
        The observer and sliding-mode designs, the Theorem 1 and 2 bounds (corrected and printed forms),
        whether ``ftb.c2`` is certified, and the reaching-time bound.

    Raises
    ------
    DesignInfeasibleError
        An LMI has no verified solution.
    OptionError
        A parameter out of its range, or an unknown solver.
    """
    a, topo, ftb, ldr = scenario.agent, scenario.topology, scenario.ftb, scenario.leader
    if solver is not None and solver not in SOLVERS:
        raise OptionError(f"solver must be one of {SOLVERS} or None, got {solver!r}")
    d1 = real_number(d1, "d1", minimum=0.0, error=OptionError)
    eta = real_number(eta, "eta", positive=True, error=OptionError)
    theta_error_bound = real_number(theta_error_bound, "theta_error_bound", minimum=0.0, error=OptionError)
    m_tilde = real_number(m_tilde, "m_tilde", positive=True, error=OptionError)
    W = topo.adjacency
    key = _fingerprint(scenario.id, a.A, a.B, a.C, a.F, a.Phi, ldr.S, ldr.v0, ldr.gamma_map, ldr.theta0, ftb.R,
                       W.shape, W.indptr, W.indices, W.data, topo.pinning, solver,
                       [ftb.c1, ftb.c2, ftb.T, ftb.delta, d1, eta, theta_error_bound, m_tilde,
                        scenario.init.leader_halfwidth, scenario.init.follower_halfwidth])
    cached = _DESIGNS.get_recent(key)
    if cached is not None:
        return cached
    obs = design_observer(a, solver=solver)
    half = scenario.init.leader_halfwidth + scenario.init.follower_halfwidth
    V1_0 = observer_V1_bound(obs.P1, topo, half, a.n)
    T1 = observer_settling_bound(obs.P1, topo, d1, V1_0)
    T1_printed = observer_settling_bound(obs.P1, topo, d1, V1_0, form="printed")
    gamma = gamma_sup_norm(ldr, ftb.T)
    mu = topo.n_agents * theta_error_bound**2 * gamma**2
    T1_cert = min(T1, 0.5 * ftb.T)
    sliding = certify_c2(a, ftb, T1=T1_cert, mu=mu, solver=solver)
    ok, eig41 = check_c2(sliding, ftb, T1=T1_cert)
    s_bound = float(np.linalg.norm(sliding.L, 2)) * math.sqrt(ftb.c1 / float(np.linalg.eigvalsh(ftb.R)[0]))
    s_vec = np.full((1, a.m), s_bound / math.sqrt(a.m))
    result = ScenarioDesign(
        scenario_id=scenario.id, observer=obs, sliding=sliding, d1=d1, eta=eta, theta_error_bound=theta_error_bound,
        gamma_norm=gamma, mu=mu, V1_0=V1_0, T1_bound=T1, T1_bound_printed=T1_printed, T1_certificate=T1_cert,
        d1_required=d1_condition(obs.P1, topo, a, V1_0, m_tilde, theta_error_bound, gamma),
        d1_required_printed=d1_condition(obs.P1, topo, a, V1_0, m_tilde, theta_error_bound, gamma, form="printed"),
        c2_spec=ftb.c2, c2_certified=ok, c2_check_max_eig=eig41, s_T1_bound=s_bound,
        reaching_time_bound=reaching_time_bound(s_vec, a.B, sliding.P2, eta),
        reaching_time_bound_printed=reaching_time_bound(s_vec, a.B, sliding.P2, eta, form="printed"),
    )
    _DESIGNS.put(key, result)
    return result


def lmi39_best_with_P2(agent: AgentModel, P2: np.ndarray, alphas=None,
                       solver: str | None = None) -> tuple[float, float]:
    """min over alpha (grid) and Q3 > 0 of lambda_max of (39) with Q2 = P2^{-1} and L = B^T P2^{-1} fixed.

    Parameters
    ----------
    agent : AgentModel
    P2 : ndarray (n, n)
        The given P2 (the paper's printed one, for instance).
    alphas : array_like or None
        The grid of alpha, 1/s; None: the default grid.
    solver : str or None
        A cvxpy solver of SOLVERS; None tries them in turn.

    Returns
    -------
    (float, float)
        The best lambda_max and its alpha: negative means the given P2 satisfies (39).
    """
    Q2 = np.linalg.inv(_sym(P2))
    L = agent.B.T @ Q2
    r = agent.r
    Q3 = cp.Variable((r, r), symmetric=True)
    t = cp.Variable()
    alpha = cp.Parameter(nonneg=True)
    problem = cp.Problem(cp.Minimize(t), [lmi39(agent, cp.Constant(Q2), Q3, alpha, L) << t * np.eye(agent.n + r),
                                          Q3 >> 1e-3 * np.eye(r), Q3 << 1e3 * np.eye(r)])
    best = (math.inf, float("nan"))
    for a in (np.geomspace(1e-3, 1.0, 7) if alphas is None else alphas):
        alpha.value = float(a)
        try:
            _solve(problem, "LMI (39) with a given P2", solver)
        except DesignInfeasibleError:
            continue
        value = max_eig(lmi39(agent, Q2, _sym(Q3.value), float(a), L))
        best = min(best, (value, float(a)))
    return best


def printed_gain_report(agent: AgentModel, printed: dict, R: np.ndarray) -> dict:
    """Checks of the paper's printed P1, G, P2, K (Sec. 4) against their own equations and LMIs.

    Parameters
    ----------
    agent : AgentModel
        The Sec. 4 follower.
    printed : dict
        "P1", "G", "P2", "K" as printed (nested lists).
    R : ndarray (n, n)
        The FTB weight.

    Returns
    -------
    dict
        Each check by name: P1's asymmetry and definiteness, (12) with sym(P1), G's residual against
        1/2 P1^{-1} C^T, (40), K's residual against -B^T P2, and the best lambda_max of (39) with the printed P2.
    """
    P1 = np.array(printed["P1"], dtype=float)
    G = np.array(printed["G"], dtype=float)
    P2 = np.array(printed["P2"], dtype=float)
    K = np.array(printed["K"], dtype=float)
    P1s = _sym(P1)
    best39, alpha39 = lmi39_best_with_P2(agent, P2)
    return {
        "P1 asymmetry max|P1 - P1^T|": float(np.abs(P1 - P1.T).max()),
        "P1 symmetric part > 0": bool(np.linalg.eigvalsh(P1s)[0] > 0),
        "LMI (12) lambda_max with sym(P1)": max_eig(lmi12(agent.A, agent.C, P1s)),
        "G residual vs 1/2 P1^-1 C^T (printed P1)": float(np.abs(G - 0.5 * np.linalg.solve(P1, agent.C.T)).max()),
        "G residual vs 1/2 sym(P1)^-1 C^T": float(np.abs(G - 0.5 * np.linalg.solve(P1s, agent.C.T)).max()),
        "P2 symmetric": bool(np.allclose(P2, P2.T)),
        "(40) R/2 < P2: lambda_min(R^-1/2 P2 R^-1/2) - 1/2": float(
            np.linalg.eigvalsh(np.linalg.inv(np.linalg.cholesky(R)) @ P2 @ np.linalg.inv(np.linalg.cholesky(R)).T)[0]
            - 0.5),
        "K residual vs -B^T P2": float(np.abs(K + agent.B.T @ P2).max()),
        "(39) best lambda_max with printed P2": best39,
        "(39) at alpha": alpha39,
    }
