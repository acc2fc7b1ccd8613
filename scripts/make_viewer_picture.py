#!/usr/bin/env python3
"""Writes docs/images/viewer.png: the browser viewer (`voxray view`) on the frog label field.

Serves the bundled frog (examples/data/frogtissue.mhd with its colour file) with the viewer's own
server in this process, opens the page in headless Chromium through Playwright (Debian's
`chromium`, as tests/test_viewer.py; no Playwright browser download), waits until the page has
drawn its full-quality frame and nothing is in flight, and saves a screenshot of the page.
Needs `pip install playwright` and `apt-get install chromium` (scripts/system-deps.sh):
    python scripts/make_viewer_picture.py
"""

from __future__ import annotations

import io
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))

from PIL import Image  # noqa: E402
from playwright.sync_api import sync_playwright  # noqa: E402

from voxray.viewer import ViewerServer, ViewerSession  # noqa: E402

OUT = ROOT / "docs" / "images" / "viewer.png"
VIEWPORT = {"width": 1000, "height": 700}
# The frog as examples/frog_labels.py draws it (the README's picture), at a size that leaves the
# panels room in the viewport.
SCENE = {
    "volumes": [{
        "path": "examples/data/frogtissue.mhd",
        "labels": "examples/data/colorfile.txt",
        "label_opacity": 0.5,
        "gradient_opacity": [[1, 0.0], [5, 0.1], [100, 1.0]],
        "shade": True, "ambient": 0.4, "diffuse": 0.6, "specular": 0.2,
        "interpolation": "linear",
    }],
    "camera": {"azimuth": 30, "elevation": 20, "zoom": 1.5},
    "background": [0.08, 0.08, 0.12],
    "size": [600, 450],
}


def main() -> int:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("chromium is not installed (apt-get install chromium, or scripts/system-deps.sh)", file=sys.stderr)
        return 1
    session = ViewerSession.from_dict(SCENE, base_dir=ROOT)
    with ViewerServer(session) as server, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-dev-shm-usage"])
        try:
            page = browser.new_page(viewport=VIEWPORT)
            errors: list = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(server.url)
            # idle(): the last frame drawn is the full-quality one of the current state, none in flight.
            page.wait_for_function("() => window.__voxray && window.__voxray.idle()", timeout=120_000)
            if errors:
                print(f"the page failed: {errors}", file=sys.stderr)
                return 1
            png = page.screenshot(full_page=False)
        finally:
            browser.close()
    # Lossless (a 256-colour palette would shift the label swatches); no alpha channel: the page is opaque.
    Image.open(io.BytesIO(png)).convert("RGB").save(OUT, optimize=True)
    print(f"wrote {OUT.relative_to(ROOT)} ({OUT.stat().st_size // 1024} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
