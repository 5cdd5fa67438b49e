"""belief_node: observations of the human in, the runtime information p out (thin adapter).

Subscribes ``human_observation`` (std_msgs/String, "ROOM:seen" / "ROOM:not_seen"); a "seen"
ends the round.  Publishes ``belief`` (the habit prior p of the next round) and
``belief_posterior`` (this round's posterior) as std_msgs/Float64MultiArray with one
dimension labelled "R1|R4|R8" (rsr_ros.runtime.wire.encode_layout), RELIABLE + TRANSIENT_LOCAL,
depth 1, and, before each belief whose values changed, ``belief_forecast``: the beliefs
each room's find would give at the next round start (BeliefFilter.forecast,
wire.forecast_fields; the strategy library prefetches them), with the same QoS.
All filtering lives in rsr_ros.runtime.belief; formats and QoS are in docs/belief.md.
"""
from __future__ import annotations

import sys

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout, String

from rsr_ros.errors import ConfigError
from rsr_ros.nodes.lock_step import BELIEF, Follower, RESEND_S, SWITCHER
from rsr_ros.nodes.parameters import ParameterTable
from rsr_ros.nodes.qos import OBSERVATION_QOS, publisher, subscription
from rsr_ros.nodes.qos import STATE_QOS as BELIEF_QOS
from rsr_ros.nodes.spin import spin_main
from rsr_ros.runtime import belief, handshake, wire
from rsr_ros.runtime.horizon import Horizon

#: Minimum seconds between two warnings about malformed observations.
WARN_THROTTLE_S = 5.0
#: Observations shown in a warning are cut to this many characters.
SHOWN_CHARS = 60


def _unit_range(low: float = 0.0) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=low, to_value=1.0, step=0.0)]


#: name → (default, descriptor).  Cross-parameter rules are checked by check_parameters.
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
    'lock_step': (False, ParameterDescriptor(
        description='acknowledge observations on /lock_step, publish the belief a sighting '
                    'causes only once switcher_node has processed the sighting, and '
                    're-publish where sim_node marks a re-publication due (the order of the '
                    'in-process loop; docs/demo.md "Lock-step")',
        read_only=True)),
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


def labelled_array(label: str, values) -> Float64MultiArray:
    """A Float64MultiArray with one dimension labelled ``label`` (e.g. "R1|R4|R8")."""
    data = [float(v) for v in values]
    dim = MultiArrayDimension(label=label, size=len(data), stride=len(data))
    return Float64MultiArray(layout=MultiArrayLayout(dim=[dim], data_offset=0), data=data)


def forecast_message(points, labels) -> dict:
    """The fields of a ``belief_forecast`` message (wire.forecast_fields) as message objects."""
    f = wire.forecast_fields(points, labels)
    dims = [MultiArrayDimension(**d) for d in f['layout']['dim']]
    return {'layout': MultiArrayLayout(dim=dims, data_offset=f['layout']['data_offset']),
            'data': f['data']}


def to_msg(labels, values, seq: int | None = None) -> Float64MultiArray:
    """A labelled Float64MultiArray: one dimension, label "R1|R4|R8", size = stride = n;
    with ``seq`` a second one, "seq:N" size 1 stride 1, that identifies the message
    (wire.belief_seq: decision records name the belief they used by it)."""
    msg = labelled_array(wire.encode_layout(labels), values)
    if seq is not None:
        msg.layout.dim.append(MultiArrayDimension(**wire.belief_seq_dimension(seq)))
    return msg


class BeliefNode(Node):
    """Runs a runtime.belief.BeliefFilter on observations; publishes p and the posterior."""

    def __init__(self, **kwargs):
        super().__init__('belief_node', **kwargs)
        self.params = ParameterTable(self, PARAMETERS, check_parameters, self._apply)
        values = self.params.values()
        self.filter = self._make_filter(values)
        #: Observations ignored because they were malformed or inconsistent.
        self.ignored = 0
        #: Observations received, beliefs published (the last one's sequence number).
        self.received = self.seq = 0
        self._pending = None        # lock-step: the sighting whose belief waits
        self._hold = None           # lock-step: the observation hold to acknowledge
        self._mark = 0              # lock-step: the last mark acknowledged
        self._republished = 0       # lock-step: the last mark re-published at
        # the switcher's acknowledgements matter for their counts only: horizons unparsed
        self._lock = Follower(self, BELIEF, self._on_lock_step, horizons=False) \
            if values['lock_step'] else None
        self._belief_msg, self._switcher_belief = None, 0
        self._timer, self._period = None, None
        self._belief_pub = publisher(self, Float64MultiArray, wire.BELIEF.name, BELIEF_QOS)
        self._posterior_pub = publisher(self, Float64MultiArray, wire.BELIEF_POSTERIOR.name,
                                        BELIEF_QOS)
        self._forecast_pub = publisher(self, Float64MultiArray, wire.BELIEF_FORECAST.name,
                                       BELIEF_QOS)
        self._published_p = None    # the values of the last belief published
        subscription(self, String, wire.HUMAN_OBSERVATION.name, self._on_observation,
                     OBSERVATION_QOS)
        if self._lock is not None:
            self.create_timer(RESEND_S, self._resend,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._set_timer(values['publish_rate'])
        self.publish()
        self._ack()
        self.get_logger().info(
            f'belief_node ready: rooms {wire.encode_layout(self.filter.labels)}, '
            f'p = {self._fmt(self.filter.p)}')

    # -- parameters ---------------------------------------------------------------------
    @staticmethod
    def _make_filter(values) -> belief.BeliefFilter:
        return belief.BeliefFilter(list(values['rooms']), values['p_detect'],
                                   values['p_false_alarm'], values['forgetting'],
                                   values['pseudo_count'])

    def _apply(self, values: dict, names: set) -> None:
        """After a set: new rooms restart the filter; other changes keep its state."""
        rooms = list(values['rooms'])
        if 'rooms' in names and tuple(rooms) != self.filter.labels:
            self.filter = self._make_filter(values)
            self.get_logger().info(f'rooms changed to {rooms}: belief restarted')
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
        self._period = 1.0 / rate if rate > 0.0 else None
        if rate > 0.0 and self._lock is None:     # lock-step: re-published at marks
            # The node clock: with use_sim_time the period is in simulated seconds.
            self._timer = self.create_timer(1.0 / rate, self.publish)

    # -- data flow ----------------------------------------------------------------------
    def _on_observation(self, msg: String) -> None:
        self.received += 1
        try:
            room, seen = wire.parse_observation(msg.data)
            self.filter.observe(room, seen)
        except wire.WireError as exc:
            self.ignored += 1
            self.get_logger().warning(
                f'ignoring observation {msg.data[:SHOWN_CHARS]!r}: {exc}',
                throttle_duration_sec=WARN_THROTTLE_S)
            self._ack()
            return
        if seen:  # the human is found: the round ends, p (habit) changes
            self.filter.end_round(room)
            self.get_logger().info(
                f'human found in {room} (round {self.filter.rounds}): '
                f'p = {self._fmt(self.filter.p)}')
            if self._lock is not None:      # after the switcher has consumed the sighting
                self._pending = self.received
                return
            self.publish()
        else:
            self._posterior_pub.publish(to_msg(self.filter.labels, self.filter.posterior))
        self._ack()

    def _on_lock_step(self, rec: dict) -> None:
        """Lock-step: a sim_node mark (a re-publication due, an observation hold to
        acknowledge) or the switcher's acknowledgement (a sighting's belief may go out)."""
        if rec['node'] == handshake.SIMULATOR:
            # a periodic re-publication, at this mark: once, however often sim_node sends
            # the mark again (a late acknowledgement re-sends a hold's mark every RESEND_S
            # wall seconds, so a busy machine gets more copies)
            if rec['belief'] and rec['mark'] > self._republished:
                self._republished = rec['mark']
                self.publish()
                self._mark = max(self._mark, rec['mark'])
            if BELIEF in rec['for']:
                self._hold = rec
            self._ack()
            return
        if rec['node'] != SWITCHER:
            return
        self._switcher_belief = rec['belief']
        if self._pending is not None and rec['observation'] >= self._pending:
            self._pending = None
            self.publish()
            self._ack()

    def _resend(self) -> None:
        """Lock-step: the last belief again (same sequence number) while the switcher's
        acknowledgements say it lacks it (a volatile subscriber gets no latched message)."""
        if self._pending is None and self._belief_msg is not None \
                and self._switcher_belief < self.seq:
            self._belief_pub.publish(self._belief_msg)

    def _ack(self) -> None:
        """Lock-step: the last mark done (an observation hold once its observations are
        processed), observations processed, the last belief's sequence number and the
        re-publication schedule; a sighting's belief still waiting holds it back."""
        if self._lock is None or self._pending is not None:
            return
        if self._hold is not None and self.received >= self._hold['observation']:
            self._mark = max(self._mark, self._hold['mark'])
            self._hold = None
        period = self._period
        self._lock.ack({'mark': self._mark, 'observation': self.received, 'belief': self.seq},
                       horizon=Horizon(republish=None if period is None else (period, period)))

    def publish(self) -> None:
        """Publish p on ``belief`` and the round posterior on ``belief_posterior``; when p
        changed, its forecast on ``belief_forecast`` before them."""
        labels = self.filter.labels
        p = (labels, tuple(float(v) for v in self.filter.p))
        if p != self._published_p:      # first, so the switcher has it with the belief
            self._published_p = p
            self._forecast_pub.publish(Float64MultiArray(**forecast_message(
                self.filter.forecast(), labels)))
        self.seq += 1
        self._belief_msg = to_msg(labels, self.filter.p, self.seq)
        self._belief_pub.publish(self._belief_msg)
        self._posterior_pub.publish(to_msg(labels, self.filter.posterior))

    def _fmt(self, values) -> str:
        return ', '.join(f'{r}={v:.3f}' for r, v in zip(self.filter.labels, values))


def main(args=None) -> int:
    """Entry point ``belief_node``: spin until SIGINT or shutdown; 2 on bad parameters."""
    return spin_main('belief_node', BeliefNode, args)


if __name__ == '__main__':
    sys.exit(main())
