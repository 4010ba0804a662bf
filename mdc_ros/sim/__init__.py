"""The PyBullet world of the planar MDC chain, wrapped in one class (no ROS)."""

from .world import ChainWorld

__all__ = ['ChainWorld']
