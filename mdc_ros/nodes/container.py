"""Module container: k module nodes in one process on one executor (``--isolation threads``).

The Python analogue of a ROS 2 component container. Every module is still its own rclpy
``Node`` (``/mdc/module_<i>``, its own subscriptions, publishers, parameters and law) and sees
nothing of the others; they only share the process and the executor that dispatches their
callbacks. A module can be killed alone: ``/mdc/container/kill_module`` (std_msgs/UInt32, the
module index) destroys that node and leaves the others running, which is how degradation is
tested in this mode (in process mode the launcher kills the module's process instead).

In the neighbour topology the hosted modules' relays to each other do not go through DDS:
``local_bus.LocalBus`` hands each one to its reader's callback in-process (with DDS's
transient-local depth-1 semantics), as rclcpp's intra-process communication does; a relay is
also published on DDS while something outside the container reads it.

    python -m mdc_ros.nodes.container 1 2 3 --executor events --ros-args --params-file run.yaml

Arguments after ``--ros-args`` apply to every hosted module (the shared parameters); each module
also gets its own ``-r __node:=module_<i> -p index:=<i>``, as ``module_node`` would on its
command line.

The executor is chosen with ``--executor`` (see ``executors``).
"""

import argparse
import sys

from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from std_msgs.msg import UInt32

from .executors import EXECUTORS, run_nodes
from .local_bus import LocalBus
from .module import ModuleNode

KILL_TOPIC = 'container/kill_module'


def module_args(index):
    """The node-local arguments that make a ``ModuleNode`` module ``index``."""
    return ['--ros-args', '-r', f'__node:=module_{index}', '-p', f'index:={index}']


class ContainerControl(Node):
    """``/mdc/container``: destroys a hosted module's node on request, the others run on."""

    def __init__(self, nodes):
        super().__init__('container', namespace='/mdc')
        self.nodes = nodes  # every node of the process, this one included
        self.create_subscription(UInt32, KILL_TOPIC, self.on_kill, 10)

    def on_kill(self, msg):
        self.kill(msg.data)

    def kill(self, index):
        """Destroy module ``index`` (its topics go silent); False if it is not hosted."""
        name = f'module_{index}'
        node = next((n for n in self.nodes if n is not self and n.get_name() == name), None)
        if node is None:
            self.get_logger().warn(f'kill: no {name} in this container')
            return False
        self.nodes.remove(node)
        self.executor.remove_node(node)
        node.destroy_node()
        self.get_logger().info(f'{name} killed ({len(self.nodes) - 1} modules left)')
        return True


def build(indices):
    """The hosted module nodes and the control node, as one list; the modules' relays to
    each other travel in-process (``LocalBus``)."""
    bus = LocalBus(indices)
    nodes = [ModuleNode(bus=bus, cli_args=module_args(i)) for i in indices]
    nodes.append(ContainerControl(nodes))
    return nodes


def main(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('indices', type=int, nargs='+', help='host these modules, 1-based')
    parser.add_argument('--executor', choices=EXECUTORS, default='events')
    args = sys.argv[1:] if args is None else list(args)
    options = parser.parse_args(remove_ros_args(['container', *args])[1:])
    ros_args = args  # rcl takes what follows --ros-args
    indices = options.indices
    if len(set(indices)) != len(indices) or min(indices) < 1:
        parser.error(f'module indices must be distinct and >= 1, got {indices}')
    run_nodes(lambda: build(indices), options.executor, ros_args, name='container')


if __name__ == '__main__':
    main()
