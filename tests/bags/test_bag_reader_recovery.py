"""A cut or damaged bag is read up to its last intact record, and the reader says how much it got.

Ground truth comes from the *complete* file through the ``mcap`` library's own reader (summary,
chunk indexes, message indexes): for a cut at byte X, the recoverable messages of an uncompressed
file are exactly those whose Message record ends at or before X. Files are written by
mcap-ros2-support (uncompressed and zstd) and by flap_ros' BagWriter.
"""
from __future__ import annotations

import io
import struct
from dataclasses import dataclass
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import MessageIndex

from flap_ros.bags import reader as br
from tests.bags.test_bag_reader import TOPIC_TYPES, write_reference_bag

STEPS = 120
SMALL_TOPICS = {t: TOPIC_TYPES[t] for t in ("/flap/state", "/flap/wing_angles", "/clock")}


@dataclass
class Truth:
    data: bytes
    order: list            # (topic, sequence) in file order
    record_end: list       # absolute end of each message record (uncompressed files), else None
    chunk_of: list         # chunk number of each message
    chunks: list           # (start, end) of each chunk record
    summary_start: int
    compressed: bool


def ground_truth(path: Path) -> Truth:
    data = path.read_bytes()
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        order = [(ch.topic, msg.sequence) for _s, ch, msg in reader.iter_messages(log_time_order=False)]
    entries = []  # (abs start or chunk-relative, chunk number, channel)
    chunks = []
    for k, ci in enumerate(sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)):
        chunks.append((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length))
        for _cid, off in ci.message_index_offsets.items():
            _op, length = struct.unpack_from("<BQ", data, off)
            mi = MessageIndex.read(ReadDataStream(io.BytesIO(data[off + 9: off + 9 + length])))
            for _log, rec_off in mi.records:
                entries.append((ci.chunk_start_offset, rec_off, k, ci.compression))
    entries.sort()
    entries = [(c_start + (9 + 8 + 8 + 8 + 4 + 4 + len(comp) + 8) + off, k, comp)
               for c_start, off, k, comp in entries]
    compressed = any(c for _s, _k, c in entries)
    record_end = []
    for start, _k, comp in entries:
        if comp:
            record_end.append(None)
        else:
            _op, length = struct.unpack_from("<BQ", data, start)
            record_end.append(start + 9 + length)
    # the DataEnd record is the 13 bytes before the summary section
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
    assert data[summary_start - 13] == 0x0F, "DataEnd expected right before the summary"
    assert len(order) == len(entries)
    return Truth(data, order, record_end, [k for _s, k, _c in entries], chunks, summary_start, compressed)


def _write_flap_bag(path: Path) -> None:
    pytest.importorskip("rclpy")
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock

    from flap_ros.ros.bag_writer import BagWriter

    with BagWriter(path.parent / path.stem, chunk_size_bytes=4096, flush_interval_s=None) as bag:
        for i in range(STEPS):
            m = Odometry()
            m.header.stamp.nanosec = i
            m.pose.pose.position.x = float(i)
            bag.write("/flap/state", m, log_time_ns=10 * i)
            c = Clock()
            c.clock.nanosec = i
            bag.write("/clock", c, log_time_ns=10 * i + 1)


@pytest.fixture(scope="module", params=["mcap_ros2-none", "mcap_ros2-zstd", "flap_ros-writer"])
def source(request, tmp_path_factory) -> tuple[str, Path, Truth]:
    d = tmp_path_factory.mktemp(request.param.replace("-", "_"))
    if request.param == "flap_ros-writer":
        _write_flap_bag(d / "bag.mcap")
        path = d / "bag" / "bag_0.mcap"
    else:
        path = d / "bag.mcap"
        write_reference_bag(path, n=STEPS, chunk_size=4096, compression=request.param.split("-")[1],
                            topics=SMALL_TOPICS)
    return request.param, path, ground_truth(path)


def _cut_offsets(t: Truth) -> dict[str, int]:
    mid = t.chunks[len(t.chunks) // 2]
    return {
        "inside_first_chunk": t.chunks[0][0] + (t.chunks[0][1] - t.chunks[0][0]) * 3 // 4,
        "mid_chunk": (mid[0] + mid[1]) // 2,
        "chunk_boundary": t.chunks[len(t.chunks) // 3][1],
        "one_byte_into_chunk_header": t.chunks[2][0] + 20,
        "before_data_end": t.summary_start - 13,
        "inside_summary": (t.summary_start + len(t.data) - 28) // 2,
        "inside_footer": len(t.data) - 12,
        "closing_magic_cut": len(t.data) - 1,
    }


@pytest.mark.parametrize("where", ["inside_first_chunk", "mid_chunk", "chunk_boundary",
                                   "one_byte_into_chunk_header", "before_data_end", "inside_summary",
                                   "inside_footer", "closing_magic_cut"])
def test_cut_file_reads_up_to_last_intact_record(source, where, tmp_path):
    name, _path, t = source
    cut = _cut_offsets(t)[where]
    p = tmp_path / "cut.mcap"
    p.write_bytes(t.data[:cut])
    in_chunks = sum(1 for k in t.chunk_of if t.chunks[k][1] <= cut)
    with br.open_bag(p) as bag:
        got = [(m.topic, m.sequence) for m in bag.messages(decode=False)]
        rec = bag.recovery
        decoded = [m.message for m in bag.messages()]      # every recovered message decodes
    file_order = sorted(got, key=t.order.index)
    assert file_order == t.order[: len(got)], "recovered messages must be the file's first ones"
    if t.compressed:
        # whole chunks before the cut, plus what the decompressor salvages from the cut chunk
        cut_chunk = [k for k, (s, e) in enumerate(t.chunks) if s < cut < e]
        upper = in_chunks + (sum(1 for k in t.chunk_of if k == cut_chunk[0]) if cut_chunk else 0)
        assert in_chunks <= len(got) <= upper
    else:
        expected = sum(1 for e in t.record_end if e <= cut)
        assert len(got) == expected, f"{name} cut {where} at {cut}"
    assert len(decoded) == len(got)
    f = rec.files[0]
    assert not rec.complete and rec.warning and f"recovered {len(got)} messages" in rec.warning
    assert f.messages == len(got) and f.file_size == cut
    assert 0 < f.intact_until <= cut and f.lost_bytes == cut - f.intact_until
    assert f.problem and f.first_bad_offset is not None
    if where in ("before_data_end", "inside_summary", "inside_footer", "closing_magic_cut"):
        assert len(got) == len(t.order), "a missing or cut summary loses no message"
    if where == "before_data_end":
        assert "without summary" in f.problem and f.lost_bytes == 0
    if where == "mid_chunk" and not t.compressed:
        assert f.salvaged_from_partial_chunk == len(got) - in_chunks > 0


def test_crc_mismatch_skips_one_chunk_and_reads_on(source, tmp_path):
    name, _path, t = source
    k = len(t.chunks) // 2
    start, end = t.chunks[k]
    data = bytearray(t.data)
    data[end - 3] ^= 0xFF                       # a byte of the chunk's records
    p = tmp_path / "crc.mcap"
    p.write_bytes(bytes(data))
    with br.open_bag(p) as bag:
        got = [(m.topic, m.sequence) for m in bag.messages(decode=False)]
        f = bag.recovery.files[0]
    lost = {i for i, kk in enumerate(t.chunk_of) if kk == k}
    assert sorted(got, key=t.order.index) == [x for i, x in enumerate(t.order) if i not in lost]
    assert [o for o, _r in f.skipped_chunks] == [start]
    assert ("CRC" in f.skipped_chunks[0][1]) or ("decompression" in f.skipped_chunks[0][1])
    assert f.messages_expected == len(t.order) and not f.complete
    assert "summary lists" in bag.recovery.warning


def test_broken_framing_stops_the_scan(source, tmp_path):
    _name, _path, t = source
    k = len(t.chunks) // 2
    data = bytearray(t.data)
    data[t.chunks[k][0]] = 0x00                 # the chunk's opcode: not a valid record any more
    p = tmp_path / "op.mcap"
    p.write_bytes(bytes(data))
    with br.open_bag(p) as bag:
        f = bag.recovery.files[0]
        n = bag.message_count
    assert n == sum(1 for kk in t.chunk_of if kk < k)
    assert f.intact_until == t.chunks[k][0] and "unknown record opcode" in f.problem


def test_no_crc_damaged_inner_record_keeps_the_rest(tmp_path):
    """rosbag2 writes chunks without CRC: a broken inner record drops the rest of that chunk only."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    from tests.bags.test_bag_reader import _definition, reference_messages

    p = tmp_path / "nocrc.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh, chunk_size=4096, compression=CompressionType.NONE, enable_crcs=False)
        schema = w.register_msgdef("nav_msgs/msg/Odometry", _definition("nav_msgs/msg/Odometry"))
        for i in range(STEPS):
            w.write_message("/flap/state", schema, reference_messages(i)["/flap/state"], log_time=i, sequence=i)
        w.finish()
    t = ground_truth(p)
    k = len(t.chunks) // 2
    in_k = [i for i, kk in enumerate(t.chunk_of) if kk == k]
    victim = in_k[2]                            # third message of that chunk
    start = t.record_end[victim - 1]            # its record starts where the previous one ends
    data = bytearray(t.data)
    struct.pack_into("<Q", data, start + 1, 10**9)   # absurd record length
    p2 = tmp_path / "nocrc_damaged.mcap"
    p2.write_bytes(bytes(data))
    with br.open_bag(p2) as bag:
        seqs = [m.sequence for m in bag.messages(decode=False)]
        f = bag.recovery.files[0]
    lost = set(in_k[2:])
    assert seqs == [i for i in range(STEPS) if i not in lost]
    assert len(f.skipped_chunks) == 1 and "overruns" in f.skipped_chunks[0][1]
