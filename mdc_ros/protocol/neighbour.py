"""One module's side of the neighbour topology: what it tells its neighbours, when it commands,
and whom it listens to. ROS-free: the module node feeds it messages and the monotonic time and
carries out what it returns.

What travels (``core.relay``): downstream, module i sends module i + 1 ``G_{i+1}``, the goal
relative to joint i + 1 in the frame at the tip of link i; upstream, module i sends module i - 1
``E_i``, the effector relative to joint i in the frame at the tip of link i - 1 (``base_link``
for i = 1). Each value carries a stamp: the oldest joint state it was composed from (an
integer, ns on the physics' clock). The goal itself and the tip's zero effector never age
(``FRESH``).

When module i speaks. On every message it recomputes what it can, and sends a value (or its
command) only when that value's stamp has advanced past the last one it sent:

- lockstep (``strict``): a value for state k is composed only of parts that are all stamped k,
  so the run is eq. 1 exactly. Each value and each command goes out once per state;
- realtime: a value is composed of the newest part of each kind, stamped with the oldest of
  them. It is relayed the moment a newer part arrives (not on the module's next tick), so
  information ages one hop latency per module, and a module commands once per state, as soon as
  its view of that state is complete.

A restarted physics starts its clock again: an own state stamped older than the last one starts
the relay afresh (the module's ``StateGate`` has already told a restart from a stale state).

Whom it listens to (``wanted``): its own joint's state and the goal always; the goal relay of
module i - 1 and the effector relay of module i + 1. A neighbour silent for ``silence`` s after
it was heard (``ROUTE_AFTER`` of command_timeout: the chain behind a dead module is blocked, so
routing must be in place before the physics' watchdog brakes the blocked modules at
command_timeout), or never heard within ``join_silence`` s of this module's first state (it may
still be starting), or never heard within ``DISCOVERY`` s of being listened to, is routed
around: module i then also listens to that module's joint state (its braked joint's angle, which
the physics keeps publishing) and to the next module beyond, composes through the held joint
with its angle and length, and keeps listening to the silent module so that it hears it return.
A module heard again with a value is routed through again (a sign of life alone is not enough:
a restarted module blocked behind a neighbour that is down too has no value to give, and routing
back through it left this module without a view; the fault campaign's seed 3182565315 had the
physics brake a live module so). It needs ``FLAP_LIMIT`` times the silence to be
routed around once more (a false alarm is a module that was descheduled, which happens again on
a saturated machine). Any set of dead modules is routed around this way, the first and the last
included (the base's goal and the tip's zero effector stand in for a missing source). Routing is
never wrong: the values composed around a module are the values that module would have sent,
bit for bit, so a false alarm changes no command (it costs messages).

The spatial arm (``spatial``, two joints per module, ``core.spatial``): the same protocol with
3-vectors (``core.relay.spatial_goal_downstream`` / ``spatial_effector_upstream``), a joint
state of two angles (yaw, pitch) and a command of two errors (``spatial_view_errors``).

Slow is not dead: the silence limit of a neighbour once heard adapts to how long this module
has had to wait for it (``silence_limit``: ``SUSPECT_FACTOR`` times the longest of its last
``INTERVALS`` silences that ended, at least ``silence``), as a phi-accrual detector adapts to
the arrival times it sees. On an unloaded machine those waits are a few ms and the limit is
``silence``; on a loaded one they stretch and so does the limit, and a dead module is routed
around later, not a live one wrongly. ``route_arounds`` counts the neighbours taken for dead.

Blocked is not dead: in realtime a module that has had no newer view to command from for
``AGAIN_AFTER`` base limits sends its last command again (``Again``), which the physics takes as
a sign of life (the joint is held as late, not braked), so a route around a dead neighbour may
take longer than command_timeout without braking the live modules blocked behind it.

Keep-alive: a relay on which nothing went out for ``KEEPALIVE * silence`` s sends its last
value again (same stamp), or, before it had any, a sign of life without a value. So a module
blocked behind a dead one is never taken for dead itself. Both sides count only while it
matters: a module judges a source only while it waits for it (the value it reads from it is
older than its own current state), and sends keep-alives only on a relay it is blocked on (not
yet sent for its current state). A module that has said all it can for the current state, or
one waiting for the physics' next state, is silent and judged by no one: with keep-alives on
every idle relay a 48-module lockstep run spent more messages on them than on the relay.
"""

import collections
import math
from dataclasses import dataclass

from ..core.relay import (
    effector_upstream,
    goal_downstream,
    spatial_effector_upstream,
    spatial_goal_downstream,
    spatial_view_errors,
    view_error,
)

FRESH = math.inf
"""The stamp of what never ages: the goal at the base, the zero effector beyond the tip."""
ROUTE_AFTER = 0.4
"""A neighbour silent for this share of command_timeout is routed around (see the docstring)."""
KEEPALIVE = 1.0 / 3.0
"""A relay silent for this share of the silence limit sends its last value again."""
DISCOVERY = 0.1
"""s a module just listened to (a routed source) may take to be heard: the match of a new
subscription and the delivery of its last value (transient local), measured 12-26 ms here. A
false alarm only routes one module further (and back); 1 s made two adjacent dead modules brake
the live ones blocked behind them for a while in lockstep."""
FLAP_LIMIT = 2.0
"""A neighbour heard again after it was routed around (a false alarm: it was descheduled, not
dead) must be silent for twice the limit the next time. On a saturated machine (24 module
processes on 2 cores) live modules were routed around and back 25 times a second."""

SUSPECT_FACTOR = 3.0
"""A neighbour counts as silent after this many times the longest of its last ``INTERVALS``
silences that ended (at least the base limit): the time this module waited for it, from the
later of its previous message and the start of the wait, until its next message. On a loaded
machine those waits grow, and a slow module is not a dead one. Only waits count: the time a
neighbour had nothing to say (between states, or while the physics was away) is no sign of
slowness, and counting it once made a physics restart stretch the limit to seconds. The
longest, not the median: the waits of a loaded machine have a long tail (a process descheduled
now and then), and with the median a 48-module bench run routed around live neighbours 804
times in a window."""
INTERVALS = 32
WARMUP_MESSAGES = 8
"""Realtime: a neighbour heard fewer than this many times is still starting (as is the machine:
a launch starts every process at once, and the realtime physics does not wait for them): until
then its limit is ``join_silence``, as for one never heard. Without it a 48-module realtime
launch routed around live neighbours 1319 times in a bench window and collapsed (0.2 Hz); a
24-module one 17 times in its first second. Not in lockstep, where state 0 waits until every
module is there, and a module killed at state 7 must still be routed around before the physics
brakes the modules blocked behind it (in realtime those say they are alive: ``Again``)."""

GOAL, EFFECTOR, JOINT = 'goal', 'effector', 'joint'
"""The kinds of topic a module reads of another: its goal relay, its effector relay, and its
joint's state."""


def frame_before(index):
    """The frame a relay value for joint ``index`` is expressed in: origin at joint ``index``,
    axes of link ``index - 1`` (the base frame for joint 1)."""
    return 'base_link' if index == 1 else f'link_{index - 1}_tip'


@dataclass(frozen=True)
class Send:
    """Publish ``vector`` (x, y) stamped ``stamp`` on this module's ``topic`` relay (``GOAL``,
    to module i + 1, or ``EFFECTOR``, to module i - 1); ``again`` for a keep-alive, which
    before the first value has no ``vector`` (None) and no ``stamp`` (None): a sign of life."""

    topic: str
    stamp: int | None
    vector: tuple | None
    again: bool = False


@dataclass(frozen=True)
class Command:
    """Command ``error`` (rad; the node multiplies by the gain) stamped ``stamp``, the oldest
    part of the view. ``goal_stamp`` and ``effector_stamp`` are the stamps of the two relayed
    halves of the view (``FRESH`` when they do not age), for the information ages; ``no_view``
    names what lies on this joint (``GOAL`` or ``EFFECTOR``: the error is then 0), else ''."""

    stamp: int
    error: float | tuple  # the spatial arm's: (yaw error, pitch error)
    goal_stamp: float
    effector_stamp: float
    no_view: str = ''


AGAIN_AFTER = 2.0
"""Realtime: a module that has not commanded for this many base silence limits (0.2 s at the
defaults, inside the physics' command_timeout) sends its last command again (``Again``), and
again after as long: a sign of life from a blocked module, rare in normal operation (a module
commands once per state)."""


@dataclass(frozen=True)
class Again:
    """Realtime: send the last command (stamped ``stamp``) again. A joint state came, and this
    module has no newer view to command from: it is blocked (behind a dead neighbour not routed
    around yet, or a slow one). The physics holds its joint as late, not braked: the repeat
    tells it the module is alive, and only then may a blocked module take longer than
    command_timeout to route around a dead neighbour."""

    stamp: int


@dataclass(frozen=True)
class Lost:
    """Module ``module`` counts as dead after ``silence`` s (``never`` heard): routed around."""

    module: int
    silence: float
    never: bool


@dataclass(frozen=True)
class Back:
    """Module ``module`` is heard again: routed through again."""

    module: int


class Neighbourhood:
    """Module ``index`` (1-based) of a chain with link ``lengths``.

    ``limit`` is the distance within which a module has no view (``DEGENERATE_DISTANCE`` times
    the reach); ``silence`` and ``join_silence`` are the routing limits, s (see the module
    docstring). Times are monotonic seconds; stamps integer ns.
    """

    def __init__(self, lengths, index, *, strict, silence, join_silence, limit, now=0.0,
                 spatial=False):
        self.lengths = [float(length) for length in lengths]
        self.spatial = spatial
        if spatial:  # angles (yaw, pitch), 3-vectors
            self.down = lambda v, a, length: spatial_goal_downstream(v, a[0], a[1], length)
            self.up = lambda v, a, length: spatial_effector_upstream(v, a[0], a[1], length)
            self.view = lambda goal, mine, a: tuple(spatial_view_errors(goal, mine, a[0],
                                                                        self.limit))
            self.tip = (0.0, 0.0, 0.0)
        else:
            self.down, self.up = goal_downstream, effector_upstream
            self.view = lambda goal, mine, theta: view_error(goal, mine, self.limit)
            self.tip = (0.0, 0.0)
        self.n, self.i = len(self.lengths), int(index)
        if not 1 <= self.i <= self.n:
            raise ValueError(f'module index must be in 1..{self.n}, got {index}')
        self.strict, self.silence, self.join_silence = strict, silence, join_silence
        self.limit = limit
        self.created = now
        self.goal = None  # (x, y) or (x, y, z) in base_link: the goal, when no module is below
        self.own = None  # (stamp, theta) of this module's joint (spatial: (yaw, pitch))
        self.values = {}  # (kind, j) -> (stamp, value): the last heard on each topic read
        self.heard = {}  # module j -> monotonic time last heard on any topic read
        self.waits = {}  # module j -> the last INTERVALS silences of it that ended, s
        self.heard_count = {}  # module j -> messages heard from it while read
        self.said = -math.inf  # when this module last commanded (or repeated its command)
        self.route_arounds = 0  # how often a neighbour was taken for dead
        self.since = {}  # module j -> when this module began listening to it
        self.dead = set()
        self.flaps = set()  # modules routed around and heard again: a longer limit
        self.started = None  # when this module's first own state arrived
        self.waiting = {}  # source module -> since when this module waits for its value
        self.sent = {GOAL: -math.inf, EFFECTOR: -math.inf, 'command': -math.inf}
        self.topics = [t for t, on in ((GOAL, self.i < self.n), (EFFECTOR, self.i > 1)) if on]
        self.last = {topic: (None, None, now) for topic in self.topics}  # (stamp, vector, sent)
        for module in self.neighbours():
            self.since[module] = now
        self.reads = self.wanted()

    # who is read --------------------------------------------------------------------------
    def _walk(self, step):
        """The modules from the neighbour on one side (``step`` -1 below, +1 above) to the
        first live one, and that source (0 / n + 1 for the base / beyond the tip)."""
        passed, j = [], self.i + step
        while 1 <= j <= self.n and j in self.dead:
            passed.append(j)
            j += step
        return passed, j

    def neighbours(self):
        """Every module read now: the dead ones passed on each side and the live source."""
        below, source_below = self._walk(-1)
        above, source_above = self._walk(+1)
        return [j for j in below + [source_below] + above + [source_above] if 1 <= j <= self.n]

    def wanted(self):
        """Every topic this module must read now besides its own joint state and the goal:
        a set of ``(kind, module)``, kind ``GOAL`` (module j's goal relay), ``EFFECTOR``
        (its effector relay) or ``JOINT`` (its joint's state, for a dead module)."""
        below, source_below = self._walk(-1)
        above, source_above = self._walk(+1)
        topics = {(GOAL, j) for j in below} | {(EFFECTOR, j) for j in above}
        topics |= {(JOINT, j) for j in below + above}
        if source_below >= 1:
            topics.add((GOAL, source_below))
        if source_above <= self.n:
            topics.add((EFFECTOR, source_above))
        return topics

    # events -------------------------------------------------------------------------------
    def on_goal(self, goal, now=0.0):
        """The goal (x, y) in base_link changed. It takes effect with the next state, or at once
        for the current one if this module has not answered it yet: a module that starts
        (or restarts) may hear its state and its neighbour's relay before the goal, and in
        lockstep no next state comes until it answers this one. Returns the decisions."""
        self.goal = tuple(float(v) for v in goal)
        return self._compute(now)

    def on_own(self, stamp, theta, now):
        """This module's joint state: its angle ``theta`` rad (spatial: (yaw, pitch)), stamped
        ``stamp`` ns."""
        if self.own is not None and stamp < self.own[0]:  # a restarted physics: a new clock,
            self.sent = dict.fromkeys(self.sent, -math.inf)  # and nothing heard is of it yet
            self.values.clear()
            self.last = {topic: (None, None, now) for topic in self.topics}
        self.own = (int(stamp), tuple(map(float, theta)) if self.spatial else float(theta))
        if self.started is None:
            self.started = now
        self._update_waiting(now)
        decisions = self._compute(now)
        if (not self.strict and self.sent['command'] > -math.inf
                and now - self.said >= AGAIN_AFTER * self.silence):
            self.said = now  # blocked that long: alive all the same
            decisions.append(Again(self.sent['command']))
        return decisions + self._keepalives(now)

    def on_value(self, kind, module, stamp, value, now):
        """A message of module ``module`` on its ``kind`` topic: a relay vector (x, y; spatial
        (x, y, z)) or, for ``JOINT``, a joint angle (rad; spatial (yaw, pitch)); ``value`` None
        for a sign of life without a value.
        Returns the decisions it leads to."""
        if (kind, module) not in self.reads:  # a topic read no more (its reader lingers)
            return []
        waiting = self.waiting.get(module)
        if value is not None:
            self.values[(kind, module)] = (int(stamp), value)
            self._update_waiting(now)
        decisions = []
        if kind != JOINT:
            last = self.heard.get(module)
            if last is not None and waiting is not None:  # a silence judged, now ended
                self.waits.setdefault(module, collections.deque(maxlen=INTERVALS)).append(
                    now - max(last, waiting))
            self.heard[module] = now
            self.heard_count[module] = self.heard_count.get(module, 0) + 1
            # routed through again only once it has a value to give: a module back with only a
            # sign of life (restarted, itself blocked behind a neighbour that is restarting too)
            # would leave this one waiting, where routing around it still gives the view
            if module in self.dead and value is not None:
                before = set(self.neighbours())
                self.dead.discard(module)
                self.flaps.add(module)
                self._relisten(before, now)
                decisions.append(Back(module))
        return decisions + self._compute(now)

    def check(self, now):
        """The periodic check: routing around silent neighbours, and keep-alives."""
        decisions = []
        changed = True
        while changed:  # a routed source may be dead too: one pass per newly found
            changed = False
            for j in self._sources():
                lost = self._silent(j, now)
                if lost is not None:
                    before = set(self.neighbours())
                    self.dead.add(j)
                    self.route_arounds += 1
                    self._relisten(before, now)
                    decisions.append(lost)
                    changed = True
                    break
        if decisions:
            decisions += self._compute(now)
        return decisions + self._keepalives(now)

    def _keepalives(self, now):
        """The last value again (or a sign of life) on each blocked relay (one not yet sent for
        this module's current state: its reader waits for it) silent for
        ``KEEPALIVE * silence``."""
        decisions = []
        if self.own is None:
            return decisions
        for topic, (stamp, vector, sent) in list(self.last.items()):
            if self.sent[topic] < self.own[0] and now - sent >= KEEPALIVE * self.silence:
                self.last[topic] = (stamp, vector, now)
                decisions.append(Send(topic, stamp, vector, again=True))
        return decisions

    def _relisten(self, before, now):
        """The routing changed: start the silence clocks of the modules now read, forget what
        was heard of those no longer read (and the values of topics no longer read)."""
        after = set(self.neighbours())
        for j in after - before:
            self.since[j] = now
        for j in before - after:
            self.since.pop(j, None)
            self.heard.pop(j, None)
            self.waits.pop(j, None)
            self.heard_count.pop(j, None)
        self.reads = wanted = self.wanted()
        for key in [key for key in self.values if key not in wanted]:
            del self.values[key]
        self.waiting = {j: t for j, t in self.waiting.items() if j in self._sources()}
        if self.own is not None:
            self._update_waiting(now)

    def _update_waiting(self, now):
        """Start or end the wait on each source: waiting while the value read from it is older
        than this module's current state (or missing)."""
        if self.own is None:
            return
        for j in self._sources():
            key = (GOAL, j) if j < self.i else (EFFECTOR, j)
            value = self.values.get(key)
            if value is None or value[0] < self.own[0]:
                self.waiting.setdefault(j, now)
            else:
                self.waiting.pop(j, None)

    def silence_limit(self, j):
        """s of silence (while waiting for it) after which module ``j``, once heard, counts as
        dead: ``silence`` (``FLAP_LIMIT`` times that after a false alarm), or
        ``SUSPECT_FACTOR`` times the longest of its recent silences when they were that
        long; in realtime ``join_silence`` for a first neighbour heard fewer than
        ``WARMUP_MESSAGES`` times (it, and the machine, may still be starting)."""
        base = self.silence * (FLAP_LIMIT if j in self.flaps else 1.0)
        waits = self.waits.get(j, ())
        starting = self.heard_count.get(j, 0) < WARMUP_MESSAGES and j not in self.flaps
        if not self.strict and starting and self.since.get(j) == self.created:
            return max(base, self.join_silence)  # one of the first neighbours, still starting
        return max(base, SUSPECT_FACTOR * max(waits)) if waits else base

    def _sources(self):
        _, below = self._walk(-1)
        _, above = self._walk(+1)
        return [j for j in (below, above) if 1 <= j <= self.n]

    def _silent(self, j, now):
        if self.started is None:  # nothing to wait for yet
            return None
        waiting = self.waiting.get(j)
        if waiting is None:  # it has told this module all it needs for its current state
            return None
        heard = self.heard.get(j)
        if heard is not None and heard >= self.since.get(j, -math.inf):
            silence = now - max(heard, waiting)
            limit = self.silence_limit(j)
            return Lost(j, silence, False) if silence > limit else None
        since = max(self.since.get(j, self.created), self.started)
        initial = self.since.get(j, self.created) == self.created
        limit = self.join_silence if initial else max(self.silence, DISCOVERY)
        silence = now - since
        return Lost(j, silence, True) if silence > limit else None

    # the view -----------------------------------------------------------------------------
    def _part(self, key):
        return self.values.get(key)

    def _view(self, step):
        """``(stamp, vector)`` or None: what reaches this module from one side, composed
        through the dead modules passed there. ``step`` -1: ``G_i``, the goal relative to this
        joint (the goal itself when no live module is below); +1: ``E_{i+1}``, the effector
        relative to the next joint (zero beyond the tip)."""
        passed, source = self._walk(step)
        kind, compose = (GOAL, self.down) if step < 0 else (EFFECTOR, self.up)
        if 1 <= source <= self.n:
            part = self._part((kind, source))
            if part is None:
                return None
            stamp, vector = part
        elif step < 0:
            if self.goal is None:
                return None
            stamp, vector = FRESH, self.goal
        else:
            stamp, vector = FRESH, self.tip
        for j in reversed(passed):  # from the source towards this module
            joint = self._part((JOINT, j))
            if joint is None:
                return None
            stamp, vector = min(stamp, joint[0]), compose(vector, joint[1], self.lengths[j - 1])
        return stamp, vector

    def _usable(self, stamps):
        """The stamp of a value composed of parts stamped ``stamps``, or None if it may not be
        composed now (lockstep: every part must be of this module's current state)."""
        own = self.own[0]
        if self.strict and any(s != own for s in stamps if s != FRESH):
            return None
        return min(own, *stamps)

    def _compute(self, now):
        if self.own is None:
            return []
        own_stamp, theta = self.own
        length = self.lengths[self.i - 1]
        decisions = []
        goal, effector = self._view(-1), self._view(+1)
        if goal is not None and self.i < self.n:
            stamp = self._usable([goal[0]])
            if stamp is not None and stamp > self.sent[GOAL]:
                decisions.append(self._send(GOAL, stamp, self.down(goal[1], theta, length), now))
        if effector is not None:
            mine = self.up(effector[1], theta, length)  # E_i
            if self.i > 1:
                stamp = self._usable([effector[0]])
                if stamp is not None and stamp > self.sent[EFFECTOR]:
                    decisions.append(self._send(EFFECTOR, stamp, mine, now))
            if goal is not None:
                stamp = self._usable([goal[0], effector[0]])
                if stamp is not None and stamp > self.sent['command']:
                    self.sent['command'], self.said = stamp, now
                    no_view = (GOAL if math.hypot(*goal[1]) <= self.limit else
                               EFFECTOR if math.hypot(*mine) <= self.limit else '')
                    decisions.append(Command(stamp, self.view(goal[1], mine, theta), goal[0],
                                             effector[0], no_view))
        return decisions

    def _send(self, topic, stamp, vector, now):
        self.sent[topic] = stamp
        self.last[topic] = (stamp, vector, now)
        return Send(topic, stamp, vector)
