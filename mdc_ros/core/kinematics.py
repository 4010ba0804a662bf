"""Planar serial chain in the paper's convention.

Angles are measured from the base +y axis, clockwise positive. With the absolute link angles
``phi_i = theta_1 + ... + theta_i`` the joints sit at
``p_i = p_{i-1} + l_i (sin phi_i, cos phi_i)``, ``p_0`` being the base at the origin and ``p_n``
the end effector. The straight arm (all ``theta = 0``) points along +y.

All functions accept a single configuration ``theta`` of shape ``(n,)`` or a batch of shape
``(..., n)`` and broadcast over the leading axes.
"""

from dataclasses import dataclass

import numpy as np

from ._checks import finite_array


def perp(vectors):
    """Velocity of a point at ``vectors`` (relative to a joint) for a unit clockwise rotation.

    In this convention a clockwise turn ``d theta`` moves a point ``v`` by ``(v_y, -v_x) d theta``.

    >>> perp(np.array([0.0, 1.0]))
    array([ 1., -0.])
    """
    return np.stack([vectors[..., 1], -vectors[..., 0]], axis=-1)


def bearing(vectors):
    """Direction of ``vectors`` (..., 2) in the paper's convention: from +y, clockwise, rad."""
    return np.arctan2(vectors[..., 0], vectors[..., 1])


@dataclass(frozen=True, eq=False)
class Chain:
    """An n-link planar chain, one revolute joint per module.

    Parameters
    ----------
    lengths : sequence of float, shape (n,)
        Link lengths (any length unit; the paper uses mm), each finite and > 0, n >= 1.

    Examples
    --------
    >>> chain = Chain([100.0, 100.0, 100.0])
    >>> chain.effector(np.zeros(3))
    array([  0., 300.])
    """

    lengths: np.ndarray

    def __post_init__(self):
        try:
            lengths = np.array(self.lengths, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f'link lengths must be numbers, got {self.lengths!r}') from None
        if lengths.size < 1:
            raise ValueError(f'a chain needs n >= 1 modules, got {lengths.size} link lengths')
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0.0):
            raise ValueError(f'link lengths must be finite and > 0, got {lengths.tolist()}')
        lengths.setflags(write=False)
        object.__setattr__(self, 'lengths', lengths)

    @property
    def n(self):
        """Number of modules (joints)."""
        return self.lengths.size

    dim = 2
    """The space the chain moves in (``core.spatial.SpatialChain``: 3)."""

    @property
    def joints(self):
        """Number of joints: n, one per module (``core.spatial.SpatialChain`` has 2n)."""
        return self.lengths.size

    @property
    def reach(self):
        """Sum of link lengths: the radius of the workspace."""
        return float(self.lengths.sum())

    def __repr__(self):
        return f'{type(self).__name__}(lengths={self.lengths.tolist()})'

    def check_theta(self, theta, name='theta'):
        """Return ``theta`` as a finite float array of shape (..., joints), or raise
        ValueError."""
        return finite_array(name, theta, self.joints)

    def points(self, theta):
        """Base, every joint and the end effector, shape (..., n+1, 2).

        >>> Chain([1.0, 1.0]).points(np.array([np.pi / 2, 0.0]))[-1].round(12)
        array([2., 0.])
        """
        theta = self.check_theta(theta)
        phi = np.cumsum(theta, axis=-1)
        links = self.lengths[:, None] * np.stack([np.sin(phi), np.cos(phi)], axis=-1)
        base = np.zeros(theta.shape[:-1] + (1, 2))
        return np.concatenate([base, np.cumsum(links, axis=-2)], axis=-2)

    def effector(self, theta):
        """End-effector position, shape (..., 2)."""
        return self.points(theta)[..., -1, :]

    def jacobian(self, theta):
        """Analytic d(effector)/d(theta), shape (..., 2, n) (the paper's eqs. 8, 9, 12).

        Column k is the effector's velocity when joint k turns alone: ``perp(e - p_{k-1})``.
        """
        pts = self.points(theta)
        return perp(pts[..., -1:, :] - pts[..., :-1, :]).swapaxes(-1, -2)
