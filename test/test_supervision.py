"""The launcher's supervision machine (``protocol.supervision``), driven by scripted events and a
fake clock: no processes, no DDS, no sleeps. Times are integer ns (``protocol.clock``)."""

import pytest

from mdc_ros.protocol import ALL_BRAKED, REACHED, RUNNING, RunVerdict, Summary
from mdc_ros.protocol.clock import SECOND, ns
from mdc_ros.protocol.supervision import (
    REJOIN_WAIT,
    Ended,
    Exited,
    Fault,
    GaveUp,
    Heard,
    Hold,
    Kill,
    Killed,
    Pending,
    Resolve,
    Respawn,
    Restarted,
    Started,
    Supervision,
    Tick,
    Unwatch,
    Watch,
    module_index,
)

N = 3
PROCESSES = ('physics', 'monitor', 'module_1', 'module_2', 'module_3')


def started(machine, at=0, names=PROCESSES):
    return machine.handle(Started(names, at))


def heard(at, braked=(), **answered):
    return Heard(braked_at=at, braked=frozenset(braked),
                 answered_at={int(k[1:]): t for k, t in answered.items()})


def joined(machine, at):
    """Every module heard driving its joint at ``at``: the decisions of that tick."""
    return machine.handle(Tick(at, heard=heard(at)))


def kinds(decisions, kind):
    return [d for d in decisions if isinstance(d, kind)]


def test_module_index_reads_only_module_names():
    assert module_index('module_12') == 12
    assert [module_index(n) for n in ('modules', 'module_x', 'physics', 'module_')] == [None] * 4


def test_every_module_joins_until_the_physics_drives_its_joint():
    machine = Supervision(N)
    out = started(machine)
    assert out == [Watch(1), Hold('module_1', Pending.JOINING), Watch(2),
                   Hold('module_2', Pending.JOINING), Watch(3), Hold('module_3', Pending.JOINING)]
    # /mdc/braked heard, but module_2 is still held: only 1 and 3 joined
    out = machine.handle(Tick(ns(0.5), heard=heard(ns(0.5), braked={2})))
    assert kinds(out, Resolve) == [Resolve('module_1', ns(0.5)), Resolve('module_3', ns(0.5))]
    assert kinds(out, Unwatch) == [Unwatch(1), Unwatch(3)]
    # nothing new heard: module_2 still waits; then its own answer tells it drives its joint
    assert machine.handle(Tick(ns(0.6), heard=heard(ns(0.5), braked={2}))) == []
    out = machine.handle(Tick(ns(0.7), heard=heard(ns(0.5), m2=ns(0.65))))
    assert out == [Unwatch(2), Resolve('module_2', ns(0.7))]
    assert machine.rejoining == {}


def test_the_container_joins_its_modules_at_once():
    machine = Supervision(N)
    out = started(machine, names=('physics', 'monitor', 'modules'))
    assert kinds(out, Hold) == [Hold(f'module_{k}', Pending.JOINING) for k in (1, 2, 3)]


def test_what_was_heard_before_the_start_is_no_rejoin():
    machine = Supervision(N)
    started(machine, at=ns(1.0))
    out = machine.handle(Tick(ns(1.5), heard=heard(ns(0.9), m1=ns(1.0))))
    assert out == []  # heard at or before the start: not yet


def test_a_scripted_fault_is_due_at_its_run_time_and_counted_as_scripted():
    machine = Supervision(N, faults=[(ns(2.0), 3), (ns(1.0), 2)])
    started(machine)
    joined(machine, ns(0.1))
    assert machine.faults_to_come == 2
    assert machine.handle(Tick(ns(5.0), run_time=None)) == []  # no state yet: no run time
    assert machine.handle(Tick(ns(5.1), run_time=ns(0.99))) == []
    out = machine.handle(Tick(ns(5.2), run_time=ns(1.0)))
    assert out == [Kill(2, 'module_2', ns(1.0))] and machine.faults_to_come == 1
    assert machine.handle(Killed('module_2', ns(5.2))) == [Fault(ns(5.2))]
    out = machine.handle(Exited('module_2', ns(5.25)))
    assert out == [Ended('module_2', True, None), Fault(ns(5.25)), Resolve('module_2', ns(5.25))]
    # the second fault: the launcher found module_3 not running, so sent nothing (no Killed)
    assert machine.handle(Tick(ns(9.0), run_time=ns(3.0))) == [Kill(3, 'module_3', ns(2.0))]
    assert machine.faults_to_come == 0
    out = machine.handle(Exited('module_3', ns(9.1)))
    assert out[0] == Ended('module_3', False, None)  # an end of its own: not scripted


def test_an_unexpected_death_is_a_fault_and_restarts_after_the_delay_held_until_then():
    machine = Supervision(N, respawn_delay=ns(1.0))
    started(machine)
    joined(machine, ns(0.1))
    out = machine.handle(Exited('monitor', ns(3.0)))
    assert out == [Ended('monitor', False, ns(1.0)), Fault(ns(3.0)), Resolve('monitor', ns(3.0)),
                   Hold('monitor', Pending.QUEUED)]
    assert machine.handle(Tick(ns(3.9))) == []
    assert machine.handle(Tick(ns(4.0))) == [Respawn('monitor')]
    assert machine.handle(Tick(ns(4.1))) == []  # once
    assert machine.handle(Restarted('monitor', ns(4.1))) == [Hold('monitor',
                                                                  Pending.RESTARTED)]
    # a restarted monitor rejoins at once (the verdict checks its summaries' age)
    assert machine.handle(Tick(ns(4.15))) == [Resolve('monitor', ns(4.15))]


def test_without_respawn_nothing_restarts():
    machine = Supervision(N)
    started(machine)
    out = machine.handle(Exited('module_1', ns(1.0)))
    assert out == [Ended('module_1', False, None), Fault(ns(1.0)), Unwatch(1),
                   Resolve('module_1', ns(1.0))]  # it was still joining: its reader goes
    joined(machine, ns(1.1))
    assert machine.handle(Tick(ns(100.0))) == [] and 'module_1' not in machine.up


def test_a_restarted_module_rejoins_when_heard_after_its_restart():
    machine = Supervision(N, respawn_delay=0)
    started(machine)
    joined(machine, ns(0.1))
    machine.handle(Exited('module_2', ns(2.0)))
    assert machine.handle(Tick(ns(2.0))) == [Respawn('module_2')]
    assert machine.handle(Restarted('module_2', ns(2.0))) == [
        Watch(2), Hold('module_2', Pending.RESTARTED)]
    # the physics brakes it (command_timeout) and keeps braking it: not rejoined
    assert machine.handle(Tick(ns(3.0), heard=heard(ns(2.5), braked={2}))) == []
    out = machine.handle(Tick(ns(4.0), heard=heard(ns(3.8))))  # released
    assert out == [Unwatch(2), Resolve('module_2', ns(4.0))]


def test_a_process_that_never_rejoins_is_given_up_after_rejoin_wait():
    machine = Supervision(N, respawn_delay=0)
    started(machine)
    joined(machine, ns(0.1))
    machine.handle(Exited('module_1', ns(1.0)))
    machine.handle(Tick(ns(1.0)))
    machine.handle(Restarted('module_1', ns(1.0)))
    assert machine.handle(Tick(ns(1.0) + REJOIN_WAIT)) == []
    out = machine.handle(Tick(ns(1.0) + REJOIN_WAIT + 1))
    assert out == [Unwatch(1), Resolve('module_1', ns(1.0) + REJOIN_WAIT + 1),
                   GaveUp('module_1', REJOIN_WAIT)]


def test_a_restarted_physics_rejoins_past_its_first_state_and_then_its_modules_join():
    machine = Supervision(N, respawn_delay=ns(0.5))
    started(machine)
    joined(machine, ns(0.1))
    out = machine.handle(Exited('physics', ns(2.0)))
    assert kinds(out, Hold) == [Hold('physics', Pending.QUEUED)]
    assert machine.handle(Tick(ns(2.5), run_time=ns(1.0), latest_key=1000)) == [
        Respawn('physics')]
    assert machine.handle(Restarted('physics', ns(2.5), first_key=1010)) == [
        Hold('physics', Pending.RESTARTED)]
    # only its first state so far (or the old physics' last ones)
    assert machine.handle(Tick(ns(3.0), latest_key=1010, heard=heard(ns(2.9)))) == []
    out = machine.handle(Tick(ns(3.1), latest_key=1020, heard=heard(ns(2.9))))
    assert out[0] == Resolve('physics', ns(3.1))
    # every module joins again, from the physics' restart on (heard at 2.9 > 2.5: next tick)
    assert kinds(out, Hold) == [Hold(f'module_{k}', Pending.JOINING_PHYSICS) for k in (1, 2, 3)]
    out = machine.handle(Tick(ns(3.2), latest_key=1030, heard=heard(ns(2.9), braked={1})))
    assert kinds(out, Resolve) == [Resolve('module_2', ns(3.2)), Resolve('module_3', ns(3.2))]


def test_a_restarted_container_makes_its_modules_join():
    machine = Supervision(N, respawn_delay=0)
    started(machine, names=('physics', 'monitor', 'modules'))
    joined(machine, ns(0.1))
    machine.handle(Exited('modules', ns(1.0)))
    assert machine.running_modules() == []
    machine.handle(Tick(ns(1.0)))
    machine.handle(Restarted('modules', ns(1.0)))
    out = machine.handle(Tick(ns(1.05), heard=heard(ns(0.1))))
    assert out[0] == Resolve('modules', ns(1.05))
    assert kinds(out, Hold) == [Hold(f'module_{k}', Pending.JOINING_CONTAINER) for k in (1, 2, 3)]


def test_not_an_event_is_a_named_error():
    with pytest.raises(TypeError, match='not a supervision event'):
        Supervision(N).handle('hold')


def test_the_verdict_hears_the_machine_a_kill_then_a_restart_then_the_goal():
    """The machine's verdict events, fed to ``RunVerdict`` as the launcher does."""
    machine, verdict = Supervision(N, faults=[(ns(1.0), 1)], respawn_delay=ns(0.5)), \
        RunVerdict(0.1)
    key = 0

    def carry_out(decisions):
        for d in decisions:
            if isinstance(d, Fault | Hold | Resolve):
                verdict.apply(d, latest_key=key)
            elif isinstance(d, Kill):
                carry_out(machine.handle(Killed(d.name, now)))
            elif isinstance(d, Respawn):
                carry_out(machine.handle(Restarted(d.name, now)))

    now = 0
    carry_out(started(machine))
    verdict.on_state(key, at_goal=True)
    while now < 10 * SECOND:
        now += ns(0.05)
        key += 10
        if now == ns(1.5):
            carry_out(machine.handle(Exited('module_1', now)))
        verdict.on_summary(Summary(key, live=N, reachable=True, settled=False, arrived=now))
        verdict.on_state(key, at_goal=now >= ns(3.0))
        carry_out(machine.handle(Tick(now, run_time=now, latest_key=key, heard=heard(now))))
        decision = verdict.decide(now, faults_to_come=machine.faults_to_come)
        if decision.verdict is not RUNNING:
            break
    assert decision.verdict is REACHED and now == ns(3.0)  # reached after the restart only
    assert ALL_BRAKED.value == 'all braked'
