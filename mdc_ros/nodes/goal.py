"""``mdc-goal X Y``: publish one goal on ``/mdc/goal`` (PointStamped in base_link, mm).

The goal is reliable + transient local. This CLI waits until every subscriber in the graph is
matched, the physics node among them (it keeps the current goal and re-publishes it for late
joiners), publishes, waits for the acknowledgements and exits: 0 when delivered, 1 when the
physics node was not found, 2 on a bad goal.
"""

import argparse
import math
import os
import sys
import time

import rclpy
from geometry_msgs.msg import Point, PointStamped
from std_msgs.msg import Header

from . import qos

EXIT_DELIVERED, EXIT_NO_SUBSCRIBER, EXIT_BAD_GOAL = 0, 1, 2


def parse_args(argv=None):
    parser = argparse.ArgumentParser(prog='mdc-goal', description=__doc__.splitlines()[0])
    parser.add_argument('x', type=float, help='goal x in base_link, mm')
    parser.add_argument('y', type=float, help='goal y in base_link, mm')
    parser.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='wait this long for a subscriber, s (default 10)')
    return parser.parse_known_args(argv)


def matched(node, publisher):
    """True when every reader of the goal in the graph, the physics among them, is matched."""
    readers = node.get_subscriptions_info_by_topic(publisher.topic_name)
    keeper = any(info.node_name == 'physics' for info in readers)
    return keeper and publisher.get_subscription_count() >= len(readers)


def main(argv=None):
    args, ros_args = parse_args(argv)
    if not (math.isfinite(args.x) and math.isfinite(args.y)):
        print(f'mdc-goal: the goal must be finite, got ({args.x}, {args.y})', file=sys.stderr)
        return EXIT_BAD_GOAL
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(args=ros_args)
    node = rclpy.create_node('_mdc_goal')  # hidden (leading _), like the ros2 CLI's nodes
    try:
        topic = f'{qos.NAMESPACE}/{qos.GOAL_TOPIC}'
        publisher = node.create_publisher(PointStamped, topic, qos.GOAL)
        deadline = time.monotonic() + args.timeout
        while not matched(node, publisher) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        if not matched(node, publisher):
            print(f'mdc-goal: the physics node (the goal keeper) is not subscribed to '
                  f'{publisher.topic_name} within {args.timeout:g} s', file=sys.stderr)
            return EXIT_NO_SUBSCRIBER
        publisher.publish(PointStamped(
            header=Header(stamp=node.get_clock().now().to_msg(), frame_id=qos.BASE_FRAME),
            point=Point(x=args.x, y=args.y),
        ))
        acked = publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=args.timeout))
        count = publisher.get_subscription_count()
        print(f'goal ({args.x:g}, {args.y:g}) mm published on {publisher.topic_name} to '
              f'{count} subscriber(s){"" if acked else " (not all acknowledged)"}')
        return EXIT_DELIVERED
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
