"""Every topic name of the runtime, the frame goals are given in, and the joint names.

Names are relative to the node's namespace (``NAMESPACE`` as launched) unless absolute. The QoS
each topic is published with is in docs/ros.md ("Topics and QoS").
"""

import operator

import numpy as np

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
OBSTACLES_TOPIC = 'obstacles'
"""The obstacles the physics has (a std_msgs/Float64MultiArray, latched: ``x_1, y_1, r_1, x_2,
...`` in base_link, the chain unit, the layout K ``obstacle`` of 3 ``x_y_r``;
``core.obstacles``), published at its start and whenever
its ``obstacles`` parameter takes a new set; every module keeps clear of these."""
OBSTACLE_HEIGHT_SHARE = 0.1
"""How tall the views draw an obstacle (``/mdc/markers``, the live view's scene), as a share of
the arm's reach."""
DIAGNOSTICS_TOPIC = '/diagnostics'
GOAL_STATUS = 'mdc/goal'
"""The name of the physics' answer to a goal on ``/diagnostics`` (a DiagnosticStatus): level OK
and ``answer`` ``taken``, or WARN, ``refused`` and ``reason``; ``x``, ``y`` (``z``) the goal as
sent."""
DESCRIPTION_TOPIC = '/robot_description'
BASE_FRAME = 'base_link'
DOF_PER_MODULE = (1, 2)
"""The joints a module may have: 1 (planar: a yaw) or 2 (spatial: a yaw, then a pitch)."""


def command_topic(index):
    """Module ``index``'s command: a one-joint sensor_msgs/JointState, ``velocity`` rad/s,
    ``header.stamp`` the stamp of the joint state it answers."""
    return f'module_{int(index)}/command'


def joint_state_topic(index):
    """Joint ``index``'s own state (neighbour topology): a one-joint sensor_msgs/JointState,
    its encoder alone, stamped like ``/joint_states``."""
    return f'module_{int(index)}/joint_state'


def relay_topic(index, kind):
    """Module ``index``'s relay of ``kind`` (``goal``, and under law ``boost``
    ``alignment_down``: to module index + 1; ``effector``, and ``alignment_up``: to module
    index - 1), a geometry_msgs/PointStamped (``protocol.neighbour``; an alignment relay's
    point is the sum's real and imaginary parts and its count)."""
    return f'module_{int(index)}/relay/{kind}'


def check_dof_per_module(value):
    """``value`` as an int in ``DOF_PER_MODULE``, or a ValueError naming it."""
    try:
        dof = operator.index(value)
    except TypeError:
        dof = None
    if isinstance(value, bool | np.bool_) or dof not in DOF_PER_MODULE:
        raise ValueError('dof_per_module must be 1 (planar: a yaw joint) or 2 (spatial: a yaw, '
                         f'then a pitch joint), got {value!r}')
    return dof


def joint_names(n, dof_per_module=1):
    """The chain's joints, base first, as every node reads them (and the URDF names them).

    Parameters
    ----------
    n : int
        Number of modules.
    dof_per_module : {1, 2}
        Joints per module.

    Returns
    -------
    list of str, n * dof_per_module entries
        ``joint_1`` .. ``joint_n`` (1); ``joint_1_yaw``, ``joint_1_pitch``, ..,
        ``joint_n_yaw``, ``joint_n_pitch`` (2), the order of the spatial joint vector.

    Raises
    ------
    ValueError
        If ``dof_per_module`` is neither 1 nor 2.

    Examples
    --------
    >>> joint_names(2)
    ['joint_1', 'joint_2']
    >>> joint_names(2, dof_per_module=2)
    ['joint_1_yaw', 'joint_1_pitch', 'joint_2_yaw', 'joint_2_pitch']
    """
    if check_dof_per_module(dof_per_module) == 1:
        return [f'joint_{i}' for i in range(1, int(n) + 1)]
    return [f'joint_{i}_{turn}' for i in range(1, int(n) + 1) for turn in ('yaw', 'pitch')]


def module_joints(names, index, dof_per_module=1):
    """Module ``index``'s (1-based) own joint names out of ``names``."""
    return names[dof_per_module * (index - 1):dof_per_module * index]
