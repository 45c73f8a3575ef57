"""Streaming rosbag2 (MCAP storage) writer with a bounded loss window.

The bag is a directory ``NAME/`` holding ``metadata.yaml`` and ``NAME_0.mcap``, laid out
as rosbag2 (metadata version 9) writes them, so that ``ros2 bag info/play`` and Foxglove
read it.  Messages go into zstd-compressed MCAP chunks; a chunk is closed and handed to
the OS when it reaches ``chunk_size`` bytes *or* when the log time has advanced
``flush_every_ns`` since the chunk began, so that a SIGKILL loses at most that much
simulated time (``huygens-rig repair`` recovers the rest).

The records are written by :class:`McapFileWriter` with mcap's own record classes; see
its docstring for why not :class:`mcap.writer.Writer`.
"""

from __future__ import annotations

import json
import os
import stat
import struct
import sys
import tempfile
import zlib
from array import array
from collections.abc import Callable, Iterable
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from huygens_ros import __version__
from huygens_ros.bag import schemas
from huygens_ros.bag.files import METADATA_FILE, lock_for_writing, stat_path
from huygens_ros.errors import BagError

METADATA_VERSION = 9
STORAGE_ID = "mcap"
# MCAP metadata record names: rosbag2's own (read by `ros2 bag info file.mcap`), and ours,
# which is written at open so the run parameters survive a crash.
ROSBAG2_RECORD = "rosbag2"
RUN_RECORD = "huygens_ros"
PACKAGE_VERSION_KEY = "huygens_ros_version"

DEFAULT_CHUNK_SIZE = 1024 * 1024

Compression = Literal["zstd", "lz4", "none"]
_COMPRESSION: tuple[Compression, ...] = ("zstd", "lz4", "none")


def ros_distro() -> str:
    """The distribution rosbag2 would record: $ROS_DISTRO, else the wheels' (Kilted)."""
    return os.environ.get("ROS_DISTRO") or "kilted"


def encode_run_parameters(metadata: dict[str, Any]) -> tuple[dict[str, str], dict[str, str]]:
    """(MCAP record, custom_data) for the run parameters.

    The MCAP record keeps every value as JSON, so types survive the round trip; rosbag2's
    custom_data is a string map, so strings go in as they are and the rest as JSON.
    """
    if not isinstance(metadata, dict):
        msg = f"bag metadata must be a dict, got {type(metadata).__name__}"
        raise BagError(msg)
    record: dict[str, str] = {}
    custom: dict[str, str] = {}
    for key, value in metadata.items():
        if not isinstance(key, str) or not key:
            msg = f"bag metadata key {key!r} is not a non-empty string"
            raise BagError(msg)
        try:
            text = json.dumps(value, sort_keys=True, allow_nan=True)
        except (TypeError, ValueError) as exc:
            msg = f"bag metadata {key!r} is not JSON-serializable: {exc}"
            raise BagError(msg) from None
        record[key] = text
        custom[key] = value if isinstance(value, str) else text
    return record, custom


def qos_yaml(profiles: list[dict[str, Any]]) -> str:
    """Channel metadata ``offered_qos_profiles``: the YAML rosbag2 dumps (block style)."""
    if not profiles:
        return ""
    return schemas.yaml_dump(profiles)


def bag_metadata(
    *,
    file_name: str,
    topics: Iterable[tuple[str, str, list[dict[str, Any]], int]],
    start_ns: int | None,
    end_ns: int | None,
    custom_data: dict[str, str],
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order.

    `topics` yields (name, msgtype, qos profiles, message count).
    """
    start = start_ns if start_ns is not None else 0
    duration = (end_ns - start_ns) if start_ns is not None and end_ns is not None else 0
    entries = []
    total = 0
    for name, msgtype, qos, count in topics:
        total += count
        entries.append(
            {
                "topic_metadata": {
                    "name": name,
                    "type": msgtype,
                    "serialization_format": schemas.MESSAGE_ENCODING,
                    "offered_qos_profiles": qos,
                    "type_description_hash": schemas.type_hash(msgtype),
                },
                "message_count": count,
            }
        )
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": entries,
        # Chunk compression is inside the MCAP; these name rosbag2's file/message modes.
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [
            {
                "path": file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": total,
            }
        ],
        "custom_data": dict(custom_data),
        "ros_distro": ros_distro(),
    }


def dump_bag_metadata(info: dict[str, Any]) -> str:
    return schemas.yaml_dump(info)


def write_metadata_file(directory: Path, info: dict[str, Any], *, durable: bool = True) -> None:
    """Replace ``metadata.yaml`` atomically: a reader sees the old file or the new one.

    `durable` also fsyncs it; a provisional file need not be, since a killed process
    loses nothing the kernel already has (only a power cut would).
    """
    text = schemas.yaml_dump({"rosbag2_bagfile_information": info})
    target = directory / METADATA_FILE
    tmp = directory / f".{METADATA_FILE}.tmp"
    with open(tmp, "w", encoding="utf-8") as out:
        out.write(text)
        if durable:
            out.flush()
            os.fsync(out.fileno())
    os.replace(tmp, target)


_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish time
_INDEX_HEADER = struct.Struct("<BQHI")  # opcode, length, channel, byte length of entries
_MAGIC = b"\x89MCAP0\r\n"
_COPY_BLOCK = 1 << 20


def encode_record(record: McapRecord) -> bytes:
    """One record's bytes: opcode, length and body."""
    builder = RecordBuilder()
    record.write(builder)
    data: bytes = builder.end()  # mcap leaves RecordBuilder.end unannotated
    return data


def _compressor(compression: str) -> Callable[[bytes], bytes]:
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor(level=3).compress
    if compression == "lz4":
        import lz4.frame

        compress: Callable[[bytes], bytes] = lz4.frame.compress  # lz4 ships no types
        return compress
    return bytes


class McapFileWriter:
    """MCAP records written one by one, with chunks closed only when we say so.

    Why not :class:`mcap.writer.Writer`: it spends ~12 us per message in its record
    builder, and it keeps every chunk index in memory (~1.3 kB per chunk; with a chunk per
    simulated second that is ~115 MB per simulated day).  Here messages are packed with
    one struct call, chunk indexes are spilled to an unlinked temporary file next to the
    bag, and every other record is serialized by mcap's own record classes.

    Layout: header and metadata records, schemas and channels outside chunks as soon as
    they are added (so a truncated file still defines every channel it has messages for),
    then chunks each followed by their message indexes, then the summary: schemas,
    channels, statistics, chunk indexes, metadata indexes and summary offsets.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        compression: Compression = "zstd",
        spill_dir: str | os.PathLike[str] | None = None,
        library: str = f"huygens_ros/{__version__}",
    ) -> None:
        if compression not in _COMPRESSION:
            msg = f"compression {compression!r} is not one of {sorted(_COMPRESSION)}"
            raise BagError(msg)
        self._out = stream
        self._pos = 0
        self._compression = "" if compression == "none" else compression
        self._compress = _compressor(compression)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._channel_counts: dict[int, int] = {}
        self._metadata_indexes: list[MetadataIndex] = []
        self._spill = tempfile.TemporaryFile(dir=spill_dir)
        self._chunk_count = 0
        self._message_count = 0
        self._start_ns = 0
        self._end_ns = 0
        self._reset_chunk()
        self._emit(_MAGIC)
        self._emit(encode_record(Header(profile=schemas.PROFILE, library=library)))
        self._finished = False

    @property
    def chunk_messages(self) -> int:
        """Messages in the open chunk."""
        return self._chunk_messages

    @property
    def chunk_bytes(self) -> int:
        """Uncompressed size of the open chunk."""
        return len(self._chunk)

    @property
    def chunk_count(self) -> int:
        return self._chunk_count

    def add_schema(
        self, name: str, encoding: str, data: bytes, *, schema_id: int | None = None
    ) -> int:
        """Write a schema record; ids count from 1 unless `schema_id` (a copy's) is given."""
        sid = len(self._schemas) + 1 if schema_id is None else schema_id
        schema = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._schemas[schema.id] = schema
        self._emit(encode_record(schema))
        return schema.id

    def add_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str],
        *,
        channel_id: int | None = None,
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1 if channel_id is None else channel_id,
            topic=topic,
            message_encoding=message_encoding,
            metadata=dict(metadata),
            schema_id=schema_id,
        )
        self._channels[channel.id] = channel
        self._channel_counts[channel.id] = 0
        self._emit(encode_record(channel))
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self._pos
        record = encode_record(Metadata(name=name, metadata=dict(data)))
        self._emit(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    def add_message(
        self, channel_id: int, log_time: int, publish_time: int, sequence: int, data: bytes
    ) -> None:
        """Append a message to the open chunk (the caller decides when to flush)."""
        chunk = self._chunk
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = array("Q")
        index.append(log_time)
        index.append(len(chunk))
        chunk += _MESSAGE.pack(0x05, 22 + len(data), channel_id, sequence, log_time, publish_time)
        chunk += data
        if self._chunk_messages == 0:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        elif log_time > self._chunk_end:
            self._chunk_end = log_time
        self._chunk_messages += 1
        self._channel_counts[channel_id] += 1

    def flush(self) -> None:
        """Close the open chunk, if it holds messages, and hand all bytes to the OS."""
        if self._chunk_messages:
            self._write_chunk()
        self._out.flush()

    def finish(self) -> None:
        """Write the summary and footer; the stream stays open (the caller owns it)."""
        if self._finished:
            return
        self.flush()
        self._emit(encode_record(DataEnd(data_section_crc=0)))
        summary_start = self._pos
        crc = 0
        offsets: list[SummaryOffset] = []

        def group(opcode: int, blobs: Iterable[bytes]) -> None:
            nonlocal crc
            start = self._pos
            for blob in blobs:
                crc = zlib.crc32(blob, crc)
                self._emit(blob)
            if self._pos > start:
                offsets.append(SummaryOffset(opcode, start, self._pos - start))

        group(Opcode.SCHEMA, (encode_record(s) for s in self._schemas.values()))
        group(Opcode.CHANNEL, (encode_record(c) for c in self._channels.values()))
        group(Opcode.STATISTICS, [encode_record(self._statistics())])
        self._spill.seek(0)
        group(Opcode.CHUNK_INDEX, iter(lambda: self._spill.read(_COPY_BLOCK), b""))
        group(Opcode.METADATA_INDEX, (encode_record(m) for m in self._metadata_indexes))
        summary_offset_start = self._pos
        for blob in [encode_record(o) for o in offsets]:
            crc = zlib.crc32(blob, crc)
            self._emit(blob)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, crc)
        self._emit(encode_record(Footer(summary_start, summary_offset_start, crc)))
        self._emit(_MAGIC)
        self._out.flush()
        self._spill.close()
        self._finished = True

    def close_spill(self) -> None:
        """Drop the chunk-index spill file without finishing (abandoned write)."""
        try:
            self._spill.close()
        except OSError:
            pass  # its buffer could not be flushed: nothing needs it any more

    # -- internals ----------------------------------------------------------------------

    def _emit(self, data: bytes | bytearray) -> None:
        self._out.write(data)
        self._pos += len(data)

    def _reset_chunk(self) -> None:
        self._chunk = bytearray()
        self._chunk_index: dict[int, array[int]] = {}
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0

    def _write_chunk(self) -> None:
        data = bytes(self._chunk)
        compressed = self._compress(data)
        record = encode_record(
            Chunk(
                compression=self._compression,
                data=compressed,
                message_end_time=self._chunk_end,
                message_start_time=self._chunk_start,
                uncompressed_crc=zlib.crc32(data),
                uncompressed_size=len(data),
            )
        )
        self._emit_chunk(
            record,
            self._chunk_index,
            ChunkIndex(
                chunk_length=len(record),
                chunk_start_offset=0,
                compression=self._compression,
                compressed_size=len(compressed),
                message_end_time=self._chunk_end,
                message_index_length=0,
                message_index_offsets={},
                message_start_time=self._chunk_start,
                uncompressed_size=len(data),
            ),
            self._chunk_messages,
        )
        self._reset_chunk()

    def add_chunk_record(
        self,
        record: bytes,
        index: dict[int, array[int]],
        *,
        start_ns: int,
        end_ns: int,
        compression: str,
        compressed_size: int,
        uncompressed_size: int,
    ) -> None:
        """Copy a whole, checked chunk record of another file as it is (repair).

        `index` is its messages' (log time, byte in chunk) pairs per channel, flat.
        """
        if self._chunk_messages:
            self._write_chunk()
        for channel_id, entries in index.items():
            self._channel_counts[channel_id] += len(entries) // 2
        self._emit_chunk(
            record,
            index,
            ChunkIndex(
                chunk_length=len(record),
                chunk_start_offset=0,
                compression=compression,
                compressed_size=compressed_size,
                message_end_time=end_ns,
                message_index_length=0,
                message_index_offsets={},
                message_start_time=start_ns,
                uncompressed_size=uncompressed_size,
            ),
            sum(len(e) for e in index.values()) // 2,
        )

    def _emit_chunk(
        self, record: bytes, index: dict[int, array[int]], info: ChunkIndex, messages: int
    ) -> None:
        """Write a chunk record and its message indexes; spill its chunk index."""
        info.chunk_start_offset = self._pos
        self._emit(record)
        index_start = self._pos
        for channel_id in sorted(index):
            entries = index[channel_id]
            if sys.byteorder != "little":
                entries = array("Q", entries)
                entries.byteswap()
            body = entries.tobytes()
            info.message_index_offsets[channel_id] = self._pos
            self._emit(_INDEX_HEADER.pack(0x07, 6 + len(body), channel_id, len(body)))
            self._emit(body)
        info.message_index_length = self._pos - index_start
        self._spill.write(encode_record(info))
        start, end = info.message_start_time, info.message_end_time
        if self._message_count == 0:
            self._start_ns, self._end_ns = start, end
        else:
            self._start_ns = min(self._start_ns, start)
            self._end_ns = max(self._end_ns, end)
        self._message_count += messages
        self._chunk_count += 1

    def _statistics(self) -> Statistics:
        return Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts=dict(self._channel_counts),
            chunk_count=self._chunk_count,
            message_count=self._message_count,
            message_end_time=self._end_ns,
            message_start_time=self._start_ns,
            metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas),
        )


class _Topic:
    __slots__ = ("name", "msgtype", "qos", "channel_id", "count")

    def __init__(
        self, name: str, msgtype: str, qos: list[dict[str, Any]], channel_id: int
    ) -> None:
        self.name = name
        self.msgtype = msgtype
        self.qos = qos
        self.channel_id = channel_id
        self.count = 0


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        msg = f"{name} {value!r} is not a positive integer"
        raise BagError(msg)
    return value


class BagWriter:
    """Write a rosbag2 bag directory with one MCAP file, streaming, crash-tolerant.

    ``metadata`` holds the run's parameters (config, seed, ...); they go into
    metadata.yaml's custom_data and into an MCAP metadata record written at open.
    A chunk is closed when it holds ``chunk_size`` bytes (uncompressed) or when the log
    time has advanced ``flush_every_ns`` since its first message, whichever comes first.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        metadata: dict[str, Any],
        compression: Compression = "zstd",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_every_ns: int = 1_000_000_000,
    ) -> None:
        if compression not in _COMPRESSION:
            msg = f"compression {compression!r} is not one of {list(_COMPRESSION)}"
            raise BagError(msg)
        self._chunk_size = _positive_int("chunk_size", chunk_size)
        self._flush_every_ns = _positive_int("flush_every_ns", flush_every_ns)
        params = dict(metadata) if isinstance(metadata, dict) else metadata
        if isinstance(params, dict):
            params.setdefault(PACKAGE_VERSION_KEY, __version__)
        self._run_record, self._custom_data = encode_run_parameters(params)

        self.path = Path(path)
        self._check_target()
        self.file_name = f"{self.path.name}_0.mcap"
        self.mcap_path = self.path / self.file_name

        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._chunk_began_ns = 0
        self._closed = False
        self._failed: str | None = None  # why writing stopped (the stream is closed then)

        try:
            self._stream: IO[bytes] = open(self.mcap_path, "xb")
        except OSError as exc:
            msg = f"{self.mcap_path}: cannot create: {exc.strerror}"
            raise BagError(msg) from None
        try:
            # Held for the recording's life: repair refuses the bag while it is.
            lock_for_writing(self._stream.fileno(), self.mcap_path)
            self._mcap = McapFileWriter(
                self._stream, compression=compression, spill_dir=self.path
            )
            self._mcap.add_metadata(RUN_RECORD, self._run_record)
            self._stream.flush()
            self._write_metadata_file()
        except OSError as exc:
            self._stream.close()
            msg = f"{self.path}: cannot start the bag: {exc.strerror or exc}"
            raise BagError(msg) from None
        except BaseException:
            self._stream.close()
            raise

    # -- public API ---------------------------------------------------------------------

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: topic.count for name, topic in self._topics.items()}

    @property
    def message_count(self) -> int:
        return sum(topic.count for topic in self._topics.values())

    @property
    def chunk_count(self) -> int:
        """Chunks closed so far (i.e. on their way to disk)."""
        return self._mcap.chunk_count

    @property
    def closed(self) -> bool:
        return self._closed

    def add_topic(
        self, name: str, msgtype: str, *, qos: list[dict[str, Any]] | None = None
    ) -> None:
        """Declare a topic.

        `qos` lists the publishers' offered profiles as metadata.yaml writes them (see
        :func:`huygens_ros.bag.schemas.qos_from_profile`); missing keys take rclpy's
        default profile, and None means one default profile.  Adding the same topic again
        identically is a no-op; with another type or QoS it is an error.
        """
        self._check_open()
        if not isinstance(name, str) or not name.startswith("/") or len(name) < 2:
            msg = f"topic name {name!r} is not an absolute ROS topic name"
            raise BagError(msg)
        msgtype = schemas.check_known(msgtype, topic=name)
        if qos is not None and not isinstance(qos, list):
            msg = f"qos for {name!r} must be a list of profiles, got {type(qos).__name__}"
            raise BagError(msg)
        profiles = [schemas.normalize_qos(p) for p in (qos if qos is not None else [{}])]
        existing = self._topics.get(name)
        if existing is not None:
            if existing.msgtype == msgtype and existing.qos == profiles:
                return
            msg = (
                f"topic {name!r} was already added as {existing.msgtype} with other QoS; "
                f"cannot add it as {msgtype}"
            )
            raise BagError(msg)
        schema_id = self._schema_ids.get(msgtype)
        if schema_id is None:
            definition = schemas.message_definition(msgtype)
            schema_id = self._mcap.add_schema(
                msgtype, schemas.SCHEMA_ENCODING, definition.encode()
            )
            self._schema_ids[msgtype] = schema_id
        channel_id = self._mcap.add_channel(
            name,
            schemas.MESSAGE_ENCODING,
            schema_id,
            {
                "offered_qos_profiles": qos_yaml(profiles),
                "topic_type_hash": schemas.type_hash(msgtype),
            },
        )
        self._topics[name] = _Topic(name, msgtype, profiles, channel_id)
        try:
            self._stream.flush()
            self._write_metadata_file()
        except OSError as exc:
            self._fail(exc)

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Append one serialized (CDR) message logged at `log_time_ns` (simulation ns).

        An I/O error (a full disk) raises BagError naming the bag; the writer is then
        closed, and what reached the file can be repaired.
        """
        if self._closed:
            self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            msg = f"topic {topic!r} was not added to the bag (add_topic first)"
            raise BagError(msg)
        if type(log_time_ns) is not int:
            if isinstance(log_time_ns, bool) or not isinstance(log_time_ns, int):
                msg = f"log time {log_time_ns!r} on {topic!r} is not an integer (ns)"
                raise BagError(msg)
            log_time_ns = int(log_time_ns)
        if not 0 <= log_time_ns < 2**64:
            msg = f"log time {log_time_ns} on {topic!r} is outside [0, 2**64) ns"
            raise BagError(msg)
        end = self._end_ns
        high = log_time_ns if end is None or log_time_ns > end else end
        mcap = self._mcap
        # The window is measured on the high-water mark of log time, since times are
        # monotone per topic only: everything logged before the open chunk began is on
        # disk, and the open chunk spans less than flush_every_ns of it.
        if mcap.chunk_messages:
            if high - self._chunk_began_ns >= self._flush_every_ns:
                self._flush_chunk()
                self._chunk_began_ns = high
        else:
            self._chunk_began_ns = high
        mcap.add_message(
            entry.channel_id,
            log_time_ns,
            log_time_ns,
            entry.count & 0xFFFFFFFF,  # MCAP's sequence field is uint32
            data,
        )
        entry.count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        self._end_ns = high
        if mcap.chunk_bytes >= self._chunk_size:
            self._flush_chunk()

    def flush(self) -> None:
        """Close the open chunk now and hand it to the OS (e.g. when the run pauses).

        It is not fsynced: that protects against a killed process, not a power cut.
        """
        self._check_open()
        self._flush_chunk()

    def close(self) -> None:
        """Finish the MCAP (summary, indexes), write the final metadata.yaml, unlock.

        After a write failure (already raised) it only lets go of the files.
        """
        if self._closed:
            return
        self._closed = True
        if self._failed is not None:
            return
        info = self._info()
        try:
            self._mcap.flush()
            self._mcap.add_metadata(
                ROSBAG2_RECORD, {"serialized_metadata": dump_bag_metadata(info)}
            )
            self._mcap.finish()
            os.fsync(self._stream.fileno())
            self._stream.close()
        except OSError as exc:
            self._fail(exc, doing="finish")
        try:
            write_metadata_file(self.path, info)
        except OSError as exc:
            msg = (
                f"{self.path}: cannot write {METADATA_FILE}: {exc.strerror or exc} (the MCAP "
                f"is complete; `huygens-rig repair {self.path}` rebuilds {METADATA_FILE})"
            )
            raise BagError(msg) from None

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Close even on error: what was recorded up to the failure is worth keeping.
        self.close()

    # -- internals ----------------------------------------------------------------------

    def _check_target(self) -> None:
        """The bag directory must be new or empty; it is created here."""
        try:
            st = stat_path(self.path)
            if st is not None:
                if not stat.S_ISDIR(st.st_mode):
                    msg = f"{self.path}: exists and is not a directory; not overwriting"
                    raise BagError(msg)
                if any(self.path.iterdir()):
                    msg = f"{self.path}: directory exists and is not empty; not overwriting"
                    raise BagError(msg)
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            msg = f"{self.path}: cannot create bag directory: {exc.strerror}"
            raise BagError(msg) from None

    def _check_open(self) -> None:
        if self._failed is not None:
            raise BagError(self._failed)
        if self._closed:
            msg = f"{self.path}: bag writer is closed"
            raise BagError(msg)

    def _flush_chunk(self) -> None:
        try:
            self._mcap.flush()
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError, *, doing: str = "write") -> None:
        """Stop for good after an I/O error (disk full, say) and raise it as a BagError.

        The file is closed at once, which releases the lock: what reached the disk is a
        killed writer's bag, and repair can take it now.
        """
        self._failed = (
            f"{self.path}: cannot {doing} the bag: {exc.strerror or exc}; what was written "
            f"before can be recovered with `huygens-rig repair {self.path}`"
        )
        self._closed = True
        self._mcap.close_spill()
        try:
            self._stream.close()
        except OSError:
            pass  # the buffered tail could not be written either; it is lost
        raise BagError(self._failed) from None

    def _info(self) -> dict[str, Any]:
        return bag_metadata(
            file_name=self.file_name,
            topics=[(t.name, t.msgtype, t.qos, t.count) for t in self._topics.values()],
            start_ns=self._start_ns,
            end_ns=self._end_ns,
            custom_data=self._custom_data,
        )

    def _write_metadata_file(self) -> None:
        # Provisional until close: counts and times are those at the time of writing.
        write_metadata_file(self.path, self._info(), durable=False)
