"""The runtime's QoS profiles, one per distinct profile, named by what it is for.

Every profile keeps the last ``depth`` samples and is reliable (a best-effort reader still
matches a reliable writer). ``mdc_ros.nodes.qos`` turns each into an rclpy ``QoSProfile``;
docs/ros.md ("Topics and QoS") says which topic uses which, and why.
"""

import enum
from dataclasses import dataclass


class Reliability(enum.StrEnum):
    RELIABLE = 'reliable'
    BEST_EFFORT = 'best_effort'


class Durability(enum.StrEnum):
    VOLATILE = 'volatile'
    TRANSIENT_LOCAL = 'transient_local'


@dataclass(frozen=True)
class Profile:
    """A QoS profile with keep-last history of ``depth`` samples."""

    reliability: Reliability
    durability: Durability
    depth: int


EVERY_SAMPLE = Profile(Reliability.RELIABLE, Durability.VOLATILE, 1000)
"""Every sample, with a deep history: states, commands and analyses, so that a reader outside
the loop (monitor, launcher, bag) that falls behind for up to 2.5 s at 400 states/s catches up."""
NEWEST_ONLY = Profile(Reliability.RELIABLE, Durability.VOLATILE, 1)
"""Only the newest sample counts: realtime readers of states and commands, and ``/clock``."""
LATCHED = Profile(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 1)
"""A value a late joiner gets at once: current goal, braked joints, a joint's own state, the
relays, ``/robot_description``."""
TOOLS_DEFAULT = Profile(Reliability.RELIABLE, Durability.VOLATILE, 10)
"""The standard tools' default (``ros2 topic pub``, RViz's tools, diagnostic_aggregator): the
goal read in, ``/diagnostics``."""
PROFILES = (EVERY_SAMPLE, NEWEST_ONLY, LATCHED, TOOLS_DEFAULT)
