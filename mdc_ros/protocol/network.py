"""The neighbour protocol run without ROS: n ``NeighbourModule`` machines, the ones the module
nodes run, on a message bus with a latency per hop, and a physics: in lockstep the physics node's
own rules (``protocol.physics.Physics`` over the ``Lockstep`` barrier), in realtime an ideal one
(eq. 1, the newest commands held between its ticks).

It is the reference the runtime is checked against, and the protocol-level model of the delay
analysis: in lockstep the run must be eq. 1 exactly (``core.simulate``) whatever the latencies,
and in realtime it shows how old each module's information is when it commands. The bus carries
out each protocol's decisions as a node does (subscriptions with their latched last values,
relays, answers); each module's gate, law (any of ``core.laws``), delay-aware gain and
fall-back to ``p`` while the alignment sum is missing or stale are the protocol's own.

Time is simulated (integer ns, as every protocol's; the constructor takes seconds): every
message from a module reaches each reader ``hop`` later, every joint state reaches its reader
``hop`` after the physics sends it, and a command reaches the physics ``hop`` after it is sent.
Dead modules send nothing and their joints are held: in lockstep the barrier brakes each (at
``join_timeout`` one dead from the start, at its silence limit one killed) and steps without
it until it answers again, as the physics node does. Under ``law`` ``boost`` the modules relay the
alignment sum too.

>>> import numpy as np
>>> from mdc_ros.core import Chain, simulate
>>> chain = Chain([100.0, 100.0, 100.0])
>>> theta0 = np.radians([-1.0, 0.0, 0.0])
>>> net = Network(chain.lengths, theta0, (0.0, 100.0), gain=1.0, dt=0.01, strict=True)
>>> net.run_lockstep(200)
>>> core = simulate(chain, theta0, (0.0, 100.0), 1.0, 0.01, tol=-1.0, max_steps=200)
>>> bool(np.max(np.abs(net.history[-1] - core.theta[-1])) < 1e-12)
True
"""

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..core.kinematics import Chain
from ..core.laws import law_of
from ..core.spatial import SpatialChain
from ..interface.params import Topology
from .clock import ns, seconds
from .module import Answer, Subscribe, Unsubscribe, module_protocol
from .neighbour import JOINT, Command, Send, relay_frame
from .physics import Physics
from .watchdog import Advance, Lockstep, Publish

STARTUP_TIMEOUT = ns(20.0)
"""ns the lockstep barrier may wait for its endpoints before state 0 (the physics' default; on
the bus every endpoint is there at once, and state 0 goes out ``watchdog.STARTUP_SETTLE`` after
the first tick)."""


@dataclass(frozen=True)
class _Own:
    reader: int
    stamp: int
    theta: object


@dataclass(frozen=True)
class _Value:
    reader: int
    topic: object
    module: int
    stamp: int
    value: object


@dataclass(frozen=True)
class _Goal:
    reader: int
    goal: tuple


@dataclass(frozen=True)
class _Answer:
    module: int
    stamp: int
    value: object


@dataclass(frozen=True)
class _Check:
    pass


class Network:
    """A chain of neighbour modules on a simulated bus (see the module docstring).

    Each module is a ``protocol.module.ModuleProtocol`` (neighbour topology), as a module node
    runs it: its gate, law, delay-aware gain and relay. ``dead``: modules that never run (their
    joints held). ``hop`` and ``dt`` are seconds; ``command_timeout``, ``join_timeout`` (s),
    ``delay_margin`` and ``relay_hold`` (s) are the module parameters of the same names
    (``delay_margin`` 0, the default here: the gain as set, the law the delay analysis
    studies). ``spatial``: the spatial arm (``theta0`` 2n angles, yaw and pitch of each module;
    the goal (x, y, z)). ``law``: a ``core.laws.Law`` or its name (None: ``p``). ``limits``
    (``(lower, upper)`` per joint), ``k_null`` and ``obstacles`` (K, 3): the secondary term
    (``core.secondary``), as the module parameters of the same names.

    ``decisions`` lists ``(time ns, module, decision)`` of every relay (``Neighbourhood``)
    decision as the protocol carries it (``Command``, ``Send``, ``Lost``, ``Back``, ``Again``);
    ``carried`` the protocol's own (``Answer``, ``Send``, ``Subscribe``, ``Log``, ...), which a
    node would carry out and this bus does.
    """

    def __init__(self, lengths, theta0, goal, *, gain, dt, strict, hop=0.0, dead=(),
                 command_timeout=0.25, join_timeout=10.0, delay_margin=0.0, relay_hold=0.0,
                 spatial=False, law=None, limits=None, k_null=0.0, obstacles=()):
        self.chain = (SpatialChain if spatial else Chain)(lengths)
        self.secondary = dict(limits=limits, k_null=k_null, obstacles=obstacles)
        self.n, self.spatial = self.chain.n, spatial
        self.theta = np.array(theta0, dtype=float)
        self.gain, self.dt, self.strict, self.hop = float(gain), float(dt), strict, ns(hop)
        self.period = ns(dt)
        self.timing = dict(command_timeout=ns(command_timeout), join_timeout=ns(join_timeout),
                           delay_margin=float(delay_margin), relay_hold=ns(relay_hold))
        self.dead = set(dead)
        self.law = law_of(law)
        self.now = 0  # ns
        self.queue = []
        self.order = itertools.count()
        self.commands = np.zeros(self.chain.joints)  # rad/s, as applied by the physics
        self.goal = tuple(map(float, goal))
        self.physics = None  # lockstep: the physics' rules, made by the first run
        self.physics_decisions = []  # (time, decision) of the physics
        self.done = 0  # lockstep: the step the current run ends at
        self.history = [self.theta.copy()]
        self.ages = {i: [] for i in range(1, self.n + 1)}  # (goal age, effector age), s
        self.alignment_ages = {i: [] for i in range(1, self.n + 1)}  # Z_i's age, s (boost)
        self.decisions = []  # (time, module, relay decision)
        self.measured = 0  # how many of them were measured (``ages``)
        self.carried = []  # (time, module, protocol decision)
        self.next_check = None
        self.step = 0  # lockstep: the next state
        self.latched = {}  # (kind, module) -> (stamp, value): each topic's last message
        self.reading = {i: set() for i in range(1, self.n + 1)}  # what each one subscribed
        self.modules = {}
        for i in range(1, self.n + 1):
            self._start(i)
            # the goal before any state: nothing to decide yet
            self._deliver(i, self.modules[i].on_goal(goal, self.now, self.now))

    def _start(self, i):
        """A fresh protocol for module ``i``, and its first subscriptions."""
        module = module_protocol(
            self.chain, i, law=self.law, topology=Topology.NEIGHBOUR,
            realtime=not self.strict, dt=self.dt, gain=self.gain, now=self.now,
            trace=lambda decision, i=i: self.decisions.append((self.now, i, decision)),
            **self.timing, **self.secondary)
        self.modules[i] = module
        self.reading[i] = set()
        self._deliver(i, module.start())

    # the bus ------------------------------------------------------------------------------
    def _at(self, when, event):
        heapq.heappush(self.queue, (when, next(self.order), event))

    def _deliver(self, module, decisions):
        """Carry out module ``module``'s protocol decisions, as its node does."""
        for decision in decisions:
            self.carried.append((self.now, module, decision))
            if isinstance(decision, Subscribe):
                self.reading[module].add(decision.key)
                if decision.key in self.latched:  # transient local: its last value at once
                    self._at(self.now + self.hop,
                             _Value(module, *decision.key, *self.latched[decision.key]))
            elif isinstance(decision, Unsubscribe):
                self.reading[module].discard(decision.key)
            elif isinstance(decision, Send):
                kind = decision.topic
                if decision.vector is not None:
                    self.latched[(kind, module)] = (decision.stamp, decision.vector)
                for reader in self.modules:
                    if reader not in self.dead and (kind, module) in self.reading[reader]:
                        self._at(self.now + self.hop, _Value(reader, kind, module,
                                                             decision.stamp, decision.vector))
            elif isinstance(decision, Answer):
                self._at(self.now + self.hop, _Answer(module, decision.stamp,
                                                      np.array(decision.commands)))
        self._measure(module)

    def _measure(self, module):
        """The information ages of the commands module ``module``'s relay just gave, s: its
        view's two halves (each at least as old as its own state) and (boost) the sum's."""
        while self.measured < len(self.decisions):
            _, i, decision = self.decisions[self.measured]
            self.measured += 1
            if not isinstance(decision, Command):
                continue
            oldest = [min(part, decision.stamp)
                      for part in (decision.goal_stamp, decision.effector_stamp)]
            self.ages[i].append(tuple(seconds(self.now - part) for part in oldest))
            if decision.alignment is not None and decision.no_view is None:
                self.alignment_ages[i].append(seconds(self.now - decision.alignment_stamp))

    def kill(self, module):
        """Module ``module`` stops: it reads and sends nothing more."""
        self.dead.add(module)

    def restart(self, module, goal):
        """A fresh protocol for ``module``: it subscribes again and reads its topics' last
        values (transient local), its own joint's included, and the goal."""
        self.dead.discard(module)
        self._start(module)
        stamp, theta = self.latched[(JOINT, module)]
        self._at(self.now + self.hop, _Own(module, stamp, theta))
        # the goal last, after the state and the relays it reads: the order a restarted
        # module node may hear them in (its decisions then come from on_goal)
        self._at(self.now + 2 * self.hop, _Goal(module, goal))

    def angles(self, j):
        """Module ``j``'s joint state: its angle, or the spatial arm's (yaw, pitch)."""
        if self.spatial:
            return (float(self.theta[2 * j - 2]), float(self.theta[2 * j - 1]))
        return float(self.theta[j - 1])

    def _publish_state(self, stamp):
        for j in range(1, self.n + 1):
            angles = self.angles(j)
            self.latched[(JOINT, j)] = (stamp, angles)
            for reader in self.modules:
                if reader in self.dead:
                    continue
                if reader == j:
                    self._at(self.now + self.hop, _Own(reader, stamp, angles))
                elif (JOINT, j) in self.reading[reader]:
                    self._at(self.now + self.hop, _Value(reader, JOINT, j, stamp, angles))

    def _handle(self, event):
        now = self.now  # the stamping clock is the bus's: a view's age is simulated time
        if isinstance(event, _Own):
            self._deliver(event.reader, self.modules[event.reader].on_own_state(
                event.stamp, event.theta, now, now))
        elif isinstance(event, _Value):
            module = self.modules[event.reader]
            if event.topic == JOINT:
                decisions = module.on_joint(event.module, event.stamp, event.value, now, now)
            else:  # as a node hears it: a frame ('' for a sign of life) and its floats
                frame, point = '', (0.0, 0.0, 0.0)
                if event.value is not None:
                    frame = relay_frame(event.topic, event.module)
                    point = (*event.value, 0.0)  # a planar point's z, ignored
                decisions = module.on_relay(event.topic, event.module, frame, event.stamp,
                                            point, now, now)
            self._deliver(event.reader, decisions)
        elif isinstance(event, _Goal):
            self._deliver(event.reader, self.modules[event.reader].on_goal(event.goal, now, now))
        elif isinstance(event, _Answer):
            if self.strict:
                self._physics(self.physics.on_command(event.module - 1, event.value,
                                                      event.stamp, now))
            else:
                self.commands[self.joints_of(event.module)] = event.value
        elif isinstance(event, _Check):
            for i, module in self.modules.items():
                if i not in self.dead:
                    self._deliver(i, module.tick(now, now))  # held relay values included

    def _run_until(self, when):
        while self.queue and self.queue[0][0] <= when:
            self.now, _, event = heapq.heappop(self.queue)
            self._handle(event)
        self.now = max(self.now, when)

    def joints_of(self, module):
        """The slice of module ``module``'s joints in ``theta``."""
        size = self.chain.joints // self.n
        return slice(size * (module - 1), size * module)

    # the physics --------------------------------------------------------------------------
    def run_lockstep(self, steps, check_every=0.02, limit=600.0):
        """Eq. 1 for ``steps`` states, paced by the physics node's own rules
        (``protocol.physics.Physics`` over the ``Lockstep`` barrier, ticked every
        ``check_every`` s, as are the modules): state k goes out, the barrier waits for the
        modules it waits for (a dead one until ``join_timeout`` or its silence limit, then
        braked and its joint held), the world steps with its ``Advance``. ``limit``: simulated
        s within which the run must end (a barrier that never steps is a defect)."""
        if self.physics is None:
            self.physics = Physics(
                Lockstep(self.n, self.timing['command_timeout'], self.timing['join_timeout'],
                         STARTUP_TIMEOUT, ns(check_every), self.now,
                         joints_per_module=self.chain.joints // self.n),
                math.inf, self.chain, self.goal)
            self.next_check = self.now
        check_every, deadline = ns(check_every), self.now + ns(limit)
        self.done = done = self.step + steps
        if self.step and self.step < done:  # the state after the last run's last step
            self._publish_lockstep()
        while self.step < done:
            if self.now > deadline:
                raise RuntimeError(f'state {self.step}: the barrier did not step within '
                                   f'{limit} s; waiting for '
                                   f'{[i + 1 for i in self.physics.watchdog.waited_for()]}')
            if self.queue and self.queue[0][0] <= self.next_check:
                self.now, _, event = heapq.heappop(self.queue)
                self._handle(event)
                continue
            self.now = self.next_check
            self.next_check += check_every
            self._handle(_Check())
            self._physics(self.physics.tick(self.now, ready=True, present=[True] * self.n))

    def _physics(self, decisions):
        """Carry out the physics' decisions, as its node does: step and publish on ``Advance``,
        publish on ``Publish``; the others (brakes, releases, what is shown) are recorded."""
        for decision in decisions:
            self.physics_decisions.append((self.now, decision))
            if isinstance(decision, Advance):
                self.theta = self.theta + self.dt * decision.commands
                self.history.append(self.theta.copy())
                self.step += 1
                self.now += ns(1e-6)  # the physics' own step takes time
                if self.step < self.done:
                    self._publish_lockstep()
            elif isinstance(decision, Publish):
                self._publish_lockstep()

    def _publish_lockstep(self):
        stamp = self.step * self.period
        self._publish_state(stamp)
        self.physics.published(stamp, self.now)

    def run_realtime(self, duration, check_every=0.02):
        """Free running: a tick every ``dt`` applies the newest commands for ``dt`` and sends
        the state stamped with the tick's time (``duration`` and ``check_every`` s)."""
        ticks = round(duration / self.dt)
        check_every = ns(check_every)
        start = self.now
        for k in range(ticks):
            tick = start + k * self.period
            self._run_until(tick)
            if k:
                self.theta = self.theta + self.dt * self.commands
                self.history.append(self.theta.copy())
            self._publish_state(tick)
            if (k * self.period) % check_every < self.period:
                self._at(tick + self.period // 2, _Check())
        self._run_until(start + ticks * self.period)
