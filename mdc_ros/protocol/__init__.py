"""The runtime's protocol, ROS-free: plain state machines fed events and a clock.

- ``watchdog``: the physics' lockstep barrier (``Lockstep``) and realtime watchdog
  (``Realtime``, with its backpressure ``pacer.Pacer``), with the ``Status`` of a module (joining,
  live, late, braked);
- ``physics``: the physics node's rules around its watchdog (``Physics``): clamped and bad
  commands, what is said and logged, counts, the goal, state 0's endpoints, parameters, its
  report;
- ``lifecycle``: a module's lifecycle (``ModuleLifecycle``) and how others read it
  (``lifecycle_of``); ``arm_fit``: a module's fit to the arm's configuration (``ArmFit``: wait
  for it, take its values, or refuse); ``goal``: which goal messages a node takes
  (``accept_goal``);
- ``module``: every rule of a module (``ModuleProtocol``, shared: the states it answers,
  ``StateGate``, its law and command; ``GlobalModule`` and ``NeighbourModule``, made by
  ``module_protocol``; the neighbour relay, ``neighbour``); ``loop_clock``: its period and
  view age, integer ns; ``pacer``: the realtime backpressure;
- ``neighbour``: one module's side of the neighbour relay (``Neighbourhood``; with a cost, the
  null relay of the secondary term too), and ``network``, the relay of a whole chain on a
  simulated bus;
- ``monitor``: the monitor's rules (``MonitorPolicy``): which states it analyses, when it
  analyses the delayed loop, and what it warns about;
- ``report``: what a state machine asks a node to log (``Log``) or report (``Report``);
- ``clock``: the protocol's one time type, integer ns;
- ``verdict``: the launcher's verdict on a run (``RunVerdict``, a ``Verdict``): reached,
  unreachable, every joint braked, or running (and what is pending);
- ``supervision``: the launcher's fault schedule, restarts and rejoins (``Supervision``), and the
  events the verdict hears of them (``Fault``, ``Hold``, ``Resolve``).

Nothing here imports rclpy or pybullet (a test checks it): the nodes in ``mdc_ros.nodes`` and
the launcher translate messages into these calls and carry out what they return.
"""

from .module import PHYSICS_SILENCE, Gate, StateGate
from .pacer import Paced, Pacer
from .physics import (
    BrakedNow,
    CommandFault,
    Derived,
    GoalRefused,
    GoalTaken,
    Held,
    Physics,
    command_values,
    stall_text,
    startup_endpoints,
)
from .report import Health, Log, Report, Severity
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
    Drive,
    Late,
    Lockstep,
    Publish,
    Realtime,
    Refused,
    Release,
    Stalled,
    Status,
)

__all__ = [
    'ALL_BRAKED', 'Advance', 'BRAKED', 'Brake', 'BrakedNow', 'CommandFault', 'Decision',
    'Derived', 'Drive', 'Fault', 'Gate', 'GoalRefused', 'GoalTaken', 'Health', 'Held', 'Hold',
    'JOINING', 'LATE', 'LIVE', 'Late', 'Lockstep', 'Log', 'PHYSICS_SILENCE', 'Paced', 'Pacer',
    'Pending', 'Physics', 'Publish', 'REACHED', 'RUNNING', 'Realtime', 'Refused', 'Release',
    'Report', 'Resolve', 'RunVerdict', 'SETTLED_FOR', 'Severity', 'Stalled', 'StateGate',
    'Status', 'Summary', 'Supervision', 'UNREACHABLE', 'Verdict', 'command_values', 'stall_text',
    'startup_endpoints',
]
