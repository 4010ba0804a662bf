"""The runtime's protocol, ROS-free: plain state machines fed events and a clock.

- ``watchdog``: the physics' lockstep barrier (``Lockstep``) and realtime watchdog
  (``Realtime``, with its backpressure ``Pacer``), with the ``Status`` of a module (joining,
  live, late, braked);
- ``physics``: the physics node's rules around its watchdog (``Physics``): clamped commands,
  what is said once, counts, the goal, its report;
- ``module``: a module's rules for the joint states it answers (``StateGate``);
- ``verdict``: the launcher's verdict on a run (``RunVerdict``): reached, unreachable, every
  joint braked, or running (and what is pending).

Nothing here imports rclpy or pybullet (a test checks it): the nodes in ``mdc_ros.nodes`` and
the launcher translate messages into these calls and carry out what they return.
"""

from .module import PHYSICS_SILENCE, Gate, StateGate
from .physics import (
    BadCommand,
    BrakedNow,
    Clamped,
    GoalRefused,
    GoalTaken,
    Held,
    Level,
    Physics,
    Report,
    UnknownTopic,
    stall_text,
)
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
    Drive,
    Late,
    Lockstep,
    Paced,
    Pacer,
    Publish,
    Realtime,
    Refused,
    Release,
    Stalled,
    Status,
)

__all__ = [
    'ALL_BRAKED', 'BRAKED', 'JOINING', 'LATE', 'LIVE', 'PHYSICS_SILENCE', 'REACHED', 'RUNNING',
    'SETTLED_FOR', 'UNREACHABLE', 'Advance', 'BadCommand', 'Brake', 'BrakedNow', 'Clamped',
    'Decision', 'Drive', 'Gate', 'GoalRefused', 'GoalTaken', 'Held', 'Late', 'Level', 'Lockstep',
    'Paced', 'Pacer', 'Physics', 'Publish', 'Realtime', 'Refused', 'Release', 'Report',
    'RunVerdict', 'StateGate', 'Stalled', 'Status', 'Summary', 'UnknownTopic', 'stall_text',
]
