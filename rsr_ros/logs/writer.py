"""MCAP writer that produces what rosbag2 (Jazzy, ``rosbag2_storage_mcap``) writes.

Profile ``ros2``; one ``ros2msg`` schema per type holding the full dependency text
(:mod:`rsr_ros.logs.msgdefs`); channels with ``cdr`` encoding and the ``offered_qos_profiles``
(rosbag2's YAML, metadata version 9) and ``topic_type_hash`` metadata; zstd/lz4/no chunk
compression; chunk and message indexes, statistics and summary offsets; a ``rosbag2`` metadata
record with the serialized bag metadata at close: the bare ``BagMetadata`` YAML map, as
``MCAPStorage::update_metadata`` writes it (``metadata.yaml`` of a bag directory wraps the same
map in ``rosbag2_bagfile_information:``, as ``MetadataIo`` does).  Messages are
already-serialized CDR bytes.

A log is never overwritten: an existing file, or a bag directory that already holds a log
or a ``metadata.yaml``, is refused (a restart after a crash must not destroy the
recoverable log).  :func:`default_output` names a fresh one after the time, as rosbag2 does.

Crash safety: records reach the file one whole chunk at a time.  :meth:`McapWriter.flush`
closes the open chunk and hands it to the OS, so after a SIGKILL every message written before
the last ``flush()`` (or before the last chunk that filled up) is in a complete chunk that
:func:`rsr_ros.logs.reader.open_log` recovers.  Power loss needs ``fsync=True`` as well.
"""
from __future__ import annotations

import os
import threading
import time

from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer
import yaml

from rsr_ros.errors import UsageError
from rsr_ros.logs import msgdefs
from rsr_ros.version import __version__

#: rosbag2's default MCAP chunk size (``McapWriterOptions::chunkSize``), bytes.
DEFAULT_CHUNK_SIZE = 768 * 1024
#: Header library string: the MCAP library that wrote the bytes, and who drove it.
LIBRARY = f'{LIBRARY_IDENTIFIER}; rsr_ros {__version__} (rosbag2_storage_mcap layout)'
#: rosbag2 bag-metadata version of Jazzy (string QoS policies in offered_qos_profiles).
BAG_METADATA_VERSION = 9
#: File name used inside an output directory (the bag directory holds it and metadata.yaml).
DIRECTORY_FILE_NAME = 'run.mcap'
#: RMW_DURATION_INFINITE as rosbag2 serialises it.
#: Key rosbag2 puts around the bag metadata in ``metadata.yaml`` (not in the MCAP record).
METADATA_FILE_KEY = 'rosbag2_bagfile_information'
#: rosbag2's default bag name (``ros2 bag record`` without ``-o``), a time.strftime format.
DEFAULT_NAME_FORMAT = 'rosbag2_%Y_%m_%d-%H_%M_%S'
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}
COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}


class LogWriteError(UsageError):
    """The log cannot be written: bad output path, unknown topic, writer already closed."""


def duration_yaml(nanoseconds: int | None) -> dict:
    """``{'sec', 'nsec'}`` of a duration; ``None`` or ≥ 2^63-1 ns is RMW's infinite duration."""
    if nanoseconds is None or nanoseconds >= 2 ** 63 - 1:
        return dict(INFINITE_DURATION)
    return {'sec': int(nanoseconds // 1_000_000_000), 'nsec': int(nanoseconds % 1_000_000_000)}


def qos_profile(reliability: str = 'reliable', durability: str = 'volatile',
                history: str = 'keep_last', depth: int = 10, liveliness: str = 'automatic',
                deadline_ns: int | None = None, lifespan_ns: int | None = None,
                lease_ns: int | None = None,
                avoid_ros_namespace_conventions: bool = False) -> dict:
    """One offered QoS profile as rosbag2 (metadata version 9) records it."""
    return {
        'history': history, 'depth': int(depth), 'reliability': reliability,
        'durability': durability, 'deadline': duration_yaml(deadline_ns),
        'lifespan': duration_yaml(lifespan_ns), 'liveliness': liveliness,
        'liveliness_lease_duration': duration_yaml(lease_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles) -> str:
    """Serialise ``offered_qos_profiles``: a YAML sequence of profiles ('' for none)."""
    if isinstance(profiles, str):
        return profiles
    if not profiles:
        return ''
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False)


def default_output(folder: str = '.', now: float | None = None) -> str:
    """A fresh bag directory named after the local time (rosbag2's default name)."""
    base = os.path.join(folder, time.strftime(DEFAULT_NAME_FORMAT, time.localtime(now)))
    path, n = base, 1
    while os.path.exists(path):
        path, n = f'{base}_{n}', n + 1
    return path + os.sep


def resolve_output(path: str) -> tuple[str, str | None]:
    """(mcap file, bag directory or None): a directory (existing, or ending in '/') is a bag.

    Refuses a path that already holds a log: an existing file, or a bag directory with a
    ``run.mcap`` or ``metadata.yaml`` in it.
    """
    if not path:
        raise LogWriteError('output path is empty')
    if path.endswith(os.sep) or os.path.isdir(path):
        mcap = os.path.join(path, DIRECTORY_FILE_NAME)
        for existing in (mcap, os.path.join(path, 'metadata.yaml')):
            if os.path.lexists(existing):
                raise LogWriteError(f'{existing} exists: refusing to overwrite a log '
                                    f'(choose a new output)')
        return mcap, path
    if os.path.lexists(path):
        raise LogWriteError(f'{path} exists: refusing to overwrite a log (choose a new output)')
    return path, None


class McapWriter:
    """Chunked rosbag2-compatible MCAP writer; use as a context manager or call :meth:`close`.

    ``output`` is a ``.mcap`` path, or a directory that then gets ``run.mcap`` and a rosbag2
    ``metadata.yaml`` (so ``ros2 bag info DIR`` works).  Thread-safe.
    """

    def __init__(self, output: str, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = 'zstd', fsync: bool = False):
        if compression not in COMPRESSIONS:
            raise LogWriteError(
                f'compression {compression!r} is not one of {sorted(COMPRESSIONS)}')
        if int(chunk_size) <= 0:
            raise LogWriteError(f'chunk_size {chunk_size!r} must be a positive number of bytes')
        self.path, self.bag_dir = resolve_output(output)
        parent = os.path.dirname(os.path.abspath(self.path))
        try:
            os.makedirs(parent, exist_ok=True)
            self._file = open(self.path, 'xb')      # exclusive: never truncate a log
        except FileExistsError:
            raise LogWriteError(f'{self.path} exists: refusing to overwrite a log') from None
        except OSError as exc:
            raise LogWriteError(f'cannot write log {self.path}: {exc.strerror}') from None
        self.compression = compression
        self._fsync = fsync
        self._lock = threading.Lock()
        self._mcap = Writer(self._file, chunk_size=int(chunk_size),
                            compression=COMPRESSIONS[compression])
        self._mcap.start(profile='ros2', library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, dict] = {}    # topic -> {'type', 'qos', 'hash', 'count'}
        self._sequence: dict[str, int] = {}
        self.message_count = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.closed = False

    # -- topics ------------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, offered_qos_profiles=(),
                  type_hash: str | None = None) -> int:
        """Register a topic (schema on first use of its type); returns the channel id.

        ``offered_qos_profiles`` is a list of :func:`qos_profile` dicts or a ready YAML string.
        Registering a topic twice returns the existing channel (rosbag2 warns and ignores).
        """
        type_name = msgdefs.full_type_name(type_name)
        with self._lock:
            self._check_open()
            if topic in self._channels:
                return self._channels[topic]
            if type_name not in self._schemas:
                text = msgdefs.full_definition(type_name)
                self._schemas[type_name] = self._mcap.register_schema(
                    name=type_name, encoding='ros2msg', data=text.encode('utf-8'))
            if type_hash is None:
                type_hash = msgdefs.type_hash(type_name)
            qos = qos_yaml(offered_qos_profiles)
            channel = self._mcap.register_channel(
                topic=topic, message_encoding='cdr', schema_id=self._schemas[type_name],
                metadata={'offered_qos_profiles': qos, 'topic_type_hash': type_hash})
            self._channels[topic] = channel
            self._topics[topic] = {'type': type_name, 'qos': qos, 'hash': type_hash, 'count': 0}
            self._sequence[topic] = 0
            return channel

    @property
    def topics(self) -> dict[str, str]:
        """Map registered topics to their type names."""
        return {topic: info['type'] for topic, info in self._topics.items()}

    # -- messages ----------------------------------------------------------------------------
    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int | None = None) -> None:
        """Append one serialized (CDR) message; ``publish_time_ns`` defaults to the log time."""
        log_time_ns = int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            self._check_open()
            if topic not in self._channels:
                raise LogWriteError(f'topic {topic!r} was not added to log {self.path}')
            if sequence is None:
                sequence = self._sequence[topic]
            self._sequence[topic] += 1
            self._mcap.add_message(channel_id=self._channels[topic], log_time=log_time_ns,
                                   data=bytes(data), publish_time=publish_time_ns,
                                   sequence=int(sequence) & 0xFFFFFFFF)
            self._topics[topic]['count'] += 1
            self.message_count += 1
            if self.start_ns is None:
                self.start_ns = self.end_ns = log_time_ns
            self.start_ns = min(self.start_ns, log_time_ns)
            self.end_ns = max(self.end_ns, log_time_ns)

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS (see the module docstring)."""
        with self._lock:
            if self.closed:
                return
            self._mcap.flush()
            if self._fsync:
                os.fsync(self._file.fileno())

    # -- finalising --------------------------------------------------------------------------
    def bag_metadata(self) -> dict:
        """rosbag2's ``BagMetadata`` of this file as a bare map (metadata version 9)."""
        start = self.start_ns or 0
        duration = (self.end_ns - start) if self.end_ns is not None else 0
        name = os.path.basename(self.path)
        topics = [{
            'topic_metadata': {
                'name': topic, 'type': info['type'], 'serialization_format': 'cdr',
                'offered_qos_profiles': yaml.safe_load(info['qos']) if info['qos'] else [],
                'type_description_hash': info['hash']},
            'message_count': info['count']} for topic, info in self._topics.items()]
        return {
            'version': BAG_METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [name],
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self.message_count}],
            'custom_data': {},
            'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
        }

    def close(self) -> None:
        """Write the metadata record, summary and footer, and close the file (idempotent)."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            metadata = self.bag_metadata()
            text = yaml.safe_dump(metadata, sort_keys=False)
            self._mcap.flush()  # last chunk first, then metadata, like rosbag2's close
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': text})
            self._mcap.finish()
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
            self._file.close()
            if self.bag_dir is not None:
                with open(os.path.join(self.bag_dir, 'metadata.yaml'), 'w',
                          encoding='utf-8') as handle:
                    yaml.safe_dump({METADATA_FILE_KEY: metadata}, handle, sort_keys=False)

    def _check_open(self):
        if self.closed:
            raise LogWriteError(f'log {self.path} is already closed')

    def __enter__(self) -> 'McapWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
