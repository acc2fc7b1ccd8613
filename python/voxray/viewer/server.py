"""The local web server behind ``voxray view``: the page, its assets, and the engine's renders.

Routes (everything else is 404):

=====================  ===========================================================================
``GET /``              the page (``static/index.html``)
``GET /static/NAME``   one of the files in ``static/`` (names listed once at start; no sub-paths)
``GET /api/session``   the starting scene (normalised) and the info its editors need (JSON)
``POST /api/render``   ``{"scene", "quality": "full"|"fast", "seq", "client"}`` -> PNG (or JPEG)
``POST /api/scene``    ``{"text", "format", "source"}`` or ``{"scene"}`` (a loaded scene file) ->
                       ``{"scene", "info"}`` normalised, or an error
=====================  ===========================================================================

Security: the server binds 127.0.0.1 by default and then accepts only ``Host`` headers naming the
loopback address (no DNS rebinding). Any other ``--host`` needs a random token
(``secrets.token_urlsafe``) on every request, as ``?token=``, the ``X-Voxray-Token`` header or the
cookie the page sets, compared with ``hmac.compare_digest``. POSTs must be ``application/json``
(which a foreign page cannot send without a CORS preflight, never granted). Scenes may only name
the files the viewer was started with (:class:`voxray.viewer.session.Forbidden`), and the server
never sends the bytes of a data file.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, Dict, Optional, Tuple
from urllib.parse import parse_qs, urlsplit

from ..errors import VoxrayError
from .session import ViewerError, ViewerSession

__all__ = ["ViewerServer", "STATIC", "is_loopback", "serve"]

STATIC = Path(__file__).resolve().parent / "static"
MAX_BODY = 16 * 1024 * 1024
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
          ".json": "application/json", ".png": "image/png", ".svg": "image/svg+xml", ".map": "application/json"}


def is_loopback(host: str) -> bool:
    """True for addresses only this machine can reach (127.0.0.0/8, ::1, localhost).

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("localhost"), is_loopback("0.0.0.0"), is_loopback("::1")
    (True, True, False, True)
    """
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class ViewerServer:
    """Serves one :class:`ViewerSession` over HTTP.

    Parameters
    ----------
    session : ViewerSession
    host : str
        Address to bind (default 127.0.0.1). A non-loopback address always gets a token.
    port : int
        0 picks a free port.
    token : str, optional
        The access token (default: a random one when ``host`` is not loopback, else none).
    """

    def __init__(self, session: ViewerSession, *, host: str = "127.0.0.1", port: int = 0, token: Optional[str] = None,
                 verbose: bool = False):
        self.session = session
        self.host = host
        self.token = token if token is not None else (None if is_loopback(host) else secrets.token_urlsafe(24))
        self.verbose = verbose
        self.static_files = {p.name: p for p in STATIC.iterdir() if p.is_file() and not p.name.startswith(".")} \
            if STATIC.is_dir() else {}
        handler = type("Handler", (_Handler,), {"viewer": self})
        bind = host.strip("[]")
        server_cls = ThreadingHTTPServer
        if ":" in bind:  # IPv6
            server_cls = type("ThreadingHTTPServer6", (ThreadingHTTPServer,), {"address_family": __import__("socket").AF_INET6})
        self.httpd = server_cls((bind, port), handler)
        self.httpd.daemon_threads = True
        self.port = int(self.httpd.server_address[1])
        self._thread: Optional[threading.Thread] = None

    @property
    def url(self) -> str:
        host = self.host if ":" not in self.host or self.host.startswith("[") else f"[{self.host}]"
        if host in ("0.0.0.0", "[::]"):
            host = "127.0.0.1" if host == "0.0.0.0" else "[::1]"
        url = f"http://{host}:{self.port}/"
        return url + (f"?token={self.token}" if self.token else "")

    def start(self) -> "ViewerServer":
        """Serves in a background thread (tests, notebooks); returns self."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="voxray-viewer", daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def shutdown(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> "ViewerServer":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.shutdown()

    @property
    def cookie_name(self) -> str:
        return f"voxray_token_{self.port}"


class _Handler(BaseHTTPRequestHandler):
    viewer: ViewerServer
    server_version = "voxray-viewer"
    sys_version = ""
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        if self.viewer.verbose:
            sys.stderr.write("voxray view: " + (format % args) + "\n")

    # --- replies --------------------------------------------------------------------------------

    def _send(self, status: int, body: bytes, ctype: str, headers: Optional[Dict[str, str]] = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Cache-Control", "no-store")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            try:
                self.wfile.write(body)
            except (BrokenPipeError, ConnectionResetError):  # the page dropped a stale frame
                self.close_connection = True

    def _json(self, status: int, obj: Any, headers: Optional[Dict[str, str]] = None) -> None:
        self._send(status, json.dumps(obj).encode("utf-8"), "application/json", headers)

    def _error(self, status: int, message: str) -> None:
        self._json(status, {"error": message})

    # --- checks ---------------------------------------------------------------------------------

    def _split(self) -> Tuple[str, Dict[str, list]]:
        parts = urlsplit(self.path)
        return parts.path, parse_qs(parts.query)

    def _refuse(self) -> None:
        if self.viewer.token is None:
            self._error(HTTPStatus.FORBIDDEN, "this viewer answers only requests addressed to 127.0.0.1 or localhost")
        else:
            self._error(HTTPStatus.FORBIDDEN, "missing or wrong access token (use the URL voxray view printed)")

    def _authorised(self, query: Dict[str, list]) -> bool:
        v = self.viewer
        if v.token is None:
            # Loopback without a token: refuse Host names other than the loopback address itself,
            # so a web page cannot reach the viewer through DNS rebinding.
            host = (self.headers.get("Host") or "").strip().lower()
            name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
            return name in ("127.0.0.1", "localhost", "[::1]") or (name.startswith("127.") and is_loopback(name))
        given = []
        given += query.get("token", [])
        if self.headers.get("X-Voxray-Token"):
            given.append(self.headers["X-Voxray-Token"])
        for part in (self.headers.get("Cookie") or "").split(";"):
            k, _, val = part.strip().partition("=")
            if k == v.cookie_name:
                given.append(val)
        expected = v.token.encode("utf-8")
        return any(hmac.compare_digest(g.encode("utf-8"), expected) for g in given)

    # --- GET ------------------------------------------------------------------------------------

    def do_HEAD(self) -> None:  # noqa: N802 - http.server's naming
        self.do_GET()

    def do_GET(self) -> None:  # noqa: N802
        path, query = self._split()
        if not self._authorised(query):
            self._refuse()
            return
        if path in ("/", "/index.html"):
            headers = {"Content-Security-Policy": "default-src 'self'; img-src 'self' blob: data:; "
                                                  "style-src 'self' 'unsafe-inline'; frame-ancestors 'none'"}
            if self.viewer.token is not None:
                headers["Set-Cookie"] = f"{self.viewer.cookie_name}={self.viewer.token}; Path=/; HttpOnly; SameSite=Strict"
            self._static("index.html", headers)
        elif path.startswith("/static/"):
            self._static(path[len("/static/"):])
        elif path == "/api/session":
            try:
                s = self.viewer.session
                self._json(HTTPStatus.OK, {"scene": s.initial, "info": s.info(), "source": s.source})
            except ViewerError as exc:
                self._error(exc.status, str(exc))
        elif path == "/favicon.ico":
            self._send(HTTPStatus.NO_CONTENT, b"", "image/x-icon")
        else:
            self._error(HTTPStatus.NOT_FOUND, "not found")

    def _static(self, name: str, headers: Optional[Dict[str, str]] = None) -> None:
        # Only the names listed in static/ at start: no '/', no '..', no absolute paths, no
        # percent-decoding tricks (the name is compared undecoded against the list).
        file = self.viewer.static_files.get(name)
        if file is None:
            self._error(HTTPStatus.NOT_FOUND, "not found")
            return
        body = file.read_bytes()
        self._send(HTTPStatus.OK, body, _TYPES.get(file.suffix, "application/octet-stream"), headers)

    # --- POST -----------------------------------------------------------------------------------

    def do_POST(self) -> None:  # noqa: N802
        path, query = self._split()
        if not self._authorised(query):
            self.close_connection = True  # the body is not read
            self._refuse()
            return
        try:
            length = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            length = -1
        if length < 0 or length > MAX_BODY:
            self.close_connection = True
            self._error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"request bodies are at most {MAX_BODY} bytes")
            return
        body = self.rfile.read(length) if length else b""
        ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip().lower()
        if ctype != "application/json":
            self._error(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "POST bodies must be application/json")
            return
        try:
            req = json.loads(body.decode("utf-8"))
            if not isinstance(req, dict):
                raise ValueError("not an object")
        except (UnicodeDecodeError, ValueError) as exc:
            self._error(HTTPStatus.BAD_REQUEST, f"the body is not a JSON object ({exc})")
            return
        session = self.viewer.session
        try:
            if path == "/api/render":
                seq = req.get("seq")
                data, mime, meta = session.render(req.get("scene"), quality=str(req.get("quality", "full")),
                                                  client=str(req.get("client")) if req.get("client") is not None else None,
                                                  seq=int(seq) if isinstance(seq, (int, float)) else None)
                self._send(HTTPStatus.OK, data, mime, {"X-Voxray-Meta": json.dumps(meta)})
            elif path == "/api/scene":
                self._json(HTTPStatus.OK, session.load(req))
            else:
                self._error(HTTPStatus.NOT_FOUND, "not found")
        except ViewerError as exc:
            self._error(exc.status, str(exc))
        except VoxrayError as exc:
            self._error(HTTPStatus.BAD_REQUEST, str(exc))


def serve(session: ViewerSession, *, host: str = "127.0.0.1", port: int = 0, open_browser: bool = True,
          verbose: bool = False) -> None:
    """Serves ``session`` until Ctrl-C, printing the URL (with its token) first."""
    server = ViewerServer(session, host=host, port=port, verbose=verbose)
    print(f"voxray view: {server.url}", flush=True)
    if server.token is not None:
        print(f"voxray view: listening on {host}; the page needs the token in this URL: {server.token}", flush=True)
    print("voxray view: press Ctrl-C to stop", flush=True)
    if open_browser:
        import webbrowser

        threading.Timer(0.3, lambda: webbrowser.open(server.url)).start()
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.httpd.server_close()
