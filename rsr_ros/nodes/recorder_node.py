"""Headless recorder: the loop's topics → ``run.mcap``, written as rosbag2 (Jazzy) would.

Topics are subscribed as their publishers appear in the graph (polled every
``discovery_period`` s), with raw (serialized) subscriptions and the QoS rosbag2 would request:
RELIABLE if every publisher offers it, TRANSIENT_LOCAL if every publisher offers it (so
latched state — goal, belief, active strategy — is recorded even if it was published before
the recorder started).  The publishers' offered QoS goes into the channel metadata.

Timestamps, as rosbag2: log time is the receive time on the node clock (system time, or
/clock time with ``use_sim_time:=true``, in which case messages received before the first
/clock are kept with log time 0); publish time is the DDS source timestamp.

Messages are taken in batches: a wake-up waits BATCH_S, then takes every message waiting on
every subscription (the node clock's /clock too) and writes them in the order they were
received.  Each message's log time is its own DDS receive timestamp, on /clock time the
/clock message received last before it: exact, however late the batch runs.  rclpy's
executor costs about as much per wake-up as everything else per message, and the loop's
readings come one at a time, three per publish step.

SIGINT/SIGTERM finalise the file (summary, footer) and exit; chunks are flushed every
``flush_period`` s so a SIGKILL loses at most that much.

The request QoS may be overridden by parameters, as on every node
(``qos_overrides./<topic>.subscription.<policy>``); it is fixed when a topic is first
subscribed (rclpy declares the override parameters read-only then).

The recorder never overwrites: without ``output`` it writes a fresh bag directory named after
the time (``rosbag2_YYYY_MM_DD-HH_MM_SS/``, rosbag2's default), and an ``output`` that
already holds a log is refused with a one-line error (exit 2) — a restart after a crash
must not destroy the recoverable log.
"""
from __future__ import annotations

from bisect import bisect_right
from collections import deque
import functools
import importlib
import math
import sys
import time

from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg

from rsr_ros.errors import ConfigError, RsrError
from rsr_ros.logs import msgdefs
from rsr_ros.logs.writer import (COMPRESSIONS, DEFAULT_CHUNK_SIZE, default_output, McapWriter,
                                 qos_profile)
from rsr_ros.nodes import param_paths
from rsr_ros.nodes.qos import subscription
from rsr_ros.nodes.spin import spin_main
from rsr_ros.runtime import wire

#: Depth of the recorder's subscriptions (rosbag2's default request QoS depth).
SUBSCRIPTION_DEPTH = 10
#: Parameters that cannot change once the file is open (``use_sim_time``: the node clock's
#: /clock subscription is the recorder's from the start).
FIXED_AFTER_START = ('output', 'chunk_size', 'compression', 'flush_period', 'discovery_period',
                     'use_sim_time')
#: Wall seconds a wake-up waits for more messages before it takes every waiting one (a
#: batch: one executor wake-up for several messages).  The readings' depth (10, rosbag2's)
#: holds 2 ms of a 5 kHz topic.
BATCH_S = 0.002
#: The node clock's topic, and the recorder's subscription of it: best effort (it matches
#: every publisher), deep enough for the /clock messages of a batch.
CLOCK_TOPIC = '/clock'
CLOCK_SUB_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                           durability=DurabilityPolicy.VOLATILE)
#: /clock messages remembered to time the messages of a batch by their receive timestamps
#: (a batch holds a few).
CLOCK_HISTORY = 256


def type_name_of(msg) -> str:
    """``'pkg/msg/Type'`` of an rclpy message instance or class."""
    cls = msg if isinstance(msg, type) else type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def write_ros_message(writer: McapWriter, topic: str, msg, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
    """Serialize an rclpy message and append it (adding the topic on first use)."""
    if topic not in writer.topics:
        writer.add_topic(topic, type_name_of(msg))
    writer.write(topic, serialize_message(msg), log_time_ns, publish_time_ns)


def import_message(type_name: str):
    """Return the class of ``pkg/msg/Type`` from a declared message package only.

    The name comes from a log or the graph: :func:`rsr_ros.logs.msgdefs.allowed_type` checks
    it first (TypeNotAllowed, exit 2), so only ``<declared package>.msg`` is ever imported.
    """
    package, name = msgdefs.allowed_type(type_name)
    try:
        cls = getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise msgdefs.TypeNotAllowed(f'message type {type_name!r} is not installed') from None
    if not isinstance(cls, type) or not hasattr(cls, 'get_fields_and_field_types'):
        raise msgdefs.TypeNotAllowed(f'{type_name!r} is not a message type')
    return cls


def offered_qos(profile) -> dict:
    """Convert an rclpy QoSProfile to the dict rosbag2 records in ``offered_qos_profiles``."""
    return qos_profile(
        history=profile.history.name.lower(), depth=profile.depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        liveliness=profile.liveliness.name.lower(),
        deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
        lease_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def request_qos(profiles) -> QoSProfile:
    """rosbag2's ``adapt_request_to_offers``: the strongest QoS every publisher satisfies."""
    profiles = list(profiles)
    reliable = bool(profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def check_parameter(name: str, value) -> str | None:
    """Why ``value`` is not acceptable for parameter ``name``, or None if it is."""
    if name == 'topics':
        bad = [t for t in value if not t.startswith('/')]
        if bad:
            return f"parameter 'topics' needs absolute topic names, got {bad}"
    if name == 'chunk_size' and value <= 0:
        return f"parameter 'chunk_size' must be > 0 bytes, got {value}"
    if name in ('flush_period', 'discovery_period') and not (
            math.isfinite(value) and value >= 0):
        return f'parameter {name!r} must be a finite number >= 0 s, got {value}'
    if name == 'discovery_period' and value == 0:
        return "parameter 'discovery_period' must be > 0 s"
    if name == 'compression' and value not in COMPRESSIONS:
        return f"parameter 'compression' must be one of {sorted(COMPRESSIONS)}, got {value!r}"
    if name == 'output':
        try:
            param_paths.output_path(name, value)
        except ConfigError as exc:
            return str(exc)
    return None


class RecorderNode(Node):
    """Subscribes to the configured topics as they appear and writes them to one MCAP file."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self._declare('output', '', ParameterType.PARAMETER_STRING,
                      'path of a new run.mcap, or a directory (gets run.mcap + metadata.yaml); '
                      "'' = a new rosbag2_<time>/ directory; an existing log is refused")
        self._declare('topics', list(wire.RECORDED_TOPICS), ParameterType.PARAMETER_STRING_ARRAY,
                      'absolute topic names to record (default: every topic of the loop, '
                      'wire.RECORDED_TOPICS); types come from the graph')
        self._declare('chunk_size', DEFAULT_CHUNK_SIZE, ParameterType.PARAMETER_INTEGER,
                      'MCAP chunk size in bytes (uncompressed) before a chunk is closed')
        self._declare('flush_period', 1.0, ParameterType.PARAMETER_DOUBLE,
                      'seconds between chunk flushes (0: only when a chunk is full)')
        self._declare('compression', 'zstd', ParameterType.PARAMETER_STRING,
                      'chunk compression: zstd, lz4 or none')
        self._declare('discovery_period', 0.2, ParameterType.PARAMETER_DOUBLE,
                      'seconds between polls of the graph for new topics')
        values = {name: self.get_parameter(name).value for name in (
            'output', 'topics', 'chunk_size', 'flush_period', 'compression',
            'discovery_period')}
        for name, value in values.items():
            reason = check_parameter(name, value)
            if reason:
                raise ConfigError(reason)
        self.add_on_set_parameters_callback(self._on_set)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._clock_sub = self._clock_callback = None
        self._clocks: deque = deque(maxlen=CLOCK_HISTORY)  # (receive ns, /clock ns)
        self._batch: list = []
        self._taking = False
        if self._sim_time:
            # rclpy's TimeSource takes /clock best effort at depth 1: between two batches
            # every /clock but the last would be lost, and the messages received between
            # them timed by an older one.  The recorder subscribes /clock itself, deep
            # enough for a batch, and feeds each message to the node clock.
            for sub in [s for s in self.subscriptions if s.topic_name == CLOCK_TOPIC]:
                self._clock_callback = sub.callback
                self.destroy_subscription(sub)
            if self._clock_callback is not None:
                self._clock_sub = self.create_subscription(ClockMsg, CLOCK_TOPIC, self._on_clock,
                                                           CLOCK_SUB_QOS)
        self.writer = McapWriter(param_paths.output_path('output', values['output'])
                                 or default_output(),
                                 chunk_size=values['chunk_size'],
                                 compression=values['compression'])
        try:        # a stop (SIGINT) while starting must leave a whole file too
            self._topics = set(values['topics'])
            self._subscriptions_by_topic = {}
            self._warned = set()
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(values['discovery_period'], self.discover, clock=steady)
            if values['flush_period'] > 0:
                self.create_timer(values['flush_period'], self.writer.flush, clock=steady)
            self.get_logger().info(f'recording {sorted(self._topics)} to {self.writer.path}')
            self.discover()
        except BaseException:
            self.close()
            raise

    def _declare(self, name, default, kind, description):
        self.declare_parameter(name, default, ParameterDescriptor(
            name=name, type=kind, description=description))

    def _on_set(self, params) -> SetParametersResult:
        for param in params:
            if param.name in FIXED_AFTER_START:
                return SetParametersResult(
                    successful=False, reason=f'{param.name!r} cannot change while recording')
            reason = check_parameter(param.name, param.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        for param in params:
            if param.name == 'topics':
                self._topics = set(param.value)
        return SetParametersResult(successful=True)

    def discover(self) -> None:
        """Subscribe to wanted topics that now have publishers; drop unwanted ones."""
        for topic in [t for t in self._subscriptions_by_topic if t not in self._topics]:
            self.destroy_subscription(self._subscriptions_by_topic.pop(topic))
        for topic, types in self.get_topic_names_and_types():
            if topic not in self._topics or topic in self._subscriptions_by_topic:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: wait to see what is offered
            type_name = publishers[0].topic_type
            if len(set(types)) > 1:
                self._warn_once(topic, f'{topic} has several types {types}; recording '
                                       f'{type_name}')
            try:
                msg_class = import_message(type_name)
                type_hash = str(publishers[0].topic_type_hash)
                self.writer.add_topic(
                    topic, type_name, [offered_qos(p.qos_profile) for p in publishers],
                    type_hash=type_hash if type_hash.startswith('RIHS') else None)
            except (ImportError, AttributeError, ValueError, RsrError) as exc:
                self._warn_once(topic, f'cannot record {topic} ({type_name}): {exc}')
                continue
            qos = request_qos(p.qos_profile for p in publishers)
            self._subscriptions_by_topic[topic] = subscription(
                self, msg_class, topic, functools.partial(self._on_message, topic), qos,
                raw=True)
            self.get_logger().info(
                f'recording {topic} [{type_name}] {qos.reliability.name.lower()}/'
                f'{qos.durability.name.lower()}')

    def _warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        self._batch.append((_received(info), topic, data, info))
        self._take_all()

    def _on_clock(self, msg, info: dict) -> None:
        self._take_clock(msg, info)
        self._take_all()

    def _take_clock(self, msg, info: dict) -> None:
        self._clocks.append((_received(info), msg.clock.sec * 1_000_000_000 + msg.clock.nanosec))
        self._clock_callback(msg)           # the node clock (rclpy's TimeSource)

    def _take_all(self) -> None:
        """After BATCH_S, every waiting message of every subscription, written in the order
        they were received (see the module docstring)."""
        if self._taking:
            return
        self._taking = True
        try:
            if BATCH_S > 0:
                time.sleep(BATCH_S)
            if self._clock_sub is not None:
                while (got := _take(self._clock_sub)) is not None:
                    self._take_clock(*got)
            for topic, sub in self._subscriptions_by_topic.items():
                while (got := _take(sub)) is not None:
                    self._batch.append((_received(got[1]), topic, got[0], got[1]))
            batch, self._batch = self._batch, []
            batch.sort(key=lambda item: item[0])
            for received, topic, data, info in batch:
                log = self._log_time(received)
                self.writer.write(topic, data, log, info.get('source_timestamp') or log,
                                  info.get('publication_sequence_number'))
        finally:
            self._taking = False

    def _log_time(self, received: int) -> int:
        """The node clock at a receive timestamp: system time, or the /clock received last
        before it.  With use_sim_time, messages that arrive while simulated time is still 0
        (before the first /clock, or while the simulator holds time at 0 for its
        subscribers) are kept with log time 0: latched start-up state (belief, goal, the
        switcher's start decision) is exactly what a replay needs first."""
        if not self._sim_time:
            return received
        if self._clock_sub is None:     # no /clock subscription found to take over
            return self.get_clock().now().nanoseconds
        k = bisect_right(self._clocks, (received, math.inf))
        if k:
            return self._clocks[k - 1][1]
        # before every /clock remembered: the first one's time if older ones were forgotten
        return self._clocks[0][1] if len(self._clocks) == self._clocks.maxlen else 0

    def close(self) -> None:
        """Take what is waiting, then finalise the file (summary, footer); safe to call
        twice."""
        if not self.writer.closed and hasattr(self, '_subscriptions_by_topic'):
            try:
                self._take_all()
            except Exception:  # noqa: BLE001 - a stop must finalise the file whatever fails
                pass
        self.writer.close()

    def destroy_node(self):
        """Finalise the file first: a stop (SIGINT, SIGTERM, shutdown) must leave a whole log."""
        closing = not self.writer.closed
        self.close()
        try:
            return super().destroy_node()
        finally:            # after the node's /rosout publisher is gone: to the console only
            if closing:
                self.get_logger().info(
                    f'wrote {self.writer.message_count} messages to {self.writer.path}')


def _received(info: dict) -> int:
    """A message's receive timestamp (ns, system time); now where the middleware gives none."""
    return info.get('received_timestamp') or time.time_ns()


def _take(sub):
    """The next waiting message of ``sub`` as (message, info), None when none waits."""
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, sub.raw)


def main(args=None) -> int:
    """Run until SIGINT/SIGTERM, then finalise the MCAP file and exit (0, or 2 on bad config)."""
    return spin_main('recorder_node', RecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
