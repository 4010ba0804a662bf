"""The runtime's protocol, ROS-free: plain state machines fed events and a clock.

- ``watchdog``: the physics' lockstep barrier (``Lockstep``) and realtime watchdog
  (``Realtime``, with its backpressure ``Pacer``), with the joining / live / late / braked
  states of a module;
- ``module``: a module's rules for the joint states it answers (``StateGate``);
- ``verdict``: the launcher's verdict on a run (``RunVerdict``, a ``Verdict``): reached,
  unreachable, every joint braked, or running (and what is pending);
- ``supervision``: the launcher's fault schedule, restarts and rejoins (``Supervision``), and the
  events the verdict hears of them (``Fault``, ``Hold``, ``Resolve``).

Nothing here imports rclpy or pybullet (a test checks it): the nodes in ``mdc_ros.nodes`` and
the launcher translate messages into these calls and carry out what they return.
"""

from .module import PHYSICS_SILENCE, Gate, StateGate
from .supervision import Supervision
from .verdict import (
    ALL_BRAKED,
    REACHED,
    RUNNING,
    SETTLED_FOR,
    UNREACHABLE,
    Decision,
    Fault,
    Hold,
    Pending,
    Resolve,
    RunVerdict,
    Summary,
    Verdict,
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
    'Fault', 'Hold', 'Pending', 'Resolve', 'Supervision', 'Verdict',
]
