"""Message definitions, type hashes and QoS profiles exactly as rosbag2 records them.

rosbag2's MCAP plugin stores, per message type, the *file text* of the type's ``.msg``
followed by every dependency's text under a ``"=" * 80 + "\\nMSG: pkg/Type\\n"`` line
(rosbag2_storage_mcap's message_definition_cache).  We rebuild that text the same way
from the ``share/<pkg>/msg/*.msg`` files installed with the ROS wheels, so that Foxglove,
``ros2 bag`` and mcap_ros2 all decode our bags as they would a recorded one.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from huygens_ros.errors import BagError

# The graph only uses standard messages; anything else in a bag means it is not ours, and a
# reader could not deserialize it without the package anyway.
KNOWN_PACKAGES = ("std_msgs", "rosgraph_msgs", "visualization_msgs")

SEPARATOR = "=" * 80 + "\n"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
PROFILE = "ros2"

_TYPENAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
# The same field-type pattern rosbag2 uses, so dependency order and text match its output.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    (
        "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string"
    ).split()
)

# rmw's names for the QoS enums, as metadata version 9 writes them.
QOS_ENUMS = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": (
        "system_default",
        "automatic",
        "manual_by_node",
        "manual_by_topic",
        "unknown",
        "best_available",
    ),
}
# RMW_DURATION_INFINITE, which is what a publisher with default QoS reports.
INFINITE = {"sec": 9223372036, "nsec": 854775807}
DEFAULT_QOS: dict[str, Any] = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": dict(INFINITE),
    "lifespan": dict(INFINITE),
    "liveliness": "automatic",
    "liveliness_lease_duration": dict(INFINITE),
    "avoid_ros_namespace_conventions": False,
}


# libyaml when PyYAML has it: the pure-Python parser dominated opening a bag.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def yaml_load(text: str) -> Any:
    return yaml.load(text, Loader=_LOADER)


def yaml_dump(data: Any) -> str:
    return yaml.dump(
        data, Dumper=_DUMPER, sort_keys=False, default_flow_style=False, allow_unicode=True
    )


def normalize_msgtype(msgtype: str) -> str:
    """'std_msgs/Header' or 'std_msgs/msg/Header' -> 'std_msgs/msg/Header'."""
    match = _TYPENAME.match(msgtype) if isinstance(msgtype, str) else None
    if match is None:
        msg = f"message type {msgtype!r} is not of the form pkg/msg/Type"
        raise BagError(msg)
    return f"{match[1]}/msg/{match[3]}"


def is_known(msgtype: str) -> bool:
    """Whether a type is one of the standard types this package records and reads."""
    try:
        name = normalize_msgtype(msgtype)
    except BagError:
        return False
    pkg, _, typ = name.split("/")
    return pkg in KNOWN_PACKAGES and _msg_file(pkg, typ) is not None


def check_known(msgtype: str, *, topic: str | None = None) -> str:
    """Normalized type name, or BagError if it is not a std_msgs/rosgraph_msgs type."""
    where = f" on topic {topic!r}" if topic else ""
    if not is_known(msgtype):
        msg = (
            f"unknown message type {msgtype!r}{where}: only std_msgs, rosgraph_msgs and "
            "visualization_msgs "
            "types are supported"
        )
        raise BagError(msg)
    return normalize_msgtype(msgtype)


def _share_dirs() -> list[Path]:
    # AMENT_PREFIX_PATH first, as ament_index would; the venv prefix is where the wheels put
    # share/ when nothing is sourced.
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / "share"
        if share not in seen and share.is_dir():
            seen.append(share)
    return seen


@functools.cache
def _msg_file(pkg: str, typ: str) -> Path | None:
    for share in _share_dirs():
        path = share / pkg / "msg" / f"{typ}.msg"
        if path.is_file():
            return path
    return None


def _dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        name = match[1]
        if name in _PRIMITIVES:
            continue
        deps.add(name if "/" in name else f"{package}/{name}")
    # rosbag2 keeps them in a std::set, i.e. sorted bytewise.
    return sorted(deps)


@functools.cache
def message_definition(msgtype: str) -> str:
    """The full concatenated .msg text rosbag2 stores as a type's MCAP schema."""
    root = normalize_msgtype(msgtype)
    seen: set[str] = set()

    def load(name: str) -> tuple[str, str]:
        match = _TYPENAME.match(name)
        if match is None:
            msg = f"cannot resolve message type {name!r} in the definition of {root}"
            raise BagError(msg)
        path = _msg_file(match[1], match[3])
        if path is None:
            msg = f"no .msg definition of {name!r} installed (needed by {root})"
            raise BagError(msg)
        return match[1], path.read_text(encoding="utf-8")

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            msg = f"definition of {root} nests too deeply"
            raise BagError(msg)
        package, text = load(name)
        result = text
        for dep in _dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + SEPARATOR + f"MSG: {dep}\n" + append(dep, depth - 1)
        return result

    return append(root, 50)


@functools.cache
def type_hash(msgtype: str) -> str:
    """RIHS01 type description hash from the installed type description JSON, or ''."""
    try:
        name = normalize_msgtype(msgtype)
    except BagError:
        return ""
    pkg, _, typ = name.split("/")
    msg_file = _msg_file(pkg, typ)
    if msg_file is None:
        return ""
    try:
        data = json.loads(msg_file.with_suffix(".json").read_text(encoding="utf-8"))
        for entry in data["type_hashes"]:
            if entry["type_name"] == name:
                return str(entry["hash_string"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return ""


@functools.cache
def message_class(msgtype: str) -> type:
    """The rclpy message class of a known type (imports the generated module)."""
    name = check_known(msgtype)
    pkg, sub, typ = name.split("/")
    try:
        cls: type = getattr(importlib.import_module(f"{pkg}.{sub}"), typ)
    except (ImportError, AttributeError) as exc:
        msg = f"cannot import the Python class of {name}: {exc}"
        raise BagError(msg) from None
    return cls


def normalize_qos(profile: dict[str, Any]) -> dict[str, Any]:
    """One QoS profile as metadata v9 writes it; missing keys take the default profile's."""
    if not isinstance(profile, dict):
        msg = f"a QoS profile must be a dict, got {type(profile).__name__}"
        raise BagError(msg)
    unknown = set(profile) - set(DEFAULT_QOS)
    if unknown:
        msg = f"unknown QoS keys {sorted(unknown)}; valid: {list(DEFAULT_QOS)}"
        raise BagError(msg)
    out: dict[str, Any] = {}
    for key, default in DEFAULT_QOS.items():
        value = profile.get(key, default)
        if key in QOS_ENUMS:
            names = QOS_ENUMS[key]
            # Metadata versions before 9 (and rmw) use the enums' integer values.
            if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(names):
                value = names[value]
            value = str(getattr(value, "name", value)).lower()
            if value not in names:
                msg = f"QoS {key} {value!r} is not one of {names}"
                raise BagError(msg)
        elif key == "depth":
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                msg = f"QoS depth {value!r} is not a non-negative integer"
                raise BagError(msg)
        elif key == "avoid_ros_namespace_conventions":
            value = bool(value)
        else:
            value = _duration(key, value)
        out[key] = value
    return out


def _duration(key: str, value: Any) -> dict[str, int]:
    if isinstance(value, int) and not isinstance(value, bool):
        sec, nsec = divmod(value, 1_000_000_000)
        return {"sec": sec, "nsec": nsec}
    if isinstance(value, dict) and set(value) == {"sec", "nsec"}:
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    msg = f"QoS {key} {value!r} is neither nanoseconds nor {{sec, nsec}}"
    raise BagError(msg)


def qos_from_profile(profile: Any) -> dict[str, Any]:
    """Metadata dict of an rclpy ``QoSProfile`` (what the analyzer node's publishers offer)."""

    def ns(duration: Any) -> int:
        return int(duration.nanoseconds)

    return normalize_qos(
        {
            "history": profile.history.name,
            "depth": int(profile.depth),
            "reliability": profile.reliability.name,
            "durability": profile.durability.name,
            "deadline": ns(profile.deadline),
            "lifespan": ns(profile.lifespan),
            "liveliness": profile.liveliness.name,
            "liveliness_lease_duration": ns(profile.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
        }
    )
