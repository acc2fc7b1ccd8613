"""Lighting in the viewer: the lighting selector's scenes, and the path tracer's progressive
accumulation (each full frame of an unchanged scene adds a pass; any change restarts it).

The accumulated frame after ``n`` samples must be the same pixels as ``lighting="path"`` rendered
to ``spp=n`` in one go (the samples depend only on the pixel, the sample index and the seed), so
those comparisons are exact; convergence is checked against an independent 256-spp estimate.
"""

from __future__ import annotations

import base64
import http.client
import io
import json
import time

import numpy as np
import pytest
from PIL import Image as PILImage

import voxray
from voxray.viewer import Forbidden, ViewerServer, ViewerSession
from voxray.viewer import session as viewer_session

SUN = {"kind": "directional", "direction": [1.0, 1.0, -1.0], "intensity": 2.0}


def _png(data: bytes) -> np.ndarray:
    return np.asarray(PILImage.open(io.BytesIO(data)).convert("RGBA"))


def _ball() -> voxray.Volume:
    z, y, x = np.mgrid[-1:1:24j, -1:1:24j, -1:1:24j]
    return voxray.Volume(np.clip(1 - np.sqrt(x**2 + y**2 + z**2), 0, 1).astype(np.float32), name="ball")


def _path_scene(session: ViewerSession, spp: int, *, seed: int = 0) -> dict:
    spec = json.loads(json.dumps(session.initial))
    spec["lighting"] = {"mode": "path", "spp": spp, "seed": seed}
    spec["lights"] = [SUN]
    return spec


def _orbited(spec: dict, frac: float = 0.2) -> dict:
    """The scene with the camera moved sideways by ``frac`` of its distance (a camera move)."""
    out = json.loads(json.dumps(spec))
    cam = out["camera"]
    off = np.subtract(cam["position"], cam["focal_point"])
    side = np.cross(off, cam["view_up"])
    cam["position"] = (np.asarray(cam["focal_point"]) + off + frac * np.linalg.norm(off) * side / np.linalg.norm(side)).tolist()
    return out


def test_path_frames_accumulate_to_the_render_of_the_same_spp():
    s = ViewerSession.from_volumes([_ball()], size=(32, 32))
    spec = _path_scene(s, 16)
    metas, frames = [], []
    for seq in range(6):
        data, mime, meta = s.render(spec, client="a", seq=seq)
        assert mime == "image/png" and meta["lighting"] == "path" and meta["spp"] == 16
        metas.append(meta)
        frames.append(_png(data))
    # Passes double the samples (32x32 is far below PATH_PASS_SAMPLES); at spp the frame stays.
    assert [m["samples"] for m in metas] == [1, 2, 4, 8, 16, 16]
    assert [m["restarted"] for m in metas] == [True] + [False] * 5
    assert np.array_equal(frames[4], frames[5])
    # Each refined frame is the CPU path tracer's image of that many samples per pixel.
    for n in (2, 16):
        want = np.asarray(s.build(_path_scene(s, n)).render())
        assert np.array_equal(frames[int(np.log2(n))], want), n
    # It converges: against an independent estimate (another seed) of 256 spp the RMSE falls
    # about as 1/sqrt(spp): 16 spp at most half the error of 1 spp (expected: about a quarter).
    ref = np.asarray(s.build(_path_scene(s, 256, seed=7)).render())[..., :3].astype(float)
    err = [float(np.sqrt(np.mean((f[..., :3].astype(float) - ref) ** 2))) for f in frames[:5]]
    assert err[0] > 3.0 and err[4] < 0.5 * err[0], err
    assert all(a > b for a, b in zip(err, err[1:])), err


def test_a_camera_move_restarts_the_accumulation_and_fast_frames_leave_it_alone():
    s = ViewerSession.from_volumes([_ball()], size=(40, 32))
    spec = _path_scene(s, 64)
    samples = [s.render(spec, client="a")[2]["samples"] for _ in range(3)]
    assert samples == [1, 2, 4]
    # A fast frame while the pointer moves: one sample at the fast size, not accumulated.
    data, mime, fast = s.render(_orbited(spec), quality="fast", client="a")
    assert fast["samples"] == 1 and fast["quality"] == "fast" and mime == "image/jpeg"
    meta = s.render(spec, client="a")[2]
    assert meta["samples"] == 8 and not meta["restarted"]
    assert s.render(spec, client="b")[2]["restarted"]  # another client: its own accumulation
    moved = _orbited(spec)
    meta = s.render(moved, client="a")[2]
    assert meta["samples"] == 1 and meta["restarted"]
    # Any other change (here the transfer function) restarts too; the other client kept its own.
    edited = json.loads(json.dumps(moved))
    edited["volumes"][0]["opacity"] = [[0.0, 0.0], [1.0, 0.5]]
    assert s.render(edited, client="a")[2]["restarted"]
    meta = s.render(spec, client="b")[2]
    assert meta["samples"] == 2 and not meta["restarted"]
    # At most MAX_ACCUMULATIONS clients keep theirs: a third drops the least recently used ("a").
    s.render(spec, client="c")
    assert s.render(edited, client="a")[2]["restarted"]
    assert viewer_session.MAX_ACCUMULATIONS == 2


def test_large_frames_refine_in_passes_of_bounded_cost(monkeypatch):
    monkeypatch.setattr(viewer_session, "PATH_PASS_SAMPLES", 3 * 48 * 48)
    s = ViewerSession.from_volumes([_ball()], size=(48, 48))
    spec = _path_scene(s, 10)
    assert [s.render(spec)[2]["samples"] for _ in range(5)] == [1, 2, 4, 7, 10]


def test_server_streams_refined_frames_and_refuses_light_images_it_was_not_given():
    s = ViewerSession.from_volumes([_ball()], size=(24, 24))
    spec = _path_scene(s, 4)

    def post(obj):
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
        try:
            conn.request("POST", "/api/render", body=json.dumps(obj).encode(), headers={"Content-Type": "application/json"})
            res = conn.getresponse()
            return res.status, res.read(), dict(res.getheaders())
        finally:
            conn.close()

    with ViewerServer(s) as server:
        seen = []
        for seq in range(4):
            status, body, headers = post({"scene": spec, "quality": "full", "seq": seq, "client": "page"})
            assert status == 200 and headers["Content-Type"] == "image/png", body[:200]
            meta = json.loads(headers["X-Voxray-Meta"])
            seen.append((meta["samples"], meta["spp"]))
        assert seen == [(1, 4), (2, 4), (4, 4), (4, 4)]
        assert np.array_equal(_png(body), np.asarray(s.build(spec).render()))
        bad = json.loads(json.dumps(spec))
        bad["lights"] = [SUN, {"kind": "environment", "image": "/etc/passwd"}]
        status, body, _ = post({"scene": bad, "quality": "full", "client": "page"})
        assert status == 403 and b"lights[1].image" in body and b"root:" not in body
    with pytest.raises(Forbidden, match=r"lights\[0\]\.image"):
        s.build({**spec, "lights": {"kind": "environment", "image": "sky.hdr"}})


# --- the page in headless Chromium ----------------------------------------------------------------


def test_page_lighting_selector_and_progressive_path_tracing(browser):
    """Pick "shadows", then "path" with 8 spp: the page adds a key light, keeps asking while the view
    is still until the server has all 8 samples (shown in the status), and an orbit restarts it."""
    s = ViewerSession.from_volumes([_ball()], size=(48, 40))
    with ViewerServer(s) as server:
        page = browser.new_page(viewport={"width": 1100, "height": 800})
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(server.url)
        idle = "() => window.__voxray && window.__voxray.idle()"
        page.wait_for_function(idle, timeout=30_000)
        assert not page.is_visible(".vx-spp")
        page.select_option(".vx-lighting", "shadows")
        page.wait_for_function(idle, timeout=30_000)
        state = page.evaluate("() => JSON.parse(window.__voxray.sceneText())")
        assert state["lighting"] == "shadows" and state["lights"][0]["kind"] == "directional"
        page.select_option(".vx-lighting", "path")
        page.fill(".vx-spp", "8")
        page.dispatch_event(".vx-spp", "change")
        page.wait_for_function(idle, timeout=30_000)
        state = page.evaluate("() => JSON.parse(window.__voxray.sceneText())")
        assert state["lighting"] == {"mode": "path", "spp": 8}
        assert page.evaluate("() => window.__voxray.samples") == 8
        assert "path 8/8 spp" in page.inner_text(".vx-status")
        url = page.evaluate("() => document.querySelector('.vx-main .vx-frame').toDataURL('image/png')")
        shown = _png(base64.b64decode(url.split(",", 1)[1]))
        assert np.array_equal(shown, np.asarray(s.build(state).render()))
        restarts = page.evaluate("() => window.__voxray.restarts")
        box = page.locator(".vx-main .vx-overlay").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(cx, cy)
        page.mouse.down()
        page.mouse.move(cx + 30, cy, steps=4)
        page.mouse.up()
        t0 = time.perf_counter()
        page.wait_for_function(idle, timeout=30_000)
        assert page.evaluate("() => window.__voxray.restarts") == restarts + 1
        assert page.evaluate("() => window.__voxray.samples") == 8 and time.perf_counter() - t0 < 30
        assert not errors, errors
        page.close()
