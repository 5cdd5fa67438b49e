"""player_node: re-publish a run log on its original topics with its original timing.

Thin adapter over :func:`rsr_ros.logs.playback.iter_schedule` (like ``ros2 bag play``): each
message is published as the recorded CDR bytes, with the QoS the original publisher offered
(reliability, durability, depth; parameters may override it as on every node,
``qos_overrides./<topic>.publisher.<policy>``), ``--rate`` × faster, streamed from the
reader (memory does not grow with the log).  Before the first message it waits until every
played topic has a matched subscriber (``--wait-for-subscribers``), so a listener started
with it loses nothing.  ``--loop``, ``--topics``, ``--start-offset``, ``--delay`` and
``--clock`` are ``ros2 bag play``'s.  Message classes come only from the declared message packages
(:data:`rsr_ros.logs.msgdefs.MESSAGE_PACKAGES`); a topic of another type is skipped with a
warning.  A cut log plays its intact part.  It runs in :func:`rsr_ros.nodes.spin.spin_main`
as every node does: SIGINT/SIGTERM stop it with exit 0; a bad log, option or
``--ros-args`` is one line on stderr and exit 2.
"""
from __future__ import annotations

import argparse
import sys
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from rsr_ros.errors import RsrError, UsageError
from rsr_ros.logs.playback import add_play_args, check_play_args, iter_schedule
from rsr_ros.logs.reader import open_log
from rsr_ros.nodes.qos import CLOCK_QOS, publisher
from rsr_ros.nodes.recorder_node import import_message
from rsr_ros.nodes.spin import non_ros_args, spin_main
from rsr_ros.runtime import wire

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


class PlayerNode(Node):
    """Publishers for the played topics and the optional /clock; :meth:`play` publishes the
    log ``path`` as ``args`` say (:func:`parser`), spinning the executor while it waits."""

    def __init__(self, path: str, topics: dict, args):
        super().__init__(NODE_NAME)
        self.path, self.args = path, args
        self.pubs = {}
        for topic, (type_name, qos) in topics.items():
            try:
                cls = import_message(type_name)
            except RsrError as exc:
                self.get_logger().warning(f'not playing {topic}: {exc}')
                continue
            self.pubs[topic] = publisher(self, cls, topic, qos_of(qos))
        if not self.pubs:
            raise UsageError('nothing to play: no topic of the log has a known message type')
        self.clock = (publisher(self, Clock, wire.CLOCK.name, CLOCK_QOS) if args.clock
                      else None)
        self.clock_period = 1.0 / args.clock if args.clock else None

    def play(self, executor) -> None:
        """Wait for subscribers and ``--delay``, then play the log (again with ``--loop``)."""
        self.executor = executor
        self.wait_for_subscribers(self.args.wait_for_subscribers)
        self._sleep(self.args.delay)
        while self.context.ok():
            log = open_log(self.path)
            count = self.play_once(log, self.args)
            self.get_logger().info(f'published {count} messages from {log.path}'
                                   + (f' (log cut: {log.problem})' if log.recovered else ''))
            if not self.args.loop:
                break

    def _sleep(self, seconds: float) -> None:
        """Spin (serve the node's callbacks) for ``seconds``, or until shutdown."""
        end = time.monotonic() + seconds
        while self.context.ok():
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=left)

    def wait_for_subscribers(self, timeout: float) -> None:
        """Block until every publisher has a matched subscription, or ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while self.context.ok():
            missing = sorted(t for t, p in self.pubs.items() if p.get_subscription_count() == 0)
            if not missing:
                return
            if time.monotonic() >= deadline:
                if timeout > 0:
                    self.get_logger().warning(
                        f'no subscriber after {timeout:g} s on {missing}; playing anyway')
                return
            self._sleep(min(WAIT_POLL_S, deadline - time.monotonic()))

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
            while self.context.ok():
                left = wall0 + item.delay - time.monotonic()
                if left <= 0:
                    break
                if self.clock is not None:
                    now = base + (time.monotonic() - wall0) * args.rate * 1e9
                    self.publish_clock(now)
                    left = min(left, self.clock_period)
                self._sleep(left)
            if not self.context.ok():
                break
            self.publish_clock(item.log_time_ns)
            self.pubs[item.topic].publish(item.data)
            count += 1
        return count


def play(path: str, args, ros_args=None, name: str = 'player_node') -> int:
    """Publish ``path`` as ``args`` (:func:`parser`) say; 0 when done or interrupted, 2 (one
    line on stderr, prefixed ``name``) when the node cannot start."""
    check_play_args(args)
    log = open_log(path)
    topics = log.topics()
    if args.topics:
        unknown = sorted(set(args.topics) - set(topics))
        if unknown:
            raise UsageError(f'--topics: {unknown} not in {log.path} (it has {sorted(topics)})')
        topics = {t: v for t, v in topics.items() if t in args.topics}
    if args.clock:
        topics.pop(wire.CLOCK.absolute, None)
    return spin_main(name, lambda: PlayerNode(path, topics, args), ros_args,
                     run=lambda node, executor: node.play(executor))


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
