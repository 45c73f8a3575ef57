"""A minimal Foxglove WebSocket viewer: it subscribes as Foxglove does and keeps what it
receives (for the live benchmark and the tests; people use Foxglove or Lichtblick).

Runs its own event loop on a thread; tornado's WebSocket client (a dask dependency).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import struct
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from huygens_ros.live.subprotocol import OLD_NAME

MESSAGE_DATA = 1  # binary opcode of a message frame: op, subscription id, log time, payload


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
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ws: object | None = None
        self.connected = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        loop, ws = self._loop, self._ws
        if loop is not None and ws is not None:
            # Its read, waiting for the next message, ends with the connection.
            with contextlib.suppress(RuntimeError):  # the loop has ended already
                loop.call_soon_threadsafe(ws.close)  # type: ignore[attr-defined]
        self._thread.join(timeout=10)

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    async def _run(self) -> None:
        from tornado.websocket import websocket_connect

        deadline = time.monotonic() + self.connect_timeout
        ws = None
        while ws is None and not self._stop.is_set():
            try:
                ws = await websocket_connect(self.url, subprotocols=[self.subprotocol])
            except OSError as e:
                if time.monotonic() > deadline:
                    self.error = f"cannot connect to {self.url}: {e}"
                    return
                await asyncio.sleep(0.1)
        if ws is None:
            return
        self.selected = ws.selected_subprotocol
        self._loop, self._ws = asyncio.get_running_loop(), ws
        self.connected.set()
        try:
            # One read a message and no timer: a viewer that costs little measures the
            # server, not itself (close() ends the read by closing the connection).
            while not self._stop.is_set():
                msg = await ws.read_message()
                if msg is None:
                    return
                if isinstance(msg, str):
                    await self._control(ws, json.loads(msg))
                elif msg[0] == MESSAGE_DATA:
                    self._data(msg)
        finally:
            ws.close()

    async def _control(self, ws: object, msg: dict[str, Any]) -> None:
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
            await ws.write_message(json.dumps(  # type: ignore[attr-defined]
                {"op": "subscribe", "subscriptions": subs}))

    def _data(self, msg: bytes) -> None:
        sid, log_time = struct.unpack_from("<IQ", msg, 1)
        topic = self._subs.get(sid)
        if topic is not None:
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.last[topic] = (log_time, bytes(msg[13:]))
            if self.keep:
                self.payloads.setdefault(topic, []).append(bytes(msg[13:]))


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
    print(json.dumps({"counts": viewer.counts, "selected": viewer.selected,
                      "error": viewer.error, "cpu": own.ru_utime + own.ru_stime}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
