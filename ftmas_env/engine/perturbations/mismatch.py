"""``model_mismatch``: heterogeneous followers whose true models differ from the nominal one (dynamics stage, no step
hook: each follower's true plant, drawn per episode or given, discretized exactly when its env is reset).

Params:
  mode     "drawn": per episode and follower, A_i = A + dA_i with ||dA_i||_2 uniform in [0, dA_norm] (the direction a
           Gaussian matrix's) and B_i = B (1 + db_i) with db_i uniform in [-db_max, db_max]; "given": dA and db
  dA_norm  drawn: the bound on the spectral norm of dA_i (>= 0); it must lie below the stabilizability radius of
           (A, B) (``ftmas_env.systems.stabilizability_radius``), so that every draw is stabilizable (B (1 + db_i)
           with 1 + db_i > 0 spans what B spans, so db_i does not change it)
  db_max   drawn: the bound on |db_i|, in [0, 1)
  dA       given: one n x n matrix for every follower, or a list of N of them (default: 0)
  db       given: one number for every follower, or a list of N of them, each > -1 (default: 0)
Follower i's [x_i; w_i] is discretized exactly with its own (A_i, B_i) and the plant's F, Phi (zero-order hold, as
the nominal), once per episode; C is the nominal. Every policy keeps the nominal model ``scenario.agent`` (the
observer + SMC's design, the oracle, the training interface); the leader keeps the nominal A and B. A zero mismatch
gives the nominal scenario's numbers bit for bit. Each follower row is stepped by its own map, in the fused kernel
as in the stage walk.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ftmas_env.engine.perturbations.base import Perturbation, plain, register_perturbation
from ftmas_env.errors import ScenarioError
from ftmas_env.linalg import discretize
from ftmas_env.systems import is_stabilizable, stabilizability_radius
from ftmas_env.validation import real_number

MODES = ("drawn", "given")


@dataclass(frozen=True)
class MismatchParams:
    mode: str = "drawn"
    dA_norm: float = 0.0
    db_max: float = 0.0
    dA: object = None
    db: object = 0.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise ScenarioError(f"model_mismatch.mode must be one of {MODES}, got {self.mode!r}")
        object.__setattr__(self, "dA_norm", real_number(self.dA_norm, "model_mismatch.dA_norm", minimum=0.0))
        db_max = real_number(self.db_max, "model_mismatch.db_max", minimum=0.0)
        if not db_max < 1.0:
            raise ScenarioError(f"model_mismatch.db_max = {db_max:g} must be below 1: B (1 + db_i) with db_i = -1 "
                                "has no actuator")
        object.__setattr__(self, "db_max", db_max)


def _real_tree(value) -> bool:
    """Whether ``value`` is a real number (not a boolean) or a nesting of lists of them."""
    if isinstance(value, (list, tuple)):
        return all(_real_tree(v) for v in value)
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _per_follower(value, shape: tuple[int, ...], N: int, field: str) -> np.ndarray:
    """A given value for every follower (``shape``) or a list of N of them, as an (N, *shape) float array."""
    value = value.tolist() if isinstance(value, np.ndarray) else plain(value)
    arr = None
    if _real_tree(value):
        try:
            arr = np.array(value, dtype=float)
        except ValueError:  # ragged lists
            arr = None
    if arr is None or arr.shape not in (shape, (N, *shape)) or not np.all(np.isfinite(arr)):
        size = " x ".join(map(str, shape))
        what = f"a {size} matrix of finite real numbers" if shape else "a finite real number"
        raise ScenarioError(f"model_mismatch.{field} must be {what} for every follower, or a list of N = {N} of them, "
                            f"got {value!r}")
    return np.array(np.broadcast_to(arr, (N, *shape)))


@register_perturbation
class ModelMismatch(Perturbation):
    __doc__ = __doc__
    kind = "model_mismatch"
    stage = "dynamics"
    Params = MismatchParams
    heterogeneous = True
    mode_field = "mode"
    mode_params = MappingProxyType({"dA_norm": ("drawn",), "db_max": ("drawn",), "dA": ("given",), "db": ("given",)})

    def __init__(self, params, scenario, stream: int, where: str):
        """Given models: their shapes, db_i > -1 and each (A_i, B_i) stabilizable; drawn ones: dA_norm below the
        bound that makes every draw stabilizable."""
        super().__init__(params, scenario, stream, where)
        a, N = scenario.agent, scenario.n_agents
        self._n, self._N = a.n, N
        if params.mode == "given":
            dA = _per_follower(np.zeros((a.n, a.n)) if params.dA is None else params.dA, (a.n, a.n), N, "dA")
            db = _per_follower(params.db, (), N, "db")
            if np.any(db <= -1.0):
                i = int(np.argmax(db <= -1.0))
                raise ScenarioError(f"{where}: db of follower {i} is {db[i]:g}; each must be > -1 (B (1 + db_i) with "
                                    "db_i <= -1 has no actuator or one of the wrong sign)")
            #: the given true models (N, n, n) and (N, n, m)
            self.given = (a.A + dA, a.B * (1.0 + db)[:, None, None])
            for i in range(N):
                if not is_stabilizable(self.given[0][i], self.given[1][i]):
                    raise ScenarioError(f"{where}: the given model of follower {i} (A + dA_{i}, B (1 + db_{i})) is not "
                                        "stabilizable: no controller can keep it bounded; give a smaller dA")
            with np.errstate(over="ignore", invalid="ignore"):  # an overflow is the finding, refused below
                step = discretize(self.given[0], self.given[1], scenario.dt)
            if not all(np.all(np.isfinite(m)) for m in step):
                i = int(np.flatnonzero(~np.all(np.isfinite(step[0]), axis=(-2, -1)))[0])
                raise ScenarioError(f"{where}: the given model of follower {i} grows beyond float64 within one step "
                                    f"of dt = {scenario.dt:g} s (e^{{A_i dt}} overflows); give a smaller dA")
        else:
            radius = stabilizability_radius(a.A, a.B)
            if params.dA_norm >= radius:
                raise ScenarioError(f"{where}: dA_norm = {params.dA_norm:g} is not below the stabilizability radius of "
                                    f"(A, B), {radius:.4g}: a draw could make a follower's (A_i, B_i) unstabilizable; "
                                    f"give dA_norm < {radius:.4g}")

    @property
    def per_step(self) -> bool:
        """Nothing to do at a step: the change is in each follower's discretized plant (``models``)."""
        return False

    def allocate(self, ctx) -> None:
        n, m = self._n, self.scenario.agent.m
        #: each env's true follower models, (B, N, n, n) and (B, N, n, m), those of its current episode
        self.A = np.broadcast_to(self.scenario.agent.A, (ctx.batch, ctx.agents, n, n)).copy()
        self.B = np.broadcast_to(self.scenario.agent.B, (ctx.batch, ctx.agents, n, m)).copy()

    def reset(self, ctx) -> None:
        """The envs' models of the new episode: the given ones, or a draw from the episode's stream."""
        ids = ctx.env_ids
        if self.params.mode == "given":
            self.A[ids], self.B[ids] = self.given
            return
        N, n, p = self._N, self._n, self.params
        G = ctx.normal(self.stream, (N, n, n))
        U = ctx.uniform(self.stream, (N * n * n + 2 * N,))[:, N * n * n:].reshape(-1, N, 2)
        norms = np.linalg.norm(G, ord=2, axis=(-2, -1))
        scale = np.divide(p.dA_norm * U[..., 0], norms, out=np.zeros_like(norms), where=norms > 0)
        self.A[ids] = self.scenario.agent.A + scale[..., None, None] * G
        self.B[ids] = self.scenario.agent.B * (1.0 + p.db_max * (2.0 * U[..., 1] - 1.0))[..., None, None]

    def models(self, env_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The true models of the followers of envs ``env_ids``: A (b, N, n, n), B (b, N, n, m)."""
        return self.A[env_ids], self.B[env_ids]
