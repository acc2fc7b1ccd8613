"""Peak memory and time of reading a volume and of counting its labels, each in a fresh subprocess.

    .venv/bin/python bench/memory.py                 # 1 GiB volumes
    .venv/bin/python bench/memory.py --gib 0.25      # smaller, faster

Cases (each run in its own interpreter, so one's peak is not another's):

* ``read``: ``voxray.read`` of an uncompressed uint8 MetaImage (.mha) of that size; ``read-copy``
  the same file read as voxray did before it took ITK's buffer without a copy
  (``sitk.GetArrayFromImage``, which copies out of the image).
* ``read-nifti``: ``voxray.read`` of an uncompressed scaled NIfTI of uint8 (``scl_slope`` 2):
  nibabel's stored integers, memory-mapped, and the header's scaling; ``read-nifti-itk`` the same
  file as voxray read it before, through SimpleITK, which decodes float32 values (4 bytes a
  voxel) from which ``voxray.io.stored_form`` recovers the integers.
* ``count``: the voxels per value of a uint8 label volume memory-mapped from a raw file
  (``voxray info --counts``' streaming np.bincount, ``voxray.cli.value_counts``);
  ``count-unique`` the same with ``np.unique(..., return_counts=True)``, as ``voxray info`` did.

Printed per case: wall time, the process's peak resident memory (VmHWM, file-backed pages of a
memory map included) and the peak of its anonymous memory (RssAnon, sampled every 5 ms: what the
process allocated), both above the interpreter's own after its imports.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, threading, time
import numpy as np
import SimpleITK as sitk
import voxray
from voxray.cli import value_counts

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    return 0

case, path, shape = sys.argv[1], sys.argv[2], tuple(json.loads(sys.argv[3]))
base_anon, base_hwm = status("RssAnon"), status("VmRSS")
peak = [base_anon]
done = threading.Event()
def sample():
    while not done.is_set():
        peak[0] = max(peak[0], status("RssAnon"))
        time.sleep(0.005)
t = threading.Thread(target=sample, daemon=True)
t.start()
t0 = time.perf_counter()
if case == "read":
    vol = voxray.read(path)
    check = int(vol.stored_array[-1, -1, -1])
elif case == "read-copy":
    arr = sitk.GetArrayFromImage(sitk.ReadImage(path))
    check = int(arr[-1, -1, -1])
elif case == "read-nifti":
    vol = voxray.read(path)
    assert vol.stored_dtype == np.uint8 and vol.rescale == (2.0, -10.0)
    check = int(vol.stored_array[-1, -1, -1])
elif case == "read-nifti-itk":
    from voxray.io import stored_form
    img = sitk.ReadImage(path)
    ints, a, b = stored_form(sitk.GetArrayViewFromImage(img), 2.0, -10.0, np.uint8)
    del img
    check = int(ints[-1, -1, -1])
elif case == "count":
    vol = voxray.Volume(np.memmap(path, dtype=np.uint8, mode="r", shape=shape))
    values, counts = value_counts(vol)
    check = int(counts.sum())
elif case == "count-unique":
    a = np.memmap(path, dtype=np.uint8, mode="r", shape=shape)
    values, counts = np.unique(a, return_counts=True)
    check = int(counts.sum())
seconds = time.perf_counter() - t0
done.set(); t.join()
peak[0] = max(peak[0], status("RssAnon"))
print(json.dumps(dict(case=case, seconds=seconds, peak_rss=status("VmHWM") - base_hwm, peak_anon=peak[0] - base_anon,
                      check=check)))
"""


CASES = ("read", "read-copy", "read-nifti", "read-nifti-itk", "count", "count-unique")


def run(case: str, path: Path, shape: tuple) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "python"))
    out = subprocess.run([sys.executable, "-c", CHILD, case, str(path), json.dumps(shape)], capture_output=True, text=True,
                         env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gib", type=float, default=1.0, help="volume size in GiB (uint8)")
    ap.add_argument("--dir", default=None, help="folder for the temporary files (default: the system's)")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES), help="which cases to run")
    args = ap.parse_args()
    import numpy as np
    import SimpleITK as sitk

    n = int(args.gib * 2**30)
    nx = ny = 1024
    nz = max(1, n // (nx * ny))
    shape = (nz, ny, nx)
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        raw = Path(tmp) / "labels.raw"
        mm = np.memmap(raw, dtype=np.uint8, mode="w+", shape=shape)
        for k in range(nz):  # a label field: 40 labels in bands, slice by slice
            mm[k] = (np.arange(ny)[:, None] // 26 + np.arange(nx)[None, :] // 512 + k) % 40
        mm.flush()
        del mm
        mha = Path(tmp) / "volume.mha"
        img = sitk.GetImageFromArray(np.memmap(raw, dtype=np.uint8, mode="r", shape=shape))
        sitk.WriteImage(img, str(mha), useCompression=False)
        del img
        nii = Path(tmp) / "scaled.nii"
        if {"read-nifti", "read-nifti-itk"} & set(args.cases):
            import nibabel

            data = np.memmap(raw, dtype=np.uint8, mode="r", shape=shape).T  # nibabel's (x, y, z)
            image = nibabel.Nifti1Image(data, np.diag([0.5, 0.5, 0.5, 1.0]))
            image.header.set_data_dtype(np.uint8)
            image.header.set_slope_inter(2.0, -10.0)
            nibabel.save(image, str(nii))
            del image, data
        paths = {"read": mha, "read-copy": mha, "read-nifti": nii, "read-nifti-itk": nii, "count": raw,
                 "count-unique": raw}
        size = nz * ny * nx / 2**30
        print(f"volume {nx}x{ny}x{nz} uint8 ({size:.2f} GiB); git {_revision()}")
        print(f"{'case':<14}{'seconds':>9}{'peak RSS GiB':>14}{'peak anon GiB':>15}")
        for case in args.cases:
            r = run(case, paths[case], shape)
            print(f"{case:<14}{r['seconds']:>9.2f}{r['peak_rss'] / 2**30:>14.2f}{r['peak_anon'] / 2**30:>15.2f}")


def _revision() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


if __name__ == "__main__":
    main()
