"""The physics side of the protocol: the lockstep barrier and the realtime watchdog.

Both are sans-I/O state machines: the physics node feeds them what happened (a module's stamped
answer, a tick of its timer, with the monotonic time ``now``) and carries out what they return
(brake or release a joint, step the world, publish a state). They own no timer, no thread and
no message; tests drive them with scripted event sequences and a fake clock.

Every module is in one of three states:

- ``JOINING``: not heard from since this physics started. It is not dead: a process takes
  1-4 s to start on a loaded 2-core machine, and a restarted physics is joined by its modules
  one by one. In lockstep the barrier waits for a joining module up to ``join_timeout`` (and
  sends the state again every ``command_timeout`` meanwhile, in case the first one was lost to
  a reader that was not matched yet); in realtime its joint is held until it answers.
- ``LIVE``: it answers; its commands drive its joint.
- ``BRAKED``: it did not answer within ``command_timeout`` (``join_timeout`` while joining): its
  joint is held. An answer stamped with the current state (lockstep) or a fresh one (realtime)
  releases it.

One answer per module per state: a command carries the stamp of the state it answers, and an
answer to an older state is never applied to a newer one (lockstep: only the current state's
answer counts; realtime: a command older than the last applied one, or older than
``command_timeout``, is refused).

A stall of the physics itself (a tick later than its period by more than ``STALL``) sent no
state, so no module is judged by it: each gets ``command_timeout`` from the physics' return.
"""

import math
from dataclasses import dataclass

import numpy as np

JOINING, LIVE, BRAKED = 'joining', 'live', 'braked'
STALL = 0.1
"""s: a tick this much later than its period means the physics itself was not running."""
STARTUP_SETTLE = 0.3
"""s the lockstep barrier waits after every endpoint is matched before state 0."""


@dataclass(frozen=True)
class Brake:
    """Hold joint ``index`` (0-based): its module did not answer in time."""

    index: int
    reason: str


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
        for i in self.waited_for():
            if self._has_answered(i):
                continue
            if self.status[i] == JOINING:
                if now - max(self.started_at, self.clock.resumed_at) > self.join_timeout:
                    decisions.append(self._brake(i, f'module_{i + 1} never answered within '
                                                 f'join_timeout {self.join_timeout:g} s'))
            elif now - since > self.timeout:
                if self.status[i] == BRAKED:  # heard again (a stale answer), then silent: it
                    self.returning[i] = False  # stays braked, and no new brake is said
                    continue
                decisions.append(self._brake(i, f'module_{i + 1} did not answer '
                                             f'{self.label(self.current)} within '
                                             f'command_timeout {self.timeout:g} s'))
        waited = self.waited_for()
        if waited and all(self._has_answered(i) for i in waited):
            decisions.append(self._advance())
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
            decisions.append(self._advance())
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
        return Brake(i, reason)

    def _advance(self):
        return Advance(np.where(self.braked()[:, None], 0.0, self.commands).ravel())


class Realtime:
    """The realtime watchdog: the world runs at its own rate, and a joint whose last command is
    older than ``command_timeout`` is braked. Every joint starts held (``JOINING``) until its
    module's first fresh command."""

    def __init__(self, n, command_timeout, period, joints_per_module=1):
        self.n, self.timeout, self.period = n, command_timeout, period
        self.status = [JOINING] * n
        self.commands = np.zeros((n, joints_per_module))
        self.command_time = [None] * n  # monotonic arrival of the last applied command
        self.command_stamp = [None] * n  # stamp (s) of the state it answered
        self.clock = StallClock()
        self.stale = 0

    def on_answer(self, i, stamp, command, now, age):
        """Module ``i`` answered the state stamped ``stamp`` (s) with ``command``; ``age`` is
        how old that state is now, s (on the clock that stamped it)."""
        last = self.command_stamp[i]
        if last is not None and stamp <= last:
            self.stale += 1
            return [Refused(i, f'answer to a state stamped {stamp:.9g} s, not newer than the '
                               f'last applied one ({last:.9g} s)')]
        if age > self.timeout:
            self.stale += 1
            return [Refused(i, f'answer to a state {age:.3g} s old (command_timeout '
                               f'{self.timeout:g} s)')]
        self.commands[i], self.command_stamp[i], self.command_time[i] = command, stamp, now
        return []

    def tick(self, now):
        """``(decisions, commands)`` for the step that follows: brakes and releases, and the
        (n * joints_per_module,) rad/s to drive the world with (0 on held joints)."""
        gap = self.clock.tick(now, self.period)
        decisions = [] if gap is None else [Stalled(gap)]
        judge = now - self.clock.resumed_at > self.timeout
        for i in range(self.n):
            last = self.command_time[i]
            if last is None:
                continue  # joining: held until its first fresh command
            if now - last > self.timeout:
                if judge and self.status[i] != BRAKED:
                    self.status[i] = BRAKED
                    decisions.append(Brake(i, f'module_{i + 1} command is {now - last:.3f} s '
                                              f'old (command_timeout {self.timeout:g} s)'))
            elif self.status[i] != LIVE:  # a fresh command: a held joint is driven again
                self.status[i] = LIVE
                decisions.append(Release(i))
        return decisions, np.where(self.held()[:, None], 0.0, self.commands).ravel()

    def held(self):
        """(n,) bool: joints not driven by their module (braked or still joining)."""
        return np.array([s != LIVE for s in self.status])
