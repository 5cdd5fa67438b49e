"""MCAP writer/reader: rosbag2 layout checked by independent readers, recovery of cut files."""
import array
import dataclasses
import os
from pathlib import Path
import shutil
import subprocess
import sys
from types import SimpleNamespace

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy import serialization as rclpy_serialization
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
import yaml

from rsr_ros.errors import UsageError
from rsr_ros.logs import msgdefs, reader
from rsr_ros.logs.reader import LogError
from rsr_ros.logs.writer import McapWriter, qos_profile

T0 = 1_700_000_000_000_000_000


def plain(obj):
    """Field values of an rclpy, rosbags or mcap_ros2 message as nested dicts/lists."""
    if hasattr(obj, 'get_fields_and_field_types'):
        return {k: plain(getattr(obj, k)) for k in obj.get_fields_and_field_types()}
    if dataclasses.is_dataclass(obj):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith('__') and not f.name.isupper()}  # skip constants
    if isinstance(obj, SimpleNamespace):
        return {k: plain(getattr(obj, k)) for k in type(obj).__slots__}
    if isinstance(obj, (list, tuple, np.ndarray, array.array)):
        return [plain(x) for x in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def sample_messages():
    """(topic, message) pairs over std/geometry/nav/sensor/rosgraph types, exact in float32."""
    out = []
    for i in range(6):
        odom = Odometry()
        odom.header.stamp = Time(sec=100 + i, nanosec=250)
        odom.header.frame_id = 'map'
        odom.child_frame_id = 'base_link'
        odom.pose.pose.position.x = 1.5 * i
        odom.pose.pose.orientation.w = 1.0
        odom.pose.covariance[0] = 0.01 * i
        odom.twist.twist.angular.z = -0.25
        out.append(('/odom', odom))
        out.append(('/clock', Clock(clock=Time(sec=i, nanosec=5))))
        out.append(('/battery', BatteryState(voltage=12.25, percentage=0.5 - 0.0625 * i,
                                             cell_voltage=[3.5, 3.75], location='dock',
                                             power_supply_status=2, present=True)))
        if i % 2 == 0:
            belief = Float64MultiArray(data=[0.7, 0.1, 0.2 + i])
            belief.layout.dim = [MultiArrayDimension(label='R1,R4,R8', size=3, stride=3)]
            out.append(('/belief', belief))
            goal = PoseStamped()
            goal.header.frame_id = 'map'
            goal.pose.position.y = 3.0 + i
            out.append(('/goal', goal))
    out.append(('/goal_room', String(data='R4')))
    return Messages(out)


class Messages(list):
    """Sample messages; ``written`` holds the serialized bytes once written."""

    written = ()


def type_of(msg):
    return f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"


def write_sample(path, chunk_size=1024, compression='zstd', flush_every=None):
    """Write :func:`sample_messages`; returns them with the exact bytes written.

    (CDR padding bytes are not zeroed by rclpy, so re-serializing can differ in padding.)
    """
    msgs = sample_messages()
    written = []
    latched = qos_profile(durability='transient_local', depth=1)
    with McapWriter(str(path), chunk_size=chunk_size, compression=compression) as writer:
        for n, (topic, msg) in enumerate(msgs):
            if topic not in writer.topics:
                writer.add_topic(topic, type_of(msg),
                                 [latched] if topic in ('/goal', '/goal_room', '/belief')
                                 else [qos_profile()])
            data = rclpy_serialization.serialize_message(msg)
            writer.write(topic, data, T0 + n * 1000, T0 + n * 1000 - 7)
            written.append(data)
            if flush_every and (n + 1) % flush_every == 0:
                writer.flush()
    msgs.written = written
    return msgs


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_independent_readers_decode_everything(tmp_path, compression):
    path = tmp_path / 'run.mcap'
    msgs = write_sample(path, compression=compression)
    expected = [(t, plain(m)) for t, m in msgs]

    with AnyReader([path]) as bag:
        got = [(c.topic, plain(bag.deserialize(raw, c.msgtype))) for c, _, raw in bag.messages()]
        qos = {c.topic: c.ext.offered_qos_profiles for c in bag.connections}
        types = {c.topic: c.msgtype for c in bag.connections}
    assert got == expected
    assert types['/odom'] == 'nav_msgs/msg/Odometry'
    assert qos['/goal_room'][0].durability.name == 'TRANSIENT_LOCAL'
    assert qos['/odom'][0].reliability.name == 'RELIABLE'

    decoded = [(m.channel.topic, plain(m.ros_msg)) for m in read_ros2_messages(str(path))]
    assert decoded == expected
    ours = [(m.topic, plain(m.message)) for m in reader.read_decoded(str(path))]
    assert ours == expected
    raw = [(m.topic, m.schema, m.log_time_ns, m.publish_time_ns, m.data)
           for m in reader.read_messages(str(path), topics=['/battery'])]
    assert [r[4] for r in raw] == [d for (t, _), d in zip(msgs, msgs.written)
                                   if t == '/battery']
    assert {r[1] for r in raw} == {'sensor_msgs/msg/BatteryState'}
    assert all(r[3] == r[2] - 7 for r in raw)


def test_file_layout_matches_rosbag2(tmp_path):
    path = tmp_path / 'run.mcap'
    msgs = write_sample(path, chunk_size=512)
    with open(path, 'rb') as handle:
        mcap = make_reader(handle)
        header, summ = mcap.get_header(), mcap.get_summary()
        metadata = {m.name: m.metadata for m in mcap.iter_metadata()}
    assert header.profile == 'ros2'
    assert 'mcap' in header.library
    assert {s.encoding for s in summ.schemas.values()} == {'ros2msg'}
    assert {c.message_encoding for c in summ.channels.values()} == {'cdr'}
    assert summ.statistics.message_count == len(msgs)
    assert summ.statistics.chunk_count == len(summ.chunk_indexes) > 1
    assert all(ci.message_index_offsets for ci in summ.chunk_indexes)
    assert summ.statistics.message_start_time == T0
    assert summ.statistics.message_end_time == T0 + (len(msgs) - 1) * 1000
    for channel in summ.channels.values():
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['history'] == \
            'keep_last'
    info = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert 'rosbag2_bagfile_information' not in info   # the bare map, as rosbag2 embeds it
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == len(msgs)

    facts = reader.summary(str(path))
    counts = {t['topic']: t['count'] for t in facts['topics']}
    assert counts == {'/odom': 6, '/clock': 6, '/battery': 6, '/belief': 3, '/goal': 3,
                      '/goal_room': 1}
    assert facts['message_count'] == len(msgs) and facts['intact'] and not facts['recovered']
    assert facts['duration_s'] == pytest.approx((len(msgs) - 1) * 1e-6)
    assert facts['profile'] == 'ros2' and facts['compression'] == ['zstd']


def test_full_definition_is_rosbag2_concatenation():
    text = msgdefs.full_definition('nav_msgs/msg/Odometry')
    parts = text.split('\n' + msgdefs.DELIMITER)
    assert parts[0] == msgdefs.msg_text('nav_msgs/Odometry')
    names = [p.split('\n', 1)[0] for p in parts[1:]]
    # sorted dependencies of each file, depth first, each type once (rosbag2's traversal)
    assert names == ['MSG: geometry_msgs/PoseWithCovariance', 'MSG: geometry_msgs/Pose',
                     'MSG: geometry_msgs/Point', 'MSG: geometry_msgs/Quaternion',
                     'MSG: geometry_msgs/TwistWithCovariance', 'MSG: geometry_msgs/Twist',
                     'MSG: geometry_msgs/Vector3', 'MSG: std_msgs/Header',
                     'MSG: builtin_interfaces/Time']
    assert msgdefs.full_definition('std_msgs/msg/String') == msgdefs.msg_text('std_msgs/String')


def test_field_types_skip_comments_constants_arrays_and_bounds():
    text = ('# comment Foo bar\n\nuint8 MODE_A=1  # Baz\nstring<=8 name\nPoint[] points\n'
            'geometry_msgs/Pose[<=4] poses\n  builtin_interfaces/Time stamp\nfloat64[36] c\n'
            'Header[3] h\nwstring w\n')
    assert msgdefs.field_type_names(text, 'my_pkg') == [
        'builtin_interfaces/Time', 'geometry_msgs/Pose', 'my_pkg/Header', 'my_pkg/Point']


def test_missing_definition_is_a_clear_usage_error(tmp_path):
    with pytest.raises(UsageError, match='no_such_pkg/msg/Thing.msg'):
        msgdefs.full_definition('no_such_pkg/msg/Thing')
    with pytest.raises(UsageError, match='pkg/msg/Type'):
        McapWriter(str(tmp_path / 'x.mcap')).add_topic('/x', 'not a type')


def test_bag_directory_output(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    msgs = write_sample(bag)
    assert (bag / 'run.mcap').is_file() and (bag / 'metadata.yaml').is_file()
    with AnyReader([bag]) as reader2:
        assert reader2.message_count == len(msgs)
    assert reader.summary(str(bag))['message_count'] == len(msgs)


def test_kill_after_flush_recovers_every_flushed_message(tmp_path):
    path = tmp_path / 'run.mcap'
    writer = McapWriter(str(path), chunk_size=1 << 20)
    msgs = sample_messages()
    for n, (topic, msg) in enumerate(msgs):
        if topic not in writer.topics:
            writer.add_topic(topic, type_of(msg))
        writer.write(topic, rclpy_serialization.serialize_message(msg), T0 + n)
        if n == 19:
            writer.flush()
    snapshot = tmp_path / 'killed.mcap'  # the file as a SIGKILL would leave it
    shutil.copy(path, snapshot)
    writer.close()
    log = reader.open_log(str(snapshot))
    got = [(m.topic, plain(m.message)) for m in log.decoded()]
    assert got == [(t, plain(m)) for t, m in msgs[:20]]
    assert log.recovered and not log.intact and log.intact_messages == 20
    assert log.stopped_at == os.path.getsize(snapshot)
    assert 'footer' in log.problem


def test_every_truncation_yields_a_prefix_or_a_clear_error(tmp_path):
    path = tmp_path / 'run.mcap'
    msgs = write_sample(path, chunk_size=256, flush_every=5)
    data = path.read_bytes()
    expected = list(msgs.written)
    cut = tmp_path / 'cut.mcap'
    previous = 0
    for size in list(range(0, 64)) + list(range(64, len(data), 97)) + [len(data) - 1]:
        cut.write_bytes(data[:size])
        if size < 8:
            with pytest.raises(LogError, match='cut.mcap'):
                list(reader.read_messages(str(cut)))
            continue
        log = reader.open_log(str(cut))
        got = [m.data for m in log.messages()]
        assert got == expected[:len(got)], size
        assert len(got) >= previous and log.recovered
        if size < len(data) - 8:  # else only the closing magic is missing: footer was read
            assert log.stopped_at is not None and log.stopped_at <= size
        previous = len(got)
    assert previous >= len(msgs) - 5  # everything but the unflushed tail of the last chunk


def corrupt_second_chunk(path):
    """Overwrite 16 bytes in the middle of the second chunk; returns its index."""
    with open(path, 'rb') as handle:
        chunks = make_reader(handle).get_summary().chunk_indexes
    data = bytearray(path.read_bytes())
    second = chunks[1]
    middle = second.chunk_start_offset + second.chunk_length // 2
    data[middle:middle + 16] = b'\xff' * 16
    path.write_bytes(bytes(data))
    return second


def test_corrupt_chunk_stops_there_with_offset(tmp_path):
    path = tmp_path / 'run.mcap'
    msgs = write_sample(path, chunk_size=1 << 20, flush_every=10)
    second = corrupt_second_chunk(path)
    log = reader.open_log(str(path))
    got = list(log.messages())
    assert len(got) == 10 < len(msgs)
    assert log.recovered and log.stopped_at == second.chunk_start_offset
    assert 'CHUNK' in log.problem


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_summary_inflates_every_chunk_of_an_intact_file(tmp_path, compression):
    # the summary section is whole, but a chunk is not: info says so, as replay would
    path = tmp_path / 'run.mcap'
    msgs = write_sample(path, chunk_size=1 << 20, compression=compression, flush_every=10)
    assert reader.summary(str(path))['intact']
    second = corrupt_second_chunk(path)
    info = reader.summary(str(path))
    assert not info['intact'] and info['recovered'] and info['message_count'] == 10 < len(msgs)
    assert info['stopped_at'] == second.chunk_start_offset and 'CHUNK' in info['problem']


def test_bad_inputs_raise_log_error_naming_file_and_offset(tmp_path):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    text = tmp_path / 'notes.mcap'
    text.write_text('this is not a log\n' * 10)
    with pytest.raises(LogError, match=r'empty\.mcap.*empty'):
        reader.summary(str(empty))
    with pytest.raises(LogError, match=r'notes\.mcap: not an MCAP file \(bad magic at byte 0\)'):
        list(reader.read_messages(str(text)))
    with pytest.raises(LogError, match='no such log'):
        reader.open_log(str(tmp_path / 'missing.mcap'))
    assert issubclass(LogError, UsageError)


def test_cli_reports_errors_in_one_line_and_recovers_cut_files(tmp_path, capsys):
    text = tmp_path / 'notes.mcap'
    text.write_bytes(b'GARBAGE!' * 50)
    run = subprocess.run([sys.executable, '-m', 'rsr_ros.logs.reader', str(text)],
                         capture_output=True, text=True, timeout=30)
    assert run.returncode == 2
    assert 'Traceback' not in run.stderr
    assert run.stderr.strip().count('\n') == 0 and 'byte 0' in run.stderr

    assert reader.main([str(tmp_path / 'none.mcap')]) == 2
    path = tmp_path / 'run.mcap'
    msgs = write_sample(path, chunk_size=256)
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(path.read_bytes()[:Path(path).stat().st_size * 2 // 3])
    capsys.readouterr()
    assert reader.main([str(cut)]) == 0
    out, err = capsys.readouterr()
    assert 'Recovered' in out and 'not finalised' in err
    assert reader.main([str(path), '--json']) == 0
    assert f'"message_count": {len(msgs)}' in capsys.readouterr().out
