"""The live view's front: foxglove-sdk's server refuses the protocol's older name, which
Foxglove Studio 1.x asks for; through the front both names connect, to a real SDK server."""

from __future__ import annotations

import base64
import os
import socket
import time
from collections.abc import Iterator

import pytest

from huygens_ros.live.subprotocol import (
    OLD_NAME,
    SDK_NAME,
    SubprotocolFront,
    rewrite_request,
    rewrite_response,
)

HANDSHAKE = ("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
             "Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
             "Sec-WebSocket-Protocol: {names}\r\n\r\n")


def test_rewrite_renames_only_a_handshake_that_offers_only_the_old_name() -> None:
    head = HANDSHAKE.format(key="k", names=OLD_NAME).encode()
    renamed, changed = rewrite_request(head)
    assert changed and f"Sec-WebSocket-Protocol: {SDK_NAME}\r\n".encode() in renamed
    assert renamed.replace(SDK_NAME.encode(), OLD_NAME.encode()) == head
    for names in (SDK_NAME, f"{SDK_NAME}, {OLD_NAME}", "other"):
        head = HANDSHAKE.format(key="k", names=names).encode()
        assert rewrite_request(head) == (head, False)
    no_protocol = b"GET / HTTP/1.1\r\nHost: x\r\n\r\n"
    assert rewrite_request(no_protocol) == (no_protocol, False)
    answer = f"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: {SDK_NAME}\r\n\r\n"
    assert rewrite_response(answer.encode()) == answer.replace(SDK_NAME, OLD_NAME).encode()


@pytest.fixture
def sdk_port() -> Iterator[int]:
    foxglove = pytest.importorskip("foxglove")
    server = foxglove.start_server(host="127.0.0.1", port=0)
    try:
        yield server.port
    finally:
        server.stop()


def _handshake(port: int, names: str) -> str:
    key = base64.b64encode(os.urandom(16)).decode()
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(HANDSHAKE.format(key=key, names=names).encode())
        answer = b""
        deadline = time.monotonic() + 10
        while b"\r\n\r\n" not in answer and time.monotonic() < deadline:
            data = s.recv(4096)
            if not data:
                break
            answer += data
    return answer.decode("latin-1")


def test_the_sdk_alone_refuses_the_old_name(sdk_port: int) -> None:
    assert _handshake(sdk_port, OLD_NAME).startswith("HTTP/1.1 400")
    assert _handshake(sdk_port, SDK_NAME).startswith("HTTP/1.1 101")


@pytest.mark.parametrize("names", [OLD_NAME, SDK_NAME, f"{SDK_NAME}, {OLD_NAME}"])
def test_through_the_front_both_names_connect(sdk_port: int, names: str) -> None:
    front = SubprotocolFront("127.0.0.1", 0, sdk_port)
    try:
        answer = _handshake(front.port, names)
    finally:
        front.close()
    assert answer.startswith("HTTP/1.1 101"), answer
    chosen = [line.split(":", 1)[1].strip() for line in answer.split("\r\n")
              if line.lower().startswith("sec-websocket-protocol:")]
    assert chosen == [OLD_NAME if names == OLD_NAME else SDK_NAME]


def test_a_viewer_of_the_old_name_gets_the_channels_bytes(sdk_port: int) -> None:
    """Frames pass the front unchanged: a message logged on a channel arrives whole."""
    import foxglove

    from huygens_ros.live.viewer import Viewer

    front = SubprotocolFront("127.0.0.1", 0, sdk_port)
    channel = foxglove.Channel("/probe", schema=foxglove.Schema(
        name="std_msgs/msg/Float64", encoding="ros2msg", data=b"float64 data"),
        message_encoding="cdr")
    payload = b"\x00\x01\x00\x00" + (0.25).hex().encode()[:8]
    try:
        with Viewer(f"ws://127.0.0.1:{front.port}", subprotocol=OLD_NAME) as viewer:
            deadline = time.monotonic() + 20
            while "/probe" not in viewer.last and time.monotonic() < deadline:
                channel.log(payload, log_time=123)
                time.sleep(0.05)
            assert viewer.selected == OLD_NAME
            assert viewer.last["/probe"] == (123, payload)
    finally:
        channel.close()
        front.close()
