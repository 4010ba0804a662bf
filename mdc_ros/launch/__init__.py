"""``mdc-launch``: start the distributed MDC system, watch it, stop it, report.

It starts one physics, one monitor and n module processes (each ``python -m mdc_ros.nodes.<x>
--ros-args -r __node:=<name> -r __ns:=/mdc ...``, so ``ps`` shows who is who; with ``--bag`` the
recorder, with ``--foxglove [PORT]`` the Foxglove bridge, both outside the loop) or, with
``--isolation threads``, one container process hosting the n module nodes on one executor
(``mdc_ros.nodes.container``; a module is killed there by ``/mdc/container/kill_module``). It
joins the graph itself as the observer node ``/mdc/launcher`` (it only subscribes: joint states,
goal, stability, and the commands of up to four modules spread over the chain). It shows a status
line, ends on goal reached, ``--duration`` (wall seconds) or Ctrl-C, shuts every child down
(SIGINT, then SIGTERM, then SIGKILL, by pid) and prints a summary. Children die with the launcher
even when it is SIGKILLed (``PR_SET_PDEATHSIG``).

The package, by job: ``config`` (command line, parameter file, checks), ``system`` (the node
processes of a run, ROS-free: also what ``launch/mdc.launch.py`` starts), ``supervisor`` (start a
node process; ``stop_processes``, the one stop-and-reap routine; the DDS transport), ``observer``
(the ``/mdc/launcher`` node, bounded memory, typed snapshots), ``run`` (the loop; it carries out
``protocol.Supervision`` and reads ``protocol.RunVerdict``) and ``report`` (status line, summary,
CSV, plot).

Configuration: the table defaults of ``mdc_ros.interface.params``, then ``--params-file`` (its
``/**`` section and the ``/mdc/physics``, ``/mdc/monitor`` sections), then the command line.
The file is passed to every child, and only the values given on the command line are passed as
``-p`` overrides, so per-node sections of the file keep their effect. ``--transport udp`` (the
default) keeps every process on loopback UDP with no shared memory (docs/reliability.md).

Faults. A child that dies does not end the run: the launcher reports it (name, pid, exit code or
signal, a kill's scripted time, the run time its end was seen) and the others carry on, the
physics braking a dead module's joint. With
``--respawn`` it restarts the child after ``--respawn-delay`` s: a module rejoins from the current
state, a physics node starts from the last angles the launcher saw (its sim clock continues).
``--kill-module K --at T`` (repeatable) SIGKILLs module K at run time T (sim time in lockstep, so a
run replays exactly; time since the first state in realtime); the goal then counts as reached only
once every scripted fault is done and every restarted module has rejoined (its joint is not
braked and the physics released it or the module answered; at most
``protocol.supervision.REJOIN_WAIT``, 15 s, after its restart), and so do the other verdicts
(``protocol.verdict``: never "unreachable" or "every joint braked" while anything is pending, or
from an analysis older than the last restart). The summary lists every child's exit and counts
the faults the system survived (the goal was reached after them). Only a child refusing its
configuration (exit code 2) ends the run at once.

Exit codes: 0 goal reached (with ``--keep-running``: reached when the duration is over),
1 not reached (duration over, or settled short of a goal the monitor calls unreachable),
2 bad configuration, 3 every joint braked (no module answers: a fault state), 130 interrupted
(SIGINT), 143 terminated (SIGTERM).
"""

import sys

from ..interface import params
from .config import check_args, parse_args, resolve, ros_value
from .run import (
    EXIT_ALL_BRAKED,
    EXIT_BAD_CONFIG,
    EXIT_NOT_REACHED,
    EXIT_REACHED,
    Launcher,
)
from .supervisor import stop_processes

__all__ = [
    'EXIT_ALL_BRAKED', 'EXIT_BAD_CONFIG', 'EXIT_NOT_REACHED', 'EXIT_REACHED', 'Launcher',
    'main', 'parse_args', 'resolve', 'ros_value', 'stop_processes',
]


def main(argv=None):
    args = parse_args(argv)
    try:
        config, overrides = resolve(args)
        check_args(args, config)
    except params.ConfigError as error:
        print(f'mdc-launch: bad configuration: {error}', file=sys.stderr)
        return EXIT_BAD_CONFIG
    return Launcher(args, config, overrides).run()
