"""The physics node's rules around its watchdog (``Lockstep`` or ``Realtime``).

``Physics`` is fed what the node receives (a module's command or a malformed one, a goal, the
command topics in the graph, its timer's ticks) and returns the decisions to carry out, in
order: the watchdog's, each brake, release or late hold followed by what the node must show
for it (``Held``, ``BrakedNow``), and its own. It clamps commands to ``max_speed``, says each
repeating thing once (a bad or clamped command, a refused answer, a late hold, a command topic
for a joint the chain does not have), counts brakes, late holds and refused answers, keeps the
goal (refusing one no module can close, ``core.reach.goal_refusal``), and writes the physics'
report. Times are integer ns (``protocol.clock``).
"""

import re
from dataclasses import dataclass

import numpy as np

from ..core.reach import goal_refusal
from .clock import seconds
from .report import Health, Report
from .watchdog import (
    BRAKED,
    JOINING,
    LATE,
    Brake,
    Late,
    Lockstep,
    Publish,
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
class Clamped:
    """Module ``index``'s command ``values`` (rad/s) was clamped to +-``limit`` (said once)."""

    index: int
    values: tuple
    limit: float


@dataclass(frozen=True)
class BadCommand:
    """Module ``index`` sent a command that cannot be used (said once per kind)."""

    index: int
    reason: str


@dataclass(frozen=True)
class GoalRefused:
    """The goal ``goal`` (as the message gave it) is not taken, for ``reason``; the current one
    is kept."""

    reason: str
    goal: tuple


@dataclass(frozen=True)
class GoalTaken:
    """A new goal, the chain's point."""

    goal: np.ndarray


@dataclass(frozen=True)
class UnknownTopic:
    """A command topic for ``joint_<joint>``, which the chain does not have (said once)."""

    topic: str
    joint: int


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
    """

    def __init__(self, watchdog, max_speed, chain, goal, tol=0.0):
        self.watchdog, self.max_speed, self.chain, self.tol = watchdog, max_speed, chain, tol
        self.goal = np.asarray(goal, dtype=float)
        self.lockstep = isinstance(watchdog, Lockstep)
        self.brakes = self.lates = self.refused = 0
        self.said = set()
        self.held, self.braked = self._modules(watchdog.held()), self._modules(watchdog.braked())

    @property
    def starting(self):
        """Lockstep before state 0: ``tick`` wants to know which endpoints are matched."""
        return self.lockstep and self.watchdog.started_at is None

    # events ---------------------------------------------------------------------------------
    def on_command(self, i, values, stamp, now, age=None):
        """Module ``i`` (0-based) commanded ``values`` (rad/s, one per joint) answering the
        state stamped ``stamp``; ``age`` (realtime) is how old that state is now."""
        decisions = []
        if max(map(abs, values)) > self.max_speed:
            if self._first(('clamp', i)):
                decisions.append(Clamped(i, tuple(values), self.max_speed))
            values = [min(max(v, -self.max_speed), self.max_speed) for v in values]
        if self.lockstep:
            answer = self.watchdog.on_answer(i, stamp, values, now)
        else:
            answer = self.watchdog.on_answer(i, stamp, values, now, age)
        return decisions + self._follow(answer)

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
        if self.lockstep:
            decisions = self.watchdog.on_leave(i, reason)
        else:
            decisions = self.watchdog.on_leave(i, reason, key)
        return self._follow(decisions)

    def on_bad_command(self, i, reason):
        """Module ``i`` sent a command that cannot be used, for ``reason``."""
        kind = reason.split()[0]  # 'expected ...' (names, length), 'non-finite ...'
        return [BadCommand(i, reason)] if self._first(('bad', i, kind)) else []

    def tick(self, now, ready=False, present=None):
        """The timer's tick; ``ready`` and ``present`` while ``starting`` (see
        ``Lockstep.tick``)."""
        if self.lockstep:
            return self._follow(self.watchdog.tick(now, ready, present))
        return self._follow(self.watchdog.tick(now))

    def published(self, key, now):
        """The node published the state stamped ``key`` (either mode: realtime learns from it
        which answers were sent before a brake)."""
        self.watchdog.published(key, now)

    def on_goal(self, goal, theta=None, reason=None):
        """A goal message's point ``goal`` (the chain's coordinates, as sent: maybe not finite),
        with the angles ``theta`` (rad) now and, when the message itself cannot be used (its
        frame), why. The keeper decides with what it knows: a goal no module can close with the
        joints braked now (``core.reach.goal_refusal``) is refused and the current one kept;
        the current goal again says nothing (it may have become unreachable since: the
        monitor's to report). Without ``theta``, only the whole arm's rule."""
        sent = tuple(float(v) for v in goal)
        if reason is None and np.array_equal(sent, self.goal):
            return []
        if reason is None:
            braked = [i for i, b in enumerate(self.braked) if b] if theta is not None else ()
            reason = goal_refusal(self.chain, sent, theta, braked, self.tol)
        if reason is not None:
            return [GoalRefused(reason, sent)]
        self.goal = np.array(sent)
        return [GoalTaken(self.goal.copy())]

    def on_topics(self, topics, namespace):
        """The topic names in the graph: command topics in ``namespace`` for joints past n."""
        prefix = namespace.rstrip('/') + '/'
        decisions = []
        for topic in topics:
            match = COMMAND_TOPIC.search(topic)
            if (match and topic.startswith(prefix) and not 1 <= int(match[1]) <= self.watchdog.n
                    and self._first(('rogue', topic))):
                decisions.append(UnknownTopic(topic, int(match[1])))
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

    def retime(self, command_timeout, join_timeout):
        """New timeouts, ns (``join_timeout``: lockstep only)."""
        self.watchdog.timeout = command_timeout
        if self.lockstep:
            self.watchdog.join_timeout = join_timeout

    # queries --------------------------------------------------------------------------------
    def report(self, steps):
        """The physics' ``Report`` after ``steps`` steps: realtime says how the state rate holds
        against the target, the share answered and the modules late, braked or joining, and
        warns ``overloaded`` while the rate is below the target or a module is late."""
        values = {'mode': 'lockstep' if self.lockstep else 'realtime', 'steps': steps,
                  'brakes': self.brakes, 'refused_answers': self.refused}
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

    # internals ------------------------------------------------------------------------------
    def _first(self, key):
        """True the first time ``key`` is said."""
        first = key not in self.said
        self.said.add(key)
        return first

    def _follow(self, decisions):
        """Count the watchdog's decisions, keep what is said once to its first time, drop
        stalls within ``command_timeout``, and show each change of the held joints."""
        out = []
        for decision in decisions:
            match decision:
                case Brake(fault=True):
                    self.brakes += 1
                case Late(index=i):
                    self.lates += 1
                    if not self._first(('late', i)):
                        continue
                case Refused(index=i):
                    self.refused += 1
                    if not self._first(('refused', i)):
                        continue
                case Stalled(gap=gap) if gap <= self.watchdog.timeout:
                    continue  # too short to delay a detection or brake a live module
            out.append(decision)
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
