"""Write and read rosbag2 bags (MCAP by default, sqlite3 on request) with rosbags.

Reading is a time-ordered stream of (topic, msgtype, timestamp_ns, raw CDR) that never loads
a bag whole. A split recording is one bag directory with several storage files listed in
its ``metadata.yaml``, as rosbag2 writes it. A storage file that ``metadata.yaml`` does not
list (its writer was killed, or metadata.yaml is damaged) is read up to its last complete
record, with a warning. Bags of earlier versions, split into sibling directories (``bag``,
``bag_1``, ...), are read as one too.

Why this module is long (~670 lines): the writer and the readers share the rules of the
bag format (part names and numbers, the ``.writing`` scratch directory, the metadata
merge, the raw CDR layout of ``daq/frames``); one module keeps those rules in one place.

Why this module is long (~670 lines): the writer and the readers share the rules of the
bag format (part names and numbers, the ``.writing`` scratch directory, the metadata
merge, the raw CDR layout of ``daq/frames``); one module keeps those rules in one place.
"""

from __future__ import annotations

import heapq
import re
import shutil
import sqlite3
import struct
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from gerotor_ros.bag.errors import BagError

TYPESTORE_NAME = 'ros2_kilted'


def typestore() -> Any:
    """Return the rosbags typestore of the standard ROS 2 messages."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores(TYPESTORE_NAME))


@dataclass
class RawMessage:
    """One serialized message of a bag."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes | memoryview


def _latched_qos() -> Any:
    """Return the offered QoS of a latched topic, so players re-offer transient local."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)  # fmt: skip


class BagWriter:
    """Write serialized messages to a rosbag2 directory, splitting by size or duration.

    Parameters
    ----------
    path : Path
        Bag directory to create. Split parts are storage files in it (``path.name.mcap``,
        ``path.name_1.mcap``, ...), each listed in its ``metadata.yaml`` once complete; a
        part being written is in ``.writing/`` until then.
    storage : str
        ``'mcap'`` (default) or ``'sqlite3'``.
    split_size_bytes, split_duration_s : float
        Start a new part when either is reached (0 = never).
    append : bool
        If the bag exists, add parts after its last one (a recorder restarted after a
        crash); otherwise an existing bag is an error.
    custom_data : dict, optional
        Written into every part's ``metadata.yaml`` ``custom_data`` (``pump_id``, ``rig_id``:
        what ``gerotor fleet`` names the pump by).
    """

    def __init__(
        self,
        path: Path,
        storage: str = 'mcap',
        split_size_bytes: float = 0,
        split_duration_s: float = 0,
        append: bool = False,
        custom_data: dict[str, str] | None = None,
    ) -> None:
        from rosbags.rosbag2 import StoragePlugin

        if storage not in ('mcap', 'sqlite3'):
            raise BagError(f'unknown bag storage {storage!r}; use mcap or sqlite3')
        self.base = Path(path)
        self.plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self.split_size = split_size_bytes
        self.split_duration_ns = split_duration_s * 1e9
        self.custom_data = dict(custom_data or {})
        self.parts: list[Path] = []
        self.counts: dict[str, int] = {}
        self._types: dict[str, str] = {}
        self._latched: set[str] = set()
        self._store = typestore()
        self._writer: Any = None
        self.failed = ''
        """Why writing stopped (empty while it goes on)."""
        self.unwritten: dict[str, int] = {}
        """Messages per topic that arrived while writing was impossible."""
        self.resumed = 0
        self._retry_at = 0.0
        self._next_part = _next_part_number(self.base) if append and self.base.exists() else 0
        self._part_path: Path | None = None
        self._open_part()

    def _open_part(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        k = self._next_part
        # The first part is written in place (a bag that is never split looks as rosbag2's);
        # later ones beside it and moved in when complete, so that metadata.yaml only ever
        # lists whole files.
        path = self.base if k == 0 else self.base / WRITING / f'{self.base.name}_{k}'
        self._next_part += 1
        if path.exists():
            raise BagError(f'bag {path} exists already; choose another output')
        from rosbags.rosbag2.errors import WriterError

        try:
            writer = Writer(path, version=8, storage_plugin=self.plugin)
            for key, value in self.custom_data.items():
                writer.set_custom_data(key, str(value))
            writer.open()
        except OSError as exc:
            raise BagError(f'cannot create bag {path}: {exc.strerror or exc}') from None
        except WriterError as exc:
            raise BagError(f'cannot create bag {path}: {exc}') from None
        self._writer = writer
        self._part_path = path
        self.parts.append(path)
        self._connections: dict[str, Any] = {}
        self._bytes = 0
        self._first_ns: int | None = None
        self._last: dict[str, RawMessage] = {}
        # rosbags keeps a sqlite3 part in one transaction until close: a killed recorder
        # would leave an empty database. Committing every few MiB keeps what was written.
        storage = getattr(self._writer, 'storage', None)
        self._sqlite = (
            getattr(storage, 'conn', None) if self.plugin == StoragePlugin.SQLITE3 else None
        )
        self._committed = 0

    def add_topic(self, topic: str, msgtype: str, latched: bool = False) -> None:
        """Declare a topic (its type must be in the ROS 2 typestore)."""
        if msgtype not in self._store.types:
            raise BagError(f'topic {topic}: message type {msgtype} is unknown to the typestore')
        self._types[topic] = msgtype
        if latched:
            self._latched.add(topic)

    def _connection(self, topic: str) -> Any:
        if topic not in self._connections:
            qos = [_latched_qos()] if topic in self._latched else []
            self._connections[topic] = self._writer.add_connection(
                topic, self._types[topic], typestore=self._store, offered_qos_profiles=qos
            )
        return self._connections[topic]

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized message (CDR with its encapsulation header).

        A storage error (disk full, a file size limit, the medium gone) does not raise:
        writing stops (``failed`` says why), every message from then on is counted in
        ``unwritten``, and a new part is tried every RETRY_S; when it opens, recording goes
        on there (the latched messages first).
        """
        if topic not in self._types:
            raise BagError(f'topic {topic} was not declared with add_topic')
        if self.failed and not self._resume(timestamp_ns):
            self.unwritten[topic] = self.unwritten.get(topic, 0) + 1
            return
        try:
            self._write(topic, timestamp_ns, data)
        except (OSError, sqlite3.Error) as exc:  # sqlite3: "database or disk is full"
            self._fail(exc)
            self.unwritten[topic] = self.unwritten.get(topic, 0) + 1

    def _fail(self, exc: Exception) -> None:
        self.failed = f'{_why(exc)} writing {self.parts[-1] if self.parts else self.base}'
        self._retry_at = time.monotonic() + RETRY_S
        try:  # the part's summary may not fit either: then it is read as after a kill
            if self._writer is not None:
                self._writer.close()
        except Exception:  # noqa: BLE001 (any failure of a writer that could not write)
            pass
        self._writer = None

    def _resume(self, timestamp_ns: int) -> bool:
        if time.monotonic() < self._retry_at:
            return False
        self._retry_at = time.monotonic() + RETRY_S
        try:
            self._open_part()
            for msg in [m for t, m in self._last.items() if t in self._latched]:
                self._writer.write(self._connection(msg.topic), timestamp_ns, msg.data)
        except (OSError, sqlite3.Error, BagError):
            self._writer = None
            return False
        self._first_ns = timestamp_ns
        self.resumed += 1
        self.failed = ''
        return True

    def _write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        if self._first_ns is None:
            self._first_ns = timestamp_ns
        over_size = self.split_size and self._bytes >= self.split_size
        over_time = (
            self.split_duration_ns and timestamp_ns - self._first_ns >= self.split_duration_ns
        )
        if over_size or over_time:
            self._close_part()
            latched = [m for t, m in self._last.items() if t in self._latched]
            self._open_part()
            for msg in latched:  # every part is self-contained: repeat the latched messages
                self._writer.write(self._connection(msg.topic), timestamp_ns, msg.data)
            self._first_ns = timestamp_ns
        self._writer.write(self._connection(topic), timestamp_ns, data)
        self._bytes += len(data)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self._sqlite is not None and self._bytes - self._committed >= SQLITE_COMMIT_BYTES:
            self._sqlite.commit()
            self._committed = self._bytes
        if topic in self._latched:
            self._last[topic] = RawMessage(topic, self._types[topic], timestamp_ns, bytes(data))

    def _close_part(self) -> None:
        """Finish the current part; a later part joins the bag's directory and metadata."""
        self._writer.close()
        self._writer = None
        path = self._part_path
        if path is None or path == self.base:
            return
        storage = [f for f in path.iterdir() if f.suffix in STORAGE_SUFFIXES]
        for f in storage:
            f.replace(self.base / f.name)
        _merge_metadata(self.base, path / 'metadata.yaml')
        shutil.rmtree(path, ignore_errors=True)
        if not any((self.base / WRITING).iterdir()):
            (self.base / WRITING).rmdir()

    def close(self) -> None:
        """Finish the current part (the bag's metadata.yaml lists it)."""
        if self._writer is not None:
            try:
                self._close_part()
            except (OSError, sqlite3.Error) as exc:
                self.failed = f'{_why(exc)} closing {self.parts[-1]}'
            self._writer = None
        _adopt_finished_parts(self.base)


SQLITE_COMMIT_BYTES = 2 * 2**20


def _why(exc: Exception) -> str:
    """Return the OS's words for a storage error ("No space left on device"), else the text."""
    return getattr(exc, 'strerror', None) or str(exc)


RETRY_S = 1.0
"""After a storage error, how often a new part is tried (s)."""
"""A sqlite3 bag part is committed every this many bytes of messages (about a second of the
rated stream, frames + truth + encoder): a hard kill loses at most that much."""


WRITING = '.writing'
"""Subdirectory of a bag where parts after the first are written until complete."""

STORAGE_SUFFIXES = ('.mcap', '.db3')

_PART_NUMBER = re.compile(r'_([0-9]+)$')


def bag_directories(path: Path) -> list[Path]:
    """Return the directories of a bag: ``path``, and the sibling parts of older versions."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}')
    directories = [path]
    k = 1
    while path.with_name(f'{path.name}_{k}').is_dir():
        directories.append(path.with_name(f'{path.name}_{k}'))
        k += 1
    return directories


def _part_number(directory: Path, file: Path) -> int:
    """Return the part number of a storage file (``name`` 0, ``name_k`` k)."""
    match = _PART_NUMBER.search(file.stem)
    return int(match.group(1)) if match and file.stem != directory.name else 0


def _storage_files(directory: Path) -> list[Path]:
    """Return the storage files of one bag directory, in part order (unfinished ones too)."""
    files = [f for f in directory.iterdir() if f.is_file() and f.suffix in STORAGE_SUFFIXES]
    writing = directory / WRITING
    if writing.is_dir():
        files += [f for f in writing.glob('*/*') if f.is_file() and f.suffix in STORAGE_SUFFIXES]
    return sorted(files, key=lambda f: (_part_number(directory, f), f.name))


def bag_parts(path: Path) -> list[Path]:
    """Return every storage file of a bag, in part order (listed and unfinished ones)."""
    return [f for d in bag_directories(path) for f in _storage_files(d)]


def _next_part_number(base: Path) -> int:
    numbers = [_part_number(base, f) for f in _storage_files(base)]
    return max(numbers) + 1 if numbers else 1


def _listed_files(directory: Path) -> list[str] | None:
    """Return the storage files metadata.yaml lists (None: no readable metadata.yaml)."""
    try:
        info = yaml.safe_load((directory / 'metadata.yaml').read_text())
        return [Path(p).name for p in info['rosbag2_bagfile_information']['relative_file_paths']]
    except (OSError, yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError):
        return None


def _adopt_finished_parts(base: Path) -> None:
    """List every finished part still in ``.writing/`` (a close cut short after the move).

    A part whose writer finished (its own metadata.yaml exists) but that is not yet in the
    bag's metadata.yaml is merged in, its storage file moved first if needed; what is left
    of ``.writing/`` afterwards is only unfinished parts (read as after a kill).
    """
    writing = base / WRITING
    if not writing.is_dir():
        return
    for part in sorted(writing.iterdir()):
        meta = part / 'metadata.yaml'
        if not meta.is_file():
            continue
        for f in [f for f in part.iterdir() if f.suffix in STORAGE_SUFFIXES]:
            f.replace(base / f.name)
        listed = _listed_files(base) or []
        if not any(name.startswith(f'{part.name}.') for name in listed):
            _merge_metadata(base, meta)
        shutil.rmtree(part, ignore_errors=True)
    if not any(writing.iterdir()):
        writing.rmdir()


def _merge_metadata(base: Path, part_metadata: Path) -> None:
    """Add a finished part (its own metadata.yaml) to the bag's metadata.yaml, atomically."""
    new = yaml.safe_load(part_metadata.read_text())['rosbag2_bagfile_information']
    try:
        old = yaml.safe_load((base / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError):
        old = None  # the first part was cut short: it is read as unfinished
    merged = dict(new)
    if old is not None:
        merged = dict(old)
        start = min(old['starting_time']['nanoseconds_since_epoch'],
                    new['starting_time']['nanoseconds_since_epoch'])  # fmt: skip
        end = max(
            old['starting_time']['nanoseconds_since_epoch'] + old['duration']['nanoseconds'],
            new['starting_time']['nanoseconds_since_epoch'] + new['duration']['nanoseconds'],
        )
        merged['starting_time'] = {'nanoseconds_since_epoch': start}
        merged['duration'] = {'nanoseconds': end - start}
        merged['message_count'] = old['message_count'] + new['message_count']
        merged['relative_file_paths'] = old['relative_file_paths'] + new['relative_file_paths']
        merged['files'] = (old.get('files') or []) + (new.get('files') or [])
        topics = {t['topic_metadata']['name']: dict(t) for t in old['topics_with_message_count']}
        for t in new['topics_with_message_count']:
            name = t['topic_metadata']['name']
            if name in topics:
                topics[name]['message_count'] += t['message_count']
            else:
                topics[name] = dict(t)
        merged['topics_with_message_count'] = list(topics.values())
    target = base / 'metadata.yaml'
    scratch = base / 'metadata.yaml.tmp'
    scratch.write_text(yaml.safe_dump({'rosbag2_bagfile_information': merged}, sort_keys=False))
    scratch.replace(target)


@dataclass
class BagContents:
    """What a bag holds: topics with types and counts, time range, problems met while reading."""

    topics: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    problems: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        """Return the time between first and last message (s)."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9


def _read_recovered_mcap(file: Path, contents: BagContents) -> Iterator[RawMessage]:
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    files = [file]
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with files[0].open('rb') as handle:
        reader = StreamReader(handle, skip_magic=False, emit_chunks=False)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ''))
                elif isinstance(record, Message) and record.channel_id in channels:
                    topic, msgtype = channels[record.channel_id]
                    yield RawMessage(topic, msgtype, record.log_time, record.data)
        except (McapError, EOFError, ValueError, OSError) as exc:
            contents.problems.append(
                f'{files[0].name} ends in an incomplete record ({type(exc).__name__}); '
                'the rest is ignored'
            )


def _read_recovered_sqlite(db: Path, contents: BagContents) -> Iterator[RawMessage]:
    """Read the committed messages of a sqlite3 part whose recorder was killed.

    Opening the database lets SQLite roll back the transaction the recorder had open (its
    journal), as any reader of the file would: what was committed stays.
    """
    try:
        conn = sqlite3.connect(db)
        try:
            topics = {
                row[0]: (row[1], row[2])
                for row in conn.execute('SELECT id, name, type FROM topics')
            }
            rows = conn.execute(
                'SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id'
            )
            for topic_id, timestamp, data in rows:
                if topic_id in topics:
                    topic, msgtype = topics[topic_id]
                    yield RawMessage(topic, msgtype, int(timestamp), bytes(data))
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise BagError(f'{db} is not a readable rosbag2 sqlite3 database: {exc}') from None


def read_messages(
    path: Path, topics: Sequence[str] | None = None, contents: BagContents | None = None
) -> Iterator[RawMessage]:
    """Yield the messages of a bag (all parts) in time order, optionally only ``topics``.

    ``contents`` (if given) is filled while reading: topics, counts, time range, problems.

    Raises
    ------
    BagError
        If the path is not a bag.
    """
    contents = contents if contents is not None else BagContents()
    for directory in bag_directories(path):
        for msg in _read_directory(directory, topics, contents):
            if topics is not None and msg.topic not in topics:
                continue
            contents.topics.setdefault(msg.topic, msg.msgtype)
            contents.counts[msg.topic] = contents.counts.get(msg.topic, 0) + 1
            if contents.start_ns is None or msg.timestamp_ns < contents.start_ns:
                contents.start_ns = msg.timestamp_ns
            if contents.end_ns is None or msg.timestamp_ns > contents.end_ns:
                contents.end_ns = msg.timestamp_ns
            yield msg


def _read_directory(
    directory: Path, topics: Sequence[str] | None, contents: BagContents
) -> Iterator[RawMessage]:
    """Yield one bag directory's messages: its listed files, then merged in, unlisted ones."""
    files = _storage_files(directory)
    listed = _listed_files(directory)
    streams: list[Iterator[RawMessage]] = []
    if listed is not None and listed and all((directory / n).exists() for n in listed):
        streams.append(_read_listed(directory, topics, contents))
    else:
        if (directory / 'metadata.yaml').exists():
            contents.problems.append(
                f'{directory}/metadata.yaml does not open or names missing files; its storage '
                'files are read as they are'
            )
        listed = []
    unlisted = [f for f in files if f.parent != directory or f.name not in listed]
    if not streams and not unlisted:
        raise BagError(f'{directory} has neither metadata.yaml nor a storage file: not a bag')
    has_metadata = (directory / 'metadata.yaml').exists()
    for file in unlisted:
        name = file.relative_to(directory)
        contents.problems.append(
            f'{name} is not listed in metadata.yaml (its writer was cut short?): read up to its '
            'last complete record'
            if has_metadata
            else f'{directory} has no metadata.yaml (the recorder was killed?): {name} read up '
            'to its last complete record'
        )
        streams.append(
            _read_recovered_sqlite(file, contents)
            if file.suffix == '.db3'
            else _read_recovered_mcap(file, contents)
        )
    # Each stream is in time order; parts of one recording follow each other in time.
    yield from heapq.merge(*streams, key=lambda m: m.timestamp_ns)


def _read_listed(
    directory: Path, topics: Sequence[str] | None, contents: BagContents
) -> Iterator[RawMessage]:
    """Yield the messages of the files metadata.yaml lists, with rosbags' reader."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    try:
        reader = Reader(directory)
        reader.open()
    except (ReaderError, UnicodeDecodeError, ValueError) as exc:
        # A truncated MCAP (no summary) does not open; its complete records still read.
        contents.problems.append(f'{directory} does not open ({exc}); recovering what is readable')
        for name in _listed_files(directory) or []:
            file = directory / name
            yield from (
                _read_recovered_sqlite(file, contents)
                if file.suffix == '.db3'
                else _read_recovered_mcap(file, contents)
            )
        return
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        try:
            for conn, timestamp, data in reader.messages(connections=conns):
                yield RawMessage(conn.topic, conn.msgtype, timestamp, data)
        except Exception as exc:  # a truncated storage file surfaces as various errors
            contents.problems.append(f'{directory}: reading stopped early: {exc}')
    finally:
        reader.close()


def topic_types(path: Path) -> dict[str, str]:
    """Return topic -> message type of a bag from its metadata (no message is read).

    Unlisted files (a killed recorder) contribute nothing; their topics appear while
    reading.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    types: dict[str, str] = {}
    for directory in bag_directories(path):
        if not (directory / 'metadata.yaml').exists():
            continue
        try:
            with Reader(directory) as reader:
                types.update({c.topic: c.msgtype for c in reader.connections})
        except (ReaderError, UnicodeDecodeError, ValueError):
            continue
    return types


def frames_stamp_and_width(data: bytes | memoryview) -> tuple[int, int]:
    """Return header stamp (ns) and width (samples) of a CDR ``PointCloud2``, undecoded.

    Layout after the 4-byte encapsulation: stamp (int32 sec, uint32 nanosec), frame_id
    (uint32 length incl. NUL, characters), padding to 4, height, width (uint32).

    Raises
    ------
    BagError
        If the bytes are too short for that layout.
    """
    try:
        sec, nanosec, length = struct.unpack_from('<iII', data, 4)
        offset = 4 + ((12 + length + 3) & ~3)
        _height, width = struct.unpack_from('<II', data, offset)
    except struct.error as exc:
        raise BagError(f'daq/frames message of {len(data)} bytes is truncated: {exc}') from None
    return sec * 1_000_000_000 + nanosec, int(width)


FLOAT32 = 7
"""``sensor_msgs/PointField`` datatype of the ``daq/frames`` columns."""


def decode_frames(data: bytes | memoryview) -> tuple[int, list[str], Any]:
    """Return stamp (ns), channel names and samples (n, channels) of a CDR ``daq/frames``.

    A direct reader of the contract's layout (little-endian CDR, interleaved FLOAT32
    fields); the samples are a zero-copy float32 view of the message bytes. About ten times
    cheaper than a generic deserializer for a 1024 x 4 block.

    Raises
    ------
    BagError
        If the bytes are not a ``PointCloud2`` laid out as the contract says.
    """
    import numpy as np

    raw = bytes(data)
    try:
        if raw[1] != 1:  # encapsulation: CDR_LE
            raise BagError('daq/frames message is not little-endian CDR')
        sec, nanosec, length = struct.unpack_from('<iII', raw, 4)
        pos = (12 + length + 3) & ~3  # offsets count from the end of the encapsulation
        height, width, n_fields = struct.unpack_from('<III', raw, 4 + pos)
        pos += 12
        names = []
        for i in range(n_fields):
            pos = (pos + 3) & ~3
            (length,) = struct.unpack_from('<I', raw, 4 + pos)
            name = raw[4 + pos + 4 : 4 + pos + 4 + length - 1].decode()
            pos = (pos + 4 + length + 3) & ~3
            offset, datatype = struct.unpack_from('<IB', raw, 4 + pos)
            pos = (pos + 5 + 3) & ~3
            (count,) = struct.unpack_from('<I', raw, 4 + pos)
            pos += 4
            if datatype != FLOAT32 or offset != 4 * i or count != 1:
                raise BagError(
                    f'daq/frames field {name!r} is not FLOAT32 at offset {4 * i} '
                    '(interleaved float32 expected)'
                )
            names.append(name)
        (big_endian,) = struct.unpack_from('<B', raw, 4 + pos)
        pos = (pos + 1 + 3) & ~3
        point_step, _row_step, size = struct.unpack_from('<III', raw, 4 + pos)
        pos += 12
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise BagError(f'daq/frames message of {len(raw)} bytes does not decode: {exc}') from None
    channels = len(names)
    if not channels or big_endian or height != 1 or point_step != 4 * channels:
        raise BagError('daq/frames must be little-endian, height 1, point_step 4*channels')
    if size != width * point_step or 4 + pos + size > len(raw):
        raise BagError(f'daq/frames data has {size} bytes, expected {width * point_step}')
    samples = np.frombuffer(raw, '<f4', count=width * channels, offset=4 + pos)
    return sec * 1_000_000_000 + nanosec, names, samples.reshape(width, channels)


def deserialize(msg: RawMessage, store: Any | None = None) -> Any:
    """Return the rosbags message object of a raw message.

    Raises
    ------
    BagError
        If the type is unknown or the bytes do not decode.
    """
    store = store if store is not None else typestore()
    if msg.msgtype not in store.types:
        raise BagError(f'topic {msg.topic}: unknown message type {msg.msgtype!r}')
    try:
        return store.deserialize_cdr(bytes(msg.data), msg.msgtype)
    except Exception as exc:
        raise BagError(
            f'topic {msg.topic}: message at {msg.timestamp_ns} ns does not decode: {exc}'
        ) from None
