"""A module's fit to the arm's configuration (``interface.arm``), ROS-free: when it can
configure, with which defaults, and when it is refused.

A module node hands ``ArmFit`` the values it was given (its parameter overrides), whether it
runs in a container and so shares its process, then feeds it ``start``, each ``/mdc/arm`` text
(``on_arm``) and the values it declared (``declared``), and carries out what each returns:
``Wait``, ``Configure``, ``Configured``, ``Unconfigure``, ``Refuse`` and ``Log``. A module
given ``NEEDED`` (or hosted by a container, which reads the arm for it) configures at once and is
refused when an arm it contradicts comes, mid-run too; one given fewer waits for the arm and
takes from it every value it was not given, then checks what it was given against it.
"""

import enum
from dataclasses import dataclass

from ..interface.arm import ARM_TOPIC, MUST_AGREE, NEEDED, SHOWN, arm_values, contradictions
from ..interface.params import MODULE, TABLE, ConfigError, check
from ..interface.process import EXIT_BAD_CONFIG
from ..interface.topics import NAMESPACE
from .report import Log, Severity

WAITING = (f"waiting for the arm's configuration on {NAMESPACE}/{ARM_TOPIC} (started without "
           'n_modules or lengths: it takes what it was not given from there)')
"""Why a module started without ``interface.arm.NEEDED`` cannot configure yet."""


class Fit(enum.Enum):
    """Where a module stands with the arm."""

    STARTING = 'starting'  # before ``start``, or configuring at once
    WAITING = 'waiting'  # for an arm to take its values from (until ``declared``)
    CONFIGURED = 'configured'  # checked against every arm that comes
    REFUSED = 'refused'  # for good: nothing more changes it


@dataclass(frozen=True)
class Wait:
    """Module ``index`` cannot configure yet: ``configure`` fails with ``reason``."""

    index: int
    reason: str


@dataclass(frozen=True)
class Configure:
    """Declare the module's parameters, ``defaults`` (``{name: value}``, the arm's; None: the
    table's) for those it was not given, and feed what was declared to ``ArmFit.declared``."""

    defaults: dict | None


@dataclass(frozen=True)
class Configured:
    """Its values passed: set the module up with ``config`` (``params.check``'s namespace)."""

    config: object


@dataclass(frozen=True)
class Unconfigure:
    """Take the module back to unconfigured: ``deactivate`` if it is active, then ``cleanup``
    if it is inactive."""


@dataclass(frozen=True)
class Refuse:
    """Module ``index`` is refused for ``reason``: unconfigured from now on, ``configure`` and
    every parameter change fail with it; ``exit_code`` not None: its process ends with that
    code (``interface.process.EXIT_BAD_CONFIG``)."""

    index: int
    reason: str
    exit_code: int | None = None


def misfit(differ):
    """The refusal of a module whose values ``differ`` (``interface.arm.contradictions``)."""
    return (f'{"; ".join(differ)}: this module does not fit the arm ({NAMESPACE}/{ARM_TOPIC}); '
            "start it with the arm's values, or without n_modules and lengths to take them all")


class ArmFit:
    """One module's fit to the arm. ``given``: ``{name: value}`` of what it was started with;
    ``in_container``: hosted by a container (which reads the arm and hands it to ``on_arm``,
    and whose process a refused module does not end).

    ``start`` and ``declared`` raise ``ConfigError`` where the module's own values fail at start
    with ``autostart`` (its process or container ends with exit code 2, as any bad parameter at
    start does); everything else a module refuses is a ``Refuse``.
    """

    def __init__(self, given, in_container=False):
        self.given = dict(given)
        self.in_container = in_container
        self.autostart = self.given.get('autostart', TABLE['autostart'].default)
        self.state = Fit.STARTING
        self.arm = None  # the arm's values it configures with (``Configure``)
        self.config = None  # once configured

    def start(self):
        """Configure at once, or wait for the arm (after checking what it was given)."""
        if self.in_container or set(NEEDED) <= set(self.given):
            return [Configure(None)]
        index = self.given.get('index', TABLE['index'].default)
        try:  # what it was given must pass on its own already
            check({name: self.given[name] for name in MODULE if name in self.given})
        except ConfigError as error:
            if self.autostart:
                raise
            return self.refuse(f'configuration refused: {error}', index)
        self.state = Fit.WAITING
        return [Wait(index, WAITING), Log(Severity.INFO, WAITING)]

    def on_arm(self, text):
        """``/mdc/arm``'s ``text``: waiting, configure with its values; configured, refused
        where its own values contradict it. A text that cannot be read is said while waiting
        and passed over once configured."""
        if self.state not in (Fit.WAITING, Fit.CONFIGURED):
            return []
        try:
            arm = arm_values(text, SHOWN)
        except ConfigError as error:
            if self.state is Fit.WAITING:
                return [Log(Severity.ERROR, f'{ARM_TOPIC}: {error}; still waiting for one to use')]
            return []
        if self.state is Fit.WAITING:
            self.arm = arm
            return [Configure(arm)]
        differ = contradictions({name: getattr(self.config, name) for name in MUST_AGREE}, arm)
        if not differ:
            return []
        return [Unconfigure(), *self.refuse(f'configuration refused: {misfit(differ)}',
                                            self.config.index)]

    def declared(self, values):
        """The module's values as ``Configure`` declared them (``{name: value}``, unchecked):
        checked, and what it was given checked against the arm it configures with."""
        try:
            if self.arm is not None:
                own = check({name: values[name] for name in MUST_AGREE if name in self.given})
                differ = contradictions(vars(own), self.arm)
                if differ:
                    raise ConfigError(misfit(differ))
            config = check(values)
        except ConfigError as error:
            if self.autostart and self.arm is None:
                raise
            return self.refuse(f'configuration refused: {error}', values['index'])
        self.state, self.config = Fit.CONFIGURED, config
        return [Configured(config)]

    def refuse(self, reason, index):
        self.state = Fit.REFUSED
        ends = self.autostart and not self.in_container
        return [Log(Severity.ERROR, f'{reason}; configure fails until the node is started with '
                                    'parameters that pass'),
                Refuse(index, reason, EXIT_BAD_CONFIG if ends else None)]
