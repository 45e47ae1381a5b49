"""Bag input/output for retarget_ros, with rosbags only (no rclpy, no rosbag2).

Bags are rosbag2 directories (``metadata.yaml`` plus one storage file, MCAP by default as in
Jazzy, or SQLite3) and can also be read from a bare ``.mcap`` / ``.db3`` file. Payloads are
CDR bytes exactly as they travel on the wire, so a recorder can write what a raw rclpy
subscription delivers and a player can hand the bytes back to ``Publisher.publish(bytes)``.

API
---
``typestore()``
    The Jazzy typestore plus every ``retarget_msgs/msg/*`` type, registered from the installed
    ``.msg`` definitions (venv ``share/retarget_msgs/msg``, else the repo's ``msg_defs/msg``).
``BagWriter(path, storage='mcap', metadata=None)``
    Context manager. ``add_topic(topic, msgtype, qos_profiles=None)``, ``write(topic,
    timestamp_ns, cdr_bytes)``, ``set_metadata(key=value, ...)`` (source file, terms, subject,
    ...; stored in the bag's ``custom_data``), ``counts`` (messages per topic). The bag is closed,
    hence readable, even when the ``with`` block ends with an exception or Ctrl-C.
    ``write`` is thread-safe.
``read_bag(path, topics=None, start_ns=None)``
    Iterator of ``(topic, msgtype, timestamp_ns, raw_bytes)`` in timestamp order. The bag is
    checked when ``read_bag`` is called (errors raise there, not at the first ``next``).
``deserialize(raw, msgtype)``
    rosbags object from CDR (no rclpy); with rclpy use ``rclpy.serialization``.
``bag_summary(path, scan=True)``
    Dict: path, files, size_bytes, storage, start_ns, end_ns, duration_s, message_count,
    topics {name: {type, count, frequency_hz, qos}}, metadata {key: value}.
``bag_topics(path)``
    ``{topic: {'type': ..., 'count': ..., 'qos': [ {reliability, durability, history, depth} ]}}``
    without scanning the messages (what a player needs to create its publishers).

Every problem with the input raises :class:`retarget_ros.errors.InputError` naming the bag:
missing path, not a bag, empty bag, corrupt or truncated storage file, unknown message type.
"""

from __future__ import annotations

import functools
import math
import os
import re
import sys
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import yaml

from retarget_ros.errors import InputError

CUSTOM_PACKAGE = "retarget_msgs"
METADATA_TOPIC = "/bag_metadata"
STORAGES = ("mcap", "sqlite3")

_REPO_ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------------------------
# Type store
# --------------------------------------------------------------------------------------------

def custom_msg_dir() -> Path:
    """The directory holding the retarget_msgs ``.msg`` files (installed first, then repo)."""
    candidates = [Path(sys.prefix) / "share" / CUSTOM_PACKAGE / "msg"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / CUSTOM_PACKAGE / "msg")
    candidates.append(_REPO_ROOT / "msg_defs" / "msg")
    for cand in candidates:
        if cand.is_dir() and any(cand.glob("*.msg")):
            return cand
    raise InputError(
        "retarget_msgs message definitions not found (looked in "
        + ", ".join(str(c) for c in candidates) + ")",
    )


_FIELD_RE = re.compile(r"^\s*([A-Za-z_][\w/]*)")


def _msg_dependencies(text: str, names: set[str]) -> set[str]:
    """Names of other retarget_msgs types used as field types in a .msg text."""
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD_RE.match(line)
        if not m:
            continue
        typ = m.group(1)
        if "/" in typ:
            pkg, _, name = typ.rpartition("/")
            if pkg.split("/")[0] != CUSTOM_PACKAGE:
                continue
            typ = name
        if typ in names:
            deps.add(typ)
    return deps


def custom_msg_definitions(msg_dir: Path | None = None) -> list[tuple[str, str]]:
    """``[(typename, msg_text)]`` for every retarget_msgs message, dependencies first."""
    msg_dir = msg_dir or custom_msg_dir()
    texts = {p.stem: p.read_text() for p in sorted(msg_dir.glob("*.msg"))}
    names = set(texts)
    deps = {name: _msg_dependencies(text, names) - {name} for name, text in texts.items()}
    ordered: list[str] = []
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in ordered:
            return
        if name in visiting:
            raise InputError(f"circular message dependency involving {name}", source=str(msg_dir))
        visiting.add(name)
        for dep in sorted(deps[name]):
            visit(dep)
        visiting.discard(name)
        ordered.append(name)

    for name in sorted(texts):
        visit(name)
    return [(f"{CUSTOM_PACKAGE}/msg/{name}", texts[name]) for name in ordered]


@functools.lru_cache(maxsize=1)
def typestore():
    """Jazzy typestore with the retarget_msgs types registered (shared, cached: don't mutate)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for typename, text in custom_msg_definitions():
        try:
            store.register(get_types_from_msg(text, typename))
        except Exception as exc:  # rosbags TypesysError and parser errors
            raise InputError(f"cannot register {typename}: {exc}", source=str(custom_msg_dir())) from None
    return store


def known_type(msgtype: str) -> bool:
    return msgtype in typestore().fielddefs


# --------------------------------------------------------------------------------------------
# QoS conversion (rosbags Qos <-> plain dicts / rclpy profiles, without importing rclpy)
# --------------------------------------------------------------------------------------------

def _enum_name(value: Any) -> str:
    name = getattr(value, "name", str(value))
    return str(name).upper()


def qos_to_dict(qos: Any) -> dict:
    """A rosbags ``Qos`` or an rclpy ``QoSProfile`` as a plain dict."""
    return {
        "reliability": _enum_name(qos.reliability),
        "durability": _enum_name(qos.durability),
        "history": _enum_name(qos.history),
        "depth": int(qos.depth),
    }


def _to_rosbags_qos(qos: Any):
    """Convert a rosbags Qos, an rclpy QoSProfile or a dict to a rosbags Qos."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    if isinstance(qos, Qos):
        return qos
    get = qos.get if isinstance(qos, dict) else (lambda k, d=None: getattr(qos, k, d))

    def enum(cls, key, default):
        value = get(key, None)
        if value is None:
            return default
        name = _enum_name(value)
        return cls[name] if name in cls.__members__ else cls.UNKNOWN

    def qtime(key):
        value = get(key, None)
        if value is None:
            return QosTime(0, 0)
        if hasattr(value, "nanoseconds"):
            ns = int(value.nanoseconds)
        elif isinstance(value, (int, float)):
            ns = int(value)
        else:
            return QosTime(0, 0)
        if ns >= 2**63 - 1 or ns < 0:  # rclpy "infinite"
            return QosTime(0x7FFFFFFF, 0xFFFFFFFF)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=enum(QosHistory, "history", QosHistory.KEEP_LAST),
        depth=int(get("depth", 0) or 0),
        reliability=enum(QosReliability, "reliability", QosReliability.RELIABLE),
        durability=enum(QosDurability, "durability", QosDurability.VOLATILE),
        deadline=qtime("deadline"),
        lifespan=qtime("lifespan"),
        liveliness=enum(QosLiveliness, "liveliness", QosLiveliness.AUTOMATIC),
        liveliness_lease_duration=qtime("liveliness_lease_duration"),
        avoid_ros_namespace_conventions=bool(get("avoid_ros_namespace_conventions", False)),
    )


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

class BagWriter:
    """Write a rosbag2 bag (MCAP or SQLite3) from CDR bytes.

    >>> with BagWriter('out_bag', metadata={'source_file': 'walk.c3d'}) as bag:
    ...     bag.add_topic('/mocap/frames', 'retarget_msgs/msg/MocapFrame')
    ...     bag.write('/mocap/frames', stamp_ns, cdr_bytes)

    ``path`` must not exist yet (it becomes the bag directory). Metadata values that are not
    strings are stored as YAML text. The bag is closed (and readable) however the block ends.
    """

    def __init__(self, path: str | os.PathLike, storage: str = "mcap",
                 metadata: dict | None = None, store=None):
        if storage not in STORAGES:
            raise InputError(f"unknown storage {storage!r} (use one of {', '.join(STORAGES)})",
                             source=str(path))
        self.path = Path(path)
        self.storage = storage
        self._store = store
        self._metadata: dict[str, str] = {}
        self._writer = None
        self._connections: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self._closed = False
        self._uses_custom_data = True
        if metadata:
            self.set_metadata(**metadata)

    # context manager -------------------------------------------------------------------
    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close()
        return False

    def open(self) -> BagWriter:
        from rosbags.rosbag2 import StoragePlugin, Writer

        if self.path.exists():
            raise InputError("output bag already exists, not overwriting", source=str(self.path))
        if self._store is None:
            self._store = typestore()
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            writer = Writer(self.path, version=9, storage_plugin=plugin)
            writer.open()
        except Exception as exc:
            raise InputError(f"cannot create bag: {exc}", source=str(self.path)) from None
        self._writer = writer
        self._uses_custom_data = hasattr(writer, "set_custom_data")
        return self

    @property
    def is_open(self) -> bool:
        return self._writer is not None and not self._closed

    # metadata ----------------------------------------------------------------------------
    def set_metadata(self, **items: Any) -> None:
        """Bag-level key/values (e.g. source_file, terms, subject); may be called until close."""
        for key, value in items.items():
            if value is None:
                continue
            if not isinstance(value, str):
                value = yaml.safe_dump(value, default_flow_style=True, width=10**9).strip()
                value = value.removesuffix("\n...")
            self._metadata[str(key)] = value

    @property
    def metadata(self) -> dict[str, str]:
        return dict(self._metadata)

    # topics and messages -----------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, qos_profiles: Iterable | None = None):
        """Declare a topic. Idempotent for the same type; another type on a topic is an error.

        ``msgtype`` is 'pkg/msg/Name' ('pkg/Name' accepted). ``qos_profiles``: the offered QoS
        of the publishers (rosbags ``Qos``, rclpy ``QoSProfile`` or dicts), stored in the bag so
        a player can restore reliability and durability.
        """
        msgtype = normalize_type(msgtype)
        with self._lock:
            if not self.is_open:
                raise InputError("bag is not open", source=str(self.path))
            if topic in self._connections:
                if self._types[topic] != msgtype:
                    raise InputError(f"topic {topic} already has type {self._types[topic]}, "
                                     f"not {msgtype}", source=str(self.path))
                return self._connections[topic]
            if msgtype not in self._store.fielddefs:
                raise InputError(f"unknown message type {msgtype!r} for topic {topic}",
                                 source=str(self.path))
            qos = [_to_rosbags_qos(q) for q in (qos_profiles or [])]
            try:
                conn = self._writer.add_connection(topic, msgtype, typestore=self._store,
                                                   offered_qos_profiles=qos)
            except Exception as exc:
                raise InputError(f"cannot add topic {topic} ({msgtype}): {exc}",
                                 source=str(self.path)) from None
            self._connections[topic] = conn
            self._types[topic] = msgtype
            self._counts[topic] = 0
            return conn

    def write(self, topic: str, timestamp_ns: int, cdr_bytes: bytes | memoryview) -> None:
        """Append one CDR-serialised message (as delivered by a raw subscription)."""
        with self._lock:
            if not self.is_open:
                raise InputError("bag is not open (already closed?)", source=str(self.path))
            conn = self._connections.get(topic)
            if conn is None:
                raise InputError(f"topic {topic} was not added to the bag", source=str(self.path))
            self._writer.write(conn, int(timestamp_ns), bytes(cdr_bytes))
            self._counts[topic] += 1

    @property
    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    @property
    def topics(self) -> dict[str, str]:
        return dict(self._types)

    def close(self) -> None:
        """Write the index and metadata.yaml. Safe to call twice."""
        with self._lock:
            if self._writer is None or self._closed:
                return
            self._closed = True
            writer = self._writer
            if self._metadata:
                if self._uses_custom_data:
                    for key, value in self._metadata.items():
                        writer.set_custom_data(key, value)
                else:  # older rosbags: a latched-style String topic with the YAML
                    self._write_metadata_topic(writer)
            try:
                writer.close()
            except Exception as exc:
                raise InputError(f"cannot close bag: {exc}", source=str(self.path)) from None

    def _write_metadata_topic(self, writer) -> None:
        msgtype = "std_msgs/msg/String"
        conn = writer.add_connection(METADATA_TOPIC, msgtype, typestore=self._store)
        cls = self._store.types[msgtype]
        text = yaml.safe_dump(self._metadata, sort_keys=True)
        data = self._store.serialize_cdr(cls(data=text), msgtype)
        stamp = writer.min_timestamp if writer.min_timestamp < 2**63 - 1 else 0
        writer.write(conn, stamp, data)


def normalize_type(msgtype: str) -> str:
    """'pkg/Name' -> 'pkg/msg/Name'; 'pkg/msg/Name' unchanged."""
    parts = msgtype.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return msgtype.strip()


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------

def _check_bag_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError("bag not found (no such file or directory)", source=str(p))
    if p.is_dir():
        if not (p / "metadata.yaml").is_file():
            storage = sorted(x.name for x in p.iterdir() if x.suffix in (".mcap", ".db3"))
            hint = (f"; it holds {', '.join(storage)}: pass that file instead" if storage else "")
            raise InputError("not a bag: directory has no metadata.yaml" + hint, source=str(p))
    elif p.suffix not in (".mcap", ".db3"):
        raise InputError("not a bag: expected a bag directory, an .mcap or a .db3 file",
                         source=str(p))
    elif p.stat().st_size == 0:
        raise InputError("not a bag: file is empty", source=str(p))
    return p


def _storage_file(p: Path) -> Path:
    if p.is_file():
        return p
    files = sorted(x for x in p.iterdir() if x.suffix in (".mcap", ".db3"))
    return files[0] if files else p


def _reader_error(p: Path, exc: BaseException, what: str = "cannot read bag") -> InputError:
    detail = (str(exc) or type(exc).__name__).strip()
    first_line = detail.splitlines()[0] if detail else detail
    low = detail.lower()
    src = p
    if "files are missing" in low:
        problem = f"storage file missing ({detail})"
    elif "metadata" in low and ("yaml" in low or "key" in low):
        problem = f"bad metadata.yaml ({first_line})"
    elif "end magic" in low or "footer" in low or "summary" in low:
        problem = (f"truncated MCAP file ({detail}); a bag whose recorder was killed before "
                   "closing it looks like this")
    elif "magic" in low or "seems to be empty" in low or "profile is not" in low:
        problem = f"corrupt MCAP file, not a ROS 2 MCAP ({detail})"
    elif "database" in low or "sqlite" in low or "malformed" in low:
        problem = f"corrupt or truncated SQLite3 file ({detail})"
    elif "hash mismatch" in low:
        problem = f"message definition in the bag differs from this build ({detail})"
    else:
        problem = f"{what}: {type(exc).__name__}: {first_line}"
    if p.is_dir() and "metadata" not in low and "missing" not in low:
        src = _storage_file(p)  # the problem is inside the storage file: name it
    return InputError(problem, source=str(src))


def _open_reader(p: Path):
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([p], default_typestore=typestore())
        reader.open()
    except InputError:
        raise
    except Exception as exc:
        raise _reader_error(p, exc) from None
    return reader


def _select_connections(reader, p: Path, topics: Iterable[str] | None):
    conns = list(reader.connections)
    if topics:
        wanted = list(topics)
        have = {c.topic for c in conns}
        missing = [t for t in wanted if t not in have]
        if missing:
            raise InputError(f"topic(s) not in bag: {', '.join(missing)} "
                             f"(bag has: {', '.join(sorted(have)) or 'none'})", source=str(p))
        conns = [c for c in conns if c.topic in wanted]
    return conns


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None,
             start_ns: int | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, timestamp_ns, raw_cdr_bytes)`` in timestamp order.

    ``topics`` restricts to those topics (each must exist). ``start_ns`` skips earlier
    messages. Raises InputError for a missing path, a non-bag, an empty bag, a corrupt or
    truncated storage file and a message type whose definition is unknown.
    """
    p = _check_bag_path(path)
    topics = list(topics) if topics else None
    reader = _open_reader(p)  # validate now, so errors surface before the first message
    try:
        _validate(reader, p, topics)
    finally:
        reader.close()
    return _iter_bag(p, topics, start_ns)


def _validate(reader, p: Path, topics: list[str] | None):
    if reader.message_count == 0 and not _has_messages(reader):
        raise InputError("empty bag (no messages)", source=str(p))
    conns = _select_connections(reader, p, topics)
    store = reader.typestore
    for conn in conns:
        if conn.msgtype not in store.fielddefs and conn.msgtype not in typestore().fielddefs:
            raise InputError(f"unknown message type {conn.msgtype!r} on {conn.topic} "
                             "(no definition in the bag or in this build)", source=str(p))
    return conns


def _iter_bag(p: Path, topics: list[str] | None, start_ns: int | None):
    reader = _open_reader(p)
    try:
        conns = _validate(reader, p, topics)
        try:
            for conn, stamp, raw in reader.messages(connections=conns, start=start_ns):
                yield conn.topic, conn.msgtype, stamp, bytes(raw)
        except InputError:
            raise
        except Exception as exc:
            raise _reader_error(p, exc, "error while reading messages") from None
    finally:
        try:
            reader.close()
        except Exception:
            pass


def _has_messages(reader) -> bool:
    try:
        for _ in reader.messages():
            return True
    except Exception:
        return False
    return False


def deserialize(raw: bytes, msgtype: str):
    """rosbags object from CDR bytes (pure Python; for rclpy use rclpy.serialization)."""
    return typestore().deserialize_cdr(raw, msgtype)


def _read_custom_metadata(p: Path) -> dict:
    meta_file = p / "metadata.yaml" if p.is_dir() else p.parent / "metadata.yaml"
    if not meta_file.is_file():
        return {}
    try:
        data = yaml.safe_load(meta_file.read_text()) or {}
        info = data.get("rosbag2_bagfile_information", {})
        if p.is_file():
            names = [Path(x).name for x in info.get("relative_file_paths", [])]
            if p.name not in names:
                return {}
        return dict(info.get("custom_data") or {})
    except Exception:
        return {}


def _storage_id(p: Path) -> str:
    if p.is_file():
        return "mcap" if p.suffix == ".mcap" else "sqlite3"
    try:
        data = yaml.safe_load((p / "metadata.yaml").read_text())
        return data["rosbag2_bagfile_information"]["storage_identifier"]
    except Exception:
        return "unknown"


def bag_topics(path: str | os.PathLike) -> dict[str, dict]:
    """Per topic type, count and offered QoS (list of dicts), from the bag's index only."""
    p = _check_bag_path(path)
    reader = _open_reader(p)
    try:
        out: dict[str, dict] = {}
        for conn in reader.connections:
            entry = out.setdefault(conn.topic, {"type": conn.msgtype, "count": 0, "qos": []})
            entry["count"] += conn.msgcount
            for q in getattr(conn.ext, "offered_qos_profiles", []) or []:
                entry["qos"].append(qos_to_dict(q))
        return out
    finally:
        reader.close()


def bag_summary(path: str | os.PathLike, scan: bool = True) -> dict:
    """Summary of a bag (see module docstring). ``scan`` reads all timestamps for per-topic
    frequencies and exact start/end; without it only the index is used."""
    p = _check_bag_path(path)
    reader = _open_reader(p)
    try:
        topics: dict[str, dict] = {}
        for conn in reader.connections:
            entry = topics.setdefault(conn.topic, {"type": conn.msgtype, "count": 0,
                                                   "frequency_hz": None, "qos": []})
            entry["count"] += conn.msgcount
            for q in getattr(conn.ext, "offered_qos_profiles", []) or []:
                entry["qos"].append(qos_to_dict(q))
        metadata = _read_custom_metadata(p)
        start = end = None
        total = 0
        if scan:
            first: dict[str, int] = {}
            last: dict[str, int] = {}
            counts: dict[str, int] = {}
            try:
                for conn, stamp, raw in reader.messages():
                    t = conn.topic
                    counts[t] = counts.get(t, 0) + 1
                    first.setdefault(t, stamp)
                    last[t] = stamp
                    if t == METADATA_TOPIC and not metadata:
                        metadata = _metadata_from_topic(reader, raw, conn.msgtype)
            except Exception as exc:
                raise _reader_error(p, exc, "error while reading messages") from None
            for t, entry in topics.items():
                entry["count"] = counts.get(t, 0)
                n = entry["count"]
                if n >= 2 and last[t] > first[t]:
                    entry["frequency_hz"] = (n - 1) / ((last[t] - first[t]) * 1e-9)
            total = sum(counts.values())
            if total:
                start, end = min(first.values()), max(last.values())
        else:
            total = reader.message_count
            if total:
                start, end = reader.start_time, reader.end_time - 1
        if total == 0:
            raise InputError("empty bag (no messages)", source=str(p))
        files = [str(p)] if p.is_file() else sorted(
            str(x) for x in p.iterdir() if x.suffix in (".mcap", ".db3"))
        size = sum(Path(f).stat().st_size for f in files)
        duration = (end - start) * 1e-9
        return {
            "path": str(p),
            "files": files,
            "size_bytes": size,
            "storage": _storage_id(p),
            "start_ns": start,
            "end_ns": end,
            "duration_s": duration,
            "message_count": total,
            "topics": dict(sorted(topics.items())),
            "metadata": metadata,
        }
    finally:
        try:
            reader.close()
        except Exception:
            pass


def _metadata_from_topic(reader, raw: bytes, msgtype: str) -> dict:
    try:
        text = reader.deserialize(raw, msgtype).data
        data = yaml.safe_load(text)
        return dict(data) if isinstance(data, dict) else {}
    except Exception:
        return {}


def format_duration(seconds: float) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "?"
    return f"{seconds:.3f}s"
