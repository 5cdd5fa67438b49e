"""Headless recorder: the loop's topics → ``run.mcap``, written as rosbag2 (Jazzy) would.

Topics are subscribed as their publishers appear in the graph (polled every
``discovery_period`` s), with raw (serialized) subscriptions and the QoS rosbag2 would request:
RELIABLE if every publisher offers it, TRANSIENT_LOCAL if every publisher offers it (so
latched state — goal, belief, active strategy — is recorded even if it was published before
the recorder started).  The publishers' offered QoS goes into the channel metadata.

Timestamps, as rosbag2: log time is the receive time on the node clock (system time, or
/clock time with ``use_sim_time:=true``, in which case messages received before the first
/clock are kept with log time 0); publish time is the DDS source timestamp.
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

import functools
import importlib
import math
import sys

from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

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
#: Parameters that cannot change once the file is open.
FIXED_AFTER_START = ('output', 'chunk_size', 'compression', 'flush_period', 'discovery_period')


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
        # With use_sim_time, messages that arrive while simulated time is still 0 (before
        # the first /clock, or while the simulator holds time at 0 for its subscribers)
        # are kept with log time 0: latched start-up state (belief, goal, the switcher's
        # start decision) is exactly what a replay needs first.
        now = self.get_clock().now().nanoseconds
        self.writer.write(topic, data, now, info.get('source_timestamp') or now,
                          info.get('publication_sequence_number'))

    def close(self) -> None:
        """Finalise the file (summary, footer); safe to call twice."""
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


def main(args=None) -> int:
    """Run until SIGINT/SIGTERM, then finalise the MCAP file and exit (0, or 2 on bad config)."""
    return spin_main('recorder_node', RecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
