"""An n-link planar chain in PyBullet, in the paper's convention, with velocity-controlled joints.

The chain lies in the horizontal x-y plane; every joint axis is -z, so a positive joint angle turns
the arm clockwise seen from above (+z), the paper's convention: the straight arm points along +y,
``x = sum l sin(phi)``, ``y = sum l cos(phi)``. Gravity acts along -z, i.e. along the joint axes,
so it exerts no torque about them and the paper's kinematics hold exactly.

Units. The world is in SI units (m, kg, s); the chain's lengths are given in the chain unit of the
core and the ROS topics (mm for the paper's arm) and scaled by ``length_scale`` (m per chain unit,
default 0.001). Every position this class returns is back in the chain unit.

Two ways to move the joints:

- ``step_velocity(commands, duration)``: velocity motors (force-limited) track the commands while
  the world steps; the angles are what the engine integrates (realtime mode, as hardware would).
- ``step_exact(commands, duration)``: the same motors and world steps, after which each joint is
  pinned to ``theta + duration * command`` exactly (the paper's eq. 1); the gap between what the
  engine integrated and eq. 1 is returned so that it can be reported.

A braked joint (``brake``) is held by its motor at zero speed with ``max_force`` in both modes.

Size. PyBullet 3.2.7 handles at most ``MAX_LINKS`` = 121 revolute links in one body, silently:
``createMultiBody`` drops every link past 127, and the joints past 121 are neither reset nor
read (with 122 links, ``resetJointState`` leaves the 122nd at 0 and ``getJointState`` says 0:
128 state values, 7 of them the base's pose). A longer chain is refused here with a ValueError
instead of running with dead joints.
"""

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from ..core import Chain

MAX_LINKS = 121
"""The most links one PyBullet 3.2.7 multibody moves correctly (see Size above)."""


class ChainWorld:
    """The PyBullet chain, owning its own ``BulletClient``.

    Parameters
    ----------
    lengths : sequence of float, shape (n,)
        Link lengths, chain unit (the paper: mm).
    masses : float or sequence of float
        Link masses, kg (one for all, or one per link).
    length_scale : float
        Metres per chain unit (0.001 for mm).
    gui : bool
        Open the PyBullet GUI instead of the headless DIRECT engine.
    substeps : int
        Engine steps per ``step_*`` call.
    max_force : float
        Motor torque limit, N m (also the brake torque).
    gravity : float
        Gravity along -z (the joint axes), m/s^2.
    initial : array_like, shape (n,), optional
        Initial angles, rad.

    Examples
    --------
    >>> world = ChainWorld([100.0, 100.0])
    >>> world.effector().round(9).tolist()
    [0.0, 200.0]
    >>> world.close()
    """

    def __init__(
        self,
        lengths,
        masses=0.1,
        *,
        length_scale=0.001,
        gui=False,
        substeps=1,
        max_force=10.0,
        gravity=9.81,
        initial=None,
    ):
        self.chain = Chain(lengths)
        n = self.chain.n
        if n > MAX_LINKS:
            raise ValueError(f'the PyBullet chain holds at most {MAX_LINKS} links (pybullet '
                             f'3.2.7 reads and resets no joint past that), got {n}')
        masses = np.broadcast_to(np.asarray(masses, dtype=float), (n,))
        if not np.all(np.isfinite(masses)) or np.any(masses <= 0.0):
            raise ValueError(f'link masses must be finite and > 0 kg, got {masses.tolist()}')
        if not np.isfinite(length_scale) or length_scale <= 0.0:
            raise ValueError(f'length_scale must be > 0 m per unit, got {length_scale!r}')
        if int(substeps) < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps!r}')
        self.length_scale = float(length_scale)
        self.substeps = int(substeps)
        self.max_force = float(max_force)
        self.client = BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        self.client.setGravity(0.0, 0.0, -float(gravity))
        self.body = self._build(masses)
        self.braked = np.zeros(n, dtype=bool)
        self.theta = np.zeros(n)
        self.reset(np.zeros(n) if initial is None else initial)

    @property
    def n(self):
        return self.chain.n

    def _build(self, masses):
        c = self.client
        metres = self.chain.lengths * self.length_scale
        width = 0.08 * float(metres.min())
        shapes, visuals = [], []
        for i, length in enumerate(metres):
            half = [width, length / 2.0, width]
            centre = [0.0, length / 2.0, 0.0]
            shapes.append(
                c.createCollisionShape(
                    pybullet.GEOM_BOX, halfExtents=half, collisionFramePosition=centre
                )
            )
            colour = [0.2, 0.4 + 0.5 * (i % 2), 0.8, 1.0]
            visuals.append(
                c.createVisualShape(
                    pybullet.GEOM_BOX, halfExtents=half, visualFramePosition=centre,
                    rgbaColor=colour,
                )
            )
        n = self.chain.n
        body = c.createMultiBody(
            baseMass=0.0,
            basePosition=[0.0, 0.0, 0.0],
            linkMasses=masses.tolist(),
            linkCollisionShapeIndices=shapes,
            linkVisualShapeIndices=visuals,
            # joint i sits at the tip of link i-1 (the base for joint 1)
            linkPositions=[[0.0, 0.0, 0.0]] + [[0.0, float(m), 0.0] for m in metres[:-1]],
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
            linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
            linkParentIndices=list(range(n)),
            linkJointTypes=[pybullet.JOINT_REVOLUTE] * n,
            linkJointAxis=[[0.0, 0.0, -1.0]] * n,  # clockwise seen from +z is positive
        )
        for j in range(n):
            c.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        return body

    def reset(self, theta, velocity=None):
        """Put the joints at ``theta`` (rad) with ``velocity`` (rad/s, default 0)."""
        theta = self.chain.check_theta(theta).astype(float)
        velocity = np.zeros(self.n) if velocity is None else np.asarray(velocity, dtype=float)
        for j in range(self.n):
            self.client.resetJointState(self.body, j, float(theta[j]), float(velocity[j]))
        self.theta = theta.copy()

    def brake(self, joints):
        """Hold the given 0-based joints (brake) and release every other one."""
        self.braked[:] = False
        self.braked[list(joints)] = True

    def _drive(self, commands):
        commands = np.where(self.braked, 0.0, np.asarray(commands, dtype=float))
        if commands.shape != (self.n,) or not np.all(np.isfinite(commands)):
            raise ValueError(f'commands must be {self.n} finite rad/s, got {commands.tolist()}')
        self.client.setJointMotorControlArray(
            self.body,
            list(range(self.n)),
            pybullet.VELOCITY_CONTROL,
            targetVelocities=commands.tolist(),
            forces=[self.max_force] * self.n,
        )
        return commands

    def _advance(self, duration):
        self.client.setTimeStep(float(duration) / self.substeps)
        for _ in range(self.substeps):
            self.client.stepSimulation()

    def step_velocity(self, commands, duration):
        """Drive the joints at ``commands`` (rad/s) with the motors for ``duration`` s."""
        self._drive(commands)
        self._advance(duration)
        self.theta = self.measured()[0]
        return self.theta.copy()

    def step_exact(self, commands, duration):
        """Step the world, then pin the joints to eq. 1: ``theta + duration * commands``.

        Returns the engine's integration gap ``max |theta_engine - theta_eq1|``, rad.
        """
        commands = self._drive(commands)
        target = self.theta + duration * commands
        self._advance(duration)
        gap = float(np.max(np.abs(self.measured()[0] - target)))
        self.reset(target, commands)
        return gap

    def measured(self):
        """Measured joint angles (rad) and velocities (rad/s), each (n,)."""
        states = self.client.getJointStates(self.body, list(range(self.n)))
        return (
            np.array([s[0] for s in states], dtype=float),
            np.array([s[1] for s in states], dtype=float),
        )

    def effector(self):
        """End-effector position in the base frame, chain unit, from the engine's link frames."""
        last = self.n - 1
        state = self.client.getLinkState(self.body, last, computeForwardKinematics=True)
        origin, orientation = np.array(state[4]), state[5]
        rotation = np.array(self.client.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        link = np.array([0.0, self.chain.lengths[last] * self.length_scale, 0.0])
        tip = origin + rotation @ link
        return tip[:2] / self.length_scale

    def close(self):
        """Disconnect the engine (idempotent)."""
        if self.client is not None:
            self.client.disconnect()
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
