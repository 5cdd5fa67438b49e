"""belief_node: observations of the human in, the runtime information p out (thin adapter).

Subscribes ``human_observation`` (std_msgs/String, "ROOM:seen" / "ROOM:not_seen"); a "seen"
ends the round.  Publishes ``belief`` (the habit prior p of the next round) and
``belief_posterior`` (this round's posterior) as std_msgs/Float64MultiArray with one
dimension labelled "R1|R4|R8" (rsr_ros.runtime.wire.encode_layout), RELIABLE + TRANSIENT_LOCAL,
depth 1.  All filtering lives in rsr_ros.runtime.belief; formats and QoS are in docs/belief.md.
"""
from __future__ import annotations

import sys

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String

from rsr_ros.errors import ConfigError
from rsr_ros.nodes.common import (declare_parameters, labelled_array, OBSERVATION_QOS,
                                  parameter_values, qos_overrides, spin_main)
from rsr_ros.nodes.common import STATE_QOS as BELIEF_QOS
from rsr_ros.runtime import belief, wire

#: Minimum seconds between two warnings about malformed observations.
WARN_THROTTLE_S = 5.0
#: Observations shown in a warning are cut to this many characters.
SHOWN_CHARS = 60


def _unit_range(low: float = 0.0) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=low, to_value=1.0, step=0.0)]


#: name → (default, descriptor).  Cross-parameter rules are checked in _validate.
PARAMETERS = {
    'rooms': (list(belief.ROOMS), ParameterDescriptor(
        description='candidate rooms, in the order of the published vectors')),
    'p_detect': (belief.P_DETECT, ParameterDescriptor(
        description='P(seen | human in the room looked into); > p_false_alarm',
        floating_point_range=_unit_range())),
    'p_false_alarm': (belief.P_FALSE_ALARM, ParameterDescriptor(
        description='P(seen | human not in the room looked into); < p_detect',
        floating_point_range=_unit_range())),
    'forgetting': (belief.FORGETTING, ParameterDescriptor(
        description='habit forgetting factor lambda in (0, 1] per round; 1 = never forget',
        floating_point_range=_unit_range())),
    'pseudo_count': (belief.PSEUDO_COUNT, ParameterDescriptor(
        description='habit pseudo-count alpha > 0 added to every room (keeps p > 0)')),
    'publish_rate': (1.0, ParameterDescriptor(
        description='Hz; periodic republishing of both beliefs (0 = on change only)')),
}


#: Slowest periodic re-publication (Hz): a timer period must fit rcl's int64 nanoseconds
#: (1e-300 Hz overflowed), and one an hour is already far slower than any use.
MIN_PUBLISH_RATE = 1.0 / 3600.0


def check_parameters(values: dict) -> None:
    """Raise ConfigError naming the parameter if ``values`` (all of PARAMETERS) disagree."""
    belief.BeliefFilter(values['rooms'], values['p_detect'], values['p_false_alarm'],
                        values['forgetting'], values['pseudo_count'])
    rate = values['publish_rate']
    if not (rate == 0.0 or MIN_PUBLISH_RATE <= rate < float('inf')):
        raise ConfigError(f'publish_rate must be 0 (off) or a finite number >= '
                          f'{MIN_PUBLISH_RATE:g} Hz, got {rate!r}')


def to_msg(labels, values) -> Float64MultiArray:
    """A labelled Float64MultiArray: one dimension, label "R1|R4|R8", size = stride = n."""
    return labelled_array(wire.encode_layout(labels), values)


class BeliefNode(Node):
    """Runs a runtime.belief.BeliefFilter on observations; publishes p and the posterior."""

    def __init__(self, **kwargs):
        super().__init__('belief_node', **kwargs)
        declare_parameters(self, PARAMETERS)
        values = self._values()
        check_parameters(values)
        self.filter = self._make_filter(values)
        #: Observations ignored because they were malformed or inconsistent.
        self.ignored = 0
        self._timer = None
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self._belief_pub = self.create_publisher(Float64MultiArray, 'belief', BELIEF_QOS,
                                                 qos_overriding_options=qos_overrides())
        self._posterior_pub = self.create_publisher(
            Float64MultiArray, 'belief_posterior', BELIEF_QOS,
            qos_overriding_options=qos_overrides())
        self.create_subscription(String, 'human_observation', self._on_observation,
                                 OBSERVATION_QOS, qos_overriding_options=qos_overrides())
        self._set_timer(values['publish_rate'])
        self.publish()
        self.get_logger().info(
            f'belief_node ready: rooms {wire.encode_layout(self.filter.labels)}, '
            f'p = {self._fmt(self.filter.p)}')

    # -- parameters ---------------------------------------------------------------------
    def _values(self, overrides=()) -> dict:
        values = parameter_values(self, PARAMETERS, overrides)
        values['rooms'] = list(values['rooms'])
        return values

    @staticmethod
    def _make_filter(values) -> belief.BeliefFilter:
        return belief.BeliefFilter(values['rooms'], values['p_detect'],
                                   values['p_false_alarm'], values['forgetting'],
                                   values['pseudo_count'])

    def _validate(self, parameters) -> SetParametersResult:
        """On-set callback: accept only a consistent set; the reason names the parameter."""
        try:
            check_parameters(self._values(parameters))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        """Post-set callback: new rooms restart the filter; other changes keep its state."""
        names = {p.name for p in parameters}
        if not names & PARAMETERS.keys():
            return
        values = self._values()
        if 'rooms' in names and tuple(values['rooms']) != self.filter.labels:
            self.filter = self._make_filter(values)
            self.get_logger().info(f'rooms changed to {values["rooms"]}: belief restarted')
        else:
            self.filter.set_sensor_model(values['p_detect'], values['p_false_alarm'])
            self.filter.set_habit_model(values['forgetting'], values['pseudo_count'])
        if 'publish_rate' in names:
            self._set_timer(values['publish_rate'])
        self.publish()

    def _set_timer(self, rate: float) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if rate > 0.0:
            # The node clock: with use_sim_time the period is in simulated seconds.
            self._timer = self.create_timer(1.0 / rate, self.publish)

    # -- data flow ----------------------------------------------------------------------
    def _on_observation(self, msg: String) -> None:
        try:
            room, seen = wire.parse_observation(msg.data)
            self.filter.observe(room, seen)
        except wire.BeliefError as exc:
            self.ignored += 1
            self.get_logger().warning(
                f'ignoring observation {msg.data[:SHOWN_CHARS]!r}: {exc}',
                throttle_duration_sec=WARN_THROTTLE_S)
            return
        if seen:  # the human is found: the round ends, p (habit) changes
            self.filter.end_round(room)
            self.get_logger().info(
                f'human found in {room} (round {self.filter.rounds}): '
                f'p = {self._fmt(self.filter.p)}')
            self.publish()
        else:
            self._posterior_pub.publish(to_msg(self.filter.labels, self.filter.posterior))

    def publish(self) -> None:
        """Publish p on ``belief`` and the round posterior on ``belief_posterior``."""
        labels = self.filter.labels
        self._belief_pub.publish(to_msg(labels, self.filter.p))
        self._posterior_pub.publish(to_msg(labels, self.filter.posterior))

    def _fmt(self, values) -> str:
        return ', '.join(f'{r}={v:.3f}' for r, v in zip(self.filter.labels, values))


def main(args=None) -> int:
    """Entry point ``belief_node``: spin until SIGINT or shutdown; 2 on bad parameters."""
    return spin_main('belief_node', BeliefNode, args)


if __name__ == '__main__':
    sys.exit(main())
