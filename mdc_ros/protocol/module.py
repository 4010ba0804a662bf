"""The module side of the protocol: which joint states a module answers, and when the physics
counts as gone.

``StateGate`` is fed every usable joint state (its stamp, the monotonic arrival time, and in
realtime its age on the stamping clock) and the silence checks of a timer; it returns what
to do. It owns no timer, thread or lock: the module node calls it under its own lock.

Rules:

- a state stamped older than the last one answered is stale and skipped, unless the physics
  has been silent for ``command_timeout``: then it restarted, and its clock with it;
- realtime: a state older than ``command_timeout`` is late and skipped (answering it would
  drive the joint with a view of the past);
- no state for ``PHYSICS_SILENCE`` command timeouts: the physics is gone, said once per outage
  (in lockstep a physics with every joint braked steps once per ``command_timeout``: that is
  not silence); the next state ends the outage, and says after how long.
"""

from dataclasses import dataclass

PHYSICS_SILENCE = 2.0
"""command_timeouts without a joint state before the physics counts as gone."""


@dataclass(frozen=True)
class Gate:
    """What to do with one joint state: ``answer`` it or not; ``skipped`` names why not, with
    ``key`` to log each kind once; ``resumed_after`` is the outage it ends, s, or None."""

    answer: bool
    skipped: str = ''
    key: tuple = ()
    resumed_after: float | None = None


class StateGate:
    """One module's rules for the joint states it answers (see the module docstring)."""

    def __init__(self, command_timeout, realtime):
        self.timeout, self.realtime = command_timeout, realtime
        self.last_stamp = None  # s, of the last state answered
        self.arrival = None  # monotonic time it arrived
        self.lost = False  # the physics counts as gone

    def on_state(self, stamp, now, age=0.0):
        """A usable joint state stamped ``stamp`` s arrived at ``now``, ``age`` s old."""
        if self.last_stamp is not None:
            silent = now - self.arrival > self.timeout
            if stamp < self.last_stamp and not silent:
                return Gate(False, f'stamped {stamp:.9g} s, older than the last one answered '
                                   f'({self.last_stamp:.9g} s)', ('stale', stamp))
        if self.realtime and age > self.timeout:
            return Gate(False, f'stamped {stamp:.9g} s, {age:.3g} s old (command_timeout '
                               f'{self.timeout:g} s)', ('late',))
        resumed = now - self.arrival if self.lost else None
        self.last_stamp, self.arrival, self.lost = stamp, now, False
        return Gate(True, resumed_after=resumed)

    def check(self, now):
        """The silence so far, s, when it has just become an outage; else None."""
        if self.arrival is None or self.lost:
            return None
        silence = now - self.arrival
        if silence <= PHYSICS_SILENCE * self.timeout:
            return None
        self.lost = True
        return silence
