"""The launcher's estimate of what a run needs on this machine (``protocol.fit``): scripted
samples, no processes."""

from mdc_ros.protocol.clock import SECOND
from mdc_ros.protocol.fit import WINDOW, FitCheck, Sample
from mdc_ros.protocol.report import Severity


def run(check, cores_used, states_per_s, seconds=4):
    """Samples of a run using ``cores_used`` cores at ``states_per_s``, once per 0.5 s."""
    out = []
    for k in range(2 * seconds + 1):
        t = k * SECOND // 2
        out += check.sample(Sample(t, round(cores_used * t), round(states_per_s * t / SECOND)))
    return out


def test_process_modules_that_need_more_cores_than_there_are_are_told_the_containers():
    # 24 processes using both cores at 10 states/s: at 100 Hz they would need about 20 cores
    [log] = run(FitCheck(24, 'process', 100.0, cores=2), cores_used=2.0, states_per_s=10.0)
    assert log.level is Severity.WARN
    assert log.text.startswith('24 module processes (and the physics and monitor) need about '
                               '20.0 cores at 100 Hz here (measured 2.00 cores at 10 states/s')
    assert 'this machine has 2: --isolation containers' in log.text


def test_a_run_that_fits_says_so_once_and_then_nothing():
    check = FitCheck(24, 'containers', 100.0, cores=2, containers=2)
    [log] = run(check, cores_used=0.9, states_per_s=100.0)
    assert log.level is Severity.INFO
    assert log.text.startswith("24 modules in 2 containers (and the physics and monitor) need "
                               "about 0.9 of this machine's 2 cores at 100 Hz")
    assert run(check, cores_used=5.0, states_per_s=1.0) == []  # said once


def test_containers_that_do_not_fit_are_told_what_else_would():
    [log] = run(FitCheck(121, 'containers', 100.0, cores=2, containers=2), 2.0, 40.0)
    assert log.level is Severity.WARN and 'need about 5.0 cores' in log.text
    assert log.text.endswith('lower --state-rate, or --topology global (fewer messages per '
                             'state); meanwhile the states are paced to what the modules answer')
    [log] = run(FitCheck(24, 'threads', 100.0, cores=4), 1.0, 20.0)
    assert 'in 1 container ' in log.text and '--isolation containers' in log.text


def test_nothing_before_the_window_or_without_states():
    check = FitCheck(6, 'process', 100.0, cores=2)
    assert check.sample(Sample(0, 0, 0)) == []
    assert check.sample(Sample(WINDOW - 1, SECOND, 300)) == []
    assert check.sample(Sample(WINDOW, SECOND, 5)) == []  # too few states to tell a rate
    assert not check.done
