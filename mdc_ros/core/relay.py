"""The neighbour relay: module i's view from what its neighbours tell it, O(1) per module.

``mdc_error`` locates every joint from every angle. A module on a chain of real modules knows
only its own angle and link, and what its two neighbours send it. Two vectors travelling in
opposite directions along the chain carry exactly what a module's view needs:

- downstream, from the base: ``G_i``, the goal relative to joint i, in the frame of link i - 1
  (origin at joint i, y along link i - 1; for module 1 the base frame, so ``G_1`` is the goal);
- upstream, from the effector: ``E_i``, the effector relative to joint i, in the same frame.

Module i turns joint i by ``theta_i``; link i then points at bearing ``theta_i`` in that frame,
and a vector of link i's frame turns into it by the clockwise rotation ``R(theta_i)``. So

    G_{i+1} = R(-theta_i) G_i - (0, l_i)          (what module i sends module i + 1)
    E_i     = R(theta_i) ((0, l_i) + E_{i+1})     (what module i sends module i - 1; E_{n+1} = 0)

and module i's view error is ``bearing(G_i) - bearing(E_i)``: both vectors are in one frame,
and a bearing difference does not depend on which. Every message is two floats whatever n, and
each module's work per message is a few multiplications. ``relay_errors`` runs the relay for a
whole chain; it equals ``mdc_error`` to rounding (1e-12 rad, ``test/test_relay.py``).

Same conventions as the rest of the core: angles in rad, clockwise from +y; lengths in the
chain's unit; 0.0 where the module has no view (goal or effector on its joint).

>>> from mdc_ros.core import Chain, mdc_error
>>> chain, theta, goal = Chain([1.0, 1.0]), [0.3, -0.2], (1.0, 1.0)
>>> [round(e, 12) for e in relay_errors(chain, theta, goal)] == [
...     round(float(e), 12) for e in mdc_error(chain, theta, goal)]
True
"""

import math

from .law import DEGENERATE_DISTANCE, is_behind, no_view
from .laws import BOOST_CAP_SIGMA
from .spatial import SMALL_ANGLE


def rotate(vector, angle):
    """``vector`` (x, y) of a frame turned clockwise by ``angle`` rad, in the unturned frame.

    >>> [round(v, 12) for v in rotate((0.0, 1.0), math.pi / 2)]   # its y axis: bearing 90 deg
    [1.0, 0.0]
    """
    x, y = vector
    c, s = math.cos(angle), math.sin(angle)
    return (x * c + y * s, y * c - x * s)


def goal_downstream(goal, theta, length):
    """``G_{i+1}`` from module i's ``G_i`` (goal), its angle ``theta`` and link ``length``."""
    x, y = rotate(goal, -theta)
    return (x, y - length)


def effector_upstream(effector, theta, length):
    """``E_i`` from ``E_{i+1}`` (``effector``; (0, 0) at the last module), module i's angle
    ``theta`` and link ``length``."""
    return rotate((effector[0], effector[1] + length), theta)


def view_error(goal, effector, limit):
    """Module i's view error, rad in (-pi, pi], from ``G_i`` and ``E_i``: ``law.view_angle``,
    0.0 when either is within ``limit`` of the joint (``law.no_view``), +pi when the goal is
    exactly behind (``law.is_behind``)."""
    if no_view(math.hypot(*goal), math.hypot(*effector), limit):
        return 0.0
    error = math.atan2(goal[0], goal[1]) - math.atan2(effector[0], effector[1])
    error = math.pi - (math.pi - error) % (2.0 * math.pi)
    return math.pi if is_behind(abs(error)) else error


def relay_errors(chain, theta, goal):
    """Every module's view error through the relay: one pass down, one pass up; list of n
    floats, rad. ``goal`` is (x, y) in the base frame."""
    lengths = [float(length) for length in chain.lengths]
    theta = [float(t) for t in chain.check_theta(theta).reshape(-1)]
    if len(theta) != chain.n:
        raise ValueError(f'theta must have shape ({chain.n},), got {len(theta)} angles')
    goals = [(float(goal[0]), float(goal[1]))]
    for t, length in zip(theta[:-1], lengths[:-1], strict=True):
        goals.append(goal_downstream(goals[-1], t, length))
    effectors = [(0.0, 0.0)] * (chain.n + 1)
    for i in reversed(range(chain.n)):
        effectors[i] = effector_upstream(effectors[i + 1], theta[i], lengths[i])
    limit = DEGENERATE_DISTANCE * chain.reach
    return [view_error(g, e, limit) for g, e in zip(goals, effectors[:-1], strict=True)]


# The alignment relay (law ``boost``, ``core.laws``) ------------------------------------------
#
# ``boost`` needs, besides a module's own view, the chain's alignment matrix
# ``S = (1/n) sum_k u_k u_k^T`` (u_k the unit vector perpendicular to module k's view of the
# effector). For a unit vector at bearing b, ``u u^T = I/2 + [[-cos 2b, sin 2b], [sin 2b,
# cos 2b]] / 2``, so S is fixed by the count of modules with a view and the complex sum
# ``Z = sum_k exp(2j b_k)``. A bearing in link i's frame is ``theta_i`` more in link i - 1's, so
# a sum turns by ``exp(2j theta_i)`` across module i. Two passes carry it:
#
#   upstream, with the effector relay: ``T_i = exp(2j theta_i) T_{i+1} + own_i`` (module i's
#   own term in the frame of link i - 1; T_{n+1} = 0), so module 1 holds the total in the base
#   frame; downstream, with the goal relay: ``Z_{i+1} = exp(-2j theta_i) Z_i``, Z_1 = T_1.
#
# Each message is a complex number and a count, whatever n. ``alignment_upstream`` and
# ``alignment_downstream`` are the two steps (the protocol composes with them, so a value
# composed through a dead module's held joint is the one it would have sent, bit for bit), and
# ``boost_view_term`` turns module i's view and its Z_i into its boost term.
#
# The core's S (``laws.alignment``) leaves out every module without a view, of the goal or of
# the effector; the relay's own term knows only the effector (the goal reaches module k only
# after the upstream pass has left it), so it counts a module whose *goal* lies on its joint
# (within ``DEGENERATE_DISTANCE`` times the reach). A run meets that at isolated instants, if
# ever; everywhere else the two S are one (test/test_relay.py).


def alignment_term(effector, limit):
    """``(exp(2j b), 1)`` of a module whose view of the effector is ``effector`` (its frame):
    ``b`` the bearing of ``perp(effector)``; ``(0, 0)`` without a view."""
    if math.hypot(*effector) <= limit:
        return 0j, 0
    x, y = effector[1], -effector[0]  # perp: the effector's velocity for a unit turn
    return complex(math.cos(2.0 * math.atan2(x, y)), math.sin(2.0 * math.atan2(x, y))), 1


def alignment_upstream(above, theta, effector, limit):
    """``T_i`` as ``(total, count)`` from ``above`` = ``T_{i+1}`` (``(0j, 0)`` at the last
    module), module i's angle ``theta`` and its view of the effector ``effector`` = ``E_i``."""
    total, count = above
    term, own = alignment_term(effector, limit)
    return total * complex(math.cos(2.0 * theta), math.sin(2.0 * theta)) + term, count + own


def alignment_downstream(below, theta):
    """``Z_{i+1}`` as ``(total, count)`` from module i's ``below`` = ``Z_i`` and its angle."""
    total, count = below
    return total * complex(math.cos(2.0 * theta), -math.sin(2.0 * theta)), count


def alignment_matrix(total, count, n):
    """S (2x2 nested lists) from the complex sum ``total`` of ``count`` terms, for n modules."""
    c, s = total.real, total.imag
    return [[(count - c) / (2.0 * n), s / (2.0 * n)], [s / (2.0 * n), (count + c) / (2.0 * n)]]


def alignment_relay(chain, theta):
    """Every module's S in its own frame (the frame of link i - 1), through the two passes:
    a list of n ``(total, count)`` (see ``alignment_matrix``)."""
    lengths = [float(length) for length in chain.lengths]
    theta = [float(t) for t in chain.check_theta(theta).reshape(-1)]
    limit = DEGENERATE_DISTANCE * chain.reach
    effector, suffix = (0.0, 0.0), (0j, 0)
    for i in reversed(range(chain.n)):
        effector = effector_upstream(effector, theta[i], lengths[i])
        suffix = alignment_upstream(suffix, theta[i], effector, limit)
    totals = [suffix]
    for i in range(chain.n - 1):
        totals.append(alignment_downstream(totals[-1], theta[i]))
    return totals


def boost_view_term(goal, effector, alignment, n, floor, near, reach, limit):
    """Module i's ``boost`` term, rad: the ``extra`` of its command ``gain (error + extra)``.

    ``goal`` and ``effector`` are ``G_i`` and ``E_i`` and ``alignment`` = ``(total, count)`` is
    ``Z_i``, all in one frame (the frame of link i - 1); ``n`` the modules of the chain,
    ``floor`` and ``near`` the law's (``core.laws.Law``), ``reach`` the chain's, ``limit`` the
    distance within which a module has no view (then 0.0). It is ``core.laws.view_velocity``'s
    term with S from the relay: ``g(|G - E|) perp(E) . (Q - I) (G - E) / |E|^2``, with S's
    eigenvectors in closed form (the large eigenvalue ``(count + |Z|) / 2n`` along the bearing
    ``arg(Z) / 2``, the small one ``(count - |Z|) / 2n`` across it).

    >>> from mdc_ros.core import Chain
    >>> from mdc_ros.core.laws import Law, boost_term
    >>> chain, theta, goal = Chain([1.0, 1.0, 1.0]), [0.1, 0.05, 0.02], (0.1, 2.9)
    >>> g, e = [(0.1, 2.9)], [(0.0, 0.0)]
    >>> for t, length in zip(theta, chain.lengths):
    ...     g.append(goal_downstream(g[-1], t, length))
    >>> for t, length in zip(reversed(theta), reversed(chain.lengths)):
    ...     e.insert(0, effector_upstream(e[0], t, length))
    >>> z = alignment_relay(chain, theta)[1]
    >>> term = boost_view_term(g[1], e[1], z, 3, 0.5, 0.1, chain.reach, 1e-9 * chain.reach)
    >>> round(term, 9), round(boost_term(chain, theta, goal, Law('boost'), 2), 9)
    (0.008816205, 0.008816205)
    """
    if no_view(math.hypot(*goal), math.hypot(*effector), limit):
        return 0.0
    rx, ry = goal[0] - effector[0], goal[1] - effector[1]  # g - e as this module sees it
    share = min(max(2.0 - math.hypot(rx, ry) / (float(near) * float(reach)), 0.0), 1.0)
    if share == 0.0:
        return 0.0
    total, count = alignment
    size = abs(total)
    lifts = [max(1.0, floor / max(sigma, BOOST_CAP_SIGMA)) - 1.0
             for sigma in ((count + size) / (2.0 * n), (count - size) / (2.0 * n))]
    # S's eigenvector of the large eigenvalue: the unit vector at bearing arg(Z) / 2
    half = 0.5 * math.atan2(total.imag, total.real)
    ux, uy = math.sin(half), math.cos(half)
    along = ux * rx + uy * ry
    push_x = lifts[1] * rx + (lifts[0] - lifts[1]) * along * ux
    push_y = lifts[1] * ry + (lifts[0] - lifts[1]) * along * uy
    # perp(E) = (E_y, -E_x): the effector's velocity for a unit turn of this joint
    return float(share * (effector[1] * push_x - effector[0] * push_y)
                 / (effector[0] ** 2 + effector[1] ** 2))


# The spatial relay (two joints per module, ``core.spatial``) ---------------------------------
#
# The same two passes carry the spatial arm's views, as 3-vectors: ``G_i`` and ``E_i`` in module
# i's base frame (the frame of link i - 1 at joint i; for module 1 the base frame). Module i's
# joints turn that frame by ``L_i = Rz(-yaw_i) Rx(pitch_i)`` into link i's, so
#
#     G_{i+1} = L_i^T G_i - (0, l_i, 0),       E_i = L_i ((0, l_i, 0) + E_{i+1}),
#
# and in its own base frame module i's axes are fixed by its own yaw alone: the yaw axis is
# (0, 0, -1), the pitch axis Rz(-yaw_i) x = (cos yaw_i, -sin yaw_i, 0). Every message is three
# floats whatever n (``protocol.neighbour`` with ``spatial``); ``spatial_relay_errors`` equals
# ``spatial.spatial_error`` to rounding (test/test_spatial.py).


def _turn(vector, yaw, pitch, inverse=False):
    """``L v`` (or ``L^T v``) for ``L = Rz(-yaw) Rx(pitch)``, a 3-vector."""
    x, y, z = vector
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    if inverse:  # Rx(pitch)^T Rz(-yaw)^T v
        x, y = cy * x - sy * y, sy * x + cy * y
        return (x, cp * y + sp * z, cp * z - sp * y)
    y, z = cp * y - sp * z, sp * y + cp * z
    return (cy * x + sy * y, cy * y - sy * x, z)


def spatial_goal_downstream(goal, yaw, pitch, length):
    """``G_{i+1}`` from module i's ``G_i`` (a 3-vector), its two angles and its link."""
    x, y, z = _turn(goal, yaw, pitch, inverse=True)
    return (x, y - length, z)


def spatial_effector_upstream(effector, yaw, pitch, length):
    """``E_i`` from ``E_{i+1}`` ((0, 0, 0) at the last module), module i's angles and link."""
    return _turn((effector[0], effector[1] + length, effector[2]), yaw, pitch)


def closing_errors(effector, goal, yaw_axis, pitch_axis, limit):
    """A spatial module's ``[yaw error, pitch error]``, rad: its closing rotation from its view
    of the effector to its view of the goal (3-vectors, any one frame the axes are in too),
    projected on its two axes (``spatial.closing_rotation``: the series near 0, the tie-break
    exactly behind); ``[0.0, 0.0]`` when either view is within ``limit`` of the joint."""
    w_norm, v_norm = math.hypot(*effector), math.hypot(*goal)
    if no_view(v_norm, w_norm, limit):
        return [0.0, 0.0]
    u = [a / w_norm for a in effector]
    t = [a / v_norm for a in goal]
    s = [u[1] * t[2] - u[2] * t[1], u[2] * t[0] - u[0] * t[2], u[0] * t[1] - u[1] * t[0]]
    cosine = u[0] * t[0] + u[1] * t[1] + u[2] * t[2]
    sine = math.hypot(*s)
    angle = math.atan2(sine, cosine)
    if is_behind(angle):  # exactly behind: pi about the yaw axis's part
        for axis in (yaw_axis, pitch_axis):  # across the view (or the pitch axis's)
            along = sum(a * b for a, b in zip(axis, u, strict=True))
            across = [a - along * b for a, b in zip(axis, u, strict=True)]
            size = math.hypot(*across)
            if size > 0.5 or axis is pitch_axis:
                rho = [math.pi * a / max(size, 0.5) for a in across]
                break
    else:
        f = 1.0 + angle * angle / 6.0 if angle < SMALL_ANGLE else angle / sine
        rho = [f * a for a in s]
    return [sum(a * b for a, b in zip(yaw_axis, rho, strict=True)),
            sum(a * b for a, b in zip(pitch_axis, rho, strict=True))]


def spatial_view_errors(goal, effector, yaw, limit):
    """Module i's two errors from ``G_i`` and ``E_i`` (its base frame) and its own yaw."""
    return closing_errors(effector, goal, (0.0, 0.0, -1.0),
                          (math.cos(yaw), -math.sin(yaw), 0.0), limit)


def spatial_relay_errors(chain, q, goal):
    """Every joint's error through the spatial relay: one pass down, one pass up; list of 2n
    floats, rad (yaw and pitch of each module). ``goal`` is (x, y, z) in the base frame."""
    lengths = [float(length) for length in chain.lengths]
    q = [float(v) for v in chain.check_q(q).reshape(-1)]
    if len(q) != chain.joints:
        raise ValueError(f'q must have shape ({chain.joints},), got {len(q)} angles')
    goals = [tuple(float(v) for v in goal)]
    for i, length in enumerate(lengths[:-1]):
        goals.append(spatial_goal_downstream(goals[-1], q[2 * i], q[2 * i + 1], length))
    effectors = [(0.0, 0.0, 0.0)] * (chain.n + 1)
    for i in reversed(range(chain.n)):
        effectors[i] = spatial_effector_upstream(effectors[i + 1], q[2 * i], q[2 * i + 1],
                                                 lengths[i])
    limit = DEGENERATE_DISTANCE * chain.reach
    return [e for i in range(chain.n)
            for e in spatial_view_errors(goals[i], effectors[i], q[2 * i], limit)]
