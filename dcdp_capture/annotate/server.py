"""The annotation server: the standard library's ThreadingHTTPServer on 127.0.0.1 by default.

Why the standard library: one local user, a handful of JSON and PNG routes, no templates; a
framework would add a dependency and nothing the page needs. Threads serve a tab's parallel
image requests; mask saves are serialised per pair by :mod:`.store`'s lock.

Routes (all under one origin; writes need the ``X-Dcdp-Token`` header that only the served page
knows, so another web site open in the same browser cannot post to the server)::

    GET  /                                 the page
    GET  /static/NAME                      app.js, app.css
    GET  /api/pairs                        [{pair_id, status, has_mask, built}], counts
    GET  /api/pairs/NNNN                   grid (full and working sizes, k), layers, status, review
    GET  /api/pairs/NNNN/layer/NAME        rgb, dp_left, dp_right (JPEG); disparity, confidence,
                                           disparity_conf (PNG with alpha)
    GET  /api/pairs/NNNN/mask              h·w bytes (1 = exclude), header X-Mask-Etag
    PUT  /api/pairs/NNNN/mask?base=ETAG    the same bytes -> masks/NNNN.png; 409 on a stale ETAG
    POST /api/pairs/NNNN/review            {"decision": accept|reject|unseen}
"""

from __future__ import annotations

import json
import re
import secrets
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any, Callable
from urllib.parse import parse_qs, urlsplit

import numpy as np

from ..errors import DcdpError, SessionError
from ..session import Session
from . import store
from .grid import DEFAULT_MAX_SIDE
from .views import LAYERS, ViewCache

STATIC = {"app.js": "text/javascript", "app.css": "text/css"}
PAIR = re.compile(r"^/api/pairs/(\d{4})(?:/(mask|review|layer/([a-z_]+)))?$")
LOOPBACK = ("127.0.0.1", "localhost", "::1")
MAX_BODY = 64 << 20  # a 12 MP image at k = 1 is 12 MB of mask bytes


def _static(name: str) -> bytes:
    return resources.files("dcdp_capture.annotate").joinpath("static", name).read_bytes()


class AnnotateServer(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, session: Session, host: str, port: int, max_side: int, say: Callable[[str], None]):
        self.session, self.say = session, say
        self.token = secrets.token_urlsafe(16)
        self.views = ViewCache(session, max_side)
        self.pair_ids = set(session.complete_pairs("scenes"))
        super().__init__((host, port), Handler)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"


class Handler(BaseHTTPRequestHandler):
    server: AnnotateServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base class's name)
        pass  # one line per image request would drown the progress lines

    # ------------------------------------------------------------------ replies

    def _send(self, status: int, body: bytes, ctype: str, headers: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def _json(self, obj: Any, status: int = 200) -> None:
        self._send(status, json.dumps(obj).encode(), "application/json")

    def _error(self, status: int, message: str, **extra: Any) -> None:
        self._json({"error": message, **extra}, status)

    # ------------------------------------------------------------------ dispatch

    def do_GET(self) -> None:
        self._dispatch(self._get)

    def do_PUT(self) -> None:
        self._dispatch(self._write)

    def do_POST(self) -> None:
        self._dispatch(self._write)

    def _host_ok(self) -> bool:
        """On loopback, only Host names of loopback: a page of another site renamed to point here
        (DNS rebinding) is refused."""
        if self.server.server_address[0] not in LOOPBACK:
            return True
        host = (self.headers.get("Host") or "").rsplit(":", 1)[0]
        return host in LOOPBACK or host == "[::1]"

    def _dispatch(self, fn: Callable[[str, dict[str, list[str]]], None]) -> None:
        parts = urlsplit(self.path)
        if not self._host_ok():
            return self._error(HTTPStatus.FORBIDDEN, "this server answers only to 127.0.0.1 / localhost.")
        try:
            fn(parts.path, parse_qs(parts.query))
        except store.MaskConflict as exc:
            self._error(HTTPStatus.CONFLICT, str(exc), etag=exc.etag)
        except (DcdpError, ValueError) as exc:
            self._error(HTTPStatus.BAD_REQUEST, str(exc))
        except Exception as exc:  # a bug: say so on stderr, keep serving the other requests
            self.server.say(f"annotate: error on {self.command} {parts.path}: {exc!r}")
            self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"internal error: {exc!r}")

    def _pair(self, path: str) -> tuple[str, str | None, str | None] | None:
        m = PAIR.match(path)
        if m is None:
            return None
        if m.group(1) not in self.server.pair_ids:
            raise SessionError(f"there is no complete scene pair {m.group(1)} in this session.")
        return m.group(1), m.group(2), m.group(3)

    def _get(self, path: str, query: dict[str, list[str]]) -> None:
        srv = self.server
        if path in ("/", "/index.html"):
            page = _static("index.html").decode().replace("{{TOKEN}}", srv.token).replace("{{SESSION}}", srv.session.name)
            return self._send(200, page.encode(), "text/html; charset=utf-8")
        if path.startswith("/static/") and path[8:] in STATIC:
            return self._send(200, _static(path[8:]), STATIC[path[8:]] + "; charset=utf-8")
        if path == "/api/pairs":
            pairs = store.pair_list(srv.session)
            return self._json({"session": srv.session.name, "pairs": pairs, "counts": store.counts(pairs)})
        found = self._pair(path)
        if found is None:
            return self._error(HTTPStatus.NOT_FOUND, f"no such page or API route: {path}")
        pid, what, layer = found
        view = srv.views.get(pid)
        if what is None:
            entry = srv.session.manifest().pairs("scenes").get(pid)
            return self._json({"pair_id": pid, "grid": view.grid.as_dict(), **view.info, "status": store.status_of(entry),
                               "review": store.review_of(entry)})
        if what == "mask":
            work, etag = store.load_work_mask(srv.session, pid, view.grid)
            return self._send(200, work.astype(np.uint8).tobytes(), "application/octet-stream", {"X-Mask-Etag": etag})
        if layer in view.images:
            return self._send(200, *view.images[layer])
        return self._error(HTTPStatus.NOT_FOUND, f"pair {pid} has no layer '{layer}' (layers: {', '.join(LAYERS)}; "
                                                 "disparity and confidence need `dcdp build-gt`).")

    def _write(self, path: str, query: dict[str, list[str]]) -> None:
        srv = self.server
        if self.headers.get("X-Dcdp-Token") != srv.token:
            return self._error(HTTPStatus.FORBIDDEN, "writes need the page's X-Dcdp-Token header (reload the page).")
        raw = self.headers.get("Content-Length")
        if raw is None:
            return self._error(HTTPStatus.LENGTH_REQUIRED, "writes need a Content-Length header.")
        try:
            length = int(raw)
        except ValueError:
            length = -1
        if length < 0:
            return self._error(HTTPStatus.BAD_REQUEST, f"Content-Length must be a whole number of bytes >= 0, not {raw!r}.")
        if length > MAX_BODY:
            return self._error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, "request body too large.")
        body = self.rfile.read(length)
        found = self._pair(path)
        if found is None or found[1] not in ("mask", "review"):
            return self._error(HTTPStatus.NOT_FOUND, f"no such API route: {self.command} {path}")
        pid, what, _ = found
        if what == "mask" and self.command == "PUT":
            grid = srv.views.get(pid).grid
            if len(body) != grid.w * grid.h:
                raise SessionError(f"mask body has {len(body)} bytes, pair {pid}'s working grid needs {grid.w}x{grid.h}.")
            base = (query.get("base") or [""])[0]
            work = np.frombuffer(body, np.uint8).reshape(grid.h, grid.w) > 0
            saved = store.save_work_mask(srv.session, pid, grid, work, base)
            saved["status"] = store.set_review(srv.session, pid, "saved", excluded_pct=saved["excluded_pct"])
            if saved["written"]:
                srv.say(f"  masks/{pid}.png saved ({saved['excluded_pct']:.2f}% excluded)")
            return self._json(saved)
        if what == "review" and self.command == "POST":
            try:
                decision = json.loads(body or b"{}").get("decision")
            except (ValueError, AttributeError):
                raise SessionError("review body must be JSON like {\"decision\": \"accept\"}.") from None
            status = store.set_review(srv.session, pid, str(decision))
            srv.say(f"  pair {pid}: {status}")
            return self._json({"pair_id": pid, "status": status})
        return self._error(HTTPStatus.METHOD_NOT_ALLOWED, f"{self.command} is not allowed on {path}")


def make_server(session: Session, host: str = "127.0.0.1", port: int = 8765, max_side: int = DEFAULT_MAX_SIDE,
                progress: Callable[[str], None] | None = None) -> AnnotateServer:
    """A bound server (port 0 = any free port); call serve_forever(), shutdown() from another thread."""
    if not session.complete_pairs("scenes"):
        raise SessionError(f"{session.root} has no complete scene pairs to annotate.")
    try:
        return AnnotateServer(session, host, port, max_side, progress or (lambda _m: None))
    except OSError as exc:
        raise SessionError(f"cannot listen on {host}:{port} ({exc.strerror}); choose another --port.") from None


def serve_in_thread(server: AnnotateServer) -> threading.Thread:
    thread = threading.Thread(target=server.serve_forever, name="dcdp-annotate", daemon=True)
    thread.start()
    return thread
