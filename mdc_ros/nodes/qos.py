"""Every topic of the runtime with its QoS profile, in one place.

Topic names are relative to the node's namespace (``/mdc`` as launched) unless absolute.

- state (``/joint_states``): reliable, keep last ``HISTORY`` (1000). Lockstep must not lose a
  step, and a best-effort subscriber (RViz, a sensor-data reader) still matches a reliable
  publisher. The deep writer history is for the readers outside the loop (the monitor, the
  launcher's record, the bag recorder): one descheduled for a while on a loaded machine
  overflows its UDP receive buffer, and a reliable writer can resend only what it still keeps;
  keeping the last 10 lost a few states, commands and analyses in about one bag of ten (at 400
  states/s that is 25 ms of slack; 1000 is 2.5 s). A reader that wants only the newest
  (``LATEST``) still gets only the newest.
- commands: reliable, keep last ``HISTORY``. A command is a one-joint sensor_msgs/JointState (the
  module's joint name, ``velocity`` = the command in rad/s) stamped with the state it answers:
  one message is the answer and the proof of life (no separate heartbeat).
- goal, in: ``/mdc/goal`` (geometry_msgs/PointStamped) and ``/goal_pose`` (PoseStamped, RViz's
  "2D Goal Pose" tool) are read reliable + volatile, depth 10 (``GOAL_IN``): the default QoS of
  ``ros2 topic pub`` and of RViz's tools, and a transient-local publisher matches it too. Only
  the physics, the goal keeper, reads them.
- goal, current: the keeper republishes each goal it accepted on ``/mdc/current_goal``,
  reliable + transient local, depth 1 (``GOAL``), so a late joiner (a module restarted, the
  monitor, the launcher) gets the current goal at once. A person never has to type that QoS.
- analysis (eigs, stability, effector, markers): reliable, keep last ``HISTORY``.
- braked joints: reliable + transient local, depth 1 (a state, published on change).
- neighbour topology: each joint's own state (``module_<i>/joint_state``) and each module's two
  relays (``module_<i>/relay/goal``, ``module_<i>/relay/effector``): reliable + transient local,
  depth 1 (``LATCHED``), so a module that starts reading one (a restart, or routing around a dead
  neighbour) gets its last value at once. One value per state is outstanding per topic.
- diagnostics (``/diagnostics``): reliable, keep last 10, as diagnostic_aggregator reads it.
- ``/robot_description`` (std_msgs/String, the chain's URDF, ``mdc_ros.urdf``): reliable +
  transient local, depth 1 (``DESCRIPTION``), published once at the physics' start, as
  robot_state_publisher publishes it, so RViz and any late joiner get it.
- ``/clock``: reliable, depth 1 (matches rclpy's best-effort time-source subscription too).
- realtime readers of states (modules, monitor) and commands (physics): reliable, keep last 1
  (``LATEST``, via ``state_reader``). Only the newest sample counts there, so a reader that falls
  behind skips to it instead of answering a queue of old ones: under overload the latency stays
  one period, not ten. History depth is not part of QoS matching, so any publisher still matches.
- observers that must see every lockstep state although they are not in the loop (the monitor,
  the launcher's record): reliable, keep last 1000 (``BACKLOG``): the physics does not wait for
  them, so they may fall behind for a while and catch up.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..urdf import joint_names as urdf_joint_names

HISTORY = 1000
STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=HISTORY, reliability=ReliabilityPolicy.RELIABLE
)
COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=HISTORY, reliability=ReliabilityPolicy.RELIABLE
)
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
GOAL = LATCHED
GOAL_IN = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
)
BRAKED = LATCHED
ANALYSIS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=HISTORY, reliability=ReliabilityPolicy.RELIABLE
)
LATEST = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE
)
BACKLOG = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)
CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE
)

NAMESPACE = '/mdc'
"""Where the launcher puts every node (``-r __ns:=/mdc``); the CLIs address topics in it."""
JOINT_STATES = '/joint_states'
CLOCK_TOPIC = '/clock'
GOAL_TOPIC = 'goal'
GOAL_POSE_TOPIC = '/goal_pose'
CURRENT_GOAL_TOPIC = 'current_goal'
EFFECTOR_TOPIC = 'effector'
EIGS_TOPIC = 'eigs'
STABILITY_TOPIC = 'stability'
MARKERS_TOPIC = 'markers'
BRAKED_TOPIC = 'braked'
BASE_FRAME = 'base_link'
JOINT_STATE = LATCHED
RELAY = LATCHED
DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
)
DIAGNOSTICS_TOPIC = '/diagnostics'
DESCRIPTION = LATCHED
DESCRIPTION_TOPIC = '/robot_description'


def state_reader(mode, observer=False):
    """The QoS a node reads ``/joint_states`` with: every state in lockstep (an ``observer``,
    outside the loop, with a deep queue), the newest in realtime."""
    if mode != 'lockstep':
        return LATEST
    return BACKLOG if observer else STATE


def command_topic(index):
    """Module ``index``'s command: a one-joint sensor_msgs/JointState, ``velocity`` rad/s,
    ``header.stamp`` the stamp of the joint state it answers."""
    return f'module_{int(index)}/command'


def joint_names(n, dof_per_module=1):
    """The names every node reads joint states by: ``joint_1`` .. ``joint_n``, or with two
    joints per module ``joint_1_yaw``, ``joint_1_pitch``, .. (``mdc_ros.urdf.joint_names``)."""
    return urdf_joint_names(n, dof_per_module)


def module_joints(names, index, dof_per_module=1):
    """Module ``index``'s (1-based) own joint names out of ``names``."""
    return names[dof_per_module * (index - 1):dof_per_module * index]


def joint_state_topic(index):
    """Joint ``index``'s own state (neighbour topology): a one-joint sensor_msgs/JointState,
    its encoder alone, stamped like ``/joint_states``."""
    return f'module_{int(index)}/joint_state'


def relay_topic(index, kind):
    """Module ``index``'s relay of ``kind`` (``goal``: to module index + 1; ``effector``: to
    module index - 1), a geometry_msgs/PointStamped (``protocol.neighbour``)."""
    return f'module_{int(index)}/relay/{kind}'
