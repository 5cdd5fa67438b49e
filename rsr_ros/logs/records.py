"""MCAP records read in bounded memory: a record is read only when its whole length lies
inside the file, and a chunk only up to :data:`MAX_CHUNK_BYTES` uncompressed, its CRC
checked.  :class:`LogError` is the logs' one-line error."""
from __future__ import annotations

import io
import struct

from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk, StreamReader

from rsr_ros.errors import UsageError

MAGIC = b'\x89MCAP0\r\n'
#: Largest chunk (uncompressed) the reader decompresses; rosbag2 writes 768 KiB chunks, a
#: chunk only exceeds that by holding one larger message.
MAX_CHUNK_BYTES = 64 * 1024 * 1024


class LogError(UsageError):
    """A log file is missing, empty, not MCAP, or unreadable; names the file and offset."""


def parse_record(data: bytes):
    """One whole record (opcode, length, body) parsed by the mcap library."""
    stream = StreamReader(io.BytesIO(data), skip_magic=True, emit_chunks=True).records
    return next(iter(stream))


def read_record(handle, offset: int, size: int):
    """The record at ``offset``, read only if its whole length lies inside the file."""
    handle.seek(offset)
    head = handle.read(9)
    if len(head) < 9:
        raise ValueError(f'truncated record header at byte {offset}')
    _, length = struct.unpack('<BQ', head)
    if offset + 9 + length > size or length > MAX_CHUNK_BYTES + 1024:
        raise ValueError(f'record at byte {offset} claims {length} bytes')
    return parse_record(head + handle.read(length))


def chunk_records(chunk: Chunk) -> list:
    """The records of a chunk (CRC checked), refused above :data:`MAX_CHUNK_BYTES`."""
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise ValueError(f'chunk of {chunk.uncompressed_size} bytes uncompressed is larger '
                         f'than {MAX_CHUNK_BYTES}')
    return breakup_chunk(chunk, validate_crc=True)
