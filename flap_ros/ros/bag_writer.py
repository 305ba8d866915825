"""rosbag2-compatible MCAP bag writer: rclpy's serializer + the ``mcap`` Writer.

A bag is a directory, as ``ros2 bag record -s mcap`` (Jazzy) leaves it::

    <bag>/metadata.yaml        rosbag2 metadata, version 9
    <bag>/<bag>_0.mcap         profile "ros2"; one schema per type (encoding "ros2msg", full
                               dependency text); one channel per topic (message encoding "cdr",
                               metadata offered_qos_profiles + topic_type_hash); log_time = receive
                               time [ns]; chunked, uncompressed, message indexes and a summary

What makes a bag survive the recording process being killed:

* chunks are small (``chunk_size_bytes``, default 32 KiB) and are also closed every
  ``flush_interval_s`` (default 0.5 s) by a background thread, so at most that much is in memory;
* the file is written through an unbuffered descriptor, so a finished chunk is in the kernel the
  moment it is written: SIGKILL loses only the chunk being filled (``fsync=True`` also survives a
  power cut, at a cost);
* ``metadata.yaml`` is written at open, rewritten (atomically, via rename) whenever a topic is added
  and at most every ``metadata_interval_s`` with the counts that are on disk, and rewritten at close;
* a ``rosbag2`` metadata record (``serialized_metadata``, version 9, as the rosbag2 MCAP plugin
  writes at close) is also written right after the header, so that rosbag2 parses the channels'
  string-valued QoS even when the summary and the closing record are missing.

A killed bag has no summary section and no closing magic. ``flap_ros.bags.reader`` reads
it up to the last intact record; rosbags (0.11) refuses such a file ("File end magic is invalid");
:func:`repair_bag` (or the mcap CLI's ``mcap recover``) rewrites it into a complete bag that every
tool reads. rosbag2's MCAP plugin scans a file without summary (``AllowFallbackScan``).

What ``ros2 bag play`` needs: ``metadata.yaml`` with the topics listed (it refuses a bag whose
metadata lists none), the relative file path, version-9 QoS strings it can parse; it plays any
type that is installed. What Foxglove needs: the full ``ros2msg`` schema text, ``cdr`` encoding, the
summary (chunk and message indexes) for seeking.
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import yaml
from mcap.writer import CompressionType, IndexType, Writer

from flap_ros.ros.msg_definitions import (
    full_message_definition,
    normalize_type_name,
    type_hash,
    type_name_of,
)
from flap_ros.ros.qos import INFINITE_NS, qos_to_rosbag2

ROSBAG2_METADATA_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
#: the MCAP metadata record rosbag2 writes (and reads) its BagMetadata into
ROSBAG2_METADATA_RECORD = "rosbag2"
METADATA_FILENAME = "metadata.yaml"
#: bytes of an MCAP Message record besides its payload (opcode, length, channel, seq, 2 stamps)
_MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
#: placeholder around a number's index in the cached metadata.yaml text (plain letters: dumped unquoted)
_HOLE = "zqxflaprosholeqxz"


class _NoAliasDumper(yaml.SafeDumper):
    """YAML dumper without anchors/aliases (rosbag2's yaml-cpp does not write them) and with
    block sequences indented under their key, as yaml-cpp emits them."""

    def ignore_aliases(self, data):  # noqa: D102 - PyYAML hook
        return True

    def increase_indent(self, flow=False, indentless=False):  # noqa: D102 - PyYAML hook
        return super().increase_indent(flow, False)


def dump_yaml(data: Any) -> str:
    """YAML text as rosbag2 would accept it: block style, key order kept, no anchors."""
    return yaml.dump(data, Dumper=_NoAliasDumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=4096)


class _UnbufferedFile:
    """Write-only file object over a raw descriptor: every ``write`` reaches the kernel at once.

    The ``mcap`` Writer wraps a ``RawIOBase`` into a ``BufferedWriter``; this class is not one, so
    nothing of a finished chunk waits in a user-space buffer when the process is killed.
    """

    def __init__(self, path: Path, fsync: bool):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self._fsync = fsync

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        n = len(view)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._pos += n
        return n

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        if self._fsync and self._fd >= 0:
            os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    offered_qos: list[dict]
    type_hash: str
    count: int = 0          # messages written (flushed or pending)
    flushed: int = 0        # messages on disk
    next_sequence: int = 0
    pending: int = field(default=0, repr=False)


class BagWriter:
    """Write a rosbag2-compatible MCAP bag directory.

    Parameters
    ----------
    path : str or Path
        The bag directory. Created; it must not exist or be empty (like ``ros2 bag record -o``).
    chunk_size_bytes : int
        A chunk is closed and written when its payload reaches this size. Small chunks bound
        what a SIGKILL can lose (default 32 KiB, about 45 Odometry messages).
    flush_interval_s : float
        A background thread closes a non-empty chunk at least this often (wall time), so a slow
        topic is on disk within this delay. ``None`` or 0 disables the thread (flush yourself).
    metadata_interval_s : float
        Minimum wall time between rewrites of ``metadata.yaml`` during recording.
    fsync : bool
        ``fsync`` the file at every flush (survives a power cut, not only a killed process).
    ros_distro : str
        Written to the metadata (``ros_distro``).
    custom_data : mapping of str to str, optional
        rosbag2 ``custom_data`` (free key/value strings, e.g. the scenario name and seed).
    on_flush : callable, optional
        ``on_flush(messages_on_disk)`` after every flush (from the flushing thread).

    Examples
    --------
    >>> with BagWriter("run1") as bag:                               # doctest: +SKIP
    ...     bag.add_topic("/flap/state", "nav_msgs/msg/Odometry", offered_qos_profiles=[qos])
    ...     bag.write("/flap/state", serialized_bytes, log_time_ns=t_ns)
    """

    def __init__(self, path: str | os.PathLike, *, chunk_size_bytes: int = 32 * 1024,
                 flush_interval_s: float | None = 0.5, metadata_interval_s: float = 1.0,
                 fsync: bool = False, ros_distro: str = "jazzy",
                 custom_data: Mapping[str, str] | None = None,
                 on_flush: Callable[[int], None] | None = None):
        if chunk_size_bytes <= 0:
            raise ValueError(f"chunk_size_bytes must be positive, got {chunk_size_bytes}")
        self.path = Path(path)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self.metadata_path = self.path / METADATA_FILENAME
        self.chunk_size_bytes = int(chunk_size_bytes)
        self.flush_interval_s = float(flush_interval_s or 0.0)
        self.metadata_interval_s = float(metadata_interval_s)
        self.ros_distro = ros_distro
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._on_flush = on_flush
        self._fsync = fsync
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._writer: Writer | None = None
        self._file: _UnbufferedFile | None = None
        self._pending_bytes = 0
        self._pending_messages = 0
        self._first_log_ns: int | None = None
        self._last_log_ns: int | None = None
        self._flushed_first_ns: int | None = None
        self._flushed_last_ns: int | None = None
        self._last_flush_wall = 0.0
        self._last_metadata_wall = 0.0
        self._metadata_dirty = False
        self._metadata_cache: tuple[str, list[str]] | None = None
        self._closed = False
        self._opened = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.flush_count = 0

    # ------------------------------------------------------------------ life cycle
    def open(self) -> "BagWriter":
        """Create the directory, the ``.mcap`` (header + rosbag2 record) and ``metadata.yaml``."""
        with self._lock:
            if self._opened:
                return self
            if self.path.exists():
                if not self.path.is_dir() or any(self.path.iterdir()):
                    raise FileExistsError(f"bag directory {self.path} already exists and is not empty")
            self.path.mkdir(parents=True, exist_ok=True)
            self._file = _UnbufferedFile(self.mcap_path, self._fsync)
            self._writer = Writer(self._file, chunk_size=1 << 62,  # chunks are closed by this class
                                  compression=CompressionType.NONE, index_types=IndexType.ALL,
                                  repeat_channels=True, repeat_schemas=True, use_chunking=True,
                                  use_statistics=True, use_summary_offsets=True, enable_crcs=True)
            import mcap

            self._writer.start(profile="ros2",
                               library=f"flap_ros.ros.bag_writer (mcap-python {getattr(mcap, '__version__', '?')})")
            self._write_rosbag2_record(final=False)
            self._opened = True
            self._last_flush_wall = self._last_metadata_wall = time.monotonic()
            self._write_metadata_yaml(final=False)
            if self.flush_interval_s > 0:
                self._thread = threading.Thread(target=self._flush_loop, name="bag-flush", daemon=True)
                self._thread.start()
        return self

    def __enter__(self) -> "BagWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has completed."""
        return self._closed

    def close(self) -> None:
        """Flush, write the summary and the final ``metadata.yaml``. Idempotent."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        with self._lock:
            if self._closed or not self._opened:
                self._closed = True
                return
            try:
                self._flush_locked(force_metadata=False)
                self._write_rosbag2_record(final=True)
                self._writer.finish()
                self._file.flush()
            finally:
                self._file.close()
                self._closed = True
            self._write_metadata_yaml(final=True)

    # ------------------------------------------------------------------ topics
    def add_topic(self, topic: str, type_name: str,
                  offered_qos_profiles: Sequence[Any] | None = None,
                  type_description_hash: str | None = None,
                  message_definition: str | None = None, schema_encoding: str = "ros2msg") -> int:
        """Register a topic (one MCAP channel); returns its channel id.

        Parameters
        ----------
        topic : str
            Fully qualified topic name (``/flap/state``).
        type_name : str
            ``pkg/msg/Type``. Its full definition text becomes the schema.
        offered_qos_profiles : sequence, optional
            The publishers' offered QoS: ``rclpy.qos.QoSProfile`` objects (e.g. from
            ``node.get_publishers_info_by_topic``) or rosbag2 dicts. Empty when unknown.
        type_description_hash : str, optional
            RIHS01 hash; looked up from the installed type description when omitted.
        message_definition : str, optional
            Schema text to store instead of the one built from the installed ``.msg`` files
            (copying a bag); ``schema_encoding`` then says what it is (``ros2msg``/``ros2idl``).

        Raises
        ------
        ValueError
            When the topic is already registered with another type.
        flap_ros.ros.msg_definitions.InterfaceNotFoundError
            When the type's ``.msg`` file cannot be found (the schema would be unusable).
        """
        type_name = normalize_type_name(type_name)
        if not topic.startswith("/"):
            raise ValueError(f"topic names in a bag are fully qualified; got {topic!r}")
        qos = [qos_to_rosbag2(q) for q in (offered_qos_profiles or [])]
        with self._lock:
            self._require_open()
            existing = self._topics.get(topic)
            if existing is not None:
                if existing.type != type_name:
                    raise ValueError(f"topic {topic} already recorded as {existing.type}, not {type_name}")
                return existing.channel_id
            thash = type_hash(type_name) if type_description_hash is None else type_description_hash
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                if message_definition is None:
                    text, schema_encoding = full_message_definition(type_name), "ros2msg"
                else:
                    text = message_definition
                schema_id = self._writer.register_schema(name=type_name, encoding=schema_encoding,
                                                         data=text.encode("utf-8"))
                self._schemas[type_name] = schema_id
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_id,
                metadata={"offered_qos_profiles": dump_yaml(qos) if qos else "",
                          "topic_type_hash": thash})
            self._topics[topic] = _Topic(topic, type_name, channel_id, qos, thash)
            self._write_metadata_yaml(final=False)
            return channel_id

    def topics(self) -> dict[str, str]:
        """``{topic: type}`` of the registered topics, in registration order."""
        with self._lock:
            return {t.name: t.type for t in self._topics.values()}

    # ------------------------------------------------------------------ messages
    def write(self, topic: str, message: Any, log_time_ns: int | None = None,
              publish_time_ns: int | None = None, sequence: int | None = None) -> None:
        """Write one message.

        Parameters
        ----------
        topic : str
            A registered topic; a message *object* on an unregistered topic registers it (with
            its own type and no QoS information).
        message : bytes-like or rclpy message
            CDR bytes (e.g. from a ``raw=True`` subscription) or a message object (serialized with
            ``rclpy.serialization.serialize_message``).
        log_time_ns : int, optional
            Receive time [ns] (MCAP log_time, rosbag2 recv_timestamp); default: system time now.
        publish_time_ns : int, optional
            Send time [ns] (MCAP publish_time); default: ``log_time_ns``.
        sequence : int, optional
            MCAP sequence number; default: a per-topic counter from 0.
        """
        if isinstance(message, (bytes, bytearray, memoryview)):
            data = bytes(message)
            t = self._topics.get(topic)
            if t is None:
                raise KeyError(f"topic {topic} is not registered; call add_topic(topic, type) before "
                               "writing serialized bytes")
        else:
            mtype = type_name_of(message)
            t = self._topics.get(topic)
            if t is None:
                self.add_topic(topic, mtype)
                t = self._topics[topic]
            elif t.type != mtype:
                raise TypeError(f"topic {topic} carries {t.type}; got a {mtype}")
            from rclpy.serialization import serialize_message

            data = serialize_message(message)
        log_ns = time.time_ns() if log_time_ns is None else int(log_time_ns)
        if log_ns < 0:
            raise ValueError(f"log_time_ns must be >= 0, got {log_ns}")
        pub_ns = log_ns if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            self._require_open()
            seq = t.next_sequence if sequence is None else int(sequence)
            t.next_sequence = seq + 1
            self._writer.add_message(channel_id=t.channel_id, log_time=log_ns, data=data,
                                     publish_time=pub_ns, sequence=seq & 0xFFFFFFFF)
            t.count += 1
            t.pending += 1
            self._pending_messages += 1
            self._pending_bytes += len(data) + _MESSAGE_RECORD_OVERHEAD
            self._first_log_ns = log_ns if self._first_log_ns is None else min(self._first_log_ns, log_ns)
            self._last_log_ns = log_ns if self._last_log_ns is None else max(self._last_log_ns, log_ns)
            if self._pending_bytes >= self.chunk_size_bytes:
                self._flush_locked()

    def flush(self) -> None:
        """Close the current chunk and hand it to the kernel (no-op without pending messages)."""
        with self._lock:
            if self._opened and not self._closed:
                self._flush_locked(force_metadata=True)

    @property
    def message_count(self) -> int:
        """Messages written so far (on disk or in the open chunk)."""
        with self._lock:
            return sum(t.count for t in self._topics.values())

    @property
    def flushed_message_count(self) -> int:
        """Messages that are in the file (a SIGKILL now would keep them)."""
        with self._lock:
            return sum(t.flushed for t in self._topics.values())

    def topic_counts(self) -> dict[str, int]:
        """``{topic: messages written}``."""
        with self._lock:
            return {t.name: t.count for t in self._topics.values()}

    # ------------------------------------------------------------------ internals
    def _require_open(self) -> None:
        if not self._opened:
            raise RuntimeError(f"bag {self.path} is not open (use open() or a with-block)")
        if self._closed:
            raise RuntimeError(f"bag {self.path} is closed")

    def _flush_locked(self, force_metadata: bool = False) -> None:
        if self._pending_messages:
            self._writer.flush()        # finishes the chunk, writes it and its message indexes
            for t in self._topics.values():
                t.flushed += t.pending
                t.pending = 0
            self._pending_messages = 0
            self._pending_bytes = 0
            self._flushed_first_ns = self._first_log_ns
            self._flushed_last_ns = self._last_log_ns
            self.flush_count += 1
            self._metadata_dirty = True
            if self._on_flush is not None:
                self._on_flush(sum(t.flushed for t in self._topics.values()))
        now = time.monotonic()
        self._last_flush_wall = now
        if force_metadata or (self._metadata_dirty
                              and now - self._last_metadata_wall >= self.metadata_interval_s):
            self._write_metadata_yaml(final=False)

    def _flush_loop(self) -> None:
        period = self.flush_interval_s
        while not self._stop.wait(min(period, 0.1)):
            if time.monotonic() - self._last_flush_wall < period:
                continue
            with self._lock:
                if self._closed:
                    return
                if self._pending_messages or (
                        self._metadata_dirty
                        and time.monotonic() - self._last_metadata_wall >= self.metadata_interval_s):
                    try:
                        self._flush_locked()
                    except Exception:  # pragma: no cover - disk full etc.: leave it to write()/close()
                        return

    def _bag_metadata(self, final: bool) -> dict:
        """The BagMetadata mapping (inner part of metadata.yaml)."""
        if final:
            counts = {t.name: t.count for t in self._topics.values()}
            first, last = self._first_log_ns, self._last_log_ns
        else:
            counts = {t.name: t.flushed for t in self._topics.values()}
            first, last = self._flushed_first_ns, self._flushed_last_ns
        total = sum(counts.values())
        if total and first is not None:
            start, duration = int(first), int(last - first)
        else:
            start, duration = INFINITE_NS, 0
        rel = self.mcap_path.name
        return {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": STORAGE_IDENTIFIER,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                    "offered_qos_profiles": [dict(q) for q in t.offered_qos],
                                    "type_description_hash": t.type_hash},
                 "message_count": counts[t.name]}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [rel],
            "files": [{"path": rel, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": total}],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def metadata_text(self, final: bool) -> str:
        """The text of ``metadata.yaml`` (what :func:`dump_yaml` makes of :meth:`_bag_metadata`).

        Rewritten every ``metadata_interval_s`` while recording, and PyYAML's pure-Python dumper took about a
        tenth of the recorder's time: the text is dumped once per set of topics and custom data with a
        placeholder in each number (counts, start, duration), and the numbers are put in afterwards (an
        integer dumps as its decimal digits, so the text is the one :func:`dump_yaml` gives)."""
        meta = self._bag_metadata(final)
        nums: list[int] = []

        def hole(value: int) -> str:
            nums.append(int(value))
            return f"{_HOLE}{len(nums) - 1}{_HOLE}"

        meta["duration"]["nanoseconds"] = hole(meta["duration"]["nanoseconds"])
        meta["starting_time"]["nanoseconds_since_epoch"] = hole(meta["starting_time"]["nanoseconds_since_epoch"])
        meta["message_count"] = hole(meta["message_count"])
        for t in meta["topics_with_message_count"]:
            t["message_count"] = hole(t["message_count"])
        for f in meta["files"]:
            f["starting_time"]["nanoseconds_since_epoch"] = hole(f["starting_time"]["nanoseconds_since_epoch"])
            f["duration"]["nanoseconds"] = hole(f["duration"]["nanoseconds"])
            f["message_count"] = hole(f["message_count"])
        key = repr(meta)
        if self._metadata_cache is None or self._metadata_cache[0] != key:
            parts = dump_yaml({"rosbag2_bagfile_information": meta}).split(_HOLE)
            if len(parts) != 2 * len(nums) + 1 or any(parts[2 * i + 1] != str(i) for i in range(len(nums))):
                raise AssertionError("metadata.yaml placeholders did not come out as plain scalars")  # pragma: no cover
            self._metadata_cache = (key, parts[0::2])
        text = self._metadata_cache[1]
        return "".join(p + (str(nums[i]) if i < len(nums) else "") for i, p in enumerate(text))

    def _write_metadata_yaml(self, final: bool) -> None:
        text = self.metadata_text(final)
        tmp = self.metadata_path.with_name(METADATA_FILENAME + ".tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            if self._fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, self.metadata_path)
        self._last_metadata_wall = time.monotonic()
        self._metadata_dirty = False

    def _write_rosbag2_record(self, final: bool) -> None:
        self._writer.add_metadata(ROSBAG2_METADATA_RECORD,
                                  {"serialized_metadata": dump_yaml(self._bag_metadata(final))})


def repair_bag(source: str | os.PathLike, destination: str | os.PathLike, **writer_kwargs):
    """Rewrite a damaged or unclosed bag into a complete one (summary, footer, final metadata.yaml).

    Every message :func:`flap_ros.bags.reader.open_bag` can recover from ``source`` is
    copied byte for byte, with its log/publish times and sequence, together with the original
    schema text, QoS metadata and type hashes. Tools that need a complete MCAP (rosbags reads no
    file without its closing magic) can then read what the killed recorder left.

    Parameters
    ----------
    source : path
        Bag directory or ``.mcap`` file (left untouched).
    destination : path
        New bag directory (must not exist or be empty).
    **writer_kwargs
        Passed to :class:`BagWriter`.

    Returns
    -------
    flap_ros.bags.reader.Recovery
        The reading report of ``source`` (what was recovered, what was lost).
    """
    from flap_ros.bags.reader import open_bag

    with open_bag(source) as bag:
        meta = bag.metadata or {}
        custom = dict(meta.get("custom_data") or {})
        custom["flap_ros.repaired_from"] = str(Path(source).resolve())
        if bag.recovery.warning:
            custom["flap_ros.recovery"] = bag.recovery.warning
        writer_kwargs.setdefault("flush_interval_s", None)
        writer_kwargs.setdefault("ros_distro", meta.get("ros_distro") or "jazzy")
        with BagWriter(destination, custom_data=custom, **writer_kwargs) as out:
            for name, info in bag.topics.items():
                schema = bag.schema(name)
                out.add_topic(name, info.type, list(info.offered_qos_profiles),
                              type_description_hash=info.type_hash or None,
                              message_definition=schema[2] if schema else None,
                              schema_encoding=schema[1] if schema else "ros2msg")
            for m in bag.messages(decode=False):
                out.write(m.topic, m.message, log_time_ns=m.log_time_ns,
                          publish_time_ns=m.publish_time_ns, sequence=m.sequence)
        return bag.recovery
