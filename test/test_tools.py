"""The scripts in tools/ run from the system's Python too: they re-run themselves in .venv."""

import os
import subprocess
import sys

import pytest
from ros_helpers import ROOT


@pytest.mark.parametrize(('script', 'usage'), [('launch.py', 'usage: mdc-launch'),
                                               ('soak.py', 'usage: soak.py')])
def test_a_tool_runs_from_the_system_python(script, usage):
    base = getattr(sys, '_base_executable', sys.executable)  # the interpreter outside .venv
    env = {k: v for k, v in os.environ.items() if k not in ('PYTHONPATH', 'VIRTUAL_ENV')}
    result = subprocess.run([base, str(ROOT / 'tools' / script), '--help'], cwd='/', env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(usage)
