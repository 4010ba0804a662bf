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

The one rule for goals no module can close is here too, ``goal_refusal``: every side applies it
(the core's ``simulate``, ``mdc-sim``, ``mdc-launch`` and the launch file through the parameter
checks, the physics and the modules at run time, ``mdc-goal`` by the physics' answer). A goal
that becomes unreachable later, because joints are braked after it was taken, is the monitor's
to report (``workspace``), not a refusal.

>>> import numpy as np
>>> from mdc_ros.core import Chain
>>> chain = Chain([100.0, 100.0, 100.0])
>>> reachable_with_locked(chain, np.zeros(3), [0.0, 50.0], locked=[1])   # joint 2 straight
False
>>> reachable_with_locked(chain, np.zeros(3), [0.0, 250.0], locked=[1])
True
>>> goal_refusal(chain, [0.0, 0.0])
'goal (0, 0) is at the base: module 1 has no view of it'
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
        ((3,) for the spatial arm's shell, ``goal_refusal``)
    inner, outer : float, radii of the annulus, chain unit (both 0 when every joint is braked)
    live : tuple of int, the 0-based live joints
    """

    centre: np.ndarray
    inner: float
    outer: float
    live: tuple

    def margin(self, point):
        """Signed distance from ``point`` into the annulus: >= 0 inside, < 0 outside."""
        point = finite_array('goal', point, self.centre.size, allow_batch=False)
        distance = float(np.linalg.norm(point - self.centre))
        return min(distance - self.inner, self.outer - distance)

    def contains(self, point, tol=0.0):
        """True when ``point`` is in the annulus, or within ``tol`` of it."""
        return self.margin(point) >= -float(tol)

    def describe(self):
        """One line for a log or a status: centre and radii."""
        shape = 'annulus' if self.centre.size == 2 else 'shell'
        centre = ', '.join(f'{v:.4g}' for v in self.centre)
        return (f'workspace: {shape} around ({centre}), radii '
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
    segments = np.where(np.diff(stops) == 1, chain.lengths[stops[:-1]],  # a link: exact
                        np.linalg.norm(points[stops[1:]] - points[stops[:-1]], axis=-1))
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


def point_text(point):
    """``(x, y)`` or ``(x, y, z)`` as a person reads it: ``(0, 100)``."""
    return '(' + ', '.join(f'{float(v):g}' for v in point) + ')'


def view_refusal(chain, goal):
    """The part of ``goal_refusal`` any module can apply on its own, whatever the angles, the
    braked joints and the tolerance: why ``goal`` is not a finite point of the chain's space
    away from the base, or None.

    >>> from mdc_ros.core import Chain
    >>> view_refusal(Chain([100.0]), [float('nan'), 1.0])
    'non-finite goal (nan, 1)'
    """
    goal = np.asarray(goal, dtype=float)
    shown = point_text(np.ravel(goal))
    if goal.shape != (chain.dim,):
        return f'goal {shown} must have {chain.dim} coordinates, got shape {goal.shape}'
    if not np.all(np.isfinite(goal)):
        return f'non-finite goal {shown}'
    if at_base(chain, goal):
        return f'goal {shown} is at the base: module 1 has no view of it'
    return None


def goal_refusal(chain, goal, theta=None, locked=(), tol=0.0):
    """Why no module can close ``goal``, in words a user reads, or None when it can be taken.

    The one rule for a goal that is given (at start, or sent to a running arm). It is refused
    when it is

    - not a finite point of the chain's space (x, y; the spatial arm x, y, z);
    - at the base: module 1 has no view of it, ever;
    - on the centre of a braked joint that cannot move (every joint before it braked): that
      module has no view of it, ever (a braked joint a live one upstream moves is not fixed);
      likewise the first live joint's centre, where that module has no view;
    - beyond the reach of the live joints: outside ``workspace(chain, theta, locked)`` by more
      than ``tol`` (with every joint braked, anywhere but the effector).

    Parameters
    ----------
    chain : Chain or SpatialChain
    goal : array_like, shape (dim,)
    theta : array_like, shape (n,), optional
        Current angles, rad. Without them only what holds at any angles is checked (finite,
        the base, the reach of the whole arm): what a module, or a configuration, can tell.
    locked : iterable of int
        0-based braked modules; needs ``theta``. The spatial arm's braked modules are not
        taken into account yet: its rule is the base and the shell of the whole arm.
    tol : float
        The goal tolerance, chain unit: a goal this close to the workspace is reachable.

    Examples
    --------
    >>> from mdc_ros.core import Chain
    >>> chain = Chain([100.0, 100.0, 100.0])
    >>> goal_refusal(chain, [0.0, 100.0]) is None
    True
    >>> goal_refusal(chain, [500.0, 0.0])
    'goal (500, 0) is beyond the reach of the live joints: 500 from (0, 0), outside the \
workspace: annulus around (0, 0), radii [0, 300]'
    >>> goal_refusal(chain, [0.0, 100.0], np.zeros(3), locked=[0])
    'goal (0, 100) is on the centre of joint_2, which cannot move (joint_1 braked): module 2 \
has no view of it'
    """
    refusal = view_refusal(chain, goal)
    if refusal is not None:
        return refusal
    goal = np.asarray(goal, dtype=float)
    shown = point_text(goal)
    locked = tuple(sorted({int(k) for k in np.atleast_1d(np.asarray(locked, dtype=int))}))
    if theta is None and locked:
        raise ValueError(f'locked modules {list(locked)} need theta')
    if chain.dim == 3:  # a yaw and a pitch per module: the whole arm reaches a shell
        outer = float(chain.lengths.sum())
        space = Workspace(np.zeros(3), max(0.0, 2.0 * float(chain.lengths.max()) - outer),
                          outer, tuple(range(chain.joints)))
    else:  # without angles: the whole arm's annulus, which does not depend on them
        theta = np.zeros(chain.n) if theta is None else theta
        space = workspace(chain, theta, locked)
    if space.live and chain.dim == 2:  # the joints up to the first live one cannot move
        fixed = [k for k in joints_at(chain, theta, goal) if k <= space.live[0] + 1]
        if fixed and fixed[0] > 1:
            k = fixed[0]
            braked = ', '.join(f'joint_{j}' for j in range(1, k))
            return (f'goal {shown} is on the centre of joint_{k}, which cannot move ({braked} '
                    f'braked): module {k} has no view of it')
    if space.contains(goal, max(float(tol), 0.0)):
        return None
    if not space.live:
        return (f'goal {shown} is beyond the reach of the live joints: every joint is braked, '
                f'the effector stays at {point_text(space.centre)}')
    distance = float(np.linalg.norm(goal - space.centre))
    live = '' if not locked else ' (' + ', '.join(f'joint_{k + 1}' for k in space.live) + ')'
    return (f'goal {shown} is beyond the reach of the live joints{live}: {distance:.4g} from '
            f'{point_text(space.centre)}, outside the {space.describe()}')
