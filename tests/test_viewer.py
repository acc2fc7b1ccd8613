"""The interactive viewer (``voxray view``, ``voxray.Viewer``): server, security, widget, and the page
end to end in real headless Chromium (Debian's ``chromium`` driven by Playwright).

Parity tolerance: the viewer's still frame and ``voxray render --scene`` of the scene file it saved
must be the same pixels (max |difference| <= 1 per channel, mean <= 0.01); they are the same engine
call on the same dict, so in practice the difference is 0.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import http.client
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image as PILImage

import voxray
from voxray.viewer import Forbidden, ViewerServer, ViewerSession
from voxray.viewer.session import Superseded

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "python" / "voxray" / "viewer" / "static"
SKELETON = (245, 222, 179)  # label 13 of the frog's colorfile.txt


def _png(data: bytes) -> np.ndarray:
    return np.asarray(PILImage.open(io.BytesIO(data)).convert("RGBA"))


def _files(shared_data: Path):
    frog = shared_data / "vtk-frogtissue-labels" / "frogtissue.mhd"
    colors = shared_data / "vtk-frogtissue-labels" / "colorfile.txt"
    mr = shared_data / "vtk-headmr" / "HeadMRVolume.mhd"
    return frog, colors, mr


def _request(port: int, method: str, path: str, body: bytes = b"", headers: dict = None):
    """A raw HTTP request (the path is sent exactly as given, no normalisation)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        conn.request(method, path, body=body, headers=headers or {})
        res = conn.getresponse()
        return res.status, res.read(), dict(res.getheaders())
    finally:
        conn.close()


def _post(port: int, path: str, obj, headers: dict = None):
    h = {"Content-Type": "application/json", **(headers or {})}
    return _request(port, "POST", path, json.dumps(obj).encode(), h)


# --- the built assets ---------------------------------------------------------------------------


def test_static_assets_are_built_from_the_current_sources():
    """The assets shipped in the package (and committed) are the build of frontend/ as it is now."""
    info = json.loads((STATIC / "build-info.json").read_text(encoding="utf-8"))
    for name in ("index.html", "viewer.js", "widget.js", "viewer.css"):
        assert (STATIC / name).stat().st_size > 100, name
    frontend = ROOT / "frontend"
    if not (frontend / "src").is_dir():
        pytest.skip("no frontend/ sources here (an installed package)")
    files = ["package.json", "package-lock.json", "tsconfig.json", "build.mjs"] + \
        [f"src/{p.name}" for p in sorted((frontend / "src").iterdir(), key=lambda p: p.name)]
    h = hashlib.sha256()
    for f in files:
        h.update((f + "\n").encode())
        h.update((frontend / f).read_text(encoding="utf-8").replace("\r\n", "\n").encode())
        h.update(b"\n")
    assert info["files"] == files
    assert info["sources_sha256"] == h.hexdigest(), "frontend/ changed since the assets were built: run `make frontend`"
    assert "export" in (STATIC / "widget.js").read_text(encoding="utf-8")
    assert "__voxray" in (STATIC / "viewer.js").read_text(encoding="utf-8")
    # maturin puts every file of python/voxray that git does not ignore into the wheel: keep them so.
    if shutil.which("git") and (ROOT / ".git").exists():
        names = [str((STATIC / n).relative_to(ROOT)) for n in ("index.html", "viewer.js", "widget.js", "viewer.css")]
        ignored = subprocess.run(["git", "check-ignore", *names], cwd=ROOT, capture_output=True, text=True)
        assert ignored.stdout.strip() == "", f"git ignores viewer assets the wheel needs: {ignored.stdout}"


def test_import_voxray_does_not_need_anywidget():
    code = ("import sys, voxray; assert 'anywidget' not in sys.modules; v = voxray.Viewer; "
            "assert 'anywidget' in sys.modules and v.__name__ == 'Viewer'; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "ok", out.stderr


# --- the session: normalised scenes, allowlist, fast and full frames ------------------------------


def test_normalised_scene_renders_like_the_scene_file():
    """The page's state (presets and colour maps expanded, explicit camera) renders the same image
    as the scene file it came from, and a viewer opened on it allows exactly its files."""
    path = ROOT / "examples" / "scenes" / "ct_labels.json"
    spec = json.loads(path.read_text(encoding="utf-8"))
    spec["size"] = [96, 80]
    spec["camera"] = {"azimuth": 30, "elevation": 20}
    session = ViewerSession.from_dict(spec, base_dir=path.parent)
    norm = session.initial
    assert set(norm["camera"]) == {"position", "focal_point", "view_up", "view_angle", "parallel_scale", "parallel"}
    assert all(Path(v["path"]).is_absolute() for v in norm["volumes"])
    for v, orig in zip(norm["volumes"], spec["volumes"]):
        if "labels" not in orig:
            assert "cmap" not in v and "range" not in v and len(v["color"]) >= 2
    want = np.asarray(voxray.Scene.from_dict(spec, base_dir=path.parent).render(), dtype=np.int16)
    data, mime, meta = session.render(norm)
    got = _png(data).astype(np.int16)
    assert mime == "image/png" and meta["size"] == [96, 80]
    assert np.abs(got - want).max() <= 1 and np.abs(got - want).mean() < 0.01
    # A scene saved from the viewer is a plain scene file.
    again = np.asarray(voxray.Scene.from_dict(json.loads(json.dumps(norm))).render(), dtype=np.int16)
    assert np.array_equal(again, got)


def test_fast_frames_are_small_and_stale_frames_are_skipped(shared_data):
    frog, colors, _ = _files(shared_data)
    s = ViewerSession.from_files([frog], labels=[colors], size=(320, 240))
    data, mime, meta = s.render(s.initial, quality="fast")
    assert mime == "image/jpeg" and meta["size"][0] * meta["size"][1] <= 160 * 160 + 400
    assert abs(meta["size"][0] / meta["size"][1] - 320 / 240) < 0.02
    full, mime, meta = s.render(s.initial, quality="full", client="a", seq=5)
    assert mime == "image/png" and _png(full).shape == (240, 320, 4)
    with pytest.raises(Superseded):  # frame 4 of client "a" arrives after frame 5
        s.render(s.initial, client="a", seq=4)
    s.render(s.initial, client="b", seq=1)  # other clients are not affected


def test_label_overrides_hide_and_recolour(shared_data):
    """`label_overrides` (what the label table writes) hides and recolours labels, in the scene file."""
    frog, colors, _ = _files(shared_data)
    base = {"volumes": [{"path": str(frog), "labels": str(colors)}], "size": [96, 96]}
    img = np.asarray(voxray.Scene.from_dict(base).render())[..., :3]
    hidden = json.loads(json.dumps(base))
    hidden["volumes"][0]["label_overrides"] = {"13": {"visible": False}, "2": {"color": [0, 1, 0]}}
    img2 = np.asarray(voxray.Scene.from_dict(hidden).render())[..., :3]
    skel = lambda a: int(np.all(a == SKELETON, axis=-1).sum())  # noqa: E731
    assert skel(img) > 300 and skel(img2) == 0
    with pytest.raises(voxray.SceneError, match=r"label_overrides\.13\.visibel: unknown key; did you mean 'visible'"):
        voxray.Scene.from_dict({"volumes": [{"path": str(frog), "labels": str(colors),
                                             "label_overrides": {"13": {"visibel": False}}}]})


def test_session_refuses_files_it_was_not_given(shared_data, tmp_path):
    frog, colors, mr = _files(shared_data)
    s = ViewerSession.from_files([frog], labels=[colors], size=(32, 32))
    other = tmp_path / "other.mhd"
    shutil.copy(mr, other)
    shutil.copy(mr.with_suffix(".raw"), tmp_path / "HeadMRVolume.raw")
    link = tmp_path / "frogtissue.mhd"
    link.symlink_to(other)  # the same name as an allowed file, but another file
    rel = os.path.relpath("/etc/passwd", Path.cwd())
    for bad in ["/etc/passwd", rel, str(other), str(link), str(frog.parent / ".." / "vtk-headmr" / mr.name)]:
        spec = json.loads(json.dumps(s.initial))
        spec["volumes"][0]["path"] = bad
        with pytest.raises(Forbidden, match="not one of the files this viewer was started with"):
            s.render(spec)
    spec = json.loads(json.dumps(s.initial))
    spec["volumes"][0]["labels"] = "/etc/passwd"
    with pytest.raises(Forbidden):
        s.render(spec)
    # The same file by another spelling (.., a symlink to it) is the same file, and allowed.
    ok = tmp_path / "frog-link.mhd"
    ok.symlink_to(frog)
    spec = json.loads(json.dumps(s.initial))
    spec["volumes"][0]["path"] = str(ok)
    s.render(spec)


# --- the HTTP server: traversal, token, host ------------------------------------------------------


@pytest.fixture(scope="module")
def frog_server(shared_data):
    frog, colors, _ = _files(shared_data)
    session = ViewerSession.from_files([frog], labels=[colors], size=(48, 48))
    with ViewerServer(session) as server:
        yield server


def test_server_serves_only_its_static_files(frog_server):
    port = frog_server.port
    assert frog_server.token is None and frog_server.url == f"http://127.0.0.1:{port}/"
    status, body, headers = _request(port, "GET", "/")
    assert status == 200 and b"viewer.js" in body and "frame-ancestors 'none'" in headers["Content-Security-Policy"]
    assert _request(port, "GET", "/static/viewer.js")[0] == 200
    for path in ["/static/../session.py", "/static/%2e%2e/session.py", "/static/..%2fsession.py",
                 "/static/../../../../etc/passwd", "//etc/passwd", "/static//etc/passwd", "/static/",
                 "/etc/passwd", "/api/../static/viewer.js", "/static/.build-stamp", "/static/viewer.js/.."]:
        status, body, _ = _request(port, "GET", path)
        assert status == 404 and b"root:" not in body and b"import" not in body, path


def test_server_refuses_scenes_naming_other_files(frog_server, shared_data):
    port = frog_server.port
    status, body, _ = _request(port, "GET", "/api/session")
    assert status == 200
    scene = json.loads(body)["scene"]
    status, body, headers = _post(port, "/api/render", {"scene": scene, "quality": "full"})
    assert status == 200 and headers["Content-Type"] == "image/png" and _png(body).shape == (48, 48, 4)
    for bad in ["/etc/passwd", "../../../../../../etc/passwd", str(shared_data / "vtk-headmr" / "HeadMRVolume.mhd")]:
        s2 = json.loads(json.dumps(scene))
        s2["volumes"][0]["path"] = bad
        status, body, _ = _post(port, "/api/render", {"scene": s2})
        assert status == 403 and b"root:" not in body and b"not one of the files" in body
        text = json.dumps({"volumes": [{"path": bad}]})
        status, body, _ = _post(port, "/api/scene", {"text": text, "format": "json", "source": "x.json"})
        assert status == 403, body
    status, body, _ = _post(port, "/api/scene", {"text": "{", "format": "json", "source": "x.json"})
    assert status == 400 and b"x.json: not valid JSON" in body
    # Only JSON bodies (a foreign page cannot post them without a CORS preflight, never granted).
    status, _, _ = _request(port, "POST", "/api/render", json.dumps({"scene": scene}).encode(), {"Content-Type": "text/plain"})
    assert status == 415
    # A loopback viewer answers only requests addressed to the loopback name (no DNS rebinding).
    status, body, _ = _request(port, "GET", "/api/session", headers={"Host": f"attacker.example:{port}"})
    assert status == 403
    assert _request(port, "GET", "/api/session", headers={"Host": f"localhost:{port}"})[0] == 200


def test_non_loopback_host_requires_the_token(shared_data):
    frog, colors, _ = _files(shared_data)
    session = ViewerSession.from_files([frog], labels=[colors], size=(32, 32))

    def status(expected, reply):
        # The reply's body in the message: a failure says what the server answered.
        assert reply[0] == expected, f"HTTP {reply[0]}, expected {expected}: {reply[1][:300]!r}"
        return reply

    with ViewerServer(session, host="0.0.0.0") as server:  # requests below go to 127.0.0.1 only
        port, token = server.port, server.token
        assert token and len(token) >= 30 and f"?token={token}" in server.url
        status(403, _request(port, "GET", "/"))
        status(403, _request(port, "GET", "/static/viewer.js"))
        status(403, _request(port, "GET", "/api/session"))
        status(403, _request(port, "GET", "/api/session?token=" + token[:-1] + "x"))
        status(403, _request(port, "GET", "/api/session", headers={"X-Voxray-Token": "wrong"}))
        status(403, _post(port, "/api/render", {"scene": session.initial}))
        _, _, headers = status(200, _request(port, "GET", f"/?token={token}"))
        assert headers["Set-Cookie"].startswith(f"voxray_token_{port}={token};"), headers
        assert "HttpOnly" in headers["Set-Cookie"] and "SameSite=Strict" in headers["Set-Cookie"], headers
        status(200, _request(port, "GET", "/static/viewer.js", headers={"Cookie": f"voxray_token_{port}={token}"}))
        status(200, _request(port, "GET", "/api/session", headers={"X-Voxray-Token": token}))
        status(200, _post(port, "/api/render", {"scene": session.initial}, {"X-Voxray-Token": token}))


@contextlib.contextmanager
def _cli_viewer(*args: str):
    """``voxray view ARGS --no-browser`` in a subprocess; yields the URL it prints."""
    exe = Path(sys.executable).with_name("voxray")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-c", "from voxray.cli import main; main()"]
    proc = subprocess.Popen(cmd + ["view", *args, "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    watchdog = threading.Timer(120, proc.kill)
    watchdog.start()
    try:
        lines = [proc.stdout.readline()]
        if not lines[0].startswith("voxray view: http"):
            proc.kill()
            raise AssertionError(f"voxray view did not start: {lines[0]!r} {proc.stderr.read()}")
        lines.append(proc.stdout.readline())
        yield lines[0].split(": ", 1)[1].strip(), lines
    finally:
        watchdog.cancel()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.stdout.close()
        proc.stderr.close()


def test_cli_view_on_another_host_prints_a_token(shared_data):
    _, _, mr = _files(shared_data)
    with _cli_viewer(str(mr), "--host", "0.0.0.0", "--size", "32x32") as (url, lines):
        assert "?token=" in url
        token = url.split("?token=")[1]
        assert token in lines[1]
        port = int(url.split(":")[2].split("/")[0])
        assert _request(port, "GET", "/api/session")[0] == 403
        assert _request(port, "GET", f"/api/session?token={token}")[0] == 200
    out = subprocess.run([str(Path(sys.executable).with_name("voxray")), "view", "--no-browser"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "give volume files or --scene FILE" in out.stderr


def test_cli_view_opens_a_scene_file():
    scene = ROOT / "examples" / "scenes" / "mri_moved_copy.json"
    with _cli_viewer("--scene", str(scene), "--size", "40x32") as (url, _):
        port = int(url.split(":")[2].split("/")[0])
        status, body, _ = _request(port, "GET", "/api/session")
        assert status == 200
        got = json.loads(body)["scene"]
        assert len(got["volumes"]) == 2 and got["size"] == [40, 32] and "transform" in got["volumes"][1]
        assert got["volumes"][0]["path"] == str((ROOT / "examples" / "data" / "T1.nii.gz").resolve())
        status, body, _ = _post(port, "/api/render", {"scene": got})
        want = np.asarray(voxray.Scene.from_dict(got).render())
        assert status == 200 and np.array_equal(_png(body), want)


# --- the notebook widget --------------------------------------------------------------------------


def test_widget_renders_through_its_messages(shared_data, tmp_path):
    frog, colors, _ = _files(shared_data)
    v = voxray.Viewer(str(frog), labels=str(colors), size=(64, 64))
    sent = []
    done = threading.Event()

    def send(content, buffers=None):
        sent.append((content, buffers))
        if content.get("type") in ("frame", "error"):
            done.set()

    v.send = send
    v._handle_custom_msg({"type": "session", "id": 1}, [])
    msg = sent[-1][0]
    assert msg["type"] == "session" and msg["id"] == 1 and msg["scene"] == v.scene
    assert {r["id"]: r["name"] for r in msg["info"]["tables"][0]}[13] == "skeleton"
    scene = json.loads(json.dumps(v.scene))
    scene["volumes"][0]["label_overrides"] = {"13": {"visible": False}}
    v._handle_custom_msg({"type": "render", "id": 2, "scene": scene, "quality": "full", "seq": 1}, [])
    assert done.wait(30)
    msg, buffers = sent[-1]
    assert msg["type"] == "frame" and msg["id"] == 2 and msg["mime"] == "image/png"
    got = _png(bytes(buffers[0]))
    assert np.array_equal(got, np.asarray(voxray.Scene.from_dict(scene).render()))
    assert not np.all(got[..., :3] == SKELETON, axis=-1).any()
    # Python sees (and saves) what the page has.
    v.scene = scene
    path = tmp_path / "widget.json"
    v.save(path)
    assert json.loads(path.read_text(encoding="utf-8")) == scene
    assert np.array_equal(np.asarray(v.render()), got)
    bundle, _ = v._repr_mimebundle_()
    assert "application/vnd.jupyter.widget-view+json" in bundle and _png(bundle["image/png"]).shape == (64, 64, 4)
    done.clear()
    v._handle_custom_msg({"type": "render", "id": 3, "scene": {"volumes": [{"path": "/etc/passwd"}]}}, [])
    assert done.wait(30) and sent[-1][0]["type"] == "error" and sent[-1][0]["status"] == 403
    in_memory = voxray.Viewer(voxray.Volume(np.arange(4096, dtype=np.float32).reshape(16, 16, 16)), size=(24, 24))
    assert in_memory.scene["volumes"][0]["path"] == "memory:volume0" and in_memory.render().width == 24


# --- the page in headless Chromium ----------------------------------------------------------------


def _frame(page, where: str = ".vx-main .vx-frame") -> np.ndarray:
    url = page.evaluate(f"() => document.querySelector({where!r}).toDataURL('image/png')")
    return _png(base64.b64decode(url.split(",", 1)[1]))


def _idle(page) -> None:
    page.wait_for_function("() => window.__voxray && window.__voxray.idle()", timeout=30_000)


def _state(page):
    return page.evaluate("() => JSON.parse(window.__voxray.sceneText())")


def _drag(page, x0, y0, dx, dy, steps=8):
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x0 + dx, y0 + dy, steps=steps)
    page.mouse.up()


def test_page_refines_a_store_as_its_bricks_arrive(browser, tmp_path):
    """`voxray view STORE`: the page shows the store at once from what is in memory (coarser
    where bricks are missing), asks again while bricks are read, and ends on the full frame."""
    from voxray.convert import convert

    z, y, x = np.mgrid[0:40, 0:40, 0:40] / 39.0 - 0.5
    a = np.clip(230 * np.exp(-((x**2 + y**2 + z**2) / 0.08)), 0, 255).astype(np.uint8)
    store = convert(voxray.Volume(a), tmp_path / "blob.ome.zarr", chunks=8)
    with _cli_viewer(str(store), "--size", "96x96") as (url, _):
        page = browser.new_page(viewport={"width": 1100, "height": 900})
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        page.wait_for_function("() => document.querySelector('.vx-app').dataset.missing === '0'",
                               timeout=30_000)
        _idle(page)
        status = page.inner_text(".vx-status")
        assert "of 4" in status and "bricks" in status, status
        shown = _frame(page)
        want = np.asarray(voxray.Scene.from_dict(_state(page)).render())
        assert shown.shape == want.shape and np.abs(shown.astype(int) - want.astype(int)).max() <= 1
        assert not errors, errors
        page.close()


def test_page_end_to_end(browser, shared_data, tmp_path):
    """Open `voxray view` on an MRI and the frog label field, drag a transfer-function point, hide a
    label, orbit, move a volume, clip, save the scene and the PNG, render the saved scene with the
    CLI, load a scene file, and drive the notebook widget's module with a stand-in model."""
    frog, colors, mr = _files(shared_data)
    t0 = time.perf_counter()
    with _cli_viewer(str(mr), str(frog), "--labels", "none", "--labels", str(colors), "--size", "200x176") as (url, _):
        page = browser.new_page(viewport={"width": 1280, "height": 1000}, accept_downloads=True)
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        _idle(page)
        img0 = _frame(page)
        assert img0.shape == (176, 200, 4)
        assert (img0[..., :3].max(axis=-1) > 30).mean() > 0.05, "the first frame is empty"

        # 1. Drag the MRI's top opacity point down: its opacity drops and the image changes.
        # The MRI came with no colouring: the automatic transfer function, as render() draws it.
        auto = voxray.auto_transfer(voxray.read(mr))
        assert _state(page)["volumes"][0]["opacity"] == [[pytest.approx(auto.lo), 0.0], [pytest.approx(auto.hi), 1.0]]
        p = page.evaluate("() => window.__voxray.tf.pointClient('opacity', 1)")
        _drag(page, p["x"], p["y"], -40, 90)
        _idle(page)
        op = _state(page)["volumes"][0]["opacity"]
        assert len(op) == 2 and op[1][1] < 0.5 and op[1][0] < auto.hi - 1
        img1 = _frame(page)
        changed = np.abs(img1.astype(int) - img0.astype(int)).max(axis=-1) > 8
        assert changed.mean() > 0.005, "the image did not change with the transfer function"
        assert page.evaluate("() => window.__voxray.fastFrames") >= 1  # progressive: fast frames while dragging

        # 2. Select the frog and hide its skeleton in the label table: the skeleton colour is gone.
        page.select_option(".vx-volume-select", "1")
        assert page.is_visible(".vx-labels") and not page.is_visible(".vx-tf-canvas")
        page.fill(".vx-label-search", "skel")
        assert page.locator(".vx-label-table tbody tr:visible").count() == 1
        before = int(np.all(img1[..., :3] == SKELETON, axis=-1).sum())
        page.locator('tr[data-label-id="13"] .vx-label-visible').uncheck()
        _idle(page)
        img2 = _frame(page)
        after = int(np.all(img2[..., :3] == SKELETON, axis=-1).sum())
        assert before > 300 and after == 0, (before, after)
        assert _state(page)["volumes"][1]["label_overrides"] == {"13": {"visible": False}}

        # 3. Orbit: the camera turns about the focal point and the image changes.
        box = page.locator(".vx-main .vx-overlay").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        cam0 = _state(page)["camera"]
        _drag(page, cx, cy, 50, 15)
        _idle(page)
        cam1 = _state(page)["camera"]
        d0 = np.linalg.norm(np.subtract(cam0["position"], cam0["focal_point"]))
        d1 = np.linalg.norm(np.subtract(cam1["position"], cam1["focal_point"]))
        assert cam1["focal_point"] == cam0["focal_point"] and abs(d1 - d0) < 1e-6 * d0
        assert np.linalg.norm(np.subtract(cam1["position"], cam0["position"])) > 0.1 * d0
        img3 = _frame(page)
        assert (np.abs(img3.astype(int) - img2.astype(int)).max(axis=-1) > 8).mean() > 0.02

        # 4. The box widget: move the MRI with the Move tool.
        page.click(".vx-mode-move")
        c = page.evaluate("() => window.__voxray.volumeCenterClient(0)")
        _drag(page, c["x"], c["y"], 30, 0, steps=4)  # the tool takes the volume under the pointer
        assert page.eval_on_selector(".vx-volume-select", "el => el.value") == "0"
        page.click(".vx-mode-orbit")
        _idle(page)
        t = np.asarray(_state(page)["volumes"][0]["transform"])
        assert t.shape == (4, 4) and np.allclose(t[:3, :3], np.eye(3)) and np.linalg.norm(t[:3, 3]) > 1.0
        img4 = _frame(page)
        assert (np.abs(img4.astype(int) - img3.astype(int)).max(axis=-1) > 8).mean() > 0.005

        # 5. A clipping plane through the middle.
        page.click(".vx-section-clip > summary")
        page.check(".vx-clip-on")
        _idle(page)
        planes = _state(page)["clip_planes"]
        assert len(planes) == 1 and planes[0][3:] == [0, 0, 1]
        img5 = _frame(page)
        assert (np.abs(img5.astype(int) - img4.astype(int)).max(axis=-1) > 8).mean() > 0.01

        # 6. Save the scene; `voxray render --scene` gives the same image. Save the PNG too.
        with page.expect_download() as dl:
            page.click(".vx-save-scene")
        saved = tmp_path / "saved.json"
        dl.value.save_as(saved)
        assert json.loads(saved.read_text(encoding="utf-8")) == _state(page)
        out = tmp_path / "cli.png"
        exe = Path(sys.executable).with_name("voxray")
        res = subprocess.run([str(exe), "render", "--scene", str(saved), "-o", str(out)], capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 0, res.stderr
        cli = np.asarray(PILImage.open(out).convert("RGBA")).astype(int)
        still = _frame(page).astype(int)
        diff = np.abs(cli - still)
        assert diff.max() <= 1 and diff.mean() <= 0.01, (diff.max(), diff.mean())
        with page.expect_download() as dl:
            page.click(".vx-save-png")
        png = tmp_path / "page.png"
        dl.value.save_as(png)
        assert np.array_equal(np.asarray(PILImage.open(png).convert("RGBA")).astype(int), cli)

        # 7. Load a scene file: the page takes its size, camera and settings.
        spec = json.loads(saved.read_text(encoding="utf-8"))
        spec["size"] = [120, 90]
        spec["volumes"][1]["label_overrides"] = {}
        (tmp_path / "other.json").write_text(json.dumps(spec))
        page.set_input_files(".vx-load-input", str(tmp_path / "other.json"))
        page.wait_for_function("() => window.__voxray.state.size[0] === 120")
        _idle(page)
        loaded = _frame(page)
        assert loaded.shape == (90, 120, 4) and np.all(loaded[..., :3] == SKELETON, axis=-1).sum() > 0
        bad = json.loads(json.dumps(spec))
        bad["volumes"][0]["path"] = "/etc/passwd"
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        page.set_input_files(".vx-load-input", str(tmp_path / "bad.json"))
        page.wait_for_function("() => window.__voxray.lastError.includes('not one of the files')")
        assert _state(page)["size"] == [120, 90]  # the refused scene changed nothing

        # 8. The notebook widget's module (static/widget.js) in the same page, with a stand-in for
        #    anywidget's model that forwards its messages to this server.
        page.evaluate(_FAKE_WIDGET_HOST)
        page.wait_for_function("() => Number(document.querySelector('#widget-host .vx-app')?.dataset.frames) >= 1",
                               timeout=30_000)
        w = _frame(page, "#widget-host .vx-frame")
        assert w.shape == (90, 120, 4) and (w[..., :3].max(axis=-1) > 30).mean() > 0.02
        assert errors == [], errors
        page.close()
    assert time.perf_counter() - t0 < 90


# anywidget calls render({model, el}); this model answers "session" and "render" messages through
# the HTTP API, as the kernel would through the comm.
_FAKE_WIDGET_HOST = """async () => {
  const mod = await import('/static/widget.js');
  const listeners = {};
  const state = {scene: window.__voxray.state, height: 400};
  const emit = (ev, ...a) => (listeners[ev] || []).forEach((cb) => cb(...a));
  const model = {
    get: (k) => state[k], set: (k, v) => { state[k] = v; }, save_changes: () => {},
    on: (ev, cb) => { (listeners[ev] = listeners[ev] || []).push(cb); }, off: () => {},
    send: async (msg) => {
      const headers = {'Content-Type': 'application/json'};
      if (msg.type === 'session') {
        const r = await (await fetch('/api/session')).json();
        r.scene = state.scene;
        const info = await (await fetch('/api/scene', {method: 'POST', headers,
          body: JSON.stringify({scene: state.scene})})).json();
        emit('msg:custom', {type: 'session', id: msg.id, scene: info.scene, info: info.info}, []);
      } else if (msg.type === 'render') {
        const res = await fetch('/api/render', {method: 'POST', headers,
          body: JSON.stringify({scene: msg.scene, quality: msg.quality})});
        const buf = await res.arrayBuffer();
        emit('msg:custom', {type: 'frame', id: msg.id, mime: res.headers.get('Content-Type'),
          meta: JSON.parse(res.headers.get('X-Voxray-Meta'))}, [new DataView(buf)]);
      }
    },
  };
  const el = document.createElement('div');
  el.id = 'widget-host';
  document.body.append(el);
  mod.default.render({model, el});
}"""


def test_frames_say_which_engine_drew_them_and_a_fast_gpu_draws_fast_frames_in_full(monkeypatch):
    """Each frame's metadata names its engine (the page shows it); after a full frame that a GPU
    drew within INTERACTIVE_MS, fast frames are full frames too."""
    from voxray import _engine
    from voxray.viewer import session as viewer_session

    vol = voxray.Volume(np.arange(12 ** 3, dtype=np.float32).reshape(12, 12, 12), name="ramp")
    s = ViewerSession.from_volumes([vol], size=(240, 200))
    _, _, meta = s.render(s.initial, quality="full")
    assert meta["backend"] == voxray.render(vol, size=(4, 4)).backend
    if not meta["backend"].startswith("gpu"):
        assert not s.gpu_keeps_up((240, 200))
    # A GPU as fast as a hardware one (lavapipe, with the budget raised so that it qualifies).
    monkeypatch.setitem(_engine._ENGINES, "auto", ("gpu-software", "cpu"))
    monkeypatch.setattr(viewer_session, "INTERACTIVE_MS", 1e9)
    _, _, meta = s.render(s.initial, quality="full")
    assert meta["backend"].startswith("gpu: ")
    assert s.gpu_keeps_up((240, 200)) and not s.gpu_keeps_up((120, 100))
    data, _, fast = s.render(s.initial, quality="fast")
    assert fast["size"] == [240, 200] and fast["quality"] == "fast" and fast["backend"].startswith("gpu: ")
    monkeypatch.setattr(viewer_session, "INTERACTIVE_MS", 0.0)
    s.render(s.initial, quality="full")
    _, _, fast = s.render(s.initial, quality="fast")
    assert fast["size"][0] * fast["size"][1] <= viewer_session.FAST_PIXELS + 400
