"""The viewer's server under abuse (issue 23): slow and unfinished connections, floods, dear
renders, bad bodies and failing scenes, on a real server on 127.0.0.1 with real sockets.

Every test talks to 127.0.0.1 only. The soak test's duration is ``VOXRAY_SOAK_SECONDS``
(default 12 s; bench/RESULTS.md records a 60 s run).
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import voxray
from test_viewer import _cli_viewer, _files, _png, _post, _request
from voxray.viewer import ViewerServer, ViewerSession
from voxray.viewer.server import Limits, RenderJob, RenderQueue, check_budget, json_depth, render_cost
from voxray.viewer.session import Superseded


def _connect(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.settimeout(10)
    return s


def _read_reply(s: socket.socket, timeout: float = 10.0) -> bytes:
    """Everything the server sends until it closes the connection (or ``timeout``)."""
    s.settimeout(timeout)
    out = b""
    try:
        while True:
            chunk = s.recv(65536)
            if not chunk:
                return out
            out += chunk
    except (socket.timeout, ConnectionResetError):
        return out


def _status_of(raw: bytes) -> int:
    return int(raw.split(b" ", 2)[1]) if raw.startswith(b"HTTP/1.1 ") else -1


def _json_body(raw: bytes):
    return json.loads(raw.split(b"\r\n\r\n", 1)[1])


def _rss_mb() -> float:
    with open("/proc/self/statm", encoding="ascii") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


@pytest.fixture(scope="module")
def mr_session(shared_data):
    _, _, mr = _files(shared_data)
    return ViewerSession.from_files([mr], size=(48, 48))


# --- connections that cannot hold the server -------------------------------------------------------


def test_slow_connections_are_dropped_and_others_served(mr_session):
    """40 peers that send half a header (some trickling a byte at a time, some nothing at all) hold
    no worker: a client with a whole request is answered at once, and every slow peer gets 408 and
    is disconnected within the header deadline."""
    limits = Limits(header_timeout=2.0, workers=2)
    with ViewerServer(mr_session, limits=limits) as server:
        port = server.port
        t0 = time.monotonic()
        half = [_connect(port) for _ in range(30)]
        for s in half:
            s.sendall(b"GET /api/session HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        silent = [_connect(port) for _ in range(5)]
        trickle = [_connect(port) for _ in range(5)]
        stop = threading.Event()

        def drip():
            while not stop.is_set():
                for s in trickle:
                    try:
                        s.send(b"G")
                    except OSError:
                        pass
                time.sleep(0.2)

        dripper = threading.Thread(target=drip, daemon=True)
        dripper.start()
        try:
            for _ in range(3):  # the other client, meanwhile
                t = time.monotonic()
                status, body, _ = _request(port, "GET", "/api/session")
                assert status == 200 and json.loads(body)["scene"]["size"] == [48, 48]
                assert time.monotonic() - t < 1.5  # well before a slow peer's deadline
            replies = [_read_reply(s, timeout=5.0) for s in half + silent + trickle]
            waited = time.monotonic() - t0
        finally:
            stop.set()
            dripper.join()
            for s in half + silent + trickle:
                s.close()
        assert all(_status_of(r) == 408 for r in replies), [r[:60] for r in replies if _status_of(r) != 408]
        assert "did not arrive within 2 s" in _json_body(replies[0])["error"]
        assert waited < 2.0 + 1.5, f"slow peers were dropped only after {waited:.2f} s"
        assert server.stats["dropped_slow_headers"] == 40
        assert _request(port, "GET", "/api/session")[0] == 200


def test_the_token_is_checked_when_the_headers_end(mr_session):
    """Without the token a request is refused as soon as its headers are complete: its body is never
    waited for and it never reaches a worker (here the only worker is busy all along)."""
    limits = Limits(workers=1, body_timeout=3.0)
    with ViewerServer(mr_session, host="0.0.0.0", limits=limits) as server:
        port, token = server.port, server.token
        busy = _connect(port)  # holds the worker: a body that never comes
        busy.sendall(f"POST /api/render HTTP/1.1\r\nHost: x\r\nX-Voxray-Token: {token}\r\n"
                     "Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{".encode())
        try:
            time.sleep(0.2)
            s = _connect(port)
            try:
                t = time.monotonic()
                s.sendall(b"POST /api/render HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                          b"Content-Length: 1000000\r\n\r\n")
                reply = _read_reply(s, timeout=2.0)
                assert _status_of(reply) == 403 and time.monotonic() - t < 2.0  # before the body deadline
                assert "access token" in _json_body(reply)["error"]
            finally:
                s.close()
            assert server.stats["refused_unauthorised"] == 1
            reply = _read_reply(busy, timeout=5.0)  # the slow body: 408 after body_timeout
            assert _status_of(reply) == 408 and "request body took more than 3 s" in _json_body(reply)["error"]
        finally:
            busy.close()
        status, _, _ = _request(port, "GET", "/api/session", headers={"X-Voxray-Token": token})
        assert status == 200


def test_a_bounded_pool_refuses_past_its_queue(mr_session):
    """One worker, a queue of one: while the worker is held, one request waits and the next is
    refused with 503 at once; afterwards the server answers again."""
    limits = Limits(workers=1, queue=1, body_timeout=2.0)
    with ViewerServer(mr_session, limits=limits) as server:
        port = server.port
        held = _connect(port)
        held.sendall(b"POST /api/scene HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 50\r\n\r\n{")
        time.sleep(0.3)
        waiting, refused = _connect(port), _connect(port)
        try:
            waiting.sendall(b"GET /api/session HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
            time.sleep(0.3)
            t = time.monotonic()
            refused.sendall(b"GET /api/session HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            reply = _read_reply(refused, timeout=3.0)
            assert _status_of(reply) == 503 and time.monotonic() - t < 1.5  # before the body deadline
            assert "1 requests waiting" in _json_body(reply)["error"]
            assert _status_of(_read_reply(held, timeout=5.0)) == 408
            reply = _read_reply(waiting, timeout=5.0)
            assert _status_of(reply) == 200 and b'"scene"' in reply
        finally:
            for s in (held, waiting, refused):
                s.close()
        assert server.stats["refused_queue_full"] == 1


def test_connection_limit_evicts_idle_then_refuses(mr_session):
    limits = Limits(max_connections=4, header_timeout=3.0)
    with ViewerServer(mr_session, limits=limits) as server:
        port = server.port
        idle = [_connect(port) for _ in range(4)]
        time.sleep(0.2)
        try:
            # A fifth client: the longest-idle connection makes room for it.
            assert _request(port, "GET", "/api/session")[0] == 200
            assert server.stats["evicted"] >= 1
            assert _read_reply(idle[0], timeout=2.0) == b""  # closed without a word: it asked nothing
            for s in idle:
                s.close()
            time.sleep(0.3)  # the server sees them close
            # Four requests under way (half a header each): no room, 503 at once.
            busy = [_connect(port) for _ in range(4)]
            for s in busy:
                s.sendall(b"GET / HTTP/1.1\r\n")
            time.sleep(0.3)
            s = _connect(port)
            reply = _read_reply(s, timeout=2.0)
            s.close()
            assert _status_of(reply) == 503 and "4 connections open" in _json_body(reply)["error"]
            for b in busy:
                b.close()
        finally:
            for s in idle:
                s.close()


def test_header_and_body_size_limits(mr_session):
    with ViewerServer(mr_session, limits=Limits(max_header_bytes=4096, max_body=1000)) as server:
        port = server.port
        s = _connect(port)
        s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 5000)
        reply = _read_reply(s, timeout=3.0)
        s.close()
        assert _status_of(reply) == 431 and "at most 4096 bytes" in _json_body(reply)["error"]
        status, body, _ = _request(port, "POST", "/api/scene", b"{" * 1001, {"Content-Type": "application/json"})
        assert status == 413 and json.loads(body)["error"] == "request bodies are at most 1000 bytes"
        # Keep-alive still works: two requests on one connection, the second pipelined.
        s = _connect(port)
        s.sendall(b"GET /favicon.ico HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
                  b"GET /api/nothing HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        reply = _read_reply(s, timeout=5.0)
        s.close()
        assert reply.startswith(b"HTTP/1.1 204") and b"HTTP/1.1 404" in reply and b'{"error": "not found"}' in reply


# --- renders that cannot hold the server -----------------------------------------------------------


def test_render_cost_is_pixels_times_samples_along_the_diagonal(mr_session):
    scene = mr_session.build(mr_session.initial)
    b = np.asarray(scene.bounds, float)
    diagonal = math.sqrt(((b[1::2] - b[0::2]) ** 2).sum())  # the MRI: 188 x 244 x 164 mm, 4 mm voxels
    assert abs(diagonal - math.sqrt(188 ** 2 + 244 ** 2 + 164 ** 2)) < 1e-9
    cost, parts = render_cost(scene, "full")
    assert parts["step"] == 4.0 and parts["samples"] == math.ceil(diagonal / 4.0) == 88
    assert cost == 48 * 48 * 88
    scene.size = (640, 480)
    cost, parts = render_cost(scene, "fast")  # at most 160x160 pixels, twice the step
    assert parts["step"] == 8.0 and (parts["width"], parts["height"]) == (185, 139) and cost == 185 * 139 * 44


def test_a_frame_over_the_budget_is_refused_before_rendering(mr_session):
    """The denial of service of issue 23 (2048x2048 at sample distance 0.001: minutes of work) is a
    422 naming the budget, the cost and what to lower, answered at once."""
    with ViewerServer(mr_session) as server:
        scene = json.loads(json.dumps(mr_session.initial))
        scene["size"] = [2048, 2048]
        scene["sample_distance"] = 0.001
        t = time.monotonic()
        status, body, _ = _post(server.port, "/api/render", {"scene": scene, "quality": "full"})
        assert time.monotonic() - t < 2.0
        err = json.loads(body)
        assert status == 422 and err["budget"] == 4e9 and err["cost"] == 2048 * 2048 * 348965
        assert "costs 1.46e+12 samples (2048x2048 pixels x 348965 samples along the longest ray" in err["error"]
        assert "at most 4e+09 per frame: lower size or raise sample_distance" in err["error"]
        assert server.renders.rendered == 0
        scene["sample_distance"] = 2.0
        scene["size"] = [64, 64]
        status, body, _ = _post(server.port, "/api/render", {"scene": scene})
        assert status == 200 and _png(body).shape == (64, 64, 4)


class _GatedSession(ViewerSession):
    """The real session, whose renders wait for a gate and are recorded (client, seq)."""

    gate: threading.Event
    log: list

    def render(self, spec, *, quality="full", client=None, seq=None, cancel=None):
        self.log.append((client, seq))
        self.gate.wait(30)
        return super().render(spec, quality=quality, client=client, seq=seq, cancel=cancel)


def _gated(shared_data) -> _GatedSession:
    _, _, mr = _files(shared_data)
    s = _GatedSession.from_files([mr], size=(32, 32))
    s.gate, s.log = threading.Event(), []
    return s


def test_render_queue_is_round_robin_and_latest_wins(shared_data):
    session = _gated(shared_data)
    q = RenderQueue(session, max_waiting=2)
    try:
        spec = session.initial
        jobs = {}

        def submit(name, client, seq):
            jobs[name] = RenderJob(spec, quality="full", client=client, seq=seq, key=client)
            q.submit(jobs[name])

        submit("a1", "a", 1)
        deadline = time.monotonic() + 5
        while not session.log and time.monotonic() < deadline:  # a1 is rendering (held at the gate)
            time.sleep(0.01)
        submit("a2", "a", 2)
        submit("a3", "a", 3)  # replaces a2
        submit("b1", "b", 1)
        submit("a4", "a", 4)  # replaces a3, in a's place before b
        with pytest.raises(voxray.viewer.session.ViewerError, match="2 clients' frames waiting"):
            submit("c1", "c", 1)
        assert jobs["c1"].done.is_set() is False
        for name in ("a2", "a3"):
            assert jobs[name].done.wait(1) and isinstance(jobs[name].error, Superseded)
        session.gate.set()
        for name in ("a1", "a4", "b1"):
            assert jobs[name].done.wait(30) and jobs[name].error is None, (name, jobs[name].error)
        assert session.log == [("a", 1), ("a", 4), ("b", 1)]
        # A frame whose client has gone before it started is dropped, not rendered.
        session.gate.clear()
        submit("a5", "a", 5)
        while len(session.log) < 4:
            time.sleep(0.01)
        submit("b2", "b", 2)
        jobs["b2"].cancel.cancel()
        submit("c2", "c", 2)
        session.gate.set()
        assert jobs["c2"].done.wait(30) and jobs["b2"].done.wait(1)
        assert "closed its connection" in str(jobs["b2"].error)
        assert session.log[-2:] == [("a", 5), ("c", 2)]
    finally:
        session.gate.set()
        q.stop()


def test_a_client_that_leaves_loses_its_queued_frame(shared_data):
    """Over HTTP: a client whose frame waits behind another and then closes its connection is never
    rendered for; the next client is."""
    session = _gated(shared_data)
    with ViewerServer(session) as server:
        port = server.port
        results = {}

        def post(name, client):
            obj = {"scene": session.initial, "client": client, "seq": 1}
            results[name] = _post(port, "/api/render", obj)

        first = threading.Thread(target=post, args=("a", "a"))
        first.start()
        while not session.log:
            time.sleep(0.01)
        leaver = _connect(port)
        body = json.dumps({"scene": session.initial, "client": "b", "seq": 1}).encode()
        leaver.sendall(b"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                       b"Content-Length: %d\r\n\r\n%s" % (len(body), body))
        time.sleep(0.3)
        leaver.close()
        time.sleep(0.3)  # the worker sees the close (it polls every 0.1 s)
        third = threading.Thread(target=post, args=("c", "c"))
        third.start()
        time.sleep(0.2)
        session.gate.set()
        first.join(30)
        third.join(30)
        assert results["a"][0] == 200 and results["c"][0] == 200
        assert session.log == [("a", 1), ("c", 1)]


class _TimedSession(ViewerSession):
    """The real session, recording when each render starts and how it ends."""

    started: threading.Event
    outcome: list

    def render(self, spec, *, quality="full", client=None, seq=None, cancel=None):
        self.started.set()
        t0 = time.monotonic()
        try:
            result = super().render(spec, quality=quality, client=client, seq=seq, cancel=cancel)
        except BaseException as exc:
            self.outcome.append((type(exc).__name__, t0, time.monotonic()))
            raise
        self.outcome.append(("done", t0, time.monotonic()))
        return result


def test_a_client_that_leaves_mid_frame_stops_its_render(shared_data):
    """The frame a client no longer waits for stops at its next tile (issue 23: the viewer passes
    its job's cancel token to the core), and the next client is served at once."""
    _, _, mr = _files(shared_data)
    session = _TimedSession.from_files([mr], size=(32, 32))
    session.started, session.outcome = threading.Event(), []
    slow = json.loads(json.dumps(session.initial))
    # Several seconds of work on this machine (within the viewer's render budget), so that a
    # render that ignored the cancellation would be seen to run on.
    slow["size"], slow["sample_distance"] = [512, 512], 0.05
    assert check_budget(session.build(slow), "full", Limits().render_budget) > 0  # not refused as too costly
    t = time.monotonic()
    session.render(dict(slow, size=[128, 128]))
    sixteenth = time.monotonic() - t  # a sixteenth of the slow frame's pixels
    session.outcome.clear()
    session.started.clear()
    with ViewerServer(session) as server:
        leaver = _connect(server.port)
        body = json.dumps({"scene": slow, "client": "b", "seq": 1}).encode()
        leaver.sendall(b"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                       b"Content-Length: %d\r\n\r\n%s" % (len(body), body))
        assert session.started.wait(10)
        time.sleep(0.1)
        leaver.close()
        closed = time.monotonic()
        deadline = closed + 30
        while not session.outcome and time.monotonic() < deadline:
            time.sleep(0.01)
        assert session.outcome and session.outcome[0][0] == "RenderCancelled", session.outcome
        # The worker polls its socket every 0.1 s; then one tile per thread is still finished.
        stopped_after = session.outcome[0][2] - closed
        assert stopped_after < 0.5 + sixteenth, (stopped_after, sixteenth)
        status, body, _ = _post(server.port, "/api/render", {"scene": dict(slow, size=[16, 16]), "client": "c",
                                                             "seq": 1})
        assert status == 200 and _png(body).shape == (16, 16, 4)


# --- always a JSON error reply ---------------------------------------------------------------------


def _raw_post(port: int, body: bytes):
    return _request(port, "POST", "/api/render", body, {"Content-Type": "application/json"})


def test_bad_bodies_get_json_errors(mr_session, capsys):
    with ViewerServer(mr_session) as server:
        port = server.port
        scene = json.loads(json.dumps(mr_session.initial))

        def check(reply, status, text):
            assert reply[0] == status, reply
            assert text in json.loads(reply[1])["error"], reply

        bad = json.loads(json.dumps(scene))
        bad["volumes"][0]["path"] = "/tmp/a\x00b"
        check(_post(port, "/api/render", {"scene": bad}), 400, "body.scene.volumes[0].path: '/tmp/a\\x00b' contains a NUL")
        check(_raw_post(port, b'{"scene": {"volumes": [{"path": "\\ud800"}]}}'), 400, "lone surrogate")
        check(_raw_post(port, b"[" * 100_000 + b"]" * 100_000), 400, "the body nests 100000 levels deep")
        check(_raw_post(port, b'{"a": ' + b"[" * 40 + b"]" * 40 + b"}"), 400,
              "nests 41 levels deep; the viewer accepts at most 32")
        deep = json.dumps({"volumes": []})[:-1] + ', "x": ' + "[" * 50_000 + "]" * 50_000 + "}"
        check(_post(port, "/api/scene", {"text": deep, "format": "json", "source": "deep.json"}), 400,
              "deep.json: the scene nests")
        for seq in (b"NaN", b"1e999", b"-Infinity", b"1.5", b'"7"', b"true", b"1e300"):
            check(_raw_post(port, b'{"scene": %s, "seq": %s}' % (json.dumps(scene).encode(), seq)), 400,
                  "seq: ")
        check(_raw_post(port, b"\xff\xfe{}"), 400, "the body is not UTF-8")
        check(_raw_post(port, b"[1, 2]"), 400, "not a JSON object (got list)")
        check(_post(port, "/api/render", {"scene": scene, "quality": "best"}), 400, "quality='best'")
        check(_post(port, "/api/render", {"scene": scene, "client": ["x"]}), 400, "client: ")
        huge = json.loads(json.dumps(scene))
        huge["size"] = [1e300, 1e300]
        reply = _post(port, "/api/render", {"scene": huge})
        assert 400 <= reply[0] < 500 and "error" in json.loads(reply[1]), reply
        assert _request(port, "PUT", "/api/render")[0] == 501
        s = _connect(port)
        s.sendall(b"GARBAGE\r\n\r\n")
        reply = _read_reply(s, timeout=3)
        s.close()
        assert _status_of(reply) == 400 and "bad request line 'GARBAGE'" in _json_body(reply)["error"]
        assert _request(port, "GET", "/static/%00")[0] == 404
    assert "Traceback" not in capsys.readouterr().err


def test_failing_scenes_get_json_errors_and_one_log_line(shared_data, capsys):
    """A huge label id (OverflowError deep in the reader), a transfer function that panics in the
    core (RuntimeError) and a handler that raises: each a JSON error, one line on stderr, and the
    server goes on (on the same connection)."""
    frog, colors, mr = _files(shared_data)
    session = ViewerSession.from_files([mr, frog], labels=[None, colors], size=(32, 32))
    with ViewerServer(session) as server:
        port = server.port
        scene = json.loads(json.dumps(session.initial))
        big = json.loads(json.dumps(scene))
        big["volumes"][1]["label_overrides"] = {"99999999999999999999": {"visible": False}}
        status, body, _ = _post(port, "/api/render", {"scene": big})
        assert 400 <= status < 500 and ("99999999999999999999" in body.decode() or "cannot take" in body.decode()), body
        panic = json.loads(json.dumps(scene))
        panic["volumes"][0]["opacity"] = [[-1e308, 0.0], [1e308, 1.0]]
        status, body, _ = _post(port, "/api/render", {"scene": panic})
        err = json.loads(body)["error"]
        assert status in (400, 500) and err, body  # 500 while the core panics; 400 once the reader refuses it

        def boom(*_a, **_k):
            raise TypeError("a bug in a handler")

        def panic_in_render(*_a, **_k):  # what a core panic raises, for when the one above is fixed
            raise RuntimeError("internal error in voxray (please report it): index out of bounds")

        session.render, render = panic_in_render, session.render
        try:
            status, body, _ = _post(port, "/api/render", {"scene": scene})
            assert status == 500 and "RuntimeError: internal error in voxray" in json.loads(body)["error"]
        finally:
            session.render = render
        session.info, info = boom, session.info
        try:
            conn = __import__("http.client").client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", "/api/session")
            res = conn.getresponse()
            assert res.status == 500 and json.loads(res.read()) == {"error": "internal error (TypeError: a bug in a handler)"}
            conn.request("GET", "/favicon.ico")  # the same connection still serves
            res = conn.getresponse()
            res.read()
            assert res.status == 204
            conn.close()
        finally:
            session.info = info
        status, body, _ = _post(port, "/api/render", {"scene": scene})
        assert status == 200 and _png(body).shape == (32, 32, 4)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("voxray view:")]
    assert "voxray view: GET /api/session: TypeError: a bug in a handler" in lines
    assert "voxray view: POST /api/render: RuntimeError: internal error in voxray (please report it): index out of " \
           "bounds" in lines


def test_widget_answers_every_request_and_survives_a_panicking_scene(shared_data):
    _, _, mr = _files(shared_data)
    v = voxray.Viewer(str(mr), size=(32, 32))
    replies = {}
    got = threading.Condition()

    def send(content, buffers=None):
        with got:
            replies[content["id"]] = (content, buffers)
            got.notify_all()

    def wait(rid):
        with got:
            assert got.wait_for(lambda: rid in replies, timeout=60), f"no reply to {rid}"
        return replies[rid][0]

    v.send = send
    scene = json.loads(json.dumps(v.scene))
    panic = json.loads(json.dumps(scene))
    panic["volumes"][0]["opacity"] = [[-1e308, 0.0], [1e308, 1.0]]
    v._on_msg(v, {"type": "render", "id": 1, "scene": panic, "quality": "full"}, [])
    msg = wait(1)
    assert msg["type"] == "error" and msg["status"] in (400, 500) and msg["error"]
    # The worker lives on; two requests before it takes either: the first is answered as superseded.
    with v._wake:
        v._on_msg(v, {"type": "render", "id": 2, "scene": scene, "quality": "full"}, [])
        v._on_msg(v, {"type": "render", "id": 3, "scene": scene, "quality": "fast"}, [])
        assert replies[2][0]["type"] == "error" and replies[2][0]["status"] == 409
    assert wait(3)["type"] == "frame" and replies[3][1][0]
    dear = json.loads(json.dumps(scene))
    dear["size"], dear["sample_distance"] = [2048, 2048], 0.001
    v._on_msg(v, {"type": "render", "id": 4, "scene": dear}, [])
    msg = wait(4)
    assert msg["status"] == 422 and "lower size or raise sample_distance" in msg["error"]
    nul = json.loads(json.dumps(scene))
    nul["volumes"][0]["path"] = "a\x00b"
    v._on_msg(v, {"type": "scene", "id": 5, "scene": nul}, [])
    assert wait(5)["status"] == 400 and "NUL" in replies[5][0]["error"]
    v._on_msg(v, {"type": "render", "id": 6, "scene": scene, "quality": "full"}, [])
    assert wait(6)["type"] == "frame"


# --- soak ------------------------------------------------------------------------------------------


def test_soak_eight_clients(shared_data):
    """8 clients render for VOXRAY_SOAK_SECONDS (fast and full frames, orbiting), with a ninth peer
    opening half-finished connections all along: every client is served, none starves, latency
    stays bounded and memory stays flat."""
    seconds = float(os.environ.get("VOXRAY_SOAK_SECONDS", "12"))
    frog, colors, _ = _files(shared_data)
    session = ViewerSession.from_files([frog], labels=[colors], size=(96, 80))
    limits = Limits(header_timeout=2.0)
    stats = {n: {"ok": 0, "superseded": 0, "other": [], "latency": []} for n in range(8)}
    with ViewerServer(session, limits=limits) as server:
        port = server.port
        _post(port, "/api/render", {"scene": session.initial})  # warm: volume read, caches filled
        rss0 = _rss_mb()
        stop_at = time.monotonic() + seconds

        def client(n):
            import http.client

            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
            seq = 0
            while time.monotonic() < stop_at:
                seq += 1
                scene = json.loads(json.dumps(session.initial))
                scene["camera"] = {"azimuth": (seq * 7 + n * 40) % 360, "elevation": 10}
                body = json.dumps({"scene": scene, "quality": "fast" if seq % 3 else "full", "seq": seq,
                                   "client": f"c{n}"})
                t = time.monotonic()
                conn.request("POST", "/api/render", body, {"Content-Type": "application/json"})
                res = conn.getresponse()
                data = res.read()
                stats[n]["latency"].append(time.monotonic() - t)
                if res.status == 200:
                    stats[n]["ok"] += 1
                elif res.status == 409:
                    stats[n]["superseded"] += 1
                else:
                    stats[n]["other"].append((res.status, data[:200]))
            conn.close()

        def abuser():
            while time.monotonic() < stop_at:
                socks = [_connect(port) for _ in range(10)]
                for s in socks:
                    s.sendall(b"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\n")
                time.sleep(0.5)
                for s in socks:
                    s.close()

        rss = []

        def sampler():  # RSS every tenth of the run, to tell a leak from warm-up
            while time.monotonic() < stop_at:
                rss.append(_rss_mb())
                time.sleep(seconds / 10)

        threads = [threading.Thread(target=client, args=(n,)) for n in range(8)] + \
            [threading.Thread(target=abuser), threading.Thread(target=sampler)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(seconds + 120)
        rss1 = _rss_mb()
        served = [stats[n]["ok"] for n in range(8)]
        worst = max(max(stats[n]["latency"]) for n in range(8))
        print(f"\nviewer soak {seconds:g} s: served per client {served} (total {sum(served)}), "
              f"max latency {worst * 1000:.0f} ms, RSS {rss0:.1f} -> {rss1:.1f} MB "
              f"(every tenth: {' '.join(f'{r:.1f}' for r in rss)})")
        assert all(not stats[n]["other"] for n in range(8)), [stats[n]["other"][:2] for n in range(8)]
        assert min(served) >= 3 and min(served) >= 0.5 * max(served), served  # no client starves
        assert worst < 10.0
        assert rss1 - rss0 < 40.0, (rss0, rss1)
        assert _request(port, "GET", "/api/session")[0] == 200


def test_json_depth_skips_strings():
    assert json_depth('{"a": "[[[[", "b": [{"c": "\\"]]"}]}') == 3
    assert json_depth("") == 0 and json_depth("[]") == 1 and json_depth("[[]][[[]]]") == 3


def test_cli_view_port_and_render_budget(shared_data):
    """`voxray view --port 99999` is a one-line error (it was a traceback); --render-budget sets the
    budget the server refuses dearer frames by."""
    _, _, mr = _files(shared_data)
    exe = Path(sys.executable).with_name("voxray")
    out = subprocess.run([str(exe), "view", str(mr), "--port", "99999", "--no-browser"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and out.stderr == "error: port 99999: give 0 (a free port) to 65535\n", out.stderr
    out = subprocess.run([str(exe), "view", str(mr), "--render-budget", "nan", "--no-browser"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and out.stderr == "error: --render-budget nan: give a positive number of samples\n"
    with _cli_viewer(str(mr), "--size", "32x32", "--render-budget", "50000") as (url, _):
        port = int(url.split(":")[2].split("/")[0])
        scene = json.loads(_request(port, "GET", "/api/session")[1])["scene"]
        status, body, _ = _post(port, "/api/render", {"scene": scene})  # 32 x 32 x 88 samples
        assert status == 422 and json.loads(body)["budget"] == 50000 and json.loads(body)["cost"] == 32 * 32 * 88
        scene["sample_distance"] = 8.0
        assert _post(port, "/api/render", {"scene": scene})[0] == 200  # 32 x 32 x 44 samples


def test_a_failure_on_the_io_thread_drops_one_connection(mr_session, capsys):
    """A bug met while reading one connection's headers closes that connection (one log line); the
    thread that serves every connection goes on."""
    with ViewerServer(mr_session) as server:
        port = server.port
        parse = server._parse

        def broken(conn):
            server._parse = parse
            raise KeyError("a bug in the header parser")

        server._parse = broken
        s = _connect(port)
        s.sendall(b"GET /api/session HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        assert _read_reply(s, timeout=5.0) == b""
        s.close()
        assert _request(port, "GET", "/api/session")[0] == 200
    err = capsys.readouterr().err
    assert "voxray view: connection: KeyError: 'a bug in the header parser'" in err and "Traceback" not in err
