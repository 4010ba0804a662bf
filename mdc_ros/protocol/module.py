"""A module's rules in both topologies: which joint states it answers, what it commands, when
the physics counts as gone and, in the neighbour topology, what it relays and whom it reads.

``ModuleProtocol`` holds what both topologies share (the state gate, the law, the delay-aware
gain, what is logged); ``GlobalModule`` and ``NeighbourModule`` add each topology's events, and
``module_protocol`` makes the one a ``Topology`` runs. Each is fed what the node heard, already
converted to numbers, with the monotonic time ``now`` and the stamping clock's time ``clock``
(both integer ns, ``protocol.clock``); it returns decisions for the node to carry out:
``Answer`` (publish this command), the relay's ``Send``, ``Subscribe`` / ``Unsubscribe``,
``Log`` and ``Report``. It owns no timer, thread or message, and every input it does not trust
(non-finite values, a relay in the wrong frame, a stale or late state) is refused here with a
log line, never passed on to a command.
"""

import collections
import math
from dataclasses import dataclass

import numpy as np

from ..core.law import DEGENERATE_DISTANCE
from ..core.laws import ModuleLaw, boost_term
from ..core.limits import saturate
from ..core.obstacles import obstacles_of
from ..core.reach import joints_at, point_text
from ..core.relay import boost_view_term
from ..core.scalar_view import ScalarView, SpatialView
from ..core.secondary import (
    Secondary,
    descent,
    module_cost,
    null_space_command,
    secondary_acts,
)
from ..core.spatial import boost_terms, modules_without_view
from ..interface.params import Topology
from .clock import SECOND, ns, seconds
from .loop_clock import LoopClock
from .neighbour import (
    ALIGNMENT_DOWN,
    ALIGNMENT_UP,
    GOAL,
    JOINT,
    ROUTE_AFTER,
    SIZES,
    Again,
    Back,
    Command,
    Lost,
    Neighbourhood,
    Send,
    relay_frame,
)
from .report import REPORT_PERIOD, Health, Log, Report, Severity, Window

PHYSICS_SILENCE = 2.0
"""command_timeouts without a joint state before the physics counts as gone."""
PHYSICS_CHECK_PERIOD = ns(0.1)
"""ns between two checks that joint states still arrive."""
AGES_KEPT = 2000
"""How many commands' information ages a module keeps for its p50 / p99."""
RETIRE_AFTER = 5 * SECOND
"""ns a subscription no longer read is kept (its messages ignored) before ``Unsubscribe``: a
route around and back soon after needs no new endpoint (each is announced to every
participant)."""


@dataclass(frozen=True)
class Gate:
    """What to do with one joint state: ``answer`` it or not; ``skipped`` names why not, with
    ``key`` to log each kind once; ``resumed_after`` is the outage it ends, ns, or None."""

    answer: bool
    skipped: str = ''
    key: tuple = ()
    resumed_after: int | None = None


@dataclass(frozen=True)
class Answer:
    """Publish ``commands`` (rad/s, one per joint of the module) stamped ``stamp`` (ns)."""

    stamp: int
    commands: tuple


@dataclass(frozen=True)
class Subscribe:
    """Start reading ``key`` = ``(Topic, module)``."""

    key: tuple


@dataclass(frozen=True)
class Unsubscribe:
    """Stop reading ``key`` (retired ``RETIRE_AFTER`` ago; its messages were ignored since)."""

    key: tuple


class StateGate:
    """Which joint states a module answers, and when the physics counts as gone:

    - a state stamped older than the last one answered is stale, unless the physics has been
      silent for ``command_timeout`` (then it restarted, and its clock with it);
    - realtime: a state older than ``command_timeout`` is late;
    - no state for ``PHYSICS_SILENCE`` command timeouts: the physics is gone (``check``, once
      per outage); the next state ends the outage.

    Stamps, times and ages are integer ns.
    """

    def __init__(self, command_timeout, realtime):
        self.timeout, self.realtime = command_timeout, realtime
        self.last_stamp = None  # of the last state answered
        self.arrival = None  # monotonic time it arrived
        self.lost = False  # the physics counts as gone

    def on_state(self, stamp, now, age=0):
        """A usable joint state stamped ``stamp`` arrived at ``now``, ``age`` old."""
        if self.last_stamp is not None:
            silent = now - self.arrival > self.timeout
            if stamp < self.last_stamp and not silent:
                return Gate(False, f'stamped {seconds(stamp):.9g} s, older than the last one '
                                   f'answered ({seconds(self.last_stamp):.9g} s)',
                            ('stale', stamp))
        if self.realtime and age > self.timeout:
            return Gate(False, f'stamped {seconds(stamp):.9g} s, {seconds(age):.3g} s old '
                               f'(command_timeout {seconds(self.timeout):g} s)', ('late',))
        resumed = now - self.arrival if self.lost else None
        self.last_stamp, self.arrival, self.lost = stamp, now, False
        return Gate(True, resumed_after=resumed)

    def check(self, now):
        """The silence so far, ns, when it has just become an outage; else None."""
        if self.arrival is None or self.lost:
            return None
        silence = now - self.arrival
        if silence <= PHYSICS_SILENCE * self.timeout:
            return None
        self.lost = True
        return silence


def routing_period(command_timeout):
    """ns between two routing checks: two per base silence limit (``ROUTE_AFTER`` of
    ``command_timeout``, ns), at most ``PHYSICS_CHECK_PERIOD``."""
    return min(PHYSICS_CHECK_PERIOD, round(ROUTE_AFTER * command_timeout / 2.0))


class ModuleProtocol:
    """What every module does, in either topology (``GlobalModule``, ``NeighbourModule``;
    ``module_protocol`` makes the one of a ``topology``): module ``index`` (1-based) of
    ``chain`` (``core.Chain`` or ``core.spatial.SpatialChain``) with ``law``
    (``core.laws.Law``; the spatial arm runs it on each of its two joints), its state gate
    (``StateGate``), its law's controllers, its loop clock and delay-aware gain, what it logs.

    ``realtime`` False means lockstep (``dt`` s per state). ``command_timeout`` and
    ``join_timeout`` are ns; ``gain`` 1/s; ``delay_margin`` as in ``core.delay.delay_safe_gain``
    (realtime; 0: the gain as set); ``relay_hold`` ns (neighbour, fault injection: each relay
    value is held that long before it is sent). ``trace``, if given, is called with each
    decision of the relay (neighbour: ``Command``, ``Send``, ``Lost``, ``Back``, ``Again``) as
    it is carried: the reference bus (``protocol.network``) records them; a node passes none.

    Every event is a method the node calls with what it heard and, where time matters, the
    monotonic ``now`` and the stamping clock's ``clock`` (ns); each returns the decisions.
    """

    topology = None

    def __init__(self, chain, index, *, law, realtime, dt, gain, command_timeout,
                 join_timeout, delay_margin, relay_hold=0, now=0, trace=None, limits=None,
                 k_null=0.0, obstacles=()):
        self.chain, self.index, self.law = chain, int(index), law
        self.dof = 2 if chain.dim == 3 else 1
        self.dt = float(dt)
        own = slice(self.dof * (self.index - 1), self.dof * self.index)
        self.limits = None if limits is None else (limits[0][own], limits[1][own])
        self.chain_limits = limits  # every joint's (lower, upper), for the secondary term
        self.k_null = float(k_null)
        self.secondary = self._secondary(obstacles_of(obstacles))
        self.own_theta = None  # its joint's angle(s) at the state it answers, for the limits
        self.realtime = bool(realtime)
        self.gain, self.relay_hold = float(gain), int(relay_hold)
        self.timeout = int(command_timeout)
        self.trace = trace
        self.goal = None  # floats: the law runs on plain floats
        self.gate = StateGate(self.timeout, self.realtime)
        self.controllers = [ModuleLaw(law, None if realtime else dt,  # one per joint
                                      max_step=seconds(self.timeout)) for _ in range(self.dof)]
        self.controller = self.controllers[0]
        self.loop = LoopClock(chain.n, delay_margin)  # the period and age this module sees
        self.logged = set()
        self.last_answer = None
        self.next_physics_check = now

    # configuration -------------------------------------------------------------------------
    @property
    def tick_period(self):
        """ns between two calls of ``tick`` the protocol needs."""
        return PHYSICS_CHECK_PERIOD

    def update(self, *, gain=None, command_timeout=None, delay_margin=None, relay_hold=None,
               k_null=None):
        """Parameters set at run time (``command_timeout`` and ``relay_hold`` ns)."""
        if gain is not None:
            self.gain = float(gain)
        if k_null is not None and float(k_null) != self.k_null:
            self.k_null = float(k_null)
            self.secondary = self._secondary(self.secondary.obstacles)
            self._cost_changed()
        if delay_margin is not None:
            self.loop.margin = delay_margin
        if relay_hold is not None:
            self.relay_hold = int(relay_hold)
        if command_timeout is not None:
            self.timeout = self.gate.timeout = int(command_timeout)
            for controller in self.controllers:  # realtime: the longest step
                controller.max_step = seconds(self.timeout)

    def start(self):
        """The decisions to carry out once, at the start."""
        return []

    def _secondary(self, obstacles):
        """The secondary term's settings (``core.secondary.Secondary``; its k_null 0 when it has
        nothing to do: k_null 0, the spatial arm (its limits saturate only), or neither joint
        limits nor obstacles). A module of the global topology reads every joint, so it takes
        the clearance's exact gradient (``relayed``: every link downstream of its joint, not its
        own link alone)."""
        if not secondary_acts(self.k_null, self.dof, self.chain_limits, obstacles):
            return Secondary(limits=None, obstacles=obstacles, k_null=0.0)
        limits = None if self.chain_limits is None else list(zip(*self.chain_limits, strict=True))
        return Secondary(limits=limits, obstacles=obstacles, k_null=self.k_null, relayed=True)

    @property
    def obstacles(self):
        """The obstacles this module keeps clear of, (K, 3)."""
        return self.secondary.obstacles

    def on_obstacles(self, values):
        """The physics' obstacles (``/mdc/obstacles``, the flat list x, y, r, ...): taken, or
        refused by name with the current ones kept."""
        try:
            circles = obstacles_of(values)
        except ValueError as error:
            return [Log(Severity.ERROR, f'obstacles refused: {error}; keeping '
                                        f'{len(self.obstacles)} obstacle(s)')]
        if circles.shape == self.obstacles.shape and (circles == self.obstacles).all():
            return []
        self.secondary = self._secondary(circles)
        self._cost_changed()
        return [Log(Severity.INFO, f'obstacles: {len(circles)} circle(s) (x, y, r) '
                                   f'{circles.tolist()}')]

    def _cost_changed(self):
        """The secondary term's settings changed (obstacles, k_null): the neighbour relay's
        cost follows."""

    def _null_space(self, theta):
        """``k_null q_i``, the secondary term of this module's command at the chain's angles
        ``theta`` (``core.secondary``: its share of the descent, projected into the
        self-motion), rad/s; 0.0 when there is nothing to do."""
        if not self.secondary.k_null:
            return 0.0
        share = descent(self.chain, theta, self.secondary)
        if not share.any():
            return 0.0
        return self.k_null * float(null_space_command(self.chain, theta, share)[self.index - 1])

    @property
    def holding(self):
        """Relay values are held (``relay_hold``): call ``release_held`` often."""
        return False

    def release_held(self, now, clock=None):
        """The held relay values that are due (``relay_hold``)."""
        return []

    # events --------------------------------------------------------------------------------
    def on_goal(self, goal, now, clock):
        """A goal accepted by the goal keeper, (x, y) or (x, y, z) in base_link."""
        self.goal = tuple(map(float, goal))
        return [Log(Severity.INFO, f'goal {point_text(self.goal)}')]

    def refuse_goal(self, reason):
        kept = 'none' if self.goal is None else point_text(self.goal)
        return [Log(Severity.ERROR, f'goal refused: {reason}; keeping goal {kept}')]

    def malformed(self, reason):
        """A message the node could not read as what it should be (named once per reason)."""
        return self._once(('state', reason), f'joint state skipped: {reason}')

    def unknown_joints(self, names):
        """A joint state names joints this chain does not have (named once)."""
        return self._once(('unknown', tuple(names)),
                          f'joint state names {list(names)} are no joint of this chain: ignored')

    def tick(self, now, clock):
        """The periodic checks: the physics' silence."""
        if now < self.next_physics_check:
            return []
        self.next_physics_check = now + PHYSICS_CHECK_PERIOD
        silence = self.gate.check(now)
        if silence is None:
            return []
        return [Log(Severity.WARN, (
            f'no joint state for {seconds(silence):.2f} s (command_timeout '
            f'{seconds(self.timeout):g} s): physics gone? no commands until it returns'))]

    # rules ---------------------------------------------------------------------------------
    def _once(self, key, text):
        """A warning said once per ``key``."""
        if key in self.logged:
            return []
        self.logged.add(key)
        return [Log(Severity.WARN, text)]

    def _gate(self, stamp, now, clock):
        """The state gate for a state stamped ``stamp``: (decisions, its age in ns), the age
        None when it is not answered."""
        age = clock - stamp if self.realtime else 0
        gate = self.gate.on_state(stamp, now, age)
        if not gate.answer:
            return self._once(gate.key, f'joint state skipped: {gate.skipped}'), None
        decisions = []
        if gate.resumed_after is not None:
            decisions.append(Log(Severity.INFO, f'joint states resume after '
                                 f'{seconds(gate.resumed_after):.2f} s: commanding again'))
        if self.realtime:
            self.loop.on_state(stamp)
        return decisions, age

    def _gain(self):
        return self.loop.gain(self.gain) if self.realtime else self.gain

    def _answer(self, stamp, commands):
        if not all(map(math.isfinite, commands)):  # cannot happen with validated inputs
            return self._once('nan', f'non-finite command {list(commands)} not sent')
        decisions = []
        if self.limits is not None and self.own_theta is not None:
            limited = saturate(self.own_theta, commands, self._period(), *self.limits)
            if any(a != b for a, b in zip(limited, commands, strict=True)):
                if 'limit' not in self.logged:
                    self.logged.add('limit')
                    decisions.append(Log(Severity.INFO, (
                        f'joint_{self.index} at its limit: command saturated (a period of it '
                        'keeps the joint within joint_limits; said once)')))
                commands = [float(v) for v in limited]
        self.last_answer = Answer(stamp, tuple(commands))
        return decisions + [self.last_answer]

    def _period(self):
        """s one command acts for: ``dt`` in lockstep; in realtime the state period measured
        (``dt`` until it is)."""
        period = self.loop.period() if self.realtime else None
        return self.dt if period is None else max(seconds(period), self.dt)

    def _no_view(self, what):
        return self._once(('on joint', what), f'{what} lies on joint_{self.index}: '
                          f'module_{self.index} has no view of it and holds (command 0)')


class GlobalModule(ModuleProtocol):
    """A module of the global topology: it reads every joint of the chain (``on_chain_state``)
    and commands its law at them (``core.scalar_view``), plus its secondary term from the whole
    chain (``_null_space``)."""

    topology = Topology.GLOBAL

    def __init__(self, chain, index, **options):
        super().__init__(chain, index, **options)
        self.view = (ScalarView if self.dof == 1 else SpatialView)(chain, self.index)
        self.unanswered = None  # (stamp, theta) of a state heard before the goal

    def on_goal(self, goal, now, clock):
        """A state heard before the goal is answered now: in lockstep no next state comes until
        it is."""
        decisions = super().on_goal(goal, now, clock)
        if self.unanswered is not None:
            stamp, theta = self.unanswered
            self.unanswered = None
            decisions += self._answer_chain(stamp, theta)
        return decisions

    def on_chain_state(self, stamp, theta, now, clock):
        """Global topology: the chain's joint angles ``theta`` (n floats, the spatial arm's 2n)
        of the state stamped ``stamp``."""
        if not all(map(math.isfinite, theta)):
            return self.malformed(f'non-finite positions {list(theta)}')
        decisions, age = self._gate(stamp, now, clock)
        if age is None:
            return decisions
        if self.realtime:
            self.loop.on_view(age)
        self.own_theta = theta[self.dof * (self.index - 1):self.dof * self.index]
        return decisions + self._answer_chain(stamp, theta)

    def _answer_chain(self, stamp, theta):
        """Global topology: this module's law at ``theta`` for the state at ``stamp``."""
        if self.goal is None:
            self.unanswered = (stamp, theta)
            return self._once('goal', 'no goal yet: not answering (the joint stays held)')
        gain = self._gain()
        if self.dof == 2:  # a law per joint; the errors are 0 where the module has no view
            errors = self.view.errors(theta, self.goal)
            hold = not any(errors) and self.index in modules_without_view(self.chain, theta,
                                                                          self.goal)
            extras = boost_terms(self.chain, theta, self.goal, self.law, self.index) if (
                self.law.name.relays_alignment and not hold) else (0.0, 0.0)
            return self._answer(stamp, [
                controller.command(error, seconds(stamp), gain, extra, hold) for
                controller, error, extra in zip(self.controllers, errors, extras, strict=True)])
        error = self.view.error(theta, self.goal[0], self.goal[1])
        hold = error == 0.0 and self.index in joints_at(self.chain, theta, self.goal)
        decisions = self._no_view(f'goal {point_text(self.goal)}') if hold else []
        extra = boost_term(self.chain, theta, self.goal, self.law, self.index) if (
            self.law.name.relays_alignment and not hold) else 0.0
        command = self.controller.command(error, seconds(stamp), gain, extra, hold)
        if not hold:
            command += self._null_space(np.asarray(theta, dtype=float))
        return decisions + self._answer(stamp, [command])


class NeighbourModule(ModuleProtocol):
    """A module of the neighbour topology: it reads its own joint (``on_own_state``) and its
    neighbours' relays (``on_relay``; a dead neighbour's joint, ``on_joint``), and commands
    from the view its relay (``protocol.neighbour.Neighbourhood``) composes; it relays, routes
    around dead neighbours (``Subscribe`` / ``Unsubscribe``) and reports. Under law ``boost``
    it relays the chain's alignment sum too: a lockstep command waits for the sum of its own
    state; a realtime one uses the newest sum heard, and runs ``p`` while it has none, or only
    one older than ``command_timeout``. With ``k_null`` and joint limits or obstacles it runs
    the null relay too, and adds ``k_null q_i`` by the same rules (``_null_term``)."""

    topology = Topology.NEIGHBOUR

    def __init__(self, chain, index, *, join_timeout, now=0, **options):
        super().__init__(chain, index, join_timeout=join_timeout, now=now, **options)
        self.held = collections.deque()  # (due, Send) while relay_hold holds them
        self.hood = Neighbourhood(
            chain.lengths, self.index, strict=not self.realtime,
            silence=round(ROUTE_AFTER * self.timeout), join_silence=join_timeout // 2,
            limit=DEGENERATE_DISTANCE * chain.reach, now=now, spatial=self.dof == 2,
            alignment=self.law.name.relays_alignment and self.dof == 1,
            cost=module_cost(chain, self.index, self.secondary) if self.secondary.k_null
            else None)
        # the relays this module sends (none upstream from module 1, downstream from module n)
        self.frames = {topic: relay_frame(topic, self.index) for topic in self.hood.topics}
        self.subscribed = {}  # (Topic, module) -> None while read, else when it was retired
        self.ages = Window(2, AGES_KEPT)  # (goal age, effector age), ns
        self.alignment_ages = Window(1, AGES_KEPT)  # Z_i's age, ns (boost)
        self.next_report = now + REPORT_PERIOD

    @property
    def tick_period(self):
        return routing_period(self.timeout)

    def _cost_changed(self):
        if self.hood.null and self.secondary.k_null:
            self.hood.cost = module_cost(self.chain, self.index, self.secondary)

    def update(self, *, command_timeout=None, **changed):
        super().update(command_timeout=command_timeout, **changed)
        if command_timeout is not None:
            self.hood.silence = round(ROUTE_AFTER * self.timeout)

    def start(self):
        """The first subscriptions."""
        return self._resubscribe(0)

    @property
    def holding(self):
        return bool(self.held)

    def release_held(self, now, clock=None):
        due = []
        while self.held and (self.held[0][0] <= now or self.relay_hold == 0):
            due.append(self.held.popleft()[1])
        return due

    # events --------------------------------------------------------------------------------
    def on_goal(self, goal, now, clock):
        decisions = super().on_goal(goal, now, clock)
        return decisions + self._carry(self.hood.on_goal(self.goal, now), now, clock)

    def on_own_state(self, stamp, theta, now, clock):
        """Neighbour topology: this module's joint, ``theta`` rad (the spatial arm's (yaw,
        pitch)), stamped ``stamp``."""
        angles = (theta,) if self.dof == 1 else theta
        if not all(map(math.isfinite, angles)):
            return self.malformed(f'non-finite position {list(angles)} of joint_{self.index}')
        decisions, age = self._gate(stamp, now, clock)
        if age is None:
            return decisions
        self.own_theta = angles
        return decisions + self._carry(self.hood.on_own(stamp, theta, now), now, clock)

    def on_relay(self, topic, module, frame, stamp, point, now, clock):
        """Module ``module``'s relay on ``topic`` (a ``Topic`` other than JOINT): ``frame`` (its
        frame_id, '' for a sign of life without a value), ``stamp`` and ``point`` (x, y, z;
        an alignment relay's (re, im, count))."""
        expected = relay_frame(topic, module)
        alignment = topic in (ALIGNMENT_UP, ALIGNMENT_DOWN)
        size = SIZES.get(topic, self.chain.dim)
        value = tuple(point[:size])
        if frame == '':
            value = None
        elif len(value) != size:
            return self._once(('relay size', topic, module), (
                f'module_{module} {topic} relay has {len(value)} values, expected {size}: '
                'ignored'))
        elif frame != expected:
            return self._once(('frame', topic, module), f"module_{module} {topic} relay in "
                              f"frame '{frame}', expected '{expected}': ignored")
        elif not all(map(math.isfinite, value)):
            return self._once(('relay nan', topic, module),
                              f'module_{module} {topic} relay {value} is not finite: ignored')
        elif alignment and not (value[2] == int(value[2]) and 0 <= value[2] <= self.chain.n
                                and abs(complex(value[0], value[1])) <= value[2] * (1 + 1e-9)):
            return self._once(('relay count', topic, module), (
                f'module_{module} {topic} relay {value} is no sum of unit terms (count z a '
                f'whole number in 0..{self.chain.n}, |x + iy| <= z): ignored'))
        return self._carry(self.hood.on_value(topic, module, stamp, value, now), now, clock)

    def on_joint(self, module, stamp, theta, now, clock):
        """Module ``module``'s joint state (a dead neighbour's held joint, while routing around
        it): ``theta`` rad (the spatial arm's (yaw, pitch))."""
        angles = (theta,) if self.dof == 1 else theta
        if not all(map(math.isfinite, angles)):
            return self._once(('joint nan', module),
                              f'non-finite position {list(angles)} of joint_{module}: ignored')
        return self._carry(self.hood.on_value(JOINT, module, stamp, theta, now), now, clock)

    def tick(self, now, clock):
        """The periodic checks: the physics' silence, routing, keep-alives, retired
        subscriptions, held relay values and the status report."""
        decisions = super().tick(now, clock)
        decisions += self._carry(self.hood.check(now), now, clock)
        for key, since in list(self.subscribed.items()):
            if since is not None and now - since >= RETIRE_AFTER:
                del self.subscribed[key]
                decisions.append(Unsubscribe(key))
        decisions += self.release_held(now)
        if now >= self.next_report:
            self.next_report = now + REPORT_PERIOD
            decisions.append(self.report())
        return decisions

    # rules ---------------------------------------------------------------------------------
    def _command(self, decision, clock):
        """Neighbour topology: the command of the relay's view."""
        decisions = []
        if decision.no_view == GOAL:
            decisions += self._no_view(f'goal {point_text(self.goal)}' if self.goal is not None
                                       else 'the goal')
        elif decision.no_view is not None:
            decisions += self._no_view(f'the {decision.no_view}')
        if self.realtime:
            ages = (clock - min(decision.goal_stamp, clock),
                    clock - min(decision.effector_stamp, clock))
            self.ages.append(ages)
            self.loop.on_view(max(ages))
        gain = self._gain()
        if self.dof == 2:  # a law per joint: the errors are 0 without a view
            commands = [controller.command(error, seconds(decision.stamp), gain,
                                           hold=decision.no_view is not None)
                        for controller, error in zip(self.controllers, decision.error,
                                                     strict=True)]
        else:
            hold = decision.no_view is not None
            extra = 0.0
            if self.hood.alignment and not hold:
                extra, said = self._boost(decision, clock)
                decisions += said
            commands = [self.controller.command(decision.error, seconds(decision.stamp), gain,
                                                extra, hold=hold)]
        if self.dof == 1 and not hold:
            term, said = self._null_term(decision, clock)
            commands[0] += term
            decisions += said
        return decisions + self._answer(decision.stamp, commands)

    def _null_term(self, decision, clock):
        """The secondary term of a neighbour command, ``k_null q_i`` rad/s with ``q_i = s_i -
        j_i . w`` (``core.secondary``), and what to log: 0.0 while the null relay has given
        no w, or (realtime) only one older than ``command_timeout``."""
        if not self.secondary.k_null:
            return 0.0, []
        if not self.hood.null:
            return 0.0, self._once('null off', (
                'k_null: the null relay is off (this module started with k_null 0): no '
                'secondary term until the modules are restarted with it'))
        if decision.null is None or decision.null[2] is None:
            return 0.0, self._once('no w', 'k_null: no w = M^-1 b from the null relay yet: '
                                   'no secondary term until the first arrives')
        if self.realtime:
            age = clock - min(decision.null_stamp, clock)
            if age > self.timeout:
                return 0.0, self._once('old w', (
                    f'k_null: w {seconds(age):.3g} s old (command_timeout '
                    f'{seconds(self.timeout):g} s): no secondary term while it is (said once)'))
        share, column, weights = decision.null
        return self.k_null * (share - (column[0] * weights[0] + column[1] * weights[1])), []

    def _boost(self, decision, clock):
        """``boost``'s term of a neighbour command, rad, and what to log: 0.0 (law ``p``) while
        the relay has given no sum, or (realtime) only one older than ``command_timeout``."""
        if decision.alignment is None:
            return 0.0, self._once('no sum', 'boost: no alignment sum S from the relay yet: '
                                   'running p until the first arrives')
        if self.realtime:
            age = clock - min(decision.alignment_stamp, clock)
            self.alignment_ages.append((age,))
            if age > self.timeout:
                return 0.0, self._once('old sum', (
                    f'boost: alignment sum S {seconds(age):.3g} s old (command_timeout '
                    f'{seconds(self.timeout):g} s): running p while it is (said once)'))
        law = self.law
        return boost_view_term(decision.goal, decision.effector, decision.alignment,
                               self.chain.n, law.floor, law.near, self.chain.reach,
                               self.hood.limit), []

    def _carry(self, decisions, now, clock):
        """The relay's decisions as the node's: commands computed, relay values held
        (``relay_hold``), routing changes logged and turned into subscriptions."""
        out = []
        for decision in decisions:
            if self.trace is not None:
                self.trace(decision)
            if isinstance(decision, Command):
                out += self._command(decision, clock)
            elif isinstance(decision, Again):
                if self.last_answer is not None:  # the last answer again, as a sign of life
                    out.append(self.last_answer)
            elif isinstance(decision, Send):
                if (self.relay_hold > 0 or self.held) and decision.vector is not None:
                    if not self.held and self.relay_hold > 0:
                        out += self._once('hold', 'fault injection: each relay value held '
                                          f'{seconds(self.relay_hold):g} s before it is sent '
                                          '(relay_hold)')
                    self.held.append((now + self.relay_hold, decision))  # in order
                else:
                    out.append(decision)
            elif isinstance(decision, Lost):
                heard = 'never heard' if decision.never else 'silent'
                out += self._resubscribe(now)
                out.append(Log(Severity.WARN, (
                    f'module_{decision.module} {heard} for {seconds(decision.silence):.2f} s: '
                    f"routed around (through joint_{decision.module}'s own state); now reading "
                    f'{self.reading_text()}')))
            elif isinstance(decision, Back):
                out += self._resubscribe(now)
                out.append(Log(Severity.INFO, f'module_{decision.module} heard again: routed '
                                           f'through it again; now reading '
                                           f'{self.reading_text()}'))
        return out

    def _resubscribe(self, now):
        """Subscribe to what the relay wants now; retire what it no longer wants."""
        wanted = self.hood.wanted()
        for key, since in self.subscribed.items():
            if since is None and key not in wanted:
                self.subscribed[key] = now
        decisions = []
        for key in sorted(wanted):
            if key not in self.subscribed:
                decisions.append(Subscribe(key))
            self.subscribed[key] = None
        return decisions

    def reading_text(self):
        return ', '.join(f'module_{j}/{"joint_state" if kind == JOINT else "relay/" + kind}'
                         for kind, j in sorted(
            self.hood.wanted(), key=lambda key: (key[1], key[0])))

    def report(self):
        """This module's neighbour status: whom it reads, whom it routes around, and (realtime)
        its loop clock and the age of its information, p50 and p99 in ms."""
        dead = sorted(self.hood.dead)
        values = [('topology', Topology.NEIGHBOUR.value), ('reading', self.reading_text()),
                  ('routed_around', ','.join(f'module_{j}' for j in dead)),
                  ('route_arounds', str(self.hood.route_arounds))]
        if self.realtime:
            period = self.loop.period()
            values += [('state_period_ms', '' if period is None else f'{period / ns(1e-3):.3f}'),
                       ('view_delay_periods', str(self.loop.delay())),
                       ('gain_in_use', f'{self.loop.gain(self.gain):.6g}')]
        if self.ages:
            (goal_p50, effector_p50), (goal_p99, effector_p99) = (
                self.ages.percentiles([50, 99]) / ns(1e-3))
            values += [('goal_age_p50_ms', f'{goal_p50:.3f}'),
                       ('goal_age_p99_ms', f'{goal_p99:.3f}'),
                       ('effector_age_p50_ms', f'{effector_p50:.3f}'),
                       ('effector_age_p99_ms', f'{effector_p99:.3f}')]
            values.append(('age_samples', str(len(self.ages))))
        if self.alignment_ages:
            (p50,), (p99,) = self.alignment_ages.percentiles([50, 99]) / ns(1e-3)
            values += [('alignment_age_p50_ms', f'{p50:.3f}'),
                       ('alignment_age_p99_ms', f'{p99:.3f}')]
        message = (f'routing around {", ".join(f"module_{j}" for j in dead)}' if dead
                   else 'neighbours heard')
        return Report(Health.WARN if dead else Health.OK, message, tuple(values))


def module_protocol(chain, index, *, topology, **options):
    """The ``ModuleProtocol`` of ``topology`` (a ``Topology`` or its name): a ``GlobalModule``
    or a ``NeighbourModule`` (``options`` as ``ModuleProtocol`` takes them)."""
    kind = NeighbourModule if Topology(topology) is Topology.NEIGHBOUR else GlobalModule
    return kind(chain, index, **options)
