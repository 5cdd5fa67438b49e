"""Any input file: ``rsr info`` and ``rsr replay`` stay in bounded memory and time.

Truncated, random and length-bombed MCAP files, a YAML alias bomb in the channel QoS, a
chunk that claims a terabyte, messages whose type is not the topic's, a /decision record
nested 100 000 deep: each gives exit 0 (a recovered prefix) or one line on stderr with
exit 2, never a traceback, and the process that runs them all peaks under
:data:`MAX_RSS_MB` (``resource.getrusage`` of its parent, a bare Python that forks it).

Crafted chunks (lz4, zstd and uncompressed ones that inflate to more or less than they
declare, declare more than a chunk may hold, are cut short, or together exceed the file's
budget) are each one line and exit 2 for ``rsr info``, ``rsr info --json`` and ``rsr
replay``, wherever they lie and whether or not the file has a summary, under
:data:`MAX_CRAFTED_RSS_MB`.
"""
import io
import json
import os
import random
import struct
import subprocess
import sys
import zlib

import lz4.frame
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Schema, Statistics
from mcap.writer import CompressionType, Writer
import pytest
from rclpy import serialization
from std_msgs.msg import Float64MultiArray, String
import zstandard

from rsr_ros.logs import reader, records
from rsr_ros.logs.records import LogError, MAX_CHUNK_BYTES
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


# -- crafted chunks ------------------------------------------------------------------------
#: Peak resident memory allowed for the process that reads every crafted file (issue 19).
MAX_CRAFTED_RSS_MB = 400
#: What a lying chunk inflates to, and what it declares (the probe of issue 19).
BOMB_BYTES, BOMB_DECLARED = 1 << 30, 4096
#: Pieces the crafted contents are compressed in (no file's contents are held whole).
PIECE = 1 << 24
SCHEMA = Schema(id=1, name='std_msgs/msg/String', encoding='ros2msg', data=b'string data')
CHANNEL = Channel(id=1, topic='/decision', message_encoding='cdr', metadata={}, schema_id=1)
CODECS = ('lz4', 'zstd', '')


def rec(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def contents(payload: int):
    """A chunk's records, in pieces: the schema, the channel, one /decision message of
    ``payload`` bytes (zeros after a valid CDR string, so that it compresses to little)."""
    data = serialization.serialize_message(String(data='{}'))
    head = struct.pack('<BQHIQQ', 0x05, 22 + len(data) + payload, 1, 0, 1, 1)
    yield rec(SCHEMA) + rec(CHANNEL) + head + data
    while payload > 0:
        yield bytes(min(payload, PIECE))
        payload -= PIECE


def contents_size(payload: int) -> int:
    return sum(len(piece) for piece in contents(0)) + payload


def compress(codec: str, pieces) -> bytes:
    if codec == 'lz4':                   # no content size in the frame: only the chunk says
        c = lz4.frame.LZ4FrameCompressor()
        return b''.join([c.begin(), *(c.compress(p) for p in pieces), c.flush()])
    if codec == 'zstd':
        c = zstandard.ZstdCompressor(write_content_size=False).compressobj()
        return b''.join([*(c.compress(p) for p in pieces), c.flush()])
    return b''.join(pieces)


def chunk(codec: str, declared: int, data: bytes, crc: int = 0) -> Chunk:
    return Chunk(compression=codec, data=data, message_start_time=1, message_end_time=1,
                 uncompressed_size=declared, uncompressed_crc=crc)


def honest(codec: str, payload: int = 0) -> Chunk:
    raw = b''.join(contents(payload))
    return chunk(codec, len(raw), compress(codec, [raw]), zlib.crc32(raw))


def mcap_file(chunks: list, indexed: bool = False, summary_at_chunk: bool = False) -> bytes:
    """Header, chunks, data end, footer; ``indexed``: a summary (schema, channel, chunk
    indexes with the sizes the chunks declare, statistics); ``summary_at_chunk``: the
    footer's summary offset points at the first chunk."""
    out, indexes = MAGIC + rec(Header(profile='ros2', library='crafted')), []
    for item in chunks:
        raw = rec(item)
        indexes.append(ChunkIndex(
            chunk_length=len(raw), chunk_start_offset=len(out), compression=item.compression,
            compressed_size=len(item.data), message_end_time=1, message_index_length=0,
            message_index_offsets={}, message_start_time=1,
            uncompressed_size=item.uncompressed_size))
        out += raw
    out += rec(DataEnd(data_section_crc=0))
    start = indexes[0].chunk_start_offset if summary_at_chunk else 0
    if indexed:
        start = len(out)
        out += rec(SCHEMA) + rec(CHANNEL) + b''.join(map(rec, indexes)) + rec(Statistics(
            attachment_count=0, channel_count=1, channel_message_counts={1: len(chunks)},
            chunk_count=len(chunks), message_count=len(chunks), message_end_time=1,
            message_start_time=1, metadata_count=0, schema_count=1))
    return out + rec(Footer(summary_start=start, summary_offset_start=0, summary_crc=0)) + MAGIC


def crafted() -> dict:
    """{name: (file bytes, what its one line must say)}."""
    bombs = {codec: compress(codec, contents(BOMB_BYTES)) for codec in ('lz4', 'zstd')}
    small = b''.join(contents(0))
    cut = {codec: honest(codec, 0).data for codec in CODECS}
    noise = random.Random(19).randbytes(200_000)
    files = {}
    for codec in CODECS:
        name = codec or 'none'
        big = bombs.get(codec, small + bytes(BOMB_DECLARED))
        for layout, kw in (('', {}), ('_indexed', {'indexed': True})):
            files[f'more_{name}{layout}'] = (
                mcap_file([chunk(codec, BOMB_DECLARED, big)], **kw), 'inflates past')
            files[f'less_{name}{layout}'] = (
                mcap_file([chunk(codec, 1 << 20, cut[codec])], **kw), 'inflates to')
        over = compress(codec, contents(MAX_CHUNK_BYTES + 1 - contents_size(0))) \
            if codec else small      # never inflated: what it declares refuses it
        files[f'over_cap_{name}'] = (mcap_file([chunk(codec, MAX_CHUNK_BYTES + 1, over)]),
                                     'a chunk may hold')
        if codec:
            whole = compress(codec, [small, noise])
            files[f'truncated_{name}'] = (
                mcap_file([chunk(codec, len(small) + len(noise), whole[:len(whole) // 2])]),
                'inflates to')
    files['more_lz4_summary_at_chunk'] = (
        mcap_file([chunk('lz4', BOMB_DECLARED, bombs['lz4'])], summary_at_chunk=True),
        'inflates past')
    files['good_then_more_zstd'] = (mcap_file(
        [honest('zstd'), honest('lz4'), chunk('zstd', BOMB_DECLARED, bombs['zstd'])]),
        'inflates past')
    full = honest('zstd', MAX_CHUNK_BYTES - contents_size(0))
    assert full.uncompressed_size == MAX_CHUNK_BYTES
    for layout, kw in (('', {}), ('_indexed', {'indexed': True})):
        files[f'over_budget{layout}'] = (mcap_file([full, full], **kw), 'in all')
    return files


def lying_record(good: bytes, index_too: bool) -> bytes:
    """A finalised log whose last chunk declares one byte less than it holds (and its index
    with it, if ``index_too``)."""
    data, last = bytearray(good), [p for p in record_offsets(good) if good[p] == 0x06][-1]
    declared = struct.unpack_from('<Q', data, last + 9 + 16)[0]
    struct.pack_into('<Q', data, last + 9 + 16, declared - 1)
    if index_too:
        at = data.index(struct.pack('<QQ', last, struct.unpack_from('<Q', data, last + 1)[0]
                                    + 9))
        size_at = data.index(struct.pack('<Q', declared), at)
        struct.pack_into('<Q', data, size_at, declared - 1)
    return bytes(data)


@pytest.fixture(scope='module')
def crafted_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp('crafted')
    paths = {}
    with McapWriter(str(folder / 'good.mcap'), chunk_size=600) as writer:
        writer.add_topic('/human_observation', 'std_msgs/msg/String')   # replay reads it
        for i in range(40):
            writer.write('/human_observation',
                         serialization.serialize_message(String(data='R4:not_seen')), i * 1000)
    good = (folder / 'good.mcap').read_bytes()
    more = {f'valid_then_more{"_indexed" if index_too else ""}':
            (lying_record(good, index_too), 'inflates past') for index_too in (False, True)}
    for name, (data, says) in {**crafted(), **more}.items():
        paths[name] = (folder / f'{name}.mcap', says)
        paths[name][0].write_bytes(data)
    total = sum(os.path.getsize(path) for path, _ in paths.values())
    assert total < 32 << 20, total      # a few MB on disk for 2 GiB of lies
    return paths


def measure(jobs: list) -> dict:
    run = subprocess.run([sys.executable, '-c', MEASURE, WORKER, json.dumps(jobs)],
                         capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    report = json.loads(run.stdout.splitlines()[-1])
    assert run.returncode == 0 and report['rc'] == 0, run.stderr[-3000:]
    return report


def test_every_crafted_chunk_is_one_line_exit_2_under_400_mb(crafted_files, tmp_path):
    # honest chunks of the largest size allowed are read, inside the same memory bound
    full = honest('lz4', MAX_CHUNK_BYTES - contents_size(0))
    largest = [tmp_path / 'largest.mcap', tmp_path / 'largest_indexed.mcap']
    largest[0].write_bytes(mcap_file([full]))
    largest[1].write_bytes(mcap_file([full], indexed=True))
    commands = ['info', 'info --json', 'replay --no-plot']
    jobs = [[str(path), commands] for path, _ in crafted_files.values()]
    report = measure(jobs + [[str(path), ['info --json', 'replay --no-plot']]
                             for path in largest])
    says = {str(path): what for path, what in crafted_files.values()}
    failures, seen = [], set()
    for path, command, rc, err in report['results']:
        if path not in says:          # read whole: info exits 0, replay checks its decision
            assert rc in ((0,) if command.startswith('info') else (1, 2)), (command, err)
            assert 'Traceback' not in err and 'chunk' not in err, err
            continue
        lines = err.strip().splitlines()
        seen.add((path, command))
        if rc != 2 or len(lines) != 1 or path not in err or says[path] not in err:
            failures.append(f'{path} [{command}]: exit {rc}: {err.strip()[-300:]}')
    assert not failures, '\n'.join(failures)
    assert len(seen) == len(crafted_files) * len(commands)
    print(f"peak RSS {report['rss_mb']:.0f} MB over {len(report['results'])} runs")
    assert report['rss_mb'] <= MAX_CRAFTED_RSS_MB, report['rss_mb']


@pytest.mark.parametrize('codec', CODECS)
def test_inflate_gives_exactly_the_declared_size_or_refuses(codec):
    raw = b''.join(contents(5000))
    data = compress(codec, [raw])
    assert records.inflate(chunk(codec, len(raw), data), 'f.mcap', 8) == raw
    with pytest.raises(LogError, match=rf'^f\.mcap: .*chunk at byte 8 inflates past the '
                                       rf'{len(raw) - 1} bytes it declares$'):
        records.inflate(chunk(codec, len(raw) - 1, data), 'f.mcap', 8)
    with pytest.raises(LogError, match=r'inflates to \d+ bytes, not the \d+ it declares'):
        records.inflate(chunk(codec, len(raw) + 1, data), 'f.mcap', 8)
    with pytest.raises(LogError, match=r'inflates to \d+ bytes'):
        records.inflate(chunk(codec, len(raw), data[:len(data) // 2]), 'f.mcap', 8)
    with pytest.raises(LogError, match='more than the 67108864 a chunk may hold'):
        records.inflate(chunk(codec, MAX_CHUNK_BYTES + 1, data), 'f.mcap', 8)
    parsed = records.chunk_records(chunk(codec, len(raw), data, zlib.crc32(raw)), 'f.mcap', 8)
    assert [type(r).__name__ for r in parsed] == ['Schema', 'Channel', 'Message']
    with pytest.raises(ValueError, match='CRC'):   # damage, not a lie: the reader recovers
        records.chunk_records(chunk(codec, len(raw), data, zlib.crc32(raw) ^ 1), 'f.mcap', 8)
    with pytest.raises(LogError, match="compression 'brotli'"):
        records.inflate(chunk('brotli', len(raw), data), 'f.mcap', 8)


def test_budget_caps_what_all_chunks_declare(tmp_path, monkeypatch):
    assert records.inflation_budget(1) == MAX_CHUNK_BYTES      # one full chunk always reads
    assert records.inflation_budget(1 << 20) == records.MAX_INFLATION_RATIO << 20
    assert records.inflation_budget(1 << 40) == records.MAX_LOG_INFLATED_BYTES
    # the absolute cap, on a file big enough for the ratio not to bind: chunks of lz4 noise
    # that declare a full chunk each (never inflated: the sizes alone refuse the file)
    noise = lz4.frame.compress(random.Random(3).randbytes(1 << 20))
    for indexed in (False, True):
        path = tmp_path / f'many_{indexed}.mcap'
        path.write_bytes(mcap_file([chunk('lz4', MAX_CHUNK_BYTES, noise)] * 4, indexed))
        monkeypatch.setattr(records, 'MAX_LOG_INFLATED_BYTES', 3 * MAX_CHUNK_BYTES)
        with pytest.raises(LogError, match=rf'many_{indexed}\.mcap: its chunks declare '
                                           rf'{4 * MAX_CHUNK_BYTES} bytes uncompressed in '
                                           rf'all, more than the {3 * MAX_CHUNK_BYTES}'):
            reader.summary(str(path))
        monkeypatch.setattr(records, 'MAX_LOG_INFLATED_BYTES', 4 * MAX_CHUNK_BYTES)
        with pytest.raises(LogError, match='inflates to'):   # within budget: the lie is next
            reader.summary(str(path))


def test_an_index_that_cannot_be_right_sends_the_reader_to_the_scan(tmp_path):
    def index(start, length, size=100):
        return ChunkIndex(chunk_length=length, chunk_start_offset=start, compression='',
                          compressed_size=0, message_end_time=1, message_index_length=0,
                          message_index_offsets={}, message_start_time=1, uncompressed_size=size)
    assert records.index_fits([index(8, 50), index(58, 50)], 108)
    assert not records.index_fits([index(8, 51), index(58, 50)], 108)     # overlap
    assert not records.index_fits([index(8, 50), index(8, 50)], 108)      # the same chunk
    assert not records.index_fits([index(8, 50), index(58, 51)], 108)     # past the end
    assert not records.index_fits([index(4, 50)], 108)                    # in the magic
    assert not records.index_fits([index(8, 50, MAX_CHUNK_BYTES + 1)], 108)
    assert records.index_fits([index(8, 50, MAX_CHUNK_BYTES)], 108)
    assert not records.index_fits([index(8, 50, MAX_CHUNK_BYTES),               # budget
                                   index(58, 50, MAX_CHUNK_BYTES)], 108)
    # a summary whose first chunk's index spans the second: read by the scan, all of it
    data = bytearray(mcap_file([honest('zstd'), honest('lz4')], indexed=True))
    first = record_offsets(bytes(data))[1]
    length = struct.unpack_from('<Q', data, first + 1)[0] + 9
    at = data.index(struct.pack('<QQ', first, length))
    struct.pack_into('<Q', data, at + 8, length + 20)
    path = tmp_path / 'overlap.mcap'
    path.write_bytes(bytes(data))
    log = reader.open_log(str(path))
    assert not log.intact and len(list(log.messages())) == 2 and log.recovered
