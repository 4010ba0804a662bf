"""A secondary objective in the self-motion, from local information: joint limits and obstacle
clearance (gradient projection, Liegeois 1977, decentralised). Planar, numpy only.

Module i knows its Jacobian column ``j_i = perp(e - p_{i-1})`` (its view of the effector,
turned: the effector's velocity when joint i turns alone) and its share ``s_i`` of the
secondary cost's descent direction. Two sums over every module, relayed as the alignment sum S
of law ``boost`` is (upstream partial sums, downstream totals), complete the projection:

    M = J J^T = sum_i j_i j_i^T  (2 x 2),    b = J s = sum_i j_i s_i  (2-vector),
    q_i = s_i - j_i^T (M + lambda^2 I)^-1 b  =  ((I - J^+ J) s)_i   (lambda = 0).

Module i's command is ``theta_dot_i = gain * error_i + k_null * q_i``, saturated at its limits
(``saturate``). ``J q = lambda^2 (M + lambda^2 I)^-1 J s``: with lambda = 0 the secondary term
does not move the effector to first order. ``damping`` sets lambda only near the singular
set (every j_i parallel: the arm and its effector on one line, the straight arm among them),
where ``M^-1`` blows up.

The cost ``H = sum_i (B_i(theta_i) + C_i(d_i))``, its descent ``s = -grad H`` taken per module:

- joint limit, ``limit_share``: with ``delta_i`` the distance to the nearer limit and the band
  ``w_i = band * (upper_i - lower_i)``, ``B_i = (w_i / 2) max(0, 1 - delta_i / w_i)^2``, so
  ``-dB_i/dtheta_i = +-max(0, 1 - delta_i / w_i)``, pointing away from the limit: 0 in the
  middle band, 1 at the limit (C^1, bounded, so the Euler step stays stable). Zero in the
  middle band, it leaves the goal's self-motion free there; the optional centring term
  ``c h_i / 2 ((theta_i - m_i) / h_i)^2`` (m_i, h_i the range's middle and half width), descent
  ``-c (theta_i - m_i) / h_i``, makes the cost strictly convex in theta, so that it, not the
  start, selects the final configuration.
- clearance, ``clearance_share``: ``d_i`` is link i's signed distance to the nearest obstacle
  circle (negative: penetration), ``x_i`` its closest point on the link, ``n_i`` the unit
  normal from the circle's centre to ``x_i``; ``C_i = (D / 2 l_i) max(0, 1 - d_i / D)^2`` with
  the influence distance ``D``, and turning joint i alone moves ``x_i`` by
  ``perp(x_i - p_{i-1})``, so ``-dC_i/dtheta_i = rho_i n_i . perp(x_i - p_{i-1}) / l_i``,
  ``rho_i = max(0, 1 - d_i / D)``. That is link i's own cost through its own joint only: the
  gradient of ``C_k`` of the links k > i downstream w.r.t. theta_i is left out (``relayed=True``
  adds it from two more relayed sums, ``sum_k f_k`` and ``sum_k f_k . perp(x_k)`` over the
  downstream links, ``f_k = rho_k n_k / l_k``: then s is the exact gradient).

What module i must know (``NEEDS``): its angle and limits, its view of the effector
``e - p_{i-1}`` (for j_i; the law already has it), its link's clearance (computed from the
obstacles and its link's pose, which the null relay brings down the chain), and the relayed
sums. The null relay, in base_link (``pose_downstream``, ``module_null``, ``null_weights``;
``neighbour_null`` runs it for a whole chain): joint poses go down with the goal; the partial
sums ``(M, b, F, T)`` of modules i..n go up with the effector, each module adding its own term
(its share needs ``F``, ``T`` from above and its pose from below); the lowest live module
turns the chain's sums into ``w = (M + lambda^2 I)^-1 b`` and ``w`` goes down, so that
``q_i = s_i - j_i . w``. Three O(1) values per module per state, three passes of n - 1 hops.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ._checks import finite_array, positive_scalar
from .goal import Outcome, goal_reached, settled
from .kinematics import perp
from .law import check_goal, mdc_field
from .limits import limits_of, saturate
from .obstacles import check_obstacles, link_clearance, obstacle_refusal
from .relay import effector_upstream, rotate
from .simulate import default_dt

SINGULAR_SHARE = 1e-3
"""Damping starts when the smaller eigenvalue of M = J J^T falls below this share of its trace
(condition number above about 1e3)."""

BAND = 0.1
"""Default joint-limit band: the barrier acts within this share of the range of each limit."""

INFLUENCE = 0.5
"""Default influence distance of an obstacle, in links (``influence * mean link length``)."""

NEEDS = (
    ('its angle theta_i and limits lower_i, upper_i', 'encoder; configuration'),
    ('its view of the effector e - p_(i-1) (for j_i)', 'itself (the law has it)'),
    ("its joint's pose (x, y, bearing) in base_link", 'null relay: module i - 1 (module 1: the '
     'base)'),
    ('the obstacles (x, y, r)', '/mdc/obstacles (the physics)'),
    ("its link's distance d_i, closest point x_i, normal n_i", 'itself: its link (pose, '
     'angle, length) and the obstacles'),
    ('M = sum j_k j_k^T, b = sum j_k s_k, F, T over k >= i', 'null relay: module i + 1 '
     '(partial sums)'),
    ('w = (M + lambda^2 I)^-1 b of the chain', 'null relay: module i - 1 (the lowest live '
     'module: its own sums)'),
)
"""What module i needs for the secondary term, and where it gets it (docs/nullspace.md)."""


def columns(chain, theta):
    """Every module's Jacobian column ``j_i = perp(e - p_{i-1})``, shape (..., n, 2)."""
    points = chain.points(theta)
    return perp(points[..., -1:, :] - points[..., :-1, :])


def projection_sums(column, share):
    """The two relayed sums: ``M = sum_i j_i j_i^T`` (..., 2, 2) and ``b = sum_i j_i s_i``
    (..., 2), from the columns (..., n, 2) and shares (..., n)."""
    return (np.einsum('...ia,...ib->...ab', column, column),
            np.einsum('...ia,...i->...a', column, share))


def damped_inverse(jjt, singular_share=SINGULAR_SHARE):
    """``(M + lambda^2 I)^-1`` of M = J J^T (..., 2, 2), with ``lambda^2 = max(0, singular_share
    * trace M - m_min)``, ``m_min`` M's smaller eigenvalue: no damping while M is well
    conditioned (the projection exact), and near the singular set the smaller eigenvalue lifted
    to ``singular_share * trace M``, so the secondary command stays within about
    ``1 / sqrt(singular_share)`` times ``|s|`` instead of growing without bound. Module i
    computes it from M alone.

    >>> damped_inverse(np.diag([4.0, 1.0])).round(3)
    array([[0.25, 0.  ],
           [0.  , 1.  ]])
    """
    trace = np.trace(jjt, axis1=-2, axis2=-1)
    smallest = np.linalg.eigvalsh(jjt)[..., 0]
    damping = np.maximum(0.0, singular_share * trace - smallest)
    return np.linalg.inv(jjt + damping[..., None, None] * np.eye(2))


def module_projection(column, share, jjt, js, singular_share=SINGULAR_SHARE):
    """Module i's secondary command ``q_i = s_i - j_i^T (M + lambda^2 I)^-1 b`` from its own
    column (..., 2) and share (...), and the relayed sums M (..., 2, 2), b (..., 2). Broadcasts:
    columns (..., n, 2) with shares (..., n) give every module's at once."""
    column, share = np.asarray(column, dtype=float), np.asarray(share, dtype=float)
    if share.shape != column.shape[:-1]:
        raise ValueError(f'one share per column, got shapes {column.shape}, {share.shape}')
    weighted = np.einsum('...ab,...b->...a', damped_inverse(jjt, singular_share), js)
    along = weighted[..., None, :] if weighted.ndim < column.ndim else weighted
    return share - np.sum(column * along, axis=-1)


def null_space_command(chain, theta, share, singular_share=SINGULAR_SHARE):
    """``(I - J^+ J) s`` as the modules compute it (``module_projection`` over the relayed
    sums), shape (..., n). Examples: the effector does not move to first order.

    >>> from mdc_ros.core import Chain
    >>> chain, theta = Chain([1.0, 1.0, 1.0]), np.array([0.3, 0.9, -0.4])
    >>> q = null_space_command(chain, theta, np.array([1.0, 0.0, 0.0]))
    >>> bool(np.allclose(chain.jacobian(theta) @ q, 0.0, atol=1e-12))
    True
    """
    column = columns(chain, theta)
    share = np.asarray(share, dtype=float)
    return module_projection(column, share, *projection_sums(column, share), singular_share)


NULL_ZERO = (0.0,) * 8
"""The null relay's partial sums beyond the tip: ``(Mxx, Mxy, Myy, bx, by, Fx, Fy, T)``."""
NULL_NAMES = ('m_xx', 'm_xy', 'm_yy', 'b_x', 'b_y', 'f_x', 'f_y', 't')
"""The names of the null relay's eight partial sums, as ``/mdc/module_<i>/relay/null_up``
carries them."""
BASE_POSE = (0.0, 0.0, 0.0)
"""Joint 1's pose ``(x, y, bearing)`` in base_link: at the base, its link 0 along +y."""


@dataclass(frozen=True)
class ModuleCost:
    """What module i knows of the secondary cost: its joint's limits ``lower``, ``upper``
    (rad; +-inf: none), the ``band``, the ``obstacles`` (K, 3), their ``influence`` D, whether
    its clearance share takes the links downstream too (``relayed``), the chain's ``reach``
    (a length scale) and the ``weight`` of the clearance share."""

    lower: float
    upper: float
    band: float
    obstacles: np.ndarray
    influence: float
    relayed: bool
    reach: float
    weight: float = 1.0


def module_cost(chain, index, secondary):
    """Module ``index``'s ``ModuleCost`` of ``secondary`` on ``chain``."""
    lower, upper = check_limits(chain, secondary.limits)
    influence = (INFLUENCE * chain.reach / chain.n if secondary.influence is None
                 else positive_scalar('influence', secondary.influence))
    return ModuleCost(float(lower[index - 1]), float(upper[index - 1]), secondary.band,
                      check_obstacles(secondary.obstacles), influence, secondary.relayed,
                      chain.reach, secondary.clearance_weight)


def pose_downstream(pose, theta, length):
    """Joint i + 1's pose ``(x, y, bearing)`` in base_link from joint i's ``pose``, module i's
    angle ``theta`` and its link ``length``: what module i sends module i + 1, as the goal."""
    x, y, bearing = pose
    bearing = bearing + theta
    return (x + length * math.sin(bearing), y + length * math.cos(bearing), bearing)


def module_null(pose, theta, length, effector, above, cost):
    """Module i's step of the null relay, in base_link: ``(s_i, j_i, partial)`` from its
    joint's ``pose`` (relayed down), its angle, its link ``length``, its view of the effector
    ``effector`` = ``E_i`` (the law's relay, in the frame of link i - 1), the partial sums of
    the modules above ``above`` (``NULL_ZERO`` at the tip) and its ``cost``
    (``ModuleCost``). ``s_i`` is its share of the descent (``descent``'s entry i), ``j_i`` its
    column of J, ``partial`` the sums ``(M, b, F, T)`` of modules i..n that it sends module
    i - 1 (``F``, ``T``: the clearance's downstream sums, ``clearance_share``). Plain floats,
    a few microseconds: a module runs it once per state."""
    mxx, mxy, myy, bx, by, fx, fy, moment = above
    x0, y0, bearing = pose
    bearing = bearing + theta
    x1, y1 = x0 + length * math.sin(bearing), y0 + length * math.cos(bearing)
    vx, vy = rotate(effector, pose[2])  # e - p_(i-1), in base_link
    jx, jy = vy, -vx  # perp
    share = _limit_share(theta, cost.lower, cost.upper, cost.band)
    if len(cost.obstacles) and cost.weight:
        distance, (cx, cy), (nx, ny) = _segment_clearance(x0, y0, x1, y1, length,
                                                          cost.obstacles, cost.reach)
        rho = max(0.0, 1.0 - distance / cost.influence) if math.isfinite(distance) else 0.0
        px, py = rho * nx / length, rho * ny / length  # f_i
        if cost.relayed:
            fx, fy = fx + px, fy + py
            moment = moment + (px * cy + py * -cx)  # f_i . perp(x_i)
            clearance = moment - (fx * y0 + fy * -x0)  # - F_i . perp(p_(i-1))
        else:
            clearance = px * (cy - y0) + py * -(cx - x0)
        share = share + cost.weight * clearance
    return share, (jx, jy), (mxx + jx * jx, mxy + jx * jy, myy + jy * jy, bx + jx * share,
                             by + jy * share, fx, fy, moment)


def _limit_share(theta, lower, upper, band):
    """``limit_share`` of one joint, plain floats."""
    width = band * (upper - lower)
    if not math.isfinite(width):
        return 0.0
    return max(0.0, 1.0 - (theta - lower) / width) - max(0.0, 1.0 - (upper - theta) / width)


def _segment_clearance(x0, y0, x1, y1, length, obstacles, reach):
    """``segment_clearance`` of one link, plain floats: ``(distance, closest, normal)``."""
    best = (math.inf, (x0, y0), (0.0, 0.0))
    lx, ly = x1 - x0, y1 - y0
    for cx, cy, radius in obstacles.tolist():
        along = min(1.0, max(0.0, ((cx - x0) * lx + (cy - y0) * ly) / (lx * lx + ly * ly)))
        px, py = x0 + along * lx, y0 + along * ly
        ox, oy = px - cx, py - cy
        gap = math.hypot(ox, oy)
        if gap - radius < best[0]:
            normal = (ox / gap, oy / gap) if gap > 1e-12 * reach else (ly / length,
                                                                        -lx / length)
            best = (gap - radius, (px, py), normal)
    return best


def null_weights(total, singular_share=SINGULAR_SHARE):
    """``w = (M + lambda^2 I)^-1 b`` (base_link) from the chain's sums ``total`` (module 1's
    partial, or the lowest live module's): what travels down, so that module i's secondary
    command is ``q_i = s_i - j_i . w`` (``module_projection``). ``damped_inverse``'s rule in
    plain floats."""
    mxx, mxy, myy, bx, by = total[:5]
    trace = mxx + myy
    smallest = trace / 2.0 - math.hypot((mxx - myy) / 2.0, mxy)
    damping = max(0.0, singular_share * trace - smallest)
    a, d = mxx + damping, myy + damping
    det = a * d - mxy * mxy
    if det == 0.0:  # no live module sees the effector: no projection
        return (0.0, 0.0)
    return ((d * bx - mxy * by) / det, (a * by - mxy * bx) / det)


def neighbour_null(chain, theta, secondary):
    """Every module's ``q_i`` as the neighbour relay gives it (``pose_downstream``,
    ``module_null`` up from the tip, ``null_weights`` at module 1, down again): equal to
    ``null_space_command(chain, theta, descent(chain, theta, secondary))`` to rounding
    (``test/test_secondary.py``).

    >>> from mdc_ros.core import Chain
    >>> chain, theta = Chain([1.0, 1.0, 1.0]), np.array([0.3, 0.9, 2.6])
    >>> rule = Secondary(limits=[-2.7, 2.7], obstacles=[[1.2, 1.5, 0.3]])
    >>> bool(np.allclose(neighbour_null(chain, theta, rule), null_space_command(
    ...     chain, theta, descent(chain, theta, rule)), rtol=1e-12, atol=1e-12))
    True
    """
    lengths = [float(length) for length in chain.lengths]
    theta = [float(t) for t in chain.check_theta(theta).reshape(-1)]
    poses = [BASE_POSE]
    for i in range(chain.n - 1):
        poses.append(pose_downstream(poses[-1], theta[i], lengths[i]))
    effector, above, steps = (0.0, 0.0), NULL_ZERO, [None] * chain.n
    for i in reversed(range(chain.n)):
        effector = effector_upstream(effector, theta[i], lengths[i])
        share, column, above = module_null(poses[i], theta[i], lengths[i], effector, above,
                                           module_cost(chain, i + 1, secondary))
        steps[i] = (share, column)
    w = null_weights(above)
    return np.array([share - (column[0] * w[0] + column[1] * w[1]) for share, column in steps])


def secondary_acts(k_null, dof, limits, obstacles):
    """Whether a module's secondary term has anything to do: ``k_null`` > 0, the planar arm
    (``dof`` 1; the spatial arm's limits saturate only), and joint ``limits`` or ``obstacles``
    (K, 3, or the flat list). A module for which it has not reads no ``/mdc/obstacles`` and
    sends no null relay: the arm's endpoints and messages are those of eq. 1."""
    return k_null > 0.0 and dof == 1 and (limits is not None or len(obstacles) > 0)


def check_limits(chain, limits):
    """``(lower, upper)`` each (n,) rad from ``limits`` (2,) for every module or (n, 2), by
    ``core.limits.limits_of``'s rules (a ValueError naming the bad limit). ``None``: no limits
    (``-inf, inf``)."""
    if limits is None:
        return np.full(chain.n, -np.inf), np.full(chain.n, np.inf)
    return limits_of(np.asarray(limits, dtype=float).ravel().tolist(), chain.n)


def limit_share(theta, lower, upper, band=BAND):
    """Each module's joint-limit descent ``-dB_i/dtheta_i`` (..., n): 0 in the middle band,
    rising linearly to 1 at the limit, pointing away from it (see the module docstring).

    >>> limit_share(np.radians([0.0, 140.0, -145.0]), np.radians([-150.0] * 3),
    ...             np.radians([150.0] * 3)).round(3)
    array([ 0.   , -0.667,  0.833])
    """
    width = band * (upper - lower)
    with np.errstate(invalid='ignore'):
        near_upper = np.where(np.isfinite(width), np.maximum(0.0, 1.0 - (upper - theta) / width),
                              0.0)
        near_lower = np.where(np.isfinite(width), np.maximum(0.0, 1.0 - (theta - lower) / width),
                              0.0)
    return near_lower - near_upper


def clearance_share(chain, theta, obstacles, influence, relayed=False):
    """Each module's clearance descent (..., n): ``rho_i n_i . perp(x_i - p_{i-1}) / l_i``, its
    own link through its own joint; with ``relayed`` the exact ``-dC/dtheta_i`` of every link
    k >= i (see the module docstring). ``influence``: D, length unit."""
    distance, closest, normal = link_clearance(chain, theta, obstacles)
    rho = np.where(np.isfinite(distance), np.maximum(0.0, 1.0 - distance / influence), 0.0)
    push = rho[..., None] * normal / chain.lengths[:, None]  # f_i
    joints = chain.points(theta)[..., :-1, :]
    if not relayed:
        return np.sum(push * perp(closest - joints), axis=-1)
    # sum_{k >= i} f_k . perp(x_k - p_{i-1}) from two downstream (suffix) sums.
    total = np.flip(np.cumsum(np.flip(push, -2), axis=-2), -2)
    moment = np.flip(np.cumsum(np.flip(np.sum(push * perp(closest), axis=-1), -1), axis=-1), -1)
    return moment - np.sum(total * perp(joints), axis=-1)


@dataclass(frozen=True, eq=False)
class Secondary:
    """The secondary objective's settings.

    Attributes
    ----------
    limits : (2,) or (n, 2) rad, or None (no limits, no saturation, no barrier)
    obstacles : (K, 3) circles (x, y, r), chain length unit; (B, K, 3) in a batch, NaN rows absent
    k_null : 1/s, the secondary term's gain (0: saturation only)
    band : share of each joint's range the barrier acts in, at each end
    influence : D, an obstacle's reach, chain length unit; None: ``INFLUENCE`` mean links
    clearance_weight : the clearance share's weight against the limit share's
    relayed : the clearance share's exact gradient (two more relayed sums), not link i's alone
    centring : c, the weight of the centring term (0: none; needs limits)
    """

    limits: object = None
    obstacles: object = field(default_factory=lambda: np.zeros((0, 3)))
    k_null: float = 1.0
    band: float = BAND
    influence: float | None = None
    clearance_weight: float = 1.0
    relayed: bool = False
    centring: float = 0.0


def descent(chain, theta, secondary):
    """The descent direction s (..., n) of ``secondary``'s cost, each module's share."""
    lower, upper = check_limits(chain, secondary.limits)
    influence = (INFLUENCE * chain.reach / chain.n if secondary.influence is None
                 else positive_scalar('influence', secondary.influence))
    share = limit_share(theta, lower, upper, secondary.band)
    if secondary.centring:
        half = (upper - lower) / 2.0
        share = share - secondary.centring * (theta - (upper + lower) / 2.0) / half
    if np.asarray(secondary.obstacles).shape[-2] and secondary.clearance_weight:
        share = share + secondary.clearance_weight * clearance_share(
            chain, theta, secondary.obstacles, influence, secondary.relayed)
    return share


def secondary_field(chain, theta, goal, gain, secondary):
    """The unsaturated command ``gain * error + k_null * q`` (..., n), rad/s."""
    speed = mdc_field(chain, theta, goal, gain)
    if not secondary.k_null:
        return speed
    return speed + secondary.k_null * null_space_command(chain, theta,
                                                         descent(chain, theta, secondary))


@dataclass(frozen=True, eq=False)
class SecondaryRun:
    """Runs of the law with a secondary term, one row per run (B).

    Attributes
    ----------
    theta : (B, n) final angles, rad;  steps : (B,) Euler steps;  reason : (B,) Outcome values
    distance : (B,) final effector-to-goal distance;  time_to_goal : (B,) s, NaN if not reached
    min_clearance : (B,) smallest link-to-obstacle distance over the run (inf: no obstacle)
    contacts : (B,) contact onsets: a link going from d >= 0 to d < 0 (or starting inside)
    violations : (B,) samples with some joint outside ``reference_limits`` (or the run's own)
    path : (S, B, n) or None, every ``record_every`` steps;  dt, gain : float
    """

    theta: np.ndarray
    steps: np.ndarray
    reason: np.ndarray
    distance: np.ndarray
    time_to_goal: np.ndarray
    min_clearance: np.ndarray
    contacts: np.ndarray
    violations: np.ndarray
    path: np.ndarray | None
    dt: float
    gain: float

    @property
    def converged(self):
        return self.reason == Outcome.CONVERGED.value


def simulate_secondary(chain, theta0, goal, gain=1.0, dt=None, secondary=None, *, tol=1e-3,
                       max_steps=20000, settle_speed=1e-9, stop_at_goal=True, record_every=0,
                       reference_limits=None, progress=None):
    """Eq. 1 with the secondary term, ``theta += dt * saturate(gain * e + k_null * q)``, for
    one start (n,) or many (B, n); ``goal`` (2,) or (B, 2); obstacles (K, 3) or (B, K, 3).

    A run stops 'converged' within ``tol`` of the goal (unless ``stop_at_goal`` is False: then
    it runs on until settled, e.g. to find the equilibrium the cost selects), 'settled' when
    every saturated command is below ``settle_speed``, or at 'horizon'. A saturated command
    lands its joint exactly on the limit: the step clips the angle to the limit too, so that
    floating point does not push it past by an ulp. Limit violations are counted against
    ``reference_limits`` (default the run's own): every sample with a joint outside them.
    ``progress(step, running)`` every 200 steps. Returns ``SecondaryRun``.
    """
    secondary = Secondary() if secondary is None else secondary
    gain = positive_scalar('gain', gain)
    dt = default_dt(chain.n, gain) if dt is None else positive_scalar('dt', dt)
    theta = np.atleast_2d(chain.check_theta(theta0, 'theta0')).astype(float).copy()
    batch = theta.shape[0]
    goal = np.broadcast_to(check_goal(goal), (batch, 2)).copy()
    lower, upper = check_limits(chain, secondary.limits)
    ref_lower, ref_upper = (check_limits(chain, reference_limits) if reference_limits is not None
                            else (lower, upper))
    outside = np.flatnonzero(np.any((theta < lower) | (theta > upper), axis=-1))
    if outside.size:
        raise ValueError(f'start {outside[0]} is outside the joint limits: '
                         f'{np.degrees(theta[outside[0]]).round(3).tolist()} deg')
    obstacles = check_obstacles(secondary.obstacles, padded=True)
    if obstacles.ndim == 2:
        obstacles = np.broadcast_to(obstacles, (batch, *obstacles.shape))
    steps = np.zeros(batch, dtype=int)
    reason = np.full(batch, Outcome.HORIZON.value, dtype=object)
    reached_at = np.full(batch, np.nan)
    clearance, _, _ = link_clearance(chain, theta, obstacles)
    min_clearance = clearance.min(axis=-1)
    contacts = np.sum(clearance < 0.0, axis=-1)
    violations = np.any((theta < ref_lower) | (theta > ref_upper), axis=-1).astype(int)
    running = np.arange(batch)
    path = []
    for step in range(max_steps + 1):
        if record_every and step % record_every == 0:
            path.append(theta.copy())
        if running.size == 0:
            break
        current = theta[running]
        distance = np.linalg.norm(chain.effector(current) - goal[running], axis=-1)
        arrived = goal_reached(distance, tol)
        first = running[arrived & np.isnan(reached_at[running])]
        reached_at[first] = dt * step
        if stop_at_goal:
            reason[running[arrived]] = Outcome.CONVERGED.value
            running, current = running[~arrived], current[~arrived]
        if step == max_steps or running.size == 0:
            break
        here = replace(secondary, obstacles=obstacles[running])
        velocity = saturate(current, secondary_field(chain, current, goal[running], gain, here),
                            dt, lower, upper)
        still = settled(velocity, settle_speed)
        done = running[still]
        reason[done] = np.where(np.isnan(reached_at[done]), Outcome.SETTLED.value,
                                Outcome.CONVERGED.value)
        running, velocity, current = running[~still], velocity[~still], current[~still]
        theta[running] = np.clip(current + dt * velocity, lower, upper)
        steps[running] += 1
        now, _, _ = link_clearance(chain, theta[running], obstacles[running])
        contacts[running] += np.sum((now < 0.0) & (clearance[running] >= 0.0), axis=-1)
        clearance[running] = now
        min_clearance[running] = np.minimum(min_clearance[running], now.min(axis=-1))
        violations[running] += np.any((theta[running] < ref_lower)
                                      | (theta[running] > ref_upper), axis=-1)
        if progress is not None and step % 200 == 0:
            progress(step, running.size)
    if not stop_at_goal:
        reason[(reason == Outcome.HORIZON.value) & ~np.isnan(reached_at)] = \
            Outcome.CONVERGED.value
    return SecondaryRun(theta=theta, steps=steps, reason=reason.astype(str),
                        distance=np.linalg.norm(chain.effector(theta) - goal, axis=-1),
                        time_to_goal=reached_at, min_clearance=min_clearance, contacts=contacts,
                        violations=violations, path=np.array(path) if record_every else None,
                        dt=dt, gain=gain)


def command_matrix(chain, theta, goal, gain, secondary, step=1e-6):
    """Central-difference Jacobian of the unsaturated command field at ``theta`` (n,): the
    closed loop's system matrix with the secondary term, (n, n)."""
    theta = np.asarray(theta, dtype=float)
    offsets = step * np.eye(chain.n)
    ahead = secondary_field(chain, theta + offsets, goal, gain, secondary)
    behind = secondary_field(chain, theta - offsets, goal, gain, secondary)
    return ((ahead - behind) / (2.0 * step)).T


def check_problem(chain, theta0, goal, secondary, margin=0.0):
    """The refusal of a problem, by name, or None: a start outside the limits, an obstacle over
    the base or within ``margin`` of the goal (``core.obstacles.obstacle_refusal``; the analysis
    draws none of these)."""
    lower, upper = check_limits(chain, secondary.limits)
    theta0 = finite_array('theta0', theta0, chain.n, allow_batch=False)
    if np.any((theta0 < lower) | (theta0 > upper)):
        return 'start outside the joint limits'
    return obstacle_refusal(chain, secondary.obstacles, goal=goal, margin=margin)
