"""Read raw (CDR) messages from a bag directory, or from a single ``.mcap`` file.

:func:`read_messages` yields :class:`RawMessage` in log-time order across every storage file
of the bag (``relative_file_paths`` of ``metadata.yaml``, merged by log time). A file with a
summary is read through its chunk index (``mcap.reader.SeekingReader``); a file whose writer
died (no summary or footer) is read by :func:`iter_records_tolerant`, which walks the records
front to back and stops cleanly at the first incomplete one, so every complete chunk is used.
"""
from __future__ import annotations

import heapq
import io
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Iterable, Iterator, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (Attachment, Channel, Chunk, Footer, Header, McapRecord, Message,
                          Metadata, Schema)
from mcap.stream_reader import breakup_chunk

from .metadata import METADATA_FILE, BagMetadata, FileEntry, TopicEntry, load_metadata

MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEAD = struct.Struct('<BQ')
_READERS = {
    Opcode.HEADER: Header.read, Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read, Opcode.METADATA: Metadata.read,
    Opcode.ATTACHMENT: Attachment.read, Opcode.FOOTER: Footer.read,
}


class RawMessage(NamedTuple):
    """One recorded message: topic, type (``pkg/msg/Name``), times (ns), CDR bytes."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    sequence: int


@dataclass
class ScanReport:
    """What :func:`iter_records_tolerant` found in one file."""

    complete: bool = False      # a footer was reached (the writer closed the file)
    valid_end: int = 0          # byte offset after the last complete record
    file_size: int = 0
    bad_chunks: int = 0         # chunks that failed to decompress or their CRC
    messages: int = 0

    @property
    def truncated_bytes(self) -> int:
        return self.file_size - self.valid_end


def iter_records_tolerant(path: str | Path, report: ScanReport | None = None,
                          ) -> Iterator[McapRecord]:
    """Records of an MCAP file in file order, chunks broken up, tolerant of a dead writer.

    Stops without error at a record cut short by the end of the file; skips (and counts) a
    chunk whose data fails to decompress or whose CRC does not match. Raises McapError only
    for a file that does not start with the MCAP magic.
    """
    report = report if report is not None else ScanReport()
    with open(path, 'rb') as stream:
        stream.seek(0, io.SEEK_END)
        report.file_size = stream.tell()
        stream.seek(0)
        if stream.read(len(MAGIC)) != MAGIC:
            raise McapError(f'{path}: not an MCAP file (bad magic)')
        report.valid_end = len(MAGIC)
        yield from _walk(stream, report)


def _walk(stream: BinaryIO, report: ScanReport) -> Iterator[McapRecord]:
    while True:
        head = stream.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            return
        opcode, length = _RECORD_HEAD.unpack(head)
        if length > report.file_size:
            return  # garbage length: a torn write
        body = stream.read(length)
        if len(body) < length:
            return
        report.valid_end = stream.tell()
        reader = _READERS.get(opcode)
        if opcode == Opcode.MESSAGE:
            record = Message.read(ReadDataStream(io.BytesIO(body)), length)
            report.messages += 1
            yield record
            continue
        if reader is None:
            continue  # indexes, statistics, data end, summary offsets: rebuilt by a writer
        try:
            record = reader(ReadDataStream(io.BytesIO(body)))
        except Exception:  # noqa: BLE001 - a damaged record is skipped, not fatal
            continue
        if isinstance(record, Chunk):
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except Exception:  # noqa: BLE001 - corrupt chunk: skip it
                report.bad_chunks += 1
                continue
            for item in inner:
                if isinstance(item, Message):
                    report.messages += 1
                yield item
            continue
        yield record
        if isinstance(record, Footer):
            report.complete = True
            return


def has_summary(path: str | Path) -> bool:
    """True when the file ends with a footer pointing at a summary (a cleanly closed file)."""
    try:
        with open(path, 'rb') as stream:
            return SeekingReader(stream).get_summary() is not None
    except Exception:  # noqa: BLE001 - any failure means: no usable summary
        return False


@dataclass
class BagInfo:
    """A bag's files and topics, from ``metadata.yaml`` (or the channels of a lone file)."""

    path: Path
    metadata: BagMetadata
    files: list[Path] = field(default_factory=list)

    @property
    def topics(self) -> dict[str, TopicEntry]:
        return {t.name: t for t in self.metadata.topics}

    @property
    def start_ns(self) -> int:
        return self.metadata.starting_time_ns

    @property
    def end_ns(self) -> int:
        return self.metadata.starting_time_ns + self.metadata.duration_ns

    @property
    def message_count(self) -> int:
        return self.metadata.message_count


def read_bag_info(path: str | Path) -> BagInfo:
    """Describe a bag directory (its ``metadata.yaml``) or a single ``.mcap`` file.

    A lone file, or a bag whose ``metadata.yaml`` has not been regenerated after a crash,
    gets its topics and counts from scanning the file(s).
    """
    path = Path(path)
    if path.is_file():
        return BagInfo(path, scan_metadata([path]), [path])
    meta = load_metadata(path)
    files = [path / rel for rel in meta.relative_file_paths]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise FileNotFoundError(f'{path}: storage files listed in {METADATA_FILE} missing: '
                                f'{missing}')
    return BagInfo(path, meta, files)


def scan_metadata(files: Iterable[Path], base: BagMetadata | None = None) -> BagMetadata:
    """Build metadata (topics, counts, times) by reading every message of ``files``.

    ``base`` supplies what the files cannot (custom_data, compression fields).
    """
    topics: dict[str, TopicEntry] = {}
    entries: list[FileEntry] = []
    first: int | None = None
    last = 0
    for path in files:
        entry = FileEntry(path.name)
        f_first: int | None = None
        f_last = 0
        for schema, channel, message in _iter_file(path, topics=None):
            topic = topics.get(channel.topic)
            if topic is None:
                topic = topics[channel.topic] = _topic_entry(
                    channel, schema.name if schema else '')
            topic.message_count += 1
            entry.message_count += 1
            t = message.log_time
            f_first = t if f_first is None else min(f_first, t)
            f_last = max(f_last, t)
        # channels without messages still describe topics
        for channel, schema_name in _channels(path):
            if channel.topic not in topics:
                topics[channel.topic] = _topic_entry(channel, schema_name)
        if f_first is not None:
            entry.starting_time_ns = f_first
            entry.duration_ns = f_last - f_first
            first = f_first if first is None else min(first, f_first)
            last = max(last, f_last)
        entries.append(entry)
    meta = BagMetadata(
        relative_file_paths=[e.path for e in entries], files=entries,
        topics=list(topics.values()), starting_time_ns=first or 0,
        duration_ns=(last - first) if first is not None else 0,
        message_count=sum(e.message_count for e in entries))
    if base is not None:
        meta.custom_data = dict(base.custom_data)
        meta.compression_format = base.compression_format
        meta.compression_mode = base.compression_mode
    return meta


def _topic_entry(channel: Channel, type_name: str) -> TopicEntry:
    return TopicEntry(name=channel.topic, type=type_name,
                      serialization_format=channel.message_encoding,
                      offered_qos_profiles=channel.metadata.get('offered_qos_profiles', ''),
                      type_description_hash=channel.metadata.get('topic_type_hash', ''))


def _channels(path: Path) -> list[tuple[Channel, str]]:
    schemas: dict[int, str] = {}
    out: list[tuple[Channel, str]] = []
    for record in iter_records_tolerant(path):
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            out.append((record, schemas.get(record.schema_id, '')))
    return out


def _iter_file(path: Path, topics: set[str] | None,
               start_ns: int | None = None, end_ns: int | None = None,
               ) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """(schema, channel, message) of one file in log-time order (file order if crashed)."""
    if has_summary(path):
        with open(path, 'rb') as stream:
            reader = SeekingReader(stream)
            yield from reader.iter_messages(topics=topics, starting_at=start_ns,
                                            ending_before=end_ns, log_time_order=True)
        return
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    for record in iter_records_tolerant(path):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                continue  # a message before its channel: cannot be attributed
            if topics is not None and channel.topic not in topics:
                continue
            if start_ns is not None and record.log_time < start_ns:
                continue
            if end_ns is not None and record.log_time >= end_ns:
                continue
            yield schemas.get(channel.schema_id), channel, record


def read_messages(path: str | Path, topics: Iterable[str] | None = None,
                  start_ns: int | None = None, end_ns: int | None = None,
                  ) -> Iterator[RawMessage]:
    """Raw messages of a bag (directory or ``.mcap``) in log-time order.

    :param topics: topic names to keep (None = all).
    :param start_ns: keep log times >= this (ns); :param end_ns: keep log times < this.
    """
    info = read_bag_info(path)
    wanted = set(topics) if topics is not None else None

    def one(file: Path) -> Iterator[RawMessage]:
        for schema, channel, message in _iter_file(file, wanted, start_ns, end_ns):
            yield RawMessage(channel.topic, schema.name if schema else '', message.log_time,
                             message.publish_time, message.data, message.sequence)

    streams = [one(f) for f in info.files]
    if len(streams) == 1:
        yield from streams[0]
    else:
        yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)
