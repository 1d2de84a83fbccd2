"""Learned policies: PPO training on the native VecEnv, evaluation, and the SB3Policy adapter."""

from training.sb3_policy import SB3Policy

__all__ = ["SB3Policy"]
