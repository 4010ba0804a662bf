"""The delay models against the neighbour protocol on a simulated bus: where does the loop go
unstable, and which model said so?

``protocol.network`` runs every module's ``Neighbourhood`` with one latency ``hop`` for every
message (a joint state to its module, each relay hop, a command to the physics) and an ideal
physics that ticks every ``dt`` and applies the newest commands (eq. 1): the realtime system
with constant latencies and nothing else. On a stretched arm (n links of 300 / n mm on the goal
(30, 290) mm) each case finds the largest gain whose response to a 4.1 mm goal step decays, by
bisection, and sets it against the largest stable gain of each model at the ages the bus
produced: no delay (eq. 1), the row-wise model (each module's whole view as old as its oldest
part), the hop model (``core.delay.entry_delays``) and, for contrast, each angle only its own
hops late (near joints fresh), which is not what the relay delivers. Machine-independent
(simulated time).

    python -m mdc_ros.bench.delay_bus --out docs/figures     # writes delay_bus.json
"""

import argparse
import json
from pathlib import Path

import numpy as np

from ..core import Chain, largest_stable_gain_dt, simulate, system_matrix
from ..core.delay import entry_delays, entry_stable_gain_dt
from ..protocol.network import Network

REACH, GOAL, STEP = 300.0, (30.0, 290.0), (-4.0, 1.0)

CASES = ((6, 0.0037, 0.005), (12, 0.0015, 0.005), (24, 0.0029, 0.01))
"""(n, hop s, dt s): delays of a few periods at the far end of each view."""

RESPONSE_S = 4.0
"""Simulated time of each response; it decays when its last 0.5 s stay below its [0.5, 1] s."""

BISECTIONS = 7


def goal_configuration(chain):
    start = np.radians([-1.0] + [0.0] * (chain.n - 1))
    return simulate(chain, start, GOAL, 5.0, 0.005, tol=1e-9, max_steps=100000,
                    record_eigs=False).final


def response(chain, theta, gain, hop, dt):
    """``(decays, ages)``: whether the distance to the stepped goal decays on the bus, and each
    module's view age there (median of its last 100 commands, s)."""
    second = tuple(np.array(GOAL) + STEP)
    net = Network(chain.lengths, theta, second, gain=gain, dt=dt, strict=False, hop=hop)
    net.run_realtime(RESPONSE_S)
    distance = np.linalg.norm(chain.effector(np.array(net.history)) - second, axis=-1)
    t = dt * np.arange(distance.size)
    early = distance[(t >= 0.5) & (t < 1.0)].max()
    late = distance[t >= RESPONSE_S - 0.5].max()
    ages = [float(np.median(np.array(net.ages[i])[-100:].max(axis=1)))
            for i in range(1, chain.n + 1)]
    return bool(late < early and distance.max() < 10.0 * np.hypot(*STEP)), ages


def bus_limit(chain, theta, hop, dt, low, high):
    """The largest decaying gain on the bus, bracketed ``[low, high]`` after bisection."""
    assert response(chain, theta, low, hop, dt)[0], f'gain {low} does not decay'
    assert not response(chain, theta, high, hop, dt)[0], f'gain {high} decays'
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if response(chain, theta, middle, hop, dt)[0] else (low, middle)
    return low, high


def case(n, hop, dt):
    chain = Chain([REACH / n] * n)
    theta = goal_configuration(chain)
    a = system_matrix(chain, theta, GOAL, 1.0)
    _, ages = response(chain, theta, 1.0, hop, dt)  # the ages do not depend on the gain
    ages = np.array(ages)
    delays = entry_delays(ages, dt, state_latency=hop, command_latency=hop)
    i = np.arange(n)
    near_fresh = np.floor((np.abs(i[:, None] - i[None, :]) * hop + 2 * hop) / dt
                          + 1e-9).astype(int)
    marginal = n - 2
    models = {
        'undelayed': float(largest_stable_gain_dt(a, np.zeros(n, dtype=int), marginal)) / dt,
        'rowwise': float(largest_stable_gain_dt(a, delays.max(axis=1), marginal)) / dt,
        'hop': entry_stable_gain_dt(a, delays, marginal) / dt,
        'near_joints_fresh': entry_stable_gain_dt(a, near_fresh, marginal) / dt,
    }
    low = 0.5 * min(models.values())
    high = 2.0 * max(models.values())
    bracket = bus_limit(chain, theta, hop, dt, low, high)
    return {'n': n, 'hop_s': hop, 'dt_s': dt, 'ages_s': ages.tolist(),
            'row_delays': delays.max(axis=1).tolist(), 'models_gain': models,
            'bus_gain_bracket': list(bracket)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path('delay-bus-out'))
    args = parser.parse_args(argv)
    from tqdm import tqdm

    results = []
    for n, hop, dt in tqdm(CASES, desc='delay on the simulated bus'):
        results.append(case(n, hop, dt))
        found = results[-1]
        tqdm.write(f'n {n}, hop {1e3 * hop:g} ms, dt {1e3 * dt:g} ms: bus limit '
                   f'{found["bus_gain_bracket"][0]:.2f}..{found["bus_gain_bracket"][1]:.2f}; '
                   + ', '.join(f'{k} {v:.2f}' for k, v in found['models_gain'].items()))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'delay_bus.json').write_text(json.dumps(
        {'goal_mm': GOAL, 'step_mm': STEP, 'reach_mm': REACH, 'response_s': RESPONSE_S,
         'cases': results}, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
