"""player_node / ``rsr replay --publish``: options, waiting for subscribers, --ros-args."""
import subprocess
import sys
from types import SimpleNamespace

from conftest import RosHarness
import pytest
import rclpy
from rclpy import serialization
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from rsr_ros.errors import UsageError
from rsr_ros.logs import msgdefs, playback
from rsr_ros.logs.reader import open_log
from rsr_ros.logs.writer import McapWriter, qos_profile
from rsr_ros.nodes.recorder_node import import_message

T0 = 1_700_000_000_000_000_000
COUNT = 20
STEP_NS = 10_000_000            # 10 ms of log time between messages
PLAYER_TIMEOUT = 60.0


@pytest.fixture
def chatter_log(tmp_path):
    """A log with COUNT strings on /chatter and a latched /note, 10 ms apart."""
    path = tmp_path / 'run.mcap'
    with McapWriter(str(path)) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String', [qos_profile(depth=50)])
        writer.add_topic('/note', 'std_msgs/msg/String',
                         [qos_profile(durability='transient_local', depth=1)])
        writer.write('/note', serialization.serialize_message(String(data='note')), T0)
        for i in range(COUNT):
            writer.write('/chatter', serialization.serialize_message(String(data=str(i))),
                         T0 + (i + 1) * STEP_NS)
    return path


def options(**kw):
    base = {'rate': 1.0, 'loop': False, 'topics': None, 'start_offset': 0.0, 'delay': 0.0,
            'clock': None, 'wait_for_subscribers': 0.0}
    return SimpleNamespace(**{**base, **kw})


def test_schedule_streams_with_offset_and_topics(chatter_log):
    log = open_log(str(chatter_log))
    items = list(playback.iter_schedule(log, rate=2.0, topics=['/chatter'], start_offset=0.1))
    # the first message sets t0 (the stream's own start); /chatter starts 10 ms after /note,
    # so with /note filtered out the offsets count from the first /chatter message
    assert [i.data for i in items] == [serialization.serialize_message(String(data=str(k)))
                                       for k in range(10, COUNT)]
    assert items[0].delay == pytest.approx(0.0)
    assert items[1].delay == pytest.approx(STEP_NS * 1e-9 / 2.0)
    assert items[0].qos[0]['depth'] == 50


@pytest.mark.parametrize('bad', [{'rate': 0.0}, {'rate': float('nan')},
                                 {'start_offset': -1.0}, {'delay': float('inf')},
                                 {'clock': 0.0}, {'wait_for_subscribers': float('nan')}])
def test_bad_play_options_are_usage_errors(bad):
    with pytest.raises(UsageError, match='must be a finite number'):
        playback.check_play_args(options(**bad))


def test_only_declared_message_packages_are_imported():
    assert import_message('std_msgs/msg/String') is String
    for name in ('os/msg/path', 'subprocess/msg/Popen', 'rsr_ros/msg/errors',
                 'std_msgs/msg/__builtins__', '../x/msg/Y'):
        with pytest.raises(UsageError, match='message type'):
            import_message(name)
    assert 'os' not in msgdefs.MESSAGE_PACKAGES


def test_player_help_is_usage_not_a_traceback():
    out = subprocess.run([sys.executable, '-m', 'rsr_ros.nodes.player_node', '--help'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and '--start-offset' in out.stdout and '--clock' in out.stdout
    assert 'Traceback' not in out.stderr


def test_player_waits_for_a_subscriber_and_delivers_everything(chatter_log):
    """Started before the listener exists, the player still delivers all messages."""
    harness = RosHarness(wait_s=PLAYER_TIMEOUT)
    node = harness.add(rclpy.create_node('listener', context=harness.context))
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rsr_ros', 'replay', '--publish', str(chatter_log),
         '--rate', '10', '--topics', '/chatter', '--clock', '100',
         '--wait-for-subscribers', str(PLAYER_TIMEOUT),
         '--ros-args', '-r', '/chatter:=/remapped'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got, clocks = [], []
        node.create_subscription(String, '/remapped', lambda m: got.append(m.data),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.VOLATILE))
        node.create_subscription(Clock, '/clock', lambda m: clocks.append(m.clock), 100)
        harness.spin_until(lambda: len(got) == COUNT or proc.poll() is not None,
                           'all played messages')
        out, _ = proc.communicate(timeout=PLAYER_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        harness.close()
    assert proc.returncode == 0, out
    assert got == [str(i) for i in range(COUNT)], out
    assert clocks and clocks[-1].sec == (T0 + COUNT * STEP_NS) // 1_000_000_000


@pytest.mark.parametrize('argv', [
    ['--topics', '/nope'], ['--rate', '-1'],
    ['--ros-args', '--params-file', '/no/such/params.yaml']])
def test_bad_player_input_is_one_line_exit_2(chatter_log, argv):
    out = subprocess.run([sys.executable, '-m', 'rsr_ros', 'replay', '--publish',
                          str(chatter_log), '--wait-for-subscribers', '0', *argv],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert 'Traceback' not in out.stderr and len(out.stderr.strip().splitlines()) == 1, \
        out.stderr
