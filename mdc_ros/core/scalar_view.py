"""Module i's view error as plain scalar arithmetic: the per-message form of ``module_error``.

``view.module_error`` builds every joint position with numpy and checks its input on each call;
for one module and a few dozen joints that costs a few hundred microseconds, most of it numpy's
per-call overhead, which is more than the rest of a ROS callback. ``ScalarView`` computes the
same number (the law of ``law.mdc_error`` restricted to one module) with ``math`` on Python floats:
one pass along the chain for the module's joint and the effector, two bearings, one wrap. The
chain and the module are fixed at construction, so nothing is checked or allocated per call.

Same conventions as ``module_error``: angles in rad (the paper's, clockwise from +y), the result
wrapped to (-pi, pi], and 0.0 where the module has no view (goal or effector on its joint).
Agreement with ``module_error`` to rounding (1e-12 rad) is tested.
"""

import math

from .law import DEGENERATE_DISTANCE
from .relay import closing_errors, view_error


class ScalarView:
    """Module ``index``'s (1-based) view error on ``chain``, for one configuration at a time.

    Examples
    --------
    >>> from mdc_ros.core import Chain
    >>> view = ScalarView(Chain([1.0, 1.0]), 2)
    >>> round(view.error([0.0, 0.0], 1.0, 1.0), 6)   # 90 deg clockwise, as module_error
    1.570796
    """

    def __init__(self, chain, index):
        index = int(index)
        if not 1 <= index <= chain.n:
            raise ValueError(f'module index must be in 1..{chain.n}, got {index}')
        self.n = chain.n
        self.joint = index - 1  # module i turns joint i, which sits at point p_{i-1}
        self.lengths = [float(length) for length in chain.lengths]
        self.limit = DEGENERATE_DISTANCE * chain.reach

    def error(self, theta, goal_x, goal_y):
        """The view error, rad, for joint angles ``theta`` (a sequence of n floats, rad)."""
        phi = x = y = joint_x = joint_y = 0.0
        joint = self.joint
        for k, length in enumerate(self.lengths):
            if k == joint:
                joint_x, joint_y = x, y
            phi += theta[k]
            x += length * math.sin(phi)
            y += length * math.cos(phi)
        return view_error((goal_x - joint_x, goal_y - joint_y), (x - joint_x, y - joint_y),
                          self.limit)


class SpatialView:
    """Module ``index``'s (1-based) yaw and pitch errors on a ``core.spatial.SpatialChain``, as
    plain scalar arithmetic: the per-message form of ``spatial.module_errors`` (the numpy form
    took 0.67 ms per call at n = 3 and 3.8 ms at n = 24, for one module's two numbers).

    One pass along the chain composes each module's frame from its two angles (a 3 x 3 rotation
    as three column vectors), notes this module's base and axes on the way, and ends at the
    effector; then the closing rotation (``spatial.closing_rotation``: its angle, its axis, the
    series near 0 and the tie-break behind) is projected on the two axes. Agreement with
    ``module_errors`` to rounding is tested.

    Examples
    --------
    >>> from mdc_ros.core import SpatialChain
    >>> view = SpatialView(SpatialChain([1.0]), 1)
    >>> [round(e, 6) for e in view.errors([0.0, 0.0], (0.0, 0.0, 1.0))]   # 90 deg up: pitch
    [0.0, 1.570796]
    """

    def __init__(self, chain, index):
        index = int(index)
        if not 1 <= index <= chain.n:
            raise ValueError(f'module index must be in 1..{chain.n}, got {index}')
        self.module = index - 1
        self.lengths = [float(length) for length in chain.lengths]
        self.limit = DEGENERATE_DISTANCE * chain.reach

    def errors(self, q, goal):
        """``[yaw error, pitch error]``, rad, for the 2n angles ``q`` (rad) and ``goal``
        (x, y, z); ``[0.0, 0.0]`` where the module has no view."""
        x_axis, y_axis, z_axis = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
        point = (0.0, 0.0, 0.0)
        base = yaw_axis = pitch_axis = None
        for k, length in enumerate(self.lengths):
            c, s = math.cos(q[2 * k]), math.sin(q[2 * k])  # R Rz(-yaw): columns 0 and 1 mix
            x_axis, y_axis = _mix(x_axis, y_axis, c, -s), _mix(x_axis, y_axis, s, c)
            if k == self.module:
                base, yaw_axis, pitch_axis = point, tuple(-v for v in z_axis), x_axis
            c, s = math.cos(q[2 * k + 1]), math.sin(q[2 * k + 1])  # R Rx(pitch): 1 and 2
            y_axis, z_axis = _mix(y_axis, z_axis, c, s), _mix(y_axis, z_axis, -s, c)
            point = tuple(p + length * a for p, a in zip(point, y_axis, strict=True))
        w = [e - b for e, b in zip(point, base, strict=True)]
        v = [g - b for g, b in zip(goal, base, strict=True)]
        return closing_errors(w, v, yaw_axis, pitch_axis, self.limit)


def _mix(first, second, a, b):
    """``a first + b second`` for two 3-vectors (tuples)."""
    return (a * first[0] + b * second[0], a * first[1] + b * second[1],
            a * first[2] + b * second[2])
