"""What a state machine asks its node to say: a log line (``Log``) or a status (``Report``).

The node maps them onto its logger and onto diagnostic_msgs/DiagnosticStatus.
"""

import enum
from dataclasses import dataclass


class Severity(enum.Enum):
    """A log line's severity."""

    INFO = 'info'
    WARN = 'warn'
    ERROR = 'error'


class Health(enum.Enum):
    """A status report's level (DiagnosticStatus' OK, WARN, ERROR)."""

    OK = 'ok'
    WARN = 'warn'
    ERROR = 'error'


@dataclass(frozen=True)
class Log:
    """Log ``text`` at ``level``."""

    level: Severity
    text: str


@dataclass(frozen=True)
class Report:
    """A status: its ``level``, a one-line ``message`` and ``values``, ``(key, text)`` pairs."""

    level: Health
    message: str
    values: tuple


def plural(count, word, many=None):
    """``'1 module'``, ``'3 modules'``: ``count`` and ``word`` in the form the count takes
    (``many``, or ``word`` + s)."""
    return f'{count} {word if count == 1 else many or word + "s"}'
