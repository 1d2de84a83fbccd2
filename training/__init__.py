"""Learned policies: trainers (ARS, DAgger, SB3's PPO/SAC/TD3, RLlib's MAPPO), evaluation, and the adapters
that make a run folder a Policy (``SB3Policy`` for model.zip, ``ExportedPolicy`` for policy.pt2)."""

from training.exported import ExportedPolicy
from training.sb3_policy import SB3Policy

__all__ = ["ExportedPolicy", "SB3Policy"]
