"""One module's own view: the error module i computes from what it sees, nothing more.

This is the per-module form of ``mdc_error``: a module node needs only its own entry. It is the
same arithmetic as ``law.mdc_error`` on one row, so a distributed run reproduces the central one
bit for bit.
"""

import numpy as np

from .law import DEGENERATE_DISTANCE, check_goal, no_view, view_angle


def module_error(chain, theta, goal, index):
    """Module ``index``'s view error, rad, wrapped to (-pi, pi].

    Parameters
    ----------
    chain : Chain
    theta : array_like, shape (n,)
        Joint angles of the whole chain, rad (module i needs them to locate its joint and the
        effector).
    goal : array_like, shape (2,)
        Goal in the base frame, chain unit.
    index : int
        The module, 1-based as in the paper (1 = the base joint).

    Returns
    -------
    float
        The signed angle from the effector direction to the goal direction seen from joint
        ``index``; 0.0 where the module has no view (goal or effector on its joint), +pi where
        the goal is exactly behind (``law.no_view``, ``law.is_behind``).

    Examples
    --------
    >>> from mdc_ros.core import Chain
    >>> round(module_error(Chain([1.0, 1.0]), [0.0, 0.0], [1.0, 1.0], 2), 6)   # 90 deg clockwise
    1.570796
    """
    index = int(index)
    if not 1 <= index <= chain.n:
        raise ValueError(f'module index must be in 1..{chain.n}, got {index}')
    theta = chain.check_theta(theta)
    if theta.ndim != 1:
        raise ValueError(f'theta must have shape ({chain.n},), got {theta.shape}')
    points = chain.points(theta)
    joint = points[index - 1]
    to_goal = check_goal(goal) - joint
    to_effector = points[-1] - joint
    if no_view(np.linalg.norm(to_goal), np.linalg.norm(to_effector),
               DEGENERATE_DISTANCE * chain.reach):
        return 0.0
    return float(view_angle(to_goal, to_effector))
