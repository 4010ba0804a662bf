"""The neighbour protocol run without ROS: n ``Neighbourhood`` state machines, a message bus with
a latency per hop, and an ideal physics (eq. 1, velocity held between its ticks).

It is the reference the runtime is checked against, and the protocol-level model of the delay
analysis: in lockstep the run must be eq. 1 exactly (``core.simulate``) whatever the latencies,
and in realtime it shows how old each module's information is when it commands.

Time is simulated (integer ns, as every protocol's; the constructor takes seconds): every
message from a module reaches each reader ``hop`` later, every joint state reaches its reader
``hop`` after the physics sends it, and a command reaches the physics ``hop`` after it is sent.
Dead modules send nothing; their joints are held. Under ``law`` ``boost`` the modules relay the
alignment sum too and command ``gain (error + core.relay.boost_view_term(...))``.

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
from dataclasses import dataclass

import numpy as np

from ..core.kinematics import Chain
from ..core.law import DEGENERATE_DISTANCE
from ..core.laws import law_of
from ..core.relay import boost_view_term
from ..core.spatial import SpatialChain
from .clock import ns, seconds
from .neighbour import JOINT, Back, Command, Lost, Neighbourhood, Send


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

    ``dead``: modules that never run (their joints held). ``hop``, ``dt``, ``silence`` and
    ``join_silence`` (the routing limits of every module) are seconds. ``spatial``: the
    spatial arm (``theta0`` 2n angles, yaw and pitch of each module; the goal (x, y, z)).
    ``law``: ``p`` (None) or ``boost`` (a ``core.laws.Law`` or its name; planar).
    """

    def __init__(self, lengths, theta0, goal, *, gain, dt, strict, hop=0.0, dead=(),
                 silence=0.1, join_silence=5.0, spatial=False, law=None):
        self.chain = (SpatialChain if spatial else Chain)(lengths)
        self.n, self.spatial = self.chain.n, spatial
        self.theta = np.array(theta0, dtype=float)
        self.gain, self.dt, self.strict, self.hop = float(gain), float(dt), strict, ns(hop)
        self.period = ns(dt)
        self.dead = set(dead)
        self.law = law_of(law)
        if self.law.name not in ('p', 'boost'):
            raise ValueError(f'law must be p or boost, got {self.law.name!r}')
        self.alignment = self.law.name == 'boost'
        self.limit = limit = DEGENERATE_DISTANCE * self.chain.reach
        self.modules = {
            i: Neighbourhood(self.chain.lengths, i, strict=strict, silence=ns(silence),
                             join_silence=ns(join_silence), limit=limit, spatial=spatial,
                             alignment=self.alignment)
            for i in range(1, self.n + 1)
        }
        for module in self.modules.values():
            module.on_goal(goal)  # before any state: nothing to decide yet
        self.now = 0  # ns
        self.queue = []
        self.order = itertools.count()
        self.commands = np.zeros(self.chain.joints)  # rad/s, as applied by the physics
        self.answered = {}  # lockstep: module -> stamp answered
        self.history = [self.theta.copy()]
        self.ages = {i: [] for i in range(1, self.n + 1)}  # (goal age, effector age), s
        self.alignment_ages = {i: [] for i in range(1, self.n + 1)}  # Z_i's age, s (boost)
        self.decisions = []  # (time, module, decision), for tests
        self.next_check = None
        self.step = 0  # lockstep: the next state
        self.latched = {}  # (kind, module) -> (stamp, value): each topic's last message
        self.reading = {i: module.wanted() for i, module in self.modules.items()}

    # the bus ------------------------------------------------------------------------------
    def _at(self, when, event):
        heapq.heappush(self.queue, (when, next(self.order), event))

    def _deliver(self, module, decisions):
        for decision in decisions:
            self.decisions.append((self.now, module, decision))
            if isinstance(decision, Lost | Back):
                self._latch(module)
            if isinstance(decision, Send):
                kind = decision.topic
                if decision.vector is not None:
                    self.latched[(kind, module)] = (decision.stamp, decision.vector)
                for reader, other in self.modules.items():
                    if reader not in self.dead and (kind, module) in other.wanted():
                        self._at(self.now + self.hop, _Value(reader, kind, module,
                                                             decision.stamp, decision.vector))
            elif isinstance(decision, Command):
                value = self.gain * np.asarray(decision.error, dtype=float)
                if decision.alignment is not None and decision.no_view is None:
                    value = value + self.gain * boost_view_term(
                        decision.goal, decision.effector, decision.alignment, self.n,
                        self.law.floor, self.law.near, self.chain.reach, self.limit)
                    self.alignment_ages[module].append(
                        seconds(self.now - decision.alignment_stamp))
                self._at(self.now + self.hop, _Answer(module, decision.stamp, value))
                oldest = [min(part, decision.stamp)
                          for part in (decision.goal_stamp, decision.effector_stamp)]
                self.ages[module].append(tuple(seconds(self.now - part) for part in oldest))

    def _latch(self, reader):
        """Transient local: a topic ``reader`` reads from now on delivers its last value."""
        wanted = self.modules[reader].wanted()
        for key in wanted - self.reading.get(reader, set()):
            if key in self.latched:
                self._at(self.now + self.hop, _Value(reader, *key, *self.latched[key]))
        self.reading[reader] = wanted

    def kill(self, module):
        """Module ``module`` stops: it reads and sends nothing more."""
        self.dead.add(module)

    def restart(self, module, goal):
        """A fresh state machine for ``module``: it reads its topics' last values (transient
        local), its own joint's included, and the goal."""
        self.dead.discard(module)
        old = self.modules[module]
        self.modules[module] = Neighbourhood(
            old.lengths, module, strict=self.strict, silence=old.silence,
            join_silence=old.join_silence, limit=old.limit, now=self.now, spatial=self.spatial,
            alignment=self.alignment)
        self.reading[module] = set()
        self._latch(module)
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
            for reader, module in self.modules.items():
                if reader in self.dead:
                    continue
                if reader == j:
                    self._at(self.now + self.hop, _Own(reader, stamp, angles))
                elif (JOINT, j) in module.wanted():
                    self._at(self.now + self.hop, _Value(reader, JOINT, j, stamp, angles))

    def _handle(self, event):
        if isinstance(event, _Own):
            module = self.modules[event.reader]
            self._deliver(event.reader, module.on_own(event.stamp, event.theta, self.now))
        elif isinstance(event, _Value):
            module = self.modules[event.reader]
            self._deliver(event.reader, module.on_value(event.topic, event.module, event.stamp,
                                                        event.value, self.now))
        elif isinstance(event, _Goal):
            self._deliver(event.reader, self.modules[event.reader].on_goal(event.goal, self.now))
        elif isinstance(event, _Answer):
            if self.strict:
                self.answered[event.module] = (event.stamp, event.value)
            else:
                self.commands[self.joints_of(event.module)] = event.value
        elif isinstance(event, _Check):
            for i, module in self.modules.items():
                if i not in self.dead:
                    self._deliver(i, module.check(self.now))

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
    def run_lockstep(self, steps, check_every=0.02, timeout=10.0):
        """Eq. 1 for ``steps`` states: state k goes out, the physics waits until every live
        module answered state k (checks run every ``check_every`` s meanwhile), then steps."""
        live = [i for i in range(1, self.n + 1) if i not in self.dead]
        check_every = ns(check_every)
        for _ in range(steps):
            stamp = self.step * self.period
            self.step += 1
            self._publish_state(stamp)
            deadline = self.now + ns(timeout)
            while not all(self.answered.get(i, (None,))[0] == stamp for i in live):
                if self.now > deadline:
                    raise RuntimeError(f'state {self.step - 1}: no answer from '
                                       f'{[i for i in live if self.answered.get(i) is None]}')
                if self.next_check is None:
                    self.next_check = self.now + check_every
                if not self.queue or self.queue[0][0] > self.next_check:
                    self._run_until(self.next_check)
                    self._handle(_Check())
                    self.next_check += check_every
                else:
                    self._run_until(self.queue[0][0])
            commands = np.zeros(self.chain.joints)
            for i in live:
                commands[self.joints_of(i)] = self.answered[i][1]
            self.theta = self.theta + self.dt * commands
            self.history.append(self.theta.copy())
            self.now += ns(1e-6)  # the physics' own step takes time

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
