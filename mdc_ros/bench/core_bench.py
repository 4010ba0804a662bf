"""Throughput of the numpy core: A (``system_matrix``) and its eigenvalues per second.

``core.eigenvalues`` is the call figures and monitors make: it builds the analytic A and runs
``numpy.linalg.eigvals`` (plus the documented sort and the no-view check). It is timed for one
configuration per call (single) and for a batch of configurations in one call (vectorised). The
baseline is ``numpy.linalg.eigvals`` alone on random n x n matrices, called the same two ways:
the ceiling of any A + eig evaluation in numpy on this machine.
"""

import math
import time

import numpy as np

from ..core import Chain, eigenvalues

BATCH = 4096
"""Configurations per vectorised call."""


def rate(call, items_per_call, seconds, repeats=3):
    """Items per second of ``call()``: the best of ``repeats`` runs of >= ``seconds / repeats``.

    The best run is the one least disturbed by whatever else the machine was doing (as
    ``timeit`` takes the minimum time).
    """
    call()
    best = 0.0
    for _ in range(repeats):
        calls, started = 0, time.perf_counter()
        while True:
            call()
            calls += 1
            elapsed = time.perf_counter() - started
            if elapsed >= seconds / repeats:
                break
        best = max(best, calls * items_per_call / elapsed)
    return best


def measure(n, seconds=0.5, batch=BATCH, seed=0):
    """A + eig evaluations per second at ``n`` modules, single and vectorised, with baselines."""
    rng = np.random.default_rng(seed)
    chain = Chain([100.0] * n)
    goal = np.array([0.3, 0.5]) * chain.reach
    thetas = rng.uniform(-np.pi, np.pi, size=(batch, n))
    matrices = rng.normal(size=(batch, n, n))
    singles = iter(range(10**12))

    def one_mdc():
        eigenvalues(chain, thetas[next(singles) % batch], goal)

    def one_numpy():
        np.linalg.eigvals(matrices[next(singles) % batch])

    figures = {
        'single': rate(one_mdc, 1, seconds),
        'vectorised': rate(lambda: eigenvalues(chain, thetas, goal), batch, seconds),
        'baseline_single': rate(one_numpy, 1, seconds),
        'baseline_vectorised': rate(lambda: np.linalg.eigvals(matrices), batch, seconds),
    }
    return {'n': n, 'batch': batch, 'per_s': figures}


ENGINE_SUBSTEPS = (1, 4)
"""Engine steps per physics step compared: the default (1) and the previous default (4)."""


def engine_step(n, steps=50, substeps=1, repeats=3):
    """Wall ms of one realtime physics step of the PyBullet chain (``step_velocity``, 10 ms).

    The physics node does this once per joint state, so at 100 Hz it is a floor under the
    physics node's CPU that grows with n, whatever the ROS side does.
    """
    from ..sim import ChainWorld

    with ChainWorld([100.0] * n, substeps=substeps, initial=[0.1] * n) as world:
        commands = np.full(n, 0.01)
        best = math.inf
        for _ in range(repeats):
            started = time.perf_counter()
            for _ in range(steps):
                world.step_velocity(commands, 0.01)
            best = min(best, (time.perf_counter() - started) / steps)
    return {'n': n, 'substeps': substeps, 'step_ms': 1e3 * best}


def engine_tracking(n, substeps, steps=300, dt=0.01, gain=1.0):
    """How closely the realtime engine follows eq. 1 (``step_velocity``, the law in the loop).

    From the bent arm (0.1 rad per joint) towards the goal (0, 50 n), each step commands
    ``gain * mdc_error`` at the engine's angles, as the modules do. The gap of a step is
    ``max |theta_engine - (theta + dt * command)|`` over the joints, relative to the largest
    commanded step ``dt * max |command|``; p50 and p99 over the steps, and the effector's
    distance to the goal at the end, against eq. 1's own (``core.simulate``'s step).
    """
    from ..core import mdc_error
    from ..sim import ChainWorld

    chain = Chain([100.0] * n)
    goal = np.array([0.0, 50.0 * n])
    reference = np.full(n, 0.1)
    gaps = []
    with ChainWorld(chain.lengths, substeps=substeps, initial=reference) as world:
        theta = world.theta.copy()
        for _ in range(steps):
            command = gain * mdc_error(chain, theta, goal)
            moved = world.step_velocity(command, dt)
            step = dt * float(np.max(np.abs(command)))
            gaps.append(float(np.max(np.abs(moved - (theta + dt * command)))) / max(step, 1e-12))
            theta = moved
            reference = reference + dt * gain * mdc_error(chain, reference, goal)
    return {'n': n, 'substeps': substeps, 'steps': steps,
            'gap_p50': float(np.percentile(gaps, 50)), 'gap_p99': float(np.percentile(gaps, 99)),
            'distance_mm': float(np.linalg.norm(chain.effector(theta) - goal)),
            'eq1_distance_mm': float(np.linalg.norm(chain.effector(reference) - goal))}
