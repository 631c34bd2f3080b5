"""Controllers for the WAM reaching envs, all with the same ``reset(obs, info)`` / ``act(obs)`` interface."""

from .base import ObsLayout, Policy, PolicyBase

__all__ = ["ObsLayout", "Policy", "PolicyBase"]
