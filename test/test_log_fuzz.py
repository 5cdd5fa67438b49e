"""Any input file: ``rsr info`` and ``rsr replay`` stay in bounded memory and time.

Truncated, random and length-bombed MCAP files, a YAML alias bomb in the channel QoS, a
chunk that claims a terabyte, messages whose type is not the topic's, a /decision record
nested 100 000 deep: each gives exit 0 (a recovered prefix) or one line on stderr with
exit 2, never a traceback, and the process that runs them all peaks under
:data:`MAX_RSS_MB` (``resource.getrusage`` of its parent, a bare Python that forks it).
"""
import io
import json
import random
import struct
import subprocess
import sys

from mcap.writer import CompressionType, Writer
import pytest
from rclpy import serialization
from std_msgs.msg import Float64MultiArray, String
import zstandard

from rsr_ros.logs.writer import McapWriter

#: Peak resident memory allowed for the process that reads every fuzz file.
MAX_RSS_MB = 200
#: How many truncations and length-bombed records of the valid log are tried.
CUTS, BOMBS = 8, 10
#: Wall-clock limit for the whole run (a hang fails the test instead of the suite).
RUN_TIMEOUT_S = 600
MAGIC = b'\x89MCAP0\r\n'
#: Files with nothing a reader can use: every command must refuse them (exit 2).
NO_LOG = ('random', 'magic_random', 'header_random', 'chunk_bomb', 'many_chunks', 'cut_0')

WORKER = r"""
import contextlib, io, json, sys, traceback
from rsr_ros.apps.cli import main
out = []
for path, commands in json.loads(sys.argv[1]):
    for command in commands:
        err = io.StringIO()
        try:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                rc = main([*command.split(), path])
        except BaseException:
            rc, err = 'raised', io.StringIO(traceback.format_exc())
        out.append([path, command, rc, err.getvalue()])
print(json.dumps(out))
"""
#: Runs WORKER and reports its peak RSS.  getrusage's ru_maxrss survives exec, so a worker
#: forked straight from pytest would count pytest's own memory: this small process forks it.
MEASURE = r"""
import json, resource, subprocess, sys
run = subprocess.run([sys.executable, '-c', sys.argv[1], sys.argv[2]], capture_output=True,
                     text=True)
sys.stderr.write(run.stderr)
rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
print(json.dumps({'rc': run.returncode, 'results': json.loads(run.stdout.splitlines()[-1])
                  if run.returncode == 0 else [], 'rss_mb': rss_mb}))
"""


def header() -> bytes:
    buf = io.BytesIO()
    Writer(buf).start(profile='ros2', library='fuzz')
    return buf.getvalue()


def valid_log(path) -> bytes:
    """A small log with several chunks, the loop's topic names and types."""
    with McapWriter(str(path), chunk_size=600) as writer:
        writer.add_topic('/human_observation', 'std_msgs/msg/String')
        writer.add_topic('/belief', 'std_msgs/msg/Float64MultiArray')
        writer.add_topic('/decision', 'std_msgs/msg/String')
        for i in range(40):
            writer.write('/human_observation',
                         serialization.serialize_message(String(data='R4:not_seen')), i * 1000)
            writer.write('/belief', serialization.serialize_message(
                Float64MultiArray(data=[0.2, 0.3, 0.5])), i * 1000 + 1)
    return path.read_bytes()


def record_offsets(data: bytes) -> list[int]:
    """Offsets of the top-level records of a finalised file (after the magic)."""
    pos, out = len(MAGIC), []
    while pos + 9 <= len(data) - len(MAGIC):
        out.append(pos)
        pos += 9 + struct.unpack_from('<Q', data, pos + 1)[0]
    return out


def chunk_record(uncompressed_size: int) -> bytes:
    data = zstandard.ZstdCompressor(write_content_size=False).compress(b'\0' * 1000)
    body = (struct.pack('<QQQI', 0, 0, uncompressed_size, 0) + struct.pack('<I', 4) + b'zstd'
            + struct.pack('<Q', len(data)) + data)
    return struct.pack('<BQ', 0x06, len(body)) + body


def alias_bomb() -> bytes:
    """A finalised file whose channel QoS YAML expands to 10^9 strings."""
    text = 'a: &a ["x","x","x","x","x","x","x","x","x","x"]\n' + ''.join(
        f'{chr(98 + i)}: &{chr(98 + i)} [' + ','.join([f'*{chr(97 + i)}'] * 10) + ']\n'
        for i in range(8))
    buf = io.BytesIO()
    writer = Writer(buf, compression=CompressionType.NONE)
    writer.start(profile='ros2', library='fuzz')
    schema = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
    channel = writer.register_channel('/chatter', 'cdr', schema,
                                      {'offered_qos_profiles': text})
    writer.add_message(channel, 1, serialization.serialize_message(String(data='{}')), 1)
    writer.finish()
    return buf.getvalue()


def wrong_types(path) -> bytes:
    """Inputs and outputs logged with a type that is not their topic's."""
    data = serialization.serialize_message(String(data='x'))
    with McapWriter(str(path)) as writer:
        for n, topic in enumerate(('/odom', '/amcl_pose', '/battery_state', '/goal',
                                   '/active_strategy', '/belief')):
            writer.add_topic(topic, 'std_msgs/msg/String')
            writer.write(topic, data, n)
    return path.read_bytes()


def deep_decision(path) -> bytes:
    with McapWriter(str(path)) as writer:
        writer.add_topic('/decision', 'std_msgs/msg/String')
        writer.write('/decision', serialization.serialize_message(
            String(data='[' * 100_000 + ']' * 100_000)), 1)
    return path.read_bytes()


@pytest.fixture(scope='module')
def fuzz_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp('fuzz')
    good = valid_log(folder / 'good.mcap')
    rng = random.Random(11)
    files = {'random': rng.randbytes(4096), 'magic_random': MAGIC + rng.randbytes(1 << 20),
             'header_random': header() + rng.randbytes(1 << 20),
             'chunk_bomb': header() + chunk_record(1 << 40),
             'many_chunks': header() + chunk_record(1000) * 2000,
             'alias_bomb': alias_bomb(),
             'wrong_types': wrong_types(folder / 'types.mcap'),
             'deep_decision': deep_decision(folder / 'deep.mcap')}
    for cut in sorted(set(range(0, len(good), max(1, len(good) // CUTS))) | {len(good) - 1}):
        files[f'cut_{cut}'] = good[:cut]
    offsets = record_offsets(good)
    for k, pos in enumerate(offsets[::max(1, len(offsets) // BOMBS)]):
        bombed = bytearray(good)
        bombed[pos + 1:pos + 9] = struct.pack('<Q', (1 << 63) - 1 - k)
        files[f'length_bomb_{pos}'] = bytes(bombed)
    paths = {}
    for name, data in files.items():
        paths[name] = folder / f'{name}.mcap'
        paths[name].write_bytes(data)
    return paths


def test_every_bad_file_is_one_line_exit_2_in_bounded_memory(fuzz_files):
    # replay loads the bundle (1-2 s) for every file it can read: every third cut/bomb
    jobs = [[str(path), ['info --json'] + (['replay --no-plot'] if k % 3 == 0 or not
                                           name.startswith(('cut_', 'length_bomb_')) else [])]
            for k, (name, path) in enumerate(fuzz_files.items())]
    run = subprocess.run([sys.executable, '-c', MEASURE, WORKER, json.dumps(jobs)],
                         capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    report = json.loads(run.stdout.splitlines()[-1])
    assert run.returncode == 0 and report['rc'] == 0, run.stderr[-3000:]
    failures = []
    for path, command, rc, err in report['results']:
        name = path.rsplit('/', 1)[-1][:-len('.mcap')]
        lines = err.strip().splitlines()
        if rc == 0 and name not in NO_LOG:
            continue                   # an intact summary or a recovered prefix: reported
        if rc != 2 or len(lines) != 1 or 'Traceback' in err:
            failures.append(f'{name} [{command}]: exit {rc}: {err.strip()[-300:]}')
    assert not failures, '\n'.join(failures)
    print(f"peak RSS {report['rss_mb']:.0f} MB over {len(report['results'])} runs")
    assert report['rss_mb'] < MAX_RSS_MB, report['rss_mb']
