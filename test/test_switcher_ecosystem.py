"""switcher_node among ordinary ROS publishers (issue 11, items 2, 3, 5): default-QoS and
best-effort publishers are received, poses per REP 105 (amcl_pose, odom + map→odom), the
goal on goal_pose facing into the room, re-sent after an abort; QoS overridable.
"""
import json
import math

from conftest import RosHarness
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import BatteryState
from std_msgs.msg import String

from rsr_ros.nodes.belief_node import to_msg
from rsr_ros.nodes.qos import SENSOR_QOS, STATE_QOS
from rsr_ros.nodes.switcher_node import goal_yaw, odom_to_map
from rsr_ros.runtime import wire

WAIT_S = 20.0


@pytest.fixture
def ros(files):
    r = RosHarness(WAIT_S, files)
    r.probe = r.add(rclpy.create_node('ecosystem_probe', context=r.context))
    yield r
    r.close()


def test_default_qos_belief_and_best_effort_battery_and_amcl_pose_are_received(ros):
    node = ros.switcher()
    default = QoSProfile(depth=10)              # rclpy's default: reliable, volatile
    belief = ros.probe.create_publisher(type(to_msg(['R1'], [1.0])), 'belief', default)
    battery = ros.probe.create_publisher(BatteryState, 'battery_state', qos_profile_sensor_data)
    amcl = ros.probe.create_publisher(PoseWithCovarianceStamped, 'amcl_pose', default)
    ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in (belief, battery, amcl)),
                   'discovery (QoS compatible)')
    ros.spin_until(lambda: belief.publish(to_msg(['R1', 'R4', 'R8'], [0.2, 0.6, 0.2]))
                   or node.runtime.p is not None, 'the default-QoS belief')
    ros.spin_until(lambda: battery.publish(BatteryState(percentage=1.0))
                   or node.runtime.battery is not None, 'the best-effort battery reading')
    goal = node.runtime.goal
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = 'map'
    msg.pose.pose.position.x, msg.pose.pose.position.y = goal.x, goal.y - 0.3
    ros.spin_until(lambda: amcl.publish(msg) or node.runtime.steps > 0, 'arrival by amcl_pose')
    assert node.rejected['odom'] == 0


def test_odom_frame_poses_go_through_map_to_odom(ros):
    tf = [1.0, -0.5, math.pi / 2]
    node = ros.switcher(pose_source='odom', map_to_odom=tf)
    odom = ros.probe.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
    ros.spin_until(lambda: odom.get_subscription_count() > 0, 'discovery')
    x, y = 2.5, -1.0                            # odom frame: (1 + 1, -0.5 + 2.5) in map
    assert odom_to_map(tf, x, y) == pytest.approx((2.0, 2.0))
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    ros.spin_until(lambda: odom.publish(msg) or node.runtime.pose is not None, 'odom pose')
    assert node.runtime.pose == pytest.approx((2.0, 2.0))
    msg.header.frame_id = 'base_link'
    ros.spin_until(lambda: odom.publish(msg) or node.rejected['odom'] > 0, 'a wrong frame')


def test_goal_pose_faces_into_the_room_and_is_resent_after_an_abort(ros):
    node = ros.switcher(goal_period=0.0)
    got = []
    ros.probe.create_subscription(PoseStamped, 'goal_pose', got.append, STATE_QOS)
    status = ros.probe.create_publisher(String, wire.NAVIGATION_STATUS.name, STATE_QOS)
    ros.spin_until(lambda: got and status.get_subscription_count() > 0, 'the goal')
    goal, fp = node.runtime.goal, node.runtime.fp
    q = got[-1].pose.orientation
    yaw = 2 * math.atan2(q.z, q.w)
    assert yaw == pytest.approx(goal_yaw(fp, goal.node))
    door = fp.positions[fp.node(f'{goal.room}_door')]
    assert math.cos(yaw - math.atan2(goal.y - door[1], goal.x - door[0])) > 0.99
    n = len(got)
    status.publish(String(data=wire.format_navigation_status(1.0, (goal.x, goal.y),
                                                             'aborted', 'no path')))
    ros.spin_until(lambda: len(got) > n, 'the goal re-sent after the abort')
    assert node.resends['abort'] == 1
    assert (got[-1].pose.position.x, got[-1].pose.position.y) == (goal.x, goal.y)
    assert node._output.status()[0] == 'WARN'       # the navigation diagnostic
    status.publish(String(data=wire.format_navigation_status(2.0, (goal.x, goal.y),
                                                             'succeeded', '')))
    ros.spin_until(lambda: node._output.status()[0] == 'OK', 'OK after the success')


def test_every_endpoint_takes_qos_overrides(ros):
    node = ros.switcher(**{'qos_overrides./battery_state.subscription.reliability': 'reliable'})
    names = set(node._parameters)
    for topic in ('/goal_pose', '/decision', '/active_strategy'):
        assert f'qos_overrides.{topic}.publisher.durability' in names
    for topic in ('/belief', '/amcl_pose', '/human_observation'):
        assert f'qos_overrides.{topic}.subscription.reliability' in names
    sub = next(s for s in node.subscriptions if s.topic_name == '/battery_state')
    assert sub.qos_profile.reliability.name == 'RELIABLE'
    assert SENSOR_QOS.reliability.name == 'BEST_EFFORT'     # the shared profile is not changed
    assert json.loads(json.dumps(node.runtime.status()))['wait_kind'] == 'arrival'
