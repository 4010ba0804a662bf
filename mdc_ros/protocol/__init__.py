"""The runtime's protocol, ROS-free: plain state machines fed events and a clock.

- ``watchdog``: the physics' lockstep barrier (``Lockstep``) and realtime watchdog
  (``Realtime``, with its backpressure ``Pacer``), with the joining / live / late / braked
  states of a module;
- ``module``: a module's rules for the joint states it answers (``StateGate``);
- ``monitor``: the monitor's rules (``MonitorPolicy``): which states it analyses, when it
  analyses the delayed loop, and what it warns about;
- ``verdict``: the launcher's verdict on a run (``RunVerdict``): reached, unreachable, every
  joint braked, or running (and what is pending).

Nothing here imports rclpy or pybullet (a test checks it): the nodes in ``mdc_ros.nodes`` and
the launcher translate messages into these calls and carry out what they return.
"""

from .module import PHYSICS_SILENCE, Gate, StateGate
from .verdict import (
    ALL_BRAKED,
    REACHED,
    RUNNING,
    SETTLED_FOR,
    UNREACHABLE,
    Decision,
    RunVerdict,
    Summary,
)
from .watchdog import (
    BRAKED,
    JOINING,
    LATE,
    LIVE,
    Advance,
    Brake,
    Late,
    Lockstep,
    Paced,
    Pacer,
    Publish,
    Realtime,
    Refused,
    Release,
    Stalled,
)

__all__ = [
    'ALL_BRAKED', 'BRAKED', 'JOINING', 'LATE', 'LIVE', 'PHYSICS_SILENCE', 'REACHED', 'RUNNING',
    'SETTLED_FOR', 'UNREACHABLE', 'Advance', 'Brake', 'Decision', 'Gate', 'Late', 'Lockstep',
    'Paced', 'Pacer', 'Publish',
    'Realtime', 'Refused', 'Release', 'RunVerdict', 'StateGate', 'Stalled', 'Summary',
]
