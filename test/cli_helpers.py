"""Helpers for the tests that use the standard tools: a colcon workspace of the checkout, and the
official ROS 2 command-line tools (``ros2 launch|run|topic|param|...``) driving it.

The tools are ``ros2`` on PATH (a full ROS install) or else ``../shared/ros2-tools`` (the
official wheels) installed into a venv of the test session; without either the tests that need
them are skipped, with the reason. Every ``ros2`` process runs in the test's own ROS domain with
discovery on localhost, and is reaped by pid.
"""

import os
import shutil
import signal
import subprocess
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import psutil
from ros_helpers import ROOT, kill_pids, process_tree, ros_env, wait_until

SHARED_TOOLS = ROOT.parent / 'shared' / 'ros2-tools'
COLCON = Path(sys.executable).parent / 'colcon'
DAEMON_BASE_PORT = 11511
"""ros2cli's daemon listens on 127.0.0.1, port 11511 + ROS_DOMAIN_ID (ros2cli.daemon)."""


# the colcon workspace ------------------------------------------------------------------------
def source_files():
    """The checkout's files as git sees them (tracked, and new ones not ignored)."""
    listed = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=ROOT,
                            capture_output=True, text=True, check=True).stdout.split('\n')
    return [name for name in listed if name and (ROOT / name).is_file()]


def build_workspace(ws):
    """Copy the checkout to ``ws/src/mdc_ros`` and ``colcon build`` it there (so colcon never
    crawls ``.venv`` or writes into the checkout); the workspace ``ws``."""
    for name in source_files():
        target = ws / 'src' / 'mdc_ros' / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, target)
    build = subprocess.run([str(COLCON), 'build', '--base-paths', 'src', '--packages-select',
                            'mdc_ros'], cwd=ws, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert 'Finished <<< mdc_ros' in build.stdout
    return ws


def package_prefix(ws):
    """The install prefix of mdc_ros in workspace ``ws`` (an AMENT_PREFIX_PATH entry)."""
    return ws / 'install' / 'mdc_ros'


# the tools ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Tools:
    """Where the ``ros2`` command is, and the AMENT_PREFIX_PATH entries it needs besides a
    workspace's (its own packages, and the prefix of the rclpy wheels)."""

    ros2: Path
    prefixes: tuple


def find_tools(scratch):
    """The tools, or a one-line reason why there are none (a str).

    ``ros2`` on PATH comes first, with the AMENT_PREFIX_PATH of this environment. Else the
    wheels of ``SHARED_TOOLS`` go into a venv in ``scratch``: it sees this venv's packages
    (rclpy, the message packages) through a ``.pth`` file. The ROS wheels find their libraries
    through the LD_LIBRARY_PATH this process was started with (their bootstrapper sets it at
    interpreter start for sys.prefix, which the new venv's is not), inherited by the tools.
    """
    found = shutil.which('ros2')
    if found:
        prefixes = tuple(p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(':') if p)
        return Tools(Path(found), prefixes)
    install = SHARED_TOOLS / 'install'
    if not install.is_file():
        return f'no ros2 on PATH and no {SHARED_TOOLS} (the official ROS 2 CLI wheels)'
    venv = scratch / 'ros2-tools-venv'
    subprocess.run([sys.executable, '-m', 'venv', str(venv)], check=True, timeout=120)
    ours = sysconfig.get_paths()['purelib']
    theirs = subprocess.run([str(venv / 'bin' / 'python'), '-c',
                             'import sysconfig; print(sysconfig.get_paths()["purelib"])'],
                            capture_output=True, text=True, check=True).stdout.strip()
    (Path(theirs) / 'mdc-main-venv.pth').write_text(f'import site; site.addsitedir({ours!r})\n')
    done = subprocess.run([str(install), str(venv)], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return Tools(venv / 'bin' / 'ros2', (str(venv), sys.prefix))


class Ros2:
    """The ``ros2`` command in one ROS domain, for the package built in workspace ``ws``.

    ``run(*args)`` runs a command to its end (a CompletedProcess); ``start(*args)`` starts one
    (a Popen, its output in a file of ``scratch``), reaped by ``close``. ``start_daemon``
    starts the ros2 daemon of this domain (param and topic commands without a type ask it for
    the graph), stopped by ``close``.
    """

    def __init__(self, tools, ws, domain, scratch):
        self.tools, self.domain, self.scratch = tools, domain, scratch
        env = ros_env(domain)
        env.pop('PYTHONPATH', None)  # mdc_ros from the workspace, as `. install/setup.sh` has it
        prefix = package_prefix(ws)
        site = prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}'
        env['PYTHONPATH'] = str(site / 'site-packages')
        env['AMENT_PREFIX_PATH'] = ':'.join([str(prefix), *tools.prefixes])
        env['ROS_LOG_DIR'] = str(scratch / 'ros-log')
        env['TMPDIR'] = str(scratch)  # launch_ros writes its parameter files there
        env['PYTHONFAULTHANDLER'] = '1'  # a process sent SIGABRT writes every thread's stack
        self.env = env
        self.started = []  # (Popen, psutil.Process of its tree, seen while it ran)
        self.daemon = None

    def command(self, *args):
        return [str(self.tools.ros2), *map(str, args)]

    def run(self, *args, timeout=60):
        return subprocess.run(self.command(*args), env=self.env, capture_output=True,
                              text=True, timeout=timeout, stdin=subprocess.DEVNULL)

    def start(self, *args, name='ros2'):
        path = self.scratch / f'{name}.out'
        with open(path, 'wb') as out:
            process = subprocess.Popen(self.command(*args), env=self.env, stdout=out,
                                       stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                       preexec_fn=default_sigint)
        process.out_path = path
        self.started.append((process, {}))
        return process

    def remember(self, process):
        """``process``'s descendants now (psutil.Process), also kept for ``close``."""
        tree = next(seen for p, seen in self.started if p is process)
        now = process_tree(process.pid)
        tree.update({p.pid: p for p in now})
        return now

    def start_daemon(self):
        port = DAEMON_BASE_PORT + self.domain
        assert not listener(port), f'a ros2 daemon already serves domain {self.domain}'
        started = self.run('daemon', 'start')
        assert started.returncode == 0, started.stdout + started.stderr
        self.daemon = wait_until(lambda: listener(port), 20, 'the ros2 daemon')

    def close(self):
        for process, seen in self.started:
            seen.update({p.pid: p for p in process_tree(process.pid)})
            kill_pids([process])
            kill_pids(list(seen.values()))
        if self.daemon is not None:
            self.run('daemon', 'stop', timeout=30)
            kill_pids([self.daemon])  # if it is still there


def listener(port):
    """The psutil.Process listening on TCP ``port`` of this host, or None."""
    for connection in psutil.net_connections(kind='tcp'):
        if (connection.laddr and connection.laddr.port == port and connection.pid
                and connection.status == psutil.CONN_LISTEN):
            return psutil.Process(connection.pid)
    return None


def default_sigint():
    """In a child before exec: SIGINT back to its default, as a terminal's foreground job has it.
    A test session started in the background of a shell without job control (``make test &``
    in a script) ignores SIGINT, and its children inherit that; ``ros2 launch`` installs no
    SIGINT handler of its own (launch reads the signal from Python's wakeup fd), so it would
    ignore Ctrl-C for ever. Our nodes and ``mdc-launch`` set their own handlers."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt(process, timeout):
    """SIGINT ``process`` (a Popen) as Ctrl-C would, and wait for its end: its exit code. One
    still running after ``timeout`` is sent SIGABRT, which makes Python write every thread's
    stack to its output (``PYTHONFAULTHANDLER``), and the wait fails with the timeout."""
    process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
        process.wait(10)
        raise
