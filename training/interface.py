"""What a learned network sees and does: features of the local observation, and its actions in the env.

One ``PolicyInterface`` serves training (``training.learning_env.LearningVecEnv``) and evaluation
(``training.sb3_policy.SB3Policy``), so a model acts exactly as it was trained. It is fixed by three
settings, recorded in the run's ``config.json``:

``features``
    ``"raw"``: the observation as the env gives it. ``"relative"``: the translation-invariant part of it,
    the tracking problem's natural coordinates (absolute positions grow with the leader's drift, so a
    network never sees the same absolute state twice). Per follower i, with o_i its own block:

        leader_error     (o_i - leader) if g_i > 0, else 0               (own dim)
        neighbor_output  C o_i - y_j for each real neighbour slot j, else 0  (D * p)
        neighbor_message e^{A dt} m_j - o_i (``messages="offset"``: m_j is the neighbour's state estimate
                         of the previous step, advanced by one step of the free dynamics) or m_j
                         (``"free"``), 0 for padding  (D * k)

    and, as given, the disturbance, g_i, Gamma0(t), t, the neighbour masks, weights, ages and
    delivered flags. The absolute own and leader blocks are left out. Every input is local.
``messages``
    ``"free"``: message = ``message_scale`` * action. ``"offset"``: message = o_i + ``message_scale`` *
    action: a correction of the sender's own state (needs k = own dim), so that a network which sends
    its estimate of the leader's state only has to output the bounded error estimate.
``residual``
    None, or the name of a stabilizing local controller (``static-consensus``, ``observer-smc``): the
    network then outputs only a control correction, u = u_base + ``residual_scale`` * action (u in units
    of u_max), and the base controller's messages are sent unchanged; with a zero correction the policy
    is its base exactly.

Shapes: obs (B, N, obs_dim) from the engine (float64); features (B, N, feature_dim) float32; network
actions (B, N, action_dim) in [-1, 1]; env actions (B, N, m + k).
"""

from __future__ import annotations

import numpy as np

from ftmas_env import get_scenario
from ftmas_env.engine.observations import ObservationLayout
from ftmas_env.errors import OptionError
from ftmas_env.linalg import discretize, rowwise_matmul
from ftmas_env.validation import real_number

FEATURES = ("raw", "relative")
MESSAGES = ("free", "offset")
RESIDUAL_BASES = ("static-consensus", "observer-smc")
SETTINGS = {"features": "raw", "messages": "free", "message_scale": 1.0, "residual": None, "residual_scale": 0.25}


def base_policy(name: str, scenario):
    """The stabilizing local controller ``name`` (one of RESIDUAL_BASES) for a residual policy."""
    if name not in RESIDUAL_BASES:
        raise OptionError(f"residual must be one of {RESIDUAL_BASES} or null, got {name!r}")
    from baselines import make_policy

    return make_policy(name, scenario)


class PolicyInterface:
    """Features and actions of a learned policy on ``scenario`` (settings: see the module docstring)."""

    def __init__(self, scenario, features: str = "raw", messages: str = "free", message_scale: float = 1.0,
                 residual: str | None = None, residual_scale: float = 0.25):
        sc = self.scenario = get_scenario(scenario)
        if features not in FEATURES:
            raise OptionError(f"features must be one of {FEATURES}, got {features!r}")
        if messages not in MESSAGES:
            raise OptionError(f"messages must be one of {MESSAGES}, got {messages!r}")
        self.layout = layout = ObservationLayout(sc)
        a, info = sc.agent, sc.info
        self.m, self.k = a.m, info.message_size
        self.own_dim = layout.shapes["own"][0]
        if messages == "offset" and self.k != self.own_dim:
            raise OptionError(f"messages='offset' sends own state + correction, so it needs message_size = "
                              f"{self.own_dim} (the own block), got {self.k}: use messages='free'")
        if not 0 < real_number(message_scale, "message_scale", error=OptionError) <= info.action_bound:
            raise OptionError(f"message_scale must be in (0, info.action_bound], got {message_scale}")
        self.settings = {"features": features, "messages": messages, "message_scale": float(message_scale),
                         "residual": residual,
                         "residual_scale": real_number(residual_scale, "residual_scale", positive=True,
                                                       error=OptionError)}
        self.base = None if residual is None else base_policy(residual, sc)
        self.action_dim = self.m if residual is not None else sc.action_dim
        # leader error in the leader block's coordinates, or in outputs when one block is x and the other y
        to_output = {"state": a.C.T, "output": np.eye(a.p)}
        same = info.own == info.leader
        self._own_to_output = to_output[info.own]
        self._own_map = None if same else to_output[info.own]  # None: the blocks are compared as they are
        self._leader_map = None if same else to_output[info.leader]
        # an offset message is the sender's state one decision ago: advanced by e^{A decision_dt} it is compared
        # with now
        self._advance = (discretize(a.A, a.B, sc.decision_dt)[0].T if info.own == "state" else np.eye(self.own_dim))
        self.feature_dim = self.features(np.zeros((1, 1, layout.dim))).shape[-1]

    @classmethod
    def from_config(cls, scenario, config: dict) -> PolicyInterface:
        """The interface recorded in a training config (absent keys: the settings of older runs)."""
        return cls(scenario, **{key: config.get(key, default) for key, default in SETTINGS.items()})

    def features(self, obs: np.ndarray) -> np.ndarray:
        """Network inputs (B, N, feature_dim) float32 from the engine's observations (B, N, obs_dim)."""
        obs = np.asarray(obs, dtype=np.float64)
        if self.settings["features"] == "raw":
            return obs.astype(np.float32)
        blocks = self.layout.unpack(obs)
        own = blocks["own"]
        pinned = blocks["pinning_weight"] > 0
        if self._own_map is None:
            lead_err = own - blocks["leader"]
        else:
            lead_err = rowwise_matmul(own, self._own_map) - rowwise_matmul(blocks["leader"], self._leader_map)
        parts = [np.where(pinned, lead_err, 0.0)]
        for name in ("disturbance", "pinning_weight", "gamma", "time", "neighbor_mask", "neighbor_weight"):
            if name in blocks:
                parts.append(blocks[name].reshape(*obs.shape[:2], -1))
        if "neighbor_output" in blocks:
            mask = blocks["neighbor_mask"][..., None]
            parts.append((mask * (rowwise_matmul(own, self._own_to_output)[..., None, :] - blocks["neighbor_output"]))
                         .reshape(*obs.shape[:2], -1))
            if "neighbor_message" in blocks:
                msg = blocks["neighbor_message"]
                if self.settings["messages"] == "offset":
                    msg = mask * (rowwise_matmul(msg, self._advance) - own[..., None, :])
                parts.append(msg.reshape(*obs.shape[:2], -1))
        for name in ("neighbor_age", "neighbor_delivered"):
            if name in blocks:
                parts.append(blocks[name])
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def reset(self, seeds) -> None:
        """Reset the base controller (one seed per env) of a residual policy."""
        if self.base is not None:
            self.base.reset(seeds)

    def env_actions(self, actions: np.ndarray, obs: np.ndarray, episode_start: np.ndarray,
                    state: np.ndarray | None = None) -> np.ndarray:
        """Env actions (B, N, m + k) from network actions (B, N, action_dim) taken on ``obs``."""
        actions = np.asarray(actions, dtype=np.float64)
        if self.base is not None:
            out = np.array(self.base.act(obs, episode_start, state), dtype=np.float64)
            out[..., : self.m] += self.settings["residual_scale"] * actions
            return out
        out = actions.copy()
        if self.k:
            out[..., self.m:] *= self.settings["message_scale"]
            if self.settings["messages"] == "offset":
                out[..., self.m:] += self.layout.unpack(np.asarray(obs, dtype=np.float64))["own"]
        return out

    def network_labels(self, env_actions: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The network actions (B, N, action_dim) that give ``env_actions`` on ``obs`` (the inverse of
        ``env_actions`` for a policy without a base), clipped to [-1, 1]: a teacher's labels for imitation."""
        if self.base is not None:
            raise OptionError("imitation labels are defined for policies without a residual base")
        out = np.array(env_actions, dtype=np.float64)
        if self.k:
            if self.settings["messages"] == "offset":
                out[..., self.m:] -= self.layout.unpack(np.asarray(obs, dtype=np.float64))["own"]
            out[..., self.m:] /= self.settings["message_scale"]
        return np.clip(out, -1.0, 1.0)
