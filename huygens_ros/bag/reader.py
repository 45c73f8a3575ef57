"""Open and validate a bag (rosbag2 directory or bare .mcap) and read it in log-time order.

Everything a user can get wrong with a path ends in one :class:`BagError` line: missing
path, not a bag, unreadable metadata.yaml, truncated or corrupt MCAP, unknown types.
"""

from __future__ import annotations

import functools
import heapq
import io
import json
import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, NamedTuple

import yaml
import zstandard  # mcap depends on it
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Header, Metadata, MetadataIndex, Schema, Statistics

from huygens_ros.bag import schemas
from huygens_ros.bag.files import being_written, locate, open_regular
from huygens_ros.bag.writer import ROSBAG2_RECORD, RUN_RECORD
from huygens_ros.errors import BagError

MAGIC = b"\x89MCAP0\r\n"
FOOTER_LENGTH = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc
# Errors that a damaged file raises from inside mcap, struct or the decompressors (lz4
# raises RuntimeError).  Caught only around reading, never around a caller's code.
_DECODE_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    struct.error,
    zlib.error,
    zstandard.ZstdError,
    ValueError,
    KeyError,
    EOFError,
    RuntimeError,
)


# A dataclass, not a NamedTuple: a field named `count` would shadow tuple.count.
@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: type, offered QoS profiles (metadata v9 dicts), message count."""

    msgtype: str
    qos: list[dict[str, Any]]
    count: int


@dataclass(frozen=True)
class _Source:
    bag: Path  # what the user named (directory or file), for messages
    mcap: Path
    info: dict[str, Any] | None  # rosbag2_bagfile_information, when there is one


def _repair_hint(path: Path) -> str:
    return f"run `huygens-rig repair {path}`"


def _unfinished(source: _Source) -> str:
    """Why a file has no summary: its writer is still at work, or it died."""
    if being_written(source.mcap):
        return f"{source.bag}: still being recorded (another process holds its lock); try later"
    return f"{source.bag}: truncated; {_repair_hint(source.bag)}"


def _locate(path: Path) -> _Source:
    found = locate(path)
    return _Source(found.bag, found.mcap, found.info)


class _ChunkRef(NamedTuple):
    """What messages() needs of a chunk index, kept small: a day of 1 s chunks is 86 400.

    `pairs` is the index's raw (channel u16, message index offset u64) list.
    """

    start: int
    end: int
    offset: int
    length: int
    index_length: int
    pairs: bytes

    def channel_offsets(self) -> dict[int, int]:
        return dict(struct.iter_unpack("<HQ", self.pairs))


@dataclass
class _Index:
    header: Header
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    statistics: Statistics | None
    chunks: list[_ChunkRef]
    metadata: list[MetadataIndex]


_RECORD_HEAD = struct.Struct("<BQ")
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")


def _chunk_ref(body: bytes) -> _ChunkRef:
    start, end, offset, length, n = _CHUNK_INDEX_HEAD.unpack_from(body)
    at = _CHUNK_INDEX_HEAD.size
    pairs = body[at : at + n]
    if len(pairs) != n or n % 10:
        raise McapError("chunk index record is malformed")
    (index_length,) = struct.unpack_from("<Q", body, at + n)
    return _ChunkRef(start, end, offset, length, index_length, pairs)


def _read_index(source: _Source) -> _Index:
    """Header, summary and chunk indexes, checked against the footer and its CRC.

    Parsed here with struct rather than by mcap's reader, which takes ~30 us per chunk
    index: a simulated day recorded with 1 s chunks has 86 400 of them.
    """
    path, bag = source.mcap, source.bag
    try:
        with open_regular(path) as fh:
            size = os.fstat(fh.fileno()).st_size
            head = fh.read(len(MAGIC))
            if size >= len(MAGIC) + FOOTER_LENGTH + len(MAGIC):
                fh.seek(-(FOOTER_LENGTH + len(MAGIC)), os.SEEK_END)
                tail = fh.read()
            else:
                tail = b""
            if head != MAGIC:
                msg = f"{bag}: not an MCAP file (bad magic)" if head else f"{bag}: empty file"
                raise BagError(msg)
            if not tail.endswith(MAGIC) or tail[0] != 0x02:
                raise BagError(_unfinished(source))
            _check_summary_crc(fh, tail, size, bag)
            fh.seek(len(MAGIC))
            opcode, length = _RECORD_HEAD.unpack(fh.read(_RECORD_HEAD.size))
            if opcode != Opcode.HEADER or length > size:
                raise McapError("the first record is not a header")
            header = Header.read(_stream(fh.read(length)))
            summary_start, summary_offset_start = struct.unpack_from("<QQ", tail, 9)
            footer_start = size - len(MAGIC) - FOOTER_LENGTH
            index = _Index(header, {}, {}, None, [], [])
            if summary_start:
                end = summary_offset_start or footer_start
                fh.seek(summary_start)
                pos = summary_start
                while pos < end:
                    opcode, length = _RECORD_HEAD.unpack(fh.read(_RECORD_HEAD.size))
                    body = fh.read(length)
                    if len(body) != length or pos + 9 + length > end:
                        raise McapError(f"summary record at byte {pos} overruns the summary")
                    pos += 9 + length
                    _summary_record(index, opcode, body)
    except OSError as exc:
        msg = f"{path}: cannot read: {exc.strerror}"
        raise BagError(msg) from None
    except _DECODE_ERRORS as exc:
        msg = f"{bag}: MCAP corrupt ({type(exc).__name__}: {exc}); {_repair_hint(bag)}"
        raise BagError(msg) from None
    if index.header.profile != schemas.PROFILE:
        msg = f"{bag}: MCAP profile is {index.header.profile!r}, not 'ros2'"
        raise BagError(msg)
    if index.statistics is None:
        msg = f"{bag}: MCAP has no summary index (unfinished write); {_repair_hint(bag)}"
        raise BagError(msg)
    index.chunks.sort(key=lambda c: (c.start, c.offset))
    return index


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _summary_record(index: _Index, opcode: int, body: bytes) -> None:
    if opcode == Opcode.CHUNK_INDEX:
        index.chunks.append(_chunk_ref(body))
    elif opcode == Opcode.SCHEMA:
        schema = Schema.read(_stream(body))
        index.schemas[schema.id] = schema
    elif opcode == Opcode.CHANNEL:
        channel = Channel.read(_stream(body))
        index.channels[channel.id] = channel
    elif opcode == Opcode.STATISTICS:
        index.statistics = Statistics.read(_stream(body))
    elif opcode == Opcode.METADATA_INDEX:
        index.metadata.append(MetadataIndex.read(_stream(body)))


def _check_summary_crc(fh: BinaryIO, tail: bytes, size: int, bag: Path) -> None:
    """The footer's CRC covers the summary section and the footer up to the CRC itself."""
    summary_start, _, expected = struct.unpack_from("<QQI", tail, 9)
    footer_start = size - len(MAGIC) - FOOTER_LENGTH
    if expected == 0 or summary_start == 0:
        return  # the writer chose not to checksum, or there is no summary
    if not len(MAGIC) <= summary_start <= footer_start:
        msg = f"{bag}: MCAP corrupt (summary offset {summary_start} outside the file)"
        raise BagError(msg)
    fh.seek(summary_start)
    crc = 0
    left = footer_start + FOOTER_LENGTH - 4 - summary_start
    while left > 0:
        block = fh.read(min(left, 1 << 20))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    if crc != expected:
        msg = f"{bag}: MCAP corrupt (summary CRC mismatch); {_repair_hint(bag)}"
        raise BagError(msg)


def _qos_from_channel(metadata: dict[str, str], *, where: str) -> list[dict[str, Any]]:
    text = metadata.get("offered_qos_profiles", "")
    if not text:
        return []
    try:
        profiles = schemas.yaml_load(text)
        if not isinstance(profiles, list):
            raise TypeError("not a list")
        return [schemas.normalize_qos(p) for p in profiles]
    except (yaml.YAMLError, TypeError, BagError) as exc:
        msg = f"{where}: offered_qos_profiles unreadable: {exc}"
        raise BagError(msg) from None


@functools.cache
def _zstd() -> zstandard.ZstdDecompressor:
    return zstandard.ZstdDecompressor()


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        return _zstd().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        out: bytes = lz4.frame.decompress(data)  # lz4 ships no type information
        return out
    if compression == "":
        return data
    raise McapError(f"unsupported chunk compression {compression!r}")


_CHUNK_HEAD = struct.Struct("<BQQQQII")  # opcode, length, start, end, size, crc, name length
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel, entries' byte length
_MESSAGE_OPCODE = int(Opcode.MESSAGE)


def _chunk_data(record: bytes) -> bytes:
    """The uncompressed records of a chunk record, checked against its size and CRC."""
    opcode, length, _, _, size, crc, name_length = _CHUNK_HEAD.unpack_from(record)
    if opcode != Opcode.CHUNK or length + 9 != len(record):
        raise McapError("chunk index points at something that is not a whole chunk")
    at = _CHUNK_HEAD.size
    compression = record[at : at + name_length].decode()
    (data_length,) = struct.unpack_from("<Q", record, at + name_length)
    at += name_length + 8
    if at + data_length != len(record):
        raise McapError("chunk sizes do not add up")
    data = _decompress(compression, record[at:], size)
    if len(data) != size or (crc and zlib.crc32(data) != crc):
        raise McapError("chunk CRC mismatch")
    return data


def _message_at(data: bytes, pos: int) -> tuple[int, int, bytes]:
    opcode, length, channel, _, log_time, _ = _MESSAGE_HEAD.unpack_from(data, pos)
    stop = pos + 9 + length
    if opcode != Opcode.MESSAGE or length < 22 or stop > len(data):
        raise McapError(f"no whole message record at chunk byte {pos}")
    return channel, log_time, data[pos + 31 : stop]


def _scan_chunk(
    data: bytes, channels: frozenset[int] | None, start_ns: int | None
) -> list[tuple[int, int, int, bytes]]:
    """(log time, byte in chunk, channel, payload) of the wanted messages, by a scan."""
    out = []
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        stop = pos + 9 + length
        if stop > end:
            raise McapError("record overruns its chunk")
        if opcode == _MESSAGE_OPCODE:  # inline _message_at: this loop is playback's pace
            if length < 22:
                raise McapError(f"no whole message record at chunk byte {pos}")
            _, _, channel, _, log_time, _ = _MESSAGE_HEAD.unpack_from(data, pos)
            if (channels is None or channel in channels) and (
                start_ns is None or log_time >= start_ns
            ):
                out.append((log_time, pos, channel, data[pos + 31 : stop]))
        pos = stop
    return out


def _indexed_chunk(
    data: bytes, indexes: bytes, ref: _ChunkRef, wanted: dict[int, int], start_ns: int | None
) -> list[tuple[int, int, int, bytes]]:
    """The same as _scan_chunk for a few channels, through their message indexes."""
    out = []
    base = ref.offset + ref.length
    for channel, offset in wanted.items():
        at = offset - base
        if not 0 <= at <= len(indexes) - _INDEX_HEAD.size:
            raise McapError("message index offset outside the chunk's indexes")
        opcode, length, indexed, size = _INDEX_HEAD.unpack_from(indexes, at)
        body = indexes[at + _INDEX_HEAD.size : at + _INDEX_HEAD.size + size]
        if opcode != Opcode.MESSAGE_INDEX or indexed != channel or len(body) != size:
            raise McapError("message index record is malformed")
        for log_time, pos in struct.iter_unpack("<QQ", body):
            if start_ns is None or log_time >= start_ns:
                found, t, payload = _message_at(data, pos)
                if found != channel or t != log_time:
                    raise McapError("message index disagrees with its chunk")
                out.append((log_time, pos, channel, payload))
    return out


class BagReader:
    """A validated bag.  Cheap to hold: files are opened only while reading messages."""

    def __init__(self, source: _Source, index: _Index) -> None:
        self.path = source.bag
        self.mcap_path = source.mcap
        self._info = source.info
        self._index = index
        stats = index.statistics
        assert stats is not None
        self.message_count: int = stats.message_count
        self.start_ns: int | None = stats.message_start_time if stats.message_count else None
        self.end_ns: int | None = stats.message_end_time if stats.message_count else None
        self._channel_types: dict[int, str] = {}
        self._channel_ids: dict[str, int] = {}
        topics: dict[str, TopicInfo] = {}
        for channel in index.channels.values():
            where = f"{self.path}: topic {channel.topic!r}"
            schema = index.schemas.get(channel.schema_id)
            if schema is None:
                msg = f"{where} has no schema"
                raise BagError(msg)
            msgtype = schemas.check_known(schema.name, topic=channel.topic)
            if channel.message_encoding != schemas.MESSAGE_ENCODING:
                msg = f"{where} is encoded as {channel.message_encoding!r}, not 'cdr'"
                raise BagError(msg)
            if channel.topic in topics:
                msg = f"{where} appears on more than one channel"
                raise BagError(msg)
            self._channel_types[channel.id] = msgtype
            self._channel_ids[channel.topic] = channel.id
            topics[channel.topic] = TopicInfo(
                msgtype,
                _qos_from_channel(channel.metadata, where=where),
                stats.channel_message_counts.get(channel.id, 0),
            )
        self.topics: dict[str, TopicInfo] = topics
        self.metadata: dict[str, Any] = self._run_parameters()

    @property
    def duration_ns(self) -> int:
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns

    def messages(
        self, topics: Iterable[str] | None = None, start_ns: int | None = None
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, msgtype, log_time_ns, raw CDR) in log-time order, from `start_ns` on.

        Messages with equal log times come in file order.  Corruption found on the way
        (a chunk that fails its CRC, say) raises BagError after the messages before it.
        """
        wanted: frozenset[int] | None = None
        if topics is not None:
            names = [topics] if isinstance(topics, str) else list(topics)
            unknown = [t for t in names if t not in self.topics]
            if unknown:
                msg = f"{self.path}: no topic {unknown[0]!r} in this bag"
                raise BagError(msg)
            wanted = frozenset(self._channel_ids[t] for t in names)
        if not self._index.chunks:
            yield from self._messages_unchunked(wanted, start_ns)
            return
        names_by_id = {cid: ch.topic for cid, ch in self._index.channels.items()}
        types = self._channel_types
        chunks = [c for c in self._index.chunks if start_ns is None or c.end >= start_ns]
        position = "start"
        # A merge on (log time, chunk offset, byte in chunk): chunks may overlap in time
        # (topics are monotone only one by one), and a chunk enters the heap at its start
        # time with byte -1, so it is opened before any message it could precede.
        heap: list[tuple[int, int, int, int, bytes]] = []
        next_chunk = 0
        try:
            with open_regular(self.mcap_path) as fh:
                while heap or next_chunk < len(chunks):
                    if next_chunk < len(chunks) and (
                        not heap
                        or (chunks[next_chunk].start, chunks[next_chunk].offset, -1) < heap[0][:3]
                    ):
                        ref = chunks[next_chunk]
                        next_chunk += 1
                        for item in self._read_chunk(fh, ref, wanted, start_ns):
                            heapq.heappush(heap, (item[0], ref.offset, *item[1:]))
                        continue
                    t, _, _, channel, data = heapq.heappop(heap)
                    position = f"log time {t}"
                    yield names_by_id[channel], types[channel], t, data
        except OSError as exc:
            msg = f"{self.mcap_path}: cannot read: {exc.strerror}"
            raise BagError(msg) from None
        except _DECODE_ERRORS + (IndexError,) as exc:
            msg = (
                f"{self.path}: MCAP corrupt after {position} ({type(exc).__name__}: {exc}); "
                f"{_repair_hint(self.path)}"
            )
            raise BagError(msg) from None

    @staticmethod
    def _read_chunk(
        fh: BinaryIO, ref: _ChunkRef, wanted: frozenset[int] | None, start_ns: int | None
    ) -> list[tuple[int, int, int, bytes]]:
        offsets = ref.channel_offsets() if ref.pairs else None
        if wanted is not None and offsets is not None:
            present = {c: o for c, o in offsets.items() if c in wanted}
            if not present:
                return []  # the chunk holds none of the wanted topics: not even read
        fh.seek(ref.offset)
        # For a few topics of many, their message indexes (right after the chunk) spare
        # walking every record: a sparse topic then costs one lookup per message.
        sparse = wanted is not None and offsets is not None and 2 * len(present) < len(offsets)
        blob = fh.read(ref.length + (ref.index_length if sparse else 0))
        data = _chunk_data(blob[: ref.length])
        if sparse:
            return _indexed_chunk(data, blob[ref.length :], ref, present, start_ns)
        return _scan_chunk(data, wanted, start_ns)

    def _messages_unchunked(
        self, wanted: frozenset[int] | None, start_ns: int | None
    ) -> Iterator[tuple[str, str, int, bytes]]:
        # Files without chunk indexes (not ours) are rare: mcap's linear reader will do.
        names = None if wanted is None else [self._index.channels[c].topic for c in wanted]
        try:
            with open_regular(self.mcap_path) as fh:
                reader = SeekingReader(fh, validate_crcs=True)
                for _, channel, message in reader.iter_messages(
                    topics=names, start_time=start_ns, log_time_order=True
                ):
                    yield (
                        channel.topic,
                        self._channel_types[channel.id],
                        message.log_time,
                        message.data,
                    )
        except OSError as exc:
            msg = f"{self.mcap_path}: cannot read: {exc.strerror}"
            raise BagError(msg) from None
        except _DECODE_ERRORS as exc:
            msg = f"{self.path}: MCAP corrupt ({type(exc).__name__}: {exc})"
            raise BagError(msg) from None

    @staticmethod
    def deserialize(msgtype: str, raw: bytes) -> Any:
        return deserialize(msgtype, raw)

    def close(self) -> None:
        """Nothing is held open between reads; kept for symmetry with the writer."""

    def __enter__(self) -> BagReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _run_parameters(self) -> dict[str, Any]:
        # Our own record is lossless JSON; rosbag2's custom_data only holds strings.
        records = self._read_metadata_records({RUN_RECORD, ROSBAG2_RECORD})
        if RUN_RECORD in records:
            out: dict[str, Any] = {}
            for key, text in records[RUN_RECORD].items():
                try:
                    out[key] = json.loads(text)
                except ValueError:
                    out[key] = text
            return out
        serialized = records.get(ROSBAG2_RECORD, {}).get("serialized_metadata")
        if serialized:
            try:
                info = schemas.yaml_load(serialized)
                custom = info.get("custom_data") if isinstance(info, dict) else None
                if isinstance(custom, dict):
                    return dict(custom)
            except yaml.YAMLError:
                pass
        if self._info is not None and isinstance(self._info.get("custom_data"), dict):
            return dict(self._info["custom_data"])
        return {}

    def _read_metadata_records(self, names: set[str]) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        indexes = [m for m in self._index.metadata if m.name in names]
        if not indexes:
            return out
        try:
            with open_regular(self.mcap_path) as fh:
                for entry in indexes:
                    fh.seek(entry.offset)
                    record = fh.read(entry.length)
                    opcode, length = _RECORD_HEAD.unpack_from(record)
                    if opcode != Opcode.METADATA or length + 9 != len(record):
                        raise McapError(f"metadata index {entry.name!r} points elsewhere")
                    metadata = Metadata.read(_stream(record[9:]))
                    out[metadata.name] = dict(metadata.metadata)
        except OSError as exc:
            msg = f"{self.mcap_path}: cannot read: {exc.strerror}"
            raise BagError(msg) from None
        except _DECODE_ERRORS as exc:
            msg = f"{self.path}: MCAP metadata record corrupt ({exc})"
            raise BagError(msg) from None
        return out


def open_bag(path: str | os.PathLike[str]) -> BagReader:
    """Validate a bag directory or .mcap file and return its reader (BagError otherwise)."""
    source = _locate(Path(path))
    return BagReader(source, _read_index(source))


def deserialize(msgtype: str, raw: bytes) -> Any:
    """Raw CDR -> rclpy message object of a std_msgs/rosgraph_msgs type."""
    from rclpy.serialization import deserialize_message

    cls = schemas.message_class(msgtype)
    try:
        return deserialize_message(raw, cls)
    # rclpy's C layer raises its own error types (RMWError) and, through the generated
    # message classes, whatever their setters raise: anything here is a bad message.
    except Exception as exc:  # noqa: BLE001
        msg = f"cannot deserialize {len(raw)} bytes as {msgtype}: {exc}"
        raise BagError(msg) from None
