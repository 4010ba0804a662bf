"""The launcher's supervision, ROS-free: the fault schedule, restarts, rejoins, and what the
verdict hears of them.

``Supervision.handle(event)`` takes what the launcher saw or did (``Started``, ``Exited``,
``Killed``, ``Restarted``, and a ``Tick`` with the run time and what the observer heard) and
returns what follows, in order: process actions (``Kill``, ``Respawn``, ``Watch``,
``Unwatch``), what to report (``Ended``, ``GaveUp``) and the verdict's events (``Fault``,
``Hold``, ``Resolve`` of ``protocol.verdict``). It owns no process, thread or timer; every time
is integer ns (monotonic, or run time where named so). The rules:

- a scripted fault (``at`` run time, module ``k``) is due once the latest state's run time
  reaches ``at``: ``Kill``; the launcher answers ``Killed`` if it sent the signal, and that
  process's end is then a scripted kill, any other end an unexpected one;
- every end is a ``Fault`` (the goal counts only once reached after it) and resolves what the
  process held; with restarts on, ``Respawn`` follows ``respawn_delay`` later, held until then;
- a running module is joining (held) until it is heard driving its joint: the physics does not
  brake it, and released it or heard its module answer after the (re)start; a restarted
  physics rejoined once a state newer than its first arrived, a restarted monitor or container
  at once; a restarted physics makes every running module join again, a restarted container
  the modules it hosts;
- nothing waits more than ``rejoin_wait`` after a (re)start: ``GaveUp``, resolved.
"""

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

from .clock import SECOND
from .verdict import Fault, Hold, Pending, Resolve

REJOIN_WAIT = 15 * SECOND
"""ns a (re)started process may take to rejoin before the run may end without it; a new
Python/rclpy process took 1-4 s on a loaded 2-core machine."""


class Role(enum.Enum):
    """What a supervised process is to the run, from its name."""

    PHYSICS = 'physics'
    MONITOR = 'monitor'
    CONTAINER = 'modules'  # a container process of modules (``hosts``)
    MODULE = 'module'  # module_K
    OTHER = 'other'


def module_name(k):
    return f'module_{k}'


def module_index(name):
    """K of the process name ``module_K``, or None for any other name."""
    prefix, _, k = name.partition('_')
    return int(k) if prefix == 'module' and k.isdigit() else None


def role_of(name, hosts=()):
    """The role of process ``name``; ``hosts`` names the container processes."""
    if module_index(name) is not None:
        return Role.MODULE
    if name in hosts:
        return Role.CONTAINER
    return next((r for r in Role if r.value == name and r not in (Role.MODULE, Role.CONTAINER)),
                Role.OTHER)


# events: what the launcher saw or did ------------------------------------------------------------
@dataclass(frozen=True)
class Started:
    """The run's processes were started at ``at``."""

    names: tuple
    at: int


@dataclass(frozen=True)
class Exited:
    """Process ``name`` was found ended at ``at``."""

    name: str
    at: int


@dataclass(frozen=True)
class Killed:
    """The launcher sent a ``Kill``'s SIGKILL to process ``name`` at ``at``."""

    name: str
    at: int


@dataclass(frozen=True)
class Restarted:
    """Process ``name`` was started again at ``at``; a physics' first state key is
    ``first_key``."""

    name: str
    at: int
    first_key: int | None = None


@dataclass(frozen=True)
class Heard:
    """What the observer heard that tells a module rejoined (monotonic ns)."""

    braked_at: int | None = None  # the last /mdc/braked
    braked: frozenset = frozenset()  # modules K whose joint the physics holds
    answered_at: Mapping = field(default_factory=dict)  # K -> its last command seen (Watch)


@dataclass(frozen=True)
class Tick:
    """Time passed: monotonic ``at``; ``run_time`` and ``latest_key`` of the latest state
    (None before state 0)."""

    at: int
    run_time: int | None = None
    latest_key: int | None = None
    heard: Heard = Heard()


# decisions: what follows -----------------------------------------------------------------------
@dataclass(frozen=True)
class Kill:
    """SIGKILL module ``k`` (``name``), scripted at run time ``at``, if it runs."""

    k: int
    name: str
    at: int


@dataclass(frozen=True)
class Respawn:
    """Start process ``name`` again (then tell ``Restarted``)."""

    name: str


@dataclass(frozen=True)
class Watch:
    """Read module ``k``'s commands: its answers tell that it rejoined (``Heard``)."""

    k: int


@dataclass(frozen=True)
class Unwatch:
    k: int


@dataclass(frozen=True)
class Ended:
    """Process ``name`` ended: by the schedule's kill or not; restarted ``restart_in`` ns
    later, or never (None)."""

    name: str
    scripted: bool
    restart_in: int | None


@dataclass(frozen=True)
class GaveUp:
    """``name`` did not rejoin within ``wait`` ns of its (re)start; the run no longer waits."""

    name: str
    wait: int


class Supervision:
    """The launcher's supervision of one run (see the module docstring).

    Parameters
    ----------
    n_modules : int
    faults : iterable of (int, int)
        The schedule: (run time ns, module K) pairs, in any order.
    respawn_delay : int or None
        ns from a process's end to its restart; None: no restarts.
    rejoin_wait : int
        ns a (re)started process may take to rejoin.
    hosts : mapping of str to tuple of int, optional
        Each container process's name -> the modules (1-based) it hosts; default, one
        container ``modules`` of every module (``--isolation threads``).
    """

    def __init__(self, n_modules, faults=(), respawn_delay=None, rejoin_wait=REJOIN_WAIT,
                 hosts=None):
        self.n_modules = n_modules
        self.hosts = ({Role.CONTAINER.value: tuple(range(1, n_modules + 1))} if hosts is None
                      else {name: tuple(run) for name, run in hosts.items()})
        self.schedule = sorted(faults)
        self.respawn_delay, self.rejoin_wait = respawn_delay, rejoin_wait
        self.up = set()  # names of the processes running
        self.killed = set()  # names SIGKILLed by the schedule, until their end
        self.queued = {}  # name -> monotonic ns its restart is due
        self.rejoining = {}  # name -> monotonic ns of its (re)start, until it rejoined
        self.physics_first = None  # first key of the restarted physics

    @property
    def faults_to_come(self):
        """Scripted faults not yet due."""
        return len(self.schedule)

    def role(self, name):
        return role_of(name, self.hosts)

    def running_modules(self, among=None):
        """Names of the modules whose process runs (a module process, or a container hosting
        it), of ``among`` (module indices; default every module)."""
        running = {k for name in self.up for k in self.hosts.get(name, ())}
        running |= {module_index(n) for n in self.up if role_of(n) is Role.MODULE}
        if among is not None:
            running &= set(among)
        return [module_name(k) for k in sorted(running)]

    def handle(self, event):
        """The decisions that follow ``event``, in order (a list)."""
        match event:
            case Started(names=names, at=at):
                self.up = set(names)
                return self._join(at, Pending.JOINING)
            case Exited(name=name, at=at):
                return self._exited(name, at)
            case Killed(name=name, at=at):
                self.killed.add(name)
                return [Fault(at)]
            case Restarted(name=name, at=at, first_key=first_key):
                self.up.add(name)
                self.rejoining[name] = at
                if self.role(name) is Role.PHYSICS:
                    self.physics_first = first_key
                k = module_index(name)
                return [*([Watch(k)] if k is not None else []), Hold(name, Pending.RESTARTED)]
            case Tick():
                return self._tick(event)
        raise TypeError(f'not a supervision event: {event!r}')

    # the rules ------------------------------------------------------------------------------
    def _join(self, since, why, among=None):
        """Every running module (of ``among``) joins (held) until it is heard, from ``since``
        on."""
        out = []
        for name in self.running_modules(among):
            if name not in self.rejoining:
                self.rejoining[name] = since
                out += [Watch(module_index(name)), Hold(name, why)]
        return out

    def _exited(self, name, at):
        self.up.discard(name)
        scripted = name in self.killed
        self.killed.discard(name)
        out = [Ended(name, scripted, self.respawn_delay), Fault(at)]
        if self.rejoining.pop(name, None) is not None and module_index(name) is not None:
            out.append(Unwatch(module_index(name)))
        out.append(Resolve(name, at))
        if self.respawn_delay is not None:
            self.queued[name] = at + self.respawn_delay
            out.append(Hold(name, Pending.QUEUED))
        return out

    def _tick(self, tick):
        out = []
        for name, due in list(self.queued.items()):
            if tick.at >= due:
                del self.queued[name]
                out.append(Respawn(name))
        while self.schedule and tick.run_time is not None and self.schedule[0][0] <= tick.run_time:
            at, k = self.schedule.pop(0)
            out.append(Kill(k, module_name(k), at))
        for name, since in list(self.rejoining.items()):
            rejoined = self._rejoined(name, since, tick)
            if not rejoined and tick.at - since <= self.rejoin_wait:
                continue
            del self.rejoining[name]
            k = module_index(name)
            out += [*([Unwatch(k)] if k is not None else []), Resolve(name, tick.at)]
            if not rejoined:
                out.append(GaveUp(name, self.rejoin_wait))
            elif self.role(name) is Role.PHYSICS:
                out += self._join(since, Pending.JOINING_PHYSICS)
            elif self.role(name) is Role.CONTAINER:
                out += self._join(since, Pending.JOINING_CONTAINER, self.hosts[name])
        return out

    def _rejoined(self, name, since, tick):
        role = self.role(name)
        if role is Role.PHYSICS:
            return tick.latest_key is not None and self.physics_first is not None \
                and tick.latest_key > self.physics_first
        if role is Role.MODULE:
            k, heard = module_index(name), tick.heard
            last = max((t for t in (heard.braked_at, heard.answered_at.get(k)) if t is not None),
                       default=None)
            return last is not None and last > since and k not in heard.braked
        return True  # the monitor (the verdict checks its summaries' age), the container (its
        # modules then join one by one)
