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
the joints past 121 are neither reset nor read (with 122 links, ``resetJointState`` leaves the
122nd at 0 and ``getJointState`` says 0: 128 state values, 7 of them the base's pose), and from
128 links on ``getJointState`` fails. ``loadURDF`` and ``createMultiBody`` (which built this body
before) share the limit. A longer chain is refused here with a ValueError instead of running with
dead joints.

The body. It is loaded from ``mdc_ros.urdf.chain_urdf`` (``self.urdf``, the text the physics node
also publishes on ``/robot_description``) with ``URDF_USE_INERTIA_FROM_FILE`` and
``URDF_MERGE_FIXED_LINKS``: the massless ``link_<i>_tip`` frames are merged into their links, so
the body has the n joints ``joint_1`` .. ``joint_n`` in that order and nothing else (unmerged,
each tip would be a link of its own and take half of the 121). The URDF states the body that
``createMultiBody`` built before (continuous joints about -z, each link's mass at its joint with
its box's inertia), and the engine moves it exactly as before: the same angles and the same gap
to eq. 1, bit for bit.

Output. PyBullet prints from C: its build time on stderr when imported, ``argv[0]=`` on stdout
when it connects, and a line per link when it loads a URDF. Those are held back (``_quiet``),
and shown on stderr only if the call fails, as its explanation. The GUI's own messages stay.
"""

import contextlib
import ctypes
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..core import Chain
from ..urdf import chain_urdf, joint_names


def _flush_c_stdio():
    try:
        ctypes.CDLL(None).fflush(None)  # what C code buffered, before its fd is switched
    except (AttributeError, OSError, TypeError):
        pass  # no C library to ask (not Linux or macOS): nothing of ours is buffered there


@contextlib.contextmanager
def _quiet(fd):
    """Hold back what is written on file descriptor ``fd`` (1 stdout, 2 stderr), C code
    included, during the block; if the block raises, write it on stderr after all.

    It switches the descriptor itself, for the whole process: use it only around short calls
    made before other threads write (connecting and loading the world)."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    _flush_c_stdio()
    try:
        saved = os.dup(fd)
    except OSError:  # the descriptor is closed: nothing to hide
        yield
        return
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), fd)
        failed = False
        try:
            yield
        except BaseException:
            failed = True
            raise
        finally:
            _flush_c_stdio()
            os.dup2(saved, fd)
            os.close(saved)
            if failed and sys.stderr is not None:
                held.seek(0)
                sys.stderr.write(held.read().decode(errors='replace'))
                sys.stderr.flush()


with _quiet(2):  # its build time, on stderr
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

MAX_LINKS = 121
"""The most links one PyBullet 3.2.7 multibody moves correctly (see Size above)."""
URDF_FLAGS = pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_MERGE_FIXED_LINKS
"""How the body is loaded (see The body above)."""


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
    max_speed : float
        The joints' velocity limit in the URDF, rad/s (the engine does not clamp by it: the
        caller clamps its commands).
    gravity : float
        Gravity along -z (the joint axes), m/s^2.
    initial : array_like, shape (n,), optional
        Initial angles, rad.

    Attributes
    ----------
    urdf : str
        The URDF the body was loaded from (``mdc_ros.urdf.chain_urdf``), lengths in metres.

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
        max_speed=10.0,
        gravity=9.81,
        initial=None,
    ):
        self.chain = Chain(lengths)
        n = self.chain.n
        if n > MAX_LINKS:
            raise ValueError(f'the PyBullet chain holds at most {MAX_LINKS} links (pybullet '
                             f'3.2.7 reads and resets no joint past that), got {n}')
        if int(substeps) < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps!r}')
        self.urdf = chain_urdf(self.chain.lengths, masses, length_scale, max_speed, max_force)
        self.length_scale = float(length_scale)
        self.substeps = int(substeps)
        self.max_force = float(max_force)
        self.client = None
        if gui:
            self.client = BulletClient(connection_mode=pybullet.GUI)
        else:
            with _quiet(1):  # argv[0]=
                self.client = BulletClient(connection_mode=pybullet.DIRECT)
        try:
            self.client.setGravity(0.0, 0.0, -float(gravity))
            self.body = self._load()
        except BaseException:
            self.close()
            raise
        self.braked = np.zeros(n, dtype=bool)
        self.theta = np.zeros(n)
        self.reset(np.zeros(n) if initial is None else initial)

    @property
    def n(self):
        return self.chain.n

    def _load(self):
        c = self.client
        with tempfile.TemporaryDirectory(prefix='mdc_chain_') as folder:
            path = Path(folder) / 'chain.urdf'  # loadURDF reads files only
            path.write_text(self.urdf)
            with _quiet(1):  # a line per link
                body = c.loadURDF(str(path), useFixedBase=True, flags=URDF_FLAGS)
        loaded = [c.getJointInfo(body, j)[1].decode() for j in range(c.getNumJoints(body))]
        if loaded != joint_names(self.n):  # joint j is joint_{j+1} from here on
            raise RuntimeError(f'PyBullet loaded the joints {loaded}, expected '
                               f'{joint_names(self.n)}')
        for j in range(self.n):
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
