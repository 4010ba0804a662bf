"""Process supervision: start a node process, stop and reap processes, the DDS transport.

``stop_processes`` is the one stop-and-reap routine of the project: the launcher stops its
children with it, the bench harness its process groups, and the tests what they started. It
signals by pid only (never by name), SIGINT first, then SIGTERM, then SIGKILL, waiting for each
step with psutil's ``wait_procs``.

The transport (``transport_env``): ``udp`` (default) keeps every participant on loopback UDP with
no shared memory; ``shm`` is Fast DDS' default on one host (shared memory beside UDP). Shared
memory is what makes a restart after kill -9 go deaf now and then on Fast DDS 2.14
(docs/reliability.md, "Transport"), and its segments outlive a killed process: the launcher
notes the segments its children map (``ShmSegments``) and removes, at exit, those no live
process maps any more.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import psutil

TRANSPORTS = ('udp', 'shm')
STOP_STEPS = ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0))
"""(signal, seconds to wait for the processes to end) in order."""
SHM = Path('/dev/shm')
FASTDDS_SHM = ('fastrtps_', 'sem.fastrtps_')
"""How Fast DDS 2.14 names its shared-memory files (segments, port locks, their mutexes)."""


def stop_processes(targets, steps=STOP_STEPS):
    """Stop ``targets`` and reap them; ``{pid: returncode}``.

    A target is a subprocess.Popen, a psutil.Process or a pid. Prefer the first two for a
    process that may have ended long ago: psutil refuses to signal a pid the kernel has given
    to another process since, a bare pid cannot tell. Each step sends its signal to every target
    still running and waits up to its time for them with ``psutil.wait_procs``. A Popen keeps
    its returncode (a killed one: ``-signal``).
    """
    popens = {t.pid: t for t in targets if isinstance(t, subprocess.Popen)}
    running = []
    for target in targets:
        if isinstance(target, psutil.Process):
            running.append(target)
            continue
        pid = target.pid if isinstance(target, subprocess.Popen) else int(target)
        if pid in popens and popens[pid].poll() is not None:
            continue
        try:
            running.append(psutil.Process(pid))
        except psutil.NoSuchProcess:
            pass
    codes = {}
    for sig, grace in steps:
        if not running:
            break
        for proc in running:
            try:
                proc.send_signal(sig)
            except psutil.NoSuchProcess:
                pass
        gone, running = psutil.wait_procs(running, timeout=grace)
        codes.update({proc.pid: proc.returncode for proc in gone})
    for pid, popen in popens.items():
        if popen.returncode is None:
            if codes.get(pid) is not None:  # psutil reaped it: hand the code to the Popen
                popen.returncode = codes[pid]
            else:
                popen.wait(5.0)
        codes[pid] = popen.returncode
    return codes


# the DDS transport -----------------------------------------------------------------------------
UDP_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<!-- mdc_ros: UDPv4 only, no shared memory{where} (written by mdc_ros.launch.supervisor) -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>mdc_udp</transport_id>
        <type>UDPv4</type>{whitelist}
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="mdc_udp" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports><transport_id>mdc_udp</transport_id></userTransports>
        <builtin>
          <discovery_config>
            <!-- 30 announcements 0.1 s apart (Fast DDS: 5): processes started together are
                 still importing rclpy during the first five, and then met only at the periodic
                 announcement 3 s later (docs/benchmarks.md, "Start and restart") -->
            <initialAnnouncements>
              <count>30</count>
              <period><sec>0</sec><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""
LOOPBACK = """
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>"""


PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def transport_env(env, transport, directory, network=False):
    """A copy of the environment ``env`` that puts every process of a run on ``transport``;
    the Fast DDS profile it needs is written into ``directory``.

    ``udp``: a default participant profile with one UDPv4 transport and no built-in ones (so no
    shared memory), whitelisted to 127.0.0.1 unless ``network``, under
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``. Not ``LOCALHOST``: for that range the Jazzy rmw
    adds a shared-memory and an unrestricted UDP transport to whatever the profile says
    (measured: 4 port files and 2 data segments mapped per process). Discovery is multicast on
    the loopback interface, so it needs no list of peers however many participants there are;
    a process with the standard ``LOCALHOST`` setting (``ros2 topic echo``) still talks to them.
    ``shm``: Fast DDS' own default (shared memory beside UDP).
    """
    env = {k: v for k, v in env.items() if k not in PROFILE_VARIABLES}
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy, conflicts with the range
    if transport == 'shm':
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET' if network else 'LOCALHOST'
        return env
    path = Path(directory) / ('fastdds-udp.xml' if network else 'fastdds-udp-loopback.xml')
    path.write_text(UDP_PROFILE.format(where='' if network else ', loopback only',
                                       whitelist='' if network else LOOPBACK))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    # Fast DDS 2.14 reads FASTRTPS_DEFAULT_PROFILES_FILE, 3.x the FASTDDS_ one
    env.update(dict.fromkeys(PROFILE_VARIABLES, str(path)))
    return env


def check_no_shared_memory(pid=None):
    """Raise RuntimeError when process ``pid`` (this one by default) maps Fast DDS shared
    memory: the UDP profile was not loaded (a wrong path, a bad file), and the process runs on
    Fast DDS' defaults instead, shared memory and every interface."""
    mapped = sorted(p for p in shm_mappings(os.getpid() if pid is None else pid)
                    if os.path.basename(p).startswith(FASTDDS_SHM))
    if mapped:
        raise RuntimeError(f'the UDP transport profile was not loaded: this process maps '
                           f'shared memory {mapped[:3]}')


def shm_mappings(pid):
    """The /dev/shm files process ``pid`` maps (empty when it is gone or unreadable)."""
    try:
        with open(f'/proc/{pid}/maps') as maps:
            return {line.split(None, 5)[5].strip() for line in maps
                    if len(line.split(None, 5)) == 6 and line.split(None, 5)[5].startswith(
                        str(SHM) + '/')}
    except OSError:
        return set()


class ShmSegments:
    """The shared-memory segments our own processes mapped, removed once nobody maps them.

    ``note(pids)`` adds what those processes map now (call it now and then: a SIGKILLed process
    can no longer be asked); ``clean()`` unlinks every noted file that still exists and that no
    live process on this machine maps, and returns how many it removed. Files of other users'
    processes are never noted, so never removed.
    """

    def __init__(self):
        self.paths = set()

    def note(self, pids):
        for pid in pids:
            self.paths |= {p for p in shm_mappings(pid)
                           if os.path.basename(p).startswith(FASTDDS_SHM)}

    def clean(self):
        left = {p for p in self.paths if os.path.exists(p)}
        if not left:
            return 0
        for proc in psutil.process_iter():
            left -= shm_mappings(proc.pid)
            if not left:
                return 0
        removed = 0
        for path in left:
            try:
                os.unlink(path)
                removed += 1
            except OSError:
                pass
        return removed


# one node process ----------------------------------------------------------------------------
class Child:
    """One node process the launcher started (it stops only these, by pid)."""

    def __init__(self, name, module, ros_args, log_dir, env, args=(), node_name=True,
                 append=False):
        self.name = name
        self.module, self.ros_args = module, list(ros_args)
        self.args, self.node_name = list(args), node_name
        self.log_path = log_dir / f'{name}.log'
        rename = ['-r', f'__node:={name}'] if node_name else []  # a container names its nodes
        self.command = [sys.executable, '-m', f'mdc_ros.nodes.{module}', *args, '--ros-args',
                        *rename, '-r', '__ns:=/mdc', *ros_args]
        self.exit = None  # the launcher's record of its end
        with open(self.log_path, 'ab' if append else 'wb') as log:  # a restart appends
            self.process = subprocess.Popen(
                self.command, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                env=env, process_group=0,  # a terminal's Ctrl-C reaches the launcher only
            )

    @property
    def pid(self):
        return self.process.pid

    @staticmethod
    def cause(code):
        """Why it ended: 'killed by SIGKILL' or 'exited with code 1'."""
        if code is None:
            return 'still running'
        if code < 0:
            return f'killed by {signal.Signals(-code).name}'
        return f'exited with code {code}'

    def log_tail(self, lines=8):
        try:
            text = self.log_path.read_text(errors='replace').strip().splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])
