"""Recover a damaged or unfinished bag: ``huygens-rig repair BAG`` (like ``ros2 bag reindex``).

Everything is checked before anything is touched, and what cannot be kept is listed:

1. The bag is located and its files checked (regular files, readable); the MCAP is
   locked, which fails while its recorder is alive (the recorder holds the lock for its
   whole life, and the kernel drops it with the process).
2. The MCAP is scanned (:mod:`huygens_ros.bag.scan`): every record is checked, a damaged
   chunk is skipped and the scan resyncs at the next good record.  A file that is not
   this project's bag (another MCAP profile, no ``huygens_ros`` metadata record, channels
   that are not CDR with ros2msg schemas) is refused.
3. A bag that is complete and valid is left as it is ("nothing to repair"); one whose
   MCAP is but whose metadata.yaml is missing or stale gets a new metadata.yaml.
4. Otherwise a new MCAP is written beside the original under a hidden name, with every
   good chunk copied as it is, and fsynced.  Only then is the original kept under
   ``NAME.mcap.orig`` (a hard link: no copy, no extra space) and the new file renamed
   over ``NAME.mcap``; metadata.yaml likewise (the old one kept as ``metadata.yaml.orig``).
   Were the process killed at any point, the original bytes stay under one of the names.
"""

from __future__ import annotations

import argparse
import errno
import json
import mmap
import os
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.records import Channel, Schema

from huygens_ros.bag import schemas
from huygens_ros.bag.files import BagFiles, locate, open_regular, try_lock
from huygens_ros.bag.reader import _chunk_data, _qos_from_channel, open_bag
from huygens_ros.bag.scan import Chunk, Dropped, NotOurs, Scan, index_chunk, scan
from huygens_ros.bag.writer import (
    DEFAULT_CHUNK_SIZE,
    ROSBAG2_RECORD,
    RUN_RECORD,
    McapFileWriter,
    bag_metadata,
    dump_bag_metadata,
    qos_yaml,
)
from huygens_ros.errors import BagError

PROG = "huygens-rig repair"
NOTHING = "nothing to repair"
METADATA_ONLY = "rebuilt metadata.yaml"
REPAIRED = "repaired"


@dataclass
class _Plan:
    files: BagFiles
    scan: Scan
    channels: dict[int, Channel]  # the channels the new file defines
    schemas: dict[int, Schema]  # and their schemas
    orphans: int  # messages on channels whose definition was lost
    action: str
    info: dict[str, Any]  # the new rosbag2_bagfile_information


# -- deciding -------------------------------------------------------------------------------


def _definitions(found: Scan) -> tuple[dict[int, Channel], dict[int, Schema]]:
    """Channels (with their schemas) the new file defines.

    Those of the data section, but where a summary whose CRC holds defines an id, its
    definition wins: records outside chunks carry no CRC of their own, so a damaged
    topic name there would still parse.
    """
    channels, known = dict(found.channels), dict(found.schemas)
    if found.summary is not None:
        channels.update(found.summary.index.channels)
        known.update(found.summary.index.schemas)
    channels = {cid: ch for cid, ch in channels.items() if ch.schema_id in known}
    used = {ch.schema_id for ch in channels.values()}
    return channels, {sid: sc for sid, sc in known.items() if sid in used}


def _refusal(found: Scan, channels: dict[int, Channel], known: dict[int, Schema]) -> str | None:
    if found.header is None and not (found.metadata or found.channels or found.chunks):
        return "the MCAP holds no whole record (its writer died at once): nothing to recover"
    library = found.header.library if found.header is not None else ""
    if found.metadata_record(RUN_RECORD) is None and not library.startswith("huygens_ros/"):
        return "not a huygens_ros bag (no huygens_ros metadata record)"
    for channel in channels.values():
        if channel.message_encoding != schemas.MESSAGE_ENCODING:
            return f"topic {channel.topic!r} is encoded as {channel.message_encoding!r}, not 'cdr'"
        encoding = known[channel.schema_id].encoding
        if encoding != schemas.SCHEMA_ENCODING:
            return f"topic {channel.topic!r} has a {encoding!r} schema, not 'ros2msg'"
    return None


def _intact(found: Scan) -> bool:
    """Whether the MCAP is complete and its summary agrees with every record."""
    summary = found.summary
    if (
        summary is None
        or not found.magic_ok
        or found.header is None
        or found.dropped
        or found.notes
        or found.loose
        or found.data_end != summary.start
        or found.metadata_record(ROSBAG2_RECORD) is None
    ):
        return False
    index = summary.index
    stats = index.statistics
    assert stats is not None
    counts: dict[int, int] = dict.fromkeys(found.channels, 0)
    for chunk in found.chunks:
        if chunk.times_wrong or chunk.index_wrong or set(chunk.index_offsets) != set(chunk.index):
            return False
        for cid, entries in chunk.index.items():
            counts[cid] = counts.get(cid, 0) + len(entries) // 2
    refs = sorted(index.chunks, key=lambda c: c.offset)
    scanned = [
        (c.offset, c.length, c.start_ns, c.end_ns, c.index_length, c.index_offsets)
        for c in found.chunks
    ]
    indexed = [
        (r.offset, r.length, r.start, r.end, r.index_length, r.channel_offsets()) for r in refs
    ]
    metadata = sorted((m.offset, m.length, m.name) for m in index.metadata)
    times = (
        (min(c.start_ns for c in found.chunks), max(c.end_ns for c in found.chunks))
        if found.chunks
        else None
    )
    return (
        scanned == indexed
        and metadata == sorted((pos, length, m.name) for pos, length, m in found.metadata)
        and index.schemas == found.schemas
        and index.channels == found.channels
        and stats.message_count == found.messages
        and stats.chunk_count == len(found.chunks)
        and {c: n for c, n in stats.channel_message_counts.items() if n}
        == {c: n for c, n in counts.items() if n}
        and (times is None or (stats.message_start_time, stats.message_end_time) == times)
    )


def _recorded_info(found: Scan) -> dict[str, Any] | None:
    record = found.metadata_record(ROSBAG2_RECORD)
    try:
        info = (
            schemas.yaml_load(record.metadata.get("serialized_metadata", "")) if record else None
        )
    except yaml.YAMLError:
        return None
    return info if isinstance(info, dict) else None


def _readable_qos(text: str, where: str) -> bool:
    try:
        _qos_from_channel({"offered_qos_profiles": text}, where=where)
    except BagError:
        return False
    return True


def _listed_qos(info: dict[str, Any] | None, topic: str) -> str | None:
    """A topic's offered QoS as metadata.yaml lists it (its second copy), if readable."""
    entries = info.get("topics_with_message_count") if info else None
    for entry in entries if isinstance(entries, list) else []:
        meta = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if isinstance(meta, dict) and meta.get("name") == topic:
            try:
                profiles = [schemas.normalize_qos(p) for p in meta["offered_qos_profiles"]]
            except (BagError, KeyError, TypeError):
                return None
            return qos_yaml(profiles)
    return None


def _usable(
    channels: dict[int, Channel], known: dict[int, Schema], files: BagFiles, found: Scan
) -> dict[int, Channel]:
    """The channels a reader will accept, mended where a second copy allows.

    Damage that still parses can leave a channel a reader refuses: an unknown type
    name (its messages are then dropped: nothing could decode them) or unreadable QoS
    (taken from metadata.yaml, else the default profile).
    """
    out: dict[int, Channel] = {}
    topics: set[str] = set()
    for cid, channel in channels.items():
        name = known[channel.schema_id].name
        if not schemas.is_known(name) or channel.topic in topics:
            why = "a second channel of" if channel.topic in topics else f"unknown type {name!r} on"
            found.notes.append(f"channel {cid} is {why} {channel.topic!r}: its messages dropped")
            continue
        topics.add(channel.topic)
        text = channel.metadata.get("offered_qos_profiles", "")
        if not _readable_qos(text, channel.topic):
            listed = _listed_qos(files.info, channel.topic)
            source = "metadata.yaml's" if listed is not None else "the default profile"
            found.notes.append(f"topic {channel.topic!r}: QoS unreadable; {source} used")
            metadata = {
                **channel.metadata,
                "offered_qos_profiles": listed or qos_yaml([dict(schemas.DEFAULT_QOS)]),
            }
            channel = Channel(
                id=cid,
                topic=channel.topic,
                message_encoding=channel.message_encoding,
                metadata=metadata,
                schema_id=channel.schema_id,
            )
        out[cid] = channel
    return out


def _plan(files: BagFiles, found: Scan) -> _Plan:
    channels, known = _definitions(found)
    problem = _refusal(found, channels, known)
    if problem is not None:
        raise BagError(f"{files.bag}: {problem}; nothing changed")
    channels = _usable(channels, known, files, found)
    orphans = sum(
        len(entries) // 2
        for chunk in found.chunks
        for cid, entries in chunk.index.items()
        if cid not in channels
    ) + sum(1 for m in found.loose if m.channel_id not in channels)
    info = _new_info(files, found, channels, known)
    if _intact(found) and orphans == 0:
        recorded = _recorded_info(found)
        if recorded is not None and _agrees(recorded, info):
            fine = files.directory is None or files.info == recorded
            action = NOTHING if fine else METADATA_ONLY
            return _Plan(files, found, channels, known, 0, action, recorded)
        found.notes.append("the MCAP's rosbag2 metadata record disagrees with its messages")
    return _Plan(files, found, channels, known, orphans, REPAIRED, info)


# Fields of metadata.yaml that the messages and channels do not determine: the run
# parameters (no second copy to check them against) and where the bag was recorded.
_UNCHECKED = ("custom_data", "ros_distro")


def _agrees(recorded: dict[str, Any], computed: dict[str, Any]) -> bool:
    """Whether the rosbag2 record (no CRC of its own) describes the data found."""
    return _checked(recorded) == _checked(computed)


def _checked(info: dict[str, Any]) -> dict[str, Any]:
    return {key: value for key, value in info.items() if key not in _UNCHECKED}


def _topic_counts(found: Scan, channels: dict[int, Channel]) -> dict[int, int]:
    counts = dict.fromkeys(channels, 0)
    for chunk in found.chunks:
        for cid, entries in chunk.index.items():
            if cid in counts:
                counts[cid] += len(entries) // 2
    for message in found.loose:
        if message.channel_id in counts:
            counts[message.channel_id] += 1
    return counts


def _kept_times(found: Scan, channels: dict[int, Channel]) -> tuple[int | None, int | None]:
    times = [
        t
        for chunk in found.chunks
        for cid, entries in chunk.index.items()
        if cid in channels
        for t in (min(entries[0::2]), max(entries[0::2]))
    ] + [m.log_time for m in found.loose if m.channel_id in channels]
    return (min(times), max(times)) if times else (None, None)


def _new_info(
    files: BagFiles, found: Scan, channels: dict[int, Channel], known: dict[int, Schema]
) -> dict[str, Any]:
    counts = _topic_counts(found, channels)
    start, end = _kept_times(found, channels)
    return bag_metadata(
        file_name=files.mcap.name,
        topics=[
            (ch.topic, known[ch.schema_id].name, _qos(ch), counts[cid])
            for cid, ch in channels.items()
        ],
        start_ns=start,
        end_ns=end,
        custom_data=_custom_data(found, files.info),
    )


def _custom_data(found: Scan, info: dict[str, Any] | None) -> dict[str, str]:
    record = found.metadata_record(RUN_RECORD)
    if record is not None:
        out: dict[str, str] = {}
        for key, text in record.metadata.items():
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


# -- writing --------------------------------------------------------------------------------


def _write_mcap(plan: _Plan, mm: Any, dst: IO[bytes], spill_dir: Path) -> None:
    found, channels = plan.scan, plan.channels
    out = McapFileWriter(dst, spill_dir=spill_dir)
    try:
        for sid, schema in plan.schemas.items():
            out.add_schema(schema.name, schema.encoding, schema.data, schema_id=sid)
        for cid, ch in channels.items():
            out.add_channel(
                ch.topic, ch.message_encoding, ch.schema_id, ch.metadata, channel_id=cid
            )
        for _, _, record in found.metadata:
            if record.name != ROSBAG2_RECORD:  # describes the old file; a new one follows
                out.add_metadata(record.name, record.metadata)
        for chunk in found.chunks:
            _copy_chunk(out, mm, chunk, channels)
        for message in found.loose:
            if message.channel_id in channels:
                _add(
                    out,
                    message.channel_id,
                    message.log_time,
                    message.publish_time,
                    message.sequence,
                    message.data,
                )
        out.flush()
        out.add_metadata(ROSBAG2_RECORD, {"serialized_metadata": dump_bag_metadata(plan.info)})
        out.finish()
    except BaseException:
        out.close_spill()
        raise


def _add(out: McapFileWriter, *message: Any) -> None:
    out.add_message(*message)
    if out.chunk_bytes >= DEFAULT_CHUNK_SIZE:
        out.flush()


def _copy_chunk(out: McapFileWriter, mm: Any, chunk: Chunk, channels: dict[int, Channel]) -> None:
    record = mm[chunk.offset : chunk.offset + chunk.length]
    if set(chunk.index) <= set(channels):
        if chunk.times_wrong:  # the CRC does not cover the header: rebuild it
            record = _retimed(record, chunk)
        out.add_chunk_record(
            record,
            chunk.index,
            start_ns=chunk.start_ns,
            end_ns=chunk.end_ns,
            compression=chunk.compression,
            compressed_size=chunk.compressed_size,
            uncompressed_size=chunk.uncompressed_size,
        )
        return
    # Some of its channels are undefined: keep the messages of the others, re-chunked.
    data = _chunk_data(record)
    index, _, _, _ = index_chunk(data, 0)
    entries = sorted(
        (pos, cid) for cid, pairs in index.items() if cid in channels for pos in pairs[1::2]
    )
    for pos, cid in entries:
        length = int.from_bytes(data[pos + 1 : pos + 9], "little")
        sequence = int.from_bytes(data[pos + 11 : pos + 15], "little")
        log_time = int.from_bytes(data[pos + 15 : pos + 23], "little")
        publish = int.from_bytes(data[pos + 23 : pos + 31], "little")
        _add(out, cid, log_time, publish, sequence, data[pos + 31 : pos + 9 + length])


def _retimed(record: bytes, chunk: Chunk) -> bytes:
    return (
        record[:9]
        + chunk.start_ns.to_bytes(8, "little")
        + chunk.end_ns.to_bytes(8, "little")
        + record[25:]
    )


def _tmp_name(target: Path) -> Path:
    return target.with_name(f".{target.name}.repair-tmp")


def _keep_name(target: Path) -> Path:
    """``NAME.orig``, or ``NAME.orig.2`` and on when an earlier repair kept one."""
    candidate = target.with_name(f"{target.name}.orig")
    n = 1
    while os.path.lexists(candidate):
        n += 1
        candidate = target.with_name(f"{target.name}.orig.{n}")
    return candidate


def _fsynced(path: Path, write: Any) -> None:
    with open(path, "wb") as out:
        write(out)
        out.flush()
        os.fsync(out.fileno())


def _keep(target: Path) -> Path:
    """Give the original a second name (a hard link, or a copy where links fail)."""
    kept = _keep_name(target)
    try:
        os.link(target, kept)
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EXDEV, errno.EMLINK, errno.ENOTSUP):
            raise
        shutil.copy2(target, kept)
    return kept


def _commit(plan: _Plan, mm: Any) -> dict[str, str]:
    """Write the new files beside the old, then swap them in; returns what was kept."""
    files = plan.files
    directory = files.mcap.parent
    staged: list[tuple[Path, Path]] = []
    kept: dict[str, str] = {}
    try:
        if plan.action == REPAIRED:
            # Named *.mcap, so that it can be opened as a bag before it replaces one.
            tmp = files.mcap.with_name(f".{files.mcap.stem}.repair-tmp.mcap")
            staged.append((tmp, files.mcap))
            _fsynced(tmp, lambda out: _write_mcap(plan, mm, out, directory))
            _check_opens(tmp)
        meta = files.metadata_file
        if meta is not None:
            tmp = _tmp_name(meta)
            staged.append((tmp, meta))
            text = schemas.yaml_dump({"rosbag2_bagfile_information": plan.info})
            _fsynced(tmp, lambda out: out.write(text.encode("utf-8")))
        for _, target in staged:
            if os.path.lexists(target):
                kept[target.name] = str(_keep(target))
    except (OSError, BagError) as exc:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        for path in kept.values():
            Path(path).unlink(missing_ok=True)
        why = exc.strerror or exc if isinstance(exc, OSError) else exc
        msg = f"{files.bag}: repair failed, nothing changed: {why}"
        raise BagError(msg) from None
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    try:
        for tmp, target in staged:
            os.replace(tmp, target)
    except OSError as exc:  # a rename within one directory: hardly ever
        originals = ", ".join(kept.values()) or "nothing"
        msg = f"{files.bag}: repair failed while renaming ({exc.strerror}); originals: {originals}"
        raise BagError(msg) from None
    _fsync_dir(directory)
    return kept


def _check_opens(mcap: Path) -> None:
    """The new file must be one every reader accepts before it replaces anything."""
    try:
        open_bag(mcap)
    except BagError as exc:
        msg = f"the repaired MCAP would not open ({str(exc).replace(str(mcap), 'it')})"
        raise BagError(msg) from None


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


# -- the command ----------------------------------------------------------------------------


def repair(path: str | os.PathLike[str], *, dry_run: bool = False) -> dict[str, Any]:
    """Repair a bag (see the module's docstring); returns what was kept and dropped.

    `dry_run` reports what would be done and touches nothing.  Raises BagError, with
    nothing changed, for a path that is not a bag of this project or cannot be read, a
    bag still being recorded, or a failure while writing the repaired files.
    """
    files = locate(path, rebuild=True)
    with open_regular(files.mcap) as fh:
        try:
            if not try_lock(fh):
                msg = (
                    f"{files.bag}: still being recorded (another process holds its lock); "
                    "let it finish first; nothing changed"
                )
                raise BagError(msg)
            size = os.fstat(fh.fileno()).st_size
            if size == 0:
                raise BagError(f"{files.bag}: empty file; nothing to recover")
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as exc:
            msg = f"{files.mcap}: cannot read: {exc.strerror or exc}"
            raise BagError(msg) from None
        try:
            try:
                found = scan(mm, size)
            except NotOurs as exc:
                raise BagError(f"{files.bag}: {exc}; nothing changed") from None
            except OSError as exc:
                raise BagError(f"{files.mcap}: cannot read: {exc.strerror or exc}") from None
            plan = _plan(files, found)
            kept = {} if dry_run or plan.action == NOTHING else _commit(plan, mm)
        finally:
            mm.close()
    if kept:
        open_bag(files.bag)  # with its metadata.yaml too
    return _report(plan, kept, dry_run=dry_run)


def _report(plan: _Plan, kept: dict[str, str], *, dry_run: bool) -> dict[str, Any]:
    found, channels = plan.scan, plan.channels
    counts = _topic_counts(found, channels)
    start, end = _kept_times(found, channels)
    _fill_gaps(found)
    stats = found.summary.index.statistics if found.summary is not None else None
    messages = sum(counts.values())
    return {
        "path": str(plan.files.bag),
        "action": ("would be " if dry_run and plan.action != NOTHING else "") + plan.action,
        "messages": messages,
        "topics": {ch.topic: counts[cid] for cid, ch in channels.items()},
        "start_ns": start,
        "end_ns": end,
        "chunks": len(found.chunks),
        "dropped": [_dropped(d) for d in found.dropped],
        "orphans": plan.orphans,
        # The summary's count, when it survived, says exactly how many are gone.
        "messages_lost": None if stats is None else stats.message_count - messages,
        "bytes_dropped": sum(d.end - d.start for d in found.dropped),
        "notes": [
            *([plan.files.info_problem] if plan.files.info_problem else []),
            *([found.summary_problem] if found.summary_problem else []),
            *found.notes,
        ],
        "complete": found.data_end is not None,
        "kept": kept,
    }


def _fill_gaps(found: Scan) -> None:
    """A dropped stretch whose times are unknown lay between its neighbours' times."""
    for dropped in found.dropped:
        if dropped.start_ns is not None:
            continue
        before = [c.end_ns for c in found.chunks if c.offset < dropped.start]
        after = [c.start_ns for c in found.chunks if c.offset >= dropped.end]
        if before or after:
            dropped.start_ns = max(before) if before else None
            dropped.end_ns = min(after) if after else None


def _dropped(d: Dropped) -> dict[str, Any]:
    return {
        "bytes": [d.start, d.end],
        "reason": d.reason,
        "unfinished": d.unfinished,
        "chunks": d.chunks,
        "messages": d.messages,
        "start_ns": d.start_ns,
        "end_ns": d.end_ns,
    }


def _seconds(ns: int | None) -> str:
    return "?" if ns is None else f"{ns / 1e9:.3f}"


def describe(result: dict[str, Any]) -> list[str]:
    """The report as lines for a terminal."""
    total = f"{result['messages']} messages on {len(result['topics'])} topics"
    if result["start_ns"] is not None:
        total += f", t = {_seconds(result['start_ns'])} .. {_seconds(result['end_ns'])} s"
    lines = [f"{result['path']}: {result['action']}: {total}"]
    for d in result["dropped"]:
        what = f"{d['chunks']} chunk{'s' if d['chunks'] != 1 else ''}" if d["chunks"] else "data"
        count = "messages unknown" if d["messages"] is None else f"{d['messages']} messages"
        span = f"t = {_seconds(d['start_ns'])} .. {_seconds(d['end_ns'])} s"
        first, last = d["bytes"]
        lines.append(f"  dropped bytes {first}..{last} ({d['reason']}): {what}, {count}, {span}")
    if result["orphans"]:
        lines.append(
            f"  dropped {result['orphans']} messages on channels whose definition is lost"
        )
    if result["messages_lost"]:
        lines.append(f"  messages lost in all (the summary's count): {result['messages_lost']}")
    for note in result["notes"]:
        lines.append(f"  note: {note}")
    for name, where in result["kept"].items():
        lines.append(f"  the original {name} is kept as {where}")
    return lines


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "Recover a bag whose recorder was killed or whose file was damaged. Every "
            "record is checked; damaged chunks are skipped (and listed) and the rest is "
            "kept. The repaired MCAP is written beside the original and then renamed "
            "over it; the original stays as NAME.mcap.orig (and metadata.yaml.orig). A "
            "complete, valid bag is left untouched. Refuses bags still being recorded "
            "and files that are not huygens_ros bags."
        ),
        epilog="exit status: 0 repaired (or nothing to repair), 1 refused or failed with "
        "nothing changed, 2 bad arguments",
    )
    parser.add_argument("bag", help="rosbag2 directory (or .mcap file)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument(
        "--dry-run", action="store_true", help="report what would be done; change nothing"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``huygens-rig repair``: 0 when repaired (or nothing to repair), 1 for a bag problem
    (refused or failed, nothing changed), 2 for bad arguments."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # argparse has printed its usage line already
        return int(exc.code) if isinstance(exc.code, int) else 2
    try:
        result = repair(args.bag, dry_run=args.dry_run)
    except BagError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print("\n".join(describe(result)))
        for topic, count in result["topics"].items():
            print(f"  {topic:<34} {count:>9}")
    return 0


__all__ = ["PROG", "describe", "main", "repair"]
