"""The recorder and the player take QoS overrides from parameters, as the other nodes do
(issue 19, item 8): ``qos_overrides./<topic>.<subscription|publisher>.reliability``."""
import signal
import subprocess
import sys

from conftest import RosHarness
import rclpy
from rclpy import serialization
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from rsr_ros.logs.writer import McapWriter, qos_profile
from rsr_ros.nodes.recorder_node import RecorderNode

WAIT_S = 60.0
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
BEST_EFFORT = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
#: Messages of the played log, 10 ms apart.
COUNT = 20


def test_recorder_subscription_qos_is_overridable(tmp_path):
    ros = RosHarness(wait_s=WAIT_S)
    try:
        probe = ros.add(rclpy.create_node('qos_probe', context=ros.context))
        pubs = [probe.create_publisher(String, topic, RELIABLE)
                for topic in ('/chatter', '/other')]
        ros.add(RecorderNode(context=ros.context, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'run.mcap')),
            Parameter('topics', value=['/chatter', '/other']),
            Parameter('discovery_period', value=0.1),
            Parameter('qos_overrides./chatter.subscription.reliability', value='best_effort')]))
        ros.spin_until(lambda: all(p.get_subscription_count() == 1 for p in pubs),
                       'the recorder subscribed')
        chatter = probe.get_subscriptions_info_by_topic('/chatter')
        other = probe.get_subscriptions_info_by_topic('/other')
    finally:
        ros.close()
    assert [i.qos_profile.reliability for i in chatter] == [ReliabilityPolicy.BEST_EFFORT]
    assert [i.qos_profile.reliability for i in other] == [ReliabilityPolicy.RELIABLE]


def test_player_publisher_qos_is_overridable_and_sigint_stops_it(tmp_path):
    log = tmp_path / 'run.mcap'
    with McapWriter(str(log)) as writer:          # recorded from a reliable publisher
        writer.add_topic('/chatter', 'std_msgs/msg/String', [qos_profile(depth=50)])
        for i in range(COUNT):
            writer.write('/chatter', serialization.serialize_message(String(data=str(i))),
                         (i + 1) * 10_000_000)
    ros = RosHarness(wait_s=WAIT_S)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rsr_ros.nodes.player_node', str(log), '--loop',
         '--wait-for-subscribers', str(WAIT_S), '--ros-args',
         '-p', 'qos_overrides./chatter.publisher.reliability:=best_effort'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        listener = ros.add(rclpy.create_node('qos_listener', context=ros.context))
        got = []
        listener.create_subscription(String, '/chatter', lambda m: got.append(m.data),
                                     BEST_EFFORT)
        ros.spin_until(lambda: len(got) >= COUNT or proc.poll() is not None, 'played messages')
        offered = listener.get_publishers_info_by_topic('/chatter')
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        ros.close()
    assert proc.returncode == 0 and 'Traceback' not in out, out
    assert len(got) >= COUNT, out
    assert [i.qos_profile.reliability for i in offered] == [ReliabilityPolicy.BEST_EFFORT]
