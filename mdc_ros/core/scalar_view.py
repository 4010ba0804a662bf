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
from .relay import view_error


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
