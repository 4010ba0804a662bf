"""Does the chosen isolation fit this machine? The launcher's measured estimate, ROS-free.

The launcher feeds ``FitCheck`` what it measures of its own run (the CPU its children used, by
pid, and the states the physics sent) and gets, once, a line saying what the run needs and,
where that is more than the machine has, which option would fit. Nothing is guessed: the need
is the measured CPU scaled from the state rate achieved to the one asked for (the system's CPU
grows with its state rate). Times are integer ns (``protocol.clock``).
"""

from dataclasses import dataclass

from .clock import SECOND, seconds
from .report import Log, Severity

WINDOW = SECOND
"""ns of states over which the need is measured, from the first state on (at the slowest pace,
10 Hz, that is ``MIN_STATES``)."""
MIN_STATES = 10
"""States the window must hold: fewer tell nothing of a rate."""
HEADROOM = 0.9
"""The share of the machine's cores a run may need and still be said to fit (the rest: the
launcher, the observer, the system's own load)."""


@dataclass(frozen=True)
class Sample:
    """What the launcher measured at ``at`` (monotonic ns): ``cpu`` ns of CPU its children
    used since they started, ``states`` the physics sent since the first."""

    at: int
    cpu: int
    states: int


def option_for(isolation, cores, modules):
    """The option that would fit better, or None where no other isolation would."""
    if isolation == 'process' and modules > 1:
        return '--isolation containers'
    if isolation == 'threads' and cores > 1 and modules > 1:
        return '--isolation containers'
    return None


class FitCheck:
    """One run's estimate: ``sample(Sample)`` from the first state on; after ``WINDOW`` it
    returns one ``Log`` (INFO where the run fits, WARN where it cannot keep its state rate
    here, with the option that would), then nothing more.

    Parameters
    ----------
    modules : int
    isolation : str
        ``process``, ``threads`` or ``containers`` (``containers`` containers).
    rate : float
        The state rate asked for, Hz.
    cores : int
        The cores this machine gives the run.
    containers : int
    """

    def __init__(self, modules, isolation, rate, cores, containers=0):
        self.modules, self.isolation, self.rate = modules, isolation, rate
        self.cores, self.containers = cores, containers
        self.first = None
        self.done = False

    def sample(self, sample):
        """The decisions after ``sample``: ``[]`` or one ``Log``."""
        if self.done:
            return []
        if self.first is None:
            self.first = sample
            return []
        span = sample.at - self.first.at
        states = sample.states - self.first.states
        if span < WINDOW or states < MIN_STATES:
            return []
        self.done = True
        used = (sample.cpu - self.first.cpu) / span  # cores, on average over the window
        achieved = states / seconds(span)
        needed = used * self.rate / achieved
        what = self.what()
        measured = (f'measured {used:.2f} cores at {achieved:.0f} states/s over '
                    f'{seconds(span):.0f} s')
        if needed <= HEADROOM * self.cores:
            return [Log(Severity.INFO, f"{what} need about {needed:.1f} of this machine's "
                                       f'{self.cores} cores at {self.rate:g} Hz ({measured})')]
        option = option_for(self.isolation, self.cores, self.modules)
        advice = (f': {option}' if option else
                  ': lower --state-rate, or --topology global (fewer messages per state)')
        return [Log(Severity.WARN, f'{what} need about {needed:.1f} cores at {self.rate:g} Hz '
                                   f'here ({measured}); this machine has {self.cores}{advice}; '
                                   'meanwhile the states are paced to what the modules answer')]

    def what(self):
        n = self.modules
        if self.isolation == 'process':
            return f'{n} module processes (and the physics and monitor)'
        k = 1 if self.isolation == 'threads' else self.containers
        return (f'{n} modules in {k} container{"s" if k != 1 else ""} (and the physics and '
                'monitor)')
