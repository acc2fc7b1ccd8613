"""The bad-input catalogue of issue 23: kinds of bad input and abuse, each classified.

Usage::

    .venv/bin/python bench/abuse.py [--json OUT.json]

Every case runs in its own child process (so an abort or a hang is seen, not suffered) and is
classified as one of:

- ``clear``: a one-line ``VoxrayError`` (API) or ``error: ...`` with exit status 2 (CLI);
- ``accepted``: it worked (the input was valid after all, or is documented to be taken);
- ``crash``: any other exception, a traceback, a Rust panic or a signal;
- ``hang``: no answer within the time limit;
- ``data loss``: an existing output file changed although the command failed.

The viewer's abuse cases (slow peers, floods, deep JSON over HTTP) are tests/test_viewer_abuse.py;
the fuzzers (bench/fuzz) cover the parsers beyond these hand-written cases. Results: bench/RESULTS.md
("Bad input").
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path
from typing import List, Tuple

ROOT = Path(__file__).resolve().parents[1]
MR = str(ROOT / "tests" / "data" / "vtk-headmr" / "HeadMRVolume.mhd")

PRELUDE = f"""
import os, sys, json, numpy as np, voxray
from voxray.errors import VoxrayError
MR = {MR!r}
D = sys.argv[1]
vol = voxray.Volume(np.arange(64, dtype=np.uint8).reshape(4, 4, 4))
def write(name, text, mode="w"):
    p = os.path.join(D, name)
    with open(p, mode) as f:
        f.write(text)
    return p
"""

# (name, code): the code raises for a clear error, returns for accepted.
API: List[Tuple[str, str]] = [
    ("opacity nodes spanning 2e308", "voxray.render(vol, opacity=voxray.OpacityTF([(-1e308, 0), (1e308, 1)]), size=(8, 8))"),
    ("colour nodes spanning 2e308",
     "voxray.render(vol, color=voxray.ColorTF([(-1e308, 0, 0, 0), (1e308, 1, 1, 1)]), size=(8, 8))"),
    ("NaN opacity node", "voxray.OpacityTF([(0, float('nan')), (1, 1)])"),
    ("unordered TF nodes", "voxray.OpacityTF([(5, 0), (1, 1)])"),
    ("colour-file id 10^20", "voxray.LabelTable.from_colorfile(write('big.txt', '99999999999999999999 big 1 0 0 1\\n'))"),
    ("LabelTable key 10^30", "voxray.LabelTable({10**30: (1, 0, 0)})"),
    ("label_background 10^30", "voxray.LabelTable({1: (1, 0, 0)}, background=10**30)"),
    ("Mask id 10^30", "voxray.Mask(voxray.Layer(vol), hide=[10**30])"),
    ("Mask id 1.5", "voxray.Mask(voxray.Layer(vol), hide=[1.5])"),
    ("scene size 1e300", "voxray.Scene.from_dict({'volumes': [{'path': MR}], 'size': [1e300, 1e300]})"),
    ("scene JSON nested 10^5 deep",
     "voxray.Scene.load(write('deep.json', '{\"volumes\": ' + '[' * 100000 + ']' * 100000 + '}'))"),
    ("scene TOML nested 10^5 deep", "voxray.Scene.load(write('deep.toml', 'a = ' + '[' * 100000 + ']' * 100000))"),
    ("scene path with a lone surrogate", "voxray.Scene.load(os.path.join(D, '\\udc80.json'))"),
    ("scene unknown key", "voxray.Scene.from_dict({'volumes': [{'path': MR, 'colour': 'red'}]})"),
    ("scene volume not a dict", "voxray.Scene.from_dict({'volumes': [3]})"),
    ("range (-1e308, 1e308)", "voxray.render(vol, range=(-1e308, 1e308), size=(8, 8))"),
    ("range reversed", "voxray.render(vol, range=(5, 1), size=(8, 8))"),
    ("zoom 1e-6", "voxray.render(vol, zoom=1e-6, size=(8, 8))"),
    ("zoom NaN", "voxray.render(vol, zoom=float('nan'), size=(8, 8))"),
    ("dolly 0", "voxray.render(vol, dolly=0, size=(8, 8))"),
    ("azimuth inf", "voxray.render(vol, azimuth=float('inf'), size=(8, 8))"),
    ("size 8.5", "voxray.render(vol, size=(8.5, 8))"),
    ("size 0", "voxray.render(vol, size=(0, 8))"),
    ("size 10^9", "voxray.render(vol, size=(10**9, 10**9))"),
    ("threads 1.5", "voxray.render(vol, size=(8, 8), threads=1.5)"),
    ("threads 0", "voxray.render(vol, size=(8, 8), threads=0)"),
    ("sample distance 1e-12", "voxray.render(vol, size=(8, 8), sample_distance=1e-12)"),
    ("sample distance NaN", "voxray.render(vol, size=(8, 8), sample_distance=float('nan'))"),
    ("labels on a non-integer float volume",
     "voxray.render(voxray.Volume(np.full((3, 3, 3), 1.5, np.float32)), labels=voxray.LabelTable({1: (1, 0, 0)}), size=(8, 8))"),
    ("label table with none of the volume's ids", "voxray.render(vol, labels=voxray.LabelTable({200: (1, 0, 0)}), size=(8, 8))"),
    ("zero spacing", "voxray.Volume(np.zeros((3, 3, 3), np.uint8), spacing=(0, 1, 1))"),
    ("NaN spacing", "voxray.Volume(np.zeros((3, 3, 3), np.uint8), spacing=(float('nan'), 1, 1))"),
    ("NaN voxel", "voxray.Volume(np.full((3, 3, 3), np.nan, np.float32))"),
    ("NaN written after Volume(), then modified()",
     "a = np.zeros((3, 3, 3), np.float32); v = voxray.Volume(a); a[1, 1, 1] = np.nan; v.modified()"),
    ("a 2-D array", "voxray.Volume(np.zeros((3, 3), np.uint8))"),
    ("a complex array", "voxray.Volume(np.zeros((3, 3, 3), np.complex64))"),
    # int64 that fits int32 is taken (skimage.measure.label's output); beyond it, an error naming the values.
    ("an int64 array beyond int32", "voxray.Volume(np.full((3, 3, 3), 2**40, np.int64))"),
    ("a zero-sized axis", "voxray.Volume(np.zeros((0, 3, 3), np.uint8))"),
    ("singular direction", "voxray.Volume(np.zeros((3, 3, 3), np.uint8), direction=np.zeros((3, 3)))"),
    ("singular world_from_volume", "voxray.render(voxray.Layer(vol, transform=np.zeros((4, 4))), size=(8, 8))"),
    ("clip plane with a zero normal", "voxray.render(vol, clip_planes=[((0, 0, 0), (0, 0, 0))], size=(8, 8))"),
    ("crop box inside out", "voxray.render(vol, crop=(3, 1, 0, 3, 0, 3), size=(8, 8))"),
    ("iso blend without values", "voxray.render(vol, blend='iso', size=(8, 8))"),
    ("unknown blend", "voxray.render(vol, blend='maximum', size=(8, 8))"),
    ("unknown backend", "voxray.render(vol, backend='cuda', size=(8, 8))"),
    ("missing file", "voxray.read(os.path.join(D, 'nope.nii.gz'))"),
    ("a folder with no DICOM", "voxray.read(D)"),
    ("a text file named .nii", "voxray.read(write('x.nii', 'not an image'))"),
    ("a non-UTF-8 file name", "import shutil; p = os.path.join(D, os.fsdecode(b'\\xff.mha')); "
                               "shutil.copy(MR.replace('.mhd', '.raw'), p); voxray.read(p)"),
    ("a FIFO", "p = os.path.join(D, 'fifo.mha'); os.mkfifo(p); voxray.read(p)"),
    ("/dev/zero", "voxray.read('/dev/zero')"),
    ("a 2000^3 header over 1 kB", "write('h.raw', 'x' * 1024); "
                                  "voxray.read(write('h.mhd', 'NDims = 3\\nDimSize = 2000 2000 2000\\n"
                                  "ElementType = MET_UCHAR\\nElementDataFile = h.raw\\n'))"),
    ("a negative DimSize", "write('n.raw', 'x' * 16); voxray.read(write('n.mhd', 'NDims = 3\\nDimSize = -1 2 2\\n"
                           "ElementType = MET_UCHAR\\nElementDataFile = n.raw\\n'))"),
    ("a zero header spacing", "write('s.raw', 'x' * 8); voxray.read(write('s.mhd', 'NDims = 3\\nDimSize = 2 2 2\\n"
                              "ElementSpacing = 0 1 1\\nElementType = MET_UCHAR\\nElementDataFile = s.raw\\n'))"),
    ("NaN in a NIfTI", "import SimpleITK as sitk; a = np.ones((2, 2, 2), np.float32); a[0, 0, 0] = np.nan; "
                       "p = os.path.join(D, 'n.nii'); sitk.WriteImage(sitk.GetImageFromArray(a), p); voxray.read(p)"),
    ("a truncated NIfTI", "import SimpleITK as sitk; p = os.path.join(D, 't.nii'); "
                          "sitk.WriteImage(sitk.GetImageFromArray(np.ones((8, 8, 8), np.float32)), p); "
                          "b = open(p, 'rb').read(); open(p, 'wb').write(b[:-100]); voxray.read(p)"),
    ("colour file with a bad line", "voxray.LabelTable.from_colorfile(write('bad.txt', '1 a 255 0 0\\n2 b x 0 0\\n'))"),
    ("colour file with 0/1 colours (warns)",
     "import warnings; warnings.simplefilter('error'); "
     "voxray.LabelTable.from_colorfile(write('f.txt', '1 a 1 0 0\\n2 b 0 1 0\\n'))"),
    ("ParaView JSON nested 10^5 deep", "voxray.ColorTF.from_paraview_json(write('pv.json', '[' * 100000 + ']' * 100000))"),
    ("ParaView JSON without points", "voxray.ColorTF.from_paraview_json(write('pv2.json', '[{\"Name\": \"x\"}]'))"),
    ("image save as .xyz", "voxray.render(vol, size=(8, 8)).save(os.path.join(D, 'x.xyz'))"),
    ("transparent image as JPEG", "voxray.render(vol, size=(8, 8), background=None).save(os.path.join(D, 'x.jpg'))"),
]

# (name, CLI args with {D} and {MR}, file whose bytes must survive a failure or None)
CLI: List[Tuple[str, List[str], str]] = [
    ("render -o existing.jpg (transparent)", ["render", "{MR}", "-o", "{D}/keep.jpg", "--size", "16x16", "--background", "none"],
     "keep.jpg"),
    ("render -o x.xyz", ["render", "{MR}", "-o", "{D}/x.xyz", "--size", "16x16"], None),
    ("render -o with no extension", ["render", "{MR}", "-o", "{D}/noext", "--size", "16x16"], None),
    ("render -o a folder", ["render", "{MR}", "-o", "{D}", "--size", "16x16"], None),
    ("render into a missing folder", ["render", "{MR}", "-o", "{D}/no/such/x.png", "--size", "16x16"], None),
    ("render a missing input", ["render", "{D}/nope.mha", "-o", "{D}/x.png"], None),
    ("render --size 0x10", ["render", "{MR}", "-o", "{D}/x.png", "--size", "0x10"], None),
    ("render --size abc", ["render", "{MR}", "-o", "{D}/x.png", "--size", "abc"], None),
    ("render --background 2,0,0", ["render", "{MR}", "-o", "{D}/x.png", "--size", "16x16", "--background", "2,0,0"], None),
    ("render --clip-plane 1,2", ["render", "{MR}", "-o", "{D}/x.png", "--clip-plane", "1,2"], None),
    ("render --blend nope", ["render", "{MR}", "-o", "{D}/x.png", "--blend", "nope"], None),
    ("render --labels missing", ["render", "{MR}", "-o", "{D}/x.png", "--labels", "{D}/none.txt"], None),
    ("render a FIFO", ["render", "{D}/fifo2.mha", "-o", "{D}/x.png"], None),
    ("view --port 99999", ["view", "{MR}", "--port", "99999", "--no-browser"], None),
    ("info of a text file", ["info", "{D}/text.mha"], None),
    ("turntable -o x.txt", ["turntable", "{MR}", "-o", "{D}/x.txt", "--frames", "2", "--size", "16x16"], None),
    ("export mesh --iso nan", ["export", "mesh", "{MR}", "-o", "{D}/m.stl", "--iso", "nan"], None),
    ("render --scene with bad JSON", ["render", "--scene", "{D}/bad_scene.json", "-o", "{D}/keep2.png"], "keep2.png"),
]


def _classify_api(code: str, workdir: str, timeout: float) -> Tuple[str, str]:
    body = PRELUDE + "try:\n" + textwrap.indent(code, "    ") + textwrap.dedent("""
    except VoxrayError as exc:
        msg = str(exc).strip()
        print("CLEAR" if msg and "\\n" not in msg else "MULTILINE", msg.encode("utf-8", "replace").decode()[:200])
    except FileNotFoundError as exc:
        print("CLEAR", f"FileNotFoundError: {exc.filename}")
    except Warning as exc:
        print("CLEAR", f"warning: {str(exc)[:180]}")
    except BaseException as exc:
        print("CRASH", type(exc).__name__, str(exc)[:200])
    else:
        print("ACCEPTED")
    """)
    try:
        proc = subprocess.run([sys.executable, "-c", body, workdir], capture_output=True, text=True, errors="replace",
                              timeout=timeout, env=dict(os.environ, RUST_BACKTRACE="0"))
    except subprocess.TimeoutExpired:
        return "hang", f"no answer in {timeout:.0f} s"
    out = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not out:
        return "crash", f"exit {proc.returncode}: {proc.stderr.strip()[-200:]}"
    word, _, detail = out[-1].partition(" ")
    return {"CLEAR": "clear", "ACCEPTED": "accepted"}.get(word, "crash"), detail


def _classify_cli(args: List[str], keep: str, workdir: str, timeout: float) -> Tuple[str, str]:
    args = [a.replace("{D}", workdir).replace("{MR}", MR) for a in args]
    before = None
    if keep:
        path = Path(workdir, keep)
        path.write_bytes(b"the user's previous file")
        before = path.read_bytes()
    try:
        proc = subprocess.run([sys.executable, "-m", "voxray.cli", *args], capture_output=True, text=True,
                              errors="replace", timeout=timeout, env=dict(os.environ, RUST_BACKTRACE="0"))
    except subprocess.TimeoutExpired:
        return "hang", f"no answer in {timeout:.0f} s"
    err = proc.stderr.strip()
    if keep and proc.returncode != 0 and Path(workdir, keep).read_bytes() != before:
        return "data loss", f"{keep} changed by a failed command"
    if "Traceback" in err or proc.returncode not in (0, 2):
        return "crash", f"exit {proc.returncode}: {err[-200:]}"
    if proc.returncode == 0:
        return "accepted", ""
    lines = err.splitlines()
    return ("clear" if len(lines) == 1 and lines[0].startswith("error:") else "crash"), err[:200]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--timeout", type=float, default=30.0)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="voxray-abuse-") as d:
        os.mkfifo(os.path.join(d, "fifo2.mha"))
        Path(d, "text.mha").write_text("not an image\n")
        Path(d, "bad_scene.json").write_text("{ not json")
        for name, code in API:
            with tempfile.TemporaryDirectory(dir=d) as w:
                rows.append(("api", name, *_classify_api(code, w, args.timeout)))
                print(f"{rows[-1][2]:>9}  {name}: {rows[-1][3][:110]}", flush=True)
        for name, cli_args, keep in CLI:
            rows.append(("cli", name, *_classify_cli(cli_args, keep, d, args.timeout)))
            print(f"{rows[-1][2]:>9}  {name}: {rows[-1][3][:110]}", flush=True)
    counts = {k: sum(r[2] == k for r in rows) for k in ("clear", "accepted", "crash", "hang", "data loss")}
    print(f"\n{len(rows)} kinds: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    if args.json:
        Path(args.json).write_text(json.dumps({"counts": counts, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
