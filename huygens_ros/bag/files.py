"""Where a bag's files are, whether they can be opened, and whether their writer is alive.

One place locates a bag for every command (reading, playing, repairing), so that each
path mistake ends in the same one-line :class:`BagError`: a missing path, a component
that is not a directory, a name too long, a directory the user may not read, a FIFO or
a directory where a file should be (opening a FIFO would block for ever).

A recording's writer holds an exclusive ``flock`` on its ``.mcap`` for as long as it
writes.  The kernel drops the lock with the process, so a SIGKILLed recorder's bag is
free at once, and a bag whose lock is held is still being written.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import yaml

from huygens_ros.bag import schemas
from huygens_ros.errors import BagError

METADATA_FILE = "metadata.yaml"
# Filesystems without flock: the bag is then written unlocked (nothing can tell).
_NO_LOCKS = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)


@dataclass(frozen=True)
class BagFiles:
    """A located bag: what the user named, its directory (None for a bare .mcap), files."""

    bag: Path
    directory: Path | None
    mcap: Path
    info: dict[str, Any] | None  # rosbag2_bagfile_information, when metadata.yaml is good
    info_problem: str | None  # why `info` is None although there is a metadata.yaml

    @property
    def metadata_file(self) -> Path | None:
        return None if self.directory is None else self.directory / METADATA_FILE


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ENOENT:
        return "no such bag (path does not exist)"
    if exc.errno == errno.ENOTDIR:
        return "no such bag (a component of the path is not a directory)"
    return exc.strerror or str(exc)


def stat_path(path: Path) -> os.stat_result | None:
    """os.stat, None if the path does not exist; BagError for any other failure."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        msg = f"{path}: {_reason(exc)}"
        raise BagError(msg) from None


def _require_regular(path: Path, st: os.stat_result, what: str) -> None:
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        msg = f"{path}: {what} is {kind}"
        raise BagError(msg)


def open_regular(path: Path, what: str = "MCAP file") -> BinaryIO:
    """Open a regular file for reading; a FIFO, device or directory is refused unopened.

    O_NONBLOCK makes opening a FIFO that replaced the file since it was checked return
    at once; fstat then refuses it.
    """
    st = stat_path(path)
    if st is None:
        msg = f"{path}: {what} does not exist"
        raise BagError(msg)
    _require_regular(path, st, what)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        msg = f"{path}: cannot open: {_reason(exc)}"
        raise BagError(msg) from None
    try:
        _require_regular(path, os.fstat(fd), what)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def load_metadata_file(directory: Path) -> dict[str, Any]:
    """The rosbag2_bagfile_information mapping of ``directory/metadata.yaml``."""
    meta = directory / METADATA_FILE
    try:
        with open_regular(meta, "metadata.yaml") as fh:
            text = fh.read().decode("utf-8")
        doc = schemas.yaml_load(text)
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"{meta}: metadata.yaml unreadable: {getattr(exc, 'strerror', None) or exc}"
        raise BagError(msg) from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" (line {where.line + 1})" if where is not None else ""
        msg = f"{meta}: metadata.yaml unreadable: not valid YAML{line}"
        raise BagError(msg) from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        msg = f"{meta}: metadata.yaml unreadable: no rosbag2_bagfile_information mapping"
        raise BagError(msg)
    return info


def _named_mcap(directory: Path, info: dict[str, Any]) -> Path:
    storage = info.get("storage_identifier")
    if storage != "mcap":
        msg = f"{directory}: storage {storage!r} is not supported; only rosbag2 MCAP bags are"
        raise BagError(msg)
    files = info.get("relative_file_paths")
    if not isinstance(files, list) or len(files) != 1 or not isinstance(files[0], str):
        msg = (
            f"{directory / METADATA_FILE}: metadata.yaml unreadable: expected one entry in "
            f"relative_file_paths, found {files!r}"
        )
        raise BagError(msg)
    return directory / Path(files[0]).name


def _only_mcap(directory: Path) -> Path:
    try:
        candidates = sorted(
            p for p in directory.iterdir() if p.suffix == ".mcap" and not p.name.startswith(".")
        )
    except OSError as exc:
        msg = f"{directory}: cannot list the bag directory: {_reason(exc)}"
        raise BagError(msg) from None
    if len(candidates) != 1:
        found = ", ".join(p.name for p in candidates) or "none"
        msg = f"{directory}: expected one .mcap file in the bag directory, found {found}"
        raise BagError(msg)
    return candidates[0]


def locate(path: str | os.PathLike[str], *, rebuild: bool = False) -> BagFiles:
    """Find a bag's MCAP (and metadata.yaml) without opening the MCAP.

    `rebuild` (repair) accepts a bag directory whose metadata.yaml is missing or
    unreadable, since it is rebuilt from the MCAP; but a metadata.yaml that is a
    directory or a FIFO is refused even then, because it could not be replaced.
    """
    bag = Path(path)
    st = stat_path(bag)
    if st is None:
        msg = f"{bag}: no such bag (path does not exist)"
        raise BagError(msg)
    if not stat.S_ISDIR(st.st_mode):
        if bag.suffix != ".mcap":
            msg = f"{bag}: not a rosbag2 directory nor a .mcap file"
            raise BagError(msg)
        _require_regular(bag, st, ".mcap")
        return BagFiles(bag, None, bag, None, None)
    meta = bag / METADATA_FILE
    meta_st = stat_path(meta)
    info: dict[str, Any] | None = None
    problem: str | None = None
    if meta_st is None:
        if not rebuild:
            msg = f"{bag}: not a rosbag2 directory (no metadata.yaml) nor a .mcap file"
            raise BagError(msg)
    else:
        _require_regular(meta, meta_st, "metadata.yaml")
        try:
            info = load_metadata_file(bag)
            mcap = _named_mcap(bag, info)
        except BagError as exc:
            if not rebuild:
                raise
            info, problem = None, str(exc)
    if info is None:
        mcap = _only_mcap(bag)
    mcap_st = stat_path(mcap)
    if mcap_st is None:
        msg = f"{bag}: MCAP file {mcap.name} named in metadata.yaml is missing"
        raise BagError(msg)
    _require_regular(mcap, mcap_st, "MCAP file")
    return BagFiles(bag, bag, mcap, info, problem)


def lock_for_writing(fd: int, path: Path) -> None:
    """Take the writer's lock on a freshly created MCAP (held until the fd is closed)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        msg = f"{path}: another process holds this bag's lock"
        raise BagError(msg) from None
    except OSError as exc:
        if exc.errno not in _NO_LOCKS:
            msg = f"{path}: cannot lock: {exc.strerror}"
            raise BagError(msg) from None


def try_lock(fh: BinaryIO) -> bool:
    """Take an exclusive lock on an open MCAP without waiting: False if its writer lives.

    The lock is held until `fh` is closed, which keeps a second repair out too.
    """
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as exc:
        # NFS emulates flock with fcntl locks, which refuse an exclusive lock on a
        # read-only descriptor (EBADF): nothing can be told there, as without locks.
        if exc.errno not in (*_NO_LOCKS, errno.EBADF):
            raise
    return True


def being_written(path: Path) -> bool:
    """Whether a live writer holds `path`'s lock (a shared probe, released at once)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
    return False
