"""Write a rosbag2 bag directory with MCAP storage, crash-safely.

:class:`BagWriter` creates ``<bag>/`` with ``metadata.yaml`` (written at once, so the directory
is recognisable as a bag even if the writer dies, rewritten on every split, topic added and at
:meth:`BagWriter.close`) and ``<bag>/<bag>_<i>.mcap`` files (profile ``ros2``, schema encoding
``ros2msg`` with the full definition, message encoding ``cdr``, channel metadata
``offered_qos_profiles`` and ``topic_type_hash`` as rosbag2's MCAP plugin writes them).

Crash safety: messages collect in an in-memory chunk; the chunk is compressed and written to
the file (one ``write`` straight to the OS, no user-space buffer left behind) when it reaches
``chunk_size`` bytes or when ``flush_period`` seconds have passed since the last flush —
checked on every :meth:`BagWriter.write` and by :meth:`BagWriter.poll`, which an owner calls
periodically so a quiet topic's last messages also reach the disk. A SIGKILLed writer thus
loses at most the messages of the last ``flush_period``; every complete chunk before that stays
readable, and :func:`segment_lift_ros.bagio.recover.recover_bag` rewrites the file with a
summary. The summary/footer and final ``metadata.yaml`` are written at a clean close.

Splitting (``ros2 bag record --max-bag-size/--max-bag-duration``): a new file is started when
the current one would exceed ``split_size_bytes`` (compressed bytes written plus the
uncompressed size of the pending chunk, so a file stays below the limit) or when a message's
log time is ``split_duration_s`` past the file's first message. Each file repeats the schemas,
channels and run-configuration metadata, so every file is readable on its own.

Not thread-safe: one thread owns a writer (:class:`.recording.RecordingWriter` gives it its
own thread); only :attr:`BagWriter.flush_period` may be changed from another thread.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import yaml
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer as McapWriter

from . import msgdefs
from .metadata import (ROSBAG2_RECORD, BagMetadata, FileEntry, TopicEntry)

COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE, '': CompressionType.NONE}
LIBRARY = 'segment_lift_ros.bagio'
_MESSAGE_RECORD_OVERHEAD = 9 + 2 + 4 + 8 + 8  # opcode+length, channel, sequence, two times


@dataclass
class TopicInfo:
    """A topic of the bag: what goes into its MCAP schema/channel and metadata.yaml entry."""

    name: str
    type: str
    offered_qos_profiles: str = ''
    type_description_hash: str = ''
    message_definition: str = ''
    serialization_format: str = 'cdr'
    message_count: int = 0

    @property
    def has_header(self) -> bool:
        return msgdefs.starts_with_header(self.type)


class _RawFile:
    """Unbuffered binary file with a byte counter: each write goes to the OS whole."""

    def __init__(self, path: Path, fsync: bool) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._count = 0
        self._fsync = fsync

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._count += len(data)
        return len(data)

    def tell(self) -> int:
        return self._count

    def flush(self) -> None:
        if self._fsync:
            os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass
class _OpenFile:
    entry: FileEntry
    raw: _RawFile
    mcap: McapWriter
    channel_ids: dict[str, int]
    schema_ids: dict[str, int]
    first_ns: int | None = None
    last_ns: int = 0


class BagWriter:
    """rosbag2 + MCAP bag directory writer; see the module docstring for the guarantees.

    :param path: bag directory to create (must not exist; parents are created).
    :param compression: chunk compression, ``zstd`` (default), ``lz4`` or ``none``.
    :param chunk_size: uncompressed bytes after which a chunk is written (default 1 MiB).
    :param flush_period: s; a pending chunk is written at least this often (default 1 s).
    :param split_size_bytes: start a new file before a file exceeds this size (0 = never).
    :param split_duration_s: start a new file after this much log time per file (0 = never).
    :param custom_data: metadata.yaml ``custom_data`` (string -> string).
    :param fsync: also fsync each chunk (survives power loss, not only a killed process).
    :param clock: monotonic time source for the flush period (s), replaceable in tests.
    """

    def __init__(self, path: str | Path, *, compression: str = 'zstd',
                 chunk_size: int = 1 << 20, flush_period: float = 1.0,
                 split_size_bytes: int = 0, split_duration_s: float = 0.0,
                 custom_data: dict[str, str] | None = None, fsync: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f'compression must be one of {sorted(COMPRESSIONS)}, '
                             f'got {compression!r}')
        if chunk_size < 1024:
            raise ValueError(f'chunk_size must be >= 1024 bytes, got {chunk_size}')
        if not flush_period > 0:
            raise ValueError(f'flush_period must be > 0 s, got {flush_period}')
        if split_size_bytes < 0 or split_duration_s < 0:
            raise ValueError('split_size_bytes and split_duration_s must be >= 0')
        if split_size_bytes and split_size_bytes < 4096:
            raise ValueError(f'split_size_bytes must be 0 or >= 4096, got {split_size_bytes}')
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'bag directory {self.path} already exists')
        self._compression = COMPRESSIONS[compression]
        self._chunk_size = int(chunk_size)
        self._flush_period = float(flush_period)
        self._split_size = int(split_size_bytes)
        self._split_duration_ns = int(round(split_duration_s * 1e9))
        self._fsync = fsync
        self._clock = clock
        self._topics: dict[str, TopicInfo] = {}
        self._records: list[tuple[str, dict[str, str]]] = []
        self._finished: list[FileEntry] = []
        self._pending_bytes = 0
        self._pending_messages = 0
        self._last_flush = clock()
        self._first_ns: int | None = None
        self._last_ns = 0
        self._count = 0
        self._closed = False
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self.path.mkdir(parents=True)
        self._file = self._open_file(0)
        self.write_metadata()

    # --- public API -------------------------------------------------------------------

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return self._topics

    @property
    def message_count(self) -> int:
        return self._count

    @property
    def files(self) -> list[Path]:
        """Storage files so far, in order (the last one is open until close)."""
        entries = self._finished + ([self._file.entry] if not self._closed else [])
        return [self.path / e.path for e in entries]

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def flush_period(self) -> float:
        """s; a pending chunk is written at least this often. May be set from another
        thread while writing (one float assignment); takes effect at the next check."""
        return self._flush_period

    @flush_period.setter
    def flush_period(self, seconds: float) -> None:
        if not seconds > 0:
            raise ValueError(f'flush_period must be > 0 s, got {seconds}')
        self._flush_period = float(seconds)

    def add_topic(self, name: str, type_name: str, *, offered_qos_profiles: str = '',
                  type_description_hash: str | None = None,
                  message_definition: str | None = None) -> TopicInfo:
        """Register a topic (absolute name, ``pkg/msg/Name`` type) before writing to it.

        The definition and hash come from :mod:`.msgdefs` unless given. Re-adding a topic with
        the same type returns the existing entry; another type raises ValueError (one type per
        topic, as rosbag2). An unknown type raises :class:`msgdefs.UnknownTypeError`.
        """
        self._check_open()
        type_name = msgdefs.normalize_type(type_name)
        existing = self._topics.get(name)
        if existing is not None:
            if existing.type != type_name:
                raise ValueError(f'topic {name} already recorded as {existing.type}, '
                                 f'not {type_name}')
            return existing
        definition = message_definition if message_definition is not None \
            else msgdefs.message_definition(type_name)
        digest = type_description_hash if type_description_hash is not None \
            else msgdefs.type_hash(type_name)
        info = TopicInfo(name=name, type=type_name, offered_qos_profiles=offered_qos_profiles,
                         type_description_hash=digest, message_definition=definition)
        self._topics[name] = info
        self._register_channel(self._file, info)
        self.write_metadata()
        return info

    def add_metadata_record(self, name: str, data: dict[str, str]) -> None:
        """An MCAP Metadata record (written now, outside chunks, and repeated in split files)."""
        self._check_open()
        clean = {str(k): str(v) for k, v in data.items()}
        self._records.append((name, clean))
        self._file.mcap.add_metadata(name, clean)
        self._file.raw.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        self.custom_data[str(key)] = str(value)

    def write(self, topic: str, data: bytes | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; times in ns (publish time defaults to log)."""
        info = self._topics.get(topic)
        if info is None:
            self._check_open()
            raise KeyError(f'topic {topic!r} was not added to the bag')
        log_ns = int(log_time_ns) if log_time_ns > 0 else 0
        pub_ns = log_ns if publish_time_ns is None else max(0, int(publish_time_ns))
        current = self._file
        if self._split_duration_ns and current.first_ns is not None \
                and log_ns - current.first_ns >= self._split_duration_ns:
            current = self._split()
        channel_id = current.channel_ids.get(topic)
        if channel_id is None:
            channel_id = self._register_channel(current, info)
        current.mcap.add_message(channel_id=channel_id, log_time=log_ns, data=data,
                                 publish_time=pub_ns, sequence=info.message_count & 0xFFFFFFFF)
        info.message_count += 1
        self._count += 1
        entry = current.entry
        entry.message_count += 1
        if current.first_ns is None or log_ns < current.first_ns:
            current.first_ns = log_ns
        if log_ns > current.last_ns:
            current.last_ns = log_ns
        if self._first_ns is None or log_ns < self._first_ns:
            self._first_ns = log_ns
        if log_ns > self._last_ns:
            self._last_ns = log_ns
        self._pending_bytes += len(data) + _MESSAGE_RECORD_OVERHEAD
        self._pending_messages += 1
        if self._pending_bytes >= self._chunk_size \
                or self._clock() - self._last_flush >= self._flush_period:
            self.flush()
        if self._split_size and \
                current.raw.tell() + self._pending_bytes >= self._split_size:
            self._split()

    def poll(self) -> bool:
        """Flush the pending chunk if ``flush_period`` has elapsed; True if it flushed."""
        if self._closed or not self._pending_messages:
            return False
        if self._clock() - self._last_flush >= self._flush_period:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Compress and write the pending chunk now (no-op without pending messages)."""
        if self._closed:
            return
        if self._pending_messages:
            self._file.mcap.flush()
            self._file.raw.flush()
        self._pending_bytes = 0
        self._pending_messages = 0
        self._last_flush = self._clock()

    def metadata(self) -> BagMetadata:
        """The bag's metadata as of now (counts of everything written so far)."""
        entries = list(self._finished)
        if not self._closed:
            self._update_entry(self._file)
            entries.append(self._file.entry)
        start = self._first_ns or 0
        return BagMetadata(
            relative_file_paths=[e.path for e in entries],
            files=[FileEntry(e.path, e.starting_time_ns, e.duration_ns, e.message_count)
                   for e in entries],
            topics=[TopicEntry(name=t.name, type=t.type, message_count=t.message_count,
                               serialization_format=t.serialization_format,
                               offered_qos_profiles=t.offered_qos_profiles,
                               type_description_hash=t.type_description_hash)
                    for t in self._topics.values()],
            starting_time_ns=start,
            duration_ns=max(0, self._last_ns - start) if self._count else 0,
            message_count=self._count,
            custom_data=dict(self.custom_data))

    def write_metadata(self) -> Path:
        """Rewrite ``metadata.yaml`` with the current counts (atomic replace)."""
        return self.metadata().write(self.path)

    def close(self) -> BagMetadata:
        """Flush, write each file's summary/footer and the final ``metadata.yaml``. Idempotent."""
        if self._closed:
            return self.metadata()
        self.flush()
        self._finish_file(self._file)
        self._finished.append(self._file.entry)
        self._closed = True
        meta = self.metadata()
        meta.write(self.path)
        return meta

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- internals --------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f'bag {self.path} is closed')

    def _open_file(self, index: int) -> _OpenFile:
        name = f'{self.path.name}_{index}.mcap'
        raw = _RawFile(self.path / name, self._fsync)
        # chunk_size is handled here (flush()), so the mcap writer never cuts a chunk itself.
        writer = McapWriter(raw, chunk_size=2**62, compression=self._compression)
        writer.start(profile=Profile.ROS2, library=LIBRARY)
        opened = _OpenFile(FileEntry(name), raw, writer, {}, {})
        for record_name, data in self._records:
            writer.add_metadata(record_name, data)
        for info in self._topics.values():
            self._register_channel(opened, info)
        raw.flush()
        return opened

    def _register_channel(self, opened: _OpenFile, info: TopicInfo) -> int:
        schema_id = opened.schema_ids.get(info.type)
        if schema_id is None:
            schema_id = opened.mcap.register_schema(
                name=info.type, encoding=SchemaEncoding.ROS2,
                data=info.message_definition.encode('utf8'))
            opened.schema_ids[info.type] = schema_id
        channel_id = opened.mcap.register_channel(
            topic=info.name, message_encoding=MessageEncoding.CDR, schema_id=schema_id,
            metadata={'offered_qos_profiles': info.offered_qos_profiles,
                      'topic_type_hash': info.type_description_hash})
        opened.channel_ids[info.name] = channel_id
        return channel_id

    @staticmethod
    def _update_entry(opened: _OpenFile) -> None:
        if opened.first_ns is not None:
            opened.entry.starting_time_ns = opened.first_ns
            opened.entry.duration_ns = max(0, opened.last_ns - opened.first_ns)

    def _finish_file(self, opened: _OpenFile) -> None:
        self._update_entry(opened)
        # rosbag2's MCAP plugin leaves the bag metadata in each file as a 'rosbag2' record.
        snapshot = self.metadata() if not self._closed else None
        if snapshot is not None:
            opened.mcap.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': yaml.safe_dump(
                snapshot.info_dict(), sort_keys=False, default_flow_style=False)})
        opened.mcap.finish()
        opened.raw.flush()
        opened.raw.close()

    def _split(self) -> _OpenFile:
        self.flush()
        old = self._file
        self._finish_file(old)
        self._finished.append(old.entry)
        self._file = self._open_file(len(self._finished))
        self.write_metadata()
        return self._file
