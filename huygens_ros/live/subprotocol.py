"""One port for every Foxglove viewer: a front that accepts both names of the protocol.

The foxglove-sdk server speaks the Foxglove WebSocket protocol under the subprotocol name
`foxglove.sdk.v1` and answers HTTP 400 to `foxglove.websocket.v1`, the name Foxglove Studio
up to 1.x (and older Lichtblick) asks for; the frames are the same.  This front takes the
viewer's connection, and when it offers only the old name, hands the handshake to the
server under the new one and the server's answer back under the old one (the accept key
does not depend on the name).  After the handshake it only copies bytes both ways.
Everything else is the server's own: a client that offers `foxglove.sdk.v1` passes
through untouched.
"""

from __future__ import annotations

import fcntl
import math
import re
import select
import socket
import struct
import termios
import threading
import time
from collections.abc import Callable

SDK_NAME = "foxglove.sdk.v1"
OLD_NAME = "foxglove.websocket.v1"
MAX_HEADER = 64 * 1024  # bytes: a handshake longer than this is no viewer's
# Looks in a row that find nothing new gone down and nothing held: quiet is judged by
# the looks, not by the clock, so a stall of the whole process (a long collection, a
# throttled container) between two looks is not taken for a server with nothing to send.
CALM_LOOKS = 5
_PROTOCOL = re.compile(rb"^(sec-websocket-protocol:)([^\r\n]*)(?=\r?\n)",
                       re.IGNORECASE | re.MULTILINE)


def _split(raw: bytes) -> tuple[bytes, bytes] | None:
    end = raw.find(b"\r\n\r\n")
    return None if end < 0 else (raw[:end + 4], raw[end + 4:])


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """The viewer's handshake as the server must see it, and whether it was renamed."""
    match = _PROTOCOL.search(head)
    if match is None:
        return head, False
    offered = [p.strip() for p in match.group(2).decode("latin-1").split(",")]
    if SDK_NAME in offered or OLD_NAME not in offered:
        return head, False
    names = ", ".join(SDK_NAME if p == OLD_NAME else p for p in offered)
    return head[:match.start(2)] + b" " + names.encode() + head[match.end(2):], True


def rewrite_response(head: bytes) -> bytes:
    """The server's answer under the name the viewer asked for."""
    return head.replace(SDK_NAME.encode(), OLD_NAME.encode())


class SubprotocolFront:
    """Listens on (host, port) and relays each connection to 127.0.0.1:`upstream`."""

    def __init__(self, host: str, port: int, upstream: int,
                 on_error: Callable[[str], None] = lambda _text: None) -> None:
        self.upstream = upstream
        self.on_error = on_error
        self.sock = socket.create_server((host, port), reuse_port=False)
        self.port: int = self.sock.getsockname()[1]
        self._closed = threading.Event()
        self._links: list[_Link] = []
        self._thread = threading.Thread(target=self._accept, name="foxglove-front", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._closed.set()
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()

    def wait_quiet(self, quiet: float, *, within: float) -> None:
        """Wait until what the server has sent has been handed on to the viewers:
        `CALM_LOOKS` looks over `quiet` s in a row find no new byte relayed and none
        waiting.  `within` s of looks at most, counted in looks too, so that a stall longer
        than that is still not an end.  No viewer, no wait."""
        interval = quiet / CALM_LOOKS
        calm, seen = 0, -1
        for _ in range(math.ceil(within / interval)):
            if not any(link.thread.is_alive() for link in self._links):
                return
            down = sum(link.down for link in self._links)
            held = any(link.holding() for link in self._links)
            calm = calm + 1 if down == seen and not held else 0
            if calm >= CALM_LOOKS:
                return
            seen = down
            time.sleep(interval)

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self.sock.accept()
            except OSError:
                return
            link = _Link()
            link.thread = threading.Thread(target=self._serve, args=(client, link),
                                           daemon=True)
            self._links = [k for k in self._links if k.thread.is_alive()] + [link]
            link.thread.start()

    def _serve(self, client: socket.socket, link: _Link) -> None:
        try:
            with client, socket.create_connection(("127.0.0.1", self.upstream)) as server:
                link.server = server
                for s in (client, server):
                    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                head, rest = self._head(client)
                head, renamed = rewrite_request(head)
                server.sendall(head + rest)
                if renamed:
                    answer, rest = self._head(server)
                    client.sendall(rewrite_response(answer) + rest)
                up = threading.Thread(target=_pump, args=(client, server), daemon=True)
                up.start()
                _pump(server, client, link)
                up.join()
        except (OSError, ValueError) as e:
            if not self._closed.is_set():
                self.on_error(f"viewer connection: {e}")

    @staticmethod
    def _head(sock: socket.socket) -> tuple[bytes, bytes]:
        raw = b""
        while (parts := _split(raw)) is None:
            data = sock.recv(4096)
            if not data:
                raise ValueError("closed during the handshake")
            raw += data
            if len(raw) > MAX_HEADER:
                raise ValueError("handshake too long")
        return parts


class _Link:
    """One viewer's connection: its relay thread, its socket to the server, and how much
    of the server's output it has passed on."""

    def __init__(self) -> None:
        self.thread = threading.Thread()
        self.server: socket.socket | None = None
        self.down = 0  # bytes relayed to the viewer
        self.passing = False  # bytes read from the server and not yet all sent on
        # Taken around a read and the flag it sets, so that no look falls between the
        # bytes leaving the socket and `passing` saying so.
        self.reading = threading.Lock()
        self._poll: select.poll | None = None

    def holding(self) -> bool:
        """Bytes the server has sent that the front has not handed on yet."""
        with self.reading:
            if self.passing:
                return True
            server = self.server
            if server is None:
                return False
            try:
                unread = fcntl.ioctl(server.fileno(), termios.FIONREAD, b"\0\0\0\0")
            except (OSError, ValueError):  # closed meanwhile: nothing more will come
                return False
            return bool(struct.unpack("i", unread)[0])

    def read(self, server: socket.socket) -> bytes:
        """The server's next bytes, once there are some (b"" once it has closed)."""
        if self._poll is None:
            self._poll = select.poll()
            self._poll.register(server, select.POLLIN)
        self._poll.poll()
        with self.reading:
            data = server.recv(65536)
            self.passing = bool(data)
            return data

    def sent(self, n: int) -> None:
        self.down += n
        self.passing = False


def _pump(src: socket.socket, dst: socket.socket, link: _Link | None = None) -> None:
    """Copy until either side closes, then close the other way too; `link` (the server's
    side) counts what is handed on to the viewer."""
    try:
        while data := (link.read(src) if link is not None else src.recv(65536)):
            dst.sendall(data)
            if link is not None:
                link.sent(len(data))
    except (OSError, ValueError):  # ValueError: a socket closed meanwhile
        pass
    finally:
        if link is not None:
            link.passing = False
        for s in (dst, src):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
