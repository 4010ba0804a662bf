"""The physics node's rules around its watchdog (``Lockstep`` or ``Realtime``).

``Physics`` is fed what the node receives (a module's command or a malformed one, a goal, a
module's lifecycle, the graph, parameter changes, its timer's ticks) and returns the decisions
to carry out, in order: the watchdog's, each brake, release or late hold followed by what the
node must show for it (``Held``, ``BrakedNow``) and its ``Log`` line, and its own. It clamps
commands to ``max_speed``, says each repeating thing once (a bad or clamped command, a refused
answer, a late hold, a command topic for a joint the chain does not have), counts steps, brakes,
late holds and refused answers, keeps the goal (refusing one no module can close,
``core.reach.goal_refusal``, or inside an obstacle) and the obstacles (a new set is checked
against the goal and the angles now: ``parameter_context``), says each contact of a link with
an obstacle once per link and obstacle, decides when state 0 may go out
(``startup_endpoints``), and writes every log line, the physics' report and its answer to a
goal. Times are integer ns (``protocol.clock``).
"""

import enum
import math
import re
from dataclasses import dataclass

import numpy as np

from ..core.obstacles import check_obstacles, obstacle_refusal, obstacles_of
from ..core.reach import goal_refusal, point_text
from ..core.secondary import secondary_acts
from ..interface.arm import MUST_AGREE, arm_text, arm_values, contradictions
from ..interface.params import ConfigError, Mode, goal_vector, limits
from .clock import ns, seconds
from .lifecycle import Lifecycle
from .pacer import Paced
from .report import Health, Log, Report, Severity
from .watchdog import (
    BRAKED,
    JOINING,
    LATE,
    Advance,
    Brake,
    Drive,
    Late,
    Lockstep,
    Publish,
    Realtime,
    Refused,
    Release,
    Stalled,
)

COMMAND_TOPIC = re.compile(r'/module_(\d+)/command$')


@dataclass(frozen=True)
class Held:
    """Hold the joints of exactly the modules ``modules`` ((n,) bool) from now."""

    modules: tuple


@dataclass(frozen=True)
class BrakedNow:
    """The modules counted as dead changed: now ``modules`` ((n,) bool)."""

    modules: tuple


@dataclass(frozen=True)
class GoalRefused:
    """The goal ``goal`` (as the message gave it) is not taken, for ``reason``; the current one
    is kept. ``answer``: the status that says so (``mdc/goal``)."""

    reason: str
    goal: tuple
    answer: Report = None


@dataclass(frozen=True)
class GoalTaken:
    """A new goal, the chain's point; ``answer``: the status that says so (``mdc/goal``)."""

    goal: np.ndarray
    answer: Report = None


@dataclass(frozen=True)
class Derived:
    """What the node must derive again after a parameter change: the URDF it publishes (its
    speed limit), its tick period (realtime: the watchdog's), the states per marker message,
    the obstacles (its world's bodies, ``/mdc/obstacles``, the markers: ``Physics.obstacles``)."""

    description: bool
    period: bool
    markers: bool
    obstacles: bool = False


class CommandFault(enum.Enum):
    """Why a module's command cannot be used (each kind is said once per module)."""

    SHAPE = 'shape'  # not its joints' names with one velocity each
    NON_FINITE = 'non-finite'


def command_values(names, velocities, joints):
    """The commands (rad/s) of a module's command message with ``names`` and ``velocities``
    for its ``joints`` (its names, in order: one joint, or the spatial arm's yaw and pitch):
    ``(values, None, None)``, or ``(None, CommandFault, reason)`` when they cannot be used."""
    if list(names) != list(joints) or len(velocities) != len(joints):
        what = f'one joint {joints[0]!r} with one velocity' if len(joints) == 1 else (
            f'the joints {list(joints)} with {len(joints)} velocities')
        return None, CommandFault.SHAPE, (f'expected {what}, got names {list(names)} and '
                                          f'{len(velocities)} velocities')
    values = [float(v) for v in velocities]
    if not all(map(math.isfinite, values)):
        shown = values[0] if len(values) == 1 else values
        return None, CommandFault.NON_FINITE, f'non-finite command {shown}'
    return values, None, None


def goal_answer(goal, kept, refused=None):
    """The keeper's answer to a goal (``mdc/goal``): OK taken, or WARN refused with the reason
    and the goal ``kept``; ``x``, ``y`` (``z``) are the goal as sent, exact (``repr``), so that
    its sender (``mdc-goal``) knows the answer is to its goal."""
    shown, kept = point_text(goal), point_text(kept)
    values = [(axis, repr(float(v))) for axis, v in zip('xyz'[:len(goal)], goal, strict=True)]
    if refused is None:
        return Report(Health.OK, f'goal {shown} taken', (*values, ('answer', 'taken')))
    return Report(Health.WARN, f'goal refused: {refused}; keeping goal {kept}',
                  (*values, ('answer', 'refused'), ('reason', refused), ('kept', kept)))


def startup_endpoints(n, readers, commanders, matched, wait_for, neighbour):
    """``(ready, present)`` before state 0: every endpoint state 0 needs is matched; per module
    (``present``), its own: its command has a writer (``commanders[i]``: the command topic's
    publisher count) and ``/joint_states`` a reader for it (``readers``: the reading nodes'
    names), its own or, in the neighbour topology with a container named in ``wait_for`` (a
    comma-separated list of node names), its container's. The state writer's ``matched`` readers
    count too: the graph can name a reader before the writer has matched it (seen across two
    hosts), and state 0 would be lost to it."""
    others = [name.strip() for name in wait_for.split(',') if name.strip()]
    handed = neighbour and any(name.startswith('container') for name in others)
    present = [(handed or f'module_{i + 1}' in readers) and commanders[i] > 0 for i in range(n)]
    wanted = len(others) + (0 if handed else n)
    ready = matched >= wanted and all(present) and all(name in readers for name in others)
    return ready, present


class Physics:
    """The physics' rules around ``watchdog`` (a ``Lockstep`` or a ``Realtime``).

    Parameters
    ----------
    watchdog : Lockstep or Realtime
        The barrier or watchdog of the mode; ``watchdog.timeout`` is ``command_timeout``.
    max_speed : float
        rad/s a command is clamped to.
    chain : Chain or SpatialChain
        The arm: a goal no module can close on it (``core.reach.goal_refusal``) is refused.
    goal : array_like
        The goal at start (checked by the parameter checks, ``interface.params.check``).
    tol : float
        The goal tolerance, chain unit: a goal this close to the reach of the live joints is
        taken.
    joints : sequence of sequences of str, optional
        Each module's joint names, for the log lines (default ``joint_<i>``).
    now : int
        The monotonic time of its creation, ns (the log line of state 0 says how long after).
    arm : dict, optional
        The arm's values of ``interface.arm.MUST_AGREE``: a module whose status says other
        values has its answers refused (``on_lifecycle``). None: every module is taken as it is.
    obstacles : array_like, shape (K, 3), optional
        The obstacles at start (checked by the parameter checks), circles (x, y, r), chain
        unit: a goal inside one is refused. Default none.
    followed : bool
        The modules keep clear of obstacles (``core.secondary.secondary_acts`` of the start's
        k_null, joint limits and obstacles): a set taken at run time when they do not is said
        (they read no ``/mdc/obstacles``).
    """

    def __init__(self, watchdog, max_speed, chain, goal, tol=0.0, joints=None, now=0, arm=None,
                 obstacles=None, followed=True):
        self.followed = followed
        self.watchdog, self.max_speed, self.chain, self.tol = watchdog, max_speed, chain, tol
        self.goal = np.asarray(goal, dtype=float)
        self.obstacles = check_obstacles(np.reshape(np.asarray(
            [] if obstacles is None else obstacles, dtype=float), (-1, 3)))
        self.lockstep = isinstance(watchdog, Lockstep)
        self.joints = [', '.join(names) for names in joints] if joints is not None else [
            f'joint_{i + 1}' for i in range(watchdog.n)]
        self.created = now
        self.step = 0  # the steps decided (``Advance``, ``Drive``)
        self.brakes = self.lates = self.refused = self.limit_holds = 0
        self.dof = len(joints[0]) if joints is not None else 1
        self.joint_names = ([name for names in joints for name in names] if joints is not None
                            else [f'joint_{i + 1}' for i in range(watchdog.n)])
        self.said = set()
        self.arm = arm
        self.misfits = {}  # module (0-based) -> why its answers are refused: its arm differs
        self.held, self.braked = self._modules(watchdog.held()), self._modules(watchdog.braked())

    @property
    def starting(self):
        """Lockstep before state 0: ``tick`` wants to know which endpoints are matched
        (``startup_endpoints``)."""
        return self.lockstep and self.watchdog.started_at is None

    # events ---------------------------------------------------------------------------------
    def on_command(self, i, values, stamp, now, age=None):
        """Module ``i`` (0-based) commanded ``values`` (rad/s, one per joint) answering the
        state stamped ``stamp``; ``age`` (realtime) is how old that state is now."""
        if i in self.misfits:  # said when its status came (``on_lifecycle``)
            self.refused += 1
            return []
        decisions = []
        if max(map(abs, values)) > self.max_speed:
            if self._first(('clamp', i)):
                shown = (f'{values[0]:.4g}' if len(values) == 1
                         else f'{[f"{v:.4g}" for v in values]}')
                decisions.append(Log(Severity.WARN, f'module_{i + 1} command {shown} rad/s '
                                                    f'clamped to +-{self.max_speed:g}'))
            values = [min(max(v, -self.max_speed), self.max_speed) for v in values]
        return decisions + self._follow(self.watchdog.on_answer(i, stamp, values, now, age))

    def on_state_reader(self):
        """A reader of the joint states matched. In lockstep, after state 0, while the state out
        waits for an answer: that state again. A module or container that (re)starts reads
        ``/joint_states`` (volatile) and would otherwise wait for a state that waits for it,
        until its joint is braked."""
        if self.lockstep and self.watchdog.awaits_answer():
            return [Publish(again=True)]
        return []

    def on_leave(self, i, reason, key):
        """Module ``i`` (0-based) left the loop, for ``reason`` (its lifecycle took it out),
        when the newest state out was stamped ``key``: its joint is held now, not counted as a
        brake."""
        return self._follow(self.watchdog.on_leave(i, reason, key))

    def on_lifecycle(self, module, state, key, arm=None):
        """Module ``module`` (1-based) says it entered lifecycle ``state`` (``Lifecycle``, as
        ``protocol.lifecycle.lifecycle_of`` read it), configured for the arm ``arm`` (its text,
        ``interface.arm.arm_text``, or None), when the newest state out was stamped ``key``: out
        of the loop unless it is active (an answer brings it back). A module configured for
        another arm than this one is out too, and none of its answers is applied until it says
        this arm (said once per module and arm)."""
        if not 1 <= module <= self.watchdog.n:
            return []
        i, decisions = module - 1, []
        misfit = self._misfit(arm)
        if misfit is not None:
            first = self.misfits.get(i) != misfit
            self.misfits[i] = misfit
            decisions = self.on_leave(i, f'module_{module} does not fit this arm', key)
            if first:
                decisions.append(Log(Severity.ERROR, (
                    f'module_{module} refused: it is configured for another arm, {misfit}; none '
                    "of its answers is applied until it runs with the arm's configuration "
                    '(/mdc/arm)')))
            return decisions
        if arm is not None and self.misfits.pop(i, None) is not None:
            decisions.append(Log(Severity.INFO, f'module_{module} now fits this arm: its '
                                                'answers are applied again'))
        if state == Lifecycle.ACTIVE:
            return decisions
        return decisions + self.on_leave(i, f'module_{module} is {state} (lifecycle)', key)

    def _misfit(self, arm):
        """What in a module's said ``arm`` contradicts this arm's, as text, or None."""
        if arm is None or self.arm is None:
            return None
        try:
            differ = contradictions(arm_values(arm), self.arm)
        except ConfigError as error:
            return f'its arm cannot be read: {error}'
        return '; '.join(differ) or None

    def on_limited(self, joints):
        """The world clamped the commands of ``joints`` (0-based) at their joint limits this
        step: each said once (a module that saturates its own command is never clamped in
        lockstep; in realtime a step may last longer than the period it was made for)."""
        decisions = []
        for j in joints:
            self.limit_holds += 1
            if self._first(('limit', j)):
                decisions.append(Log(Severity.WARN, (
                    f'{self.joint_names[j]} held at its joint limit at state {self.step}: the '
                    f'command of module_{j // self.dof + 1} would drive it past; clamped (said '
                    'once)')))
        return decisions

    def on_contacts(self, onsets):
        """The links and obstacles (``(link, obstacle)``, 0-based) that began to touch in the
        step just taken: each link and circle said once (a new set's obstacle 1 is another
        one)."""
        decisions = []
        for link, k in onsets:
            circle = tuple(self.obstacles[k].tolist()) if k < len(self.obstacles) else ()
            if self._first(('contact', link, circle)):
                shown = point_text(circle)
                decisions.append(Log(Severity.WARN, (
                    f'link_{link // self.dof + 1} touches obstacle {k + 1} {shown} at state '
                    f'{self.step} (said once for this link and obstacle; every contact is '
                    'counted)')))
        return decisions

    def on_bad_command(self, i, kind, reason):
        """Module ``i`` sent a command that cannot be used (a ``CommandFault``), for ``reason``;
        said once per kind."""
        if not self._first(('bad', i, kind)):
            return []
        return [Log(Severity.ERROR, f'module_{i + 1} command refused: {reason}')]

    def tick(self, now, ready=False, present=None):
        """The timer's tick; ``ready`` and ``present`` while ``starting``
        (``startup_endpoints``)."""
        return self._follow(self.watchdog.tick(now, ready, present), now)

    def published(self, key, now):
        """The node published the state stamped ``key`` (either mode: realtime learns from it
        which answers were sent before a brake)."""
        self.watchdog.published(key, now)

    def on_goal(self, goal, theta=None, reason=None):
        """A goal message's point ``goal`` (the chain's coordinates, as sent: maybe not finite),
        with the angles ``theta`` (rad) now and, when the message itself cannot be used (its
        frame, ``protocol.goal.frame_refusal``), why. The keeper decides with what it knows: a
        goal no module can close with the joints braked now (``core.reach.goal_refusal``) is
        refused and the current one kept; the current goal again says nothing (it may have
        become unreachable since: the monitor's to report). Without ``theta``, only the whole
        arm's rule."""
        sent = tuple(float(v) for v in goal)
        if reason is None and np.array_equal(sent, self.goal):
            return []
        if reason is None:
            braked = [i for i, b in enumerate(self.braked) if b] if theta is not None else ()
            reason = goal_refusal(self.chain, sent, theta, braked, self.tol)
        if reason is None and len(self.obstacles):
            reason = obstacle_refusal(self.chain, self.obstacles, goal=sent, tol=self.tol)
        if reason is not None:
            kept = point_text(self.goal)
            return [GoalRefused(reason, sent, goal_answer(sent, self.goal, reason)),
                    Log(Severity.ERROR, f'goal refused: {reason}; keeping goal {kept}')]
        self.goal = np.array(sent)
        return [GoalTaken(self.goal.copy(), goal_answer(sent, self.goal)),
                Log(Severity.INFO, f'new goal {point_text(self.goal)}')]

    def on_graph(self, readers, commanders, matched, wait_for, neighbour):
        """The graph before state 0 (``starting``): ``(ready, present)`` for ``tick``, by
        ``startup_endpoints``."""
        return startup_endpoints(self.watchdog.n, readers, commanders, matched, wait_for,
                                 neighbour)

    def on_topics(self, topics, namespace):
        """The topic names in the graph: command topics in ``namespace`` for joints past n."""
        prefix = namespace.rstrip('/') + '/'
        decisions = []
        for topic in topics:
            match = COMMAND_TOPIC.search(topic)
            if (match and topic.startswith(prefix) and not 1 <= int(match[1]) <= self.watchdog.n
                    and self._first(('rogue', topic))):
                decisions.append(Log(Severity.ERROR, (
                    f'command topic {topic} is for joint_{match[1]}, which this chain does not '
                    f'have (joint_1..joint_{self.watchdog.n}): ignored')))
        return decisions

    # parameters -------------------------------------------------------------------------------
    def refuse(self, name):
        """Why parameter ``name`` cannot be set in this mode, or None."""
        if name == 'state_rate' and self.lockstep:
            return ('only a realtime physics has a state rate (lockstep steps when every module '
                    'answered)')
        if name == 'join_timeout' and not self.lockstep:
            return 'only the lockstep barrier waits for a joining module'
        return None

    def parameter_context(self, theta):
        """What a parameter change is checked with besides the parameters
        (``interface.params.check``, as at start-up): the goal now and the angles ``theta``
        (rad) now in place of the start's ``goal`` and ``initial``, so that a new set of
        obstacles is refused when it covers the goal or touches the arm as it is; and no
        obstacles unless a new set is the change (the current ones were checked when taken)."""
        return {'goal': self.goal.tolist(), 'initial': [float(v) for v in theta],
                'obstacles': []}

    def on_parameters(self, changed, c):
        """``changed`` parameters (names) now have the values of ``c`` (the checked
        parameters, seconds and Hz as set): each applied where it acts, converted once here;
        returns what the node must derive again (``Derived``)."""
        changed = set(changed)
        if 'max_joint_speed' in changed:
            self.max_speed = c.max_joint_speed
        if {'command_timeout', 'join_timeout'} & changed:
            self.watchdog.timeout = ns(c.command_timeout)
            if self.lockstep:
                self.watchdog.join_timeout = ns(c.join_timeout)
        period = bool({'state_rate', 'min_state_rate'} & changed) and not self.lockstep
        if period:
            self.watchdog.retarget(c.state_rate, c.min_state_rate)
        said = []
        if 'obstacles' in changed:
            self.obstacles = obstacles_of(c.obstacles)
            if not self.followed and len(self.obstacles):
                said.append(Log(Severity.WARN, (
                    'obstacles taken, but the modules started without joint limits and '
                    'obstacles (or with k_null 0): they read no /mdc/obstacles and do not steer '
                    'clear of these; restart the run with obstacles to have them do so '
                    '(contacts are counted all the same)')))
        return [*said, Derived('max_joint_speed' in changed, period,
                               bool({'state_rate', 'marker_rate'} & changed),
                               'obstacles' in changed)]

    # queries --------------------------------------------------------------------------------
    def report(self, contacts=None):
        """The physics' ``Report``: realtime says how the state rate holds against the target,
        the share answered and the modules late, braked or joining, and warns ``overloaded``
        while the rate is below the target or a module is late. With ``contacts`` (the world's
        ``sim.world.Contacts``) it says them: ``contacts`` (the count), ``first_contact``
        (``link 3, obstacle 1 at t=0.760 s``, or empty), ``min_clearance_mm`` (chain unit;
        ``none`` while no obstacle was there)."""
        values = {'mode': 'lockstep' if self.lockstep else 'realtime', 'steps': self.step,
                  'brakes': self.brakes, 'refused_answers': self.refused,
                  'limit_holds': self.limit_holds}
        if contacts is not None:
            clearance = contacts.min_clearance
            values.update(contacts=contacts.count, first_contact=self._first_contact(contacts),
                          min_clearance_mm=f'{clearance:.3f}' if math.isfinite(clearance)
                          else 'none')
        if self.lockstep:
            return Report(Health.OK, 'running', tuple(values.items()))
        watchdog, pacer = self.watchdog, self.watchdog.pacer
        rate = target = 1.0 / seconds(watchdog.period)
        answered = 1.0
        if pacer is not None:
            rate, target, answered = pacer.rate, pacer.target, pacer.answered
        names = {kind: ','.join(f'module_{i + 1}' for i, s in enumerate(watchdog.status)
                                if s == kind) for kind in (LATE, BRAKED, JOINING)}
        values.update(state_rate_hz=f'{rate:.2f}', target_rate_hz=f'{target:g}',
                      answered=f'{answered:.3f}', late=names[LATE], braked=names[BRAKED],
                      joining=names[JOINING], lates=self.lates)
        level, message = Health.OK, 'running'
        if rate < target or names[LATE]:
            level = Health.WARN
            message = (f'overloaded: states at {rate:.1f} Hz of {target:g}, the modules answer '
                       f'{100 * answered:.0f} %' + (f', late: {names[LATE]}' if names[LATE]
                                                    else ''))
        return Report(level, message, tuple(values.items()))

    def summary(self, elapsed, states, max_gap, contacts=None):
        """The run's last line: ``elapsed`` ns since state 0, ``states`` published, and
        (lockstep) the engine's largest gap to eq. 1, rad; with ``contacts`` (the world's
        ``sim.world.Contacts``) the obstacles' (``contact_text``)."""
        wall = max(seconds(elapsed), 1e-9)
        gap = f', engine gap to eq. 1 pinned: max {max_gap:.3g} rad' if self.lockstep else ''
        touched = '' if contacts is None else contact_text(
            contacts.count, self._first_contact(contacts), contacts.min_clearance)
        return (f'{self.step} steps in {wall:.2f} s wall ({states / wall:.1f} Hz){gap}; brakes '
                f'{self.brakes}, late holds {self.lates}, refused answers {self.refused}'
                + (f', limit holds {self.limit_holds}' if self.limit_holds else '')
                + (f'; {touched}' if touched else ''))

    # internals ------------------------------------------------------------------------------
    def _first_contact(self, contacts):
        """The first contact of ``contacts`` as a person reads it, or ''."""
        if contacts.first is None:
            return ''
        link, k, t = contacts.first
        return f'link {link // self.dof + 1}, obstacle {k + 1} at t={t:.3f} s'

    def _first(self, key):
        """True the first time ``key`` is said."""
        first = key not in self.said
        self.said.add(key)
        return first

    def _follow(self, decisions, now=None):
        """Count the watchdog's decisions and the steps, keep what is said once to its first
        time, drop stalls within ``command_timeout``, show each change of the held joints, and
        say what each means."""
        out = []
        for decision in decisions:
            said = None
            match decision:
                case Brake(index=i, reason=reason, fault=False):
                    said = Log(Severity.INFO, f'{self.joints[i]} held at state {self.step}: '
                                              f'{reason}')
                case Brake(index=i, reason=reason):
                    self.brakes += 1
                    said = Log(Severity.WARN, f'{self.joints[i]} braked at state {self.step}: '
                                              f'{reason}')
                case Release(index=i):
                    said = Log(Severity.INFO, f'{self.joints[i]} released at state '
                                              f'{self.step}: module_{i + 1} answers')
                case Late(index=i, reason=reason):
                    self.lates += 1
                    if not self._first(('late', i)):
                        continue
                    said = Log(Severity.WARN, f'{self.joints[i]} held at state {self.step} '
                                              f'(said once): {reason}; not braked, it is alive')
                case Refused(index=i, reason=reason):
                    self.refused += 1
                    if not self._first(('refused', i)):
                        continue
                    said = Log(Severity.WARN, f'module_{i + 1} answer refused (said once): '
                                              f'{reason}')
                case Stalled(gap=gap) if gap <= self.watchdog.timeout:
                    continue  # too short to delay a detection or brake a live module
                case Paced(rate=rate, answered=answered, states=states, announce=True):
                    said = Log(Severity.INFO, (
                        f'states at {rate:.1f} Hz (state_rate {self.watchdog.pacer.target:g}): '
                        f'the modules answered {100 * answered:.0f} % of the last {states} '
                        'states'))
                case Advance() | Drive():
                    self.step += 1
                case Publish(again=False, unmatched=unmatched) if now is not None:
                    if unmatched:
                        out.append(Log(Severity.WARN, 'startup_timeout: state 0 without every '
                                                      'endpoint matched'))
                    said = Log(Severity.INFO, f'state 0 after {seconds(now - self.created):.2f} s')
            out.append(decision)
            if said is not None:
                out.append(said)
            if isinstance(decision, Brake | Release | Late):
                out += self._shown()
        return out

    def _shown(self):
        out = []
        held, braked = self._modules(self.watchdog.held()), self._modules(self.watchdog.braked())
        if held != self.held:
            self.held = held
            out.append(Held(held))
        if braked != self.braked:
            self.braked = braked
            out.append(BrakedNow(braked))
        return out

    @staticmethod
    def _modules(flags):
        return tuple(bool(f) for f in flags)


def contact_text(count, first, min_clearance):
    """What a run's contacts were, as its summary says them (the physics' last line and the
    launcher's): ``touched an obstacle 2 times (first: link 3, obstacle 1 at t=0.760 s), min
    clearance -22.2 mm``, ``no contact with an obstacle, min clearance 12.5 mm``, or '' when no
    obstacle was there (``min_clearance`` not finite). ``first``: the first contact as the
    report says it (``first_contact``)."""
    if not math.isfinite(min_clearance):
        return ''
    clearance = f'min clearance {min_clearance:.3g} mm'
    if not count:
        return f'no contact with an obstacle, {clearance}'
    times = 'once' if count == 1 else f'{count} times'
    return f'touched an obstacle {times} (first: {first}), {clearance}'



def physics_of(c, chain, joints, now, tick_period):
    """The physics' rules for the checked parameters ``c`` (``interface.params.check``, seconds
    and Hz as set; converted to ns here, once): a ``Physics`` over the ``Lockstep`` barrier
    (ticked every ``tick_period`` ns) or the ``Realtime`` watchdog, by ``c.mode``. ``joints``:
    each module's joint names; ``now``: the monotonic time, ns."""
    dof = len(joints[0])
    if c.mode is Mode.LOCKSTEP:
        def label(key):  # a lockstep stamp as a log reads it: 'state 105 (1.05 s)'
            return f'state {round(seconds(key) / c.dt)} ({seconds(key):.9g} s)'

        watchdog = Lockstep(len(joints), ns(c.command_timeout), ns(c.join_timeout),
                            ns(c.startup_timeout), tick_period, now, label, dof)
    else:
        watchdog = Realtime(len(joints), ns(c.command_timeout), ns(1.0 / c.state_rate), dof,
                            min_rate=c.min_state_rate, now=now)
    return Physics(watchdog, c.max_joint_speed, chain, goal_vector(c), c.goal_tolerance, joints,
                   now, arm_values(arm_text(c, MUST_AGREE)), obstacles_of(c.obstacles),
                   secondary_acts(c.k_null, dof, limits(c), c.obstacles))


def markers_every(c):
    """States per marker message for the checked parameters ``c`` (``marker_rate`` is in Hz of
    sim time: a lockstep state is ``dt`` of it, a realtime one ``1 / state_rate``)."""
    return max(1, round(1.0 / (c.marker_rate * c.dt) if c.mode is Mode.LOCKSTEP
                        else c.state_rate / c.marker_rate))


def stall_text(gap, on_cpu=None, waiting=None):
    """A log line for a stall of ``gap`` ns with the thread's scheduler account over it (ns on a
    CPU and waiting for one; None where the kernel keeps none): an overloaded machine (it waited
    for a CPU) or a blocked or stopped physics."""
    if on_cpu is None or waiting is None:
        why, shown = 'not running', ('nan', 'nan', 'nan')
    else:
        blocked = gap - on_cpu - waiting
        why = 'the machine is overloaded' if waiting >= blocked else 'blocked or stopped'
        shown = tuple(f'{seconds(t):.3f}' for t in (on_cpu, waiting, blocked))
    return (f'physics stalled {seconds(gap):.3f} s (on a CPU {shown[0]} s, waiting for one '
            f'{shown[1]} s, blocked or asleep {shown[2]} s): {why}; no module was judged '
            'meanwhile, and each has command_timeout from now to answer')
