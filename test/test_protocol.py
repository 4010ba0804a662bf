"""The ROS-free protocol core, driven by scripted event sequences and a fake clock.

No DDS, no sleeps: every scenario of docs/reliability.md is a list of events (answers, ticks,
states, summaries, faults, restarts) at chosen times, and the test reads the decisions.
"""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mdc_ros.protocol import (
    ALL_BRAKED,
    BRAKED,
    JOINING,
    LATE,
    LIVE,
    REACHED,
    RUNNING,
    SETTLED_FOR,
    UNREACHABLE,
    Advance,
    Brake,
    Late,
    Lockstep,
    Paced,
    Pacer,
    Publish,
    Realtime,
    Refused,
    Release,
    RunVerdict,
    StateGate,
    Summary,
)
from mdc_ros.protocol.clock import ns, seconds
from mdc_ros.protocol.verdict import Fault, Hold, Pending, Resolve
from mdc_ros.protocol.watchdog import (
    KEEP_UP,
    PACE_WINDOW,
    RATE_STEP,
    SHED,
    STALL,
    STARTUP_SETTLE,
    TURNAROUND_FACTOR,
    WARMUP_TIMEOUTS,
)

ROOT = Path(__file__).resolve().parents[1]
N, TIMEOUT, JOIN, STARTUP, PERIOD = 4, 0.25, 10.0, 30.0, 0.005


def kinds(decisions):
    return [type(d).__name__ for d in decisions]


class Barrier:
    """A ``Lockstep`` and the node around it: carries out Publish and Advance like the physics
    node (the next state's key is the step number) and keeps a fake clock."""

    def __init__(self, n=N, join_timeout=JOIN):
        self.now = 0.0
        self.lockstep = Lockstep(n, TIMEOUT, join_timeout, STARTUP, PERIOD, self.now)
        self.step = 0
        self.log = []  # (time, decision)
        self.applied = []  # the commands of every step taken

    def carry_out(self, decisions):
        for d in decisions:
            self.log.append((self.now, d))
            if isinstance(d, Advance):
                self.applied.append(d.commands.copy())
                self.step += 1
                self.lockstep.published(self.step, self.now)
            elif isinstance(d, Publish):
                self.lockstep.published(self.step, self.now)
        return decisions

    def run(self, until, ready=True, answers=None):
        """Tick every PERIOD until ``until``; ``answers(step, now)`` -> [(module, key, cmd)]
        delivered right after each tick."""
        while self.now < until - 1e-12:
            self.now = round(self.now + PERIOD, 9)
            self.carry_out(self.lockstep.tick(self.now, ready, [ready] * self.lockstep.n))
            for i, key, command in (answers(self.step, self.now) if answers else []):
                self.answer(i, key, command)

    def answer(self, i, key, command=0.1):
        return self.carry_out(self.lockstep.on_answer(i, key, command, self.now))

    def start(self):
        self.run(STARTUP_SETTLE + 2 * PERIOD)
        assert self.log[-1][1] == Publish() and self.step == 0

    def brakes(self):
        return [(t, d.index) for t, d in self.log if isinstance(d, Brake)]


def every(live):
    """Answers: each module in ``live`` answers every state at once with command i + 1."""
    answered = set()

    def answers(step, _now):
        out = [(i, step, float(i + 1)) for i in live if (i, step) not in answered]
        answered.update((i, step) for i in live)
        return out
    return answers


# lockstep ----------------------------------------------------------------------------------------
def test_state_0_waits_for_every_endpoint_then_settles():
    barrier = Barrier()
    barrier.run(5.0, ready=False)
    assert barrier.log == []  # not matched: nothing goes out
    barrier.run(5.0 + STARTUP_SETTLE + 2 * PERIOD, ready=True)
    assert kinds(d for _, d in barrier.log) == ['Publish']
    assert barrier.log[0][0] == pytest.approx(5.0 + STARTUP_SETTLE, abs=2 * PERIOD)


def test_a_module_absent_at_startup_timeout_starts_braked_and_the_rest_run():
    barrier = Barrier()
    present = [True, True, False, True]
    while barrier.lockstep.started_at is None:
        barrier.now += PERIOD
        barrier.carry_out(barrier.lockstep.tick(barrier.now, False, present))
    assert barrier.now == pytest.approx(STARTUP, abs=2 * PERIOD)
    assert [d.index for _, d in barrier.log if isinstance(d, Brake)] == [2]
    barrier.run(barrier.now + 0.1, answers=every([0, 1, 3]))
    assert barrier.step >= 10 and all(c[2] == 0.0 for c in barrier.applied)


def test_every_module_answering_steps_the_world_with_their_commands():
    barrier = Barrier()
    barrier.start()
    barrier.run(1.0, answers=every(range(N)))
    assert barrier.step > 100 and not barrier.brakes()
    np.testing.assert_array_equal(barrier.applied[-1], [1.0, 2.0, 3.0, 4.0])


@pytest.mark.parametrize('k', range(N))
@pytest.mark.parametrize('at_step', [1, 2, 37])
def test_a_module_killed_at_any_step_is_braked_after_command_timeout(k, at_step):
    # (one that never answered state 0 is joining: see the join_timeout test)
    barrier = Barrier()
    barrier.start()
    alive = every(range(N))
    dead_from = {}

    def answers(step, now):
        if step >= at_step:
            dead_from.setdefault('t', now)
            return [a for a in alive(step, now) if a[0] != k]
        return alive(step, now)

    barrier.run(3.0, answers=answers)
    [(t, index)] = barrier.brakes()
    assert index == k
    assert TIMEOUT - PERIOD < t - dead_from['t'] <= TIMEOUT + 2 * PERIOD  # tick resolution
    assert barrier.step > at_step + 50  # the others carry on
    assert all(c[k] == 0.0 for c in barrier.applied[at_step:])  # held from its kill on


def test_a_restarted_module_is_waited_for_again_and_released_by_its_answer():
    barrier = Barrier()
    barrier.start()
    barrier.run(0.5, answers=every(range(N)))
    barrier.run(1.5, answers=every([0, 2, 3]))  # module 2 (index 1) dies
    assert barrier.lockstep.status[1] == BRAKED
    # the new process answers an old state first: not applied, but it is alive
    refused = barrier.answer(1, barrier.step - 3)
    assert kinds(refused) == ['Refused'] and barrier.lockstep.returning[1]
    step = barrier.step
    barrier.run(barrier.now + 0.1, answers=every([0, 2, 3]))
    assert barrier.step == step  # the current state now waits for it
    decisions = barrier.answer(1, barrier.step)
    assert kinds(decisions) == ['Release', 'Advance']
    assert barrier.lockstep.status[1] == LIVE


def test_a_braked_module_heard_again_then_silent_stays_braked_without_a_second_brake():
    # a campaign run: a restarted module's first answer was stale, so the next state waited for
    # it; it did not answer that within command_timeout. The joint was braked all along: the
    # barrier stops waiting and says no new brake (the log's second "braked" for the same
    # joint left the fault tests' replay holding it after its release)
    barrier = Barrier()
    barrier.start()
    barrier.run(0.5, answers=every(range(N)))
    barrier.run(1.5, answers=every([0, 2, 3]))  # module 2 (index 1) dies
    assert barrier.brakes() == [(barrier.brakes()[0][0], 1)]
    barrier.answer(1, barrier.step - 3)  # stale: waited for again
    step = barrier.step
    barrier.run(barrier.now + TIMEOUT + 3 * PERIOD, answers=every([0, 2, 3]))
    assert [index for _, index in barrier.brakes()] == [1]  # no second brake
    assert barrier.lockstep.status[1] == BRAKED and not barrier.lockstep.returning[1]
    assert barrier.step > step  # the others carry on without it
    decisions = barrier.answer(1, barrier.step)
    assert kinds(decisions)[0] == 'Release' and barrier.lockstep.status[1] == LIVE


def test_an_answer_to_an_older_state_is_never_applied_to_a_newer_one():
    barrier = Barrier()
    barrier.start()
    barrier.run(0.2, answers=every(range(N)))
    step = barrier.step
    for i in range(1, N):
        barrier.answer(i, step, 5.0)
    late = barrier.answer(0, step - 1, 99.0)  # module 1 answers the previous state, late
    assert isinstance(late[0], Refused) and barrier.step == step
    barrier.answer(0, step, 7.0)
    np.testing.assert_array_equal(barrier.applied[-1], [7.0, 5.0, 5.0, 5.0])
    assert barrier.lockstep.stale == 1


def test_a_restarted_physics_waits_for_modules_joining_one_by_one_slowly():
    # the scenario of issue 11: every module answers its first state 1.1-4.4 s after state 0
    barrier = Barrier()
    barrier.start()
    join_at = {0: 1.1, 1: 2.2, 2: 3.3, 3: 4.4}
    joined = set()

    def answers(step, now):
        joined.update(i for i, t in join_at.items() if now >= t)
        return every(sorted(joined))(step, now)

    barrier.run(6.0, answers=answers)
    assert not barrier.brakes()  # joining is not dead
    assert all(s == LIVE for s in barrier.lockstep.status)
    resends = [t for t, d in barrier.log if d == Publish(again=True)]
    assert len(resends) >= 4 / (TIMEOUT + PERIOD) - 2  # state 0 again every command_timeout
    first_step = next(t for t, d in barrier.log if isinstance(d, Advance))
    assert first_step == pytest.approx(4.4, abs=2 * PERIOD)  # eq. 1: nobody moved before
    assert barrier.step > 100


def test_a_joining_module_that_never_answers_is_braked_after_join_timeout():
    barrier = Barrier(join_timeout=2.0)
    barrier.start()
    started = barrier.now
    barrier.run(4.0, answers=every([0, 1, 3]))
    [(t, index)] = barrier.brakes()
    assert index == 2 and 2.0 < t - started <= 2.0 + 2 * PERIOD
    [reason] = [d.reason for _, d in barrier.log if isinstance(d, Brake)]
    assert reason == 'module_3 never answered within join_timeout 2 s'
    assert barrier.step > 100  # the others then run


def test_a_stall_of_the_physics_judges_nobody_and_gives_command_timeout_from_its_return():
    barrier = Barrier()
    barrier.start()
    barrier.run(1.0, answers=every(range(N)))
    barrier.now += 0.6  # the physics was stopped (SIGSTOP, or a starved machine)
    decisions = barrier.carry_out(barrier.lockstep.tick(barrier.now, True, None))
    assert kinds(decisions) == ['Stalled'] and decisions[0].gap == pytest.approx(0.6)
    resumed = barrier.now
    # the answers queued meanwhile arrive only now, late: still not braked
    barrier.run(resumed + TIMEOUT - 0.01)
    assert not barrier.brakes()
    barrier.run(resumed + 1.0, answers=every(range(N)))
    assert not barrier.brakes()


def test_a_short_tick_delay_is_no_stall():
    barrier = Barrier()
    barrier.start()
    barrier.now += PERIOD + STALL * 0.9
    assert barrier.lockstep.tick(barrier.now, True, None) == []


def test_every_module_dead_the_held_arm_steps_once_per_command_timeout():
    barrier = Barrier()
    barrier.start()
    barrier.run(0.5, answers=every(range(N)))
    step = barrier.step
    barrier.run(3.5)
    assert len(barrier.brakes()) == N
    assert all(barrier.lockstep.braked())
    steps = [t for t, d in barrier.log if isinstance(d, Advance) and t > 0.5]
    assert np.all(np.diff(steps[1:]) == pytest.approx(TIMEOUT + PERIOD, abs=PERIOD))
    assert all(np.all(c == 0.0) for c in barrier.applied[step:])


def test_a_slow_machine_is_waited_for_longer_and_a_dead_module_is_still_braked():
    # the machine gets slower step by step: every module answers each state later, up to 0.4 s
    # after it went out, longer than command_timeout. Nobody is braked: the limit follows the
    # turnarounds. When module 2 then dies it is braked after the adapted limit
    # (TURNAROUND_FACTOR x 0.4 s), not never
    barrier = Barrier()
    barrier.start()
    out = {}

    def answers(step, now, dead=()):
        out.setdefault(step, now)
        if now - out[step] < min(0.4, 0.02 * (step + 1)) - 1e-9:
            return []
        return [(i, step, 1.0) for i in range(N) if i not in dead
                and barrier.lockstep.answered[i] != step]

    barrier.run(12.0, answers=answers)
    assert barrier.step >= 30 and not barrier.brakes()
    limit = barrier.lockstep.silence_limit()
    assert limit == pytest.approx(TURNAROUND_FACTOR * 0.4, abs=TURNAROUND_FACTOR * 2 * PERIOD)
    killed = barrier.now
    barrier.run(killed + limit + 1.0, answers=lambda step, now: answers(step, now, dead=(1,)))
    [(t, index)] = barrier.brakes()
    assert index == 1 and limit - 0.4 < t - killed <= limit + 2 * PERIOD
    assert 'longest recent turnaround' in [d for _, d in barrier.log
                                           if isinstance(d, Brake)][0].reason
    # the step that waited for that brake measured the limit, not the machine: not kept
    assert barrier.lockstep.silence_limit() <= limit + 1e-9


# realtime ----------------------------------------------------------------------------------------
class Clocked:
    """A ``Realtime`` watchdog with a fake clock; states are stamped with it."""

    def __init__(self):
        self.now = 0.0
        self.watchdog = Realtime(N, TIMEOUT, 0.01)
        self.log = []

    def tick(self, until, answering=()):
        while self.now < until - 1e-12:
            self.now = round(self.now + 0.01, 9)
            decisions, commands = self.watchdog.tick(self.now)
            self.log += [(self.now, d) for d in decisions]
            self.commands = commands
            for i in answering:  # each answers the state just published, 2 ms later
                self.log += [(self.now, d) for d in self.watchdog.on_answer(
                    i, self.now, float(i + 1), self.now + 0.002, 0.002)]


def test_realtime_joints_are_held_until_their_module_answers_then_driven():
    clocked = Clocked()
    clocked.tick(1.0)
    assert all(s == JOINING for s in clocked.watchdog.status)
    np.testing.assert_array_equal(clocked.commands, 0.0)
    clocked.tick(1.5, answering=range(N))
    assert sorted(d.index for _, d in clocked.log if isinstance(d, Release)) == list(range(N))
    np.testing.assert_array_equal(clocked.commands, [1.0, 2.0, 3.0, 4.0])


def test_realtime_a_killed_module_is_braked_after_command_timeout_and_released_on_return():
    clocked = Clocked()
    clocked.tick(1.0, answering=range(N))
    clocked.tick(2.0, answering=[0, 2, 3])
    [(t, brake)] = [(t, d) for t, d in clocked.log if isinstance(d, Brake)]
    assert brake.index == 1 and TIMEOUT < t - 1.0 <= TIMEOUT + 0.02
    assert clocked.commands[1] == 0.0
    clocked.tick(2.5, answering=range(N))
    assert clocked.watchdog.status[1] == LIVE and clocked.commands[1] == 2.0


def test_realtime_old_or_replayed_commands_are_refused():
    clocked = Clocked()
    clocked.tick(1.0, answering=range(N))
    watchdog = clocked.watchdog
    last = watchdog.command_stamp[0]
    replay = watchdog.on_answer(0, last - 0.5, 9.0, clocked.now, 0.5)  # an old state's stamp
    late = watchdog.on_answer(1, clocked.now + 0.001, 9.0, clocked.now, 0.3)  # 0.3 s old
    again = watchdog.on_answer(2, clocked.now, 3.0, clocked.now + 0.3, 0.3)  # the last, again
    assert again == [] and watchdog.heard_time[2] == clocked.now + 0.3  # alive, not applied
    assert kinds(replay + late) == ['Refused', 'Refused']
    assert watchdog.commands[0] == 1.0 and watchdog.commands[1] == 2.0 and watchdog.stale == 2


def test_realtime_a_stall_brakes_nobody_until_command_timeout_after_it():
    clocked = Clocked()
    clocked.tick(1.0, answering=range(N))
    clocked.now += 0.6
    decisions, _ = clocked.watchdog.tick(clocked.now)
    assert kinds(decisions) == ['Stalled']
    clocked.tick(clocked.now + TIMEOUT - 0.02)  # nobody answers yet: within the grace
    assert not [d for _, d in clocked.log if isinstance(d, Brake)]
    clocked.tick(clocked.now + 0.5)
    assert len([d for _, d in clocked.log if isinstance(d, Brake)]) == N  # then they are judged


def test_realtime_a_module_answering_late_is_held_not_braked_and_driven_when_fresh_again():
    clocked = Clocked()
    clocked.tick(1.0, answering=range(N))
    watchdog = clocked.watchdog
    for k in range(200):  # module 1 answers every state, but its view ages up to 0.3 s
        clocked.now = round(clocked.now + 0.01, 9)
        decisions, commands = watchdog.tick(clocked.now)
        clocked.log += [(clocked.now, d) for d in decisions]
        for i in range(N):
            age = min(0.3, 0.002 + 0.005 * k) if i == 1 else 0.002
            clocked.log += [(clocked.now, d) for d in watchdog.on_answer(
                i, clocked.now - age, float(i + 1), clocked.now, age)]
    assert not [d for _, d in clocked.log if isinstance(d, Brake)]
    [late] = [d for _, d in clocked.log if isinstance(d, Late)]
    assert late.index == 1 and watchdog.status[1] == LATE
    assert commands[1] == 0.0 and watchdog.held()[1] and not watchdog.braked()[1]
    clocked.tick(clocked.now + 0.1, answering=range(N))  # fresh answers again
    assert watchdog.status[1] == LIVE and clocked.commands[1] == 2.0
    clocked.tick(clocked.now + 1.0, answering=[0, 2, 3])  # now it dies: braked, not late
    assert [d.index for _, d in clocked.log if isinstance(d, Brake)] == [1]
    assert watchdog.status[1] == BRAKED and watchdog.braked()[1]


def test_realtime_a_module_still_starting_is_given_longer_before_it_counts_as_dead():
    # modules 1 and 2 answer five states, then are silent: 1 for 0.6 s (descheduled while the
    # machine starts the others), 2 for good. Neither is braked at command_timeout: 1 is held
    # and driven again when it answers, 2 is braked after WARMUP_TIMEOUTS command timeouts
    clocked = Clocked()
    clocked.tick(0.05, answering=range(N))
    clocked.tick(0.65, answering=[0, 3])  # 1 and 2 (0-based) silent
    assert not [d for _, d in clocked.log if isinstance(d, Brake)]
    assert clocked.watchdog.status[1] == LATE and not clocked.watchdog.braked()[1]
    clocked.tick(0.7, answering=[0, 1, 3])
    assert clocked.watchdog.status[1] == LIVE
    clocked.tick(0.05 + WARMUP_TIMEOUTS * TIMEOUT + 0.05, answering=[0, 1, 3])
    [(t, brake)] = [(t, d) for t, d in clocked.log if isinstance(d, Brake)]
    assert brake.index == 2 and t == pytest.approx(0.05 + WARMUP_TIMEOUTS * TIMEOUT, abs=0.02)


def paced_run(answer_every, seconds, rate=100.0, min_rate=10.0):
    """A realtime watchdog with backpressure whose modules answer one state in
    ``answer_every(t)``; the physics ticks at the period the watchdog paces it to."""
    now, watchdog, log = 0.0, Realtime(N, TIMEOUT, 1.0 / rate, min_rate=min_rate), []
    count = 0
    while now < seconds:
        now = round(now + watchdog.period, 9)
        decisions, _ = watchdog.tick(now)
        log += [(now, d) for d in decisions]
        count += 1
        if count % answer_every(now) == 0:
            for i in range(N):
                log += [(now, d) for d in watchdog.on_answer(i, now, 1.0, now + 0.001, 0.001)]
    return watchdog, log


def test_backpressure_slows_the_states_to_what_the_modules_answer_and_recovers():
    # the modules answer every other state for 5 s (overloaded), then every state
    watchdog, log = paced_run(lambda t: 2 if t < 5.0 else 1, 15.0)
    paced = [(t, d) for t, d in log if isinstance(d, Paced)]
    first = paced[0][1]
    assert first.answered == pytest.approx(0.5, abs=0.1)
    assert first.rate == pytest.approx(SHED * 0.5 * 100.0, rel=0.15)
    during = [d.rate for t, d in paced if 1.0 < t < 5.0]
    assert all(d >= 10.0 for d in during)
    assert watchdog.period == pytest.approx(0.01)  # back at state_rate after the load
    rates = [d.rate for _, d in paced]
    rises = [b - a for a, b in zip(rates, rates[1:], strict=False) if b > a]
    assert max(rises) <= RATE_STEP * 100.0 + 1e-9
    # nobody braked or held: slow is not dead
    assert not [d for _, d in log if isinstance(d, Brake | Late)]


def test_backpressure_never_goes_below_min_state_rate():
    watchdog, log = paced_run(lambda t: 3, 10.0, min_rate=15.0)  # a third of any rate
    assert watchdog.period == pytest.approx(1.0 / 15.0)  # down to min_state_rate
    assert not [d for _, d in log if isinstance(d, Brake)]


def test_a_pacer_takes_the_median_so_one_dead_module_does_not_slow_the_others():
    pacer = Pacer(3, 100.0, 10.0)
    for k in range(60):
        pacer.on_state([True, True, k >= 30])  # module 3 joins halfway
        pacer.on_answer(0)  # module 2 is silent (dead, not braked yet)
        if k >= 30:
            pacer.on_answer(2)
    assert pacer.window(PACE_WINDOW) is None
    assert pacer.answered == 1.0
    for _ in range(60):
        pacer.on_state([True, True, True])
        pacer.on_answer(0)  # two of three behind: the machine is
    decision = pacer.window(2 * PACE_WINDOW)
    assert decision.answered == 0.0 < KEEP_UP and decision.rate == 10.0  # down to min_rate
    with pytest.raises(ValueError, match='min_state_rate'):
        Pacer(3, 100.0, 200.0)


# the module's gate -------------------------------------------------------------------------------
def test_a_module_skips_stale_states_but_takes_a_restarted_physics_clock():
    gate = StateGate(TIMEOUT, realtime=False)
    assert gate.on_state(5.0, 0.0).answer
    stale = gate.on_state(4.99, 0.01)
    assert not stale.answer and 'older than the last one answered' in stale.skipped
    restarted = gate.on_state(0.0, 0.01 + TIMEOUT + 0.01)  # after a silence: a new physics
    assert restarted.answer


def test_a_module_says_once_that_the_physics_is_gone_and_when_it_returns():
    gate = StateGate(TIMEOUT, realtime=False)
    gate.on_state(1.0, 0.0)
    assert gate.check(2 * TIMEOUT) is None
    assert gate.check(2 * TIMEOUT + 0.01) == pytest.approx(2 * TIMEOUT + 0.01)
    assert [gate.check(t) for t in (1.0, 2.0, 3.0)] == [None, None, None]  # said once
    back = gate.on_state(0.0, 3.5)
    assert back.answer and back.resumed_after == pytest.approx(3.5)
    assert gate.on_state(0.01, 3.51).resumed_after is None


def test_realtime_a_module_skips_a_late_state():
    gate = StateGate(TIMEOUT, realtime=True)
    late = gate.on_state(1.0, 0.0, age=0.3)
    assert not late.answer and late.key == ('late',)
    assert gate.on_state(1.01, 0.01, age=0.01).answer


# the run's verdict -------------------------------------------------------------------------------
def summary(key, now, live=N, reachable=True, settled=False):
    return Summary(key, live=live, reachable=reachable, settled=settled, arrived=ns(now))


def decide_over(verdict, start, end, feed=None, step=0.05, **kwargs):
    """Decide every ``step`` s from ``start`` to ``end`` (s, told to the verdict in ns),
    ``feed(now)`` first; the decisions."""
    out = []
    now = start
    while now <= end + 1e-9:
        if feed:
            feed(now)
        out.append((now, verdict.decide(ns(now), **kwargs)))
        now = round(now + step, 9)
    return out


def test_reached_counts_after_the_last_fault_and_its_grace_only():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(10, at_goal=False)
    verdict.apply(Fault(ns(1.0)), latest_key=10)
    verdict.on_state(9, at_goal=True)  # a state from before the fault, delivered late
    assert verdict.reached is None
    verdict.on_state(11, at_goal=True)
    assert verdict.decide(ns(1.2)).verdict == RUNNING  # the watchdog's grace
    assert verdict.decide(ns(1.0 + 2 * TIMEOUT)).verdict == REACHED


def test_the_physics_restart_of_issue_11_is_never_called_unreachable():
    # replayed from the failed run: after the physics restart the monitor said live 0/4,
    # settled, unreachable, while the modules were joining the new physics
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(500, at_goal=False)
    verdict.apply(Fault(0), latest_key=500)
    verdict.apply(Hold('physics', Pending.QUEUED))
    verdict.apply(Resolve('physics', ns(2.0)))  # (the launcher holds it until the new one steps)
    verdict.on_physics_restart(first_key=501)
    for name in ('module_1', 'module_2', 'module_3', 'module_4'):
        verdict.apply(Hold(name, Pending.JOINING_PHYSICS))

    def monitor(now):  # an all-braked, settled, unreachable analysis, over and over
        verdict.on_summary(summary(501 + int(now * 10), now, live=0, reachable=False,
                                   settled=True))

    joining = decide_over(verdict, 2.0, 8.0, monitor)
    assert {d.verdict for _, d in joining} == {RUNNING}
    assert all(d.pending for _, d in joining)
    # the modules rejoin one by one; then the arm reaches the goal
    for k, name in enumerate(('module_1', 'module_2', 'module_3', 'module_4')):
        verdict.apply(Resolve(name, ns(8.0 + k)))
    verdict.on_summary(summary(700, 11.5))
    verdict.on_state(701, at_goal=True)
    assert verdict.decide(ns(11.6)).verdict == REACHED


def test_no_verdict_from_an_analysis_older_than_the_last_physics_restart():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_physics_restart(first_key=1000)
    verdict.on_summary(summary(990, 5.0, live=2, reachable=False, settled=True))
    decisions = decide_over(verdict, 5.0, 5.0 + 3 * seconds(SETTLED_FOR))
    assert {d.verdict for _, d in decisions} == {RUNNING}
    verdict.on_state(995, at_goal=True)  # the old physics' last states, delivered late
    assert verdict.reached is None


def test_no_verdict_from_an_analysis_that_arrived_before_a_restart_was_resolved():
    verdict = RunVerdict(TIMEOUT)
    verdict.apply(Hold('module_2', Pending.RESTARTED))
    verdict.on_summary(summary(50, 1.0, live=3, reachable=False, settled=True))
    verdict.apply(Resolve('module_2', ns(1.5)))
    decisions = decide_over(verdict, 1.5, 1.5 + 3 * seconds(SETTLED_FOR), step=0.1)
    assert {d.verdict for _, d in decisions} == {RUNNING}  # the summary is too old anyway
    verdict2 = RunVerdict(TIMEOUT, summary_max_age=ns(100.0))  # even when age alone would allow it
    verdict2.apply(Hold('module_2', Pending.RESTARTED))
    verdict2.on_summary(summary(50, 1.0, live=3, reachable=False, settled=True))
    verdict2.apply(Resolve('module_2', ns(1.5)))
    assert {d.verdict for _, d in decide_over(verdict2, 1.5, 6.0)} == {RUNNING}


def test_unreachable_after_settling_for_settled_for_with_nothing_pending():
    verdict = RunVerdict(TIMEOUT)
    key = iter(range(100, 10_000))
    decisions = decide_over(verdict, 0.0, 3.0, lambda now: verdict.on_summary(
        summary(next(key), now, live=3, reachable=False, settled=True)))
    first = next(t for t, d in decisions if d.verdict == UNREACHABLE)
    assert first == pytest.approx(seconds(SETTLED_FOR))


def test_a_dead_monitor_supports_no_verdict_but_an_observed_goal_still_counts():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_summary(summary(100, 0.0, live=3, reachable=False, settled=True))
    decisions = decide_over(verdict, 0.0, 10.0)  # the monitor died: no summary after t = 0
    assert {d.verdict for _, d in decisions} == {RUNNING}
    verdict.on_state(200, at_goal=True)
    assert verdict.decide(ns(10.1)).verdict == REACHED


def test_every_module_dead_is_its_own_fault_state_not_settled():
    verdict = RunVerdict(TIMEOUT)
    verdict.apply(Fault(0), latest_key=10)
    key = iter(range(11, 10_000))
    decisions = decide_over(verdict, 0.0, 4.0, lambda now: verdict.on_summary(
        summary(next(key), now, live=0, reachable=False, settled=False)))
    done = [(t, d) for t, d in decisions if d.verdict != RUNNING]
    assert done[0][1].verdict == ALL_BRAKED
    assert done[0][0] == pytest.approx(2 * TIMEOUT + seconds(SETTLED_FOR), abs=0.06)


def test_nothing_is_called_while_a_restart_is_pending_or_faults_are_to_come():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(5, at_goal=True)
    assert verdict.decide(ns(1.0), faults_to_come=1).verdict == RUNNING
    verdict.apply(Hold('module_3', Pending.QUEUED))
    assert verdict.decide(ns(1.0)).pending == ('restart queued: module_3',)
    verdict.apply(Resolve('module_3', ns(1.0)))
    assert verdict.decide(ns(1.0)).verdict == REACHED


def test_a_new_goal_forgets_the_old_one_being_reached():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(5, at_goal=True)
    verdict.on_goal()
    assert verdict.decide(ns(1.0)).verdict == RUNNING


# ROS-free ----------------------------------------------------------------------------------------
FORBIDDEN = ('rclpy', 'pybullet', 'rosidl', 'sensor_msgs', 'std_msgs', 'geometry_msgs',
             'diagnostic_msgs', 'visualization_msgs', 'builtin_interfaces', 'rcl_interfaces')


@pytest.mark.parametrize('package', ['core', 'protocol'])
def test_core_and_protocol_import_neither_ros_nor_pybullet(package):
    for path in sorted((ROOT / 'mdc_ros' / package).rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            bad = [name for name in names if name.split('.')[0] in FORBIDDEN]
            assert not bad, f'{path.relative_to(ROOT)} imports {bad}'
    code = (f'import sys, mdc_ros.{package}; '
            f'bad = sorted(m for m in sys.modules if m.split(".")[0] in {FORBIDDEN!r}); '
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 0, f'importing mdc_ros.{package} loads {result.stdout}'
