"""Message definitions (``ros2msg`` schema text) and type hashes for bag topics.

The MCAP ``ros2`` profile wants the *full* definition of a type: its own ``.msg`` text, then
every type it depends on, each introduced by a line of 80 ``=`` and ``MSG: pkg/Name`` — the
layout rosbag2 writes and ``mcap_ros2``/``rosbags`` parse. rosbags' ROS 2 Jazzy typestore
generates exactly that (``generate_msgdef``) and the ``RIHS01_…`` type description hash
(``hash_rihs01``) that rosbag2 stores as ``type_description_hash``.

A type the store does not know (a custom interface) is looked up as a ``.msg`` file in the
installed packages' ``share/<pkg>/msg/`` directories (the ament index), registered together
with its dependencies, then generated the same way. A type found nowhere raises
:class:`UnknownTypeError` with the reason.
"""
from __future__ import annotations

import functools
import importlib
import os
import struct
import sys
import threading
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

HEADER_TYPE = 'std_msgs/msg/Header'
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
_lock = threading.Lock()


class UnknownTypeError(LookupError):
    """No message definition can be found for a type; the text says which and where looked."""


def normalize_type(type_name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name`` (the form rosbag2 stores)."""
    parts = type_name.strip().split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and all(parts):
        return type_name.strip()
    raise UnknownTypeError(f'not a ROS 2 message type name: {type_name!r}')


@functools.lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The shared ROS 2 Jazzy typestore (extended on demand with installed custom types)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _share_dirs() -> list[Path]:
    """Candidate ``share`` directories: the ament prefixes, then this interpreter's prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes += [sys.prefix]
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share.is_dir() and share not in seen:
            seen.append(share)
    return seen


def _find_msg_file(type_name: str) -> Path | None:
    pkg, _, name = type_name.split('/')
    for share in _share_dirs():
        candidate = share / pkg / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    return None


def _register_from_share(store: Typestore, type_name: str, depth: int = 0) -> None:
    """Register ``type_name`` and (recursively) its unknown dependencies from ``.msg`` files."""
    if type_name in store.types:
        return
    if depth > 32:
        raise UnknownTypeError(f'dependency chain too deep at {type_name}')
    path = _find_msg_file(type_name)
    if path is None:
        raise UnknownTypeError(
            f'no message definition for {type_name}: not in the rosbags ros2_jazzy store and '
            f'no {type_name.split("/")[0]}/msg/{type_name.split("/")[2]}.msg under '
            f'{[str(s) for s in _share_dirs()]}')
    types = get_types_from_msg(path.read_text(encoding='utf8'), type_name)
    for _, fields in types.values():
        for _, field in fields:
            for dep in _referenced_types(field):
                if dep not in store.types and dep not in types:
                    _register_from_share(store, dep, depth + 1)
    store.register(types)


def _referenced_types(field: tuple) -> list[str]:
    """Complex type names referenced by a rosbags field definition (NAME, arrays of NAME)."""
    kind, detail = field
    if kind.name == 'NAME':
        return [detail]
    if kind.name in ('ARRAY', 'SEQUENCE'):
        return _referenced_types(detail[0])
    return []


def _ensure(type_name: str) -> str:
    name = normalize_type(type_name)
    store = typestore()
    if name not in store.types:
        with _lock:
            _register_from_share(store, name)
    return name


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` definition of ``type_name`` with its dependencies concatenated."""
    name = _ensure(type_name)
    text, _ = typestore().generate_msgdef(name, ros_version=2)
    return text


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """``RIHS01_<sha256 hex>`` type description hash, or '' when it cannot be computed."""
    try:
        name = _ensure(type_name)
        return typestore().hash_rihs01(name)
    except Exception:  # noqa: BLE001 - a hash is optional metadata
        return ''


@functools.lru_cache(maxsize=None)
def starts_with_header(type_name: str) -> bool:
    """True when the type's first field is a ``std_msgs/Header`` (its stamp leads the CDR)."""
    try:
        name = _ensure(type_name)
    except UnknownTypeError:
        return False
    _, fields = typestore().fielddefs[name]
    if not fields:
        return False
    return _referenced_types(fields[0][1]) == [HEADER_TYPE] and fields[0][1][0].name == 'NAME'


def header_stamp_ns(data: bytes | memoryview) -> int | None:
    """Header stamp (ns) of a CDR message whose first field is a ``std_msgs/Header``.

    CDR layout: 4-byte encapsulation (``00 01`` little endian, ``00 00`` big endian), then
    ``int32 sec``, ``uint32 nanosec``. Returns None for a too-short buffer or a negative time.
    """
    if len(data) < 12:
        return None
    sec, nanosec = (_STAMP_LE if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    total = sec * 1_000_000_000 + nanosec
    return total if total >= 0 else None


def message_class(type_name: str) -> type:
    """The generated Python class of ``pkg/msg/Name`` (import of the installed interface).

    Raises UnknownTypeError when the interface package is not installed.
    """
    pkg, kind, name = normalize_type(type_name).split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except (ImportError, AttributeError) as exc:
        raise UnknownTypeError(f'no Python class for {type_name}: {exc}') from exc
