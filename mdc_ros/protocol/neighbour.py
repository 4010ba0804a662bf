"""One module's side of the neighbour topology: what it tells its neighbours, when it commands,
and whom it listens to. Fed messages and the monotonic time (integer ns, ``protocol.clock``);
returns decisions (``Send``, ``Command``, ``Again``, ``Lost``, ``Back``).

What travels (``core.relay``): module i sends module i + 1 ``G_{i+1}`` (the goal relative to
joint i + 1, in the frame at the tip of link i) and module i - 1 ``E_i`` (the effector relative
to joint i, in the frame at the tip of link i - 1). With ``alignment`` (law ``boost``) two more
travel, the alignment relay of ``core.relay``: ``T_i`` upstream with ``E_i`` (``ALIGNMENT_UP``,
in ``E_i``'s frame) and ``Z_{i+1}`` downstream with ``G_{i+1}`` (``ALIGNMENT_DOWN``, in
``G_{i+1}``'s frame), each ``(re, im, count)``. With a ``cost`` (the secondary term,
``core.secondary``) the null relay travels too, in base_link: the pose of joint i + 1 down with
the goal (``POSE``), the partial sums of M, b, F, T up with the effector (``NULL_UP``), and
``w = (M + lambda^2 I)^-1 b`` down (``NULL_DOWN``) from the lowest live module, which makes it
from its own sums. Each value is stamped with the oldest joint
state it was composed from (integer ns on the physics' clock); the goal and the tip's zero
effector (and zero sum) never age (``FRESH``). A value, or the command, goes out when its stamp
advances:

- lockstep (``strict``): composed only of parts stamped with this module's current state, so
  the run is eq. 1 exactly; one value and one command per state (with ``alignment`` the
  command waits for its ``Z_i`` of that state too: the sum's round trip to module 1 and back;
  with a ``cost``, for its ``w``);
- realtime: the newest part of each kind, stamped with the oldest; relayed at once; the
  command carries the newest ``Z_i`` heard, with its own stamp (None before the first).

Whom it listens to (``wanted``): module i - 1's goal relay and module i + 1's effector relay
(with ``alignment`` their alignment relays too). A neighbour silent while this module waits for
the values of its state from it for longer than ``silence_limit`` (adaptive:
``SUSPECT_FACTOR`` times its longest recent wait, at least ``silence``), or never heard within
``join_silence`` (``DISCOVERY`` for one listened to later), is routed around: this module reads
its joint state and the next module beyond, and composes through the held joint, which gives
the same values bit for bit. A module heard again with a value is routed through again, and
needs ``FLAP_LIMIT`` times the limit to be routed around once more. Blocked relays send
keep-alives (``KEEPALIVE``); in realtime a blocked module repeats its last command (``Again``,
``AGAIN_AFTER``) as a sign of life. docs/topology.md and docs/design-decisions.md say why.

Two machines: ``Router`` is the failure detector (whom to read, whose silence is a death, the
silence limits), ``Neighbourhood`` the relay (the values read, what it sends and commands); the
relay asks the router, and tells it what it heard and what it still waits for.
"""

import collections
import math
from dataclasses import dataclass
from enum import StrEnum

from ..core.relay import (
    alignment_downstream,
    alignment_upstream,
    effector_upstream,
    goal_downstream,
    spatial_effector_upstream,
    spatial_goal_downstream,
    spatial_view_errors,
    view_error,
)
from ..core.secondary import (
    BASE_POSE,
    NULL_NAMES,
    NULL_ZERO,
    module_null,
    null_weights,
    pose_downstream,
)
from .clock import ns

FRESH = math.inf
"""The stamp of what never ages: the goal at the base, the zero effector beyond the tip."""
ROUTE_AFTER = 0.4
"""Share of command_timeout a neighbour may be silent before it is routed around."""
KEEPALIVE = 1.0 / 3.0
"""Share of the silence limit after which a blocked relay sends its last value again."""
DISCOVERY = ns(0.1)
"""ns a module just listened to (a routed source) may take to be heard (measured 12-26 ms)."""
FLAP_LIMIT = 2.0
"""A neighbour routed around and heard again needs this many times the limit the next time."""
SUSPECT_FACTOR = 3.0
"""A neighbour counts as silent after this many times the longest of its last ``INTERVALS``
waits (the time this module waited for it, counted only while waiting)."""
INTERVALS = 32
WARMUP_MESSAGES = 8
"""Realtime: a first neighbour heard fewer times than this is still starting; its limit is
``join_silence``."""
AGAIN_AFTER = 2.0
"""Realtime: a module that has not commanded for this many base limits repeats its command."""


class Topic(StrEnum):
    """What a module reads of another: its goal relay, its effector relay, its joint's state,
    and (law ``boost``) its two alignment relays."""

    GOAL = 'goal'
    EFFECTOR = 'effector'
    JOINT = 'joint'
    ALIGNMENT_UP = 'alignment_up'
    ALIGNMENT_DOWN = 'alignment_down'
    POSE = 'pose'
    NULL_UP = 'null_up'
    NULL_DOWN = 'null_down'


GOAL, EFFECTOR, JOINT, ALIGNMENT_UP, ALIGNMENT_DOWN, POSE, NULL_UP, NULL_DOWN = Topic
"""Short names for the ``Topic`` members."""
DOWNSTREAM = (GOAL, ALIGNMENT_DOWN, POSE, NULL_DOWN)
"""The relays a module sends to module i + 1 (the others go to module i - 1)."""
NULL_TOPICS = (POSE, NULL_UP, NULL_DOWN)
"""The null relay's (the secondary term's, ``core.secondary``): values in base_link."""
NAMED = {POSE: ('x', 'y', 'bearing'), NULL_UP: NULL_NAMES, NULL_DOWN: ('w_x', 'w_y')}
"""The null relay's values by name: each travels as a sensor_msgs/JointState whose ``name``
says what each ``position`` entry is (the other relays: a geometry_msgs/PointStamped)."""
SIZES = {ALIGNMENT_UP: 3, ALIGNMENT_DOWN: 3} | {topic: len(names) for topic, names in
                                               NAMED.items()}
"""Floats a value of each relay has (the goal's and the effector's: the chain's dimension)."""


def relay_frame(topic, index):
    """The frame of module ``index``'s relay ``topic``: ``frame_before(index + 1)`` for the
    relays to module i + 1, ``frame_before(index)`` for those to module i - 1; base_link for
    the null relay's."""
    if topic in NULL_TOPICS:
        return 'base_link'
    return frame_before(index + 1 if topic in DOWNSTREAM else index)


def frame_before(index):
    """The frame a relay value for joint ``index`` is expressed in: origin at joint ``index``,
    axes of link ``index - 1`` (the base frame for joint 1)."""
    return 'base_link' if index == 1 else f'link_{index - 1}_tip'


@dataclass(frozen=True)
class Send:
    """Publish ``vector`` (x, y; spatial (x, y, z); an alignment relay's (re, im, count))
    stamped ``stamp`` on this module's ``topic`` relay (``GOAL`` and ``ALIGNMENT_DOWN`` to
    module i + 1, ``EFFECTOR`` and ``ALIGNMENT_UP`` to module i - 1); ``again`` for a
    keep-alive, which before the first value has no ``vector`` (None) and no ``stamp`` (None):
    a sign of life."""

    topic: Topic
    stamp: int | None
    vector: tuple | None
    again: bool = False


@dataclass(frozen=True)
class Command:
    """Command ``error`` (rad; the node multiplies by the gain) stamped ``stamp``, the oldest
    part of the view. ``goal_stamp`` and ``effector_stamp`` are the stamps of the two relayed
    halves of the view (``FRESH`` when they do not age), for the information ages; ``no_view``
    names what lies on this joint (``GOAL`` or ``EFFECTOR``: the error is then 0), else None.
    With ``alignment``: ``goal`` and ``effector`` are ``G_i`` and ``E_i``, ``alignment`` is
    ``Z_i`` as ``(total, count)`` (a complex sum and an int, ``core.relay.boost_view_term``) or
    None (realtime, none heard yet), ``alignment_stamp`` its stamp (ns, or None)."""

    stamp: int
    error: float | tuple  # the spatial arm's: (yaw error, pitch error)
    goal_stamp: float  # ns, or FRESH
    effector_stamp: float
    no_view: Topic | None = None
    goal: tuple | None = None
    effector: tuple | None = None
    alignment: tuple | None = None
    alignment_stamp: int | None = None
    null: tuple | None = None  # (s_i, j_i, w): the secondary term's parts (core.secondary)
    null_stamp: int | None = None  # the stamp of w


@dataclass(frozen=True)
class Again:
    """Realtime: send the last command (stamped ``stamp``) again. A state came and this module
    has no newer view (it is blocked): the repeat tells the physics it is alive."""

    stamp: int


@dataclass(frozen=True)
class Lost:
    """Module ``module`` counts as dead after ``silence`` ns (``never`` heard): routed around."""

    module: int
    silence: int  # ns
    never: bool


@dataclass(frozen=True)
class Back:
    """Module ``module`` is heard again: routed through again."""

    module: int


def _wire(alignment):
    """An alignment sum ``(total, count)`` as its relay value ``(re, im, count)``."""
    total, count = alignment
    return (total.real, total.imag, float(count))


def _sum(value):
    """An alignment relay value ``(re, im, count)`` as ``(total, count)``."""
    return complex(value[0], value[1]), int(value[2])


class Router:
    """Whom module ``index`` of an ``n``-module chain reads, and when a neighbour it waits for
    counts as dead: the failure detector of ``Neighbourhood``, which owns the values and asks
    it. ``strict``, ``silence`` and ``join_silence`` are the relay's; ``alignment``: the
    alignment relays are read too. ``missing(j)`` says whether what module ``j`` sends is not
    yet of this module's current state (or not there), which is what a wait is. Times are
    monotonic integer ns."""

    def __init__(self, n, index, *, strict, silence, join_silence, alignment, missing, now=0,
                 null=False):
        self.n, self.i, self.alignment, self.missing = n, index, alignment, missing
        self.null = null
        self.strict, self.silence, self.join_silence = strict, silence, join_silence
        self.created = now
        self.heard = {}  # module j -> monotonic time last heard on any topic read
        self.waits = {}  # module j -> the last INTERVALS silences of it that ended, ns
        self.heard_count = {}  # module j -> messages heard from it while read
        self.route_arounds = 0  # how often a neighbour was taken for dead
        self.since = {}  # module j -> when this module began listening to it
        self.dead = set()
        self.walks = {}  # step -> walk(step), while dead is unchanged
        self.flaps = set()  # modules routed around and heard again: a longer limit
        self.started = None  # when this module's first own state arrived
        self.waiting = {}  # source module -> since when this module waits for its value
        for module in self.neighbours():
            self.since[module] = now
        self.reads = self.wanted()

    # who is read --------------------------------------------------------------------------
    def walk(self, step):
        """The modules from the neighbour on one side (``step`` -1 below, +1 above) to the
        first live one, and that source (0 / n + 1 for the base / beyond the tip); kept until
        ``dead`` changes (``_routed``): every event asks it, few change it."""
        walk = self.walks.get(step)
        if walk is None:
            passed, j = [], self.i + step
            while 1 <= j <= self.n and j in self.dead:
                passed.append(j)
                j += step
            walk = self.walks[step] = (tuple(passed), j)
        return walk

    def neighbours(self):
        """Every module read now: the dead ones passed on each side and the live source."""
        below, source_below = self.walk(-1)
        above, source_above = self.walk(+1)
        return [j for j in (*below, source_below, *above, source_above) if 1 <= j <= self.n]

    def wanted(self):
        """Every topic this module must read now besides its own joint state and the goal:
        a set of ``(kind, module)``, kind ``GOAL`` (module j's goal relay), ``EFFECTOR``
        (its effector relay), ``JOINT`` (its joint's state, for a dead module) or, with
        ``alignment``, ``ALIGNMENT_DOWN`` / ``ALIGNMENT_UP`` (its alignment relays)."""
        below, source_below = self.walk(-1)
        above, source_above = self.walk(+1)
        down, up = self.kinds(-1), self.kinds(+1)
        topics = {(kind, j) for j in below for kind in down}
        topics |= {(kind, j) for j in above for kind in up}
        topics |= {(JOINT, j) for j in (*below, *above)}
        if source_below >= 1:
            topics |= {(kind, source_below) for kind in down}
        if source_above <= self.n:
            topics |= {(kind, source_above) for kind in up}
        return topics

    def kinds(self, step):
        """The relays read from the modules on one side (``step`` -1 below, +1 above)."""
        if step < 0:
            return ((GOAL,) + ((ALIGNMENT_DOWN,) if self.alignment else ())
                    + ((POSE, NULL_DOWN) if self.null else ()))
        return ((EFFECTOR,) + ((ALIGNMENT_UP,) if self.alignment else ())
                + ((NULL_UP,) if self.null else ()))

    def sources(self):
        """The live modules read on each side (none beyond the base or the tip)."""
        _, below = self.walk(-1)
        _, above = self.walk(+1)
        return [j for j in (below, above) if 1 <= j <= self.n]

    # events -------------------------------------------------------------------------------
    def on_own(self, now):
        """This module's joint state arrived (the first starts the clocks)."""
        if self.started is None:
            self.started = now
        self.update_waiting(now)

    def on_heard(self, module, value, waiting, now):
        """A message of ``module`` on a relay (``value`` None: a sign of life), heard while
        this module waited for it since ``waiting`` (or not): that silence ends. True when the
        module was routed around and is routed through again: only once it has a value to give
        (a module back with only a sign of life, restarted and itself blocked behind a neighbour
        that is restarting too, would leave this one waiting, where routing around it still
        gives the view)."""
        last = self.heard.get(module)
        if last is not None and waiting is not None:  # a silence judged, now ended
            self.waits.setdefault(module, collections.deque(maxlen=INTERVALS)).append(
                now - max(last, waiting))
        self.heard[module] = now
        self.heard_count[module] = self.heard_count.get(module, 0) + 1
        if module not in self.dead or value is None:
            return False
        before = set(self.neighbours())
        self._routed(module, False)
        self.flaps.add(module)
        self._relisten(before, now)
        return True

    def check(self, now):
        """The neighbours found dead now (``Lost``), each routed around: a routed source may be
        dead too, one pass per newly found."""
        lost_ones, changed = [], True
        while changed:
            changed = False
            for j in self.sources():
                lost = self._silent(j, now)
                if lost is not None:
                    before = set(self.neighbours())
                    self._routed(j, True)
                    self.route_arounds += 1
                    self._relisten(before, now)
                    lost_ones.append(lost)
                    changed = True
                    break
        return lost_ones

    def update_waiting(self, now):
        """Start or end the wait on each source: waiting while what it sends is ``missing``."""
        if self.started is None:
            return
        for j in self.sources():
            if self.missing(j):
                self.waiting.setdefault(j, now)
            else:
                self.waiting.pop(j, None)

    # internals ----------------------------------------------------------------------------
    def _routed(self, module, dead):
        """Module ``module`` counts as dead (``dead``) or as live again."""
        if dead:
            self.dead.add(module)
        else:
            self.dead.discard(module)
        self.walks.clear()

    def _relisten(self, before, now):
        """The routing changed: start the silence clocks of the modules now read, forget what
        was heard of those no longer read."""
        after = set(self.neighbours())
        for j in after - before:
            self.since[j] = now
        for j in before - after:
            self.since.pop(j, None)
            self.heard.pop(j, None)
            self.waits.pop(j, None)
            self.heard_count.pop(j, None)
        self.reads = self.wanted()
        self.waiting = {j: t for j, t in self.waiting.items() if j in self.sources()}
        self.update_waiting(now)

    def silence_limit(self, j):
        """ns of silence (while waiting for it) after which module ``j``, once heard, counts as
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

    def _silent(self, j, now):
        if self.started is None:  # nothing to wait for yet
            return None
        waiting = self.waiting.get(j)
        if waiting is None:  # it has told this module all it needs for its current state
            return None
        heard = self.heard.get(j)
        since = self.since.get(j)
        if heard is not None and (since is None or heard >= since):
            silence = now - max(heard, waiting)
            limit = self.silence_limit(j)
            return Lost(j, silence, False) if silence > limit else None
        since = max(self.since.get(j, self.created), self.started)
        initial = self.since.get(j, self.created) == self.created
        limit = self.join_silence if initial else max(self.silence, DISCOVERY)
        silence = now - since
        return Lost(j, silence, True) if silence > limit else None


class Neighbourhood:
    """Module ``index`` (1-based) of a chain with link ``lengths``: what it relays and commands,
    composed from what it reads (``router``, a ``Router``, says whom).

    ``limit`` is the distance within which a module has no view (``DEGENERATE_DISTANCE`` times
    the reach); ``silence`` and ``join_silence`` are the routing limits. Times (``now``) and
    durations are monotonic integer ns; stamps integer ns on the physics' clock. ``alignment``
    (planar only): relay the chain's alignment sum too (law ``boost``). ``cost`` (planar only,
    a ``core.secondary.ModuleCost``, or None): run the null relay, and give each command its
    secondary term's parts (``Command.null``); ``cost`` may be replaced at run time (new
    obstacles).
    """

    def __init__(self, lengths, index, *, strict, silence, join_silence, limit, now=0,
                 spatial=False, alignment=False, cost=None):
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
        if alignment and spatial:
            raise ValueError('the alignment relay is planar: alignment needs spatial False')
        self.alignment = bool(alignment)
        if cost is not None and spatial:
            raise ValueError('the null relay is planar: a cost needs spatial False')
        self.cost = cost  # core.secondary.ModuleCost: the null relay runs (None: it does not)
        self.null = cost is not None
        self.strict, self.limit = strict, limit
        self.goal = None  # (x, y) or (x, y, z) in base_link: the goal, when no module is below
        self.own = None  # (stamp, theta) of this module's joint (spatial: (yaw, pitch))
        self.values = {}  # (kind, j) -> (stamp, value): the last heard on each topic read
        self.said = None  # when this module last commanded (or repeated its command)
        self.commanded = None  # the stamp last commanded (None: never)
        self.topics = [t for t, on in ((GOAL, self.i < self.n), (EFFECTOR, self.i > 1),
                                       (ALIGNMENT_DOWN, self.alignment and self.i < self.n),
                                       (ALIGNMENT_UP, self.alignment and self.i > 1),
                                       (POSE, self.null and self.i < self.n),
                                       (NULL_DOWN, self.null and self.i < self.n),
                                       (NULL_UP, self.null and self.i > 1)) if on]
        self.sent = dict.fromkeys(self.topics)  # the stamp last sent on each relay (None: never)
        self.last = {topic: (None, None, now) for topic in self.topics}  # (stamp, vector, sent)
        self.router = Router(self.n, self.i, strict=strict, silence=silence,
                             join_silence=join_silence, alignment=self.alignment,
                             null=self.null,
                             missing=self._missing, now=now)

    # the router's, as the module protocol and the tests ask them ---------------------------
    @property
    def silence(self):
        return self.router.silence

    @silence.setter
    def silence(self, value):
        self.router.silence = value

    @property
    def dead(self):
        return self.router.dead

    @property
    def route_arounds(self):
        return self.router.route_arounds

    def wanted(self):
        return self.router.wanted()

    def silence_limit(self, j):
        return self.router.silence_limit(j)

    # events -------------------------------------------------------------------------------
    def on_goal(self, goal, now=0):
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
            self.sent = dict.fromkeys(self.sent)  # and nothing heard is of it yet
            self.commanded = None
            self.values.clear()
            self.last = {topic: (None, None, now) for topic in self.topics}
        self.own = (int(stamp), tuple(map(float, theta)) if self.spatial else float(theta))
        self.router.on_own(now)
        decisions = self._compute(now)
        if (not self.strict and self.commanded is not None
                and now - self.said >= AGAIN_AFTER * self.silence):
            self.said = now  # blocked that long: alive all the same
            decisions.append(Again(self.commanded))
        return decisions + self._keepalives(now)

    def on_value(self, kind, module, stamp, value, now):
        """A message of module ``module`` on its ``kind`` topic: a relay vector (x, y; spatial
        (x, y, z)) or, for ``JOINT``, a joint angle (rad; spatial (yaw, pitch)); ``value`` None
        for a sign of life without a value.
        Returns the decisions it leads to."""
        if (kind, module) not in self.router.reads:  # a topic read no more (its reader lingers)
            return []
        waiting = self.router.waiting.get(module)
        if value is not None:
            self.values[(kind, module)] = (int(stamp), value)
            self.router.update_waiting(now)
        decisions = []
        if kind != JOINT and self.router.on_heard(module, value, waiting, now):
            self._forget_unread()
            decisions.append(Back(module))
        return decisions + self._compute(now)

    def check(self, now):
        """The periodic check: routing around silent neighbours, and keep-alives."""
        decisions = self.router.check(now)
        if decisions:
            self._forget_unread()
            decisions += self._compute(now)
        return decisions + self._keepalives(now)

    def _missing(self, j):
        """Whether a value read from source ``j`` is not of this module's current state."""
        own = self.own[0]
        values = [self.values.get((kind, j)) for kind in self.router.kinds(j - self.i)]
        return any(value is None or value[0] < own for value in values)

    def _forget_unread(self):
        """The values of topics no longer read, dropped (the routing changed)."""
        for key in [key for key in self.values if key not in self.router.reads]:
            del self.values[key]

    def _keepalives(self, now):
        """The last value again (or a sign of life) on each blocked relay (one not yet sent for
        this module's current state: its reader waits for it) silent for
        ``KEEPALIVE * silence``."""
        decisions = []
        if self.own is None:
            return decisions
        for topic, (stamp, vector, sent_at) in list(self.last.items()):
            last = self.sent[topic]  # the stamp last sent: not yet of this state?
            if (last is None or last < self.own[0]) and now - sent_at >= KEEPALIVE * self.silence:
                self.last[topic] = (stamp, vector, now)
                decisions.append(Send(topic, stamp, vector, again=True))
        return decisions

    # the view -----------------------------------------------------------------------------
    def _part(self, key):
        return self.values.get(key)

    def _view(self, step):
        """``(stamp, vector)`` or None: what reaches this module from one side, composed
        through the dead modules passed there. ``step`` -1: ``G_i``, the goal relative to this
        joint (the goal itself when no live module is below); +1: ``E_{i+1}``, the effector
        relative to the next joint (zero beyond the tip)."""
        passed, source = self.router.walk(step)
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

    def _alignment_above(self):
        """``(stamp, (total, count))`` or None: ``T_{i+1}``, the alignment sum of the modules
        above in the frame of link i, composed through the dead modules passed there (with
        their views of the effector, as each would have); ``(0j, 0)`` beyond the tip."""
        passed, source = self.router.walk(+1)
        if 1 <= source <= self.n:
            part = self._part((ALIGNMENT_UP, source))
            if part is None:
                return None
            stamp, above = part[0], _sum(part[1])
            if passed:
                effector = self._part((EFFECTOR, source))
                if effector is None:
                    return None
                stamp, effector = min(stamp, effector[0]), effector[1]
        else:
            stamp, above, effector = FRESH, (0j, 0), self.tip
        for j in reversed(passed):  # from the source towards this module
            joint = self._part((JOINT, j))
            if joint is None:
                return None
            effector = self.up(effector, joint[1], self.lengths[j - 1])
            stamp, above = min(stamp, joint[0]), alignment_upstream(above, joint[1], effector,
                                                                    self.limit)
        return stamp, above

    def _alignment_below(self, own_sum, mine):
        """``(stamp, (total, count))`` or None: ``Z_i``, the chain's sum in the frame of link
        i - 1, from the live module below, composed through the dead ones passed; with no live
        module below, ``T_1`` composed up from this module's ``own_sum`` (``T_i``, stamped) and
        ``mine`` (``E_i``) through the held joints below, then turned back down to this one."""
        passed, source = self.router.walk(-1)
        if source >= 1:
            part = self._part((ALIGNMENT_DOWN, source))
            if part is None:
                return None
            stamp, below = part[0], _sum(part[1])
        else:
            if own_sum is None:
                return None
            (stamp, below), effector = own_sum, mine
            for j in passed:  # T_{i-1} .. T_1: up through the dead modules below
                joint = self._part((JOINT, j))
                if joint is None:
                    return None
                effector = self.up(effector, joint[1], self.lengths[j - 1])
                stamp, below = min(stamp, joint[0]), alignment_upstream(below, joint[1],
                                                                        effector, self.limit)
        for j in reversed(passed):  # from the source (or the base) towards this module
            joint = self._part((JOINT, j))
            if joint is None:
                return None
            stamp, below = min(stamp, joint[0]), alignment_downstream(below, joint[1])
        return stamp, below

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
            if stamp is not None and ((sent := self.sent[GOAL]) is None or stamp > sent):
                decisions.append(self._send(GOAL, stamp, self.down(goal[1], theta, length), now))
        if self.null:
            decisions += self._send_pose(now)
        if effector is None:
            return decisions
        mine = self.up(effector[1], theta, length)  # E_i
        total = None  # (stamp, Z_i), with alignment
        if self.alignment:  # sent before E_i: a reader composes T_{i-1} when E_i comes
            sends, total = self._relay_alignment(effector[0], mine, now)
            decisions += sends
        null = None  # ((stamp, s_i, j_i), (stamp, w) or None), with the null relay
        if self.null:  # sent before E_i, as the alignment sum
            sends, null = self._relay_null(effector[0], mine, now)
            decisions += sends
        if self.i > 1:
            stamp = self._usable([effector[0]])
            if stamp is not None and ((sent := self.sent[EFFECTOR]) is None or stamp > sent):
                decisions.append(self._send(EFFECTOR, stamp, mine, now))
        if goal is None:
            return decisions
        stamp = self._usable([goal[0], effector[0]])
        if stamp is None or (self.commanded is not None and stamp <= self.commanded):
            return decisions
        if total is not None and self._usable([total[0]]) is None:
            total = None  # lockstep: not of this state
        if self.alignment and self.strict and total is None:
            return decisions  # lockstep: the command waits for this state's Z_i
        if null is not None and (null[1] is None or self._usable([null[1][0]]) is None):
            null = (null[0], None)  # lockstep: w not of this state
        if self.null and self.strict and (null is None or null[1] is None):
            return decisions  # lockstep: the command waits for this state's w
        self.commanded, self.said = stamp, now
        no_view = (GOAL if math.hypot(*goal[1]) <= self.limit else
                   EFFECTOR if math.hypot(*mine) <= self.limit else None)
        extra = {}
        if self.alignment:
            extra = dict(goal=goal[1], effector=mine, alignment=None if total is None else
                         total[1], alignment_stamp=None if total is None else total[0])
        if null is not None:
            (_, share, column), weights = null
            extra.update(null=(share, column, None if weights is None else weights[1]),
                         null_stamp=None if weights is None else weights[0])
        decisions.append(Command(stamp, self.view(goal[1], mine, theta), goal[0], effector[0],
                                 no_view, **extra))
        return decisions

    def _pose_view(self):
        """``(stamp, pose)`` or None: this joint's pose (x, y, bearing) in base_link, from the
        live module below, composed through the dead ones passed (``BASE_POSE`` at the
        base)."""
        passed, source = self.router.walk(-1)
        if source >= 1:
            part = self._part((POSE, source))
            if part is None:
                return None
            stamp, pose = part
        else:
            stamp, pose = FRESH, BASE_POSE
        for j in reversed(passed):
            joint = self._part((JOINT, j))
            if joint is None:
                return None
            stamp, pose = min(stamp, joint[0]), pose_downstream(pose, joint[1],
                                                                self.lengths[j - 1])
        return stamp, pose

    def _send_pose(self, now):
        """The pose of the next joint, to module i + 1 (the null relay), when it advances."""
        pose = self._pose_view()
        if pose is None or self.i == self.n:
            return []
        stamp = self._usable([pose[0]])
        if stamp is None or ((sent := self.sent[POSE]) is not None and stamp <= sent):
            return []
        return [self._send(POSE, stamp, pose_downstream(pose[1], self.own[1],
                                                        self.lengths[self.i - 1]), now)]

    def _null_above(self):
        """``(stamp, partial)`` or None: the null relay's partial sums of the live modules
        above (``NULL_ZERO`` beyond the tip). A dead module's joint is braked: it adds nothing,
        and its sums pass it unchanged (its joint's state stamps them)."""
        passed, source = self.router.walk(+1)
        stamp, partial = FRESH, NULL_ZERO
        if 1 <= source <= self.n:
            part = self._part((NULL_UP, source))
            if part is None:
                return None
            stamp, partial = part
        stamp = self._passed_stamp(stamp, passed)
        return None if stamp is None else (stamp, partial)

    def _passed_stamp(self, stamp, passed):
        """``stamp`` of a value passed unchanged through the dead modules ``passed``, made
        no newer than their joints' states (None before each has one)."""
        for j in passed:
            joint = self._part((JOINT, j))
            if joint is None:
                return None
            stamp = min(stamp, joint[0])
        return stamp

    def _null_below(self, own):
        """``(stamp, w)`` or None: ``w = (M + lambda^2 I)^-1 b`` of the chain, from the live
        module below (through the dead ones passed, unchanged) or, with none below, from this
        module's own partial sums ``own`` = ``(stamp, partial)``: it is the lowest live
        module."""
        passed, source = self.router.walk(-1)
        if source >= 1:
            part = self._part((NULL_DOWN, source))
            if part is None:
                return None
            stamp, weights = part
        elif own is None:
            return None
        else:
            stamp, weights = own[0], null_weights(own[1])
        stamp = self._passed_stamp(stamp, passed)
        return None if stamp is None else (stamp, weights)

    def _relay_null(self, effector_stamp, mine, now):
        """The null relay (the secondary term, ``core.secondary``): ``(sends, ((stamp, s_i,
        j_i), (stamp, w) or None))``, or ``(sends, None)`` before this module's share can be
        composed. The pose goes down, the partial sums up (made with ``E_i`` = ``mine``,
        composed of a value stamped ``effector_stamp``), w down; the pose went down already
        (``_send_pose``)."""
        own_stamp, theta = self.own
        length = self.lengths[self.i - 1]
        decisions = []
        pose = self._pose_view()
        if pose is None:
            return decisions, None
        above = self._null_above()
        if above is None:
            return decisions, None
        stamp = self._usable([effector_stamp, above[0], pose[0]])
        if stamp is None:
            return decisions, None
        share, column, partial = module_null(pose[1], theta, length, mine, above[1], self.cost)
        if self.i > 1 and ((sent := self.sent[NULL_UP]) is None or stamp > sent):
            decisions.append(self._send(NULL_UP, stamp, partial, now))
        below = self._null_below((stamp, partial))
        if below is not None and self.i < self.n:
            down = self._usable([below[0]])
            if down is not None and ((sent := self.sent[NULL_DOWN]) is None or down > sent):
                decisions.append(self._send(NULL_DOWN, down, below[1], now))
        return decisions, ((stamp, share, column), below)

    def _relay_alignment(self, effector_stamp, mine, now):
        """The alignment relays: ``(sends, Z_i as (stamp, (total, count)) or None)``. ``T_i``
        goes up (made with ``E_i`` = ``mine``, composed of a value stamped
        ``effector_stamp``), ``Z_{i+1}`` down."""
        theta = self.own[1]
        decisions, own_sum = [], None  # own_sum: (stamp, T_i)
        above = self._alignment_above()
        if above is not None:
            stamp = self._usable([effector_stamp, above[0]])
            if stamp is not None:
                own_sum = (stamp, alignment_upstream(above[1], theta, mine, self.limit))
                if self.i > 1 and ((sent := self.sent[ALIGNMENT_UP]) is None or stamp > sent):
                    decisions.append(self._send(ALIGNMENT_UP, stamp, _wire(own_sum[1]), now))
        below = self._alignment_below(own_sum, mine)
        if below is not None and self.i < self.n:
            stamp = self._usable([below[0]])
            if stamp is not None and ((sent := self.sent[ALIGNMENT_DOWN]) is None
                                      or stamp > sent):
                decisions.append(self._send(ALIGNMENT_DOWN, stamp,
                                            _wire(alignment_downstream(below[1], theta)), now))
        return decisions, below

    def _send(self, topic, stamp, vector, now):
        self.sent[topic] = stamp
        self.last[topic] = (stamp, vector, now)
        return Send(topic, stamp, vector)
