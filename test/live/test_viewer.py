"""The test viewer's WebSocket frames (RFC 6455): what it reads of a server's frames, in
any size and split anywhere, and the masked frames it sends."""

from __future__ import annotations

import struct

import pytest

from huygens_ros.live.viewer import BINARY, CONTINUATION, TEXT, _encode, _frame


def server_frame(opcode: int, payload: bytes, *, fin: bool = True) -> bytes:
    b0 = (0x80 if fin else 0) | opcode
    n = len(payload)
    if n < 126:
        return struct.pack(">BB", b0, n) + payload
    if n < 1 << 16:
        return struct.pack(">BBH", b0, 126, n) + payload
    return struct.pack(">BBQ", b0, 127, n) + payload


@pytest.mark.parametrize("size", [0, 1, 125, 126, 65535, 65536, 200_000])
def test_a_frame_of_any_size_is_read_once_whole_and_not_before(size: int) -> None:
    payload = bytes(range(256)) * (size // 256) + bytes(size % 256)
    raw = server_frame(BINARY, payload) + server_frame(TEXT, b"next")
    first = len(raw) - 6  # the first frame's length: split anywhere, it waits for the rest
    for cut in sorted({0, 1, 3, first - 1} & set(range(first))):
        assert _frame(bytearray(raw[:cut]), 0) is None
    opcode, fin, start, end = _frame(bytearray(raw), 0)  # type: ignore[misc]
    assert (opcode, fin, raw[start:end]) == (BINARY, True, payload) and end == first
    assert _frame(bytearray(raw), end) == (TEXT, True, end + 2, end + 6)


def test_a_fragment_says_it_is_not_the_last() -> None:
    raw = bytearray(server_frame(TEXT, b"ab", fin=False) + server_frame(CONTINUATION, b"c"))
    assert _frame(raw, 0) == (TEXT, False, 2, 4)
    assert _frame(raw, 4) == (CONTINUATION, True, 6, 7)


def test_a_masked_frame_from_a_server_is_refused() -> None:
    with pytest.raises(ValueError, match="masked"):
        _frame(bytearray(b"\x82\x81abcdX"), 0)


@pytest.mark.parametrize("size", [5, 300, 70_000])
def test_the_clients_frames_are_masked_and_unmask_to_the_payload(size: int) -> None:
    payload = bytes(i % 251 for i in range(size))
    raw = _encode(TEXT, payload)
    assert raw[0] == 0x80 | TEXT and raw[1] & 0x80
    n, head = raw[1] & 0x7F, 2
    if n == 126:
        n, head = struct.unpack_from(">H", raw, 2)[0], 4
    elif n == 127:
        n, head = struct.unpack_from(">Q", raw, 2)[0], 10
    mask, body = raw[head:head + 4], raw[head + 4:]
    assert n == size and bytes(b ^ mask[i % 4] for i, b in enumerate(body)) == payload
