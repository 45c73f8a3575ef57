"""What the browser tests need around Foxglove Studio: a local HTTP server that honours
Range requests (Studio reads a remote bag in ranges and refuses a server that does not),
the host page, and headless Chromium driven by Playwright.

Everything is served on 127.0.0.1 from this repository and the npm folder beside this file.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import threading
from collections.abc import Iterator
from http import HTTPStatus
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
NODE_MODULES = HERE / "node_modules"
BUNDLE = NODE_MODULES / "@foxglove" / "studio-base" / "assets" / "index.js"
LAYOUTS = REPO / "layouts"
CHROMIUM = Path(os.environ.get("HUYGENS_CHROMIUM", "/usr/bin/chromium"))
# As root in a closed network: no sandbox, no GPU, none of Chromium's own traffic.
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]
_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")


def missing() -> str:
    """Why the browser tests cannot run here ('' when they can)."""
    why = []
    if not CHROMIUM.is_file():
        why.append(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    if not BUNDLE.is_file():
        why.append(f"no Foxglove Studio bundle at {BUNDLE} (npm ci in {HERE})")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        why.append("no Playwright for Python (pip install playwright)")
    return "; ".join(why)


class _Handler(SimpleHTTPRequestHandler):
    """Static files by prefix, with single byte ranges (RFC 7233), as Studio needs."""

    roots: dict[str, Path] = {}

    def log_message(self, format: str, *args: Any) -> None:
        pass

    def _resolve(self) -> Path | None:
        path = self.path.split("?", 1)[0]
        for prefix, root in self.roots.items():
            if path.startswith(prefix):
                target = (root / path[len(prefix):]).resolve()
                if target == root or root in target.parents:
                    return target
        return None

    def end_headers(self) -> None:
        self.send_header("Access-Control-Allow-Origin", "*")
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def do_HEAD(self) -> None:
        self._serve(body=False)

    def do_GET(self) -> None:
        self._serve(body=True)

    def _serve(self, *, body: bool) -> None:
        if self.path.split("?", 1)[0] == "/layouts/":
            data = json.dumps(sorted(p.name for p in LAYOUTS.glob("*.json"))).encode()
            self._send(HTTPStatus.OK, data, "application/json", body=body)
            return
        if self.path in ("/", "/index.html") or self.path.startswith("/?"):
            target: Path | None = HERE / "host" / "index.html"
        else:
            target = self._resolve()
        if target is None or not target.is_file():
            self.send_error(HTTPStatus.NOT_FOUND)
            return
        data = target.read_bytes()
        kind = self.guess_type(str(target))
        if target.suffix == ".wasm":
            kind = "application/wasm"
        header = self.headers.get("Range")
        match = _RANGE.match(header or "")
        if match is None:
            self._send(HTTPStatus.OK, data, kind, body=body)
            return
        first, last = match.groups()
        size = len(data)
        if first == "":
            start, end = max(0, size - int(last or 0)), size - 1
        else:
            start, end = int(first), min(size - 1, int(last) if last else size - 1)
        if start > end or start >= size:
            self.send_response(HTTPStatus.REQUESTED_RANGE_NOT_SATISFIABLE)
            self.send_header("Content-Range", f"bytes */{size}")
            self.end_headers()
            return
        self.send_response(HTTPStatus.PARTIAL_CONTENT)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
        self.send_header("Content-Length", str(end - start + 1))
        self.end_headers()
        if body:
            self.wfile.write(data[start:end + 1])

    def _send(self, status: HTTPStatus, data: bytes, kind: str, *, body: bool) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        if body:
            self.wfile.write(data)


@contextlib.contextmanager
def serve(extra: dict[str, Path] | None = None) -> Iterator[str]:
    """The host page, the bundle, the layouts and `extra` prefixes on 127.0.0.1 (base URL)."""
    roots = {"/node_modules/": NODE_MODULES.resolve(), "/host/": (HERE / "host").resolve(),
             "/layouts/": LAYOUTS.resolve()}
    roots.update({k: v.resolve() for k, v in (extra or {}).items()})
    handler = type("Handler", (_Handler,), {"roots": roots})
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


@contextlib.contextmanager
def browser_page(width: int = 1400, height: int = 900) -> Iterator[Any]:
    """A fresh headless Chromium (its own profile) and one page of the given size."""
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="huygens-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS,
                viewport={"width": width, "height": height})
            try:
                page = context.pages[0] if context.pages else context.new_page()
                yield page
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
