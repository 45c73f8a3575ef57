"""The pure CDR module: its bytes are rclpy's, its readers read what rclpy wrote."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, Float64, Float64MultiArray, Header, Int64MultiArray, String

from huygens_ros.ros import cdr, convert
from huygens_ros.ros.cdr import NS_PER_S
from huygens_ros.ros.gate_status import GATE_HEAD, GateStatus
from huygens_ros.sim.lockstep import NEVER, NO_END, STATUS_HEAD, ClockState, Status, float_bits
from huygens_ros.sim.motion import unflatten

STAMPS = [0, 1, NS_PER_S - 1, NS_PER_S, NS_PER_S + 1, 2 * NS_PER_S - 1, 123_456_789_012,
          10**6 * NS_PER_S - 1, 10**6 * NS_PER_S, 10**6 * NS_PER_S + 999_999_999,
          86_400 * NS_PER_S * 30 + 7, (2**31 - 1) * NS_PER_S + NS_PER_S - 1]
NAMES = ["", "c", "cl", "clo", "cloc", "clock", "clock_", "clock_1", "clock_12", "photogate",
         "a_much_longer_node_name", "hé"]


def _raw(msg: object) -> bytes:
    raw = serialize_message(msg)
    assert isinstance(raw, bytes)
    return raw


# -- packing: byte for byte what rclpy serializes ---------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_pack_header_is_what_rclpy_serializes(name: str) -> None:
    for ns in STAMPS:
        raw = cdr.pack_header(ns, name)
        assert raw == _raw(convert.crossing_msg(ns, name)) == _raw(convert.impact_msg(ns, name))
        assert cdr.parse_header(raw) == (name, ns)


@pytest.mark.parametrize("value", [0.0, 1.4003, -0.48, 1e300, float("inf"), -0.0])
def test_pack_float64_is_what_rclpy_serializes(value: float) -> None:
    raw = cdr.pack_float64(value)
    assert raw == _raw(Float64(data=value))
    assert str(cdr.parse_float64(raw)) == str(value)


def test_pack_bool_is_what_rclpy_serializes() -> None:
    for v in (True, False):
        # rclpy pads the byte to four with whatever its buffer held; ours pads with zeros.
        ours, theirs = cdr.pack_bool(v), _raw(Bool(data=v))
        assert len(ours) == len(theirs) and ours[:5] == theirs[:5]
        assert ours[5:] == b"\x00\x00\x00"
        assert deserialize_message(ours, Bool).data is v
        assert cdr.parse_bool(ours) is v and cdr.parse_bool(theirs) is v


@pytest.mark.parametrize("text", ["", "{}", '{"a": 1.5, "b": "\\u00e9"}', "x" * 1001, "période"])
def test_pack_string_is_what_rclpy_serializes(text: str) -> None:
    assert cdr.pack_string(text) == _raw(String(data=text))


def test_scalar_readers_refuse_what_is_not_little_endian_cdr() -> None:
    big_endian = b"\x00\x00\x00\x00" + b"\x3f\xf0" + b"\x00" * 6
    for parse in (cdr.parse_float64, cdr.parse_bool):
        with pytest.raises(ValueError, match="not little-endian CDR"):
            parse(big_endian)
        with pytest.raises(ValueError, match="not little-endian CDR"):
            parse(cdr.ENCAPSULATION)


# -- parsing: what rclpy wrote ----------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_parse_header_equals_rclpy(name: str) -> None:
    for ns in STAMPS:
        raw = _raw(convert.impact_msg(ns, name))
        assert cdr.parse_header(raw) == convert.header_from(
            deserialize_message(raw, Header)) == (name, ns)


def test_parse_clock_equals_rclpy() -> None:
    for ns in STAMPS:
        raw = _raw(convert.clock_msg(ns))
        assert cdr.parse_clock(raw) == convert.ns_of(deserialize_message(raw, Clock).clock) == ns
    with pytest.raises(ValueError, match="too short"):
        cdr.parse_clock(raw[:8])


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_parse_status_equals_rclpy(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(20):
        big = [int(x) for x in rng.integers(-(2**63), 2**63 - 1, STATUS_HEAD + n, dtype=np.int64)]
        big[3] = int(rng.integers(0, 3))  # a state
        for s in (Status.decode(big, n),
                  Status(n - 1, NEVER, 0, ClockState.RUNNING, NO_END, 0, 0, (0,) * n),
                  Status(0, 12_345_678_901, 9, ClockState.STOPPED, float_bits(14.2), 3, 10**15,
                         tuple(range(n)))):
            raw = _raw(convert.status_msg(s))
            assert cdr.parse_status(raw, n) == convert.status_from(
                deserialize_message(raw, Int64MultiArray), n) == s


def test_parse_status_refuses_a_short_buffer() -> None:
    raw = _raw(Int64MultiArray(data=[1, 2, 3]))
    with pytest.raises(ValueError):
        cdr.parse_status(raw, 2)


def test_parse_status_refuses_a_status_of_another_size() -> None:
    s = Status(1, 5, 2, ClockState.RUNNING, NO_END, 0, 7, (1, 2, 3))
    raw = _raw(convert.status_msg(s))
    with pytest.raises(ValueError):
        convert.status_from(deserialize_message(raw, Int64MultiArray), 2)
    with pytest.raises(ValueError):
        cdr.parse_status(raw, 2)


def test_a_status_of_a_state_no_clock_sends_is_refused() -> None:
    data = Status(1, 5, 2, ClockState.DONE, NO_END, 0, 7, (1, 2)).encode()
    data[3] = 3
    with pytest.raises(ValueError, match=r"state 3 is not one of 0 \(running\), 1 \(stopped\)"):
        cdr.parse_status(_raw(Int64MultiArray(data=data)), 2)


def test_clock_states_keep_their_wire_numbers() -> None:
    # The README's lockstep row and every recorded bag: 0 running, 1 stopped, 2 done.
    assert [(s.name, int(s)) for s in ClockState] == [("RUNNING", 0), ("STOPPED", 1),
                                                      ("DONE", 2)]


@pytest.mark.parametrize("n", [2, 3, 7])
def test_parse_gate_status_equals_rclpy(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for state in (ClockState.RUNNING, ClockState.DONE):
        sent = tuple(int(x) for x in rng.integers(0, 2**40, n))
        s = GateStatus(state, sum(sent), int(rng.integers(0, 2**62)), sent)
        data = s.encode()
        assert data == [int(state), sum(sent), s.mark_ns, *sent]  # the README's order
        # The bytes the photogate sent before it had a name for them.
        raw = _raw(Int64MultiArray(data=data))
        built = _raw(convert.gate_status_msg(s))
        # Equal but for the alignment padding before the data, which rclpy leaves as it
        # finds it in memory.
        assert len(raw) == len(built) and raw[:16] == built[:16] and raw[20:] == built[20:]
        assert cdr.parse_gate_status(raw, n) == s == cdr.parse_gate_status(built, n)
        assert cdr.parse_gate_status(raw, n).done is (state == ClockState.DONE)


def test_parse_gate_status_refuses_another_size() -> None:
    raw = _raw(Int64MultiArray(data=[0, 3, 10, 1, 2]))
    assert cdr.parse_gate_status(raw, 2).sent == (1, 2)
    with pytest.raises(ValueError, match="does not hold"):
        cdr.parse_gate_status(raw, 3)
    with pytest.raises(ValueError, match="expected"):
        GateStatus.decode([0, 3, 10, 1, 2], 1)
    assert GATE_HEAD == 3


@pytest.mark.parametrize("count", [1, 2, 3, 7])
def test_parse_motion_end_equals_rclpy(count: int) -> None:
    rng = np.random.default_rng(count)
    for _ in range(10):
        arcs = unflatten(rng.normal(size=6 * count).tolist())
        raw = _raw(convert.motion_msg(arcs))
        msg = deserialize_message(raw, Float64MultiArray)
        assert cdr.parse_motion_end(raw) == convert.motion_from(msg)[-1][1]
        assert cdr.parse_motion_end(raw) == arcs[-1][1]
