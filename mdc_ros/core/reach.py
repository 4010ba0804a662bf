"""Which goals a chain can still reach when some of its joints are braked.

A braked joint keeps its angle, so the links between two consecutive live joints move as one
rigid segment. With live joints ``j_1 < ... < j_m`` (0-based) the point ``p_{j_1}`` (the first
live joint) cannot move at all: everything upstream of it is locked. From there the arm is an
m-segment planar chain with full (continuous) joints, whose segment lengths are the distances
``|p_{j_{s+1}} - p_{j_s}|`` (the last one ending at the effector); those distances depend only on
the locked angles, not on the live ones. Such a chain reaches exactly the closed annulus around
``p_{j_1}`` with outer radius ``R = sum of the segments`` and inner radius
``max(0, 2 * longest - R)``. Reachable does not mean the law gets there from every start (the
MDC law has saddle equilibria on the line through the goal); ``simulate(..., locked=...)`` says
what the law does.

The degenerate goals the runtime must refuse or report are also named here: a goal at the base
(module 1 has no view of it, ever) and a goal on a joint (that module has no view and holds).

>>> import numpy as np
>>> from mdc_ros.core import Chain
>>> chain = Chain([100.0, 100.0, 100.0])
>>> reachable_with_locked(chain, np.zeros(3), [0.0, 50.0], locked=[1])   # joint 2 straight
False
>>> reachable_with_locked(chain, np.zeros(3), [0.0, 250.0], locked=[1])
True
"""

from dataclasses import dataclass

import numpy as np

from ._checks import finite_array
from .law import DEGENERATE_DISTANCE, check_goal
from .modes import _live_joints


@dataclass(frozen=True, eq=False)
class Workspace:
    """The set a chain with braked joints can still put its effector on: an annulus.

    Attributes
    ----------
    centre : (2,) the first live joint (it cannot move); the effector when every joint is braked
    inner, outer : float, radii of the annulus, chain unit (both 0 when every joint is braked)
    live : tuple of int, the 0-based live joints
    """

    centre: np.ndarray
    inner: float
    outer: float
    live: tuple

    def margin(self, point):
        """Signed distance from ``point`` into the annulus: >= 0 inside, < 0 outside."""
        distance = float(np.linalg.norm(check_goal(point) - self.centre))
        return min(distance - self.inner, self.outer - distance)

    def contains(self, point, tol=0.0):
        """True when ``point`` is in the annulus, or within ``tol`` of it."""
        return self.margin(point) >= -float(tol)

    def describe(self):
        """One line for a log or a status: centre and radii."""
        x, y = self.centre
        return (f'workspace: annulus around ({x:.4g}, {y:.4g}), radii '
                f'[{self.inner:.4g}, {self.outer:.4g}]')


def workspace(chain, theta, locked=()):
    """The reachable annulus of ``chain`` at ``theta`` with the ``locked`` (0-based) joints held.

    Parameters
    ----------
    chain : Chain
    theta : array_like, shape (n,)
        Current angles, rad; only the locked ones (and those upstream of the first live joint)
        matter.
    locked : iterable of int
        0-based braked joints.

    Returns
    -------
    Workspace

    Examples
    --------
    >>> from mdc_ros.core import Chain
    >>> w = workspace(Chain([100.0, 100.0, 100.0]), np.zeros(3), locked=[0])
    >>> w.centre.tolist(), w.inner, w.outer
    ([0.0, 100.0], 0.0, 200.0)
    """
    theta = finite_array('theta', theta, chain.n, allow_batch=False)
    live = _live_joints(chain, tuple(locked))  # any iterable: list, range, set, array
    points = chain.points(theta)
    if live.size == 0:
        return Workspace(points[-1].copy(), 0.0, 0.0, ())
    # p_k is where joint k (0-based) sits; the effector is p_n
    stops = np.append(live, chain.n)
    segments = np.linalg.norm(points[stops[1:]] - points[stops[:-1]], axis=-1)
    outer = float(segments.sum())
    inner = max(0.0, 2.0 * float(segments.max()) - outer)
    return Workspace(points[live[0]].copy(), inner, outer, tuple(int(k) for k in live))


def reachable_with_locked(chain, theta, goal, locked=(), tol=0.0):
    """True when some setting of the live joints puts the effector within ``tol`` of ``goal``.

    Parameters
    ----------
    chain : Chain
    theta : array_like, shape (n,)
        Current angles, rad (the braked joints keep theirs).
    goal : array_like, shape (2,)
    locked : sequence of int
        0-based braked joints.
    tol : float
        Distance the effector may stay from the goal (the runtime's ``goal_tolerance``).
    """
    goal = check_goal(goal)
    if goal.shape != (2,):
        raise ValueError(f'goal must have shape (2,), got {goal.shape}')
    return workspace(chain, theta, locked).contains(goal, tol)


def joints_at(chain, theta, point):
    """The 1-based modules whose joint lies on ``point`` (within the law's degenerate distance).

    Module 1's joint is the base, so a goal at the base gives ``[1]`` whatever ``theta`` is.

    >>> from mdc_ros.core import Chain
    >>> joints_at(Chain([100.0, 100.0]), [0.0, 0.0], [0.0, 100.0])
    [2]
    """
    theta = finite_array('theta', theta, chain.n, allow_batch=False)
    point = check_goal(point)
    joints = chain.points(theta)[:-1]
    close = np.linalg.norm(joints - point, axis=-1) <= DEGENERATE_DISTANCE * chain.reach
    return [int(k) + 1 for k in np.flatnonzero(close)]


def at_base(chain, goal):
    """True when ``goal`` is the base, where module 1 can never see it."""
    return bool(np.linalg.norm(finite_array('goal', goal, chain.dim))
                <= DEGENERATE_DISTANCE * chain.reach)
