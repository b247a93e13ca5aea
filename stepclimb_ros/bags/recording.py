"""rosbag2 bags written with the ``rosbags`` library, durable to within a second.

:class:`BagWriter` writes what a subscriber received, CDR bytes as they came (no re-encoding),
stamped with the receive time, one connection per topic with the publishers' offered QoS in the
metadata, in either of rosbag2's storages: ``mcap`` (the default; Foxglove and ``ros2 bag`` open
it) or ``sqlite3``.

A recorder may be killed (SIGKILL, a crash, power). rosbags writes an MCAP file's chunk index,
summary and footer and the bag's ``metadata.yaml`` only when it closes, so :meth:`checkpoint`,
called once a second, closes the pending MCAP chunk and flushes it to the disk (or commits the
SQLite transaction): a killed recorder loses at most the last second. Such a bag has no footer and
no ``metadata.yaml``; an MCAP stream reader already reads it, and :func:`reindex` (``stepclimb-record
--reindex DIR``, as ``ros2 bag reindex``) rewrites it as a closed bag any reader opens.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore

from stepclimb_ros.core.errors import StepclimbError

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence
    from types import TracebackType

    from rosbags.interfaces import Connection, Qos
    from rosbags.typesys.store import Typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
SUFFIXES = {"mcap": ".mcap", "sqlite3": ".db3"}
CHECKPOINT_PERIOD = 1.0
"""s between checkpoints: what a killed recorder may lose."""


class BagError(StepclimbError):
    """A bag that cannot be written, read or recovered; the message names the path and why."""


_TYPESTORE: Typestore | None = None


def typestore() -> Typestore:
    """The ROS 2 Jazzy message definitions (rosbags ships them): every type the package uses."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


class BagWriter:
    """One bag directory, written with rosbags. A context manager."""

    def __init__(self, path: str | Path, storage: str = "mcap") -> None:
        if storage not in STORAGES:
            raise BagError(f"storage {storage!r} is not one of {sorted(STORAGES)}")
        self.path = Path(path)
        self.storage = storage
        if self.path.exists():
            raise BagError(f"{self.path} exists already; a bag is written into a new directory")
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        self._writer.open()
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._closed = False

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        """A connection for ``topic`` of ``msgtype`` (``sensor_msgs/msg/JointState``) whose
        publishers offered ``qos``."""
        if topic in self._connections:
            return
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=typestore(), offered_qos_profiles=list(qos)
            )
        except KeyError as exc:
            raise BagError(f"{topic}: no message definition for {msgtype!r} in the ROS 2 Jazzy type store") from exc
        self.counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """One message as received: its CDR bytes and the receive time (ns)."""
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.counts[topic] += 1

    def serialize_and_write(self, topic: str, stamp_ns: int, message: Any) -> None:
        """A rosbags message object (what the experiment runner records), serialised to CDR."""
        self.write(topic, stamp_ns, typestore().serialize_cdr(message, self._connections[topic].msgtype))

    def describe(self) -> str:
        """What the bag holds: messages per topic, one line."""
        return (
            ", ".join(f"{topic} {count}" for topic, count in sorted(self.counts.items())) or "no topic had a publisher"
        )

    def checkpoint(self) -> None:
        """Everything written so far on the disk (module docstring)."""
        storage: Any = self._writer.storage
        if self.storage == "mcap":
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
        else:
            storage.conn.commit()

    def shutdown(self) -> None:
        """Write the index, the summary and metadata.yaml; idempotent."""
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.shutdown()


@dataclass(frozen=True)
class Reindexed:
    path: Path
    messages: dict[str, int]
    """Messages recovered per topic."""
    note: str
    """What the recovery found at the end of the storage file."""


def _storage_file(path: Path) -> tuple[str, Path]:
    for storage, suffix in SUFFIXES.items():
        files = sorted(path.glob(f"*{suffix}"))
        if files:
            return storage, files[0]
    raise BagError(f"{path}: no .mcap or .db3 storage file in it")


def _mcap_records(file: Path) -> Iterator[tuple[str, Any]]:
    """Schemas, channels and messages of an MCAP file read as a stream, up to its first
    incomplete record; a last ("end", why) pair says where and why it stopped."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    with file.open("rb") as stream:
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                if isinstance(record, (Schema, Channel, Message)):
                    yield type(record).__name__.lower(), record
        except (McapError, EOFError, ValueError, OSError) as exc:
            yield "end", f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            return
    yield "end", "the end of the file"


MCAP_MAGIC = b"\x89MCAP0\r\n"
"""The bytes an MCAP file starts and, once closed, ends with (the MCAP specification's magic)."""


def mcap_ends(file: Path) -> tuple[bool, bool]:
    """Whether an MCAP file starts with the magic, and whether it ends with it (closed whole)."""
    size = file.stat().st_size
    with file.open("rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
        if size < 2 * len(MCAP_MAGIC):
            return head == MCAP_MAGIC, False
        stream.seek(size - len(MCAP_MAGIC))
        return head == MCAP_MAGIC, stream.read() == MCAP_MAGIC


def reindex(path: str | Path) -> Reindexed:
    """Rewrite the bag at ``path``, whose recorder did not close it, as a closed bag with every
    message its storage file still holds; the original storage file is kept beside it as
    ``*.unclosed``. A closed bag whose MCAP file was cut short (a copy that stopped, a full disk)
    is recovered the same way, its old metadata.yaml kept as ``metadata.yaml.damaged``. A bag that
    was closed and is whole, or a file that is not MCAP at all: :class:`BagError`."""
    path = Path(path)
    if not path.is_dir():
        raise BagError(f"{path} is not a bag directory")
    storage, file = _storage_file(path)
    whole = False
    if storage == "mcap":
        starts, whole = mcap_ends(file)
        if not starts:
            raise BagError(f"{file} is not an MCAP file (it does not start with the MCAP magic): nothing to recover")
    metadata = path / "metadata.yaml"
    if metadata.exists():
        if storage != "mcap" or whole:
            raise BagError(f"{path} has its metadata.yaml: it was closed, there is nothing to recover")
        metadata.rename(path / "metadata.yaml.damaged")
    # Built under a directory of the same name (rosbags names the storage file after it), then moved in.
    scratch = path.parent / f".{path.name}.reindexing"
    if scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir()
    rebuilt = scratch / path.name
    counts: dict[str, int] = {}
    with BagWriter(rebuilt, storage) as writer:
        if storage == "mcap":
            schemas: dict[int, str] = {}
            channels: dict[int, str] = {}
            note = ""
            for kind, record in _mcap_records(file):
                if kind == "schema":
                    schemas[record.id] = record.name
                elif kind == "channel":
                    qos = parse_qos(record.metadata.get("offered_qos_profiles", "[]") or "[]")
                    writer.add_topic(record.topic, schemas[record.schema_id], qos)
                    channels[record.id] = record.topic
                elif kind == "message":
                    writer.write(channels[record.channel_id], record.log_time, record.data)
                else:
                    note = record
        else:
            with sqlite3.connect(f"file:{file}?mode=ro", uri=True) as db:
                topics = {}
                for topic_id, name, msgtype, qos_text in db.execute(
                    "SELECT id, name, type, offered_qos_profiles FROM topics"
                ):
                    writer.add_topic(name, msgtype, parse_qos(qos_text or "[]"))
                    topics[topic_id] = name
                for topic_id, stamp, data in db.execute(
                    "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp"
                ):
                    writer.write(topics[topic_id], stamp, data)
            note = "the last committed transaction"
        counts = dict(writer.counts)
    file.rename(file.with_name(file.name + ".unclosed"))
    for item in rebuilt.iterdir():
        item.rename(path / item.name)
    shutil.rmtree(scratch)
    return Reindexed(path, counts, note)
