"""The runtime's physics node spun on the EventsExecutor: an experiment, not the runtime.

``mdc-bench`` runs it (system ``modules-physics-events``) to show what limits process mode: the
physics node as shipped spins a SingleThreadedExecutor over 2n subscriptions (a command and a
heartbeat per module), and its CPU per state grows with n. The same node on the EventsExecutor
(``nodes.executors``) is what this program starts; nothing else differs.

    python -m mdc_ros.bench.physics_events --ros-args -r __node:=physics -r __ns:=/mdc ...
"""

import sys

from ..nodes.executors import run_nodes
from ..nodes.physics import PhysicsNode


def main(args=None):
    run_nodes(lambda: [PhysicsNode()], 'events', sys.argv[1:] if args is None else args,
              name='physics')


if __name__ == '__main__':
    main()
