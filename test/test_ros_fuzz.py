"""Every subscribed message type of every node, fuzzed over ROS (issue 19, item 6).

NaN, infinities, negative and out-of-range values in switcher_node's pose (``amcl_pose``
and ``odom``), ``battery_state``, ``belief``, ``human_observation`` and
``navigation_status``, belief_node's ``human_observation`` and sim_node's ``goal_pose``,
``cmd_vel``, ``belief`` and ``active_strategy``: each message is rejected (counted per
input kind), warned about at most once per kind within the throttle period, and changes
no state of the node or its runtime.  The recorder subscribes raw and records what
arrives, values as they came (tested here); the player subscribes nothing.
"""
import math
import time

from conftest import RosHarness
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, Vector3
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, Int32, MultiArrayDimension, MultiArrayLayout, String

from rsr_ros.logs import reader
from rsr_ros.nodes.belief_node import BeliefNode
from rsr_ros.nodes.qos import OBSERVATION_QOS, STATE_QOS, STREAM_QOS
from rsr_ros.nodes.recorder_node import RecorderNode
from rsr_ros.nodes.sim_node import SimNode
from rsr_ros.nodes.switcher_node import WARN_THROTTLE_S
from rsr_ros.runtime import wire

#: Seconds to wait for discovery or for the node to have handled the messages.
WAIT_S = 20.0
NAN, INF = math.nan, math.inf
#: Non-finite, negative and out-of-range coordinates (m): none is inside the floor plan.
BAD_XY = [(NAN, 1.0), (1.0, NAN), (INF, 1.0), (-INF, -INF), (-1e9, 0.0), (1e9, 1e9),
          (-5.0, -5.0), (1e308, -1e308)]


def stamped(msg, sec: int = 0, nanosec: int = 0):
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


def battery(fraction: float, sec: int = 0, nanosec: int = 0) -> BatteryState:
    msg = stamped(BatteryState(), sec, nanosec)
    msg.percentage = fraction
    return msg


def odometry(x: float, y: float, frame: str = 'map') -> Odometry:
    msg = Odometry()
    msg.header.frame_id = frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    return msg


def amcl(x: float, y: float, frame: str = 'map') -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    return msg


def array(values, label: str = 'R1|R4|R8', size=None, stride=None, seq=None):
    dims = [MultiArrayDimension(label=label, size=len(values) if size is None else size,
                                stride=len(values) if stride is None else stride)]
    if seq is not None:
        dims.append(MultiArrayDimension(label=seq, size=1, stride=1))
    return Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=0),
                             data=[float(v) for v in values])


#: Beliefs over R1|R4|R8 that are no probability vector, or no well-formed message.
BAD_BELIEFS = [array([NAN, 0.5, 0.5]), array([INF, 0.0, 0.0]), array([-INF, 1.0, 1.0]),
               array([-0.1, 0.6, 0.5]), array([2.0, -0.5, -0.5]), array([0.5, 0.5, 0.5]),
               array([1e308, 1e308, -1e308]), array([0.5, 0.5]), array([0.2, 0.3, 0.5], size=4),
               array([0.2, 0.3, 0.5], stride=1), array([0.2, 0.3, 0.5], label='R1|R1|R8'),
               array([0.2, 0.3, 0.5], seq='seq:0'), array([0.2, 0.3, 0.5], seq='seq:-1'),
               array([0.2, 0.3, 0.5], seq='seq:' + '9' * 40)]
#: Observations with NaN, infinite, negative or out-of-range fields, or malformed.
BAD_OBSERVATIONS = [
    '{"stamp": NaN, "room": "R1", "seen": true}',
    '{"stamp": Infinity, "room": "R1", "seen": true}',
    '{"stamp": -1.0, "room": "R1", "seen": false}',
    '{"stamp": 1.0, "room": "R1", "seen": true, "confidence": NaN}',
    '{"stamp": 1.0, "room": "R1", "seen": true, "confidence": -0.1}',
    '{"stamp": 1.0, "room": "R1", "seen": true, "confidence": 1.5}',
    '{"stamp": 1.0, "room": "R1", "seen": "yes"}',
    '{"stamp": 1.0, "room": "R99", "seen": true}',
    'R99:seen', 'R1:maybe', ':seen', '', 'R1:seen' + 'x' * 5000, '[' * 5000]
#: Navigation statuses with NaN, infinite or negative fields, or malformed; GOAL is replaced
#: by the current goal (a status the switcher would act on, but for the bad field).
BAD_NAVIGATION = [
    '{"stamp": 1.0, "goal": {"x": NaN, "y": NaN}, "status": "aborted", "reason": "x"}',
    '{"stamp": 1.0, "goal": {"x": Infinity, "y": 0.0}, "status": "aborted"}',
    '{"stamp": NaN, "goal": GOAL, "status": "aborted"}',
    '{"stamp": Infinity, "goal": GOAL, "status": "aborted"}',
    '{"stamp": -1.0, "goal": GOAL, "status": "aborted"}',
    '{"stamp": 1.0, "goal": GOAL, "status": "exploded"}',
    '{"stamp": 1.0, "goal": GOAL, "status": "aborted", "reason": 7}',
    '{"stamp": 1.0, "goal": {"x": true, "y": 0.0}, "status": "aborted"}',
    '{"stamp": 1.0, "goal": [0, 0], "status": "aborted"}',
    '{"stamp": 1.0, "goal": GOAL, "status": "aborted", "reason": "' + 'x' * 5000 + '"}']


def warnings_of(text: str, logger: str) -> int:
    """Warning lines of ``logger`` (rcutils' console format) in captured stderr."""
    return sum(1 for line in text.splitlines() if '[WARN]' in line and f'[{logger}]' in line)


def throttled(text: str, logger: str, seconds: float) -> bool:
    """``logger`` warned, and at most once per WARN_THROTTLE_S of the ``seconds`` its bad
    inputs took to publish (once, unless the machine is very slow)."""
    return 1 <= warnings_of(text, logger) <= 1 + int(seconds / WARN_THROTTLE_S)


# -- switcher_node ----------------------------------------------------------------------------
def switcher_state(node) -> tuple:
    """Everything a rejected input must leave as it was (the clock aside)."""
    rt, gate = node.runtime, node.runtime.gate
    return (rt.g, rt.steps, rt.replans, rt.active, rt.goal, rt.next_waypoint, rt.pose,
            rt.battery, None if rt.p is None else tuple(rt.p), rt.need, rt.alarm,
            tuple(gate.history), gate.accepted, dict(rt._pending), node._seq,
            dict(node.resends), node._output.warning, node._output.status(),
            None if node._goal_msg is None else (node._goal_msg.pose.position.x,
                                                 node._goal_msg.pose.position.y))


@pytest.fixture(params=['amcl', 'map'])
def switcher(request, files):
    """A switcher (pose from amcl_pose, or map-frame Odometry on odom) with a first valid
    belief, pose and reading, and a probe publishing on every input it subscribes."""
    r = RosHarness(WAIT_S, files)
    r.node = r.switcher(pose_source=request.param)
    probe = r.add(rclpy.create_node('fuzz_probe', context=r.context))
    pose_kind, pose_topic = ((PoseWithCovarianceStamped, 'amcl_pose') if request.param == 'amcl'
                             else (Odometry, 'odom'))
    r.pose = amcl if request.param == 'amcl' else odometry
    r.pubs = {'pose': probe.create_publisher(pose_kind, pose_topic, STREAM_QOS),
              'battery': probe.create_publisher(BatteryState, 'battery_state', STREAM_QOS),
              'belief': probe.create_publisher(Float64MultiArray, 'belief', STATE_QOS),
              'observation': probe.create_publisher(String, 'human_observation',
                                                    OBSERVATION_QOS),
              'navigation': probe.create_publisher(String, 'navigation_status',
                                                   OBSERVATION_QOS)}
    r.spin_until(lambda: all(p.get_subscription_count() > 0 for p in r.pubs.values()),
                 'discovery')
    rt = r.node.runtime
    dock = rt.fp.positions[rt.domain.dock]
    r.pubs['belief'].publish(array([0.2, 0.3, 0.5]))
    r.pubs['pose'].publish(r.pose(float(dock[0]), float(dock[1])))
    r.pubs['battery'].publish(battery(1.0))
    r.spin_until(lambda: rt.p is not None and rt.pose is not None and rt.gate.accepted == 1,
                 'the first valid inputs')
    yield r
    r.close()


def publish_each(spin_until, publisher, messages, handled) -> float:
    """Publish ``messages`` one by one, each once ``handled()`` counts the one before (a
    depth-1 subscription would drop a burst); the seconds it took."""
    start, t0 = handled(), time.monotonic()
    for k, msg in enumerate(messages, 1):
        publisher.publish(msg)
        spin_until(lambda: handled() >= start + k, f'message {k} of {len(messages)}')
    assert handled() == start + len(messages)
    return time.monotonic() - t0


def fuzz(r, kind: str, counter: str, messages) -> None:
    """Publish ``messages`` on input ``kind``; each must be rejected and change nothing."""
    before = switcher_state(r.node)
    r.took[counter] = publish_each(r.spin_until, r.pubs[kind], messages,
                                   lambda: r.node.rejected[counter])
    assert switcher_state(r.node) == before, kind


def test_switcher_rejects_every_bad_input_and_changes_nothing(switcher, capfd):
    r = switcher
    r.took = {}
    now = r.node.get_clock().now().nanoseconds // 1_000_000_000
    poses = [r.pose(x, y) for x, y in BAD_XY] + [r.pose(1.0, 1.0, frame='base_link')]
    fuzz(r, 'pose', 'odom', poses)
    readings = [battery(v) for v in (NAN, INF, -INF, -0.5, -1e-3, 1.5, 1e30, -1e30)]
    readings += [battery(0.5, sec=-5), battery(0.5, sec=1, nanosec=2_000_000_000),
                 battery(0.5, sec=now + 100)]
    fuzz(r, 'battery', 'battery', readings)
    fuzz(r, 'belief', 'belief', BAD_BELIEFS)
    fuzz(r, 'observation', 'observation', [String(data=t) for t in BAD_OBSERVATIONS])
    goal = r.node.runtime.goal      # a NaN goal is no match for the current one: no re-send
    current = f'{{"x": {goal.x!r}, "y": {goal.y!r}}}'
    fuzz(r, 'navigation', 'navigation',
         [String(data=t.replace('GOAL', current)) for t in BAD_NAVIGATION])
    err = capfd.readouterr().err
    for logger in ('odom', 'battery', 'belief', 'observation', 'navigation'):
        assert throttled(err, f'switcher_node.{logger}', r.took[logger]), (logger, err[-3000:])


# -- belief_node ------------------------------------------------------------------------------
def test_belief_node_rejects_every_bad_observation_and_changes_nothing(capfd):
    r = RosHarness(WAIT_S)
    try:
        node = r.add(BeliefNode(context=r.context,
                                parameter_overrides=[Parameter('publish_rate', value=0.0)]))
        probe = r.add(rclpy.create_node('fuzz_probe', context=r.context))
        pub = probe.create_publisher(String, 'human_observation', OBSERVATION_QOS)
        r.spin_until(lambda: pub.get_subscription_count() > 0, 'discovery')
        f = node.filter
        before = (tuple(f.p), tuple(f.posterior), f.rounds, node.seq)
        took = publish_each(r.spin_until, pub, [String(data=t) for t in BAD_OBSERVATIONS],
                            lambda: node.ignored)
        assert node.ignored == node.received == len(BAD_OBSERVATIONS)
        assert (tuple(f.p), tuple(f.posterior), f.rounds, node.seq) == before
        assert throttled(capfd.readouterr().err, 'belief_node', took)
    finally:
        r.close()


# -- sim_node ---------------------------------------------------------------------------------
def sim_state(node) -> tuple:
    sim = node.sim
    goal = sim.goal_xy
    return (None if goal is None else tuple(goal), sim.nav_status, len(sim.nav_events),
            sim._external, node._goal_xy, node._belief, node._strategy)


def goal(x: float, y: float, frame: str = 'map') -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = x, y
    return msg


def twist(vx=0.0, wz=0.0, **more) -> Twist:
    linear = Vector3(x=vx, y=more.get('vy', 0.0), z=more.get('vz', 0.0))
    angular = Vector3(x=more.get('wx', 0.0), y=more.get('wy', 0.0), z=wz)
    return Twist(linear=linear, angular=angular)


def test_sim_node_rejects_every_bad_input_and_changes_nothing(capfd):
    r = RosHarness(WAIT_S)
    try:
        node = r.add(SimNode(context=r.context, parameter_overrides=[
            Parameter('real_time_factor', value=1.0), Parameter('scan_rate', value=0.0)]))
        probe = r.add(rclpy.create_node('fuzz_probe', context=r.context))
        pubs = {'goal': probe.create_publisher(PoseStamped, 'goal_pose', STATE_QOS),
                'cmd_vel': probe.create_publisher(Twist, 'cmd_vel', 10),
                'belief': probe.create_publisher(Float64MultiArray, 'belief', STREAM_QOS),
                'active_strategy': probe.create_publisher(Int32, 'active_strategy',
                                                          STREAM_QOS)}
        r.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()),
                     'discovery')
        max_v = node.sim.config.robot.max_speed
        bad = {'goal': [goal(x, y) for x, y in BAD_XY] + [goal(1.0, 1.0, 'odom')],
               'cmd_vel': [twist(NAN), twist(0.1, INF), twist(-INF), twist(0.1, vy=NAN),
                           twist(0.1, wx=INF), twist(10 * max_v), twist(-10 * max_v),
                           twist(0.0, 1e9), twist(1e308, -1e308)],
               'belief': BAD_BELIEFS,
               'active_strategy': [Int32(data=v) for v in (0, -1, -2 ** 31)]}
        took = {}
        for kind, messages in bad.items():
            before = sim_state(node)
            took[kind] = publish_each(r.spin_until, pubs[kind], messages,
                                      lambda: node.rejected.get(kind, 0))
            assert sim_state(node) == before, kind
        err = capfd.readouterr().err
        for kind in bad:
            assert throttled(err, f'sim_node.{kind}', took[kind]), (kind, err[-3000:])
    finally:
        r.close()


# -- recorder_node ----------------------------------------------------------------------------
def test_the_recorder_records_bad_values_bit_for_bit(tmp_path):
    """The recorder parses nothing: a NaN or out-of-range message is logged with the values
    it came with (a replay then rejects it as the switcher did), and the recorder goes on."""
    r = RosHarness(WAIT_S)
    path = tmp_path / 'run.mcap'
    try:
        node = r.add(RecorderNode(context=r.context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('topics', value=['/battery_state']),
            Parameter('discovery_period', value=0.05)]))
        probe = r.add(rclpy.create_node('fuzz_probe', context=r.context))
        pub = probe.create_publisher(BatteryState, 'battery_state', STREAM_QOS)
        r.spin_until(lambda: pub.get_subscription_count() > 0, 'the recorder subscribed')
        sent = [battery(v, sec=s) for v, s in ((NAN, 1), (INF, 2), (-0.5, 3), (4.0, -4))]
        for msg in sent:
            pub.publish(msg)
        r.spin_until(lambda: node.writer.message_count >= len(sent), 'every message logged')
        node.close()
    finally:
        r.close()
    logged = [deserialize_message(m.data, BatteryState)
              for m in reader.read_messages(str(path), ['/battery_state'])]

    def values(msg):            # repr: NaN equals NaN; CDR padding bytes are not compared
        return msg.header.stamp.sec, repr(msg.percentage)
    assert [values(m) for m in logged] == [values(m) for m in sent]


def test_a_valid_input_does_change_state(switcher):
    """The fuzz tests' state is not blind: one valid reading and belief do change it."""
    r = switcher
    before = switcher_state(r.node)
    r.pubs['battery'].publish(battery(0.9))
    r.pubs['belief'].publish(array([0.5, 0.3, 0.2]))
    r.spin_until(lambda: r.node.runtime.gate.accepted == 2 and
                 tuple(r.node.runtime.p) == (0.5, 0.3, 0.2), 'the valid inputs')
    assert switcher_state(r.node) != before
    assert wire.decode_belief(array([0.5, 0.3, 0.2])) == {'R1': 0.5, 'R4': 0.3, 'R8': 0.2}
