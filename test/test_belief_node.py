"""belief_node over ROS: observations in, labelled beliefs out, equal to the core filter."""
import os
import subprocess
import sys
import time

from conftest import assert_stops, read_until, RosHarness
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String

from rsr_ros.nodes.belief_node import BELIEF_QOS, BeliefNode, OBSERVATION_QOS
from rsr_ros.runtime import belief, wire

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(REPO, 'config', 'belief_node.yaml')
#: Published values are the core's float64s sent over CDR: equal up to rounding.
TOL = 1e-12
#: Seconds to wait for discovery or for a message (discovery can take seconds).
WAIT_S = 15.0


@pytest.fixture
def ros():
    """A private context with an executor, the node under test and a probe node."""
    harness = BeliefRos(WAIT_S)
    yield harness
    harness.close()


class BeliefRos(RosHarness):
    """The harness plus a probe with an observation publisher and belief subscribers."""

    def probe(self):
        node = self.add(rclpy.create_node('belief_probe', context=self.context))
        got = {'belief': [], 'belief_posterior': []}
        for topic in got:
            node.create_subscription(Float64MultiArray, topic,
                                     lambda msg, t=topic: got[t].append(msg), BELIEF_QOS)
        pub = node.create_publisher(String, 'human_observation', OBSERVATION_QOS)
        return pub, got


def matches(got, topic, labels, expected):
    if not got[topic]:
        return False
    msg = got[topic][-1]
    decoded = wire.decode_belief(msg)
    return tuple(decoded) == tuple(labels) and np.allclose(
        list(decoded.values()), expected, atol=TOL, rtol=0)


def connect(ros, node):
    pub, got = ros.probe()
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 'discovery of belief_node')
    # TRANSIENT_LOCAL: the probe joined after the first publication and still gets it.
    ros.spin_until(lambda: got['belief'] and got['belief_posterior'], 'the latched belief')
    return pub, got


def test_beliefs_equal_the_core_filter_step_by_step(ros):
    node = ros.add(BeliefNode(context=ros.context,
                              parameter_overrides=[Parameter('publish_rate', value=0.0)]))
    pub, got = connect(ros, node)
    first = got['belief'][0]
    assert len(first.layout.dim) == 2       # rooms, then the identity "seq:N" (size 1)
    assert wire.belief_seq(first) >= 1
    dim = first.layout.dim[0]
    assert (dim.label, dim.size, dim.stride, first.layout.data_offset) == ('R1|R4|R8', 3, 3, 0)
    core = belief.BeliefFilter(['R1', 'R4', 'R8'])  # same defaults as the node
    for text in ['R1:not_seen', 'R8:not_seen', 'R4:seen',    # round 1: found in R4
                 'R4:not_seen', 'R1:seen',                   # round 2: found in R1
                 'R4:not_seen', 'R8:not_seen']:              # round 3, in progress
        room, seen = wire.parse_observation(text)
        core.observe(room, seen)
        if seen:
            core.end_round(room)
        pub.publish(String(data=text))
        ros.spin_until(lambda: matches(got, 'belief_posterior', core.labels, core.posterior),
                       f'the posterior after {text}')
        ros.spin_until(lambda: matches(got, 'belief', core.labels, core.p),
                       f'p after {text}')
    assert node.filter.rounds == 2
    assert not np.allclose(core.p, 1 / 3)  # the checks above saw p change


def test_malformed_observations_are_ignored(ros):
    node = ros.add(BeliefNode(context=ros.context,
                              parameter_overrides=[Parameter('publish_rate', value=0.0)]))
    pub, got = connect(ros, node)
    bad = ['', 'R4', 'R9:seen', 'R1:maybe', 'R1:seen:x', '{"room": "R1"}']
    for text in bad + ['R8:not_seen']:
        pub.publish(String(data=text))
    core = belief.BeliefFilter(['R1', 'R4', 'R8'])
    core.observe('R8', False)
    ros.spin_until(lambda: matches(got, 'belief_posterior', core.labels, core.posterior),
                   'the posterior of the one valid observation')
    assert node.ignored == len(bad)
    assert node.filter.rounds == 0 and node.filter.looks == 1


def test_params_file_is_loaded_and_validated(ros):
    node = ros.add(BeliefNode(context=ros.context,
                              cli_args=['--ros-args', '--params-file', PARAMS_FILE]))
    assert node.get_parameter('p_detect').value == 0.95
    assert node.get_parameter('rooms').value == ['R1', 'R4', 'R8']
    assert node.filter.forgetting == node.get_parameter('forgetting').value
    for name, value in [('p_false_alarm', 0.99), ('forgetting', 0.0), ('pseudo_count', -1.0),
                        ('publish_rate', -1.0), ('rooms', ['R1', 'R1'])]:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful
        assert name in result.reason or 'rooms' in result.reason
    assert node.filter.p_false_alarm == 0.02
    # A consistent pair set together is accepted even though either alone would not be.
    result = node.set_parameters_atomically([Parameter('p_detect', value=0.3),
                                             Parameter('p_false_alarm', value=0.2)])
    assert result.successful
    assert (node.filter.p_detect, node.filter.p_false_alarm) == (0.3, 0.2)


def test_changing_rooms_republishes_a_new_layout(ros):
    node = ros.add(BeliefNode(context=ros.context,
                              parameter_overrides=[Parameter('publish_rate', value=0.0)]))
    pub, got = connect(ros, node)
    assert node.set_parameters([Parameter('rooms', value=['A', 'B'])])[0].successful
    ros.spin_until(lambda: matches(got, 'belief', ('A', 'B'), [0.5, 0.5]), 'the new layout')
    pub.publish(String(data='R1:seen'))  # R1 is no longer a room: ignored
    pub.publish(String(data='B:seen'))
    core = belief.BeliefFilter(['A', 'B'])
    core.observe('B', True)
    core.end_round('B')
    ros.spin_until(lambda: matches(got, 'belief', core.labels, core.p), 'p after B:seen')
    assert node.ignored == 1


def test_publish_rate_republishes(ros):
    node = ros.add(BeliefNode(context=ros.context,
                              parameter_overrides=[Parameter('publish_rate', value=20.0)]))
    _, got = connect(ros, node)
    ros.spin_until(lambda: len(got['belief']) >= 5, 'periodic beliefs at 20 Hz')


def test_node_process_serves_late_joiners_and_stops_on_sigint(ros):
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rsr_ros.nodes.belief_node',
         '--ros-args', '--params-file', PARAMS_FILE],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        read_until(proc, 'belief_node ready', WAIT_S)
        _, got = ros.probe()
        ros.spin_until(lambda: got['belief'], 'the latched belief from the node process')
        assert wire.decode_belief(got['belief'][-1]) == {r: 1 / 3 for r in ('R1', 'R4', 'R8')}
        assert_stops(proc, what='belief_node')
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_publish_timer_runs_on_sim_time(ros):
    node = ros.add(BeliefNode(context=ros.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('publish_rate', value=1.0)]))
    _, got = connect(ros, node)
    clock_node = ros.add(rclpy.create_node('clock_probe', context=ros.context))
    clock = clock_node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
    ros.spin_until(lambda: clock.get_subscription_count() > 0, 'discovery of /clock')
    before, start = len(got['belief']), time.monotonic()
    for step in range(1, 60):  # 59 simulated seconds in about half a wall second
        msg = Clock()
        msg.clock.sec = 1000 + step
        clock.publish(msg)
        for _ in range(3):
            ros.executor.spin_once(timeout_sec=0.002)
    ros.spin_until(lambda: len(got['belief']) - before >= 10, 'beliefs at 1 Hz of sim time')
    assert time.monotonic() - start < 5.0  # at 1 Hz of wall time 10 beliefs take 10 s
    assert node.get_clock().now().nanoseconds >= 1010 * 10**9


def test_a_mark_sent_again_republishes_the_belief_once(ros):
    """Lock-step: sim_node sends a hold's mark again when its acknowledgement is late (every
    RESEND_S wall seconds, so more often on a busy machine).  A mark with a re-publication
    due re-publishes once, whatever the copies: the belief's sequence numbers, which the
    switcher's decision records name, must not depend on the load."""
    from rsr_ros.runtime import handshake
    node = ros.add(BeliefNode(context=ros.context, parameter_overrides=[
        Parameter('lock_step', value=True), Parameter('publish_rate', value=1.0)]))
    first = node.seq
    mark = handshake.parse(handshake.format_mark(7, 12.0, {}, hold=True, belief=True,
                                                 wait_for=('switcher_node',)))
    for _ in range(3):                  # the mark and two re-sent copies
        node._on_lock_step(mark)
    assert node.seq == first + 1
    later = handshake.parse(handshake.format_mark(8, 13.0, {}, belief=True))
    node._on_lock_step(later)
    assert node.seq == first + 2
