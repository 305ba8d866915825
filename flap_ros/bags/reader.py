"""Read flap_ros (and any rosbag2 MCAP) bags without rclpy: ``mcap`` + ``mcap-ros2-support``.

``open_bag(path)`` accepts a rosbag2 bag directory (``metadata.yaml`` + ``.mcap`` files) or a
single ``.mcap`` file. Each file is scanned record by record from its start, so the reader does
not depend on the summary section: a bag whose recorder was killed (no summary, no footer), cut
inside a chunk, or with a corrupted chunk is read up to its last intact record.

* A chunk cut by the end of the file: its complete inner records are salvaged when the chunk is
  uncompressed (flap_ros and ``ros2 bag record`` write uncompressed chunks by default) or zstd/lz4
  (what the decompressor can still produce).
* A chunk whose CRC does not match (or whose inner records do not parse) is skipped and the scan
  goes on behind it: its messages are lost, the later ones are not.
* A record whose framing is broken (unknown opcode, length beyond the end of the file) ends the
  scan: what follows cannot be located.

``bag.recovery`` says what was recovered and from where (per file: messages, byte ranges, the
problem found, messages salvaged or skipped), with one human ``warning`` line; ``open_bag``
raises :class:`BagReadError` only when nothing is readable (not an MCAP file, header cut, no file).

Messages come in log-time order (ties in file order), decoded by mcap-ros2-support's dynamic
decoder into attribute objects (``msg.pose.pose.position.x``). Helpers turn common topics into
numpy arrays: :func:`odometry`, :func:`imu`, :func:`joint_state`, :func:`wrench_stamped`,
:func:`vector3_stamped`, :func:`twist_stamped`, :func:`clock`, :func:`diagnostics` (records).
A topic that is not in the bag raises :class:`MissingTopicError` naming it and the topics present;
:meth:`Bag.missing` lists absent topics without raising.
"""
from __future__ import annotations

import io
import mmap
import os
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, NamedTuple, Sequence

import numpy as np
import yaml
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Footer, Header, Metadata, Schema, Statistics

MCAP_MAGIC = b"\x89MCAP0\r\n"

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_ATTACHMENT = 0x06, 0x07, 0x08, 0x09
_OP_ATTACHMENT_INDEX, _OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX = 0x0A, 0x0B, 0x0C, 0x0D
_OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0E, 0x0F
_KNOWN_OPCODES = set(range(0x01, 0x10))
_MSG_HEAD = struct.Struct("<HIQQ")          # channel_id, sequence, log_time, publish_time
_CHUNK_HEAD = struct.Struct("<QQQI")        # start, end, uncompressed_size, uncompressed_crc
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_RECORD_HEAD = struct.Struct("<BQ")


class BagReadError(Exception):
    """Nothing readable in the bag (not an MCAP file, header cut, no .mcap file, ...)."""


class MissingTopicError(KeyError):
    """A requested topic is not in the bag. ``missing`` and ``available`` name the topics."""

    def __init__(self, missing: Sequence[str], available: Sequence[str], bag: str = ""):
        self.missing = list(missing)
        self.available = list(available)
        where = f" in {bag}" if bag else ""
        super().__init__(f"topic(s) not found{where}: {', '.join(self.missing)}; "
                         f"available: {', '.join(self.available) or '(none)'}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class TopicInfo:
    """One topic (MCAP channel) of a bag."""

    name: str
    type: str
    message_count: int               # messages recovered (readable) on this topic
    message_encoding: str            # "cdr"
    schema_encoding: str             # "ros2msg"
    offered_qos_profiles: tuple      # rosbag2 QoS dicts (from the channel metadata)
    type_hash: str                   # RIHS01_... or ""


@dataclass
class FileRecovery:
    """What was read from one ``.mcap`` file and where reading stopped.

    Byte offsets are from the start of the file.
    """

    path: Path
    file_size: int
    messages: int = 0                        # messages recovered
    messages_expected: int | None = None     # from the file's summary Statistics, if present
    intact_until: int = 0                    # end of the last intact record
    has_summary: bool = False                # DataEnd + summary seen
    has_footer: bool = False                 # Footer and closing magic seen
    first_bad_offset: int | None = None      # where the first problem starts
    problem: str | None = None               # what stopped (or disturbed) the scan
    salvaged_from_partial_chunk: int = 0     # messages taken from a chunk cut by EOF
    skipped_chunks: list = field(default_factory=list)   # (offset, reason) of chunks skipped
    orphan_messages: int = 0                 # messages whose channel/schema record was lost
    chunks: int = 0                          # chunks read intact
    library: str = ""                        # writer library (MCAP header)
    profile: str = ""

    @property
    def complete(self) -> bool:
        """True when the file is whole: footer present, no problem, counts match the summary."""
        return (self.has_footer and self.problem is None and not self.skipped_chunks
                and (self.messages_expected is None or self.messages_expected == self.messages))

    @property
    def lost_bytes(self) -> int:
        """Bytes after the intact prefix (0 for a complete file)."""
        return max(0, self.file_size - self.intact_until)

    def describe(self) -> str:
        """One human sentence."""
        name = self.path.name
        if self.complete:
            return f"{name}: complete, {self.messages} messages"
        parts = [f"{name}: recovered {self.messages} messages from bytes 0-{self.intact_until} "
                 f"of {self.file_size}"]
        if self.problem:
            parts.append(self.problem)
        if self.salvaged_from_partial_chunk:
            parts.append(f"{self.salvaged_from_partial_chunk} of them salvaged from the cut chunk")
        if self.skipped_chunks:
            parts.append(f"{len(self.skipped_chunks)} damaged chunk(s) skipped at byte(s) "
                         + ", ".join(str(o) for o, _ in self.skipped_chunks))
        if self.orphan_messages:
            parts.append(f"{self.orphan_messages} messages unreadable (their channel record was lost)")
        if self.messages_expected is not None and self.messages_expected != self.messages:
            parts.append(f"the summary lists {self.messages_expected}")
        return "; ".join(parts)


@dataclass
class Recovery:
    """Reading report for a bag: per file, plus totals and one warning line (None if whole)."""

    files: list
    messages: int
    messages_expected: int | None     # from summaries, or else metadata.yaml (may be stale)
    expected_source: str | None       # "summary", "metadata.yaml" or None
    metadata_problem: str | None = None

    @property
    def complete(self) -> bool:
        """Every file complete and metadata.yaml (if any) readable."""
        return all(f.complete for f in self.files) and self.metadata_problem is None

    @property
    def warning(self) -> str | None:
        """Human summary of what is missing, or None for a complete bag."""
        if self.complete:
            return None
        parts = [f.describe() for f in self.files if not f.complete]
        if self.metadata_problem:
            parts.append(self.metadata_problem)
        if self.messages_expected is not None and self.messages_expected != self.messages:
            parts.append(f"{self.expected_source} lists {self.messages_expected} messages, "
                         f"{self.messages} were readable")
        return "incomplete bag: " + " | ".join(parts)

    def as_dict(self) -> dict:
        """JSON-friendly form (for ``flap-ros analyze --json``)."""
        return {
            "complete": self.complete,
            "messages": self.messages,
            "messages_expected": self.messages_expected,
            "expected_source": self.expected_source,
            "warning": self.warning,
            "files": [{
                "path": str(f.path), "file_size": f.file_size, "messages": f.messages,
                "messages_expected": f.messages_expected, "intact_until": f.intact_until,
                "lost_bytes": f.lost_bytes, "has_summary": f.has_summary, "has_footer": f.has_footer,
                "first_bad_offset": f.first_bad_offset, "problem": f.problem,
                "salvaged_from_partial_chunk": f.salvaged_from_partial_chunk,
                "skipped_chunks": [list(s) for s in f.skipped_chunks],
                "orphan_messages": f.orphan_messages, "chunks": f.chunks, "complete": f.complete,
            } for f in self.files],
        }


class BagMessage(NamedTuple):
    """One message. ``message`` is the decoded object, or the CDR bytes with ``decode=False``."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    message: Any


# ----------------------------------------------------------------------------- scanning
@dataclass
class _Chunk:
    data_offset: int        # file offset of the (compressed) records
    data_length: int
    compression: str
    uncompressed_size: int
    partial: bool = False   # cut by EOF (decompress what is there)


class _FileScan:
    """Record-by-record scan of one MCAP file; keeps message locations, not message bytes."""

    def __init__(self, path: Path):
        self.path = path
        self.report = FileRecovery(path=path, file_size=0)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[Metadata] = []
        self.chunks: list[_Chunk] = []
        # per message: channel, sequence, log, publish, chunk index (-1: file), start, end
        self._ch: list[int] = []
        self._seq: list[int] = []
        self._log: list[int] = []
        self._pub: list[int] = []
        self._chunk: list[int] = []
        self._start: list[int] = []
        self._end: list[int] = []
        self._buf: mmap.mmap | bytes | None = None
        self._fh = None
        self._cache: tuple[int, bytes] | None = None
        self._open()
        try:
            self._scan()
        except BaseException:
            self.close()
            raise

    # -- file access
    def _open(self) -> None:
        try:
            self._fh = open(self.path, "rb")
        except OSError as exc:
            raise BagReadError(f"cannot open {self.path}: {exc}") from None
        size = os.fstat(self._fh.fileno()).st_size
        self.report.file_size = size
        if size < len(MCAP_MAGIC):
            self.close()
            raise BagReadError(f"{self.path}: {size} bytes, shorter than the MCAP magic; nothing readable")
        self._buf = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ)

    def close(self) -> None:
        if isinstance(self._buf, mmap.mmap):
            try:
                self._buf.close()
            except BufferError:  # pragma: no cover - a memoryview still alive
                pass
        self._buf = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self._cache = None

    # -- helpers
    def _problem(self, offset: int, text: str) -> None:
        rep = self.report
        if rep.first_bad_offset is None:
            rep.first_bad_offset = offset
        rep.problem = text if rep.problem is None else rep.problem + "; " + text

    @staticmethod
    def _parse(cls, body) -> Any:
        return cls.read(ReadDataStream(io.BytesIO(bytes(body))))

    def _add_message(self, body_start: int, length: int, buf, chunk_index: int) -> bool:
        """Register the Message record whose content is ``buf[body_start:body_start+length]``."""
        if length < _MSG_HEAD.size:
            return False
        ch, seq, log, pub = _MSG_HEAD.unpack_from(buf, body_start)
        if ch not in self.channels:
            self.report.orphan_messages += 1
            return True
        self._ch.append(ch)
        self._seq.append(seq)
        self._log.append(log)
        self._pub.append(pub)
        self._chunk.append(chunk_index)
        self._start.append(body_start + _MSG_HEAD.size)
        self._end.append(body_start + length)
        return True

    def _inner_records(self, data, chunk_index: int, partial: bool) -> tuple[int, str | None]:
        """Parse the records of a chunk; returns (messages added, problem or None)."""
        pos, size, added = 0, len(data), 0
        while pos < size:
            if pos + 9 > size:
                return added, None if partial else f"chunk records end mid-record at {pos}"
            op, length = _RECORD_HEAD.unpack_from(data, pos)
            body, end = pos + 9, pos + 9 + length
            if end > size:
                return added, None if partial else f"inner record at {pos} overruns its chunk"
            if op == _OP_MESSAGE:
                before = self.report.orphan_messages
                if not self._add_message(body, length, data, chunk_index):
                    return added, f"malformed message record at {pos} inside the chunk"
                added += self.report.orphan_messages == before
            elif op == _OP_SCHEMA:
                try:
                    s = self._parse(Schema, data[body:end])
                except Exception:
                    return added, f"malformed schema record at {pos} inside the chunk"
                self.schemas.setdefault(s.id, s)
            elif op == _OP_CHANNEL:
                try:
                    c = self._parse(Channel, data[body:end])
                except Exception:
                    return added, f"malformed channel record at {pos} inside the chunk"
                self.channels.setdefault(c.id, c)
            elif op not in _KNOWN_OPCODES and op < 0x80:
                return added, f"unknown record opcode 0x{op:02x} at {pos} inside the chunk"
            pos = end
        return added, None

    def _decompress(self, compression: str, raw, size: int, partial: bool) -> bytes:
        if compression == "":
            return bytes(raw)
        if compression == "zstd":
            import zstandard

            if partial:
                return zstandard.ZstdDecompressor().decompressobj().decompress(bytes(raw))
            return zstandard.ZstdDecompressor().decompress(bytes(raw), max_output_size=size)
        if compression == "lz4":
            import lz4.frame

            if partial:
                return lz4.frame.LZ4FrameDecompressor().decompress(bytes(raw))
            return lz4.frame.decompress(bytes(raw))
        raise ValueError(f"unsupported chunk compression {compression!r}")

    def _chunk_record(self, pos: int, length: int, size: int) -> bool:
        """Handle the Chunk record at ``pos``. Returns False when the scan must stop."""
        buf, rep = self._buf, self.report
        body = pos + 9
        avail_end = min(body + length, size)
        partial = body + length > size
        try:
            start, end, usize, crc = _CHUNK_HEAD.unpack_from(buf, body)
            clen, = _U32.unpack_from(buf, body + 28)
            if clen > 16 or body + 32 + clen + 8 > avail_end:
                raise ValueError("chunk header garbled")
            compression = bytes(buf[body + 32: body + 32 + clen]).decode("ascii")
            rlen, = _U64.unpack_from(buf, body + 32 + clen)
            data_off = body + 32 + clen + 8
        except (struct.error, ValueError, UnicodeDecodeError):
            if partial:
                self._problem(pos, f"file cut inside the header of a chunk at byte {pos}")
            else:
                self._problem(pos, f"garbled chunk header at byte {pos}")
            return False
        if not partial and data_off + rlen != body + length:
            self._problem(pos, f"chunk at byte {pos}: record length and data length disagree")
            return False
        if compression not in ("", "zstd", "lz4"):
            self._problem(pos, f"chunk at byte {pos}: unknown compression {compression!r}")
            return partial is False and self._skip_chunk(pos, "unknown compression")
        index = len(self.chunks)
        chunk = _Chunk(data_off, min(rlen, avail_end - data_off), compression, usize, partial)
        try:
            if compression == "" and not partial:
                data = memoryview(buf)[data_off: data_off + rlen]
            else:
                data = self._decompress(compression, buf[data_off: data_off + chunk.data_length],
                                        usize, partial)
        except Exception as exc:  # noqa: BLE001 - any codec failure means the chunk is damaged
            if partial:
                self._problem(pos, f"file cut inside a {compression} chunk at byte {pos}; "
                                   f"nothing decompressible ({exc})")
                return False
            return self._skip_chunk(pos, f"decompression failed: {exc}")
        try:
            if not partial and crc != 0 and zlib.crc32(data) != crc:
                return self._skip_chunk(pos, "CRC mismatch")
            if not partial and len(data) != usize:
                return self._skip_chunk(pos, "uncompressed size mismatch")
            # an uncompressed chunk: message locations are absolute file offsets
            n_before = len(self._ch)
            added, problem = self._inner_records(
                memoryview(buf)[data_off: data_off + chunk.data_length] if compression == "" else data,
                -1 if compression == "" else index, partial)
            if compression == "":
                for i in range(n_before, len(self._ch)):
                    self._start[i] += data_off
                    self._end[i] += data_off
        finally:
            if isinstance(data, memoryview):
                data.release()
        self.chunks.append(chunk)
        if partial:
            rep.salvaged_from_partial_chunk = added
            self._problem(pos, f"file cut inside a chunk at byte {pos} (the chunk needs "
                               f"{9 + length} bytes, {size - pos} are there)")
            rep.messages += added
            return False
        if problem:
            # CRC absent (rosbag2 default) and an inner record broken: keep what parsed before it
            rep.skipped_chunks.append((pos, problem))
            self._problem(pos, f"chunk at byte {pos} damaged ({problem}); "
                               f"{added} of its messages kept")
        else:
            rep.chunks += 1
        rep.messages += added
        return True

    def _skip_chunk(self, pos: int, reason: str) -> bool:
        self.report.skipped_chunks.append((pos, reason))
        self._problem(pos, f"chunk at byte {pos} skipped ({reason})")
        return True

    def _scan(self) -> None:
        buf, rep = self._buf, self.report
        size = rep.file_size
        if bytes(buf[:8]) != MCAP_MAGIC:
            raise BagReadError(f"{self.path}: not an MCAP file (bad magic)")
        pos = 8
        if pos + 9 > size:
            raise BagReadError(f"{self.path}: file ends after the magic; nothing readable")
        op, length = _RECORD_HEAD.unpack_from(buf, pos)
        if op != _OP_HEADER or pos + 9 + length > size:
            raise BagReadError(f"{self.path}: MCAP header record missing or cut; nothing readable")
        try:
            header = self._parse(Header, buf[pos + 9: pos + 9 + length])
        except Exception as exc:
            raise BagReadError(f"{self.path}: unreadable MCAP header ({exc})") from None
        rep.profile, rep.library = header.profile, header.library
        pos += 9 + length
        rep.intact_until = pos
        in_summary = False
        while True:
            if pos == size:
                if not rep.has_footer:
                    self._problem(pos, "file ends without summary and footer (recording not closed)"
                                  if not in_summary else "file ends inside the summary (no footer)")
                break
            if pos + 9 > size:
                self._problem(pos, f"file cut inside a record header at byte {pos}")
                break
            op, length = _RECORD_HEAD.unpack_from(buf, pos)
            end = pos + 9 + length
            if op not in _KNOWN_OPCODES and op < 0x80:
                self._problem(pos, f"unknown record opcode 0x{op:02x} at byte {pos}; "
                                   "the rest of the file cannot be located")
                break
            if end > size:
                if op == _OP_CHUNK:
                    self._chunk_record(pos, length, size)
                elif op == _OP_FOOTER:
                    self._problem(pos, f"file cut inside the footer at byte {pos}")
                elif in_summary:
                    self._problem(pos, f"file cut inside the summary at byte {pos}")
                else:
                    self._problem(pos, f"file cut inside a record (opcode 0x{op:02x}) at byte {pos}")
                break
            body = buf[pos + 9: end] if op != _OP_CHUNK else None
            try:
                if op == _OP_CHUNK:
                    if not self._chunk_record(pos, length, size):
                        break
                elif op == _OP_MESSAGE:
                    before = rep.orphan_messages
                    if not self._add_message(pos + 9, length, buf, -1):
                        raise ValueError("message record too short")
                    rep.messages += rep.orphan_messages == before
                elif op == _OP_SCHEMA:
                    s = self._parse(Schema, body)
                    self.schemas.setdefault(s.id, s)
                elif op == _OP_CHANNEL:
                    c = self._parse(Channel, body)
                    self.channels.setdefault(c.id, c)
                elif op == _OP_METADATA:
                    self.metadata.append(self._parse(Metadata, body))
                elif op == _OP_STATISTICS:
                    rep.messages_expected = self._parse(Statistics, body).message_count
                elif op == _OP_DATA_END:
                    in_summary = True
                    rep.has_summary = True
                elif op == _OP_FOOTER:
                    self._parse(Footer, body)
                    if bytes(buf[end:end + 8]) == MCAP_MAGIC:
                        rep.has_footer = True
                        rep.intact_until = end + 8
                        if end + 8 != size:
                            self._problem(end + 8, f"{size - end - 8} bytes after the closing magic")
                    else:
                        self._problem(end, "closing magic missing or cut after the footer")
                        rep.intact_until = end
                    break
                # indexes, attachments, summary offsets: not needed for reading
            except Exception as exc:  # noqa: BLE001 - malformed record content
                self._problem(pos, f"malformed record (opcode 0x{op:02x}) at byte {pos}: {exc}")
                break
            pos = end
            rep.intact_until = pos

    # -- access
    def arrays(self) -> dict:
        """Message table as numpy arrays."""
        return {
            "channel": np.asarray(self._ch, dtype=np.int64),
            "sequence": np.asarray(self._seq, dtype=np.int64),
            "log": np.asarray(self._log, dtype=np.int64),
            "publish": np.asarray(self._pub, dtype=np.int64),
            "chunk": np.asarray(self._chunk, dtype=np.int64),
            "start": np.asarray(self._start, dtype=np.int64),
            "end": np.asarray(self._end, dtype=np.int64),
        }

    def data(self, chunk: int, start: int, end: int) -> bytes:
        """Bytes of one message."""
        if chunk < 0:
            return bytes(self._buf[start:end])
        if self._cache is None or self._cache[0] != chunk:
            c = self.chunks[chunk]
            raw = self._buf[c.data_offset: c.data_offset + c.data_length]
            self._cache = (chunk, self._decompress(c.compression, raw, c.uncompressed_size, c.partial))
        return self._cache[1][start:end]


# ----------------------------------------------------------------------------- the bag
def _parse_qos_string(text: str) -> tuple:
    if not text:
        return ()
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return ()
    return tuple(value) if isinstance(value, list) else ()


class Bag:
    """An opened bag (see :func:`open_bag`). Use as a context manager, or call :meth:`close`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.metadata: dict | None = None
        metadata_problem = None
        files: list[Path]
        if self.path.is_dir():
            files, self.metadata, metadata_problem = self._bag_directory_files(self.path)
        elif self.path.is_file():
            files = [self.path]
        else:
            raise BagReadError(f"no such bag: {self.path}")
        self._scans: list[_FileScan] = []
        try:
            for f in files:
                self._scans.append(_FileScan(f))
        except BaseException:
            self.close()
            raise
        self._build_index()
        expected, source = None, None
        reports = [s.report for s in self._scans]
        if reports and all(r.messages_expected is not None for r in reports):
            expected, source = sum(r.messages_expected for r in reports), "summary"
        elif self.metadata is not None:
            try:
                expected = int(self.metadata["message_count"])
                source = "metadata.yaml"
            except (KeyError, TypeError, ValueError):
                pass
        self.recovery = Recovery(files=reports, messages=int(self._log.size),
                                 messages_expected=expected, expected_source=source,
                                 metadata_problem=metadata_problem)
        self._decoders: dict[tuple[int, int], Callable] = {}

    @staticmethod
    def _bag_directory_files(path: Path):
        meta_path = path / "metadata.yaml"
        metadata, problem = None, None
        if meta_path.is_file():
            try:
                doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
                metadata = doc["rosbag2_bagfile_information"]
            except (yaml.YAMLError, KeyError, TypeError, OSError) as exc:
                problem = f"metadata.yaml unreadable ({exc.__class__.__name__}: {exc}); read the .mcap files"
        else:
            problem = "no metadata.yaml (bag not closed by its recorder?); read the .mcap files"
        files = []
        if metadata is not None:
            for rel in metadata.get("relative_file_paths", []) or []:
                p = path / Path(rel).name
                if p.is_file():
                    files.append(p)
                else:
                    problem = ((problem + "; ") if problem else "") + f"listed file {rel} is missing"
        if not files:
            files = sorted(path.glob("*.mcap"))
        if not files:
            raise BagReadError(f"bag directory {path} holds no .mcap file; nothing readable")
        return files, metadata, problem

    def _build_index(self) -> None:
        logs, files, idx = [], [], []
        for k, scan in enumerate(self._scans):
            a = scan.arrays()
            scan._arr = a
            logs.append(a["log"])
            files.append(np.full(a["log"].size, k, dtype=np.int64))
            idx.append(np.arange(a["log"].size, dtype=np.int64))
        log = np.concatenate(logs) if logs else np.zeros(0, np.int64)
        fil = np.concatenate(files) if files else np.zeros(0, np.int64)
        ids = np.concatenate(idx) if idx else np.zeros(0, np.int64)
        order = np.lexsort((ids, fil, log))          # log time, then file order
        self._log, self._file, self._idx = log[order], fil[order], ids[order]
        # topics: channels by topic name across files
        self._topic_of: list[dict[int, str]] = []
        topics: dict[str, dict] = {}
        for k, scan in enumerate(self._scans):
            names = {}
            counts = Counter(scan._arr["channel"].tolist())
            for cid, ch in scan.channels.items():
                names[cid] = ch.topic
                schema = scan.schemas.get(ch.schema_id)
                entry = topics.setdefault(ch.topic, {
                    "type": schema.name if schema else "", "enc": ch.message_encoding,
                    "senc": schema.encoding if schema else "",
                    "qos": _parse_qos_string(ch.metadata.get("offered_qos_profiles", "")),
                    "hash": ch.metadata.get("topic_type_hash", ""), "count": 0})
                entry["count"] += counts.get(cid, 0)
            self._topic_of.append(names)
        self.topics: dict[str, TopicInfo] = {
            name: TopicInfo(name, e["type"], e["count"], e["enc"], e["senc"], e["qos"], e["hash"])
            for name, e in topics.items()}
        topic_codes = {name: i for i, name in enumerate(self.topics)}
        codes = np.empty(self._log.size, dtype=np.int64)
        for k, scan in enumerate(self._scans):
            sel = self._file == k
            ch = scan._arr["channel"][self._idx[sel]]
            lut = {cid: topic_codes[t] for cid, t in self._topic_of[k].items()}
            codes[sel] = np.array([lut[c] for c in ch.tolist()], dtype=np.int64) if ch.size else ch
        self._topic_code = codes
        self._topic_names = list(self.topics)

    # -- context
    def close(self) -> None:
        """Release the files."""
        for s in getattr(self, "_scans", []):
            s.close()

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- queries
    @property
    def message_count(self) -> int:
        """Messages readable in the bag."""
        return int(self._log.size)

    @property
    def start_time_ns(self) -> int | None:
        """Log time of the first readable message."""
        return int(self._log[0]) if self._log.size else None

    @property
    def end_time_ns(self) -> int | None:
        """Log time of the last readable message."""
        return int(self._log[-1]) if self._log.size else None

    def missing(self, topics: Iterable[str]) -> list[str]:
        """The requested topics that are not in the bag (or have no readable message)."""
        return [t for t in topics if t not in self.topics or self.topics[t].message_count == 0]

    def require(self, topics: Iterable[str]) -> None:
        """Raise :class:`MissingTopicError` naming every requested topic that is absent."""
        missing = self.missing(list(topics))
        if missing:
            raise MissingTopicError(missing, sorted(self.topics), str(self.path))

    def type_of(self, topic: str) -> str:
        """``pkg/msg/Type`` of ``topic``."""
        if topic not in self.topics:
            raise MissingTopicError([topic], sorted(self.topics), str(self.path))
        return self.topics[topic].type

    def schema(self, topic: str) -> tuple[str, str, str] | None:
        """``(name, encoding, text)`` of the schema of ``topic`` (None if its record was lost)."""
        if topic not in self.topics:
            raise MissingTopicError([topic], sorted(self.topics), str(self.path))
        for scan in self._scans:
            for ch in scan.channels.values():
                if ch.topic == topic and ch.schema_id in scan.schemas:
                    s = scan.schemas[ch.schema_id]
                    return s.name, s.encoding, s.data.decode("utf-8", errors="replace")
        return None

    def _decoder(self, k: int, channel_id: int) -> Callable:
        key = (k, channel_id)
        dec = self._decoders.get(key)
        if dec is None:
            from mcap_ros2.decoder import DecoderFactory

            scan = self._scans[k]
            ch = scan.channels[channel_id]
            schema = scan.schemas.get(ch.schema_id)
            factory = getattr(scan, "_factory", None)
            if factory is None:
                factory = scan._factory = DecoderFactory()
            dec = factory.decoder_for(ch.message_encoding, schema)
            if dec is None:
                raise BagReadError(
                    f"cannot decode topic {ch.topic}: message encoding {ch.message_encoding!r}, schema "
                    f"encoding {schema.encoding if schema else None!r} (need cdr + ros2msg)")
            self._decoders[key] = dec
        return dec

    def messages(self, topics: str | Iterable[str] | None = None, decode: bool = True,
                 start_ns: int | None = None, end_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order.

        Parameters
        ----------
        topics : str or iterable of str, optional
            Restrict to these topics (all by default). Absent topics raise MissingTopicError.
        decode : bool
            Decode with mcap-ros2-support (default) or yield the CDR bytes.
        start_ns, end_ns : int, optional
            Log-time window [start_ns, end_ns).
        """
        sel = np.ones(self._log.size, dtype=bool)
        if topics is not None:
            wanted = [topics] if isinstance(topics, str) else list(topics)
            absent = [t for t in wanted if t not in self.topics]
            if absent:
                raise MissingTopicError(absent, sorted(self.topics), str(self.path))
            codes = [self._topic_names.index(t) for t in wanted]
            sel &= np.isin(self._topic_code, codes)
        if start_ns is not None:
            sel &= self._log >= start_ns
        if end_ns is not None:
            sel &= self._log < end_ns
        for i in np.flatnonzero(sel).tolist():
            k, j = int(self._file[i]), int(self._idx[i])
            scan = self._scans[k]
            a = scan._arr
            cid = int(a["channel"][j])
            data = scan.data(int(a["chunk"][j]), int(a["start"][j]), int(a["end"][j]))
            msg = self._decoder(k, cid)(data) if decode else data
            yield BagMessage(self._topic_names[int(self._topic_code[i])], int(a["log"][j]),
                             int(a["publish"][j]), int(a["sequence"][j]), msg)

    def summary(self) -> dict:
        """JSON-friendly description: topics with types and counts, time range, recovery."""
        return {
            "path": str(self.path),
            "message_count": self.message_count,
            "start_time_ns": self.start_time_ns,
            "end_time_ns": self.end_time_ns,
            "topics": {n: {"type": t.type, "count": t.message_count} for n, t in self.topics.items()},
            "recovery": self.recovery.as_dict(),
        }


def open_bag(path: str | os.PathLike) -> Bag:
    """Open a bag directory or a single ``.mcap`` file (see the module docstring).

    Raises
    ------
    BagReadError
        Only when nothing is readable; a damaged but partly readable bag opens and reports in
        ``bag.recovery`` (``bag.recovery.warning`` is the human line).
    """
    return Bag(path)


# ----------------------------------------------------------------------------- extraction
def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _first_and_notes(values: list[str], what: str) -> tuple[str, tuple[str, ...]]:
    if not values:
        return "", ()
    distinct = list(dict.fromkeys(values))
    notes = () if len(distinct) == 1 else (f"{what} changes within the topic: {distinct}",)
    return distinct[0], notes


def _collect(bag: Bag, topic: str, expected_types: Sequence[str]):
    t = bag.type_of(topic)
    if t not in expected_types:
        raise TypeError(f"topic {topic} carries {t}, expected {' or '.join(expected_types)}")
    return list(bag.messages(topic))


@dataclass(frozen=True)
class StampedSeries:
    """Common part of the per-topic arrays: times of N messages.

    ``log_time_ns`` is the bag's receive time, ``stamp_ns`` the message header stamp (simulated
    time in a flap_ros run), ``t_s`` the header stamp in seconds (float64).
    """

    topic: str
    log_time_ns: np.ndarray
    stamp_ns: np.ndarray
    t_s: np.ndarray

    def __len__(self) -> int:
        return int(self.log_time_ns.size)


def _times(topic: str, msgs, stamp_getter=lambda m: m.header.stamp) -> dict:
    log = np.array([m.log_time_ns for m in msgs], dtype=np.int64)
    stamp = np.array([_stamp_ns(stamp_getter(m.message)) for m in msgs], dtype=np.int64)
    return {"topic": topic, "log_time_ns": log, "stamp_ns": stamp, "t_s": stamp * 1e-9}


def _xyz(v) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _xyzw(q) -> tuple[float, float, float, float]:
    return (q.x, q.y, q.z, q.w)


def _arr(rows, width: int) -> np.ndarray:
    return np.array(rows, dtype=np.float64).reshape(-1, width)


@dataclass(frozen=True)
class OdometrySeries(StampedSeries):
    """nav_msgs/Odometry as arrays (REP-103 / flap_ros: pose in ``frame_id``, twist in ``child_frame_id``).

    Attributes
    ----------
    position_m : (N, 3) position of ``child_frame_id``'s origin in ``frame_id`` [m]
    quat_xyzw : (N, 4) orientation of ``child_frame_id`` relative to ``frame_id`` (x, y, z, w)
    linear_m_s : (N, 3) linear velocity expressed in ``child_frame_id`` [m/s]
    angular_rad_s : (N, 3) angular velocity expressed in ``child_frame_id`` [rad/s]
    """

    frame_id: str = ""
    child_frame_id: str = ""
    position_m: np.ndarray = None
    quat_xyzw: np.ndarray = None
    linear_m_s: np.ndarray = None
    angular_rad_s: np.ndarray = None
    notes: tuple = ()


def odometry(bag: Bag, topic: str) -> OdometrySeries:
    """Arrays of a nav_msgs/Odometry topic (see :class:`OdometrySeries`)."""
    msgs = _collect(bag, topic, ("nav_msgs/msg/Odometry",))
    fid, n1 = _first_and_notes([m.message.header.frame_id for m in msgs], "frame_id")
    cid, n2 = _first_and_notes([m.message.child_frame_id for m in msgs], "child_frame_id")
    return OdometrySeries(
        **_times(topic, msgs), frame_id=fid, child_frame_id=cid,
        position_m=_arr([_xyz(m.message.pose.pose.position) for m in msgs], 3),
        quat_xyzw=_arr([_xyzw(m.message.pose.pose.orientation) for m in msgs], 4),
        linear_m_s=_arr([_xyz(m.message.twist.twist.linear) for m in msgs], 3),
        angular_rad_s=_arr([_xyz(m.message.twist.twist.angular) for m in msgs], 3),
        notes=n1 + n2)


@dataclass(frozen=True)
class ImuSeries(StampedSeries):
    """sensor_msgs/Imu as arrays, all expressed in ``frame_id`` (the sensor/body frame).

    Attributes
    ----------
    quat_xyzw : (N, 4) orientation estimate (x, y, z, w); NaN rows when covariance[0] == -1
    angular_velocity_rad_s : (N, 3) [rad/s]
    linear_acceleration_m_s2 : (N, 3) [m/s^2]
    """

    frame_id: str = ""
    quat_xyzw: np.ndarray = None
    angular_velocity_rad_s: np.ndarray = None
    linear_acceleration_m_s2: np.ndarray = None
    notes: tuple = ()


def imu(bag: Bag, topic: str) -> ImuSeries:
    """Arrays of a sensor_msgs/Imu topic (see :class:`ImuSeries`)."""
    msgs = _collect(bag, topic, ("sensor_msgs/msg/Imu",))
    fid, notes = _first_and_notes([m.message.header.frame_id for m in msgs], "frame_id")
    quat = _arr([_xyzw(m.message.orientation) for m in msgs], 4)
    unknown = np.array([m.message.orientation_covariance[0] == -1.0 for m in msgs], dtype=bool)
    if unknown.any():
        quat[unknown] = np.nan
    return ImuSeries(
        **_times(topic, msgs), frame_id=fid, quat_xyzw=quat,
        angular_velocity_rad_s=_arr([_xyz(m.message.angular_velocity) for m in msgs], 3),
        linear_acceleration_m_s2=_arr([_xyz(m.message.linear_acceleration) for m in msgs], 3),
        notes=notes)


@dataclass(frozen=True)
class JointStateSeries(StampedSeries):
    """sensor_msgs/JointState as (N, J) arrays over the union of joint names (first-seen order).

    Units are per joint (rad, rad/s, N m for revolute joints; m, m/s, N for prismatic); a joint
    absent from a message, or a message with an empty field, gives NaN.
    """

    names: tuple = ()
    position: np.ndarray = None
    velocity: np.ndarray = None
    effort: np.ndarray = None

    def column(self, name: str) -> int:
        """Column index of joint ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in {self.topic}; joints: {list(self.names)}") from None


def joint_state(bag: Bag, topic: str) -> JointStateSeries:
    """Arrays of a sensor_msgs/JointState topic (see :class:`JointStateSeries`)."""
    msgs = _collect(bag, topic, ("sensor_msgs/msg/JointState",))
    names: dict[str, int] = {}
    for m in msgs:
        for n in m.message.name:
            names.setdefault(n, len(names))
    out = {k: np.full((len(msgs), len(names)), np.nan) for k in ("position", "velocity", "effort")}
    for i, m in enumerate(msgs):
        cols = [names[n] for n in m.message.name]
        for key in out:
            values = list(getattr(m.message, key))
            if len(values) == len(cols) and cols:
                out[key][i, cols] = values
    return JointStateSeries(**_times(topic, msgs), names=tuple(names), **out)


@dataclass(frozen=True)
class WrenchSeries(StampedSeries):
    """geometry_msgs/WrenchStamped: ``force_N`` (N, 3) [N], ``torque_N_m`` (N, 3) [N m] in ``frame_id``."""

    frame_id: str = ""
    force_N: np.ndarray = None
    torque_N_m: np.ndarray = None
    notes: tuple = ()


def _stamped_vectors(bag: Bag, topic: str, cls, type_name: str, **fields):
    """A ``cls`` series of a stamped topic whose vectors are ``fields`` (``name=getter(message) -> xyz``)."""
    msgs = _collect(bag, topic, (type_name,))
    fid, notes = _first_and_notes([m.message.header.frame_id for m in msgs], "frame_id")
    arrays = {name: _arr([_xyz(get(m.message)) for m in msgs], 3) for name, get in fields.items()}
    return cls(**_times(topic, msgs), frame_id=fid, notes=notes, **arrays)


def wrench_stamped(bag: Bag, topic: str) -> WrenchSeries:
    """Arrays of a geometry_msgs/WrenchStamped topic."""
    return _stamped_vectors(bag, topic, WrenchSeries, "geometry_msgs/msg/WrenchStamped",
                            force_N=lambda m: m.wrench.force, torque_N_m=lambda m: m.wrench.torque)


@dataclass(frozen=True)
class Vector3Series(StampedSeries):
    """geometry_msgs/Vector3Stamped: ``vector`` (N, 3) in ``frame_id`` (units: see msg_docs)."""

    frame_id: str = ""
    vector: np.ndarray = None
    notes: tuple = ()


def vector3_stamped(bag: Bag, topic: str) -> Vector3Series:
    """Arrays of a geometry_msgs/Vector3Stamped topic."""
    return _stamped_vectors(bag, topic, Vector3Series, "geometry_msgs/msg/Vector3Stamped", vector=lambda m: m.vector)


@dataclass(frozen=True)
class TwistSeries(StampedSeries):
    """geometry_msgs/TwistStamped: ``linear_m_s``, ``angular_rad_s`` (N, 3) in ``frame_id``."""

    frame_id: str = ""
    linear_m_s: np.ndarray = None
    angular_rad_s: np.ndarray = None
    notes: tuple = ()


def twist_stamped(bag: Bag, topic: str) -> TwistSeries:
    """Arrays of a geometry_msgs/TwistStamped topic."""
    return _stamped_vectors(bag, topic, TwistSeries, "geometry_msgs/msg/TwistStamped",
                            linear_m_s=lambda m: m.twist.linear, angular_rad_s=lambda m: m.twist.angular)


def clock(bag: Bag, topic: str = "/clock") -> StampedSeries:
    """rosgraph_msgs/Clock: ``stamp_ns``/``t_s`` are the simulated time published."""
    msgs = _collect(bag, topic, ("rosgraph_msgs/msg/Clock",))
    return StampedSeries(**_times(topic, msgs, stamp_getter=lambda m: m.clock))


def diagnostics(bag: Bag, topic: str = "/diagnostics") -> list[dict]:
    """diagnostic_msgs/DiagnosticArray as tidy records, one per status entry.

    Each record: ``log_time_ns``, ``stamp_ns``, ``t_s``, ``name``, ``level`` (0 OK, 1 WARN,
    2 ERROR, 3 STALE), ``message``, ``hardware_id``, ``values`` (dict of the key/value pairs).
    """
    msgs = _collect(bag, topic, ("diagnostic_msgs/msg/DiagnosticArray",))
    out = []
    for m in msgs:
        stamp = _stamp_ns(m.message.header.stamp)
        for st in m.message.status:
            level = st.level
            if isinstance(level, (bytes, bytearray)):
                level = level[0] if level else 0
            out.append({"log_time_ns": m.log_time_ns, "stamp_ns": stamp, "t_s": stamp * 1e-9,
                        "name": st.name, "level": int(level), "message": st.message,
                        "hardware_id": st.hardware_id,
                        "values": {kv.key: kv.value for kv in st.values}})
    return out


#: type -> extraction helper, for :func:`extract`
EXTRACTORS: dict[str, Callable] = {
    "nav_msgs/msg/Odometry": odometry,
    "sensor_msgs/msg/Imu": imu,
    "sensor_msgs/msg/JointState": joint_state,
    "geometry_msgs/msg/WrenchStamped": wrench_stamped,
    "geometry_msgs/msg/Vector3Stamped": vector3_stamped,
    "geometry_msgs/msg/TwistStamped": twist_stamped,
    "rosgraph_msgs/msg/Clock": clock,
    "diagnostic_msgs/msg/DiagnosticArray": diagnostics,
}


def extract(bag: Bag, topic: str):
    """The arrays (or records) of ``topic``, chosen by its type from :data:`EXTRACTORS`."""
    t = bag.type_of(topic)
    try:
        fn = EXTRACTORS[t]
    except KeyError:
        raise TypeError(f"no array helper for {t} (topic {topic}); iterate bag.messages({topic!r}) "
                        f"instead. Helpers exist for: {', '.join(EXTRACTORS)}") from None
    return fn(bag, topic)


def extract_topics(bag: Bag, topics: Iterable[str]) -> tuple[dict, list[str]]:
    """Extract every present topic of ``topics``; returns ``(arrays by topic, missing topic names)``.

    For analyses that degrade gracefully: metrics needing a missing topic are left out by the
    caller, and the missing names are reported.
    """
    topics = list(topics)
    missing = bag.missing(topics)
    return {t: extract(bag, t) for t in topics if t not in missing}, missing
