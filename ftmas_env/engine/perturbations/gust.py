"""``gust``: a stochastic gust on every follower outside the exosystem, an Ornstein-Uhlenbeck process or band-limited
noise (dynamics stage).

Params:
  mode             "ou" (default): an Ornstein-Uhlenbeck process; "band_limited": a sum of random-phase sinusoids
  std              the stationary standard deviation of each gust component (>= 0), or
  covariance       ou: the stationary covariance Sigma of the gust (r x r, symmetric positive semidefinite; instead
                   of std, which is then Sigma = std^2 I)
  time_constant_s  ou: the gust's correlation time tau (s, > 0): its autocorrelation is e^{-|s| / tau}
  band_hz          band_limited: [low, high], the band in Hz (0 <= low < high <= 1 / (2 dt), the step's Nyquist
                   frequency)
  components       band_limited: the number K of sinusoids per gust component (1 to 256, default 8)
Band-limited: each component c of g_i is std sqrt(2 / K) sum_k sin(2 pi f_k t + phi_ick), the f_k the midpoints of K
equal parts of the band, the phases phi uniform in [0, 2 pi) per episode, follower, component and sinusoid: a
stationary process (over the phases) of variance std^2 whose power lies in the band. It is the output of a bank of
harmonic oscillators z_i (2 r K states), so its effect over a step is exact too: the block exponential of
[[A, F C_g], [0, S]] gives d_i = Gamma_z z_i(t) and z_i(t + dt) = e^{S dt} z_i(t).
OU: follower i's disturbance input becomes F (w_i + g_i): g_i' = -g_i / tau + xi_i with white noise xi_i of intensity
2 Sigma / tau, so that g_i is stationary with covariance Sigma; every episode starts from a stationary draw
g_i(0) ~ N(0, Sigma). The step is exact: over a step of dt the effect on x_i, d_i = int_0^dt e^{A (dt - s)} F g_i(s)
ds, and g_i(t + dt) are jointly Gaussian given g_i(t), with the mean and covariance of the joint system
[d; g]' = [[A, F], [0, -I / tau]] [d; g] + [0; xi] from the matrix exponential (Van Loan, 1978), so the statistics
do not depend on dt. The step uses the nominal A, so a gust cannot be combined with ``model_mismatch``. The gust
is not part of w_i: it is not measured, it is not bounded by delta (the FTB bound on
w), and no policy's model contains it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from scipy.linalg import expm

from ftmas_env.engine.compiled import inline
from ftmas_env.engine.draws import register_draw
from ftmas_env.engine.perturbations.base import Perturbation, plain, register_perturbation
from ftmas_env.engine.streams import entry_offsets, normals_at
from ftmas_env.errors import ScenarioError
from ftmas_env.linalg import rowwise_matmul
from ftmas_env.validation import integer, real_matrix, real_number

#: how far below 0 an eigenvalue of a covariance may lie (relative to its largest) and still count as 0
PSD_TOLERANCE = 1e-12


MODES = ("ou", "band_limited")
#: the most sinusoids per component of a band-limited gust
MAX_COMPONENTS = 256


@dataclass(frozen=True)
class GustParams:
    mode: str = "ou"
    std: float = 0.0
    covariance: tuple = ()
    time_constant_s: float = 1.0
    band_hz: tuple = (0.0, 1.0)
    components: int = 8

    def __post_init__(self):
        if self.mode not in MODES:
            raise ScenarioError(f"gust.mode must be one of {MODES}, got {self.mode!r}")
        std = real_number(self.std, "gust.std", minimum=0.0)
        if math.isinf(std * std):
            raise ScenarioError(f"gust.std = {std:g}: its square (the variance) is beyond float64; give a smaller std")
        object.__setattr__(self, "std", std)
        object.__setattr__(self, "time_constant_s", real_number(self.time_constant_s, "gust.time_constant_s",
                                                                positive=True))
        band = self.band_hz
        if isinstance(band, (str, bytes)) or not isinstance(band, (list, tuple)) or len(band) != 2:
            raise ScenarioError(f"gust.band_hz must be [low, high] in Hz, got {plain(band)!r}")
        low, high = (real_number(f, "gust.band_hz", minimum=0.0) for f in band)
        if not low < high:
            raise ScenarioError(f"gust.band_hz = [{low:g}, {high:g}] must have low < high")
        object.__setattr__(self, "band_hz", (low, high))
        components = integer(self.components, "gust.components", minimum=1)
        if components > MAX_COMPONENTS:
            raise ScenarioError(f"gust.components = {components} is more than {MAX_COMPONENTS}: every follower steps "
                                "a bank of 2 r K oscillators; give fewer sinusoids")
        object.__setattr__(self, "components", components)


def band_limited_step(A: np.ndarray, F: np.ndarray, std: float, band_hz: tuple, K: int, dt: float):
    """The exact step of band-limited gusts over dt: (Gamma_z (n, 2 r K), rotation (2 r K, 2 r K)) with the effect
    on x_i d_i = Gamma_z z_i(t) and z_i(t + dt) = rotation z_i(t), for the oscillator states z_i = [sin theta, cos
    theta] of every (component c, sinusoid k) in that order, theta = 2 pi f_k t + phi (the module docstring)."""
    n, r = F.shape
    low, high = band_hz
    omega = 2.0 * np.pi * (low + (np.arange(K) + 0.5) * (high - low) / K)  # rad/s, (K,)
    size = 2 * r * K
    S = np.zeros((size, size))
    Cg = np.zeros((r, size))
    for c in range(r):
        for k in range(K):
            at = 2 * (c * K + k)
            S[at, at + 1], S[at + 1, at] = omega[k], -omega[k]  # (sin)' = omega cos, (cos)' = -omega sin
            Cg[c, at] = std * np.sqrt(2.0 / K)
    M = np.zeros((n + size, n + size))
    M[:n, :n], M[:n, n:], M[n:, n:] = A, F @ Cg, S
    E = expm(M * dt)
    return E[:n, n:], E[n:, n:]


def gust_step(A: np.ndarray, F: np.ndarray, covariance: np.ndarray, tau: float, dt: float):
    """The exact step of the gust over dt: (Gamma (n, r), a (r, r), Q (n + r, n + r)) with, given g(t),
    E[d] = Gamma g(t), E[g(t + dt)] = a g(t) and Cov([d; g(t + dt)]) = Q (Van Loan's block exponential of the joint
    system of the module docstring)."""
    n, r = F.shape
    M = np.zeros((n + r, n + r))
    M[:n, :n], M[:n, n:], M[n:, n:] = A, F, -np.eye(r) / tau
    W = np.zeros((n + r, n + r))
    W[n:, n:] = 2.0 * covariance / tau  # the intensity of the noise driving g
    E = expm(np.block([[-M, W], [np.zeros_like(M), M.T]]) * dt)  # Van Loan: [[., Phi^-1 Q], [0, Phi^T]]
    flow = E[n + r:, n + r:].T  # e^{M dt}
    Q = flow @ E[: n + r, n + r:]
    return flow[:n, n:], flow[n:, n:], 0.5 * (Q + Q.T)


def _psd_sqrt(Q: np.ndarray) -> np.ndarray:
    """S with S S^T = Q for a symmetric positive semidefinite Q (from its eigendecomposition: Q may be singular)."""
    values, vectors = np.linalg.eigh(Q)
    return vectors * np.sqrt(np.clip(values, 0.0, None))


@register_perturbation
class Gust(Perturbation):
    __doc__ = __doc__
    kind = "gust"
    stage = "dynamics"
    Params = GustParams
    needs_nominal_plant = True  # Gamma and the noise's covariance come from the nominal A
    mode_field = "mode"
    mode_params = MappingProxyType({"covariance": ("ou",), "time_constant_s": ("ou",), "band_hz": ("band_limited",),
                                    "components": ("band_limited",)})

    def __init__(self, params, scenario, stream: int, where: str):
        """Sigma: r x r, symmetric, positive semidefinite; the exact step at the scenario's dt."""
        super().__init__(params, scenario, stream, where)
        a = scenario.agent
        r = a.r
        self._n, self._r = a.n, r
        if params.mode == "band_limited":
            nyquist = 0.5 / scenario.dt
            if params.band_hz[1] > nyquist:
                raise ScenarioError(f"{where}: gust.band_hz reaches {params.band_hz[1]:g} Hz, beyond the Nyquist "
                                    f"frequency of the step (1 / (2 dt) = {nyquist:g} Hz): give a band below it")
            self.sigma = params.std**2 * np.eye(r)
            #: the oscillators' effect on x (n, 2 r K) and their rotation over a step (2 r K, 2 r K)
            self.Gamma_z, self.rotation = band_limited_step(a.A, a.F, params.std, params.band_hz, params.components,
                                                            scenario.dt)
            return
        if params.covariance:
            if params.std:
                raise ScenarioError(f"{where}: give gust.std or gust.covariance, not both")
            sigma = real_matrix(params.covariance, r)
            if sigma is None:
                raise ScenarioError(f"{where}.params.covariance must be an r x r = {r} x {r} matrix of real numbers "
                                    f"(the scenario's r), got {plain(params.covariance)!r}")
            if not np.allclose(sigma, sigma.T, rtol=1e-12, atol=0.0):
                raise ScenarioError(f"{where}.params.covariance must be symmetric, got {sigma.tolist()}")
            low = np.linalg.eigvalsh(sigma).min() if r else 0.0
            if low < -PSD_TOLERANCE * max(1.0, np.abs(sigma).max()):
                raise ScenarioError(f"{where}.params.covariance is not positive semidefinite (an eigenvalue "
                                    f"{low:.3g} < 0): a covariance must be")
        else:
            sigma = params.std**2 * np.eye(r)
        self.sigma = sigma
        self.Gamma, self.a, Q = gust_step(a.A, a.F, sigma, params.time_constant_s, scenario.dt)
        #: S (n + r, n + r) with S S^T = Q, and the stationary S0 (r, r) with S0 S0^T = Sigma
        self.S, self.S0 = _psd_sqrt(Q), _psd_sqrt(sigma)

    @property
    def per_step(self) -> bool:
        """A gust of zero covariance does nothing."""
        return bool(np.any(self.sigma))

    def allocate(self, ctx) -> None:
        """The per-env state and the draw (``ftmas_env.engine.draws``): the matrices the step multiplies by and
        scratch rows."""
        N, n, r = ctx.agents, self._n, self._r
        if self.params.mode == "band_limited":  # each follower's oscillator states (B, N, 2 r K)
            self.z = np.zeros((ctx.batch, N, self.rotation.shape[0]))
            self.draw = (self.Gamma_z.T, self.rotation.T, self.z, np.empty(n), np.empty(self.rotation.shape[0]))
            register_draw(self.draw, _band_limited_step)
            return
        self.g = np.zeros((ctx.batch, N, r))  # each follower's gust (B, N, r)
        offsets = entry_offsets(self.stream, N * (n + r))  # the stream's entries of a step
        self.draw = (offsets, self.S.T, self.Gamma.T, self.a.T, self.g, np.empty(N * (n + r)),
                     np.empty(N * (n + r), dtype=np.uint64), np.empty(n + r), np.empty(n), np.empty(r))
        register_draw(self.draw, _ou_step)

    def reset(self, ctx) -> None:
        """OU: a stationary draw g_i(0) ~ N(0, Sigma), from entries of the stream that no step uses; band-limited:
        the phases, z_i(0) = [sin phi, cos phi] per sinusoid."""
        N, n, r = ctx.agents, self._n, self._r
        if self.params.mode == "band_limited":
            size = self.rotation.shape[0]
            phases = 2.0 * np.pi * ctx.uniform(self.stream, (N, size // 2))
            self.z[ctx.env_ids, ..., 0::2], self.z[ctx.env_ids, ..., 1::2] = np.sin(phases), np.cos(phases)
            return
        z = ctx.normal(self.stream, (N * (n + r) + N * r,))[:, N * (n + r):].reshape(-1, N, r)
        self.g[ctx.env_ids] = rowwise_matmul(z, self.S0.T)



@inline
def _times(x, M, out):
    """out (k,) = x (j,) @ M (j, k), each entry summed over j in order from 0.0: a loop, not a BLAS call (at these
    sizes a call costs several times the arithmetic)."""
    for c in range(M.shape[1]):
        total = 0.0
        for j in range(M.shape[0]):
            total += x[j] * M[j, c]
        out[c] = total


def _ou_step(draw, b, step, step_hash, x):
    """The OU draw of env b: x_i += Gamma g_i + (the x part of S z); g_i = a g_i + (its g part), z (n + r,) standard
    normal, entries i (n + r) .. (i + 1) (n + r) of the step (``_times`` for each product)."""
    offsets, S_T, Gamma_T, a_T, g, z, hashes, noise, drift, decay = draw
    N, n = x.shape
    width = noise.shape[0]
    normals_at(step_hash, offsets, hashes, z)  # every entry of the env's step, in vectorizing passes
    for i in range(N):
        _times(z[i * width:(i + 1) * width], S_T, noise)
        _times(g[b, i], Gamma_T, drift)
        for c in range(n):
            x[i, c] += drift[c] + noise[c]
        _times(g[b, i], a_T, decay)
        for c in range(decay.shape[0]):
            g[b, i, c] = decay[c] + noise[n + c]


def _band_limited_step(draw, b, step, step_hash, x):
    """The band-limited draw of env b: x_i += Gamma_z z_i; z_i = rotation z_i."""
    Gamma_z_T, rotation_T, z, dx, turned = draw
    N, n = x.shape
    for i in range(N):
        _times(z[b, i], Gamma_z_T, dx)
        for c in range(n):
            x[i, c] += dx[c]
        _times(z[b, i], rotation_T, turned)
        for c in range(turned.shape[0]):
            z[b, i, c] = turned[c]
