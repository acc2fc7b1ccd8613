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

Abuse: no peer can hold the server (:class:`Limits` has the numbers). One I/O thread accepts
connections and reads every request's headers without blocking, under a deadline and a size
limit, and checks the token (or the ``Host``) as soon as they are complete, so a connection that
never finishes its headers costs a file descriptor for a few seconds and no thread. Only complete,
authorised requests go to a fixed pool of workers, through a bounded queue (503 past it). Renders
are priced before they start (:func:`render_cost`, refused over the budget with 422) and run one
at a time on a render thread that serves clients round-robin, a client's newer frame replacing its
older queued one (:class:`RenderQueue`). Every failure is answered with a JSON ``{"error": ...}``
and a 4xx/5xx status; unexpected exceptions are logged as one line on stderr.
"""

from __future__ import annotations

import collections
import dataclasses
import hmac
import http.client
import io
import ipaddress
import json
import math
import queue
import re
import secrets
import selectors
import socket
import sys
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple
from urllib.parse import parse_qs, urlsplit

import numpy as np

from .._engine import CancelToken
from ..errors import VoxrayError
from .session import FAST_PIXELS, MAX_SIDE, Superseded, ViewerError, ViewerSession

__all__ = ["ViewerServer", "Limits", "RenderQueue", "STATIC", "is_loopback", "serve", "render_cost", "check_budget",
           "run_render", "error_reply", "Busy", "OverBudget", "RENDER_BUDGET"]

STATIC = Path(__file__).resolve().parent / "static"
MAX_BODY = 16 * 1024 * 1024
#: Samples per frame (pixels x samples along the longest ray) a viewer renders at most by default:
#: a 2048x2048 frame through a 512^3 volume at its own spacing fits.
RENDER_BUDGET = 4_000_000_000
#: JSON bodies nest at most this deep (a scene nests about 6 levels).
MAX_JSON_DEPTH = 32
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
          ".json": "application/json", ".png": "image/png", ".svg": "image/svg+xml", ".map": "application/json"}


@dataclasses.dataclass(frozen=True)
class Limits:
    """What one viewer server lets its peers hold (docs/viewer.md, "Limits").

    Parameters
    ----------
    header_timeout : float
        Seconds from a request's first byte (a new connection: from its accept) to the end of its
        headers; a slower peer is dropped.
    idle_timeout : float
        Seconds a keep-alive connection may wait for its next request.
    socket_timeout : float
        Seconds any one read or write of a request a worker has taken may block.
    body_timeout : float
        Seconds to receive a whole request body.
    max_header_bytes : int
        Bytes of request line and headers (431 past it).
    max_body : int
        Bytes of a request body (413 past it).
    workers : int
        Connection workers (threads). Requests with complete headers queue for them.
    queue : int
        Requests waiting for a worker; past it 503.
    max_connections : int
        Open connections; past it an idle one is closed, or the new one refused with 503.
    render_budget : float
        Samples per frame (pixels x samples along the longest ray); a dearer request gets 422.
    render_queue : int, optional
        Clients with a frame waiting to render; past it 503 (default: ``workers - 4``, so
        renders never take every worker).
    """

    header_timeout: float = 5.0
    idle_timeout: float = 30.0
    socket_timeout: float = 10.0
    body_timeout: float = 30.0
    max_header_bytes: int = 64 * 1024
    max_body: int = MAX_BODY
    workers: int = 16
    queue: int = 64
    max_connections: int = 256
    render_budget: float = RENDER_BUDGET
    render_queue: Optional[int] = None

    def __post_init__(self) -> None:
        for name in ("header_timeout", "idle_timeout", "socket_timeout", "body_timeout", "render_budget"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ViewerError(f"Limits.{name}={value!r}: give a positive number")
        for name in ("max_header_bytes", "max_body", "workers", "queue", "max_connections"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ViewerError(f"Limits.{name}={value!r}: give a positive integer")
        if self.render_queue is not None and not (isinstance(self.render_queue, int) and self.render_queue >= 1):
            raise ViewerError(f"Limits.render_queue={self.render_queue!r}: give a positive integer")

    @property
    def renders_waiting(self) -> int:
        """Clients whose frames may wait for the render thread at once."""
        return self.render_queue if self.render_queue is not None else max(1, self.workers - 4)


class Busy(ViewerError):
    """The server is at one of its :class:`Limits`; try again later."""

    status = 503


class OverBudget(ViewerError):
    """A frame costs more samples than the server's render budget."""

    status = 422

    def __init__(self, message: str, *, cost: int, budget: float):
        super().__init__(message)
        self.cost, self.budget = cost, budget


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


# --- errors: one mapping from an exception to a reply ---------------------------------------------


def error_reply(exc: BaseException) -> Tuple[int, str]:
    """The HTTP status and message for an exception raised while serving a request.

    Clear errors (:class:`ViewerError`, :class:`voxray.VoxrayError`) keep their message. Values
    Python could not take (``OverflowError``, ``ValueError``, ``RecursionError``) are the request's
    fault: 400. Anything else, a Rust panic (``RuntimeError``) included, is the server's: 500.

    Examples
    --------
    >>> error_reply(OverflowError("Python int too large to convert to C long"))
    (400, 'the request has a value voxray cannot take (OverflowError: Python int too large to convert to C long)')
    >>> error_reply(RuntimeError("internal error in voxray: index out of bounds"))[0]
    500
    """
    if isinstance(exc, ViewerError):
        return int(exc.status), str(exc)
    if isinstance(exc, VoxrayError):
        return 400, str(exc)
    if isinstance(exc, RecursionError):
        return 400, f"the request nests too deeply ({_one_line(exc)})"
    if isinstance(exc, (OverflowError, ValueError)):
        return 400, f"the request has a value voxray cannot take ({type(exc).__name__}: {_one_line(exc)})"
    return 500, f"internal error ({type(exc).__name__}: {_one_line(exc)})"


def _one_line(exc: BaseException, limit: int = 300) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def log_error(where: str, exc: BaseException) -> None:
    """One line on stderr for an exception no clear error covered (never a traceback)."""
    try:
        sys.stderr.write(f"voxray view: {where}: {type(exc).__name__}: {_one_line(exc)}\n")
        sys.stderr.flush()
    except (OSError, ValueError):  # stderr closed
        pass


def _is_exit(exc: BaseException) -> bool:
    return isinstance(exc, (KeyboardInterrupt, SystemExit, GeneratorExit))


# --- request bodies ---------------------------------------------------------------------------------

_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)


def json_depth(text: str) -> int:
    """How deep the arrays and objects of a JSON text nest (strings skipped), without parsing it.

    Examples
    --------
    >>> json_depth('{"a": [[1], "]]]["], "b": {}}'), json_depth("[" * 5)
    (3, 5)
    """
    raw = np.frombuffer(_STRING.sub('""', text).encode("utf-8", "replace"), np.uint8)
    opening = (raw == ord("[")) | (raw == ord("{"))
    where = np.flatnonzero(opening | (raw == ord("]")) | (raw == ord("}")))
    if where.size == 0:
        return 0
    steps = np.where(opening[where], 1, -1).astype(np.int32)
    return int(np.cumsum(steps).max(initial=0))


def parse_json(body: bytes, *, what: str = "the body", max_depth: int = MAX_JSON_DEPTH) -> Any:
    """A JSON document, refused with a :class:`ViewerError` when it is not UTF-8, not JSON or nests
    deeper than ``max_depth`` (checked before parsing, so no parser recursion)."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ViewerError(f"{what} is not UTF-8 ({exc})") from None
    depth = json_depth(text)
    if depth > max_depth:
        raise ViewerError(f"{what} nests {depth} levels deep; the viewer accepts at most {max_depth}")
    try:
        return json.loads(text)
    except RecursionError:
        raise ViewerError(f"{what} nests too deeply") from None
    except ValueError as exc:
        raise ViewerError(f"{what} is not JSON ({exc})") from None


def check_strings(obj: Any, where: str) -> None:
    """Refuses NUL characters and lone surrogates in any key or string of ``obj`` (a file name with
    one reaches the OS as an exception, or a native library as an abort)."""
    stack: List[Tuple[str, Any]] = [(where, obj)]
    while stack:
        at, value = stack.pop()
        if isinstance(value, str):
            bad = _bad_char(value)
            if bad:
                raise ViewerError(f"{at}: {value[:60]!r} contains {bad}")
        elif isinstance(value, dict):
            for k, v in value.items():
                if isinstance(k, str) and _bad_char(k):
                    raise ViewerError(f"{at}: the key {k[:60]!r} contains {_bad_char(k)}")
                stack.append((f"{at}.{k}", v))
        elif isinstance(value, list):
            stack.extend((f"{at}[{i}]", v) for i, v in enumerate(value))


def _bad_char(text: str) -> Optional[str]:
    if "\x00" in text:
        return "a NUL character"
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return "a lone surrogate (not a character)"
    return None


def _frame_number(seq: Any) -> Optional[int]:
    """``seq`` as an integer frame number: an integer, or a float with an integer value, below 2**53."""
    if seq is None:
        return None
    if isinstance(seq, bool) or not isinstance(seq, (int, float)) or \
            (isinstance(seq, float) and not (math.isfinite(seq) and seq == int(seq))) or abs(seq) > 2 ** 53:
        raise ViewerError(f"seq: {seq!r} is not a frame number (an integer of at most 2**53)")
    return int(seq)


# --- renders: their price, their queue, and the one function that runs them ------------------------


def render_cost(scene: Any, quality: str = "full") -> Tuple[int, Dict[str, Any]]:
    """The samples a frame of ``scene`` takes at most: pixels x samples along the longest ray (the
    diagonal of the visible layers' world bounds over the sample distance), as the viewer renders
    it (a ``"fast"`` frame is smaller, with twice the step). Returns ``(cost, parts)``.

    Computed from the scene alone, before anything renders; crops, clip planes and empty-space
    skipping only make a frame cheaper than this.
    """
    if quality not in ("full", "fast"):
        raise ViewerError(f"quality={quality!r}; choose 'full' or 'fast'")
    width, height = scene.size
    if width > MAX_SIDE or height > MAX_SIDE:
        raise ViewerError(f"size {width}x{height}: the viewer renders at most {MAX_SIDE} pixels per side")
    visible = [layer for layer in scene.layers if layer.visible] or list(scene.layers)
    step = scene.sample_distance
    if step is None:  # the renderer's default: the finest voxel spacing
        step = min(min(layer.volume.spacing) for layer in visible)
    step = float(step)
    if quality == "fast":  # as ViewerSession.render makes a fast frame
        k = min(1.0, math.sqrt(FAST_PIXELS / float(width * height)))
        width, height = max(1, round(width * k)), max(1, round(height * k))
        step *= 2.0
    # The union of the visible layers' world boxes (all layers' when none is visible: such a frame
    # is cheap, and this stays an upper bound).
    boxes = np.asarray([layer.bounds for layer in visible], float)
    diagonal = float(np.linalg.norm(boxes[:, 1::2].max(axis=0) - boxes[:, 0::2].min(axis=0)))
    samples = max(1, math.ceil(diagonal / step))
    return width * height * samples, {"width": width, "height": height, "samples": samples, "step": step,
                                      "diagonal": diagonal}


def check_budget(scene: Any, quality: str, budget: float) -> int:
    """Raises :class:`OverBudget` (naming the budget, the cost and what to lower) when a frame of
    ``scene`` costs more than ``budget`` samples; returns the cost."""
    cost, p = render_cost(scene, quality)
    if cost > budget:
        raise OverBudget(
            f"this {quality} frame costs {cost:.3g} samples ({p['width']}x{p['height']} pixels x {p['samples']} samples "
            f"along the longest ray: a {p['diagonal']:.4g} diagonal at sample distance {p['step']:.4g}); the viewer "
            f"renders at most {budget:.3g} per frame: lower size or raise sample_distance "
            f"(or start voxray view with a larger --render-budget)", cost=cost, budget=budget)
    return cost


class RenderJob:
    """One frame a client asked for; the worker that took its request waits on :attr:`done`."""

    __slots__ = ("spec", "quality", "client", "seq", "key", "done", "cancel", "result", "error")

    def __init__(self, spec: Any, *, quality: str, client: Optional[str], seq: Optional[int], key: Any):
        self.spec, self.quality, self.client, self.seq, self.key = spec, quality, client, seq, key
        self.done = threading.Event()
        #: Cancelled when the client has gone (its connection closed): a waiting frame is dropped,
        #: and a running one stops at its next tile (see run_render).
        self.cancel = CancelToken()
        self.result: Optional[Tuple[bytes, str, Dict[str, Any]]] = None
        self.error: Optional[BaseException] = None

    def finish(self, result: Any = None, error: Optional[BaseException] = None) -> None:
        self.result, self.error = result, error
        self.done.set()


def run_render(session: ViewerSession, job: RenderJob) -> Tuple[bytes, str, Dict[str, Any]]:
    """Runs one frame for a request: the only place the server renders.

    ``job.cancel`` (cancelled by the worker whose client closed its connection) goes to the core,
    which checks it per tile (CPU) or per band of rows (GPU): a frame nobody waits for stops early
    and raises :class:`voxray.RenderCancelled`, which the queue hands to the job as its error. The
    queue also skips frames cancelled before they start.
    """
    return session.render(job.spec, quality=job.quality, client=job.client, seq=job.seq, cancel=job.cancel)


class RenderQueue:
    """Frames rendered one at a time on one thread, fairly between clients.

    Each client (``key``) has at most one frame waiting: a newer one replaces it (the older gets
    :class:`Superseded`, 409) and keeps its place in line. Clients are served in the order their
    waiting frame arrived, so a client that always has a frame ready waits for every other client
    once per frame (round-robin). At most ``max_waiting`` clients wait at once (:class:`Busy`).
    """

    def __init__(self, session: ViewerSession, *, max_waiting: int):
        self.session = session
        self.max_waiting = max_waiting
        self._cv = threading.Condition()
        self._waiting: "collections.OrderedDict[Any, RenderJob]" = collections.OrderedDict()
        self._stopped = False
        self.rendered = 0
        self._thread = threading.Thread(target=self._run, name="voxray-viewer-render", daemon=True)
        self._thread.start()

    def submit(self, job: RenderJob) -> None:
        with self._cv:
            if self._stopped:
                raise Busy("the viewer is shutting down")
            old = self._waiting.get(job.key)
            if old is None and len(self._waiting) >= self.max_waiting:
                raise Busy(f"the viewer has {len(self._waiting)} clients' frames waiting to render; try again shortly")
            if old is not None:
                old.finish(error=Superseded(f"frame {old.seq} was superseded by frame {job.seq} of the same client "
                                            "before it started"))
            self._waiting[job.key] = job  # a replaced frame keeps its client's turn
            self._cv.notify()

    def stop(self) -> None:
        """Fails the waiting frames; a running one finishes on its own (daemon) thread."""
        with self._cv:
            self._stopped = True
            self._cv.notify_all()
        self._thread.join(timeout=0.5)

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._waiting and not self._stopped:
                    self._cv.wait()
                if self._stopped:
                    for job in self._waiting.values():
                        job.finish(error=Busy("the viewer is shutting down"))
                    self._waiting.clear()
                    return
                _, job = self._waiting.popitem(last=False)
            if job.cancel.cancelled:  # its client has gone
                job.finish(error=ViewerError("the client closed its connection"))
                continue
            try:
                job.finish(result=run_render(self.session, job))
            except BaseException as exc:  # the render thread must outlive any scene
                if _is_exit(exc):
                    raise
                job.finish(error=exc)
            self.rendered += 1


# --- connections ------------------------------------------------------------------------------------


class _Conn:
    """One client connection: its socket, the bytes of its next request read so far, its deadline."""

    __slots__ = ("sock", "addr", "buf", "deadline", "since", "idle", "kept", "closing")

    def __init__(self, sock: socket.socket, addr: Any, deadline: float):
        self.sock, self.addr = sock, addr
        self.buf = bytearray()
        self.since = time.monotonic()
        self.deadline = deadline
        self.idle = True  # no byte of the next request yet
        self.kept = False  # kept alive after a request, waiting for the next one (idle_timeout)
        self.closing = False  # refused: its replies are sent, what it still sends is discarded


class _Reader:
    """The handler's ``rfile``: the bytes the I/O thread read (the complete headers) first, then the
    socket, all of it under one body deadline."""

    def __init__(self, conn: _Conn, limits: Limits):
        self._sock, self._limits = conn.sock, limits
        self._buf = conn.buf
        self._deadline: Optional[float] = None

    def _fill(self) -> bool:
        if self._deadline is None:
            self._deadline = time.monotonic() + self._limits.body_timeout
        left = self._deadline - time.monotonic()
        late = TimeoutError(f"the request body took more than {self._limits.body_timeout:g} s")
        if left <= 0:
            raise late
        self._sock.settimeout(min(left, self._limits.socket_timeout))
        try:
            chunk = self._sock.recv(256 * 1024)
        except TimeoutError:
            if left <= self._limits.socket_timeout:
                raise late from None
            raise
        finally:
            self._sock.settimeout(self._limits.socket_timeout)
        if not chunk:
            return False
        self._buf += chunk
        return True

    def readline(self, limit: int = -1) -> bytes:
        while True:
            i = self._buf.find(b"\n")
            if i >= 0 and (limit < 0 or i < limit):
                n = i + 1
                break
            if 0 <= limit <= len(self._buf):
                n = limit
                break
            if not self._fill():
                n = len(self._buf)
                break
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def read(self, n: int = -1) -> bytes:
        while (n < 0 or len(self._buf) < n) and self._fill():
            pass
        n = len(self._buf) if n < 0 else min(n, len(self._buf))
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out


class _Writer:
    """The handler's ``wfile``: unbuffered, every write under the socket's timeout."""

    def __init__(self, sock: socket.socket):
        self._sock = sock

    def write(self, data: bytes) -> int:
        # In pieces: sendall's timeout bounds a whole call, and a large frame to a slow but live
        # client should be bounded by its progress, not its size.
        view = memoryview(data)
        for at in range(0, len(view), 256 * 1024):
            self._sock.sendall(view[at:at + 256 * 1024])
        return len(data)

    def flush(self) -> None:
        pass


def _header_end(buf: bytearray) -> int:
    """The index just past the blank line that ends a request's headers, or -1."""
    i = buf.find(b"\r\n\r\n")
    j = buf.find(b"\n\n")
    ends = [k + 4 for k in (i,) if k >= 0] + [k + 2 for k in (j,) if k >= 0]
    return min(ends) if ends else -1


def _response(status: int, message: str, *, close: bool = True) -> bytes:
    """A complete JSON error response, for replies the I/O thread sends itself."""
    body = json.dumps({"error": message}).encode("utf-8")
    phrase = HTTPStatus(status).phrase
    head = (f"HTTP/1.1 {status} {phrase}\r\nContent-Type: application/json\r\nContent-Length: {len(body)}\r\n"
            "X-Content-Type-Options: nosniff\r\nCache-Control: no-store\r\n"
            + ("Connection: close\r\n" if close else "") + "\r\n")
    return head.encode("latin-1") + body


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
    verbose : bool
        Log every request on stderr.
    limits : Limits, optional
        Timeouts, pool and queue sizes and the render budget (default :class:`Limits`).
    """

    def __init__(self, session: ViewerSession, *, host: str = "127.0.0.1", port: int = 0, token: Optional[str] = None,
                 verbose: bool = False, limits: Optional[Limits] = None):
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ViewerError(f"port {port!r}: give 0 (a free port) to 65535")
        self.session = session
        self.host = host
        self.token = token if token is not None else (None if is_loopback(host) else secrets.token_urlsafe(24))
        self.verbose = verbose
        self.limits = limits if limits is not None else Limits()
        self.static_files = {p.name: p for p in STATIC.iterdir() if p.is_file() and not p.name.startswith(".")} \
            if STATIC.is_dir() else {}
        bind = host.strip("[]")
        family = socket.AF_INET6 if ":" in bind else socket.AF_INET
        self._listener = socket.create_server((bind, port), family=family, backlog=128)
        self._listener.setblocking(False)
        self.port = int(self._listener.getsockname()[1])
        self._handler = type("Handler", (_Handler,), {"viewer": self})
        self._ready: "queue.Queue[Optional[_Conn]]" = queue.Queue(maxsize=self.limits.queue)
        self._returned: "queue.SimpleQueue[_Conn]" = queue.SimpleQueue()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._lock = threading.Lock()
        self._busy = 0  # connections a worker has, or that wait for one
        self._conns: Dict[int, _Conn] = {}  # connections the I/O thread watches
        self._stop = threading.Event()
        self._done = threading.Event()
        self._closed = False
        self._workers: List[threading.Thread] = []
        self.renders: Optional[RenderQueue] = None
        self._thread: Optional[threading.Thread] = None
        self.stats: "collections.Counter[str]" = collections.Counter()  # refused and dropped connections, by reason (tests, logs)

    @property
    def url(self) -> str:
        host = self.host if ":" not in self.host or self.host.startswith("[") else f"[{self.host}]"
        if host in ("0.0.0.0", "[::]"):
            host = "127.0.0.1" if host == "0.0.0.0" else "[::1]"
        url = f"http://{host}:{self.port}/"
        return url + (f"?token={self.token}" if self.token else "")

    @property
    def cookie_name(self) -> str:
        return f"voxray_token_{self.port}"

    def start(self) -> "ViewerServer":
        """Serves in a background thread (tests, notebooks); returns self."""
        self._thread = threading.Thread(target=self.serve_forever, name="voxray-viewer", daemon=True)
        self._thread.start()
        return self

    def shutdown(self) -> None:
        """Stops serving (from another thread, or after Ctrl-C) and closes every connection."""
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=5)
        elif not self._done.is_set():
            self._done.wait(timeout=5 if self._workers else 0)
        self._close_all()

    def __enter__(self) -> "ViewerServer":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.shutdown()

    # --- the I/O thread ---------------------------------------------------------------------------

    def serve_forever(self) -> None:
        """Accepts connections and reads request headers until :meth:`shutdown` (or Ctrl-C)."""
        self.renders = RenderQueue(self.session, max_waiting=self.limits.renders_waiting)
        self._workers = [threading.Thread(target=self._work, name=f"voxray-viewer-worker-{n}", daemon=True)
                         for n in range(self.limits.workers)]
        for t in self._workers:
            t.start()
        sel = selectors.DefaultSelector()
        sel.register(self._listener, selectors.EVENT_READ, None)
        sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        self._sel = sel
        next_sweep = 0.0
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(timeout=0.25):
                    if key.data is None:
                        self._accept()
                    elif key.data == "wake":
                        try:
                            while self._wake_r.recv(4096):
                                pass
                        except (BlockingIOError, InterruptedError):
                            pass
                    else:
                        self._guarded(self._readable, key.data)
                while True:
                    try:
                        conn = self._returned.get_nowait()
                    except queue.Empty:
                        break
                    self._guarded(self._watch, conn)
                now = time.monotonic()
                if now >= next_sweep:
                    self._sweep(now)
                    next_sweep = now + 0.1
        finally:
            self._done.set()
            self._close_all()
            sel.close()

    def _guarded(self, step: Any, conn: _Conn) -> None:
        """One connection's step on the I/O thread: an unexpected failure drops that connection
        (one log line), never the thread that serves them all."""
        try:
            step(conn)
        except Exception as exc:
            log_error("connection", exc)
            self._drop(conn, None)

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"x")
        except OSError:  # full (the loop is already awake) or closed
            pass

    def _accept(self) -> None:
        while True:
            try:
                sock, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:  # out of file descriptors, ...
                log_error("accept", exc)
                return
            sock.setblocking(False)
            with self._lock:
                busy = self._busy
            if len(self._conns) + busy >= self.limits.max_connections and not self._evict():
                self.stats["refused_connections"] += 1
                self._reply_and_close(sock, HTTPStatus.SERVICE_UNAVAILABLE,
                                      f"the viewer has {self.limits.max_connections} connections open; try again shortly")
                continue
            conn = _Conn(sock, addr, time.monotonic() + self.limits.header_timeout)
            self._conns[sock.fileno()] = conn
            self._sel.register(sock, selectors.EVENT_READ, conn)

    def _evict(self) -> bool:
        """Closes the longest-idle connection that has no request under way, if there is one."""
        idle = [c for c in self._conns.values() if c.idle and not c.closing]
        if not idle:
            return False
        self._drop(min(idle, key=lambda c: c.since), "evicted")
        return True

    def _watch(self, conn: _Conn) -> None:
        """Takes back a keep-alive connection from a worker."""
        if self._stop.is_set():
            _close(conn.sock)
            return
        try:
            conn.sock.setblocking(False)
            self._sel.register(conn.sock, selectors.EVENT_READ, conn)
        except (OSError, ValueError):
            _close(conn.sock)
            return
        self._conns[conn.sock.fileno()] = conn
        conn.since = time.monotonic()
        conn.idle = conn.kept = not conn.buf
        conn.deadline = conn.since + (self.limits.idle_timeout if conn.idle else self.limits.header_timeout)
        if conn.buf:  # a pipelined request
            self._parse(conn)

    def _readable(self, conn: _Conn) -> None:
        try:
            data = conn.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(conn, None)
            return
        if conn.closing:
            return
        if conn.idle and conn.kept:  # the next request's first byte: its headers are due in header_timeout
            conn.deadline = time.monotonic() + self.limits.header_timeout
        conn.idle = conn.kept = False  # (a new connection's first request is due header_timeout after accept)
        conn.buf += data
        self._parse(conn)

    def _parse(self, conn: _Conn) -> None:
        """Hands a request whose headers are complete (and authorised) to the workers."""
        while conn.buf[:2] == b"\r\n" or conn.buf[:1] == b"\n":  # blank lines between requests (RFC 9112 2.2)
            del conn.buf[:2 if conn.buf[:1] == b"\r" else 1]
        if not conn.buf:
            return
        end = _header_end(conn.buf)
        if end < 0 or end > self.limits.max_header_bytes:
            if len(conn.buf) > self.limits.max_header_bytes:
                self._refuse(conn, HTTPStatus.REQUEST_HEADER_FIELDS_TOO_LARGE,
                             f"request headers are at most {self.limits.max_header_bytes} bytes")
            return
        head = bytes(conn.buf[:end])
        first, _, rest = head.partition(b"\n")
        words = first.decode("latin-1").split()
        if len(words) != 3 or not words[2].startswith("HTTP/"):
            self._refuse(conn, HTTPStatus.BAD_REQUEST, f"bad request line {first[:100].decode('latin-1').strip()!r}")
            return
        try:
            headers = http.client.parse_headers(io.BytesIO(rest))
        except (http.client.HTTPException, ValueError) as exc:
            self._refuse(conn, HTTPStatus.REQUEST_HEADER_FIELDS_TOO_LARGE, f"bad request headers ({_one_line(exc)})")
            return
        refusal = self.refusal(words[1], headers)
        if refusal is not None:
            self.stats["refused_unauthorised"] += 1
            self._refuse(conn, HTTPStatus.FORBIDDEN, refusal)
            return
        self._unwatch(conn)
        with self._lock:
            self._busy += 1
        try:
            self._ready.put_nowait(conn)
        except queue.Full:
            with self._lock:
                self._busy -= 1
            self.stats["refused_queue_full"] += 1
            self._reply_and_close(conn.sock, HTTPStatus.SERVICE_UNAVAILABLE,
                                  f"the viewer has {self.limits.queue} requests waiting; try again shortly")

    def refusal(self, target: str, headers: Any) -> Optional[str]:
        """Why a request with this target and these headers may not be served, or None (it may)."""
        if self.token is None:
            # Loopback without a token: refuse Host names other than the loopback address itself,
            # so a web page cannot reach the viewer through DNS rebinding.
            host = (headers.get("Host") or "").strip().lower()
            name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
            if name in ("127.0.0.1", "localhost", "[::1]") or (name.startswith("127.") and is_loopback(name)):
                return None
            return "this viewer answers only requests addressed to 127.0.0.1 or localhost"
        given = list(parse_qs(urlsplit(target).query).get("token", []))
        if headers.get("X-Voxray-Token"):
            given.append(headers["X-Voxray-Token"])
        for part in (headers.get("Cookie") or "").split(";"):
            k, _, val = part.strip().partition("=")
            if k == self.cookie_name:
                given.append(val)
        expected = self.token.encode("utf-8")
        if any(hmac.compare_digest(g.encode("utf-8", "replace"), expected) for g in given):
            return None
        return "missing or wrong access token (use the URL voxray view printed)"

    def _refuse(self, conn: _Conn, status: int, message: str) -> None:
        """Answers an error and closes: the reply is sent at once, what the peer still sends is
        read and discarded for a moment (so the peer reads the reply rather than a reset)."""
        try:
            conn.sock.send(_response(status, message))
            conn.sock.shutdown(socket.SHUT_WR)
        except OSError:
            self._drop(conn, None)
            return
        conn.closing = True
        conn.buf.clear()
        conn.deadline = time.monotonic() + 1.0

    def _reply_and_close(self, sock: socket.socket, status: int, message: str) -> None:
        try:
            sock.setblocking(False)
            sock.send(_response(status, message))
        except OSError:
            pass
        _close(sock)

    def _unwatch(self, conn: _Conn) -> None:
        self._conns.pop(conn.sock.fileno(), None)
        try:
            self._sel.unregister(conn.sock)
        except (KeyError, ValueError):
            pass

    def _drop(self, conn: _Conn, reason: Optional[str]) -> None:
        if reason is not None:
            self.stats[reason] += 1
        self._unwatch(conn)
        _close(conn.sock)

    def _sweep(self, now: float) -> None:
        for conn in [c for c in self._conns.values() if c.deadline <= now]:
            if conn.closing or conn.kept:  # refused and lingered, or idle too long between requests
                self._drop(conn, None)
            else:  # a request (or a new connection's first one) whose headers did not arrive in time
                self._unwatch(conn)
                self.stats["dropped_slow_headers"] += 1
                self._reply_and_close(conn.sock, HTTPStatus.REQUEST_TIMEOUT,
                                      f"the request's headers did not arrive within {self.limits.header_timeout:g} s")

    def _close_all(self) -> None:
        if self._closed:
            return
        self._closed = True
        for conn in list(self._conns.values()):
            self._drop(conn, None)
        while True:
            try:
                queued = self._ready.get_nowait()
            except queue.Empty:
                break
            if queued is not None:
                _close(queued.sock)
        if self._workers:
            for _ in self._workers:
                try:
                    self._ready.put_nowait(None)
                except queue.Full:
                    break
        if self.renders is not None:
            self.renders.stop()
        for s in (self._listener, self._wake_r, self._wake_w):
            _close(s)

    # --- the workers -------------------------------------------------------------------------------

    def _work(self) -> None:
        while True:
            try:
                conn = self._ready.get(timeout=0.5)
            except queue.Empty:
                if self._stop.is_set():
                    return
                continue
            if conn is None or self._stop.is_set():
                if conn is not None:
                    _close(conn.sock)
                return
            keep = False
            try:
                conn.sock.settimeout(self.limits.socket_timeout)
                handler = self._handler(conn, conn.addr, self)
                keep = not handler.close_connection
            except BaseException as exc:  # a worker must outlive any request
                if _is_exit(exc):
                    raise
                if not isinstance(exc, OSError):  # a peer that went away is no news
                    log_error("connection", exc)
            finally:
                with self._lock:
                    self._busy -= 1
            if keep and not self._stop.is_set():
                self._returned.put(conn)
                self._wake()
            else:
                _close(conn.sock)

    def await_render(self, job: RenderJob, sock: socket.socket) -> bool:
        """Waits for a frame; False (and the frame cancelled) when the client closes its connection
        first."""
        while not job.done.wait(0.1):
            if _peer_closed(sock):
                job.cancel.cancel()
                return False
        return True


def _peer_closed(sock: socket.socket) -> bool:
    """True when the peer has closed (or reset) its side; what it may have sent stays unread."""
    timeout = sock.gettimeout()
    try:
        sock.setblocking(False)
        return sock.recv(1, socket.MSG_PEEK) == b""
    except (BlockingIOError, InterruptedError):
        return False
    except OSError:
        return True
    finally:
        try:
            sock.settimeout(timeout)
        except OSError:
            pass


def _close(sock: socket.socket) -> None:
    try:
        sock.close()
    except OSError:
        pass


class _Handler(BaseHTTPRequestHandler):
    """One request, on a worker thread; the I/O thread has read its headers and checked its token."""

    viewer: ViewerServer
    server_version = "voxray-viewer"
    sys_version = ""
    protocol_version = "HTTP/1.1"

    def setup(self) -> None:
        conn: _Conn = self.request
        self.connection = conn.sock
        self.rfile = _Reader(conn, self.viewer.limits)  # type: ignore[assignment]
        self.wfile = _Writer(conn.sock)  # type: ignore[assignment]
        self._replied = False

    def handle(self) -> None:
        # One request per hand-over: the connection goes back to the I/O thread between requests,
        # so an idle keep-alive connection holds no worker.
        self.close_connection = True
        self.handle_one_request()

    def finish(self) -> None:
        pass  # the socket is the server's to keep or close

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        if self.viewer.verbose:
            sys.stderr.write("voxray view: " + (format % args) + "\n")

    def send_error(self, code: int, message: Optional[str] = None, explain: Optional[str] = None) -> None:
        """http.server's own errors (bad request line, unknown method, ...) as JSON too."""
        self.close_connection = True
        try:
            phrase = HTTPStatus(code).phrase
        except ValueError:
            phrase = "error"
        self._error(code, message or phrase, {"Connection": "close"})

    def send_response(self, code: int, message: Optional[str] = None) -> None:
        self._replied = True
        super().send_response(code, message)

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
            except (BrokenPipeError, ConnectionResetError, TimeoutError):  # the page dropped a stale frame
                self.close_connection = True

    def _json(self, status: int, obj: Any, headers: Optional[Dict[str, str]] = None) -> None:
        self._send(status, json.dumps(obj).encode("utf-8"), "application/json", headers)

    def _error(self, status: int, message: str, headers: Optional[Dict[str, str]] = None,
               extra: Optional[Dict[str, Any]] = None) -> None:
        self._json(status, {"error": message, **(extra or {})}, headers)

    def _guard(self, serve: Any) -> None:
        """Runs a route; any exception becomes a JSON error reply (and one log line when it is not a
        clear error), never a dropped connection."""
        try:
            serve()
        except BaseException as exc:  # the last line of defence
            if _is_exit(exc):
                raise
            if isinstance(exc, (BrokenPipeError, ConnectionResetError)):
                self.close_connection = True
                return
            status, message = error_reply(exc)
            if not isinstance(exc, VoxrayError):
                log_error(f"{self.command} {urlsplit(self.path).path[:100]}", exc)
            if self._replied:  # too late for a status: end the connection so the client sees it
                self.close_connection = True
                return
            extra = {"cost": exc.cost, "budget": exc.budget} if isinstance(exc, OverBudget) else None
            self._error(status, message, extra=extra)

    # --- GET ------------------------------------------------------------------------------------

    def do_HEAD(self) -> None:  # noqa: N802 - http.server's naming
        self._guard(self._get)

    def do_GET(self) -> None:  # noqa: N802
        self._guard(self._get)

    def do_POST(self) -> None:  # noqa: N802
        self._guard(self._post)

    def _get(self) -> None:
        path = urlsplit(self.path).path
        if path in ("/", "/index.html"):
            headers = {"Content-Security-Policy": "default-src 'self'; img-src 'self' blob: data:; "
                                                  "style-src 'self' 'unsafe-inline'; frame-ancestors 'none'"}
            if self.viewer.token is not None:
                headers["Set-Cookie"] = f"{self.viewer.cookie_name}={self.viewer.token}; Path=/; HttpOnly; SameSite=Strict"
            self._static("index.html", headers)
        elif path.startswith("/static/"):
            self._static(path[len("/static/"):])
        elif path == "/api/session":
            s = self.viewer.session
            self._json(HTTPStatus.OK, {"scene": s.initial, "info": s.info(), "source": s.source})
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

    def _post(self) -> None:
        path = urlsplit(self.path).path
        limit = self.viewer.limits.max_body
        try:
            length = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            length = -1
        if length < 0 or length > limit:
            self.close_connection = True  # the body is not read
            self._error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"request bodies are at most {limit} bytes",
                        {"Connection": "close"})
            return
        try:
            body = self.rfile.read(length) if length else b""
        except TimeoutError as exc:
            self.close_connection = True
            self._error(HTTPStatus.REQUEST_TIMEOUT, str(exc), {"Connection": "close"})
            return
        if len(body) < length:  # the peer closed mid-body: nobody to answer
            self.close_connection = True
            return
        ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip().lower()
        if ctype != "application/json":
            self._error(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "POST bodies must be application/json")
            return
        req = parse_json(body)
        if not isinstance(req, dict):
            raise ViewerError(f"the body is not a JSON object (got {type(req).__name__})")
        check_strings(req, "body")
        if path == "/api/render":
            self._render(req)
        elif path == "/api/scene":
            text = req.get("text")
            if isinstance(text, str) and str(req.get("format") or "json").lower() == "json":
                source = str(req.get("source") or "scene")
                depth = json_depth(text)
                if depth > MAX_JSON_DEPTH:
                    raise ViewerError(f"{source}: the scene nests {depth} levels deep; the viewer accepts at most "
                                      f"{MAX_JSON_DEPTH}")
                try:
                    spec = json.loads(text)
                except ValueError:
                    pass  # the session says where the JSON breaks
                else:
                    check_strings(spec, source)
            self._json(HTTPStatus.OK, self.viewer.session.load(req))
        else:
            self._error(HTTPStatus.NOT_FOUND, "not found")

    def _render(self, req: Dict[str, Any]) -> None:
        quality = req.get("quality", "full")
        client = req.get("client")
        if client is not None and not (isinstance(client, str) and len(client) <= 200):
            raise ViewerError(f"client: {str(client)[:60]!r} is not a client id (a string of at most 200 characters)")
        seq = _frame_number(req.get("seq"))
        scene: Any = req.get("scene")
        session = self.viewer.session
        check_budget(session.build(scene), quality, self.viewer.limits.render_budget)
        # One client: the page's id if it sent one, else this connection; always within its address.
        key = (self.client_address[0], client if client is not None else self.client_address[1])
        job = RenderJob(scene, quality=quality, client=client, seq=seq, key=key)
        renders = self.viewer.renders
        assert renders is not None  # serve_forever made it before any worker ran
        renders.submit(job)
        if not self.viewer.await_render(job, self.connection):
            self.close_connection = True  # the client has gone
            return
        if job.error is not None:
            raise job.error
        data, mime, meta = job.result  # type: ignore[misc]
        self._send(HTTPStatus.OK, data, mime, {"X-Voxray-Meta": json.dumps(meta)})


def serve(session: ViewerSession, *, host: str = "127.0.0.1", port: int = 0, open_browser: bool = True,
          verbose: bool = False, limits: Optional[Limits] = None) -> None:
    """Serves ``session`` until Ctrl-C, printing the URL (with its token) first."""
    server = ViewerServer(session, host=host, port=port, verbose=verbose, limits=limits)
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
        server.shutdown()
