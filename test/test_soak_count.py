"""The restart soak's count of false brakes (``tools/soak.py``, ``false_brakes``), on scripted
physics logs: each module kill accounts for one brake of its joint, between the kill and its
restart's first command heard; every other brake is false."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tools'))
pytest.importorskip('rclpy')  # else importing the tool re-runs it in .venv
soak = pytest.importorskip('soak')

KILL = dict(kind='module', index=2, killed_epoch=100.0, restart_s=1.0, heard_after_s=0.5,
            deaf=False)
"""Module 2 killed at epoch 100 s, restarted at 101 s and heard at 101.5 s."""


def false_brakes(tmp_path, *brakes, results=(KILL,)):
    """``false_brakes`` over a physics log with a brake of joint j at each (epoch, j)."""
    (tmp_path / 'physics.log').write_text(''.join(
        f'[WARN] [{t:.6f}] [mdc.physics]: joint_{j} braked at state {k}: module_{j} command is '
        f'0.251 s old (silence limit 0.25 s)\n' for k, (t, j) in enumerate(brakes)))
    return soak.false_brakes(tmp_path, list(results))


def test_the_brake_of_a_kill_is_not_false(tmp_path):
    assert false_brakes(tmp_path, (100.25, 2)) == []


def test_a_second_brake_of_the_killed_joint_is_false_even_before_its_restart_is_heard(tmp_path):
    # its last answer, applied late, released it once more (the physics no longer does that)
    assert false_brakes(tmp_path, (100.25, 2), (100.8, 2)) == [(100.8, 2)]


def test_a_brake_after_the_restart_was_heard_is_false(tmp_path):
    assert false_brakes(tmp_path, (100.25, 2), (101.6, 2)) == [(101.6, 2)]  # no grace after it


def test_a_brake_of_another_joint_or_without_a_kill_is_false(tmp_path):
    assert false_brakes(tmp_path, (100.25, 3), (99.0, 2)) == [(99.0, 2), (100.25, 3)]


def test_two_kills_of_one_module_account_for_a_brake_each(tmp_path):
    again = dict(KILL, killed_epoch=110.0)
    assert false_brakes(tmp_path, (100.25, 2), (110.25, 2), results=(KILL, again)) == []
