"""Write and read rosbag2 bags (MCAP by default, sqlite3 on request) with rosbags.

Reading is a time-ordered stream of (topic, msgtype, timestamp_ns, raw CDR) that never loads
a bag whole. A bag directory without ``metadata.yaml`` (its writer was killed) is read from
its MCAP file up to the last complete record, with a warning.
"""

from __future__ import annotations

import sqlite3
import struct
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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
        Bag directory to create (split parts are ``path``, ``path_1``, ``path_2``, ...).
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
        self._next_part = len(bag_parts(self.base)) if append and self.base.exists() else 0
        self._open_part()

    def _open_part(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        k = self._next_part
        path = self.base if k == 0 else self.base.with_name(f'{self.base.name}_{k}')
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
            self._writer.close()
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

    def close(self) -> None:
        """Finish the current part (writes metadata.yaml)."""
        if self._writer is not None:
            try:
                self._writer.close()
            except (OSError, sqlite3.Error) as exc:
                self.failed = f'{_why(exc)} closing {self.parts[-1]}'
            self._writer = None


SQLITE_COMMIT_BYTES = 2 * 2**20


def _why(exc: Exception) -> str:
    """Return the OS's words for a storage error ("No space left on device"), else the text."""
    return getattr(exc, 'strerror', None) or str(exc)


RETRY_S = 1.0
"""After a storage error, how often a new part is tried (s)."""
"""A sqlite3 bag part is committed every this many bytes of messages (about a second of the
rated stream, frames + truth + encoder): a hard kill loses at most that much."""


def bag_parts(path: Path) -> list[Path]:
    """Return the parts of a (possibly split) bag: ``path`` and ``path_1``, ``path_2``, ..."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}')
    parts = [path]
    k = 1
    while path.with_name(f'{path.name}_{k}').exists():
        parts.append(path.with_name(f'{path.name}_{k}'))
        k += 1
    return parts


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


def _read_recovered_mcap(part: Path, contents: BagContents) -> Iterator[RawMessage]:
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    files = sorted(part.glob('*.mcap'))
    if not files:
        raise BagError(f'{part} has neither metadata.yaml nor an MCAP file: not a bag')
    if not (part / 'metadata.yaml').exists():
        contents.problems.append(
            f'{part} has no metadata.yaml (the recorder was killed?): read from {files[0].name} '
            'up to its last complete record'
        )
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


def _read_recovered_sqlite(part: Path, contents: BagContents) -> Iterator[RawMessage]:
    """Read the committed messages of a sqlite3 part whose recorder was killed.

    Opening the database lets SQLite roll back the transaction the recorder had open (its
    journal), as any reader of the file would: what was committed stays.
    """
    db = sorted(part.glob('*.db3'))[0]
    if not (part / 'metadata.yaml').exists():
        contents.problems.append(
            f'{part} has no metadata.yaml (the recorder was killed?): read the committed '
            f'messages of {db.name}'
        )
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
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    contents = contents if contents is not None else BagContents()
    for part in bag_parts(path):
        if not (part / 'metadata.yaml').exists():
            stream: Iterator[RawMessage] = (
                _read_recovered_sqlite(part, contents)
                if list(part.glob('*.db3')) and not list(part.glob('*.mcap'))
                else _read_recovered_mcap(part, contents)
            )
        else:
            stream = _read_part(part, topics, contents, Reader, ReaderError)
        for msg in stream:
            if topics is not None and msg.topic not in topics:
                continue
            contents.topics.setdefault(msg.topic, msg.msgtype)
            contents.counts[msg.topic] = contents.counts.get(msg.topic, 0) + 1
            if contents.start_ns is None or msg.timestamp_ns < contents.start_ns:
                contents.start_ns = msg.timestamp_ns
            if contents.end_ns is None or msg.timestamp_ns > contents.end_ns:
                contents.end_ns = msg.timestamp_ns
            yield msg


def _read_part(
    part: Path,
    topics: Sequence[str] | None,
    contents: BagContents,
    reader_cls: Any,
    error_cls: Any,
) -> Iterator[RawMessage]:
    try:
        reader = reader_cls(part)
        reader.open()
    except (error_cls, UnicodeDecodeError, ValueError) as exc:
        # A damaged metadata.yaml (not UTF-8, not YAML) does not open either; the storage
        # file beside it is read as after a killed recorder.
        if list(part.glob('*.db3')) and not list(part.glob('*.mcap')):
            contents.problems.append(f'{part} does not open ({exc}); reading its database')
            yield from _read_recovered_sqlite(part, contents)
            return
        if list(part.glob('*.mcap')):
            # A truncated MCAP (no summary) does not open; its complete records still read.
            contents.problems.append(f'{part} does not open ({exc}); recovering what is readable')
            yield from _read_recovered_mcap(part, contents)
            return
        raise BagError(f'cannot open bag {part}: {exc}') from None
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        try:
            for conn, timestamp, data in reader.messages(connections=conns):
                yield RawMessage(conn.topic, conn.msgtype, timestamp, data)
        except Exception as exc:  # a truncated storage file surfaces as various errors
            contents.problems.append(f'{part}: reading stopped early: {exc}')
    finally:
        reader.close()


def topic_types(path: Path) -> dict[str, str]:
    """Return topic -> message type of a bag from its metadata (no message is read).

    Parts without metadata (a killed recorder) contribute nothing; their topics appear while
    reading.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    types: dict[str, str] = {}
    for part in bag_parts(path):
        if not (part / 'metadata.yaml').exists():
            continue
        try:
            with Reader(part) as reader:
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
