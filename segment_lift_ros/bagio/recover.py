"""Recover a bag whose writer died: rewrite truncated MCAP files, regenerate metadata.yaml.

A SIGKILLed (or power-cut) recorder leaves its current ``.mcap`` without summary and footer,
possibly ending in half a record, and ``metadata.yaml`` with the counts of its last rewrite.
:func:`recover_bag` reads each such file front to back with the tolerant stream reader
(:func:`.reader.iter_records_tolerant`: every complete record, chunks CRC-checked), writes
every message it finds — with its schemas, channels, metadata records and attachments — into
a fresh, indexed, chunked file, and swaps it in (the original is kept beside it as
``<file>.truncated`` unless ``backup=False``). Files that were closed cleanly are left as
they are. ``metadata.yaml`` is then rebuilt from what the files really hold: topics with
types, QoS and hashes from the channels, exact message counts, per-file time spans, and the
``custom_data`` of the old ``metadata.yaml``.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.writer import Writer as McapWriter

from .metadata import METADATA_FILE, BagMetadata, load_metadata
from .reader import ScanReport, has_summary, iter_records_tolerant, scan_metadata
from .writer import COMPRESSIONS, LIBRARY

TRUNCATED_SUFFIX = '.truncated'


@dataclass
class FileRecovery:
    """What happened to one storage file."""

    path: Path
    was_complete: bool
    messages: int = 0
    truncated_bytes: int = 0
    bad_chunks: int = 0
    backup: Path | None = None


@dataclass
class RecoverReport:
    """Outcome of :func:`recover_bag`: per-file results and the regenerated metadata."""

    bag: Path
    files: list[FileRecovery] = field(default_factory=list)
    metadata: BagMetadata | None = None

    @property
    def message_count(self) -> int:
        return self.metadata.message_count if self.metadata else 0

    def summary(self) -> str:
        lines = [f'{self.bag}: {self.message_count} messages in {len(self.files)} file(s)']
        for item in self.files:
            state = 'complete, kept' if item.was_complete else (
                f'rewritten: {item.messages} messages kept, {item.truncated_bytes} bytes of '
                f'incomplete data dropped, {item.bad_chunks} corrupt chunks skipped')
            lines.append(f'  {item.path.name}: {state}')
        if self.metadata is not None:
            for topic in self.metadata.topics:
                lines.append(f'  {topic.name} [{topic.type}]: {topic.message_count}')
        return '\n'.join(lines)


def rewrite_mcap(src: Path, dst: Path, compression: str = 'zstd',
                 chunk_size: int = 1 << 20) -> ScanReport:
    """Copy every complete record of ``src`` into a new, properly closed MCAP file ``dst``."""
    report = ScanReport()
    with open(dst, 'xb') as out:
        writer = McapWriter(out, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
        started = False
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for record in iter_records_tolerant(src, report):
            if isinstance(record, Header):
                if not started:
                    writer.start(profile=record.profile, library=record.library or LIBRARY)
                    started = True
                continue
            if not started:
                writer.start(profile='ros2', library=LIBRARY)
                started = True
            if isinstance(record, Schema):
                if record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                if record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding,
                        schema_ids.get(record.schema_id, 0), dict(record.metadata))
            elif isinstance(record, Message):
                channel = channel_ids.get(record.channel_id)
                if channel is not None:
                    writer.add_message(channel, record.log_time, record.data,
                                       record.publish_time, record.sequence)
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name,
                                      record.media_type, record.data)
        if not started:
            writer.start(profile='ros2', library=LIBRARY)
        writer.finish()
    return report


def _index(path: Path) -> tuple[int, str]:
    match = re.search(r'_(\d+)\.mcap$', path.name)
    return (int(match.group(1)) if match else 1 << 30, path.name)


def _storage_files(bag: Path, meta: BagMetadata | None) -> list[Path]:
    listed = [bag / rel for rel in meta.relative_file_paths] if meta else []
    found = sorted(bag.glob('*.mcap'), key=_index)
    files = [f for f in listed if f.is_file()]
    files += [f for f in found if f not in files]
    return sorted(files, key=_index)


def recover_bag(bag: str | Path, *, backup: bool = True, compression: str = 'zstd',
                ) -> RecoverReport:
    """Make a bag written by a killed writer whole again; see the module docstring.

    ``bag`` is a bag directory or a single ``.mcap`` file (then only that file is rewritten).
    Raises FileNotFoundError when there is nothing to recover.
    """
    bag = Path(bag)
    if compression not in COMPRESSIONS:
        raise ValueError(f'compression must be one of {sorted(COMPRESSIONS)}')
    if bag.is_file():
        item = _recover_file(bag, backup, compression)
        return RecoverReport(bag, [item], scan_metadata([bag]))
    if not bag.is_dir():
        raise FileNotFoundError(f'no bag at {bag}')
    try:
        old = load_metadata(bag)
    except (FileNotFoundError, ValueError):
        old = None
    files = _storage_files(bag, old)
    if not files:
        raise FileNotFoundError(f'{bag}: no .mcap storage files to recover')
    report = RecoverReport(bag)
    for path in files:
        report.files.append(_recover_file(path, backup, compression))
    meta = scan_metadata(files, base=old)
    if old is not None:
        known = {t.name: t for t in old.topics}
        for topic in meta.topics:  # keep QoS/hash from the old metadata where channels lack it
            previous = known.get(topic.name)
            if previous is not None:
                topic.offered_qos_profiles = topic.offered_qos_profiles or \
                    previous.offered_qos_profiles
                topic.type_description_hash = topic.type_description_hash or \
                    previous.type_description_hash
                topic.type = topic.type or previous.type
    meta.write(bag)
    report.metadata = meta
    return report


def _recover_file(path: Path, backup: bool, compression: str) -> FileRecovery:
    if has_summary(path):
        return FileRecovery(path, was_complete=True)
    tmp = path.with_name(path.name + '.recovering')
    if tmp.exists():
        tmp.unlink()
    scan = rewrite_mcap(path, tmp, compression=compression)
    item = FileRecovery(path, was_complete=False, messages=scan.messages,
                        truncated_bytes=scan.truncated_bytes, bad_chunks=scan.bad_chunks)
    if backup:
        item.backup = path.with_name(path.name + TRUNCATED_SUFFIX)
        os.replace(path, item.backup)
    os.replace(tmp, path)
    return item


__all__ = ['FileRecovery', 'METADATA_FILE', 'RecoverReport', 'recover_bag', 'rewrite_mcap']
