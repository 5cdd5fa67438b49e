"""player_node: re-publish a run log on its original topics with its original timing.

Thin adapter over ``rsr_ros.logs.replay.play_schedule`` (like ``ros2 bag play``): each
message is published as the recorded CDR bytes, with the QoS the original publisher
offered (reliability, durability, depth), ``rate`` × faster.  A cut log plays its intact part.
"""
from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from rsr_ros.logs.replay import play_schedule
from rsr_ros.nodes.recorder_node import import_message


def qos_of(profiles) -> QoSProfile:
    p = profiles[0] if profiles else {}
    return QoSProfile(
        depth=max(1, int(p.get('depth', 10) or 10)),
        reliability=(ReliabilityPolicy.BEST_EFFORT if p.get('reliability') == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if p.get('durability') ==
                    'transient_local' else DurabilityPolicy.VOLATILE))


def play(path: str, rate: float = 1.0, args=None) -> int:
    """Publish every message of ``path`` at its time / rate; 0 when all were published."""
    items, log = play_schedule(path, rate)
    rclpy.init(args=args)
    node = rclpy.create_node('rsr_player')
    pubs = {}
    try:
        for item in items:
            if item.topic not in pubs:
                pubs[item.topic] = node.create_publisher(import_message(item.type_name),
                                                         item.topic, qos_of(item.qos))
        t0 = time.monotonic()
        for item in items:
            delay = t0 + item.delay - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pubs[item.topic].publish(item.data)
        node.get_logger().info(f'published {len(items)} messages from {log.path}'
                               + (f' (log cut: {log.problem})' if log.recovered else ''))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(args=None) -> int:
    """Entry point: ``player_node LOG [RATE]``."""
    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else args)[1:]
    if not argv:
        print('usage: player_node LOG [RATE]', file=sys.stderr)
        return 2
    return play(argv[0], float(argv[1]) if len(argv) > 1 else 1.0, args)


if __name__ == '__main__':
    sys.exit(main())
