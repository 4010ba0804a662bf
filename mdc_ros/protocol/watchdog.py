"""The physics side of the protocol: the lockstep barrier and the realtime watchdog.

Both are sans-I/O state machines: the physics node feeds them what happened (a module's stamped
answer, a tick of its timer, with the monotonic time ``now``) and carries out what they return
(brake or release a joint, step the world, publish a state). They own no timer, no thread and
no message; tests drive them with scripted event sequences and a fake clock.

Every module is in one of four states:

- ``JOINING``: not heard from since this physics started. It is not dead: a process takes
  1-4 s to start on a loaded 2-core machine, and a restarted physics is joined by its modules
  one by one. In lockstep the barrier waits for a joining module up to ``join_timeout`` (and
  sends the state again every ``command_timeout`` meanwhile, in case the first one was lost to
  a reader that was not matched yet); in realtime its joint is held until it answers.
- ``LIVE``: it answers; its commands drive its joint.
- ``LATE`` (realtime): it answers, but its answers are older than the silence limit (a
  loaded machine, a view that took long to cross the chain), or it repeats its last answer (a
  module blocked behind a dead neighbour it has not routed around yet says so): its joint is
  held, because a stale command never drives a joint, but it is alive, and so neither braked
  nor reported as a fault.
- ``BRAKED``: it was silent (no answer at all) for its silence limit (``join_timeout`` while
  joining): it counts as dead and its joint is held. An answer stamped with the current state
  (lockstep) or a fresh one (realtime) releases it.

Slow is not dead. The silence limit is ``command_timeout`` at the defaults, and it grows with
what the physics observes when the machine is loaded (see ``silence_limit``): lockstep's limit
follows the recent turnarounds of complete steps (``TURNAROUND_FACTOR`` times the longest of the
last ``TURNAROUNDS``), realtime's the state period (``SILENT_PERIODS`` periods; also the age
beyond which an answer is stale). A killed module is
braked within ``command_timeout`` of its last answer on an unloaded machine, and within that
adapted limit on a loaded one: later, never wrongly.

Backpressure (realtime, ``Pacer``): the state rate follows the answers the physics gets. When
the live modules answer fewer than ``KEEP_UP`` of the states sent (their keep-last-1 readers
skip what they cannot process) or answer late, the rate drops to what they answered; when they
answer (nearly) every state, it rises again by ``RATE_STEP`` of the target per window, up to
``state_rate``; it never falls below ``min_state_rate``. The world always advances by the wall
time that passed, so a slower state rate is a longer control period, not a slower world.

One answer per module per state: a command carries the stamp of the state it answers, and an
answer to an older state is never applied to a newer one (lockstep: only the current state's
answer counts; realtime: a command older than the last applied one, or older than
``command_timeout``, is refused).

A stall of the physics itself (a tick later than its period by more than ``STALL``) sent no
state, so no module is judged by it: each gets ``command_timeout`` from the physics' return.
"""

import collections
import math
from dataclasses import dataclass

import numpy as np

JOINING, LIVE, LATE, BRAKED = 'joining', 'live', 'late', 'braked'
STALL = 0.1
"""s: a tick this much later than its period means the physics itself was not running."""
TURNAROUNDS = 20
"""Lockstep: how many complete steps' turnarounds (state out -> last answer in) are kept."""
TURNAROUND_FACTOR = 5.0
"""Lockstep: a module is braked after this many times the longest recent turnaround (at least
``command_timeout``): on a loaded machine a step takes longer, and a slow module is not a dead
one. The modules' own silence limits adapt with a smaller factor
(``protocol.neighbour.SUSPECT_FACTOR``), so a dead neighbour is routed around before the
physics would brake the modules blocked behind it."""
SILENT_PERIODS = 5.0
"""Realtime: a module is braked after this many state periods of silence (at least
``command_timeout``): a paced-down state rate is answered less often."""
TICK_GAPS = 50
"""Realtime: how many gaps between the physics' own ticks are kept (``silence_limit``)."""
WARMUP_ANSWERS = 20
"""Realtime: a module heard fewer times than this since this physics started is still starting
(and so is the machine: the realtime physics ticks while the other processes start). Its
silence limit is at least ``WARMUP_TIMEOUTS`` command timeouts meanwhile. Of five 24-module
realtime launches, two braked 4 and 12 live modules 0.3-0.5 s into the run without this rule."""
WARMUP_TIMEOUTS = 4.0
PACE_WINDOW = 0.5
"""s over which the pacer counts states sent and answers applied (at least ``PACE_STATES``)."""
PACE_STATES = 5
KEEP_UP = 0.9
"""The share of states the live modules must answer for the rate to hold."""
RISE_AT = 0.97
"""The share at and above which the rate rises again."""
RATE_STEP = 0.05
"""Share of the target rate added per window while the modules keep up."""
SHED = 0.9
"""After a window the modules did not keep up with, the rate is this share of what they
answered."""
STARTUP_SETTLE = 0.3
"""s the lockstep barrier waits after every endpoint is matched before state 0."""


@dataclass(frozen=True)
class Brake:
    """Hold joint ``index`` (0-based): its module did not answer in time."""

    index: int
    reason: str


@dataclass(frozen=True)
class Late:
    """Hold joint ``index`` (0-based): its module is alive, but its answers are too old to
    drive the joint (not a brake: it is not dead)."""

    index: int
    reason: str


@dataclass(frozen=True)
class Paced:
    """Realtime backpressure: publish states at ``rate`` Hz from now; the live modules answered
    ``answered`` (0..1) of the ``states`` sent in the last window."""

    rate: float
    answered: float
    states: int


@dataclass(frozen=True)
class Release:
    """Joint ``index`` (0-based) is driven by its module again."""

    index: int


@dataclass(frozen=True)
class Advance:
    """Step the world by one period with ``commands`` (n * joints_per_module,) rad/s, module by
    module (0 on held modules' joints), then
    publish the next state and tell the barrier with ``published``."""

    commands: np.ndarray


@dataclass(frozen=True)
class Publish:
    """Publish the current state (state 0, or again: ``again``) and call ``published``."""

    again: bool = False


@dataclass(frozen=True)
class Stalled:
    """The physics did not run for ``gap`` s; nobody was judged by that time."""

    gap: float


@dataclass(frozen=True)
class Refused:
    """An answer that is not applied, and why (for a log line)."""

    index: int
    reason: str


class StallClock:
    """Tells a tick that came ``STALL`` s later than its period, and since when nobody may be
    judged (``resumed_at``)."""

    def __init__(self):
        self.last = None
        self.resumed_at = -math.inf

    def tick(self, now, period):
        """The gap since the previous tick when it is a stall, else None."""
        last, self.last = self.last, now
        gap = 0.0 if last is None else now - last
        if gap > period + STALL:
            self.resumed_at = now
            return gap
        return None


class Lockstep:
    """The lockstep barrier: state k goes out, every waited-for module answers it, the world
    steps (eq. 1 exactly), state k + 1 goes out.

    Parameters
    ----------
    n : int
        Modules.
    command_timeout : float
        s a live module may take to answer a state before its joint is braked.
    join_timeout : float
        s a joining module may take to answer its first state (from state 0, or the physics'
        return from a stall).
    startup_timeout : float
        s from creation after which state 0 goes out even if not every endpoint is matched;
        a module whose endpoints are not matched then starts braked.
    period : float
        s between two ``tick`` calls (to tell a stall).
    now : float
        The monotonic time of its creation (``startup_timeout`` counts from it).
    label : callable, optional
        How a state key reads in a reason (``str`` by default).
    """

    def __init__(self, n, command_timeout, join_timeout, startup_timeout, period, now,
                 label=str, joints_per_module=1):
        self.label = label
        self.n, self.timeout, self.join_timeout = n, command_timeout, join_timeout
        self.startup_timeout, self.period = startup_timeout, period
        self.created, self.ready_since, self.started_at = now, None, None
        self.status = [JOINING] * n
        self.returning = [False] * n  # braked, but heard from again: waited for once more
        self.answered = [None] * n  # key of the state each module last answered
        self.commands = np.zeros((n, joints_per_module))
        self.current = None  # key of the state out
        self.published_at = self.sent_at = None
        self.clock = StallClock()
        self.stale = 0  # answers to an older state, never applied
        self.turnarounds = collections.deque(maxlen=TURNAROUNDS)  # s, of complete steps
        self.was_steady = False  # the step before this one had only live modules
        self.braked_now = False  # a module was braked during the current step

    def silence_limit(self):
        """s a waited-for module may take to answer the current state before it is braked:
        ``command_timeout``, or ``TURNAROUND_FACTOR`` times the longest recent turnaround when
        the machine is that slow."""
        longest = max(self.turnarounds, default=0.0)
        return max(self.timeout, TURNAROUND_FACTOR * longest)

    # events -------------------------------------------------------------------------------
    def tick(self, now, ready=False, present=None):
        """The watchdog's tick. Before state 0, ``ready`` says every endpoint is matched and
        ``present`` (n,) bool which modules' endpoints are."""
        gap = self.clock.tick(now, self.period)
        if gap is not None:
            return [Stalled(gap)]
        if self.started_at is None:
            return self._startup(now, ready, present)
        decisions = []
        since = max(self.published_at, self.clock.resumed_at)
        limit = self.silence_limit()
        for i in self.waited_for():
            if self._has_answered(i):
                continue
            if self.status[i] == JOINING:
                if now - max(self.started_at, self.clock.resumed_at) > self.join_timeout:
                    decisions.append(self._brake(i, f'module_{i + 1} never answered within '
                                                 f'join_timeout {self.join_timeout:g} s'))
            elif now - since > limit:
                if self.status[i] == BRAKED:  # heard again (a stale answer), then silent: it
                    self.returning[i] = False  # stays braked, and no new brake is said
                    continue
                decisions.append(self._brake(i, f'module_{i + 1} did not answer '
                                             f'{self.label(self.current)} within '
                                             f'{self._limit_text(limit)}'))
        waited = self.waited_for()
        if waited and all(self._has_answered(i) for i in waited):
            decisions.append(self._advance(now))
        elif not waited and now - since > self.timeout:
            decisions.append(self._advance())  # nobody to wait for: the held arm steps
        elif (any(self.status[i] == JOINING for i in waited)
              and now - max(self.sent_at, self.clock.resumed_at) > self.timeout):
            self.sent_at = now
            decisions.append(Publish(again=True))
        return decisions

    def on_answer(self, i, key, command, now):
        """Module ``i`` (0-based) answered the state stamped ``key`` with ``command`` rad/s (one
        per joint of the module: a number, or a sequence of ``joints_per_module``)."""
        if self.started_at is None:
            return []
        if self.status[i] == BRAKED:
            self.returning[i] = True  # alive: the next state waits for it again
        if key != self.current:
            self.stale += 1
            return [Refused(i, f'answer to {self.label(key)}, the current one is '
                               f'{self.label(self.current)}')]
        self.answered[i], self.commands[i] = key, command
        decisions = []
        if self.status[i] == BRAKED:
            decisions.append(Release(i))
        self.status[i], self.returning[i] = LIVE, False
        waited = self.waited_for()
        if waited and all(self._has_answered(j) for j in waited):
            decisions.append(self._advance(now))
        return decisions

    def published(self, key, now):
        """The node published the state stamped ``key`` (state 0, the next one, or again)."""
        if key != self.current:
            self.current, self.published_at = key, now
        self.sent_at = now

    # queries --------------------------------------------------------------------------------
    def waited_for(self):
        """0-based modules the current state waits for: live, joining, and braked ones that
        were heard from again."""
        return [i for i in range(self.n) if self.status[i] != BRAKED or self.returning[i]]

    def braked(self):
        return np.array([s == BRAKED for s in self.status])

    # internals ------------------------------------------------------------------------------
    def _startup(self, now, ready, present):
        if ready:
            self.ready_since = now if self.ready_since is None else self.ready_since
        else:
            self.ready_since = None
        timed_out = now - self.created > self.startup_timeout
        settled = self.ready_since is not None and now - self.ready_since > STARTUP_SETTLE
        if not (timed_out or settled):
            return []
        self.started_at = now
        decisions = []
        if timed_out and not ready:
            for i in range(self.n):
                if present is not None and not present[i]:
                    decisions.append(self._brake(i, f'module_{i + 1} was not there at state 0 '
                                                 f'(startup_timeout {self.startup_timeout:g} s)'))
        return [*decisions, Publish()]

    def _has_answered(self, i):
        return self.answered[i] == self.current

    def _brake(self, i, reason):
        self.status[i], self.returning[i] = BRAKED, False
        self.braked_now = True  # this step waited for a brake: its turnaround is the limit
        return Brake(i, reason)

    def _limit_text(self, limit):
        if limit == self.timeout:
            return f'command_timeout {self.timeout:g} s'
        return (f'{limit:.3g} s ({TURNAROUND_FACTOR:g} x the longest recent turnaround; '
                f'command_timeout {self.timeout:g} s)')

    def _advance(self, now=None):
        """Step with the answers; ``now`` when every waited-for module answered: the step's
        turnaround is kept for ``silence_limit`` if every one of them was live and nobody was
        braked during it (a step that waited for a joining or returning module measures its
        start, and one that waited for a brake measures the limit: counted, each brake would
        have raised the next limit fivefold)."""
        steady = not self.braked_now and all(
            self.status[i] == LIVE and not self.returning[i] for i in range(self.n)
            if self.status[i] != BRAKED)
        if now is not None and self.published_at is not None and steady and self.was_steady:
            self.turnarounds.append(now - max(self.published_at, self.clock.resumed_at))
        self.was_steady, self.braked_now = steady, False
        return Advance(np.where(self.braked()[:, None], 0.0, self.commands).ravel())


class Pacer:
    """Realtime backpressure: the state rate follows the answers the live modules manage.

    Fed each state sent with the modules answering then (``on_state(answering)``: live or
    late; not joining, not braked) and each answer applied (``on_answer``); ``window(now)``
    closes a window of at least ``PACE_WINDOW`` s and ``PACE_STATES`` states and returns the
    new rate (a ``Paced``) when it changes, else None. ``answered`` is the median, over the
    modules offered at least ``PACE_STATES`` of the window's states, of the share each answered
    in time: a late answer is refused, so it counts as missed, and a module that joins or dies
    in the window is judged only on the states it was offered.
    The median, not the mean: a load slows every module, a module that just died (silent but
    not braked yet) or one descheduled alone does not slow the others.
    """

    def __init__(self, n, rate, min_rate, now=0.0):
        if not 0.0 < min_rate <= rate:
            raise ValueError(f'min_state_rate must be in (0, state_rate = {rate:g}] Hz, got '
                             f'{min_rate:g}')
        self.target, self.min_rate, self.rate = float(rate), float(min_rate), float(rate)
        self.answers = np.zeros(n, dtype=int)
        self.offered = np.zeros(n, dtype=int)
        self.states, self.opened = 0, now
        self.answered = 1.0  # of the last window

    def on_state(self, answering):
        self.states += 1
        self.offered += np.asarray(answering, dtype=bool)

    def on_answer(self, i):
        self.answers[i] += 1

    def window(self, now):
        if now - self.opened < PACE_WINDOW or self.states < PACE_STATES:
            return None
        judged = self.offered >= PACE_STATES
        states, answered = self.states, 1.0
        if judged.any():
            shares = np.minimum(self.answers[judged], self.offered[judged]) / self.offered[judged]
            answered = float(np.median(shares))
        self.answers[:], self.offered[:], self.states, self.opened = 0, 0, 0, now
        self.answered = answered
        rate = self.rate
        if answered < KEEP_UP:  # what they managed, a little below it
            rate = max(self.min_rate, SHED * answered * rate)
        elif answered >= RISE_AT:
            rate = min(self.target, rate + RATE_STEP * self.target)
        if rate == self.rate:
            return None
        self.rate = rate
        return Paced(rate, answered, states)

    def retarget(self, rate, min_rate):
        """``ros2 param set`` of state_rate or min_state_rate: new bounds; the rate starts again
        from the top."""
        self.target = self.rate = float(rate)
        self.min_rate = min(float(min_rate), self.target)


class Realtime:
    """The realtime watchdog: the world runs at its own rate, and a joint whose last command is
    older than ``command_timeout`` is held: braked when its module is silent (dead), ``LATE``
    when it answers with states too old to apply (alive, behind). Every joint starts held
    (``JOINING``) until its module's first fresh command. ``min_rate`` (Hz) turns on the
    backpressure (``Pacer``) down to that rate; None keeps ``1 / period``."""

    def __init__(self, n, command_timeout, period, joints_per_module=1, min_rate=None,
                 now=0.0):
        self.n, self.timeout, self.period = n, command_timeout, period
        self.status = [JOINING] * n
        self.commands = np.zeros((n, joints_per_module))
        self.command_time = [None] * n  # monotonic arrival of the last applied command
        self.command_stamp = [None] * n  # stamp (s) of the state it answered
        self.heard_time = [None] * n  # monotonic arrival of the last answer newer than any before
        self.heard_stamp = [None] * n  # and its stamp
        self.heard_count = [0] * n  # such answers since this physics started
        self.clock = StallClock()
        self.stale = 0
        self.pacer = None if min_rate is None else Pacer(n, 1.0 / period, min_rate, now)
        self.gaps = collections.deque(maxlen=TICK_GAPS)  # s between the last ticks

    def silence_limit(self):
        """s of silence after which a module counts as dead: ``command_timeout``, or
        ``SILENT_PERIODS`` state periods when the states come that far apart (the pacer slowed
        them, or the physics itself gets too little CPU to tick on time: the longest of the
        last ``TICK_GAPS`` gaps between its ticks, stalls excluded)."""
        return max(self.timeout, SILENT_PERIODS * max(self.period, max(self.gaps, default=0.0)))

    def on_answer(self, i, stamp, command, now, age):
        """Module ``i`` answered the state stamped ``stamp`` (s) with ``command``; ``age`` is
        how old that state is now, s (on the clock that stamped it)."""
        last, heard = self.command_stamp[i], self.heard_stamp[i]
        if heard is not None and stamp == heard:  # the same answer again: blocked, but alive
            self.heard_time[i] = now
            return []
        if last is not None and stamp <= last:
            self.stale += 1
            return [Refused(i, f'answer to a state stamped {stamp:.9g} s, not newer than the '
                               f'last applied one ({last:.9g} s)')]
        if heard is None or stamp > heard:  # progress: a sign of life, even when too old to use
            self.heard_time[i], self.heard_stamp[i] = now, stamp
            self.heard_count[i] += 1
        limit = self.silence_limit()
        if age > limit:
            self.stale += 1
            return [Refused(i, f'answer to a state {age:.3g} s old (limit {limit:.3g} s; '
                               f'command_timeout {self.timeout:g} s)')]
        self.commands[i], self.command_stamp[i], self.command_time[i] = command, stamp, now
        if self.pacer is not None:
            self.pacer.on_answer(i)
        return []

    def tick(self, now):
        """``(decisions, commands)`` for the step that follows: brakes, holds of late modules,
        releases and a new pace, and the (n * joints_per_module,) rad/s to drive the world with
        (0 on held joints). The node publishes one state per tick."""
        last = self.clock.last
        gap = self.clock.tick(now, self.period)
        decisions = [] if gap is None else [Stalled(gap)]
        if gap is None and last is not None:
            self.gaps.append(now - last)
        silence = self.silence_limit()
        judge = now - self.clock.resumed_at > silence
        starting = max(silence, WARMUP_TIMEOUTS * self.timeout)
        for i in range(self.n):
            last, heard = self.command_time[i], self.heard_time[i]
            if heard is None:
                continue  # joining: held until its first fresh command
            alive = silence if self.heard_count[i] >= WARMUP_ANSWERS else starting
            if last is not None and now - last <= silence:
                if self.status[i] != LIVE:  # a fresh command: a held joint is driven again
                    self.status[i] = LIVE
                    decisions.append(Release(i))
            elif now - heard <= alive:
                if self.status[i] != LATE:  # alive, behind: held, not braked
                    self.status[i] = LATE
                    decisions.append(Late(i, f'module_{i + 1} answers late or was briefly '
                                             f'silent (its last command is older than '
                                             f'{silence:.3g} s; command_timeout '
                                             f'{self.timeout:g} s)'))
            elif judge and self.status[i] != BRAKED:
                self.status[i] = BRAKED
                decisions.append(Brake(i, f'module_{i + 1} command is {now - heard:.3f} s '
                                          f'old (silence limit {alive:.3g} s)'))
        if self.pacer is not None:
            self.pacer.on_state([s in (LIVE, LATE) for s in self.status])
            paced = self.pacer.window(now)
            if paced is not None:
                self.period = 1.0 / paced.rate
                decisions.append(paced)
        return decisions, np.where(self.held()[:, None], 0.0, self.commands).ravel()

    def held(self):
        """(n,) bool: joints not driven by their module (braked, late or still joining)."""
        return np.array([s != LIVE for s in self.status])

    def braked(self):
        """(n,) bool: joints held because their module counts as dead (not the late ones, nor
        those still joining: neither is a fault)."""
        return np.array([s == BRAKED for s in self.status])
