"""Read MCAP logs, including ones a killed recorder never finalised.

An intact file (footer and summary readable) is read through its chunk indexes.  Otherwise —
the recorder was SIGKILLed, the disk filled, the file was cut — the reader walks the records
from the start and yields every message of every *complete* chunk (the chunk record is whole
and, where it carries one, its CRC matches), then stops and says where and why
(:attr:`McapLog.stopped_at`, :attr:`McapLog.problem`).  A file that is not MCAP at all raises
:class:`LogError` naming the file and the byte offset.  Messages come in file order, which for
the recorder is receive order (rosbag2's default read order).

Any input is read in bounded memory and time: records and chunks as
:mod:`rsr_ros.logs.records` reads them (a record only when its whole length lies inside the
file; a chunk inflated as a stream, capped at the size it declares, itself capped, and a
file's chunks at a total budget), and the YAML inside a file and a bag directory's
``metadata.yaml`` as :mod:`rsr_ros.logs.bag` parses them.  A chunk that lies about its size,
or a file over its budget, is refused (:class:`LogError`) wherever it lies in the file: a
killed recorder cuts records, it never writes such a chunk.  :meth:`McapLog.summary` inflates
every chunk of an intact file too, so ``rsr info`` refuses what ``rsr replay`` refuses.

``python -m rsr_ros.logs.reader FILE`` prints a ``ros2 bag info``-like summary.
"""
from __future__ import annotations

import argparse
from collections import namedtuple
from datetime import datetime, timezone
import json
import os
import struct
import sys
from typing import Iterable, Iterator

from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema

from rsr_ros.errors import UsageError
from rsr_ros.logs import msgdefs
from rsr_ros.logs.bag import load_yaml_text, MAX_YAML_BYTES, resolve_log_path
from rsr_ros.logs.records import (check_chunk_records, chunk_data, chunk_records, index_fits,
                                  LogError, MAGIC, MAX_RECORD_BYTES, parse_body, read_record,
                                  read_summary)

_KNOWN_OPCODES = {int(op) for op in Opcode}
#: Records the scan needs; others (attachments, indexes, the summary) are skipped unread.
_SCANNED = {Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK,
            Opcode.METADATA, Opcode.FOOTER}
#: storage_identifier of an MCAP file (rosbag2_storage_mcap's plugin name).
STORAGE_ID = 'mcap'

RawMessage = namedtuple('RawMessage', 'topic schema log_time_ns publish_time_ns data')
RawMessage.__doc__ = 'One logged message: topic, schema (type) name, times in ns, CDR bytes.'
DecodedMessage = namedtuple('DecodedMessage', 'topic schema log_time_ns publish_time_ns message')
DecodedMessage.__doc__ = 'One logged message decoded by mcap_ros2 from the embedded schema.'


class McapLog:
    """An MCAP log opened for reading; see the module docstring for recovery semantics.

    Attributes: ``path``, ``size``, ``profile``, ``library``, ``intact`` (summary and footer
    readable), ``recovered`` (messages came from a linear scan because the file was not
    intact), ``intact_messages`` (messages yielded so far, all from complete chunks),
    ``stopped_at`` / ``problem`` (byte offset and reason a scan stopped before a footer).
    """

    def __init__(self, path: str):
        self.path = resolve_log_path(path)
        try:
            self.size = os.path.getsize(self.path)
            with open(self.path, 'rb') as handle:
                start = handle.read(len(MAGIC))
        except OSError as exc:
            raise LogError(f'{self.path}: cannot read: {exc.strerror}') from None
        if self.size == 0:
            raise LogError(f'{self.path}: empty file (0 bytes) is not an MCAP log')
        if start != MAGIC:
            raise LogError(f'{self.path}: not an MCAP file (bad magic at byte 0)')
        self.profile, self.library = self._read_header()
        self._summary = self._read_summary()
        self.intact = self._summary is not None
        self.recovered = False
        self.intact_messages = 0
        self.stopped_at: int | None = None
        self.problem: str | None = None
        self._metadata: dict | None = None   # the 'rosbag2' metadata record, once read
        self.damaged = False                 # the scan stopped at a corrupt record
        self.skipped_types: set = set()      # types decoded(installed_only) skipped
        self._chunks_checked = False         # check_chunk_records passed (a scan needs it)

    # -- opening -----------------------------------------------------------------------------
    def _read_header(self) -> tuple[str, str]:
        try:
            with open(self.path, 'rb') as handle:
                record = read_record(handle, len(MAGIC), self.size, MAX_YAML_BYTES)
        except Exception:  # noqa: BLE001 - no readable header: profile and library unknown
            return '', ''
        return (record.profile, record.library) if isinstance(record, Header) else ('', '')

    def _read_summary(self):
        try:
            with open(self.path, 'rb') as handle:
                summary = read_summary(handle, self.size)
        except Exception:  # noqa: BLE001 - any failure here means "use the linear scan"
            return None
        if summary is None or summary.statistics is None \
                or not index_fits(summary.chunk_indexes, self.size):
            return None             # no summary, or an index that cannot be right: scan
        if summary.statistics.message_count and not summary.chunk_indexes:
            return None             # messages outside chunks: only the scan finds them
        return summary

    def _indexed(self, handle, topics: set | None):
        """Messages of an intact file, chunk by chunk in file order, through the index."""
        channels, schemas = self._summary.channels, self._summary.schemas
        for index in sorted(self._summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset):
            record = self._chunk_at(handle, index)
            for item in chunk_records(record, self.path, index.chunk_start_offset):
                if isinstance(item, Message) and item.channel_id in channels:
                    channel = channels[item.channel_id]
                    if topics is None or channel.topic in topics:
                        yield schemas.get(channel.schema_id), channel, item

    def _chunk_at(self, handle, index) -> Chunk:
        record = read_record(handle, index.chunk_start_offset, self.size,
                             index.chunk_length - 9)       # no further than its index says
        if not isinstance(record, Chunk) or record.uncompressed_size != index.uncompressed_size:
            raise ValueError(f'no chunk of {index.uncompressed_size} bytes at byte '
                             f'{index.chunk_start_offset}, as its index says')
        return record

    # -- messages ----------------------------------------------------------------------------
    def _records(self, topics: set | None) -> Iterator[tuple[Schema | None, Channel, Message]]:
        done = 0
        if self.intact:
            try:
                with open(self.path, 'rb') as handle:
                    for schema, channel, message in self._indexed(handle, topics):
                        done += 1
                        self.intact_messages += 1
                        yield schema, channel, message
                return
            except LogError:
                raise
            except Exception:  # noqa: BLE001 - a damaged chunk: rescan, skip what was yielded
                self.intact = False
        self.recovered = True
        for index, item in enumerate(self._scan(topics)):
            if index >= done:
                self.intact_messages += 1
                yield item

    def _scan(self, topics: set | None):
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        with open(self.path, 'rb') as handle:
            if not self._chunks_checked:
                check_chunk_records(handle, self.size, self.path)
                self._chunks_checked = True
            pos = len(MAGIC)
            handle.seek(pos)
            while True:
                head = handle.read(9)
                if not head:
                    return self._stop(pos, 'file ends without a footer (recorder did not '
                                           'finalise it)')
                if len(head) < 9:
                    return self._stop(pos, 'truncated record header')
                opcode, length = struct.unpack('<BQ', head)
                name = Opcode(opcode).name if opcode in _KNOWN_OPCODES else f'opcode {opcode}'
                if length > MAX_RECORD_BYTES:
                    return self._stop(pos, f'{name} record claims {length} bytes', True)
                if pos + 9 + length > self.size:
                    return self._stop(pos, f'truncated {name} record ({self.size - pos} of '
                                           f'{9 + length} bytes present)')
                if opcode not in _SCANNED:
                    pos += 9 + length
                    handle.seek(pos)
                    continue
                body = handle.read(length)
                try:
                    record = parse_body(opcode, body)
                    inner = chunk_records(record, self.path, pos) \
                        if isinstance(record, Chunk) else [record]
                except LogError:
                    raise
                except Exception as exc:  # noqa: BLE001 - corrupt bytes: stop, report offset
                    return self._stop(pos, f'corrupt {name} record ({exc or type(exc).__name__})',
                                      True)
                for item in inner:
                    if isinstance(item, Schema):
                        schemas[item.id] = item
                    elif isinstance(item, Channel):
                        channels[item.id] = item
                    elif isinstance(item, Message) and item.channel_id in channels:
                        channel = channels[item.channel_id]
                        if topics is None or channel.topic in topics:
                            yield schemas.get(channel.schema_id), channel, item
                    elif isinstance(item, Metadata) and item.name == 'rosbag2':
                        self._metadata = item.metadata
                    elif isinstance(item, Footer):
                        return None
                pos += 9 + length

    def _stop(self, offset: int, reason: str, damaged: bool = False) -> None:
        self.stopped_at, self.problem, self.damaged = offset, reason, damaged

    def _check_chunks(self) -> None:
        """Inflate every indexed chunk (capped, CRC checked): one that lies is refused, a
        damaged one makes the file not intact, so that it is scanned as far as it reads."""
        try:
            with open(self.path, 'rb') as handle:
                for index in self._summary.chunk_indexes:
                    chunk_data(self._chunk_at(handle, index), self.path,
                               index.chunk_start_offset)
        except LogError:
            raise
        except Exception:  # noqa: BLE001 - a damaged chunk: scan it like a cut file
            self.intact = False

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Every message (of ``topics``, if given) as :class:`RawMessage`."""
        wanted = None if topics is None else set(topics)
        for schema, channel, message in self._records(wanted):
            yield RawMessage(channel.topic, schema.name if schema else '', message.log_time,
                             message.publish_time, message.data)

    def topics(self) -> dict:
        """{topic: (type name, offered QoS profiles)}; a pass over a file that is not intact."""
        found = {}
        if self.intact:
            channels = self._summary.channels.values()
            schemas = self._summary.schemas
            pairs = [(schemas.get(c.schema_id), c) for c in channels]
        else:
            pairs = {}
            for schema, channel, _ in self._records(None):
                pairs.setdefault(channel.topic, (schema, channel))
            pairs = pairs.values()
        for schema, channel in pairs:
            info = _topic_info(channel, schema, 0)
            found.setdefault(channel.topic, (info['type'], info['offered_qos_profiles']))
        return found

    def decoded(self, topics: Iterable[str] | None = None,
                installed_only: bool = False) -> Iterator[DecodedMessage]:
        """Every message decoded with ``mcap_ros2`` from the schema stored in the file.

        ``installed_only``: decode with the installed definition of the schema's type
        instead, and skip (listing them in ``skipped_types``) messages whose type is not
        from a declared message package — a crafted schema text never reaches the decoder.
        """
        from mcap_ros2.decoder import DecoderFactory
        factory = DecoderFactory()
        wanted = None if topics is None else set(topics)
        trusted: dict = {}
        for schema, channel, message in self._records(wanted):
            if installed_only:
                schema = self._installed_schema(schema, trusted)
                if schema is None:
                    continue
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise LogError(f'{self.path}: topic {channel.topic} has no ros2msg/cdr schema '
                               f'to decode with')
            try:
                value = decoder(message.data)
            except Exception as exc:  # noqa: BLE001 - bad bytes or schema
                raise LogError(f'{self.path}: cannot decode a {schema.name} message on '
                               f'{channel.topic} logged at {message.log_time} ns: {exc}') from None
            yield DecodedMessage(channel.topic, schema.name, message.log_time,
                                 message.publish_time, value)

    def _installed_schema(self, schema: Schema | None, cache: dict) -> Schema | None:
        name = schema.name if schema else ''
        if name not in cache:
            try:
                msgdefs.allowed_type(name)
                text = msgdefs.full_definition(name)
                cache[name] = Schema(id=schema.id, name=name, encoding='ros2msg',
                                     data=text.encode('utf-8'))
            except UsageError:
                cache[name] = None
                self.skipped_types.add(name)
        return cache[name]

    def check_readable(self) -> None:
        """Raise LogError when a damaged file yielded nothing: not a log, magic or not."""
        if self.damaged and not self.intact and self.intact_messages == 0:
            raise LogError(f'{self.path}: no readable message: {self.problem} at byte '
                           f'{self.stopped_at}')

    # -- summary -----------------------------------------------------------------------------
    def bag_metadata(self) -> dict:
        """The ``rosbag2`` metadata record's BagMetadata map ({} if absent or unreadable)."""
        if self._metadata is None and self.intact:
            self._metadata = {}
            try:
                with open(self.path, 'rb') as handle:
                    index = next((i for i in self._summary.metadata_indexes
                                  if i.name == 'rosbag2'), None)   # one read, however many
                    record = index and read_record(handle, index.offset, self.size)
                    if isinstance(record, Metadata):
                        self._metadata = record.metadata
            except Exception:  # noqa: BLE001 - a bad index: no metadata, like rosbag2
                self._metadata = {}
        text = (self._metadata or {}).get('serialized_metadata', '')
        try:
            bag = load_yaml_text(text, f'{self.path}: rosbag2 metadata') if text else {}
        except LogError:
            return {}
        return bag if isinstance(bag, dict) else {}

    def summary(self) -> dict:
        """``ros2 bag info`` facts: topics with types and counts, start, end, duration."""
        topics: dict[str, dict] = {}
        if self.intact:
            self._check_chunks()
        if self.intact:
            stats = self._summary.statistics
            for cid, channel in sorted(self._summary.channels.items()):
                schema = self._summary.schemas.get(channel.schema_id)
                topics[channel.topic] = _topic_info(
                    channel, schema, stats.channel_message_counts.get(cid, 0))
            count, start, end = stats.message_count, stats.message_start_time, \
                stats.message_end_time
            compression = sorted({c.compression or 'none'
                                  for c in self._summary.chunk_indexes})
            chunks = stats.chunk_count
        else:
            count, start, end = 0, None, None
            for schema, channel, message in self._records(None):
                entry = topics.get(channel.topic)
                if entry is None:       # once per topic: parsing QoS YAML per message is slow
                    entry = topics[channel.topic] = _topic_info(channel, schema, 0)
                entry['count'] += 1
                count += 1
                start = message.log_time if start is None else min(start, message.log_time)
                end = message.log_time if end is None else max(end, message.log_time)
            start, end = (start or 0), (end or 0)
            compression, chunks = [], None
            self.check_readable()
        bag = self.bag_metadata()
        distro = bag.get('ros_distro') if isinstance(bag, dict) else None
        return {
            'path': self.path, 'size_bytes': self.size, 'profile': self.profile,
            'storage_identifier': STORAGE_ID,
            'ros_distro': distro if isinstance(distro, str) and distro else 'unknown',
            'library': self.library, 'intact': self.intact, 'recovered': self.recovered,
            'stopped_at': self.stopped_at, 'problem': self.problem,
            'message_count': count, 'start_ns': start, 'end_ns': end,
            'duration_s': (end - start) / 1e9 if count else 0.0,
            'start': _iso(start) if count else None, 'end': _iso(end) if count else None,
            'chunk_count': chunks, 'compression': compression,
            'topics': sorted(topics.values(), key=lambda t: t['topic']),
        }


def _topic_info(channel: Channel, schema: Schema | None, count: int) -> dict:
    try:
        qos = load_yaml_text(channel.metadata.get('offered_qos_profiles', '') or '[]',
                             channel.topic) or []
    except LogError:
        qos = []
    if not isinstance(qos, list) or not all(isinstance(q, dict) for q in qos):
        qos = []
    return {'topic': channel.topic, 'type': schema.name if schema else '', 'count': count,
            'serialization_format': channel.message_encoding, 'offered_qos_profiles': qos}


def _iso(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).isoformat(timespec='milliseconds')


def open_log(path: str) -> McapLog:
    """Open a log for reading (raises :class:`LogError` for a missing/empty/non-MCAP file)."""
    return McapLog(path)


def read_messages(path: str, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
    """Yield (topic, schema name, log_time_ns, publish_time_ns, data) for each message."""
    return McapLog(path).messages(topics)


def read_decoded(path: str, topics: Iterable[str] | None = None) -> Iterator[DecodedMessage]:
    """Like :func:`read_messages` with the message decoded from the embedded definition."""
    return McapLog(path).decoded(topics)


def summary(path: str) -> dict:
    """Topics, counts, start/end and duration of a log, like ``ros2 bag info``."""
    return McapLog(path).summary()


def format_summary(info: dict) -> str:
    """Human-readable ``ros2 bag info``-style text of :func:`summary`'s dict."""
    lines = [f"Files:             {info['path']}",
             f"Bag size:          {info['size_bytes']} B",
             f"Storage id:        {info['storage_identifier']}",
             f"ROS Distro:        {info['ros_distro']}",
             f"Profile:           {info['profile']}  ({info['library']})",
             f"Duration:          {info['duration_s']:.3f}s",
             f"Start:             {info['start']} ({info['start_ns']})",
             f"End:               {info['end']} ({info['end_ns']})",
             f"Messages:          {info['message_count']}",
             f"Chunk compression: {', '.join(info['compression']) or '-'}"]
    for i, topic in enumerate(info['topics']):
        lines.append(('Topic information: ' if i == 0 else ' ' * 19)
                     + f"Topic: {topic['topic']} | Type: {topic['type']} | "
                       f"Count: {topic['count']} | "
                       f"Serialization Format: {topic['serialization_format']}")
    if info['recovered'] and info['stopped_at'] is not None:
        lines.append(f"Recovered:         not finalised; read up to byte {info['stopped_at']}: "
                     f"{info['problem']}")
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m rsr_ros.logs.reader FILE [--json]``: print the summary; one-line errors."""
    parser = argparse.ArgumentParser(prog='rsr_ros.logs.reader',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('path', help='run.mcap or a bag directory')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    args = parser.parse_args(argv)
    try:
        info = summary(args.path)
    except UsageError as exc:
        print(f'rsr_ros.logs.reader: error: {exc}', file=sys.stderr)
        return exc.exit_code
    print(json.dumps(info, indent=2) if args.json else format_summary(info))
    if info['recovered']:
        print(f"rsr_ros.logs.reader: warning: {info['path']} was not finalised; recovered "
              f"{info['message_count']} messages up to byte {info['stopped_at']}",
              file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
