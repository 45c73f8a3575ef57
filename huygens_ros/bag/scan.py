"""Read a possibly damaged MCAP record by record: what is whole, what is not, and why.

This is repair's reading half; it changes nothing.  A record counts only once it has
passed its checks: its length fits the file; a chunk decompresses to its declared size
and CRC and holds nothing but whole message records; a header, schema, channel or
metadata record re-encodes to exactly its own bytes.  After a record that fails, the
scan resyncs at the next offset where a record that passes starts: chunks are
independent (each carries its own length and CRC), so one bad chunk costs that chunk
and no more, even when its own length field is what was damaged.

The summary, when the footer's CRC holds, lends what the data section may have lost:
channel and schema definitions, and where the dropped chunks lay and which times they
covered.  It is never trusted for data, only for describing what is gone.
"""

from __future__ import annotations

import io
import re
import struct
import sys
import zlib
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Header, McapRecord, Message, Metadata, Schema

from huygens_ros.bag import schemas
from huygens_ros.bag.reader import (
    _DECODE_ERRORS,
    FOOTER_LENGTH,
    MAGIC,
    _decompress,
    _Index,
    _summary_record,
)
from huygens_ros.bag.writer import encode_record

_HEAD = struct.Struct("<BQ")
_CHUNK_FIELDS = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, name length
_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish time
_INDEX_FIELDS = struct.Struct("<HI")  # channel, entries' byte length
_COMPRESSIONS = ("", "zstd", "lz4")
# Far beyond any chunk a writer of this package closes; a larger size is damage.
_MAX_CHUNK = 1 << 32
_LAST_OPCODE = int(Opcode.DATA_END)
# Where a record could start after damage: an opcode the data section holds, then a
# length below 2**32 (its high bytes zero).  A lookahead, so overlapping starts are seen.
_RESYNC = re.compile(rb"(?=[\x03\x04\x06\x07\x0c\x0f][\x00-\xff]{4}\x00\x00\x00\x00)")
_SUMMARY_ONLY = {
    int(Opcode.CHUNK_INDEX),
    int(Opcode.ATTACHMENT_INDEX),
    int(Opcode.STATISTICS),
    int(Opcode.METADATA_INDEX),
    int(Opcode.SUMMARY_OFFSET),
}


class Bad(Exception):
    """The record at hand failed a check.

    `declared_end` is where it says it ends, when its sizes at least add up; `cut` says
    it runs past the end of the file (a writer stopped mid-record).
    """

    def __init__(self, reason: str, *, declared_end: int | None = None,
                 cut: bool = False) -> None:
        super().__init__(reason)
        self.declared_end = declared_end
        self.cut = cut


class NotOurs(Exception):
    """The file is an MCAP of some other kind: repair must not touch it."""


@dataclass
class Chunk:
    """A whole chunk of the source, and what the new file's indexes need of it."""

    offset: int
    length: int  # of the whole record
    start_ns: int
    end_ns: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    index: dict[int, array[int]]  # channel -> flat (log time, byte in chunk) pairs
    messages: int
    times_wrong: bool  # its header's time range disagrees with its messages
    index_offsets: dict[int, int] = field(default_factory=dict)  # its message indexes
    index_length: int = 0
    index_wrong: bool = False


@dataclass
class Dropped:
    """A stretch of the source that nothing could be kept from."""

    start: int
    end: int
    reason: str
    unfinished: bool = False  # a record cut by the end of the file
    chunks: int = 0
    messages: int | None = None
    start_ns: int | None = None
    end_ns: int | None = None

    def add_times(self, start: int, end: int) -> None:
        self.start_ns = start if self.start_ns is None else min(self.start_ns, start)
        self.end_ns = end if self.end_ns is None else max(self.end_ns, end)


@dataclass
class Summary:
    start: int  # offset of the summary section
    index: _Index


@dataclass
class Scan:
    size: int
    magic_ok: bool = True
    header: Header | None = None
    summary: Summary | None = None
    summary_problem: str | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[tuple[int, int, Metadata]] = field(default_factory=list)
    chunks: list[Chunk] = field(default_factory=list)
    loose: list[Message] = field(default_factory=list)  # messages outside chunks
    dropped: list[Dropped] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # flaws that lose no data
    data_end: int | None = None  # end of the DataEnd record, if it was reached

    @property
    def messages(self) -> int:
        return sum(c.messages for c in self.chunks) + len(self.loose)

    def metadata_record(self, name: str) -> Metadata | None:
        return next((m for _, _, m in self.metadata if m.name == name), None)


_R = TypeVar("_R", bound=McapRecord)

# The records a resynchronising scan parses whole to trust them (a chunk is checked by its CRC).
_SMALL_RECORDS: dict[int, Callable[[ReadDataStream], McapRecord]] = {
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.METADATA: Metadata.read,
}


def _exact(read: Callable[[ReadDataStream], _R], record: bytes) -> _R:
    """Parse a record's body; it must re-encode to the same bytes (no slack, no cut)."""
    try:
        parsed = read(ReadDataStream(io.BytesIO(record[9:])))
        ok = encode_record(parsed) == record
    except _DECODE_ERRORS + (UnicodeDecodeError,) as exc:
        raise Bad(f"{type(exc).__name__}: {exc}") from None
    if not ok:
        raise Bad("fields do not fill the record exactly")
    return parsed


def parse_chunk(body: bytes, end: int) -> tuple[int, int, str, int, bytes]:
    """(start, end, compression, compressed size, uncompressed data) of a chunk body."""
    if len(body) < _CHUNK_FIELDS.size + 8:
        raise Bad("chunk record too short")
    start, stop, size, crc, name_length = _CHUNK_FIELDS.unpack_from(body)
    at = _CHUNK_FIELDS.size
    if name_length > 16:
        raise Bad("chunk compression name is implausibly long")
    compression = body[at : at + name_length].decode("ascii", "replace")
    if compression not in _COMPRESSIONS:
        raise Bad(f"chunk compression {compression!r} is unknown")
    (data_length,) = struct.unpack_from("<Q", body, at + name_length)
    at += name_length + 8
    if at + data_length != len(body):
        raise Bad("chunk sizes do not add up")
    if start > stop or size > _MAX_CHUNK:
        raise Bad("chunk header implausible", declared_end=end)
    try:
        data = _decompress(compression, body[at:], size)
    except _DECODE_ERRORS as exc:
        raise Bad(f"chunk does not decompress ({exc})", declared_end=end) from None
    if len(data) != size:
        raise Bad("chunk decompresses to another size than declared", declared_end=end)
    if crc and zlib.crc32(data) != crc:
        raise Bad("chunk CRC mismatch", declared_end=end)
    return start, stop, compression, data_length, data


def index_chunk(data: bytes, end: int) -> tuple[dict[int, array[int]], int, int, int]:
    """(index, message count, first, last log time) of a chunk's records, all messages."""
    index: dict[int, array[int]] = {}
    pos, size, count = 0, len(data), 0
    first, last = 2**64, -1
    while pos < size:
        if pos + 31 > size:
            raise Bad("chunk ends inside a record", declared_end=end)
        opcode, length, channel, _, log_time, _ = _MESSAGE.unpack_from(data, pos)
        if opcode != Opcode.MESSAGE or length < 22 or pos + 9 + length > size:
            raise Bad(f"chunk holds no whole message at its byte {pos}", declared_end=end)
        entries = index.get(channel)
        if entries is None:
            entries = index[channel] = array("Q")
        entries.append(log_time)
        entries.append(pos)
        first = min(first, log_time)
        last = max(last, log_time)
        count += 1
        pos += 9 + length
    return index, count, first, last


def _read_summary(mm: Any, size: int) -> tuple[Summary | None, str | None]:
    """The summary section, if the footer is there and its CRC holds; else why not."""
    tail_at = size - len(MAGIC) - FOOTER_LENGTH
    if tail_at < len(MAGIC) or mm[size - len(MAGIC) : size] != MAGIC:
        return None, "no footer (the writer did not finish)"
    opcode, length, start, offsets_at, crc = struct.unpack_from("<BQQQI", mm, tail_at)
    if opcode != Opcode.FOOTER or length != FOOTER_LENGTH - 9:
        return None, "footer damaged"
    if start == 0:
        return None, "no summary section"
    if not len(MAGIC) < start <= tail_at or not (offsets_at == 0 or start <= offsets_at):
        return None, "footer damaged (summary offsets outside the file)"
    if crc and zlib.crc32(mm[start : tail_at + FOOTER_LENGTH - 4]) != crc:
        return None, "summary CRC mismatch"
    index = _Index(Header("", ""), {}, {}, None, [], [])
    pos, stop = start, offsets_at or tail_at
    try:
        while pos < stop:
            opcode, length = _HEAD.unpack_from(mm, pos)
            if pos + 9 + length > stop:
                return None, "summary damaged (a record overruns it)"
            _summary_record(index, opcode, mm[pos + 9 : pos + 9 + length])
            pos += 9 + length
    except _DECODE_ERRORS + (UnicodeDecodeError,):
        return None, "summary damaged (a record does not parse)"
    if index.statistics is None:
        return None, "summary has no statistics"
    return Summary(start, index), None


class _Scanner:
    def __init__(self, mm: Any, size: int) -> None:
        self.mm = mm
        self.out = Scan(size)
        self.limit = size
        # What a message index record at the current position describes: the chunk just
        # read, or the dropped stretch just skipped, or nothing.
        self.after: Chunk | Dropped | None = None
        self._parsed: tuple[int, tuple[Any, ...]] | None = None

    def run(self) -> Scan:
        out, mm = self.out, self.mm
        out.magic_ok = mm[: len(MAGIC)] == MAGIC
        out.summary, out.summary_problem = _read_summary(mm, out.size)
        if out.summary is not None:
            self.limit = out.summary.start
        pos = len(MAGIC)
        if not out.magic_ok:
            try:
                opcode, end = self._frame(pos)
                if opcode != Opcode.HEADER:
                    raise Bad("no header")
                self._header(pos, end)
            except Bad:
                raise NotOurs("not an MCAP file (bad magic)") from None
            out.notes.append("the file's magic bytes were damaged")
        while pos < self.limit:
            try:
                opcode, end = self._frame(pos)
                if opcode == Opcode.DATA_END:
                    if end - pos != 13:
                        raise Bad("data end record damaged")
                    out.data_end = end
                    break
                if opcode == Opcode.FOOTER:
                    raise Bad("footer where data was expected")
                self._record(opcode, pos, end)
                pos = end
            except Bad as bad:
                pos = self._skip(pos, bad)
        if out.data_end is None and not out.dropped:
            out.notes.append("the data section has no end record (the writer did not finish)")
        return out

    # -- framing ------------------------------------------------------------------------

    def _frame(self, pos: int) -> tuple[int, int]:
        if pos + 9 > self.limit:
            raise Bad("record cut short", cut=True)
        opcode, length = _HEAD.unpack_from(self.mm, pos)
        if not 1 <= opcode <= _LAST_OPCODE:
            raise Bad(f"unknown opcode 0x{opcode:02x}")
        end = pos + 9 + length
        if end > self.limit:
            raise Bad("record runs past the end of the file", cut=True)
        return opcode, end

    def _record(self, opcode: int, pos: int, end: int) -> None:
        after, self.after = self.after, None
        if opcode == Opcode.HEADER:
            if pos != len(MAGIC):
                raise Bad("a header after the first record")
            self._header(pos, end)
        elif opcode == Opcode.SCHEMA:
            self._schema(_exact(Schema.read, self.mm[pos:end]))
        elif opcode == Opcode.CHANNEL:
            self._channel(_exact(Channel.read, self.mm[pos:end]))
        elif opcode == Opcode.METADATA:
            record = _exact(Metadata.read, self.mm[pos:end])
            self.out.metadata.append((pos, end - pos, record))
        elif opcode == Opcode.CHUNK:
            self.after = self._chunk(pos, end)
        elif opcode == Opcode.MESSAGE_INDEX:
            self._message_index(pos, end, after)
            self.after = after
        elif opcode == Opcode.MESSAGE:
            stream = ReadDataStream(io.BytesIO(self.mm[pos + 9 : end]))
            try:
                self.out.loose.append(Message.read(stream, end - pos - 9))
            except _DECODE_ERRORS as exc:
                raise Bad(f"message record does not parse ({exc})") from None
        elif opcode == Opcode.ATTACHMENT:
            self.out.dropped.append(Dropped(pos, end, "an attachment (never written here)"))
        elif opcode in _SUMMARY_ONLY:
            self.out.notes.append(f"index records in the data section at byte {pos}")
        else:  # a footer or data end record, or something the data section cannot hold
            raise Bad(f"record with opcode 0x{opcode:02x} misplaced")

    # -- records ------------------------------------------------------------------------

    def _header(self, pos: int, end: int) -> None:
        header = _exact(Header.read, self.mm[pos:end])
        if header.profile != schemas.PROFILE:
            raise NotOurs(f"MCAP profile is {header.profile!r}, not {schemas.PROFILE!r}")
        self.out.header = header

    def _schema(self, schema: Schema) -> None:
        known = self.out.schemas.setdefault(schema.id, schema)
        if known != schema:
            raise Bad(f"schema {schema.id} redefined differently")

    def _channel(self, channel: Channel) -> None:
        known = self.out.channels.setdefault(channel.id, channel)
        if known != channel:
            raise Bad(f"channel {channel.id} redefined differently")

    def _parse_chunk(self, pos: int, end: int) -> tuple[Any, ...]:
        if self._parsed is not None and self._parsed[0] == pos:
            return self._parsed[1]
        start, stop, compression, compressed, data = parse_chunk(self.mm[pos + 9 : end], end)
        index, count, first, last = index_chunk(data, end)
        parsed = (start, stop, compression, compressed, len(data), index, count, first, last)
        self._parsed = (pos, parsed)
        return parsed

    def _chunk(self, pos: int, end: int) -> Chunk | None:
        start, stop, compression, compressed, size, index, count, first, last = self._parse_chunk(
            pos, end
        )
        self._parsed = None
        if count == 0:
            return None  # an empty chunk holds nothing to keep
        chunk = Chunk(
            offset=pos,
            length=end - pos,
            start_ns=first,
            end_ns=last,
            compression=compression,
            compressed_size=compressed,
            uncompressed_size=size,
            index=index,
            messages=count,
            times_wrong=(start, stop) != (first, last),
        )
        self.out.chunks.append(chunk)
        return chunk

    def _message_index(self, pos: int, end: int, after: Chunk | Dropped | None) -> None:
        if end - pos < 15:
            raise Bad("message index record too short")
        channel, length = _INDEX_FIELDS.unpack_from(self.mm, pos + 9)
        if length != end - pos - 15 or length % 16:
            raise Bad("message index record does not add up")
        body = self.mm[pos + 15 : end]
        if isinstance(after, Chunk):
            after.index_offsets[channel] = pos
            after.index_length += end - pos
            expected = after.index.get(channel)
            if expected is None or _flat(expected) != body:
                after.index_wrong = True
        elif isinstance(after, Dropped):
            entries = array("Q", body)
            if sys.byteorder != "little":
                entries.byteswap()
            after.messages = (after.messages or 0) + len(entries) // 2
            if entries:
                times = entries[0::2]
                after.add_times(min(times), max(times))

    # -- after damage -------------------------------------------------------------------

    def _skip(self, pos: int, bad: Bad) -> int:
        """Record the stretch from `pos` to the next good record; return where that is."""
        found = self._resync(pos, bad.declared_end)
        end = self.limit if found is None else found
        unfinished = found is None and bad.cut and self.out.summary is None
        reason = "unfinished record at the end of the file" if unfinished else str(bad)
        dropped = Dropped(pos, end, reason, unfinished=unfinished)
        self._describe(dropped)
        self.out.dropped.append(dropped)
        self.after = dropped
        return end

    def _resync(self, pos: int, declared_end: int | None) -> int | None:
        if declared_end is not None and pos < declared_end <= self.limit:
            if declared_end == self.limit or self._plausible(declared_end):
                return declared_end
        for match in _RESYNC.finditer(self.mm, pos + 1, self.limit):
            if self._plausible(match.start()):
                return match.start()
        return None

    def _plausible(self, pos: int) -> bool:
        """Whether a record that passes its checks starts at `pos` (state unchanged)."""
        try:
            opcode, end = self._frame(pos)
            if opcode == Opcode.CHUNK:
                self._parse_chunk(pos, end)
                return True
            read = _SMALL_RECORDS.get(opcode)
            if read is not None:
                _exact(read, self.mm[pos:end])
            elif opcode == Opcode.MESSAGE_INDEX:
                (length,) = struct.unpack_from("<I", self.mm, pos + 11)
                if length != end - pos - 15 or length % 16:
                    return False
            elif opcode != Opcode.DATA_END or end - pos != 13:
                return False
            # A small record could be chance bytes: the next one must frame too.
            return end == self.limit or self._frame(end) is not None
        except (Bad, struct.error):
            return False

    def _describe(self, dropped: Dropped) -> None:
        """What the dropped stretch held, as far as headers and the summary tell."""
        try:
            opcode, _ = _HEAD.unpack_from(self.mm, dropped.start)
            if opcode == Opcode.CHUNK and dropped.start + 9 + 16 <= self.out.size:
                start, stop = struct.unpack_from("<QQ", self.mm, dropped.start + 9)
                if start <= stop:
                    dropped.chunks = 1
                    dropped.add_times(start, stop)
        except struct.error:
            pass
        summary = self.out.summary
        if summary is None:
            return
        inside = [c for c in summary.index.chunks if dropped.start <= c.offset < dropped.end]
        if inside:
            dropped.chunks = len(inside)
            dropped.start_ns = dropped.end_ns = None
            for ref in inside:
                dropped.add_times(ref.start, ref.end)


def _flat(entries: array[int]) -> bytes:
    """A message index's entries as the file holds them (little-endian u64 pairs)."""
    if sys.byteorder != "little":
        return struct.pack(f"<{len(entries)}Q", *entries)
    return entries.tobytes()


def scan(mm: Any, size: int) -> Scan:
    """Scan a whole MCAP held in `mm` (an mmap or bytes) of `size` bytes.

    Raises NotOurs for an MCAP of another profile (or not an MCAP at all).
    """
    return _Scanner(mm, size).run()
