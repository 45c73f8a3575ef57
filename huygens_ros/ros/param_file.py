"""ROS 2 parameter files read and written exactly as rcl (a node's `--params-file`) does.

rcl_yaml_param_parser walks libyaml's events and types each scalar itself (parse.c,
get_value): a `!!str` tag or quotes make a string; else one of 22 bool spellings
(y/Y/yes/.../off), else an integer if C's strtoll(text, 0) takes it all (so 0x1F is 31,
010 is 8 and an overflowing integer falls through), else a double if strtod takes it all
without ERANGE (7e-4, 1e3, .5, 5., inf, nan, 0x1p3, .inf/.NaN; 1e400 and inexact
subnormals stay strings), else a string.  `null` and `~` are strings; an empty plain value
is an error.  A list holds one type (rcl refuses [1, 2.5]); a list's type comes from its
first item.  Nested keys under ros__parameters join with '.'.  Node names join with '/'
(`ns: {node: ...}` is `ns/node`) and apply to a node when the name, with a leading '/',
matches its full name with "/*" read as one name and "/**" as any number (rclpy's rule);
sections apply in file order, the later winning.  rcl refuses aliases.

PyYAML's own typing (YAML 1.1) disagrees with all of this (7e-4 is a string to it), so
only its event parser (libyaml's when present, as rcl uses) is used here.  What rcl
accepts but is almost surely a mistake is refused, each with a one-line error: duplicate
keys and a node named twice (rcl merges them), keys next to ros__parameters, keys that
only begin with ros__parameters, several documents, lists of lists, empty lists.
The file is bounded before it is parsed: a regular file of at most MAX_BYTES, at most
MAX_DEPTH levels of nesting.
"""

from __future__ import annotations

import decimal
import math
import os
import re
import stat
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import yaml

from huygens_ros.errors import ConfigError

PARAMS_KEY = "ros__parameters"
# The biggest sensible file, a full coupling matrix for a couple of hundred clocks, is under
# this; what reading costs grows with the size, so the cap bounds what a hostile file costs
# (about 40 bytes of memory per byte at worst: a list of a million one-digit items).
MAX_BYTES = 1 << 20
# A rig file needs 5 levels (top, node, ros__parameters, a nested name, a list); namespaces
# add one each.  Deeper is not a parameter file.
MAX_DEPTH = 32

ScalarValue = bool | int | float | str
Value = ScalarValue | list[bool] | list[int] | list[float] | list[str]

_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_TRUE = {"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_SPECIAL = {".nan", ".NaN", ".NAN", ".inf", ".Inf", ".INF", "+.inf", "+.Inf", "+.INF",
            "-.inf", "-.Inf", "-.INF"}
_WS = "[ \t\n\v\f\r]*"  # strtoll and strtod skip C's isspace
_INT = re.compile(_WS + r"([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)\Z")
_DEC = re.compile(_WS + r"([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)\Z")
_HEX = re.compile(
    _WS + r"([+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?[0-9]+)?)\Z")
_NAMED = re.compile(_WS + r"([+-]?)(inf|infinity|nan(?:\([0-9A-Za-z_]*\))?)\Z", re.IGNORECASE)
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_INT64 = (-(1 << 63), (1 << 63) - 1)
_TINY = sys.float_info.min


# -- scalars ---------------------------------------------------------------------------------
def scalar(text: str, *, quoted: bool = False, tag: str | None = None) -> ScalarValue:
    """The value rcl gives one scalar (parse.c get_value)."""
    if quoted or tag == "tag:yaml.org,2002:str":
        return text
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    number = _integer(text)
    if number is not None:
        return number
    real = _double(text)
    return text if real is None else real


def _integer(text: str) -> int | None:
    m = _INT.match(text)
    if m is None:
        return None
    sign, digits = m.groups()
    if digits[:2] in ("0x", "0X"):
        value = int(digits[2:], 16)
    elif digits.startswith("0"):
        value = int(digits, 8)
    else:
        value = int(digits)
    value = -value if sign == "-" else value
    # Out of range strtoll sets ERANGE: rcl then tries it as a double.
    return value if _INT64[0] <= value <= _INT64[1] else None


def _double(text: str) -> float | None:
    if text in _SPECIAL:
        value = math.nan if "nan" in text.lower() else math.inf
        return -value if text.startswith("-") else value
    m = _NAMED.match(text)
    if m is not None:
        value = math.nan if m.group(2).lower().startswith("n") else math.inf
        return -value if m.group(1) == "-" else value
    if (m := _DEC.match(text)) is not None:
        body = m.group(1)
        value = float(body)
        exact = _decimal_equals(body, value)
    elif (m := _HEX.match(text)) is not None:
        body = m.group(1)
        try:
            value = float.fromhex(body)
        except OverflowError:
            return None
        exact = _hex_equals(body, value)
    else:
        return None
    # glibc's strtod sets ERANGE on overflow and on a tiny (subnormal or zero) inexact result.
    if math.isinf(value) or (abs(value) < _TINY and not exact):
        return None
    return value


def _decimal_equals(body: str, value: float) -> bool:
    if abs(value) >= _TINY or not math.isfinite(value):
        return True  # only tiny results need the exact comparison
    try:
        return decimal.Decimal(body) == decimal.Decimal(value)
    except decimal.DecimalException:
        return False


def _hex_equals(body: str, value: float) -> bool:
    if abs(value) >= _TINY:
        return True
    mant, _, exp = body.lstrip("+-")[2:].lower().partition("p")
    whole, _, frac = mant.partition(".")
    digits = int((whole + frac) or "0", 16)
    if digits == 0:
        return True
    power = int(exp or "0") - 4 * len(frac)
    zeros = (digits & -digits).bit_length() - 1
    # digits * 2^power in lowest terms is a double's value iff its last bit is >= 2^-1074
    # (it is tiny, so it has fewer than 53 bits).
    return power + zeros >= -1074


# -- events to a tree ------------------------------------------------------------------------
@dataclass(slots=True)
class Scalar:
    value: str
    quoted: bool
    tag: str | None
    line: int


@dataclass(slots=True)
class Seq:
    line: int
    items: list[Node] = field(default_factory=list)


@dataclass(slots=True)
class Map:
    line: int
    items: list[tuple[Scalar, Node]] = field(default_factory=list)


Node = Scalar | Seq | Map


@dataclass(frozen=True)
class Section:
    """One node's ros__parameters: rcl's node name, and each value with its line."""

    name: str
    line: int
    params: dict[str, Value]
    lines: dict[str, int]


def read_bytes(path: Path) -> bytes:
    """The file's bytes: a regular file of at most MAX_BYTES, else one ConfigError."""
    try:
        # Non-blocking: a FIFO must be refused, not waited on.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except OSError as e:
        raise ConfigError(f"config file {path} cannot be read: {e.strerror}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
            raise ConfigError(f"config file {path} cannot be read: {kind}")
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as e:
        raise ConfigError(f"config file {path} cannot be read: {e.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > MAX_BYTES:
        raise ConfigError(f"config file {path} is larger than {MAX_BYTES} bytes: "
                          "not a parameter file")
    return data


def tree(data: bytes, source: str) -> Node | None:
    """The document as a tree, built from the parser's events without recursion."""
    b = _Builder(source)
    try:
        for event in yaml.parse(data, Loader=_LOADER):
            b.take(event)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        problem = getattr(e, "problem", None)
        raise ConfigError(f"config file {source} is not valid YAML{where}"
                          + (f": {problem}" if problem else "")) from None
    return b.root


class _Builder:
    def __init__(self, source: str) -> None:
        self.source = source
        self.root: Node | None = None
        self.stack: list[Seq | Map] = []
        self.seen: list[dict[str, int]] = []  # per open mapping: key -> line
        self.key: list[Scalar | None] = []  # per open mapping: the key awaiting its value
        self.documents = 0

    def take(self, event: yaml.Event) -> None:
        # The stubs allow an event without a mark; the parser marks every one it makes.
        assert event.start_mark is not None
        line = event.start_mark.line + 1
        if isinstance(event, yaml.ScalarEvent):  # the common case first
            node = Scalar(event.value, event.style in ('"', "'"), event.tag, line)
            if self.stack and self.key[-1] is None and isinstance(self.stack[-1], Map):
                self._key(node)
            else:
                self._add(node)
        elif isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            if len(self.stack) >= MAX_DEPTH:
                raise _error(self.source, line, f"nested more than {MAX_DEPTH} levels deep")
            opened: Seq | Map = (
                Seq(line) if isinstance(event, yaml.SequenceStartEvent) else Map(line))
            self._add(opened)
            self.stack.append(opened)
            self.seen.append({})
            self.key.append(None)
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            self.stack.pop()
            self.seen.pop()
            self.key.pop()
        elif isinstance(event, yaml.AliasEvent):
            raise _error(self.source, line, f"YAML alias '*{event.anchor}' (ROS 2 nodes "
                         "refuse aliases: write the value out)")
        elif isinstance(event, yaml.DocumentStartEvent):
            self.documents += 1
            if self.documents > 1:
                raise _error(self.source, line, "holds more than one YAML document")

    def _add(self, node: Node) -> None:
        if not self.stack:
            self.root = node
            return
        top = self.stack[-1]
        if isinstance(top, Seq):
            top.items.append(node)
            return
        key = self.key[-1]
        if key is None:
            raise _error(self.source, node.line, "a key must be a name, not a list or mapping")
        top.items.append((key, node))
        self.key[-1] = None

    def _key(self, key: Scalar) -> None:
        seen = self.seen[-1]
        if key.value == "":
            raise _error(self.source, key.line, "empty key")
        if key.value in seen:
            raise _error(self.source, key.line, f"duplicate key '{key.value}' (first at line "
                         f"{seen[key.value]}): ROS 2 would silently combine the two")
        seen[key.value] = key.line
        self.key[-1] = key


def _error(source: str, line: int, what: str) -> ConfigError:
    return ConfigError(f"config file {source} line {line}: {what}")


# -- the tree as rcl reads it ----------------------------------------------------------------
def parse(data: bytes, source: str) -> list[Section]:
    """Every node section of a parameter file, in file order, typed as rcl types them."""
    root = tree(data, source)
    if root is None or (isinstance(root, Scalar) and root.value == "" and not root.quoted):
        return []
    if not isinstance(root, Map):
        raise ConfigError(f"config file {source}: top level must map node names to sections")
    out: list[Section] = []
    _nodes(root, None, source, out)
    first: dict[str, int] = {}
    for s in out:
        full = s.name if s.name.startswith("/") else "/" + s.name
        if full in first:
            # rcl keeps both and applies them in turn: almost surely a slip, so refused.
            raise _error(source, s.line, f"section '{s.name}' names the same node as the "
                         f"section at line {first[full]}")
        first[full] = s.line
    return out


def read(path: Path) -> list[Section]:
    """parse() of a file, bounded by read_bytes()."""
    return parse(read_bytes(path), str(path))


def _nodes(m: Map, prefix: str | None, source: str, out: list[Section]) -> None:
    """A mapping above ros__parameters: node names, or namespaces holding them."""
    here = f"section '{prefix}'" if prefix is not None else "top level"
    keys = [k.value for k, _ in m.items]
    if PARAMS_KEY in keys:
        key, value = m.items[keys.index(PARAMS_KEY)]
        if prefix is None:
            raise _error(source, key.line, f"{PARAMS_KEY} needs a node name above it")
        extra = [k for k, _ in m.items if k.value != PARAMS_KEY]
        if extra:
            raise _error(source, extra[0].line, f"{here} must hold only {PARAMS_KEY} "
                         f"(found '{extra[0].value}')")
        out.append(_section(prefix, key, value, source))
        return
    for key, value in m.items:
        if key.value.startswith(PARAMS_KEY):
            # rcl compares only the first 15 characters: this would be read as ros__parameters.
            raise _error(source, key.line, f"'{key.value}': write exactly {PARAMS_KEY}")
        name = _join(prefix, key.value)
        if not isinstance(value, Map):
            what = (f"section '{name}' must hold {PARAMS_KEY}" if prefix is None else
                    f"section '{prefix}' must hold {PARAMS_KEY} (found '{key.value}')")
            raise _error(source, key.line, what)
        _nodes(value, name, source, out)


def _join(prefix: str | None, name: str) -> str:
    if prefix is None:
        return name
    return prefix + name if prefix.endswith("/") else f"{prefix}/{name}"


def _section(node: str, key: Scalar, value: Node, source: str) -> Section:
    problem = node_name_problem(node)
    if problem:
        raise _error(source, key.line, f"section '{node}' is not a valid ROS 2 node name: "
                     f"{problem}")
    if isinstance(value, Scalar) and value.value == "" and not value.quoted:
        raise _error(source, key.line, f"'{node}.{PARAMS_KEY}' is empty (write {{}} for no "
                     "parameters)")
    if not isinstance(value, Map):
        raise _error(source, key.line, f"'{node}.{PARAMS_KEY}' must be a mapping")
    params: dict[str, Value] = {}
    lines: dict[str, int] = {}
    _params(value, None, node, source, params, lines)
    return Section(node, key.line, params, lines)


def _params(m: Map, prefix: str | None, node: str, source: str, params: dict[str, Value],
            lines: dict[str, int]) -> None:
    for key, value in m.items:
        name = key.value if prefix is None else f"{prefix}.{key.value}"
        where = f"'{node}.{name}'"
        if isinstance(value, Map):
            if not value.items:
                raise _error(source, key.line, f"{where} has no value")
            _params(value, name, node, source, params, lines)
            continue
        if name in params:
            raise _error(source, key.line, f"{where} is given twice (first at line "
                         f"{lines[name]})")
        params[name] = _value(value, where, source)
        lines[name] = key.line


def _scalar_value(node: Scalar, where: str, source: str) -> ScalarValue:
    if node.value == "" and not node.quoted:
        raise _error(source, node.line, f"{where} has no value")
    return scalar(node.value, quoted=node.quoted, tag=node.tag)


def _value(node: Scalar | Seq, where: str, source: str) -> Value:
    if isinstance(node, Scalar):
        return _scalar_value(node, where, source)
    if not node.items:
        raise _error(source, node.line, f"{where} is an empty list: ROS 2 cannot tell its "
                     "type (give at least one value)")
    values: list[ScalarValue] = []
    for item in node.items:
        if not isinstance(item, Scalar):
            raise _error(source, item.line, f"{where}: a list of lists or mappings is not a "
                         "ROS 2 parameter")
        values.append(_scalar_value(item, where, source))
    kinds = {kind(v) for v in values}
    if len(kinds) > 1:
        raise _error(source, node.line, f"{where} mixes {' and '.join(sorted(kinds))} values: "
                     "a ROS 2 list holds one type (write 1.0, not 1, for a double)")
    return cast(Value, values)  # of one kind: checked just above


def kind(value: object) -> str:
    """The ROS 2 type name of a value as rcl would type it."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list) and value:
        return kind(value[0]) + " list"
    return type(value).__name__


# -- which nodes a section is for ------------------------------------------------------------
def node_name_problem(name: str) -> str | None:
    """Why rcl refuses a section's node name (parse.c _validate_name), or None."""
    if name in ("/**", "/*"):
        return None
    full = name if name.startswith("/") else "/" + name
    parts = full[1:].split("/")
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if part == "":
            return "repeated or trailing '/'"
        if part in ("*", "**"):
            continue
        if not _TOKEN.match(part):
            what = "node name" if last else "namespace"
            return f"the {what} '{part}' must be letters, digits and '_' (not a digit first)"
    return None


def applies(name: str, fqn: str) -> bool:
    """Does the section `name` reach the node whose full name is `fqn` (rclpy's rule)?"""
    full = name if name.startswith("/") else "/" + name
    return re.fullmatch(full.replace("/*", "(/[A-Za-z0-9_]+)"), fqn) is not None


def for_node(sections: list[Section], fqn: str) -> dict[str, Value]:
    """What a node named `fqn` receives: every section that reaches it, later ones winning."""
    out: dict[str, Value] = {}
    for s in sections:
        if applies(s.name, fqn):
            out.update(s.params)
    return out


# -- writing ---------------------------------------------------------------------------------
_PLAIN_KEY = re.compile(r"[A-Za-z_/][A-Za-z0-9_./*]*\Z")


def dump(nodes: dict[str, dict[str, object]]) -> str:
    """A parameter file rcl reads back as exactly these typed values (no aliases, doubles
    always with a '.' or an exponent, every string quoted)."""
    lines: list[str] = []
    for node, values in nodes.items():
        lines += [f"{_key_text(node)}:", f"  {PARAMS_KEY}:"]
        if not values:
            lines[-1] += " {}"
        for name, value in values.items():
            lines.append(f"    {_key_text(name)}: {_text(value, f'{node}.{name}')}")
    return "\n".join(lines) + "\n"


def write(path: Path, nodes: dict[str, dict[str, object]]) -> None:
    """dump() into path, whole or not at all."""
    text = dump(nodes)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _key_text(key: str) -> str:
    return key if _PLAIN_KEY.match(key) else _quote(key, key)


def _text(value: object, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        if not _INT64[0] <= value <= _INT64[1]:
            raise ConfigError(f"parameter '{where}' = {value} does not fit a 64-bit integer")
        return str(value)
    if isinstance(value, float):
        return _float_text(value, where)
    if isinstance(value, str):
        return _quote(value, where)
    if isinstance(value, (list, tuple)):
        if not value:
            raise ConfigError(f"parameter '{where}' is an empty list: ROS 2 cannot type it")
        kinds = {kind(v) for v in value}
        if len(kinds) > 1 or kinds & {"list", "tuple", "dict"}:
            raise ConfigError(f"parameter '{where}' mixes {', '.join(sorted(kinds))}: a ROS 2 "
                              "list holds one type")
        return "[" + ", ".join(_text(v, where) for v in value) + "]"
    raise ConfigError(f"parameter '{where}' = {value!r} is not a ROS 2 parameter type")


def _float_text(value: float, where: str) -> str:
    if math.isnan(value):
        return ".nan"
    if math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    if value != 0.0 and abs(value) < _TINY:
        # rcl's strtod sets ERANGE on a subnormal decimal and keeps it as a string.
        return value.hex()
    text = repr(value)  # the shortest text that reads back as this double
    return text if any(c in text for c in ".e") else text + ".0"


def _quote(text: str, where: str) -> str:
    out = ['"']
    for ch in text:
        code = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 0xD800 <= code <= 0xDFFF:
            raise ConfigError(f"parameter '{where}' holds a lone surrogate: not UTF-8")
        elif _printable(code) and code not in _BREAKS:
            out.append(ch)
        else:
            out.append(f"\\u{code:04x}")
    out.append('"')
    return "".join(out)


# Line breaks to YAML (folded to a space inside quotes) and the BOM: escaped.
_BREAKS = {0x85, 0x2028, 0x2029, 0xFEFF}


def _printable(code: int) -> bool:
    """YAML's printable set (a raw character outside it makes libyaml refuse the file)."""
    return (0x20 <= code <= 0x7E or code == 0x85 or 0xA0 <= code <= 0xD7FF
            or 0xE000 <= code <= 0xFFFD or 0x10000 <= code <= 0x10FFFF)
