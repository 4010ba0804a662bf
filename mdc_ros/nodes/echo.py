"""``mdc-echo TOPIC``: print a topic's messages as YAML, like ``ros2 topic echo``.

The pip-only stand-in for ``ros2 topic echo`` (same layout: one YAML document per message,
separated by ``---``). The type is discovered from the graph; the QoS follows the publishers
(reliable and transient local when they all are), as ``ros2 topic echo`` does.
"""

import argparse
import importlib
import os
import sys
import time

import numpy as np
import rclpy
import yaml
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def message_to_dict(msg):
    """A ROS message as nested dicts and lists, fields in declaration order."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {field: message_to_dict(getattr(msg, field))
                for field in msg.get_fields_and_field_types()}
    if isinstance(msg, np.ndarray | list | tuple) or (
        hasattr(msg, 'typecode') and hasattr(msg, 'tolist')
    ):
        return [message_to_dict(v) for v in (msg.tolist() if hasattr(msg, 'tolist') else msg)]
    if isinstance(msg, np.generic):
        return msg.item()
    if isinstance(msg, bytes) and len(msg) == 1:  # a ``byte`` field (e.g. a diagnostic level)
        return msg[0]
    return msg


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(
    dict, lambda dumper, data: dumper.represent_mapping('tag:yaml.org,2002:map', data.items())
)


def message_to_yaml(msg):
    """The YAML text ``ros2 topic echo`` prints for ``msg`` (without the ``---``)."""
    return yaml.dump(message_to_dict(msg), Dumper=_Dumper, default_flow_style=False,
                     sort_keys=False, width=10**6)


def message_class(type_name):
    """``sensor_msgs/msg/JointState`` -> the class."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def parse_args(argv=None):
    parser = argparse.ArgumentParser(prog='mdc-echo', description=__doc__.splitlines()[0])
    parser.add_argument('topic', help='topic name, e.g. /mdc/eigs')
    parser.add_argument('--once', action='store_true', help='print one message and exit')
    parser.add_argument('--count', type=int, help='print this many messages and exit')
    parser.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='wait this long for the topic to appear, s (default 10)')
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    count = 1 if args.once else args.count
    topic = args.topic if args.topic.startswith('/') else '/' + args.topic
    rclpy.init()
    node = rclpy.create_node('_mdc_echo', start_parameter_services=False)  # hidden node
    try:
        deadline = time.monotonic() + args.timeout
        publishers = []
        while not publishers and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            publishers = node.get_publishers_info_by_topic(topic)
        if not publishers:
            print(f'mdc-echo: no publisher on {topic} within {args.timeout:g} s',
                  file=sys.stderr)
            return 1
        reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                       for p in publishers)
        latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for p in publishers)
        profile = QoSProfile(
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        printed = [0]

        def show(msg):
            if count is None or printed[0] < count:
                sys.stdout.write(message_to_yaml(msg) + '---\n')
                sys.stdout.flush()
                printed[0] += 1

        node.create_subscription(message_class(publishers[0].topic_type), topic, show, profile)
        while count is None or printed[0] < count:
            rclpy.spin_once(node, timeout_sec=0.1)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
