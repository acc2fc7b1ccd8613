#!/usr/bin/env bash
# System packages (Debian 12) that voxray's tests and benchmarks need.
#
# - EGL + Mesa (llvmpipe): the vtk wheel renders headless through EGL; it
#   dlopens libEGL/libGL at run time, so pip cannot bring them in.
#   Used by tests/vtk_reference.py (vtkEGLRenderWindow).
# - libosmesa6: CPU fallback for VTK (vtkOSOpenGLRenderWindow) when EGL fails;
#   tests/vtk_reference.py tries it second.
# - mesa-vulkan-drivers: Vulkan ICDs (lavapipe on CPU) for later GPU work.
# - chromium: headless browser for the viewer's end-to-end tests (tests/test_viewer.py drives
#   /usr/bin/chromium with Playwright; Playwright's own browser downloads are not used).
# - xvfb and the X client libraries of Qt's xcb platform: the napari plugin's tests
#   (tests/test_napari.py) start an Xvfb, since napari's canvas needs OpenGL, which Qt's
#   offscreen platform does not give.
#
# Idempotent: does nothing when every package is already installed.
set -euo pipefail

PACKAGES=(
  libegl1
  libegl-mesa0
  libgl1
  libglx-mesa0
  libgl1-mesa-dri
  libglapi-mesa
  libgbm1
  libosmesa6
  mesa-vulkan-drivers
  chromium
  xvfb
  libxkbcommon-x11-0
  libxcb-cursor0
  libxcb-icccm4
  libxcb-keysyms1
  libxcb-xinerama0
  libxcb-image0
  libxcb-render-util0
  libxcb-randr0
  libxcb-shape0
)

missing=()
for pkg in "${PACKAGES[@]}"; do
  status="$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)"
  if [[ "$status" != "install ok installed" ]]; then
    missing+=("$pkg")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "system-deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

echo "system-deps: installing ${missing[*]}"
SUDO=""
if [[ "$(id -u)" -ne 0 ]]; then
  SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}"
