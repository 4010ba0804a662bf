"""The environment of the ROS processes of one run, kept apart from every other run on the
host: a ROS domain no local process uses, and the runtime's default transport.

The bench harness and the tests start their systems with these.
"""

import os
import random
import tempfile

import psutil

from ..interface.process import PARENT_ENV
from .supervisor import transport_env

DOMAINS = range(1, 102)
"""The ROS_DOMAIN_IDs handed out: 1..101, whose RTPS ports stay below the ephemeral range."""
_profile_dir = None


def domain_busy(domain):
    """True when a UDP port of the domain's RTPS range (7400 + 250 d ...) is bound here."""
    low = 7400 + 250 * domain
    try:
        connections = psutil.net_connections(kind='udp')
    except psutil.Error:
        return False
    return any(low <= c.laddr.port < low + 250 for c in connections if c.laddr)


def free_domain(exclude=()):
    """A random ROS_DOMAIN_ID of ``DOMAINS``, not in ``exclude``, that no local process uses.

    Raises
    ------
    RuntimeError
        If every one is excluded or in use.
    """
    candidates = [d for d in DOMAINS if d not in exclude]
    random.SystemRandom().shuffle(candidates)
    for domain in candidates:
        if not domain_busy(domain):
            return domain
    raise RuntimeError(f'no free ROS domain id in {DOMAINS.start}..{DOMAINS.stop - 1}')


def ros_env(domain, profile_dir=None):
    """The environment of every ROS process of one run (and of a probe in this process): its
    domain, and the runtime's default transport (loopback UDP, no shared memory; its profile
    is written into ``profile_dir``, by default one temporary folder of this process). It is
    not the child of a launcher (no ``PARENT_ENV``)."""
    global _profile_dir
    if profile_dir is None:
        _profile_dir = _profile_dir or tempfile.mkdtemp(prefix='mdc-dds-')
        profile_dir = _profile_dir
    env = transport_env(os.environ, 'udp', profile_dir)
    env.update(ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    env.pop(PARENT_ENV, None)
    return env
