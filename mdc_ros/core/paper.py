"""The paper's printed three-module formulas (eqs. 3-5 and the Appendix), transcribed verbatim.

They exist to be checked against the general analytic code, not to be used: see
``docs/paper-notes.md`` for what the comparison found. ``S12`` is ``sin(theta_1 + theta_2)``,
``C23`` is ``cos(theta_2 + theta_3)`` and so on; the operating point ``theta_i0`` of the
Appendix is simply ``theta``. ``atan`` is the paper's ``tan^-1`` of a quotient; where a printed
quotient stands for a full-circle angle, the quadrant-correct ``atan2(numerator, denominator)``
is used (the printed one-argument form is only right in the right half-plane).
"""

import numpy as np


def _trig(theta):
    t1, t2, t3 = theta
    s = {
        '1': np.sin(t1), '2': np.sin(t2), '3': np.sin(t3),
        '12': np.sin(t1 + t2), '23': np.sin(t2 + t3), '123': np.sin(t1 + t2 + t3),
    }  # fmt: skip
    c = {
        '1': np.cos(t1), '2': np.cos(t2), '3': np.cos(t3),
        '12': np.cos(t1 + t2), '23': np.cos(t2 + t3), '123': np.cos(t1 + t2 + t3),
    }  # fmt: skip
    return s, c


def appendix_a(lengths, theta, goal):
    """The Appendix coefficients assembled into eq. 8's A (diagonal -1), shape (3, 3)."""
    l1, l2, l3 = lengths
    xg, yg = goal
    s, c = _trig(theta)
    base = l1**2 + l2**2 + l3**2 + 2 * l2 * l3 * c['3'] + 2 * l1 * (l3 * c['23'] + l2 * c['2'])
    a12 = -(l2**2 + l3**2 + 2 * l2 * l3 * c['3'] + l1 * (l3 * c['23'] + l2 * c['2'])) / base
    a13 = -(l3**2 + l2 * l3 * c['3'] + l1 * l3 * c['23']) / base
    seen = yg * s['1'] + xg * c['1']
    a21 = (-(xg**2) - yg**2 + l1 * seen) / (xg**2 + yg**2 + l1**2 - 2 * l1 * seen)
    a23 = -(l3**2 + l2 * l3 * c['3']) / (l2**2 + l3**2 + 2 * l2 * l3 * c['3'])
    reach_x = l1 * c['1'] + l2 * c['12']
    reach_y = l1 * s['1'] + l2 * s['12']
    third = (
        xg**2 + yg**2 + l1**2 + l2**2 - 2 * xg * reach_x - 2 * yg * reach_y + 2 * l1 * l2 * c['2']
    )
    a31 = (-(yg**2) - xg**2 + yg * reach_y + xg * reach_x) / third
    a32 = (
        -(xg**2)
        - yg**2
        - l1**2
        + xg * (2 * l1 * c['1'] + l2 * c['12'])
        + yg * (2 * l1 * s['1'] + l2 * s['12'])
        - l1 * l2 * c['2']
    ) / third
    return np.array([[-1.0, a12, a13], [a21, -1.0, a23], [a31, a32, -1.0]])


def printed_errors(lengths, theta, goal):
    """The error terms of eqs. 3-5 (the bracket multiplying ``r * dT``), rad, shape (3,).

    ``0theta_d`` of eq. 3 is read as the goal's base bearing ``0theta_g``.
    """
    l1, l2, l3 = lengths
    xg, yg = goal
    t1 = theta[0]
    s, c = _trig(theta)
    goal_bearing = np.arctan2(xg, yg)
    e1 = (
        -t1
        + goal_bearing
        - np.arctan2(l3 * s['23'] + l2 * s['2'], l3 * c['23'] + l2 * c['2'] + l1)
    )
    e2 = np.arctan2(
        c['12'] * yg - s['12'] * xg + l1 * s['2'], c['12'] * xg + s['12'] * yg - l1 * c['2']
    ) - np.arctan2(l3 * s['3'], l3 * c['3'] + l2)
    e3 = np.arctan2(
        c['123'] * yg - s['123'] * xg + l1 * s['23'] + l2 * s['3'],
        c['123'] * xg + s['123'] * yg - l1 * c['23'] - l2 * c['3'],
    )
    return np.array([e1, e2, e3])
