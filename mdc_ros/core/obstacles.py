"""Obstacles: circles in the plane, each link's distance to the nearest one, and the obstacles
no run may start with. Numpy only; the physics, the modules and the analysis share these rules.

A set of obstacles is an array (K, 3) of circles ``(x, y, r)`` in base_link (the chain's length
unit); as a parameter (``obstacles``) and on ``/mdc/obstacles`` it is the flat list ``x_1, y_1,
r_1, x_2, ...`` (``obstacles_of`` reads it).

>>> obstacles_of([300.0, 200.0, 50.0]).tolist()
[[300.0, 200.0, 50.0]]
>>> from mdc_ros.core import Chain
>>> obstacle_refusal(Chain([100.0] * 3), [[0.0, 10.0, 20.0]])
'obstacle (0, 10, 20) covers the base'
"""

import numpy as np

from .kinematics import perp


def obstacles_of(values):
    """The circles (K, 3) of the flat list ``values`` (3 entries each: x, y, r; or circles
    (K, 3) already), or a
    ValueError naming what is wrong: a count not a multiple of 3, a non-finite entry, a radius
    not above 0."""
    values = np.asarray([] if values is None else values, dtype=float).ravel()
    if values.size % 3:
        raise ValueError(f'obstacles must have 3 entries per circle (x, y, r), got '
                         f'{values.size}: {values.tolist()}')
    circles = values.reshape(-1, 3)
    bad = np.flatnonzero(~np.all(np.isfinite(circles), axis=1) | ~(circles[:, 2] > 0.0))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f'obstacle {k + 1} {_text(circles[k])}: it must be finite with a '
                         'radius r > 0')
    return circles


def _text(circle):
    return '(' + ', '.join(f'{float(v):g}' for v in circle) + ')'


def obstacle_refusal(chain, obstacles, goal=None, theta=None, margin=0.0, tol=0.0):
    """Why no run may start with ``obstacles`` (K, 3), by name, or None: a circle over the
    base, one around ``goal`` (the goal within ``r + margin + tol`` of its centre: the effector
    cannot settle there), or one the arm at ``theta`` (the start, or the angles now) touches."""
    circles = check_obstacles(obstacles)
    for circle in circles:
        x, y, r = (float(v) for v in circle)
        if np.hypot(x, y) <= r:
            return f'obstacle {_text(circle)} covers the base'
        if goal is not None and np.hypot(goal[0] - x, goal[1] - y) <= r + margin + tol:
            return f'obstacle {_text(circle)} covers the goal {_text(goal[:2])}'
    for circle in circles if theta is not None else ():
        distance, _, _ = link_clearance(chain, np.asarray(theta, dtype=float), circle[None])
        touching = np.flatnonzero(distance <= 0.0)
        if touching.size:
            return f'obstacle {_text(circle)} touches the arm (link {int(touching[0]) + 1})'
    return None


def check_obstacles(obstacles, padded=False):
    """``obstacles`` as a float array (..., K, 3) of circles ``(x, y, r)``, r > 0, finite; with
    ``padded``, rows of NaN (no obstacle: a batch's shorter lists) are let through."""
    obstacles = np.asarray(np.zeros((0, 3)) if obstacles is None else obstacles, dtype=float)
    if obstacles.ndim < 2 or obstacles.shape[-1] != 3:
        raise ValueError(f'obstacles must be circles (x, y, r), shape (K, 3), got shape '
                         f'{obstacles.shape}')
    absent = np.all(np.isnan(obstacles), axis=-1) if padded else np.zeros(obstacles.shape[:-1],
                                                                           bool)
    present = obstacles[~absent]
    if not np.all(np.isfinite(present)) or np.any(present[:, 2] <= 0.0):
        raise ValueError(f'obstacles must be finite circles (x, y, r) with r > 0, got '
                         f'{present.tolist()}')
    return obstacles


def link_clearance(chain, theta, obstacles):
    """Every link's signed distance to its nearest obstacle and where: ``(distance (..., n),
    closest (..., n, 2) the point on the link, normal (..., n, 2) unit, from the circle's centre
    to that point)``. ``obstacles`` (K, 3) or (..., K, 3), rows of NaN absent; no obstacle:
    distance inf, closest the link's joint, normal 0."""
    points = chain.points(theta)
    return segment_clearance(points[..., :-1, :], points[..., 1:, :], chain.lengths, obstacles,
                             chain.reach)


def segment_clearance(start, end, lengths, obstacles, reach):
    """``link_clearance`` of links from ``start`` to ``end`` (..., m, 2) of ``lengths`` (m,)
    on a chain of ``reach`` (the scale below which a circle's centre counts as on the link):
    what a module that knows where its own link is computes for it alone (m = 1)."""
    obstacles = np.asarray(obstacles, dtype=float)
    centre = obstacles[..., None, :, :2]  # (..., 1, K, 2) against links (..., m, 1, 2)
    radius = obstacles[..., None, :, 2]
    link = (end - start)[..., :, None, :]
    along = np.clip(np.sum((centre - start[..., :, None, :]) * link, axis=-1)
                    / np.sum(link**2, axis=-1), 0.0, 1.0)
    closest = start[..., :, None, :] + along[..., None] * link
    offset = closest - centre
    gap = np.linalg.norm(offset, axis=-1)
    distance = np.where(np.isnan(radius), np.inf, gap - radius)
    if distance.shape[-1] == 0:
        shape = start.shape[:-1]
        return np.full(shape, np.inf), start.copy(), np.zeros(shape + (2,))
    nearest = np.argmin(distance, axis=-1)[..., None]
    pick = np.take_along_axis
    distance = pick(distance, nearest, axis=-1)[..., 0]
    closest = pick(closest, nearest[..., None], axis=-2)[..., 0, :]
    offset = pick(offset, nearest[..., None], axis=-2)[..., 0, :]
    gap = pick(gap, nearest, axis=-1)[..., 0]
    # A centre on the link itself has no direction: push along the link's normal.
    fallback = perp(end - start) / np.asarray(lengths, dtype=float)[:, None]
    with np.errstate(invalid='ignore', divide='ignore'):
        normal = np.where((gap > 1e-12 * reach)[..., None], offset / gap[..., None], fallback)
    present = np.isfinite(distance)[..., None]
    return distance, np.where(present, closest, start), np.where(present, normal, 0.0)
