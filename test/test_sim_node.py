"""sim_node over ROS: /clock advances, odom/battery stream, a goal moves the robot, SIGINT."""
import os
import subprocess
import sys
import time

from conftest import assert_stops, read_until, RosHarness
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, Vector3
from nav_msgs.msg import OccupancyGrid, Odometry
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, LaserScan
from std_msgs.msg import (Float64MultiArray, Int32, MultiArrayDimension, MultiArrayLayout,
                          String)
from visualization_msgs.msg import MarkerArray

from rsr_ros.errors import ConfigError
from rsr_ros.nodes.sim_node import (CLOCK_QOS, OBSERVATION_QOS, parse_waits, SimNode, STATE_QOS,
                                    STATE_SUB_QOS, STREAM_QOS)
from rsr_ros.runtime import wire
from rsr_ros.sim.sensing import Observation

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(REPO, 'config', 'sim_node.yaml')
#: Seconds to wait for discovery or for a message.
WAIT_S = 20.0
#: Odometry within this distance (m) of the goal waypoint counts as arrived (the goal is
#: 0.05 m off it; the planner stops within 0.08 m of the goal).
ARRIVED_M = 0.15


@pytest.fixture
def ros():
    harness = RosHarness(WAIT_S)
    yield harness.context, harness.add, harness.spin_until
    harness.close()


def probe(context, add):
    node = add(rclpy.create_node('sim_probe', context=context,
                                 parameter_overrides=[Parameter('use_sim_time', value=True)]))
    got = {k: [] for k in ('clock', 'odom', 'battery', 'human_observation', 'human_truth')}
    node.create_subscription(Clock, '/clock', got['clock'].append, CLOCK_QOS)
    node.create_subscription(Odometry, 'odom', got['odom'].append, STREAM_QOS)
    node.create_subscription(BatteryState, 'battery_state', got['battery'].append, STREAM_QOS)
    node.create_subscription(String, 'human_observation', got['human_observation'].append,
                             OBSERVATION_QOS)
    node.create_subscription(String, 'human_truth', got['human_truth'].append, STATE_QOS)
    goal = node.create_publisher(PoseStamped, 'goal_pose', STATE_QOS)
    return node, got, goal


def seconds(t):
    return t.sec + 1e-9 * t.nanosec


def test_streams_and_goal(ros):
    context, add, spin_until = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter('seed', value=3), Parameter('missed_detection', value=0.0),
        Parameter('false_alarm', value=0.0)]))
    sim.sim.human.place('R4')
    node, got, goal_pub = probe(context, add)
    spin_until(lambda: len(got['clock']) > 3 and got['odom'] and got['battery'],
               'clock, odom and battery')
    times = [seconds(m.clock) for m in got['clock']]
    assert times == sorted(times) and times[-1] > times[0]
    odom, bat = got['odom'][-1], got['battery'][-1]
    assert odom.header.frame_id == 'odom' and odom.child_frame_id == 'base_link'   # REP 105
    assert 0.0 < bat.percentage <= 1.0 and bat.present
    spin_until(lambda: got['human_truth'] and got['human_truth'][-1].data == 'R4', 'truth R4')
    # the probe's clock follows /clock (use_sim_time)
    spin_until(lambda: node.get_clock().now().nanoseconds > 0, 'sim time on the probe')
    spin_until(lambda: goal_pub.get_subscription_count() > 0, 'discovery of goal')
    look = sim.sim.fp.positions[sim.sim.fp.node('R4_look')]
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = float(look[0]) + 0.05, float(look[1])
    goal_pub.publish(goal)

    def at_goal():
        if not got['odom']:
            return False
        q = got['odom'][-1].pose.pose.position
        return (q.x - look[0]) ** 2 + (q.y - look[1]) ** 2 < ARRIVED_M ** 2

    spin_until(at_goal, 'odometry at R4_look')
    spin_until(lambda: got['human_observation'], 'an observation at R4_look')
    obs = wire.parse_stamped_observation(got['human_observation'][0].data)
    assert (obs.room, obs.seen) and obs.stamp > 0.0       # stamped with simulated time
    drained = [m.percentage for m in got['battery']]
    assert all(m.current < 0.0 for m in got['battery'])   # not charging: current < 0
    assert min(drained) < 1.0 and \
        got['battery'][-1].power_supply_status != BatteryState.POWER_SUPPLY_STATUS_CHARGING


def test_map_scan_markers_status_and_cmd_vel(ros):
    context, add, spin_until = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter('seed', value=1), Parameter('fail_abort', value=1.0)]))
    node = add(rclpy.create_node('bed_probe', context=context))
    got = {k: [] for k in ('map', 'scan', 'amcl', 'status', 'static', 'markers')}
    node.create_subscription(OccupancyGrid, 'map', got['map'].append, STATE_QOS)
    node.create_subscription(LaserScan, 'scan', got['scan'].append, STREAM_QOS)
    node.create_subscription(PoseWithCovarianceStamped, 'amcl_pose', got['amcl'].append,
                             STATE_QOS)
    node.create_subscription(String, wire.NAVIGATION_STATUS.name, got['status'].append,
                             OBSERVATION_QOS)
    node.create_subscription(MarkerArray, 'map_markers', got['static'].append, STATE_QOS)
    node.create_subscription(MarkerArray, 'markers', got['markers'].append, STATE_QOS)
    goal_pub = node.create_publisher(PoseStamped, 'goal_pose', STATE_QOS)
    cmd_pub = node.create_publisher(Twist, 'cmd_vel', 10)
    belief_pub = node.create_publisher(Float64MultiArray, 'belief', 10)
    strategy_pub = node.create_publisher(Int32, 'active_strategy', 10)
    spin_until(lambda: got['map'] and got['static'] and got['scan'] and got['amcl'],
               'latched map and markers, scan, amcl_pose')
    grid = got['map'][0]
    assert grid.header.frame_id == 'map' and len(grid.data) == grid.info.width * \
        grid.info.height and 100 in grid.data and 0 in grid.data
    scan = got['scan'][-1]
    assert len(scan.ranges) == 360 and scan.range_max == pytest.approx(3.5)
    assert got['amcl'][-1].header.frame_id == 'map'
    assert {m.ns for m in got['static'][0].markers} >= {'rooms', 'waypoints', 'dock'}
    # an injected abort (fail_abort 1) is reported on navigation_status
    spin_until(lambda: goal_pub.get_subscription_count() > 0, 'discovery of goal')
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = 9.4, 5.4
    goal_pub.publish(goal)
    spin_until(lambda: any(wire.parse_navigation_status(m.data)['status'] == 'aborted'
                           for m in got['status']), 'an aborted navigation status')
    first = wire.parse_navigation_status(got['status'][0].data)
    assert first['status'] == 'active' and first['goal'] == {'x': 9.4, 'y': 5.4}
    # belief and strategy are drawn
    spin_until(lambda: belief_pub.get_subscription_count() > 0 and
               strategy_pub.get_subscription_count() > 0, 'discovery of belief, strategy')
    belief_pub.publish(wire_belief([0.7, 0.1, 0.2]))
    strategy_pub.publish(Int32(data=2))

    def drawn():
        texts = {m.text for a in got['markers'] for m in a.markers}
        return 'R1 0.70' in texts and 'active strategy: ρ2' in texts
    spin_until(drawn, 'belief and strategy markers')
    # cmd_vel drives the (stopped) robot
    x0 = sim.sim.true_pose.x
    spin_until(lambda: cmd_pub.get_subscription_count() > 0, 'discovery of cmd_vel')
    spin_until(lambda: cmd_pub.publish(Twist(linear=Vector3(x=-0.2))) or
               abs(sim.sim.true_pose.x - x0) > 0.1, 'the robot moving on cmd_vel')


def wire_belief(p):
    dim = MultiArrayDimension(label=wire.encode_layout(['R1', 'R4', 'R8']), size=3, stride=3)
    return Float64MultiArray(layout=MultiArrayLayout(dim=[dim]), data=[float(q) for q in p])


#: Every endpoint of sim_node: (topic, publisher | subscription); /tf, /tf_static only
#: with tf2_msgs, /lock_step only with lock_step.
SIM_ENDPOINTS = [(t, 'publisher') for t in (
    '/clock', '/odom', '/battery_state', '/human_observation', '/human_truth', '/amcl_pose',
    '/scan', '/' + wire.NAVIGATION_STATUS.name, '/map', '/map_markers', '/markers')] + [
    (t, 'subscription') for t in ('/goal_pose', '/cmd_vel', '/belief', '/active_strategy')]


def test_qos_overrides_from_parameters_reach_the_endpoints(ros):
    """``qos_overrides./odom.publisher.reliability: best_effort``: the odom writer is best
    effort (a reliable reader no longer matches it, a best-effort one gets odometry), the
    other endpoints keep their QoS, and the shared profile constant is not changed."""
    context, add, spin_until = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter('qos_overrides./odom.publisher.reliability', value='best_effort'),
        Parameter('qos_overrides./goal_pose.subscription.durability', value='transient_local'),
        Parameter('qos_overrides./cmd_vel.subscription.depth', value=1)]))
    for topic, kind in SIM_ENDPOINTS:
        for policy in ('history', 'depth', 'reliability', 'durability'):
            assert sim.has_parameter(f'qos_overrides.{topic}.{kind}.{policy}'), (topic, policy)
    node = add(rclpy.create_node('qos_probe', context=context))
    reliable, best_effort = [], []
    node.create_subscription(Odometry, 'odom', reliable.append, STREAM_QOS)
    node.create_subscription(Odometry, 'odom', best_effort.append, qos_profile_sensor_data)
    spin_until(lambda: len(best_effort) > 3, 'odometry on a best-effort subscription')
    [odom] = node.get_publishers_info_by_topic('/odom')
    assert odom.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert reliable == []           # incompatible: a reliable reader never matches
    [battery] = node.get_publishers_info_by_topic('/battery_state')
    assert battery.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    [goal] = [i for i in node.get_subscriptions_info_by_topic('/goal_pose')
              if i.node_name == 'sim_node']
    assert goal.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    cmd_vel = next(s for s in sim.subscriptions if s.topic_name == '/cmd_vel')
    assert cmd_vel.qos_profile.depth == 1
    # rclpy writes overrides into the profile it is given: the node passes copies
    assert STREAM_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert STATE_SUB_QOS.durability == DurabilityPolicy.VOLATILE
    assert qos_profile_sensor_data.depth == 5


def test_parameters_validated(ros):
    context, add, _ = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter('real_time_factor', value=5.0)]))
    bad = sim.set_parameters([Parameter('real_time_factor', value=-1.0)])[0]
    assert not bad.successful and 'real_time_factor' in bad.reason
    bad = sim.set_parameters([Parameter('false_alarm', value=1.5)])[0]
    assert not bad.successful
    assert not sim.set_parameters([Parameter('seed', value=4)])[0].successful  # read-only
    assert sim.set_parameters([Parameter('missed_detection', value=0.3)])[0].successful
    assert sim.sim.sensor.missed == 0.3


def test_stop_after_sightings_ends_the_run_at_that_sighting(ros):
    """A run of N rounds ends at its N-th sighting's step however fast it ran: no step, no
    output after it (the launcher stops the loop only when the log shows it)."""
    context, add, spin_until = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter('stop_after_sightings', value=2)]))
    room, real = sim.sim.config.candidate_rooms[0], sim.sim.pop_observations

    def sightings():            # a sighting at every 10th step
        seen = [Observation(sim.sim.time, room, True, True, room, 0)] \
            if sim.sim.steps % 10 == 0 else []
        return real() + seen
    sim.sim.pop_observations = sightings
    spin_until(lambda: sim.stopped, 'the second sighting')
    steps, t = sim.sim.steps, sim.sim.time
    start = time.monotonic()
    spin_until(lambda: time.monotonic() - start > 0.3, 'a while')
    assert (sim.sightings, steps, sim.sim.steps, sim.sim.time) == (2, 20, 20, t)


def test_real_time_factor_limits_speed(ros):
    context, add, spin_until = ros
    start = time.monotonic()
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter('real_time_factor', value=10.0)]))
    spin_until(lambda: time.monotonic() - start > 0.5, 'half a second')
    wall = time.monotonic() - start
    # an upper bound only (a loaded machine may run slower, never faster)
    assert 0.0 < sim.sim.time <= 10.0 * wall + 2 * sim.sim.dt


def test_process_publishes_clock_and_stops_on_sigint(ros):
    context, add, spin_until = ros
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rsr_ros.nodes.sim_node', '--ros-args',
         '--params-file', PARAMS_FILE, '-p', 'real_time_factor:=20.0'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        read_until(proc, 'sim_node ready', WAIT_S)
        _, got, _ = probe(context, add)
        spin_until(lambda: len(got['clock']) > 2 and got['human_truth'], 'clock from process')
        assert_stops(proc, what='sim_node')
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_bad_parameter_exits_2():
    out = subprocess.run(
        [sys.executable, '-m', 'rsr_ros.nodes.sim_node', '--ros-args',
         '-p', 'publish_rate:=-1.0'], capture_output=True, text=True, timeout=30,
        env=dict(os.environ))
    assert out.returncode == 2 and 'publish_rate' in out.stderr


def test_wait_for_subscribers_parses_topic_counts():
    assert parse_waits('/odom:2, /decision:1') == [('/odom', 2), ('/decision', 1)]
    assert parse_waits('') == []
    with pytest.raises(ConfigError, match='wait_for_subscribers'):
        parse_waits('/odom')


def test_a_late_hold_sends_the_last_readings_again_not_the_state_now(ros):
    """A hold not acknowledged within RESEND_S re-sends the last published readings with
    their stamps.  At an observation's hold the physics is a step ahead of them: sending
    the state now would put a reading after the hold's mark, which the switcher takes
    before the sighting's belief, and the loop stalled waiting for that belief."""
    from rsr_ros.nodes import lock_step
    context, add, _ = ros
    node = add(SimNode(context=context, parameter_overrides=[
        Parameter('lock_step', value=True), Parameter('seed', value=1)]))
    node._publish_state()                                   # a publish step's readings
    stamps = [seconds(msg.header.stamp) for _, msg in node._readings]
    sent = []
    for pub, _ in node._readings:
        pub.publish = sent.append
    node.sim.step()                                         # the physics a step ahead
    assert node.sim.time > max(stamps)
    lock = node._lock
    lock.hold = (lock.mark, (lock_step.SWITCHER,), '{}', time.monotonic())
    lock._waiting_since = time.monotonic() - 2 * lock_step.RESEND_S
    node._starting = False
    node._lock_tick()                                       # held, unacknowledged: resend
    assert len(sent) == len(stamps) >= 2
    assert [seconds(msg.header.stamp) for msg in sent] == stamps
