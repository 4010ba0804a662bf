"""The run's verdict: reached, unreachable with joints locked, every joint braked, or running.

``RunVerdict`` is fed what the launcher observes (states, the monitor's summaries) and what its
supervision decides (``Fault``, ``Hold``, ``Resolve``, from ``protocol.supervision``), each time
in integer ns of the monotonic clock, and says on ``decide(now)`` how the run stands
(docs/reliability.md, "Verdicts"):

- ``REACHED``: a state within ``goal_tolerance`` (``core.goal_reached``) observed after the last
  fault, with nothing pending;
- ``UNREACHABLE``: the monitor's summary says the goal is out of reach of the live joints and
  the arm has ``settled`` (``core.settled``), for ``SETTLED_FOR`` in a row;
- ``ALL_BRAKED``: the summary counts no live joint, for ``SETTLED_FOR`` in a row;
- never a verdict from what was not observed: none but ``RUNNING`` while anything is pending (a
  scripted fault to come, a held restart, the watchdog's grace of ``2 command_timeout`` after a
  fault), from a summary older than ``SUMMARY_MAX_AGE``, from one that arrived before the last
  restart was resolved, or from one analysing a state older than the last physics restart.

Keys are the launcher's state keys: integer ns, increasing along the run across physics
restarts.
"""

import enum
import math
from dataclasses import dataclass

from .clock import SECOND, ns, seconds


class Verdict(enum.Enum):
    RUNNING = 'running'
    REACHED = 'reached'
    UNREACHABLE = 'unreachable'
    ALL_BRAKED = 'all braked'


RUNNING, REACHED, UNREACHABLE, ALL_BRAKED = (Verdict.RUNNING, Verdict.REACHED, Verdict.UNREACHABLE,
                                          Verdict.ALL_BRAKED)
SETTLED_FOR = 2 * SECOND
"""ns: an unreachable goal, or an arm with no live joint, ends the run after this long."""
SUMMARY_MAX_AGE = SECOND
"""ns: an older summary (the monitor died or lags) supports no verdict."""


class Pending(enum.StrEnum):
    """Why a process holds the verdict (shown in the status line's ``pending:``)."""

    JOINING = 'joining'
    QUEUED = 'restart queued'
    RESTARTED = 'restarted, not rejoined'
    JOINING_PHYSICS = 'joining the restarted physics'
    JOINING_CONTAINER = 'joining the restarted modules'


@dataclass(frozen=True)
class Summary:
    """What the monitor said of the state ``key`` (its ``mdc: stability`` status)."""

    key: int
    live: int
    reachable: bool
    settled: bool
    arrived: int  # monotonic ns


@dataclass(frozen=True)
class Fault:
    """A process ended or was killed at ``at``: nothing observed before counts."""

    at: int


@dataclass(frozen=True)
class Hold:
    """No verdict but running until ``name`` is resolved."""

    name: str
    why: Pending


@dataclass(frozen=True)
class Resolve:
    """``name`` rejoined at ``at`` (or the launcher stopped waiting for it)."""

    name: str
    at: int


@dataclass(frozen=True)
class Decision:
    verdict: Verdict
    reason: str
    pending: tuple = ()


class RunVerdict:
    """The launcher's verdict on a run (see the module docstring).

    Parameters
    ----------
    command_timeout : float
        s; after a fault the watchdog needs up to this to act, so nothing counts for
        ``2 command_timeout``.
    settled_for, summary_max_age : int
        ns.
    """

    def __init__(self, command_timeout, settled_for=SETTLED_FOR,
                 summary_max_age=SUMMARY_MAX_AGE):
        self.grace = ns(2.0 * command_timeout)
        self.settled_for, self.max_age = settled_for, summary_max_age
        self.reached = None  # key of the first state within tolerance since the last fault
        self.summary = None
        self.fault_at, self.fault_key = -math.inf, None
        self.restart_key = None  # states and analyses before it are the old physics'
        self.resolved_at = -math.inf  # when the last pending restart was resolved
        self.pending = {}  # name -> Pending
        self.since = {ALL_BRAKED: None, UNREACHABLE: None}

    # events -------------------------------------------------------------------------------
    def on_state(self, key, at_goal):
        """A state ``key`` observed; ``at_goal`` = ``core.goal_reached`` of its effector."""
        if self.reached is None and at_goal and self._current(key):
            self.reached = key

    def on_summary(self, summary):
        self.summary = summary

    def on_goal(self):
        """A new goal: what was reached was the old one."""
        self.reached = None

    def on_physics_restart(self, first_key):
        """The physics was restarted; its states have keys from ``first_key`` on."""
        self.restart_key, self.reached = first_key, None

    def apply(self, event, latest_key=None):
        """A supervision event; ``latest_key``: the latest state's key when it happened."""
        match event:
            case Fault(at=at):
                self.fault_at, self.fault_key, self.reached = at, latest_key, None
            case Hold(name=name, why=why):
                self.pending[name] = why
            case Resolve(name=name, at=at):
                if self.pending.pop(name, None) is not None:
                    self.resolved_at = at
            case _:
                raise TypeError(f'not a supervision event: {event!r}')

    # the verdict ----------------------------------------------------------------------------
    def decide(self, now, faults_to_come=0):
        """How the run stands at ``now`` (ns); ``faults_to_come``: scripted faults not done."""
        pending = [f'{why}: {name}' for name, why in sorted(self.pending.items())]
        if faults_to_come:
            pending.append(f'{faults_to_come} scripted fault(s) to come')
        if now - self.fault_at < self.grace:
            pending.append('the watchdog acting on a fault')
        if pending:
            self._reset()
            return Decision(RUNNING, 'pending', tuple(pending))
        if self.reached is not None:
            return Decision(REACHED, 'goal reached')
        s = self.summary
        if s is None or not self._current(s.key) or now - s.arrived > self.max_age \
                or s.arrived <= self.resolved_at:
            self._reset()
            return Decision(RUNNING, 'no current analysis')
        if s.live == 0:
            return self._hold_for(ALL_BRAKED, now, 'every joint braked: no module answers')
        if not s.reachable and s.settled:
            return self._hold_for(UNREACHABLE, now, 'settled short of an unreachable goal')
        self._reset()
        return Decision(RUNNING, 'moving')

    def _current(self, key):
        return ((self.restart_key is None or key >= self.restart_key)
                and (self.fault_key is None or key > self.fault_key))

    def _hold_for(self, verdict, now, reason):
        for other in self.since:
            if other != verdict:
                self.since[other] = None
        if self.since[verdict] is None:
            self.since[verdict] = now
        if now - self.since[verdict] >= self.settled_for:
            return Decision(verdict, reason)
        return Decision(RUNNING, f'{reason} for {seconds(now - self.since[verdict]):.1f} s')

    def _reset(self):
        self.since = dict.fromkeys(self.since)
