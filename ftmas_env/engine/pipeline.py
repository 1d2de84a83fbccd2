"""The declared step pipeline: the stages one step walks in order, what the channel stage decides (``Link``), and
the one narrow context every perturbation hook receives (``StepContext``).

    action -> dynamics -> [outputs y = C x refreshed] -> channel -> sensing -> score

- action: u = u_max clip(a, -1, 1) is written, then the action kinds change u (B, N, m) in place;
- dynamics: the exact ZOH step of every row (one product gives the new state and its outputs), then the
  dynamics kinds change x, w in place; after them y = C x is recomputed once for the followers whose state
  they changed (the others keep the product's bits, so a kind that changes nothing changes no number), and
  neighbours see what the changed state emits in the same step;
- channel (block by block of envs): the channel kinds set the ``Link``, then the channel state advances;
- sensing (same blocks): the observation is gathered, then the sensing kinds change it in place;
- score: reward, FTB termination and truncation from the true state (``ftmas_env.rewards.Score``).

A hook is ``kind.<stage>(ctx)``; ``allocate(ctx)`` and ``reset(ctx)`` take the same context. It never sees the
engine: only the views and values below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ftmas_env.engine.compiled import inline
from ftmas_env.engine.streams import counter_normal, counter_uniform

#: The stages with hooks, in the order the engine runs them (the score follows them).
STAGES = ("action", "dynamics", "channel", "sensing")


class Link(NamedTuple):
    """What the channel stage decides for one step, per env: the current graph (B,), the delay in steps of
    every neighbour slot (B, N, D) and of the leader information (B, N), and which slots deliver (B, N, D).
    Kernels take ``tuple(link)`` (its arrays are written in place)."""

    graph: np.ndarray
    delay: np.ndarray
    delivered: np.ndarray
    leader_delay: np.ndarray
    #: steps taken by each env (B,) int64: in the channel and sensing stages the step just taken (whose channel is
    #: decided), in the action and dynamics stages the ones before the step being taken
    step: np.ndarray

    @classmethod
    def zeros(cls, B: int, N: int, D: int) -> tuple[Link, np.ndarray]:
        """The Link of B envs with N followers and D neighbour slots (every slot delivered, the rest 0), and the
        one int64 array whose views its integer fields are (``link_of``): a kernel then takes two arrays, not five
        (each array a kernel takes costs its call about 0.2 us)."""
        ints = np.zeros(B * (2 + N * D + N), dtype=np.int64)
        return cls(*link_of.py_func(ints, np.ones((B, N, D), dtype=bool))), ints


@inline
def link_of(ints, delivered):
    """The fields of a Link, in order, from its delivered mask (B, N, D) and the int64 array ``ints`` of which the
    other fields are views: graph (B,), delay (B, N, D), leader_delay (B, N), step (B,), in that order."""
    B, N, D = delivered.shape
    delay_end = B + B * N * D
    leader_end = delay_end + B * N
    return (ints[:B], ints[B:delay_end].reshape((B, N, D)), delivered, ints[delay_end:leader_end].reshape((B, N)),
            ints[leader_end:leader_end + B])


@dataclass(eq=False)
class StepContext:
    """The one argument of every hook. Views of the engine's state (writing into them changes the engine) and
    what the hook's stage may read:

    u (B, N, m): u_i / u_max after saturation; x (B, N, n), w (B, N, r), y (B, N, p): the follower states,
    disturbances and outputs; x0 (B, n): the leader state; link: the ``Link`` of this step; obs (B, N,
    obs_dim): this step's observations (sensing stage only, else None); step_hashes (B,) uint64: each env's
    stream hash of this step (``ftmas_env.engine.streams``); layout: the buffer layout (``BufferLayout``: D,
    G, the graphs' senders and pinning); observation: the ``ObservationLayout``; envs: the slice of envs the
    call may change (a block in the channel and sensing stages, every env in the others); env_ids: the envs
    being reset (``reset`` only, else None); batch B and agents N.
    """

    u: np.ndarray
    x: np.ndarray
    w: np.ndarray
    y: np.ndarray
    x0: np.ndarray
    link: Link
    step_hashes: np.ndarray
    layout: object
    observation: object
    batch: int
    agents: int
    envs: slice
    obs: np.ndarray | None = None
    env_ids: np.ndarray | None = None

    def uniform(self, stream: int, shape: tuple[int, ...]) -> np.ndarray:
        """Uniform numbers in [0, 1) of this step, (b, *shape) for the envs of ``envs`` (or of ``env_ids`` in a
        reset): an env's numbers depend on its key, the step and ``stream`` only."""
        return counter_uniform(self._hashes(), stream, shape)

    def normal(self, stream: int, shape: tuple[int, ...]) -> np.ndarray:
        """Standard normal numbers of this step, (b, *shape), as ``uniform``."""
        return counter_normal(self._hashes(), stream, shape)

    def _hashes(self) -> np.ndarray:
        return self.step_hashes[self.envs] if self.env_ids is None else self.step_hashes[self.env_ids]
