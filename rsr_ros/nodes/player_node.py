"""player_node: re-publish a run log on its original topics with its original timing.

Thin adapter over :func:`rsr_ros.logs.replay.iter_schedule` (like ``ros2 bag play``): each
message is published as the recorded CDR bytes, with the QoS the original publisher offered
(reliability, durability, depth), ``--rate`` × faster, streamed from the reader (memory does
not grow with the log).  Before the first message it waits until every played topic has a
matched subscriber (``--wait-for-subscribers``), so a listener started with it loses
nothing.  ``--loop``, ``--topics``, ``--start-offset``, ``--delay`` and ``--clock`` are
``ros2 bag play``'s.  Message classes come only from the declared message packages
(:data:`rsr_ros.logs.msgdefs.MESSAGE_PACKAGES`); a topic of another type is skipped with a
warning.  A cut log plays its intact part.  SIGINT/SIGTERM stop it with exit 0; a bad log,
option or ``--ros-args`` is one line on stderr and exit 2.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from rsr_ros.errors import RsrError, UsageError
from rsr_ros.logs.reader import open_log
from rsr_ros.logs.replay import add_play_args, check_play_args, iter_schedule
from rsr_ros.nodes.common import CLOCK_QOS, init, non_ros_args, shutdown
from rsr_ros.nodes.recorder_node import import_message

#: Name of the node in the graph.
NODE_NAME = 'rsr_player'
#: Default publisher depth when the log recorded no QoS for a topic (ROS's default).
DEFAULT_DEPTH = 10
#: Seconds between looks at the graph while waiting for subscribers.
WAIT_POLL_S = 0.05


def qos_of(profiles) -> QoSProfile:
    """The publisher QoS for a topic: what its first recorded publisher offered."""
    p = profiles[0] if profiles else {}
    depth = p.get('depth', DEFAULT_DEPTH)
    return QoSProfile(
        depth=max(1, depth if isinstance(depth, int) and depth < 2 ** 31 else DEFAULT_DEPTH),
        reliability=(ReliabilityPolicy.BEST_EFFORT if p.get('reliability') == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if p.get('durability') ==
                    'transient_local' else DurabilityPolicy.VOLATILE))


def parser() -> argparse.ArgumentParser:
    """``player_node LOG [options] [--ros-args ...]``."""
    p = argparse.ArgumentParser(prog='player_node', description=__doc__.split('\n')[0])
    p.add_argument('log', help='run.mcap or a bag directory')
    add_play_args(p)
    return p


class Player:
    """Publishers for the played topics, the optional /clock, and the stop flag."""

    def __init__(self, node, topics: dict, clock_hz: float | None, stop: threading.Event):
        self.node, self.stop = node, stop
        self.pubs = {}
        for topic, (type_name, qos) in topics.items():
            try:
                cls = import_message(type_name)
            except RsrError as exc:
                node.get_logger().warning(f'not playing {topic}: {exc}')
                continue
            self.pubs[topic] = node.create_publisher(cls, topic, qos_of(qos))
        if not self.pubs:
            raise UsageError('nothing to play: no topic of the log has a known message type')
        self.clock = node.create_publisher(Clock, '/clock', CLOCK_QOS) if clock_hz else None
        self.clock_period = 1.0 / clock_hz if clock_hz else None

    def wait_for_subscribers(self, timeout: float) -> None:
        """Block until every publisher has a matched subscription, or ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not self.stop.is_set():
            missing = sorted(t for t, p in self.pubs.items() if p.get_subscription_count() == 0)
            if not missing:
                return
            if time.monotonic() >= deadline:
                if timeout > 0:
                    self.node.get_logger().warning(
                        f'no subscriber after {timeout:g} s on {missing}; playing anyway')
                return
            self.stop.wait(WAIT_POLL_S)

    def publish_clock(self, log_time_ns: int) -> None:
        if self.clock is not None:
            sec, nsec = divmod(int(log_time_ns), 1_000_000_000)
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = sec, nsec
            self.clock.publish(msg)

    def play_once(self, log, args) -> int:
        """One pass over the log; the number of messages published."""
        count, wall0, base = 0, None, None
        qos = {t: q for t, (_, q) in log.topics().items()}
        for item in iter_schedule(log, args.rate, list(self.pubs), args.start_offset, qos):
            if wall0 is None:
                wall0, base = time.monotonic(), item.log_time_ns - item.delay * args.rate * 1e9
            while not self.stop.is_set():
                left = wall0 + item.delay - time.monotonic()
                if left <= 0:
                    break
                if self.clock is not None:
                    now = base + (time.monotonic() - wall0) * args.rate * 1e9
                    self.publish_clock(now)
                    left = min(left, self.clock_period)
                self.stop.wait(left)
            if self.stop.is_set():
                break
            self.publish_clock(item.log_time_ns)
            self.pubs[item.topic].publish(item.data)
            count += 1
        return count


def play(path: str, args, ros_args=None) -> int:
    """Publish ``path`` as ``args`` (:func:`parser`) say; 0 when done or interrupted."""
    check_play_args(args)
    log = open_log(path)
    topics = log.topics()
    if args.topics:
        unknown = sorted(set(args.topics) - set(topics))
        if unknown:
            raise UsageError(f'--topics: {unknown} not in {log.path} (it has {sorted(topics)})')
        topics = {t: v for t, v in topics.items() if t in args.topics}
    if args.clock:
        topics.pop('/clock', None)
    init(ros_args, handle_signals=False)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = rclpy.create_node(NODE_NAME)
        player = Player(node, topics, args.clock, stop)
        player.wait_for_subscribers(args.wait_for_subscribers)
        stop.wait(args.delay)
        while not stop.is_set():
            count = player.play_once(open_log(path), args)
            node.get_logger().info(f'published {count} messages from {log.path}'
                                   + (f' (log cut: {log.problem})' if log.recovered else ''))
            if not args.loop:
                break
    finally:
        if node is not None:
            node.destroy_node()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        shutdown()
    return 0


def main(args=None) -> int:
    """Entry point: ``player_node LOG [--rate R] [--loop] ... [--ros-args ...]``."""
    argv = sys.argv if args is None else list(args)
    try:
        options = parser().parse_args(non_ros_args(argv)[1:])
        return play(options.log, options, argv)
    except RsrError as exc:
        print(f'player_node: error: {exc}', file=sys.stderr)
        return exc.exit_code


if __name__ == '__main__':
    sys.exit(main())
