"""Two hosts on one machine: two network namespaces and a veth pair between them.

The fault tests (``test/test_two_hosts.py``) and the bench's ``hosts-2`` system run DDS between
``<tag>a`` (10.231.0.1) and ``<tag>b`` (10.231.0.2): UDPv4 only, each side whitelisted to its own
address, unicast discovery to the two addresses (no multicast, no shared memory, nothing leaves
the pair). Creating namespaces needs root (CAP_NET_ADMIN) and iproute2; without them
``NetnsUnavailable`` says which is missing.
"""

import os
import random
import shutil
import subprocess
import time
from pathlib import Path

FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>veth_only</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>{own}</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="mdc_two_hosts" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports><transport_id>veth_only</transport_id></userTransports>
        <builtin>
          <initialPeersList>
{peers}
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""
PEER = '            <locator><udpv4><address>{}</address></udpv4></locator>'


class NetnsUnavailable(RuntimeError):
    """This machine (or this user) may not create network namespaces."""


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check,
                          timeout=10)


class Netns:
    """Two namespaces ``<tag>a`` and ``<tag>b``, a veth pair between them, one address each.

    ``exec_prefix(side)`` is the command prefix that runs a program inside a side; ``env(side,
    domain)`` its environment (the Fast DDS profile of that side, discovery beyond localhost).
    ``link(up)`` cuts and restores the pair. ``close`` deletes both namespaces (the veth pair goes
    with them); it is safe to call twice.
    """

    SUBNET = '10.231.0.{}/24'

    def __init__(self, tmp_path, tag=None):
        if shutil.which('ip') is None:
            raise NetnsUnavailable('iproute2 (the ip command) is not installed')
        self.tag = tag or f'mdc{os.getpid() % 10000}x{random.randrange(1000)}'
        self.names = {'a': f'{self.tag}a', 'b': f'{self.tag}b'}
        self.addresses = {'a': '10.231.0.1', 'b': '10.231.0.2'}
        self.veth = {'a': f'{self.tag}va'[:15], 'b': f'{self.tag}vb'[:15]}
        self.created = []
        self.profiles = {}
        try:
            for side in ('a', 'b'):
                result = _ip('netns', 'add', self.names[side], check=False)
                if result.returncode != 0:
                    raise NetnsUnavailable(f'ip netns add is not permitted here: '
                                           f'{result.stderr.strip()}')
                self.created.append(self.names[side])
            _ip('link', 'add', self.veth['a'], 'netns', self.names['a'], 'type', 'veth',
                'peer', 'name', self.veth['b'], 'netns', self.names['b'])
            for side in ('a', 'b'):
                ns = self.names[side]
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
                _ip('-n', ns, 'addr', 'add', self.SUBNET.format(self.addresses[side][-1]),
                    'dev', self.veth[side])
                _ip('-n', ns, 'link', 'set', self.veth[side], 'up')
                other = self.addresses['b' if side == 'a' else 'a']
                path = Path(tmp_path) / f'fastdds-{side}.xml'
                path.write_text(FASTDDS_PROFILE.format(
                    own=self.addresses[side],
                    peers='\n'.join(PEER.format(a) for a in (self.addresses[side], other)),
                ))
                self.profiles[side] = path
        except BaseException:
            self.close()
            raise

    def operstate(self, side):
        """The kernel's operational state of one end of the pair: 'UP', 'DOWN', ..."""
        result = _ip('-n', self.names[side], '-br', 'link', 'show', 'dev', self.veth[side])
        return result.stdout.split()[1]

    def wait_ready(self, timeout=10.0):
        """Wait until both ends of the pair are operationally UP (0.5-1 s after it is set up
        here). A Fast DDS participant created before that finds no whitelisted interface ("All
        whitelist interfaces were filtered out": 25 of 32 participants started at once did) and
        never matches anything over the pair."""
        deadline = time.monotonic() + timeout
        while not all(self.operstate(side) == 'UP' for side in ('a', 'b')):
            if time.monotonic() > deadline:
                raise RuntimeError(f'the veth pair of {self.tag} is not up after {timeout:g} s')
            time.sleep(0.05)

    def exec_prefix(self, side):
        return ['ip', 'netns', 'exec', self.names[side]]

    def env(self, side, domain):
        env = dict(os.environ)
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
                   FASTRTPS_DEFAULT_PROFILES_FILE=str(self.profiles[side]),
                   FASTDDS_DEFAULT_PROFILES_FILE=str(self.profiles[side]),
                   PYTHONUNBUFFERED='1')
        for name in ('MDC_LAUNCHER_PID', 'ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY'):
            env.pop(name, None)
        return env

    def link(self, up):
        """Bring the veth pair up or down (both ends). Returns the epoch at which the link
        changed: a veth pair loses its carrier with its first end down, and has it again once
        both ends are up."""
        moments = []
        for side in ('a', 'b'):
            _ip('-n', self.names[side], 'link', 'set', self.veth[side], 'up' if up else 'down')
            moments.append(time.time())
        return moments[-1] if up else moments[0]

    def close(self):
        for name in reversed(self.created):
            _ip('netns', 'del', name, check=False)
        self.created = []
