"""Gymnasium environments of wam-ofc-gym (registered on ``import wam_ofc_gym``)."""

from .perturbation import ForcePulse, Obstacle, Perturbations
from .reach import WamReachEnv

__all__ = ["ForcePulse", "Obstacle", "Perturbations", "WamReachEnv"]
