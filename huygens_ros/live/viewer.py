"""A minimal Foxglove WebSocket viewer: it subscribes as Foxglove does and keeps what it
receives (for the live benchmark and the tests; people use Foxglove or Lichtblick).

A WebSocket client of its own (RFC 6455 over a plain socket, on a thread): it reads
frames many at a time and costs a few microseconds a message, so the benchmark measures
the server, not its viewer.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit

from huygens_ros.live.subprotocol import OLD_NAME

MESSAGE_DATA = 1  # binary opcode of a message frame: op, subscription id, log time, payload
TEXT, BINARY, CLOSE, PING, PONG, CONTINUATION = 1, 2, 8, 9, 10, 0


class Viewer:
    """Subscribes to the advertised topics `wanted` accepts, as they appear; `keep`: keeps
    every payload, not only the last."""

    def __init__(self, url: str, *, wanted: Callable[[str], bool] = lambda _t: True,
                 subprotocol: str = OLD_NAME, connect_timeout: float = 30.0,
                 keep: bool = False) -> None:
        self.url = url
        self.wanted = wanted
        self.subprotocol = subprotocol
        self.connect_timeout = connect_timeout
        self.topics: dict[int, str] = {}  # channel id -> topic
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> its advertisement
        self.keep = keep
        self.payloads: dict[str, list[bytes]] = {}
        self.counts: dict[str, int] = {}
        self.last: dict[str, tuple[int, bytes]] = {}  # topic -> (log time ns, payload)
        self.selected: str | None = None
        self.error: str | None = None
        self._subs: dict[int, str] = {}  # subscription id -> topic
        self._stop = threading.Event()
        self._sock: socket.socket | None = None
        self._pending = b""  # what came after the handshake's answer
        self._sending = threading.Lock()  # whole frames, from either thread
        self.connected = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        sock = self._sock
        if sock is not None:
            try:
                self._send(sock, CLOSE, struct.pack(">H", 1000))  # a normal closure
                sock.shutdown(socket.SHUT_RDWR)  # ends the read under way
            except OSError:
                pass
        self._thread.join(timeout=10)

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the connection -------------------------------------------------------------------
    def _run(self) -> None:
        sock = self._connect()
        if sock is None:
            return
        try:
            self._read(sock)
        except (OSError, ValueError) as e:
            if not self._stop.is_set():
                self.error = f"connection lost: {e}"
        finally:
            sock.close()

    def _connect(self) -> socket.socket | None:
        parts = urlsplit(self.url)
        host, port = parts.hostname or "127.0.0.1", parts.port or 80
        deadline = time.monotonic() + self.connect_timeout
        while not self._stop.is_set():
            try:
                sock = socket.create_connection((host, port), timeout=10)
            except OSError as e:
                if time.monotonic() > deadline:
                    self.error = f"cannot connect to {self.url}: {e}"
                    return None
                time.sleep(0.1)
                continue
            try:
                rest = self._handshake(sock, f"{host}:{port}", parts.path or "/")
            except (OSError, ValueError) as e:
                sock.close()
                self.error = f"{self.url}: {e}"
                return None
            sock.settimeout(None)
            self._sock, self._pending = sock, rest
            self.connected.set()
            return sock
        return None

    def _handshake(self, sock: socket.socket, where: str, path: str) -> bytes:
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall((f"GET {path} HTTP/1.1\r\nHost: {where}\r\nUpgrade: websocket\r\n"
                      f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                      f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: "
                      f"{self.subprotocol}\r\n\r\n").encode())
        raw = b""
        while b"\r\n\r\n" not in raw:
            data = sock.recv(4096)
            if not data:
                raise ValueError("closed during the handshake")
            raw += data
        head, _, rest = raw.partition(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        if " 101 " not in lines[0] + " ":
            raise ValueError(f"refused: {lines[0]}")
        for line in lines[1:]:
            name, _, value = line.partition(":")
            if name.strip().lower() == "sec-websocket-protocol":
                self.selected = value.strip()
        return rest

    def _read(self, sock: socket.socket) -> None:
        buf = bytearray(self._pending)
        pieces: list[bytes] = []  # a fragmented message so far
        kind = 0
        while not self._stop.is_set():
            at = 0
            while (frame := _frame(buf, at)) is not None:
                opcode, fin, start, end = frame
                at = end
                if opcode == CLOSE:
                    return
                if opcode == PING:
                    self._send(sock, PONG, bytes(buf[start:end]))
                    continue
                if opcode == PONG:
                    continue
                if opcode != CONTINUATION:
                    kind, pieces = opcode, []
                    if fin:  # the usual case: a message in one frame
                        self._message(sock, kind, bytes(buf[start:end]))
                        continue
                pieces.append(bytes(buf[start:end]))
                if fin:
                    self._message(sock, kind, b"".join(pieces))
            del buf[:at]
            data = sock.recv(1 << 20)
            if not data:
                return
            buf += data

    def _message(self, sock: socket.socket, kind: int, payload: bytes) -> None:
        if kind == TEXT:
            self._control(sock, json.loads(payload))
        elif kind == BINARY and payload[:1] == bytes([MESSAGE_DATA]):
            self._data(payload)

    def _send(self, sock: socket.socket, opcode: int, payload: bytes) -> None:
        with self._sending:
            sock.sendall(_encode(opcode, payload))

    # -- the protocol ---------------------------------------------------------------------
    def _control(self, sock: socket.socket, msg: dict[str, Any]) -> None:
        if msg.get("op") != "advertise":
            return
        subs = []
        for channel in msg["channels"]:
            self.topics[channel["id"]] = channel["topic"]
            self.channels[channel["topic"]] = channel
            if self.wanted(channel["topic"]):
                sid = len(self._subs) + 1
                self._subs[sid] = channel["topic"]
                subs.append({"id": sid, "channelId": channel["id"]})
        if subs:
            text = json.dumps({"op": "subscribe", "subscriptions": subs})
            self._send(sock, TEXT, text.encode())

    def _data(self, msg: bytes) -> None:
        sid, log_time = struct.unpack_from("<IQ", msg, 1)
        topic = self._subs.get(sid)
        if topic is not None:
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.last[topic] = (log_time, msg[13:])
            if self.keep:
                self.payloads.setdefault(topic, []).append(msg[13:])


def _frame(buf: bytearray, at: int) -> tuple[int, bool, int, int] | None:
    """(opcode, final, payload start, payload end) of the frame at `at`, if all there (a
    server's frames are not masked)."""
    if len(buf) - at < 2:
        return None
    b0, b1 = buf[at], buf[at + 1]
    size, head = b1 & 0x7F, 2
    if size == 126:
        if len(buf) - at < 4:
            return None
        size, head = struct.unpack_from(">H", buf, at + 2)[0], 4
    elif size == 127:
        if len(buf) - at < 10:
            return None
        size, head = struct.unpack_from(">Q", buf, at + 2)[0], 10
    if b1 & 0x80:
        raise ValueError("a masked frame from the server")
    start = at + head
    if len(buf) < start + size:
        return None
    return b0 & 0x0F, bool(b0 & 0x80), start, start + size


def _encode(opcode: int, payload: bytes) -> bytes:
    """One final frame from the client, masked as a client's must be."""
    mask = os.urandom(4)
    n = len(payload)
    if n < 126:
        head = struct.pack(">BB", 0x80 | opcode, 0x80 | n)
    elif n < 1 << 16:
        head = struct.pack(">BBH", 0x80 | opcode, 0x80 | 126, n)
    else:
        head = struct.pack(">BBQ", 0x80 | opcode, 0x80 | 127, n)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    return head + mask + masked


def main(argv: list[str] | None = None) -> int:
    """A viewer on its own: counts what it gets until stdin closes, then prints it (JSON)."""
    ap = argparse.ArgumentParser(prog="python -m huygens_ros.live.viewer")
    ap.add_argument("url")
    ap.add_argument("--topics", nargs="*", default=None, help="only these (default: all)")
    ap.add_argument("--nice", type=int, default=0)
    args = ap.parse_args(argv)
    os.nice(args.nice)
    wanted = set(args.topics) if args.topics is not None else None
    with Viewer(args.url, wanted=(lambda t: t in wanted) if wanted is not None
                else (lambda _t: True)) as viewer:
        sys.stdin.read()
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({"counts": viewer.counts, "advertised": sorted(viewer.channels),
                      "selected": viewer.selected, "error": viewer.error,
                      "cpu": own.ru_utime + own.ru_stime}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
