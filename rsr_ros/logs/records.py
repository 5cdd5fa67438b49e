"""MCAP records read in bounded memory and work; :class:`LogError` is the logs' one-line error.

A record is read only when its whole length lies inside the file and is at most
:data:`MAX_RECORD_BYTES`.  A chunk is inflated as a stream and capped: its compressed data
(lz4 or zstd frames, or none) must give exactly the ``uncompressed_size`` it declares, at most
:data:`MAX_CHUNK_BYTES`, and decompression stops one byte past that size.  The chunks of one
file may together declare at most :func:`inflation_budget` of its size.  A chunk that breaks
one of these is a :class:`LogError` naming the file and the byte offset: a killed recorder
leaves a cut record, never a whole chunk that lies.  Compressed bytes that do not decode and
a CRC that does not match raise other exceptions: damage, which the reader recovers up to.
The mcap library's readers inflate in one shot (lz4 with no limit at all), so no chunk
reaches them: :func:`read_summary` replaces their summary reader.
"""
from __future__ import annotations

import io
import struct
import zlib

import lz4.frame
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (AttachmentIndex, Channel, Chunk, ChunkIndex, Footer, Header, Message,
                          Metadata, MetadataIndex, Schema, Statistics)
from mcap.summary import Summary
import zstandard

from rsr_ros.errors import UsageError

MAGIC = b'\x89MCAP0\r\n'
#: Largest chunk (uncompressed) the reader inflates; rosbag2 writes 768 KiB chunks, a
#: chunk only exceeds that by holding one larger message.
MAX_CHUNK_BYTES = 64 * 1024 * 1024
#: Largest record read: a chunk whose data did not compress (lz4 and zstd grow such data by
#: less than 1/128) with its header, or one message of up to a chunk's size.
MAX_RECORD_BYTES = MAX_CHUNK_BYTES + MAX_CHUNK_BYTES // 128 + 4096
#: The chunks of one file may declare, in all, at most this many bytes uncompressed ...
MAX_LOG_INFLATED_BYTES = 16 * 1024 ** 3
#: ... and at most this many per byte of the file (real logs inflate 3-30×: the demo's
#: run.mcap 10×), though always one chunk of MAX_CHUNK_BYTES.
MAX_INFLATION_RATIO = 1000
#: A zstd frame's window never needs to exceed the chunk it holds.
ZSTD_MAX_WINDOW = MAX_CHUNK_BYTES
#: Bytes of a footer record (opcode, length, summary start, summary offset start, CRC).
FOOTER_RECORD = 1 + 8 + 20

_HEAD = struct.Struct('<BQ')
_CHUNK_HEAD = struct.Struct('<QQQII')      # start, end, uncompressed size, CRC, name length
_MESSAGE_HEAD = struct.Struct('<HIQQ')     # channel id, sequence, log time, publish time
#: Parsers of the record bodies kept as they are (chunks and messages are parsed here).
_READERS = {Opcode.HEADER: Header.read, Opcode.SCHEMA: Schema.read,
            Opcode.CHANNEL: Channel.read, Opcode.METADATA: Metadata.read,
            Opcode.FOOTER: Footer.read, Opcode.STATISTICS: Statistics.read,
            Opcode.CHUNK_INDEX: ChunkIndex.read, Opcode.METADATA_INDEX: MetadataIndex.read,
            Opcode.ATTACHMENT_INDEX: AttachmentIndex.read}
#: Records a chunk's contents are read for; others are skipped unread.
_IN_CHUNK = {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE}


class LogError(UsageError):
    """A log file is missing, empty, not MCAP, or unreadable; names the file and offset."""


def parse_body(opcode: int, body):
    """The record of ``opcode`` with ``body`` (None for a type not read); a chunk's data is
    a view of ``body``, not a copy."""
    if opcode == Opcode.CHUNK:
        return _chunk(memoryview(body))
    if opcode == Opcode.MESSAGE:
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body, 0)
        return Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                       publish_time=publish_time, data=bytes(body[_MESSAGE_HEAD.size:]))
    read = _READERS.get(opcode)
    return None if read is None else read(ReadDataStream(io.BytesIO(body)))


def parse_record(data: bytes):
    """One whole record (opcode, length, body)."""
    opcode, length = _HEAD.unpack_from(data, 0)
    if _HEAD.size + length > len(data):
        raise ValueError(f'record of {length} bytes cut at {len(data) - _HEAD.size}')
    return parse_body(opcode, memoryview(data)[_HEAD.size:_HEAD.size + length])


def _chunk(body: memoryview) -> Chunk:
    start, end, size, crc, name_length = _CHUNK_HEAD.unpack_from(body, 0)
    pos = _CHUNK_HEAD.size + name_length
    compression = str(body[_CHUNK_HEAD.size:pos], 'utf-8')
    (data_length,) = struct.unpack_from('<Q', body, pos)
    if pos + 8 + data_length > len(body):
        raise ValueError(f'chunk data of {data_length} bytes overruns its record')
    return Chunk(compression=compression, data=body[pos + 8:pos + 8 + data_length],
                 message_start_time=start, message_end_time=end, uncompressed_size=size,
                 uncompressed_crc=crc)


def read_record(handle, offset: int, size: int, limit: int = MAX_RECORD_BYTES):
    """The record at ``offset``, read only if its whole length lies inside the file and is
    at most ``limit``."""
    handle.seek(offset)
    head = handle.read(_HEAD.size)
    if len(head) < _HEAD.size:
        raise ValueError(f'truncated record header at byte {offset}')
    opcode, length = _HEAD.unpack(head)
    if offset + _HEAD.size + length > size or length > limit:
        raise ValueError(f'record at byte {offset} claims {length} bytes')
    return parse_body(opcode, handle.read(length))


def inflation_budget(size: int) -> int:
    """Most bytes the chunks of a ``size``-byte file may declare uncompressed, in all."""
    return min(MAX_LOG_INFLATED_BYTES, max(MAX_CHUNK_BYTES, MAX_INFLATION_RATIO * size))


def index_fits(indexes: list, size: int) -> bool:
    """Whether a summary's chunk indexes can be right: the chunks inside the file, none
    overlapping another (so that reading them all reads the file at most once), none over
    :data:`MAX_CHUNK_BYTES`, all within the file's budget (if not, a scan reads what the
    chunks themselves declare)."""
    end = len(MAGIC)
    for ci in sorted(indexes, key=lambda ci: ci.chunk_start_offset):
        if ci.chunk_start_offset < end or ci.uncompressed_size > MAX_CHUNK_BYTES:
            return False
        end = ci.chunk_start_offset + ci.chunk_length
    return end <= size and sum(ci.uncompressed_size for ci in indexes) <= inflation_budget(size)


def check_chunk_records(handle, size: int, path: str) -> None:
    """Walk the top-level records as a linear scan will and refuse the file when a chunk
    declares more than :data:`MAX_CHUNK_BYTES`, or all of them more than the budget; reads
    9 bytes a record, 33 a chunk, and stops where the scan stops (a cut or overlong record,
    the footer)."""
    pos, total = len(MAGIC), 0
    while pos + _HEAD.size <= size:
        handle.seek(pos)
        head = handle.read(_HEAD.size + 24)
        opcode, length = _HEAD.unpack_from(head, 0)
        if opcode == Opcode.FOOTER or length > MAX_RECORD_BYTES \
                or pos + _HEAD.size + length > size:
            break
        if opcode == Opcode.CHUNK and len(head) == _HEAD.size + 24 and length >= 24:
            (declared,) = struct.unpack_from('<Q', head, _HEAD.size + 16)
            _check_chunk_size(declared, f'{path}: chunk at byte {pos}')
            total += declared
        pos += _HEAD.size + length
    budget = inflation_budget(size)
    if total > budget:
        raise LogError(f'{path}: its chunks declare {total} bytes uncompressed in all, more '
                       f'than the {budget} a {size}-byte log may inflate to (at most '
                       f'{MAX_INFLATION_RATIO}x its size and {MAX_LOG_INFLATED_BYTES} bytes)')


def _check_chunk_size(declared: int, where: str) -> None:
    if declared > MAX_CHUNK_BYTES:
        raise LogError(f'{where} declares {declared} bytes uncompressed, more than the '
                       f'{MAX_CHUNK_BYTES} a chunk may hold')


def inflate(chunk: Chunk, path: str, offset: int) -> bytes:
    """The data of the chunk at ``offset`` of ``path``, decompressed as a stream and never
    past one byte more than it declares; a LogError unless it is exactly that many bytes."""
    declared, codec = chunk.uncompressed_size, chunk.compression
    _check_chunk_size(declared, f'{path}: chunk at byte {offset}')
    if codec == '':
        data = bytes(chunk.data[:declared + 1])
    elif codec == 'lz4':
        data = _inflate_lz4(chunk.data, declared + 1)
    elif codec == 'zstd':
        reader = zstandard.ZstdDecompressor(max_window_size=ZSTD_MAX_WINDOW).stream_reader(
            chunk.data, read_across_frames=True)
        data = reader.read(declared + 1)
    else:
        raise LogError(f'{path}: chunk at byte {offset} has compression {codec!r}; MCAP '
                       f'has lz4, zstd and none')
    where = f'{path}: {codec or "uncompressed"} chunk at byte {offset}'
    if len(data) > declared:
        raise LogError(f'{where} inflates past the {declared} bytes it declares')
    if len(data) < declared:
        raise LogError(f'{where} inflates to {len(data)} bytes, not the {declared} it '
                       f'declares (its data cut short, or the size false)')
    return data


def _inflate_lz4(data, limit: int) -> bytes:
    """lz4 frames (one after another, as the lz4 tool reads them) up to ``limit`` bytes."""
    pieces, total = [], 0
    while total < limit:
        decompressor = lz4.frame.LZ4FrameDecompressor()
        piece = decompressor.decompress(data, max_length=limit - total)
        pieces.append(piece)
        total += len(piece)
        data = decompressor.unused_data if decompressor.eof else b''
        if not data:
            break
    return b''.join(pieces)


def chunk_data(chunk: Chunk, path: str, offset: int) -> bytes:
    """The chunk's data by :func:`inflate`, its CRC checked where it has one."""
    data = inflate(chunk, path, offset)
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError(f'chunk CRC {chunk.uncompressed_crc:#010x} does not match its data')
    return data


def chunk_records(chunk: Chunk, path: str, offset: int) -> list:
    """The schemas, channels and messages of a chunk (:func:`chunk_data`), each whole."""
    data = chunk_data(chunk, path, offset)
    view, pos, items = memoryview(data), 0, []
    while pos < len(data):
        if pos + _HEAD.size > len(data):
            raise ValueError(f'record header cut at byte {pos} of the chunk')
        opcode, length = _HEAD.unpack_from(view, pos)
        end = pos + _HEAD.size + length
        if end > len(data):
            raise ValueError(f'record of {length} bytes at byte {pos} overruns the chunk')
        if opcode in _IN_CHUNK:
            items.append(parse_body(opcode, view[pos + _HEAD.size:end]))
        pos = end
    return items


#: Records the summary section is read for.
_SUMMARY = {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.STATISTICS, Opcode.CHUNK_INDEX,
            Opcode.METADATA_INDEX, Opcode.ATTACHMENT_INDEX}


def read_summary(handle, size: int) -> Summary | None:
    """The summary section (what ``SeekingReader.get_summary`` returns), or None when the
    file has none or it is not whole; records other than the summary's are skipped unread."""
    footer_at = size - len(MAGIC) - FOOTER_RECORD
    if footer_at < len(MAGIC):
        return None
    handle.seek(footer_at)
    tail = handle.read(FOOTER_RECORD + len(MAGIC))
    if tail[FOOTER_RECORD:] != MAGIC or _HEAD.unpack_from(tail, 0) != (Opcode.FOOTER, 20):
        return None
    (start,) = struct.unpack_from('<Q', tail, _HEAD.size)
    if not len(MAGIC) <= start <= footer_at:
        return None
    summary, pos = Summary(), start
    while pos < footer_at:
        handle.seek(pos)
        opcode, length = _HEAD.unpack(handle.read(_HEAD.size))
        if pos + _HEAD.size + length > footer_at or length > MAX_RECORD_BYTES:
            return None
        if opcode in _SUMMARY:
            record = parse_body(opcode, handle.read(length))
            if isinstance(record, Statistics):
                summary.statistics = record
            elif isinstance(record, Schema):
                summary.schemas[record.id] = record
            elif isinstance(record, Channel):
                summary.channels[record.id] = record
            elif isinstance(record, ChunkIndex):
                summary.chunk_indexes.append(record)
            elif isinstance(record, MetadataIndex):
                summary.metadata_indexes.append(record)
            else:
                summary.attachment_indexes.append(record)
        pos += _HEAD.size + length
    return summary
