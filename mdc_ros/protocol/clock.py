"""Time in the protocol: integer nanoseconds, one type for stamps and for the monotonic clock.

Converted only at the edges: a node reads ``time.monotonic_ns()`` and a message's stamp
(``nodes.common.ns_of``), and turns a duration into seconds only to print or publish it.

>>> ns(0.25), seconds(250_000_000)
(250000000, 0.25)
"""

SECOND = 1_000_000_000
"""ns in a second."""


def ns(value_s):
    """``value_s`` seconds as integer ns (rounded)."""
    return round(value_s * SECOND)


def seconds(value_ns):
    """``value_ns`` ns as float seconds."""
    return value_ns / SECOND
