"""Recover a bag whose writer died (``huygens-rig repair BAG``, like ``ros2 bag reindex``).

A killed :class:`~huygens_ros.bag.writer.BagWriter` leaves an MCAP file without summary or
footer, whose last record may be cut short, and a provisional metadata.yaml.  We read the
file record by record from the start, keep every record up to the first one that is cut
short or fails its check (chunk CRC, decompression, parse), and write a complete MCAP with
summary next to it, which then replaces the original by rename; metadata.yaml is rewritten
the same way.  The original is never modified in place.

The records are framed here rather than with :class:`mcap.stream_reader.StreamReader`:
its ``read`` returns a short read silently, so a record cut by the kill would be parsed
from whatever bytes remain.  Each record's declared length is checked against the bytes
left in the file first, then its body is parsed by mcap's own record classes.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import struct
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from huygens_ros.bag import schemas
from huygens_ros.bag.reader import _DECODE_ERRORS, MAGIC, _load_metadata_file, open_bag
from huygens_ros.bag.writer import (
    DEFAULT_CHUNK_SIZE,
    METADATA_FILE,
    ROSBAG2_RECORD,
    RUN_RECORD,
    McapFileWriter,
    bag_metadata,
    dump_bag_metadata,
    write_metadata_file,
)
from huygens_ros.errors import BagError

_RECORD_HEAD = struct.Struct("<BQ")
# Records that describe data elsewhere; the new file gets fresh ones.
_INDEX_OPCODES = {
    Opcode.MESSAGE_INDEX,
    Opcode.CHUNK_INDEX,
    Opcode.ATTACHMENT_INDEX,
    Opcode.METADATA_INDEX,
    Opcode.STATISTICS,
    Opcode.SUMMARY_OFFSET,
}


class _Bad(Exception):
    """The record at hand is not valid: recovery stops before it."""


class _Copier:
    """Feeds recovered records into a new MCAP, renumbering schemas and channels."""

    def __init__(self, out: McapFileWriter) -> None:
        self.out = out
        self.schema_ids: dict[int, int] = {0: 0}
        self.schemas: dict[int, Schema] = {}
        self.channel_ids: dict[int, int] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.run_record: dict[str, str] | None = None
        self.start_ns: int | None = None
        self.end_ns: int | None = None

    def schema(self, schema: Schema) -> None:
        known = self.schemas.get(schema.id)
        if known is not None:
            if known != schema:
                raise _Bad(f"schema {schema.id} redefined")
            return
        self.schemas[schema.id] = schema
        self.schema_ids[schema.id] = self.out.add_schema(schema.name, schema.encoding, schema.data)

    def channel(self, channel: Channel) -> None:
        known = self.channels.get(channel.id)
        if known is not None:
            if known != channel:
                raise _Bad(f"channel {channel.id} redefined")
            return
        if channel.schema_id not in self.schema_ids:
            raise _Bad(f"channel {channel.topic!r} refers to undefined schema {channel.schema_id}")
        self.channels[channel.id] = channel
        self.counts[channel.id] = 0
        self.channel_ids[channel.id] = self.out.add_channel(
            channel.topic,
            channel.message_encoding,
            self.schema_ids[channel.schema_id],
            channel.metadata,
        )

    def metadata(self, record: Metadata) -> None:
        # rosbag2's record describes the whole bag; a new one is written at the end.
        if record.name == ROSBAG2_RECORD:
            return
        if record.name == RUN_RECORD:
            self.run_record = dict(record.metadata)
        self.out.add_metadata(record.name, record.metadata)

    def check_messages(self, messages: list[Message]) -> None:
        for message in messages:
            if message.channel_id not in self.channel_ids:
                raise _Bad(f"message on undefined channel {message.channel_id}")

    def message(self, message: Message) -> None:
        self.out.add_message(
            self.channel_ids[message.channel_id],
            message.log_time,
            message.publish_time,
            message.sequence,
            message.data,
        )
        self.counts[message.channel_id] += 1
        t = message.log_time
        if self.start_ns is None or t < self.start_ns:
            self.start_ns = t
        if self.end_ns is None or t > self.end_ns:
            self.end_ns = t
        if self.out.chunk_bytes >= DEFAULT_CHUNK_SIZE:
            self.out.flush()


def _scan(src: IO[bytes], size: int, copier: _Copier) -> dict[str, Any]:
    """Copy valid records from `src`; report where and why the scan stopped."""
    if src.read(len(MAGIC)) != MAGIC:
        raise BagError("not an MCAP file (bad magic); nothing can be recovered")
    pos = len(MAGIC)
    chunks = 0
    first = True
    while True:
        head = src.read(_RECORD_HEAD.size)
        if not head:
            return {"stopped": "end of file without summary", "good_end": pos, "chunks": chunks}
        if len(head) < _RECORD_HEAD.size:
            return {
                "stopped": f"record cut short at byte {pos}",
                "good_end": pos,
                "chunks": chunks,
            }
        opcode, length = _RECORD_HEAD.unpack(head)
        if length > size - pos - _RECORD_HEAD.size:
            return {
                "stopped": f"record cut short at byte {pos}",
                "good_end": pos,
                "chunks": chunks,
            }
        body = src.read(length)
        try:
            if first and opcode != Opcode.HEADER:
                raise _Bad("first record is not a header")
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                return {
                    "stopped": "end of data section",
                    "good_end": pos + 9 + length,
                    "chunks": chunks,
                    "complete": True,
                }
            _copy_record(opcode, body, copier)
        except _Bad as exc:
            return {
                "stopped": f"bad record at byte {pos}: {exc}",
                "good_end": pos,
                "chunks": chunks,
            }
        if opcode == Opcode.CHUNK:
            chunks += 1
        first = False
        pos += _RECORD_HEAD.size + length


def _copy_record(opcode: int, body: bytes, copier: _Copier) -> None:
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if opcode == Opcode.HEADER:
            header = Header.read(stream)
            if header.profile != schemas.PROFILE:
                raise _Bad(f"profile {header.profile!r} is not 'ros2'")
        elif opcode == Opcode.SCHEMA:
            copier.schema(Schema.read(stream))
        elif opcode == Opcode.CHANNEL:
            copier.channel(Channel.read(stream))
        elif opcode == Opcode.METADATA:
            copier.metadata(Metadata.read(stream))
        elif opcode == Opcode.MESSAGE:
            message = Message.read(stream, len(body))
            copier.check_messages([message])
            copier.message(message)
        elif opcode == Opcode.CHUNK:
            # A short body would be read without complaint: check the declared sizes.
            (name_length,) = struct.unpack_from("<I", body, 28)
            (data_length,) = struct.unpack_from("<Q", body, 32 + name_length)
            if 40 + name_length + data_length != len(body):
                raise _Bad("chunk sizes do not add up")
            chunk = Chunk.read(stream)
            # The whole chunk is checked before any of it is copied.
            records = breakup_chunk(chunk, validate_crc=True)
            for record in records:
                if isinstance(record, Schema):
                    copier.schema(record)
                elif isinstance(record, Channel):
                    copier.channel(record)
            messages = [r for r in records if isinstance(r, Message)]
            copier.check_messages(messages)
            for message in messages:
                copier.message(message)
        elif opcode in _INDEX_OPCODES or opcode == Opcode.ATTACHMENT:
            pass  # indexes are regenerated; this package never writes attachments
        else:
            raise _Bad(f"unknown opcode 0x{opcode:02x}")
    except _DECODE_ERRORS as exc:
        raise _Bad(f"{type(exc).__name__}: {exc}") from None


def _locate(path: Path) -> tuple[Path | None, Path, dict[str, Any] | None]:
    """(bag directory or None, MCAP file, old metadata.yaml info if readable)."""
    if not path.exists():
        msg = f"{path}: no such bag (path does not exist)"
        raise BagError(msg)
    if not path.is_dir():
        if path.suffix != ".mcap":
            msg = f"{path}: not a rosbag2 directory nor a .mcap file"
            raise BagError(msg)
        return None, path, None
    info: dict[str, Any] | None = None
    if (path / METADATA_FILE).exists():
        try:
            info = _load_metadata_file(path)
        except BagError:
            info = None  # rebuilt from the MCAP below
    names = info.get("relative_file_paths") if info else None
    if isinstance(names, list) and len(names) == 1 and isinstance(names[0], str):
        mcap = path / Path(names[0]).name
        if mcap.is_file():
            return path, mcap, info
    candidates = sorted(p for p in path.glob("*.mcap") if not p.name.startswith("."))
    if len(candidates) != 1:
        found = ", ".join(p.name for p in candidates) or "none"
        msg = f"{path}: expected one .mcap file in the bag directory, found {found}"
        raise BagError(msg)
    return path, candidates[0], info


def _custom_data(copier: _Copier, info: dict[str, Any] | None) -> dict[str, str]:
    if copier.run_record is not None:
        out: dict[str, str] = {}
        for key, text in copier.run_record.items():
            try:
                value = json.loads(text)
            except ValueError:
                value = text
            out[key] = value if isinstance(value, str) else text
        return out
    custom = info.get("custom_data") if info else None
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _qos(channel: Channel) -> list[dict[str, Any]]:
    try:
        profiles = schemas.yaml_load(channel.metadata.get("offered_qos_profiles", "") or "[]")
        return [schemas.normalize_qos(p) for p in profiles or []]
    except (yaml.YAMLError, TypeError, BagError):
        return []


def repair(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Rebuild a killed writer's bag in place (via temp files and renames).

    Returns what was recovered: ``messages``, ``topics`` (name -> count), ``start_ns``,
    ``end_ns``, ``chunks`` (source chunks kept), ``bytes_dropped``, ``stopped`` (why the
    scan ended) and ``complete`` (the source already had its whole data section).
    """
    bag_dir, mcap_path, info = _locate(Path(path))
    size = mcap_path.stat().st_size
    tmp = mcap_path.with_name(f".{mcap_path.name}.repair-tmp")
    try:
        with open(mcap_path, "rb") as src, open(tmp, "wb") as dst:
            out = McapFileWriter(dst, spill_dir=mcap_path.parent)
            copier = _Copier(out)
            try:
                scan = _scan(src, size, copier)
            except BaseException:
                out.close_spill()
                raise
            topics = [
                (
                    ch.topic,
                    copier.schemas[ch.schema_id].name if ch.schema_id in copier.schemas else "",
                    _qos(ch),
                    copier.counts[ch.id],
                )
                for ch in copier.channels.values()
            ]
            name = mcap_path.name
            new_info = bag_metadata(
                file_name=name,
                topics=topics,
                start_ns=copier.start_ns,
                end_ns=copier.end_ns,
                custom_data=_custom_data(copier, info),
            )
            out.flush()
            out.add_metadata(ROSBAG2_RECORD, {"serialized_metadata": dump_bag_metadata(new_info)})
            out.finish()
            dst.flush()
            os.fsync(dst.fileno())
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        msg = f"{mcap_path}: repair failed: {exc.strerror or exc}"
        raise BagError(msg) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, mcap_path)
    if bag_dir is not None:
        write_metadata_file(bag_dir, new_info)
    _fsync_dir(mcap_path.parent)
    # The result must be a bag every reader accepts; fail loudly here rather than later.
    open_bag(bag_dir if bag_dir is not None else mcap_path)
    return {
        "path": str(bag_dir if bag_dir is not None else mcap_path),
        "messages": sum(copier.counts.values()),
        "topics": {ch.topic: copier.counts[ch.id] for ch in copier.channels.values()},
        "start_ns": copier.start_ns,
        "end_ns": copier.end_ns,
        "chunks": scan["chunks"],
        # A complete source loses nothing: its summary is rebuilt, not dropped.
        "bytes_dropped": 0 if scan.get("complete") else size - scan["good_end"],
        "stopped": scan["stopped"],
        "complete": bool(scan.get("complete", False)),
    }


def _fsync_dir(directory: Path) -> None:
    # Makes the renames durable; harmless where directories cannot be opened.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def main(argv: Sequence[str] | None = None) -> int:
    """``huygens-rig repair BAG``: 0 when repaired, 1 for a bag problem, 2 for bad arguments."""
    parser = argparse.ArgumentParser(
        prog="huygens-rig repair",
        description="Recover a bag whose recorder was killed (like `ros2 bag reindex`): keep "
        "every message up to the first damaged record and rebuild the index and metadata.yaml.",
    )
    parser.add_argument("bag", help="rosbag2 directory (or .mcap file)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed its usage line already
        return int(exc.code) if isinstance(exc.code, int) else 2
    try:
        result = repair(args.bag)
    except BagError as exc:
        print(f"huygens-rig repair: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    span = ""
    if result["start_ns"] is not None:
        span = f", t = {result['start_ns'] / 1e9:.3f} .. {result['end_ns'] / 1e9:.3f} s"
    state = "was complete" if result["complete"] else f"stopped: {result['stopped']}"
    print(
        f"{result['path']}: {result['messages']} messages on {len(result['topics'])} topics"
        f"{span}; {state}; {result['bytes_dropped']} bytes dropped"
    )
    for topic, count in result["topics"].items():
        print(f"  {topic:<34} {count:>9}")
    return 0


__all__ = ["main", "repair"]
