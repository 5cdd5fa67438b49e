"""Recorder node as a subprocess: SIGINT/SIGTERM finalise, SIGKILL leaves flushed chunks."""
from pathlib import Path
import signal
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from conftest import assert_stops, read_until
from nav_msgs.msg import Odometry
import pytest
import rclpy
import rclpy.context
import rclpy.executors
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from rsr_ros.logs import reader
from rsr_ros.logs.writer import McapWriter
from rsr_ros.nodes import recorder_node

DISCOVERY_TIMEOUT = 15.0   # s; the 2-core machine is shared (also: to see messages flushed)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The odom stream of these tests keeps its samples for a late-matching reader: a reliable
#: volatile writer may drop the first samples while the reader's side of the match is still
#: being set up (DDS discovery is not symmetric), which a loaded machine makes likely.
STREAM_KEPT = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture
def ros():
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('test_publisher', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def start_recorder(output, *params):
    args = [sys.executable, '-m', 'rsr_ros.nodes.recorder_node', '--ros-args',
            '-p', f'output:={output}', '-p', 'discovery_period:=0.1']
    for param in params:
        args += ['-p', param]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def wait_for_subscribers(executor, publishers, proc):
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while any(p.get_subscription_count() == 0 for p in publishers):
        assert proc.poll() is None, proc.communicate()[0]
        assert time.monotonic() < deadline, 'recorder never subscribed'
        executor.spin_once(timeout_sec=0.05)


def wait_for_flushed(executor, path, count, proc):
    """Spin until the file holds ``count`` messages in flushed chunks (read as a cut log)."""
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while True:
        assert proc.poll() is None, proc.communicate()[0]
        try:
            if sum(1 for _ in reader.open_log(str(path)).messages()) >= count:
                return
        except reader.LogError:
            pass                                   # no file, or no header, yet
        assert time.monotonic() < deadline, f'the recorder never flushed {count} messages'
        executor.spin_once(timeout_sec=0.05)


def publish_odom(executor, pub, first, count):
    for i in range(first, first + count):
        msg = Odometry()
        msg.pose.pose.position.x = float(i)
        pub.publish(msg)
        executor.spin_once(timeout_sec=0.01)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_finalises_a_file_rosbags_opens(tmp_path, ros, sig):
    node, executor = ros
    goal = node.create_publisher(String, '/goal_room', LATCHED)
    goal.publish(String(data='R4'))            # latched before the recorder exists
    odom = node.create_publisher(Odometry, '/odom', STREAM_KEPT)
    out = tmp_path / 'run.mcap'
    proc = start_recorder(out, 'flush_period:=0.1')
    wait_for_subscribers(executor, [goal, odom], proc)
    publish_odom(executor, odom, 0, 30)
    wait_for_flushed(executor, out, 31, proc)  # every message arrived before the signal
    assert_stops(proc, sig, 'recorder_node')

    with AnyReader([out]) as bag:
        rows = [(c.topic, bag.deserialize(raw, c.msgtype)) for c, _, raw in bag.messages()]
        qos = {c.topic: c.ext.offered_qos_profiles for c in bag.connections}
    xs = [m.pose.pose.position.x for t, m in rows if t == '/odom']
    assert xs == [float(i) for i in range(30)]
    assert [m.data for t, m in rows if t == '/goal_room'] == ['R4']
    assert qos['/goal_room'][0].durability.name == 'TRANSIENT_LOCAL'
    info = reader.summary(str(out))
    assert info['intact'] and info['message_count'] == 31 and info['profile'] == 'ros2'


def test_sigkill_keeps_everything_before_the_last_flush(tmp_path, ros):
    node, executor = ros
    odom = node.create_publisher(Odometry, '/odom', STREAM_KEPT)
    out = tmp_path / 'run.mcap'
    proc = start_recorder(out, 'flush_period:=0.2')
    wait_for_subscribers(executor, [odom], proc)
    publish_odom(executor, odom, 0, 25)
    wait_for_flushed(executor, out, 25, proc)
    publish_odom(executor, odom, 25, 5)        # may or may not be flushed at the kill
    proc.kill()
    proc.communicate(timeout=10)

    log = reader.open_log(str(out))
    xs = [m.message.pose.pose.position.x for m in log.decoded()]
    assert log.recovered and not log.intact
    assert len(xs) >= 25 and log.intact_messages == len(xs)
    assert xs == [float(i) for i in range(len(xs))]
    assert reader.main([str(out)]) == 0


def test_readings_between_clocks_are_logged_at_the_clock_before_them_whole(tmp_path, ros):
    """With use_sim_time the recorder takes messages in batches (recorder_node.BATCH_S),
    yet logs each at the /clock it was received after, not at the batch's clock, and
    records every one (its own /clock subscription keeps every /clock of a batch; rclpy's
    keeps only the last)."""
    node, executor = ros
    clock = node.create_publisher(ClockMsg, '/clock', QoSProfile(depth=100))
    odom = node.create_publisher(Odometry, '/odom', STREAM_KEPT)
    out = tmp_path / 'run.mcap'
    proc = start_recorder(out, 'use_sim_time:=true', 'flush_period:=0.1')
    wait_for_subscribers(executor, [clock, odom], proc)
    n = 60
    for i in range(1, n + 1):
        clock.publish(ClockMsg(clock=Time(sec=i)))
        time.sleep(0.004)               # received after its /clock; a batch holds several
        msg = Odometry()
        msg.pose.pose.position.x = float(i)
        odom.publish(msg)
        time.sleep(0.001)
    wait_for_flushed(executor, out, n, proc)
    assert_stops(proc, signal.SIGINT, 'recorder_node')
    rows = [(m.log_time_ns, m.message.pose.pose.position.x)
            for m in reader.open_log(str(out)).decoded() if m.topic == '/odom']
    assert [x for _, x in rows] == [float(i) for i in range(1, n + 1)]
    assert [t for t, _ in rows] == [i * 1_000_000_000 for i in range(1, n + 1)]


def test_the_node_clock_is_the_recorders_own_deep_clock_subscription(tmp_path):
    """With use_sim_time the recorder has one /clock subscription, its own (depth 100, not
    rclpy's depth 1), and it still drives the node clock; use_sim_time and the file's
    parameters cannot change while recording."""
    from rclpy.parameter import Parameter
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = recorder_node.RecorderNode(context=context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'run.mcap')),
        Parameter('use_sim_time', value=True)])
    try:
        clocks = [s for s in node.subscriptions if s.topic_name == '/clock']
        assert clocks == [node._clock_sub] and clocks[0].qos_profile.depth == 100
        node._on_clock(ClockMsg(clock=Time(sec=7, nanosec=5)), {'received_timestamp': 10})
        assert node.get_clock().now().nanoseconds == 7_000_000_005
        assert node._log_time(11) == 7_000_000_005 and node._log_time(9) == 0
        for name, value in (('use_sim_time', False), ('output', 'other.mcap')):
            assert not node.set_parameters([Parameter(name, value=value)])[0].successful
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def run_recorder(*params, cwd=None):
    args = [sys.executable, '-m', 'rsr_ros.nodes.recorder_node', '--ros-args']
    for param in params:
        args += ['-p', param]
    return subprocess.run(args, capture_output=True, text=True, timeout=30, cwd=cwd)


def test_existing_log_is_refused_not_overwritten(tmp_path):
    out = tmp_path / 'run.mcap'
    out.write_bytes(b'the log a crashed run left')
    run = run_recorder(f'output:={out}')
    assert run.returncode == 2, run.stderr
    assert 'refusing to overwrite' in run.stderr and 'Traceback' not in run.stderr
    assert out.read_bytes() == b'the log a crashed run left'


@pytest.mark.parametrize('param', ['flush_period:=.nan', 'flush_period:=.inf',
                                   'discovery_period:=.nan', 'flush_period:=-1.0'])
def test_non_finite_periods_are_refused(tmp_path, param):
    run = run_recorder(f'output:={tmp_path / "run.mcap"}', param)
    assert run.returncode == 2, run.stderr
    assert 'must be a finite number' in run.stderr and 'Traceback' not in run.stderr
    assert not (tmp_path / 'run.mcap').exists()


def test_default_output_is_a_new_timestamped_bag(tmp_path):
    for n in range(2):
        proc = subprocess.Popen([sys.executable, '-m', 'rsr_ros.nodes.recorder_node'],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        seen = read_until(proc, 'recording', DISCOVERY_TIMEOUT)
        assert_stops(proc, what='recorder_node', seen=seen)
        bags = sorted(p.name for p in tmp_path.iterdir())
        assert len(bags) == n + 1 and all(b.startswith('rosbag2_') for b in bags), bags
    for bag in tmp_path.iterdir():
        assert (bag / 'run.mcap').is_file() and (bag / 'metadata.yaml').is_file()


def test_qos_adaptation_matches_rosbag2():
    reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
    both = recorder_node.request_qos([reliable, reliable])
    assert (both.reliability, both.durability) == (ReliabilityPolicy.RELIABLE,
                                                   DurabilityPolicy.TRANSIENT_LOCAL)
    mixed = recorder_node.request_qos([reliable, best])
    assert (mixed.reliability, mixed.durability) == (ReliabilityPolicy.BEST_EFFORT,
                                                     DurabilityPolicy.VOLATILE)
    offered = recorder_node.offered_qos(reliable)
    assert offered['reliability'] == 'reliable' and offered['durability'] == 'transient_local'
    assert offered['deadline'] == {'sec': 0, 'nsec': 0}  # rmw's 'default' (unset) deadline
    assert recorder_node.check_parameter('compression', 'gzip')
    assert recorder_node.check_parameter('topics', ['odom'])
    assert recorder_node.check_parameter('flush_period', 0.5) is None


def test_write_ros_message_convenience(tmp_path):
    path = tmp_path / 'x.mcap'
    with McapWriter(str(path)) as writer:
        recorder_node.write_ros_message(writer, '/goal_room', String(data='R8'), 5)
    assert [m.message.data for m in reader.read_decoded(str(path))] == ['R8']
    assert recorder_node.type_name_of(Odometry) == 'nav_msgs/msg/Odometry'
    assert Path(path).stat().st_size > 0
