"""Logs as rosbag2 writes them: bare embedded metadata, no overwrite, paths inside the bag."""
import os
import subprocess
import sys

from mcap.reader import make_reader
import pytest
from rclpy import serialization
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from std_msgs.msg import String
import yaml

from rsr_ros.logs import reader
from rsr_ros.logs.reader import LogError
from rsr_ros.logs.writer import default_output, LogWriteError, McapWriter

TOPICS = (('/goal_room', 'std_msgs/msg/String'), ('/chatter', 'std_msgs/msg/String'))
T0 = 1_700_000_000_000_000_000


def embedded_metadata(path):
    """The ``rosbag2`` metadata record of an MCAP file, parsed."""
    with open(path, 'rb') as handle:
        records = {m.name: m.metadata for m in make_reader(handle).iter_metadata()}
    return yaml.safe_load(records['rosbag2']['serialized_metadata'])


def shape(value):
    """The key structure of a YAML value (mappings by key, sequences by their first item)."""
    if isinstance(value, dict) and value:
        return {k: shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return [shape(value[0])] if value else []
    return 'map' if value is None or value == {} else type(value).__name__


def write_ours(path):
    data = serialization.serialize_message(String(data='R4'))
    with McapWriter(str(path)) as writer:
        for n, (topic, type_name) in enumerate(TOPICS):
            writer.add_topic(topic, type_name)
            writer.write(topic, data, T0 + n)
    return data


def test_embedded_metadata_is_the_bare_map_rosbags_writes(tmp_path):
    data = write_ours(tmp_path / 'ours.mcap')
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'theirs', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for n, (topic, type_name) in enumerate(TOPICS):
            conn = writer.add_connection(topic, type_name, typestore=store)
            writer.write(conn, T0 + n, data)
    ours = embedded_metadata(tmp_path / 'ours.mcap')
    theirs = embedded_metadata(tmp_path / 'theirs' / 'theirs.mcap')
    assert 'rosbag2_bagfile_information' not in ours
    assert set(ours) == set(theirs)
    # (rosbags writes custom_data: null for none, rosbag2 an empty map: both 'map' here)
    assert shape(ours) == shape(theirs)
    for key in ('version', 'storage_identifier', 'message_count', 'duration', 'starting_time'):
        assert ours[key] == theirs[key], key
    assert [t['topic_metadata']['name'] for t in ours['topics_with_message_count']] == \
        [t['topic_metadata']['name'] for t in theirs['topics_with_message_count']]


def test_bag_directory_metadata_yaml_is_wrapped_like_rosbag2(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    write_ours(bag)
    with open(bag / 'metadata.yaml', encoding='utf-8') as handle:
        wrapped = yaml.safe_load(handle)
    assert wrapped['rosbag2_bagfile_information'] == embedded_metadata(bag / 'run.mcap')


def test_writer_never_overwrites_a_log(tmp_path):
    path = tmp_path / 'run.mcap'
    write_ours(path)
    before = path.read_bytes()
    with pytest.raises(LogWriteError, match='refusing to overwrite'):
        McapWriter(str(path))
    bag = tmp_path / 'bag'
    bag.mkdir()
    write_ours(bag)
    with pytest.raises(LogWriteError, match='refusing to overwrite'):
        McapWriter(str(bag))
    assert path.read_bytes() == before


def test_default_output_is_a_fresh_timestamped_bag(tmp_path):
    first = default_output(str(tmp_path), now=0)
    assert os.path.basename(first.rstrip(os.sep)).startswith('rosbag2_')
    os.makedirs(first)
    second = default_output(str(tmp_path), now=0)
    assert second != first and not os.path.exists(second)


@pytest.mark.parametrize('relative', ['../outside.mcap', '/etc/passwd', '', 'a/../../x.mcap'])
def test_metadata_yaml_may_not_point_outside_its_bag(tmp_path, relative):
    bag = tmp_path / 'bag'
    bag.mkdir()
    write_ours(bag)
    write_ours(tmp_path / 'outside.mcap')
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['relative_file_paths'] = [relative]
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    with pytest.raises(LogError, match='bag directory'):
        reader.open_log(str(bag))


def test_info_prints_storage_id_and_ros_distro(tmp_path):
    path = tmp_path / 'run.mcap'
    write_ours(path)
    out = subprocess.run([sys.executable, '-m', 'rsr_ros', 'info', str(path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert 'Storage id:        mcap' in lines
    assert f"ROS Distro:        {os.environ.get('ROS_DISTRO', 'jazzy')}" in lines


def test_recovered_log_summary_parses_each_topic_qos_once(tmp_path, monkeypatch):
    path = tmp_path / 'run.mcap'
    data = serialization.serialize_message(String(data='x'))
    writer = McapWriter(str(path), chunk_size=4096)
    writer.add_topic('/chatter', 'std_msgs/msg/String')
    for n in range(2000):
        writer.write('/chatter', data, T0 + n)
    writer.flush()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(path.read_bytes())      # as a SIGKILL leaves it: no summary, no footer
    writer.close()
    calls = []
    original = reader._topic_info
    monkeypatch.setattr(reader, '_topic_info', lambda *a: calls.append(a) or original(*a))
    info = reader.summary(str(cut))
    assert info['recovered'] and info['message_count'] == 2000
    assert len(calls) == 1
    assert info['ros_distro'] == 'unknown'      # no metadata record in a killed file
