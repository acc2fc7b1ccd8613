#!/usr/bin/env bash
# The hardware-GPU measurements of issue 26 on a lent device machine (an H100 or H200 box), in a
# few minutes. That machine has Python 3.12 with numpy and Pillow but no Rust toolchain, no
# network, no SimpleITK, VTK or pygfx, and may lack the Vulkan loader, so everything it runs is
# built and collected here first (docs/gpu.md, "Measuring on a hardware GPU"):
#
#   bash bench/device.sh prepare      # here: builds and gathers what travels into .device/
#   # then, with the device tool:  run(command="bash bench/device.sh run", carry=[".device"], timeout_s=480)
#
# `run` (there) unpacks the Vulkan loader, prints the adapter and driver, then runs
#   - gpu_bench: 256^3 and 512^3 uint16 at 1024^2 (and 512^2): the upload, the first frame and
#     ms/frame for composite+shading and MIP, with and without empty-space skipping, and the last
#     frame's GPU time by timestamp queries where the adapter has them;
#   - bench/gpu.py (voxray GPU; pygfx too when its wheels travelled): the synthetic scene's
#     composite orbit at 1024^2, first frame and median,
# and writes everything to $OUT/device.txt. The real data sets (MNI, CT, frog) stay here: they
# live outside the repository and SimpleITK does not travel.
set -euo pipefail
cd "$(dirname "$0")/.."
DEV=.device

prepare() {
    local exclude
    exclude="$(git rev-parse --git-path info/exclude)"
    grep -qx "/$DEV/" "$exclude" 2>/dev/null || echo "/$DEV/" >>"$exclude"
    mkdir -p "$DEV/gl" "$DEV/whl"
    cargo build --release -p voxray-gpu --example gpu_bench
    cargo build --release -p voxray-py
    cp target/release/examples/gpu_bench "$DEV/"
    cp target/release/lib_core.so "$DEV/_core.abi3.so"
    # The Vulkan loader and EGL, as amd64 packages (the device README's recipe).
    local o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64)
    mkdir -p /tmp/amd64/partial
    apt-get "${o[@]}" update -qq
    (cd "$DEV/gl" && apt-get "${o[@]}" download libvulkan1 libegl1 libglvnd0)
    # pygfx and its pure-Python needs plus wgpu-py (which bundles wgpu-native), for CPython 3.12.
    if [ "${PYGFX:-1}" = 1 ]; then
        python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
            --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
            -d "$DEV/whl" pygfx==0.17.0 wgpu==0.33.0 rendercanvas pylinalg freetype-py uharfbuzz hsluv jinja2 \
            sniffio cffi pycparser || echo "device.sh: pygfx wheels not fetched; the pygfx column will be missing"
    fi
    du -sh "$DEV"
    echo "device.sh: ready; now run(command=\"bash bench/device.sh run\", carry=[\"$DEV\"], timeout_s=480)"
}

run() {
    local out="${OUT:-/tmp}/device.txt"
    for f in "$DEV"/gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
    if [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]; then
        export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    fi
    export PYTHONUNBUFFERED=1
    {
        echo "== $(date -u +%FT%TZ) $(git rev-parse --short HEAD 2>/dev/null || echo '?')"
        nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv || true
        chmod +x "$DEV/gpu_bench"
        echo "== gpu_bench, 1024^2"
        timeout 240 "$DEV/gpu_bench" --adapter hardware --sizes 256,512 --image 1024 --frames 10 --skip-both || true
        echo "== gpu_bench, 512^2"
        timeout 60 "$DEV/gpu_bench" --adapter hardware --sizes 512 --image 512 --frames 10 || true
        cp "$DEV/_core.abi3.so" python/voxray/_core.abi3.so
        if ls "$DEV"/whl/*.whl >/dev/null 2>&1; then
            python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site "$DEV"/whl/*.whl || true
            export PYTHONPATH="/tmp/site:$PWD/python"
        else
            export PYTHONPATH="$PWD/python"
        fi
        echo "== bench/gpu.py, synthetic 256^3 and 512^3, composite, 1024^2 (voxray: the fast sampling mode, the default on hardware)"
        timeout 150 python3 bench/gpu.py --n 256,512 --size 1024 --frames 8 --backend gpu --renderers voxray,voxray-exact,pygfx || true
    } 2>&1 | tee "$out"
}

case "${1:-}" in
prepare) prepare ;;
run) run ;;
*)
    echo "usage: bash bench/device.sh prepare|run" >&2
    exit 2
    ;;
esac
