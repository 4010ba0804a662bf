"""An n-link chain in PyBullet, in the paper's convention, with velocity-controlled joints.

The chain lies in the horizontal x-y plane with every joint axis -z (a positive angle turns
clockwise seen from +z; the straight arm points along +y), so gravity, along -z, exerts no
torque about the joints and the paper's kinematics hold exactly. With ``dof_per_module=2``
each module has a yaw and a pitch joint (``mdc_ros.urdf``, ``core.spatial``): every
joint-indexed thing then has ``joints`` = 2n entries, ``effector`` returns (x, y, z), and
gravity is off unless given.

Units: SI inside; lengths in the chain unit (mm for the paper's arm) times ``length_scale``;
every position returned is in the chain unit.

Each joint is driven by a geared servo with its own velocity loop and torque limit
(``sim.servo.Servo``, sized to what the joint carries: ``urdf.carried_inertia``); the engine
integrates the arm's rigid-body dynamics under the servos' torques. Two ways to move the joints:

- ``step_velocity(commands, duration)``: the servos track the commands while the world steps
  (realtime mode, as hardware would);
- ``step_exact(commands, duration)``: the same, then each joint is pinned to
  ``theta + duration * command`` (eq. 1 exactly); the gap to what the engine integrated is
  returned.

A braked joint (``brake``) holds the angle it was braked at: its servo lands it there every
step, within its torque limit.

Obstacles (``obstacles``, ``set_obstacles``: circles (x, y, r) in the chain unit) stand in the
world as static cylinders along z, as tall as the arm's reach, which the engine collides the
links with. After each step the world measures every link's distance to every obstacle
(PyBullet's closest points: the link's box to the cylinder, <= 0 touching) and counts each
contact onset, a link and an obstacle that touch now and did not after the step before
(``onsets``, ``contacts``). In lockstep the joints are pinned to eq. 1 all the same: an
obstacle changes the engine's gap, never the angles. The body is loaded from
``urdf.chain_urdf`` (``description``) with its tip frames merged; a chain of more than
``MAX_LINKS`` (121) links is refused. PyBullet's own C output is shown only when a call fails.
docs/design-decisions.md says why.
"""

import contextlib
import ctypes
import functools
import math
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import Chain, SpatialChain
from ..core._checks import finite_array
from ..core.limits import limits_of, outside, saturate
from ..core.obstacles import check_obstacles, obstacles_of
from ..interface.topics import check_dof_per_module, joint_names
from ..urdf import carried_inertia, chain_urdf
from .servo import MAX_ACCELERATION, TIME_CONSTANT, Servo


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
OBSTACLE_RGBA = (0.55, 0.55, 0.55, 1.0)
"""The obstacles' colour in the GUI."""


@dataclass
class Contacts:
    """A run's contacts between the links and the obstacles (``ChainWorld.contacts``).

    ``count`` onsets so far; ``first`` the first as ``(link, obstacle, t)`` (0-based, ``t`` s of
    the world's time: the durations stepped) or None; ``min_clearance`` the smallest distance of
    any link to any obstacle after a step, chain unit (negative: a link inside one; inf: no
    obstacle yet)."""

    count: int = 0
    first: tuple | None = None
    min_clearance: float = math.inf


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
        Engine steps (and servo updates) per ``step_*`` call.
    max_acceleration : float
        rad/s^2: each joint's torque limit is this times the inertia it carries and its
        rotor's (``sim.servo``), also when it brakes.
    servo_time_constant : float
        The servos' velocity-loop time constant, s.
    max_speed : float
        The joints' velocity limit in the URDF, rad/s (the engine does not clamp by it: the
        caller clamps its commands).
    gravity : float, optional
        Gravity along -z (the planar joint axes), m/s^2; None: 9.81 for the planar chain, 0.0
        for the spatial one (docs/design-decisions.md).
    initial : array_like, shape (joints,), optional
        Initial angles, rad (default all 0).
    dof_per_module : {1, 2}
        Joints per module: 1 the planar chain, 2 the spatial one (a yaw, then a pitch).
    joint_limits : sequence of float, optional
        Lower and upper limits, rad (``core.limits.limits_of``: 2 entries or 2 per joint): no
        step takes a joint past them, whatever it is commanded (``limited`` says which joints
        a step clamped); default none.
    obstacles : array_like, shape (K, 3), optional
        Circles (x, y, r), chain unit: static cylinders the links collide with
        (``set_obstacles``); default none.

    Attributes
    ----------
    urdf : str
        The URDF the body was loaded from (``mdc_ros.urdf.chain_urdf``), lengths in metres.
    theta : numpy.ndarray, shape (joints,)
        The joint angles, rad, as last set or stepped.
    braked : numpy.ndarray of bool, shape (joints,)
        The joints ``brake`` holds.
    held_at : numpy.ndarray, shape (joints,)
        rad, the angle each braked joint is held at (the one it had when braked).
    servo : sim.servo.Servo
        The joints' servos (their gains and torque limits, which the URDF's efforts state).
    obstacles : numpy.ndarray, shape (K, 3)
        The obstacles in the world, chain unit.
    clearance : numpy.ndarray, shape (joints, K)
        Each link's distance to each obstacle after the last step (or ``set_obstacles``), chain
        unit, from PyBullet's closest points (the link's box, not its centre line); <= 0:
        touching.
    onsets : list of (int, int)
        The contacts that began in the last step, ``(link, obstacle)`` 0-based.
    contacts : Contacts
        The run's contact count, its first, and the smallest clearance after a step.
    time : float
        s, the durations stepped so far (the time ``Contacts.first`` is given in).

    Examples
    --------
    >>> world = ChainWorld([100.0, 100.0])
    >>> world.effector().round(4).tolist()  # link frames in single precision: see effector
    [0.0, 200.0]
    >>> world.close()
    >>> with ChainWorld([100.0, 100.0], dof_per_module=2) as world:
    ...     world.reset([0.0, np.pi / 2, 0.0, 0.0])  # module 1 pitched straight up
    ...     world.n, world.joints, world.effector().round(4).tolist()
    (2, 4, [0.0, 0.0, 200.0])
    """

    def __init__(
        self,
        lengths,
        masses=0.1,
        *,
        length_scale=0.001,
        gui=False,
        substeps=1,
        max_acceleration=MAX_ACCELERATION,
        servo_time_constant=TIME_CONSTANT,
        max_speed=10.0,
        gravity=None,
        initial=None,
        dof_per_module=1,
        joint_limits=None,
        obstacles=None,
    ):
        self.dof_per_module = check_dof_per_module(dof_per_module)
        self.chain = (Chain if self.dof_per_module == 1 else SpatialChain)(lengths)
        links = self.joints  # one link per joint: the tips merge, the gimbals do not
        if links > MAX_LINKS:
            modules = '' if self.dof_per_module == 1 else (
                f' ({self.n} modules of 2 links each, a gimbal and a link)')
            raise ValueError(f'the PyBullet chain holds at most {MAX_LINKS} links (pybullet '
                             f'3.2.7 reads and resets no joint past that), got {links}{modules}')
        if int(substeps) < 1:
            raise ValueError(f'substeps must be >= 1, got {substeps!r}')
        if gravity is None:
            gravity = 9.81 if self.dof_per_module == 1 else 0.0  # see Spatial above
        self.servo = Servo(carried_inertia(self.chain.lengths, masses, length_scale,
                                           self.dof_per_module),
                           servo_time_constant, max_acceleration)
        self._urdf_of = functools.partial(chain_urdf, self.chain.lengths, masses, length_scale,
                                          max_joint_force=self.servo.limit,
                                          dof_per_module=self.dof_per_module,
                                          joint_limits=joint_limits)
        self.limits = limits_of(joint_limits, self.joints)  # (lower, upper) rad, or None
        self.limited = np.zeros(self.joints, dtype=bool)  # joints clamped in the last step
        self.urdf = self.description(max_speed)
        self.length_scale = float(length_scale)
        self.substeps = int(substeps)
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
        self.braked = np.zeros(self.joints, dtype=bool)
        self.theta = np.zeros(self.joints)
        self.held_at = np.zeros(self.joints)  # rad, where each braked joint is held
        self.reset(np.zeros(self.joints) if initial is None else initial)
        self.time, self.contacts, self.onsets = 0.0, Contacts(), []
        self.obstacles, self.obstacle_bodies = np.zeros((0, 3)), []
        self.clearance = np.zeros((self.joints, 0))
        self.set_obstacles(obstacles)

    def description(self, max_speed):
        """The URDF of this body (the text it was loaded from: ``urdf``) with every joint's
        velocity limit ``max_speed`` rad/s."""
        return self._urdf_of(max_joint_speed=max_speed)

    @property
    def n(self):
        """The number of modules."""
        return self.chain.n

    @property
    def joints(self):
        """The number of joints, ``n * dof_per_module``: the length of every joint vector."""
        return self.chain.joints

    def _load(self):
        c = self.client
        with tempfile.TemporaryDirectory(prefix='mdc_chain_') as folder:
            path = Path(folder) / 'chain.urdf'  # loadURDF reads files only
            path.write_text(self.urdf)
            with _quiet(1):  # a line per link
                body = c.loadURDF(str(path), useFixedBase=True, flags=URDF_FLAGS)
        loaded = [c.getJointInfo(body, j)[1].decode() for j in range(c.getNumJoints(body))]
        expected = joint_names(self.n, self.dof_per_module)
        if loaded != expected:  # engine joint j is entry j of every joint vector from here on
            raise RuntimeError(f'PyBullet loaded the joints {loaded}, expected {expected}')
        for j in range(self.joints):
            c.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        # the engine's own velocity motors off: the servos' torques drive the joints
        c.setJointMotorControlArray(body, list(range(self.joints)), pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * self.joints)
        return body

    def set_obstacles(self, obstacles):
        """Put ``obstacles`` ((K, 3) circles (x, y, r), chain unit; None or empty: none) in the
        world instead of those there: static cylinders along z through the arm's plane. A link
        that touches a new one counts as an onset at the next step; the counts go on."""
        circles = check_obstacles(np.reshape(np.asarray(
            [] if obstacles is None else obstacles, dtype=float), (-1, 3)))
        c, scale = self.client, self.length_scale
        for body in self.obstacle_bodies:
            c.removeBody(body)
        height = 2.0 * self.chain.reach * scale  # the links lie within +-a half width of z 0
        self.obstacle_bodies = []
        for x, y, r in circles:
            shape = c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=r * scale,
                                           height=height)
            look = c.createVisualShape(pybullet.GEOM_CYLINDER, radius=r * scale, length=height,
                                       rgbaColor=OBSTACLE_RGBA)
            self.obstacle_bodies.append(c.createMultiBody(
                baseMass=0.0, baseCollisionShapeIndex=shape, baseVisualShapeIndex=look,
                basePosition=[x * scale, y * scale, 0.0]))
        self.obstacles = circles.copy()
        self.clearance = self._clearance()
        self._touching = np.zeros(self.clearance.shape, dtype=bool)

    def _clearance(self):
        """Each link's distance to each obstacle now, (joints, K), chain unit: PyBullet's closest
        points between the link's collision box and the obstacle's cylinder."""
        c, scale = self.client, self.length_scale
        distance = np.full((self.joints, len(self.obstacle_bodies)), np.inf)
        for k, (body, (x, y, r)) in enumerate(zip(self.obstacle_bodies, self.obstacles,
                                                  strict=True)):
            within = 2.0 * (self.chain.reach + math.hypot(x, y) + r) * scale  # every link's
            for point in c.getClosestPoints(self.body, body, within):
                link = point[3]
                if 0 <= link < self.joints:
                    distance[link, k] = min(distance[link, k], point[8] / scale)
        return distance

    def _sense(self, duration):
        """After a step of ``duration`` s: the clearances, the onsets and the run's counts."""
        self.time += duration
        self.onsets = []
        if not self.obstacle_bodies:
            return
        self.clearance = self._clearance()
        touching = self.clearance <= 0.0
        self.onsets = [(int(link), int(k)) for link, k in np.argwhere(touching
                                                                       & ~self._touching)]
        self._touching = touching
        contacts = self.contacts
        if self.onsets and contacts.first is None:
            contacts.first = (*self.onsets[0], self.time)
        contacts.count += len(self.onsets)
        contacts.min_clearance = min(contacts.min_clearance, float(self.clearance.min()))

    def reset(self, theta, velocity=None):
        """Put the joints at ``theta`` (rad, shape (joints,)) with ``velocity`` (rad/s, default
        0)."""
        theta = finite_array('theta', theta, self.joints, allow_batch=False)
        velocity = np.zeros(self.joints) if velocity is None else np.asarray(velocity,
                                                                              dtype=float)
        for j in range(self.joints):
            self.client.resetJointState(self.body, j, float(theta[j]), float(velocity[j]))
        self.theta = theta.copy()
        self.held_at = theta.copy()

    def brake(self, joints):
        """Hold the given 0-based joints (brake) at their angles now, and release every other
        one; a joint braked already keeps the angle it was braked at."""
        braked = np.zeros(self.joints, dtype=bool)
        braked[list(joints)] = True
        newly = braked & ~self.braked
        self.held_at[newly] = self.measured()[0][newly]
        self.braked = braked

    def _commands(self, commands, duration):
        """``commands`` as the joints take them over ``duration`` s: 0 for a braked joint, and
        within the joint limits (``limited``: the joints this clamped)."""
        commands = np.asarray(commands, dtype=float)
        if commands.shape != (self.joints,) or not np.all(np.isfinite(commands)):
            raise ValueError(f'commands must be {self.joints} finite rad/s, got '
                             f'{commands.tolist()}')
        commands = np.where(self.braked, 0.0, commands)
        if self.limits is not None and duration > 0.0:
            limited = saturate(self.measured()[0], commands, duration, *self.limits)
            self.limited = limited != commands
            commands = limited
        return commands

    def _advance(self, commands, duration):
        """Step the engine ``substeps`` times over ``duration`` s, the servos driving towards
        ``commands`` (a braked joint towards its held angle)."""
        if not duration > 0.0:  # no time: nothing moves (and the servo's 1 / h stays finite)
            return
        c, joints, h = self.client, list(range(self.joints)), float(duration) / self.substeps
        c.setTimeStep(h)
        for _ in range(self.substeps):
            theta, velocity = self.measured()
            target = np.where(self.braked, (self.held_at - theta) / h, commands)
            if self.limits is not None:  # the servo aims no further than the limit
                target = saturate(theta, target, h, *self.limits)
            q, qdot = theta.tolist(), velocity.tolist()
            mass = np.array(c.calculateMassMatrix(self.body, q))
            bias = np.array(c.calculateInverseDynamics(self.body, q, qdot, [0.0] * self.joints))
            qddot, _ = self.servo.accelerations(mass, bias, velocity, target, h)
            # the engine's own M and bias: the torque that realises qddot in its next step
            c.setJointMotorControlArray(self.body, joints, pybullet.TORQUE_CONTROL,
                                        forces=(mass @ qddot + bias).tolist())
            c.stepSimulation()
            if self.limits is not None:
                self._end_stops()

    def _end_stops(self):
        """A joint that the servo's deceleration carried past its limit stops at it (an end
        stop: the angle at the limit, the speed 0), counted in ``limited``."""
        theta, _ = self.measured()
        past = outside(theta, *self.limits)
        for j in past:
            self.client.resetJointState(self.body, int(j),
                                        float(np.clip(theta[j], self.limits[0][j],
                                                      self.limits[1][j])), 0.0)
        self.limited[past] = True

    def step_velocity(self, commands, duration):
        """Drive the joints at ``commands`` (rad/s) with the servos for ``duration`` s."""
        self._advance(self._commands(commands, duration), duration)
        self.theta = self.measured()[0]
        self._sense(duration)
        return self.theta.copy()

    def step_exact(self, commands, duration):
        """Step the world, then pin the joints to eq. 1: ``theta + duration * commands``.

        Returns the engine's integration gap ``max |theta_engine - theta_eq1|``, rad.
        """
        commands = self._commands(commands, duration)
        target = self.theta + duration * commands
        if self.limits is not None:  # round-off of the saturated step: at the limit exactly
            target = np.clip(target, *self.limits)
        held, limited = self.held_at.copy(), self.limited.copy()
        self._advance(commands, duration)
        self.limited = limited  # the engine's own overshoot (an end stop) is pinned away below
        gap = float(np.max(np.abs(self.measured()[0] - target)))
        self.reset(target, commands)
        self.held_at = np.where(self.braked, held, target)
        self._sense(duration)
        return gap

    def measured(self):
        """Measured joint angles (rad) and velocities (rad/s), each (joints,)."""
        states = self.client.getJointStates(self.body, list(range(self.joints)))
        return (
            np.array([s[0] for s in states], dtype=float),
            np.array([s[1] for s in states], dtype=float),
        )

    def effector(self):
        """End-effector position in the base frame, chain unit, from the engine's link frames:
        (x, y) planar, (x, y, z) spatial.

        PyBullet reports link frames in single precision, so this is good to a few 1e-7 of the
        reach (the joint angles, ``measured``, are exact).
        """
        state = self.client.getLinkState(self.body, self.joints - 1,
                                         computeForwardKinematics=True)
        origin, orientation = np.array(state[4]), state[5]
        rotation = np.array(self.client.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        link = np.array([0.0, self.chain.lengths[-1] * self.length_scale, 0.0])
        tip = origin + rotation @ link
        return tip[:2 if self.dof_per_module == 1 else 3] / self.length_scale

    def close(self):
        """Disconnect the engine (idempotent)."""
        if self.client is not None:
            self.client.disconnect()
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def world_of(c):
    """The ``ChainWorld`` of the checked physics parameters ``c`` (``interface.params.check``);
    one the engine cannot build (e.g. more links than it takes) is the ``n_modules``
    parameter's ``ConfigError``. The spatial world runs with gravity off (docs/spatial.md)."""
    from ..interface.params import ConfigError

    try:
        return ChainWorld(
            c.lengths, c.link_mass, length_scale=c.length_scale, gui=c.gui,
            substeps=c.substeps, max_acceleration=c.max_joint_acceleration,
            servo_time_constant=c.servo_time_constant,
            gravity=c.gravity if c.dof_per_module == 1 else 0.0, initial=c.initial,
            max_speed=c.max_joint_speed, dof_per_module=c.dof_per_module,
            joint_limits=getattr(c, 'joint_limits', None) or None,
            obstacles=obstacles_of(getattr(c, 'obstacles', None)))
    except ValueError as error:
        raise ConfigError(f'n_modules: {error}') from None
