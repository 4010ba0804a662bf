"""A short restart soak (``tools/soak.py``): kill -9 modules and the physics, count deaf restarts.

The full soak (50 module and 20 physics kills, docs/reliability.md) takes minutes; this one
runs the same tool with 6 module kills and 2 physics kills on the default transport (loopback
UDP), and requires every restarted process to be heard again.
"""

import json
import subprocess
import sys

import pytest
from ros_helpers import ROOT, free_domain_id

pytestmark = pytest.mark.ros


def test_restarts_after_kill_9_are_never_deaf(tmp_path):
    out = tmp_path / 'soak'
    result = subprocess.run(
        [sys.executable, str(ROOT / 'tools' / 'soak.py'), '--module-kills', '6',
         '--physics-kills', '2', '--domain-id', str(free_domain_id()), '--out', str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=280,
    )
    print(result.stdout[-2000:], result.stderr[-2000:])
    summary = json.loads((out / 'soak.json').read_text())
    cycles = [json.loads(line) for line in (out / 'soak.jsonl').read_text().splitlines()]
    assert result.returncode == 0, result.stderr[-3000:]
    assert summary['transport'] == 'udp' and summary['errors'] == []
    assert (summary['module_kills'], summary['physics_kills'], summary['deaf']) == (6, 2, 0)
    assert len(cycles) == 8 and all(c['heard_after_s'] is not None for c in cycles)
    assert all(c['new_pid'] != c['old_pid'] for c in cycles)
    assert (out / 'soak.png').stat().st_size > 10_000
    # no live module braked: at most one brake per module kill (issue 21)
    assert summary['false_brakes'] == 0, summary['runtime_actions']
