"""The PyBullet world of the planar MDC chain, wrapped in one class (no ROS), and its joint
servos (``sim.servo``, numpy only: importing it does not load PyBullet)."""

__all__ = ['ChainWorld']


def __getattr__(name):
    if name == 'ChainWorld':  # PyBullet loads with the world, not with the servos
        from .world import ChainWorld

        return ChainWorld
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
