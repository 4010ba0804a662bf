"""The run's verdict: reached, unreachable with joints locked, every joint braked, or running.

``RunVerdict`` is fed what the launcher observes (states, the monitor's summaries, faults,
restarts and rejoins, each with the monotonic time ``now``) and says, on ``decide(now)``, how
the run stands. The rules (docs/reliability.md, "Verdicts"):

- **reached**: a state within ``goal_tolerance`` (``core.goal_reached``) observed after the last
  fault, with nothing pending;
- **unreachable**: the monitor's summary says the goal is out of reach of the live joints and
  the arm has ``settled`` (``core.settled``), for ``SETTLED_FOR`` s in a row;
- **every joint braked**: the monitor's summary counts no live joint, for ``SETTLED_FOR`` s in
  a row: a fault state with its own exit code, never "settled";
- never a verdict from what was not observed: no "unreachable" and no "every joint braked"
  while anything is pending (a scripted fault to come, a restart queued, a restarted process
  not rejoined yet, the watchdog's grace of ``2 command_timeout`` after a fault), from a
  summary older than ``SUMMARY_MAX_AGE`` (a dead monitor's last word), from a summary that
  arrived before the last restart was resolved, or from one analysing a state older than the
  last physics restart.

Keys are the launcher's state keys (comparable, increasing along the run across physics
restarts).
"""

import math
from dataclasses import dataclass

RUNNING, REACHED, UNREACHABLE, ALL_BRAKED = 'running', 'reached', 'unreachable', 'all braked'
SETTLED_FOR = 2.0
"""s: an unreachable goal, or an arm with no live joint, ends the run after this long."""
SUMMARY_MAX_AGE = 1.0
"""s: an older summary (the monitor died or lags) supports no verdict."""


@dataclass(frozen=True)
class Summary:
    """What the monitor said of the state ``key`` (its ``mdc: stability`` status)."""

    key: object
    live: int
    reachable: bool
    settled: bool
    arrived: float  # monotonic


@dataclass(frozen=True)
class Decision:
    verdict: str
    reason: str
    pending: tuple = ()


class RunVerdict:
    """The launcher's verdict on a run (see the module docstring).

    Parameters
    ----------
    command_timeout : float
        s; after a fault the watchdog needs up to this to act, so nothing counts for
        ``2 command_timeout``.
    """

    def __init__(self, command_timeout, settled_for=SETTLED_FOR,
                 summary_max_age=SUMMARY_MAX_AGE):
        self.grace, self.settled_for, self.max_age = 2.0 * command_timeout, settled_for, \
            summary_max_age
        self.reached = None  # key of the first state within tolerance since the last fault
        self.summary = None
        self.fault_at, self.fault_key = -math.inf, None
        self.restart_key = None  # states and analyses before it are the old physics'
        self.resolved_at = -math.inf  # when the last pending restart was resolved
        self.pending = {}  # name -> why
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

    def on_fault(self, now, key=None):
        """A process ended or was killed at ``now``; ``key``: the latest state then."""
        self.fault_at, self.fault_key, self.reached = now, key, None

    def on_physics_restart(self, first_key):
        """The physics was restarted; its states have keys from ``first_key`` on."""
        self.restart_key, self.reached = first_key, None

    def hold(self, name, why):
        """A restart of ``name`` is pending (queued, or started and not rejoined)."""
        self.pending[name] = why

    def resolve(self, name, now):
        """``name`` rejoined (or the launcher stopped waiting for it)."""
        if self.pending.pop(name, None) is not None:
            self.resolved_at = now

    # the verdict ----------------------------------------------------------------------------
    def decide(self, now, faults_to_come=0):
        """How the run stands at ``now``; ``faults_to_come``: scripted faults not yet done."""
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
        return Decision(RUNNING, f'{reason} for {now - self.since[verdict]:.1f} s')

    def _reset(self):
        self.since = dict.fromkeys(self.since)
