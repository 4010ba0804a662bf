"""The launcher's contract with the processes it starts: the exit code of a refused
configuration, and dying with the launcher."""

import ctypes
import os
import signal
import sys

EXIT_BAD_CONFIG = 2
"""Exit code of a process (a node, or ``mdc-launch``) that refuses its configuration."""
PARENT_ENV = 'MDC_LAUNCHER_PID'
"""Set by the launcher: the child dies with that process (``PR_SET_PDEATHSIG``)."""
PR_SET_PDEATHSIG = 1


def die_with_launcher():
    """When started by ``mdc-launch``, get SIGTERM if it dies, even by SIGKILL (Linux)."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith('linux'):
        return
    libc = ctypes.CDLL('libc.so.6', use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != int(parent):  # the launcher died before prctl took effect
        sys.exit(1)
