"""Batch throughput and sort-last rendering on dask.distributed (issue 25), and a model of both
for larger clusters. Writes its inputs into a temporary folder; prints a Markdown report.

Usage::

    PYTHONPATH=python .venv/bin/python bench/on_dask.py [--volumes 24] [--n 256] [--size 256]

1. **Batch:** ``--volumes`` small volumes (32³, a still and a montage of 64² each) rendered by a
   plain loop in this process (``workers=0``), then by ``voxray.batch`` on LocalClusters of 1
   and 2 worker processes (cluster start-up timed apart): volumes per minute, and the overhead per
   task (the 1-worker batch against the loop, per row).
2. **Sort-last:** an ``--n``³ uint16 Zarr store (64³ chunks) rendered at ``--size``² by
   ``render_on_cluster`` on 1 and 2 workers in one run (the same frame: the images are checked
   equal), its time split into brick reads, rendering, compositing and the rest (scheduling,
   transfers of partials, the value-range pass), the workers' peak RSS, and the inter-worker
   bandwidth of one partial-sized array.
3. **Model:** frame time for 8, 64 and 256 workers from those parts: rendering and reads divide by
   the workers; compositing up a binary tree (what voxray does: log2 P rounds of one image
   transfer and one ``over`` each) against binary-swap / direct-send (IceT: about one image's
   bytes and pixels per worker in all, plus log2 P latencies), at the measured bandwidth and
   ``over`` rate. Each group reads and renders its own box (plus apron) only (Session 17: the
   core's partial render; before it, each group scanned a full-shape array and an ownership mask).

4. **A masked scene** (``--masked-scene``, instead of 1-3): the same volume with a uint8 label
   store on its grid, the volume hidden where the label is 2 and the label layer drawn over it
   (Session 18: the core's partial scene render, every layer's box read by its group), against
   the volume alone, on 1 and 2 workers, and the scene in this process.

``--sort-last-only`` skips part 1. The partials' transfers between workers are read from each
worker's own log of incoming transfers (``Worker.transfer_incoming_log``: durations and bytes).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

# Run as a script, this file's folder comes first on sys.path, where its own name would shadow
# the dask.distributed package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

import voxray  # noqa: E402
import voxray.io  # noqa: E402
from voxray.distributed import render_on_cluster  # noqa: E402


def _blob(n: int, size: int = 32) -> np.ndarray:
    z, y, x = np.mgrid[:size, :size, :size].astype(np.float32)
    c = size / 2 + (n % 5) - 2
    r = np.sqrt((x - c) ** 2 + (y - size / 2) ** 2 + (z - size / 2) ** 2)
    return np.clip(220 - 14 * r + n, 0, 255).astype(np.uint8)


def bench_batch(folder: Path, volumes: int) -> dict:
    from distributed import Client, LocalCluster

    rows = ["volume,cmap,views,size"]
    for n in range(volumes):
        voxray.io.write_image(folder / f"v{n:03d}.mha", _blob(n))
        rows.append(f"v{n:03d}.mha,viridis,still;montage,64x64")
    manifest = folder / "manifest.csv"
    manifest.write_text("\n".join(rows) + "\n")
    out: dict = {}
    t = time.perf_counter()
    r = voxray.batch(manifest, folder / "loop", workers=0, progress=False)
    out["loop"] = time.perf_counter() - t
    assert len(r.done) == volumes
    for workers in (1, 2):
        t = time.perf_counter()
        with LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, dashboard_address="127.0.0.1:0") as cluster, \
                Client(cluster) as client:
            client.run(lambda: __import__("voxray.batch"))  # imports, as a long-lived cluster has them
            out[f"start{workers}"] = time.perf_counter() - t
            t = time.perf_counter()
            r = voxray.batch(manifest, folder / f"dask{workers}", scheduler=client, progress=False)
            out[f"dask{workers}"] = time.perf_counter() - t
        assert len(r.done) == volumes
        for p in (folder / "loop").glob("*.png"):
            assert p.read_bytes() == (folder / f"dask{workers}" / p.name).read_bytes(), p.name
    return out


def _peak_rss_mib() -> float:
    """This process's peak resident memory since it started (VmHWM; ``ru_maxrss`` would carry the
    forking parent's peak across the exec of a spawned worker)."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM")) / 1024.0


def _incoming(dask_worker) -> list:
    """A worker's log of incoming transfers so far: (seconds, bytes) each."""
    return [(float(d.get("duration", 0.0)), int(d.get("total", 0))) for d in dask_worker.transfer_incoming_log]


def bench_sort_last(folder: Path, n: int, size: int, *, worker_memory: str = "auto", ranged: bool = False,
                    groups_per_worker: int = 2) -> dict:
    import zarr
    from distributed import Client, LocalCluster

    z, y, x = np.mgrid[:n, :n, :n].astype(np.float32) / n
    a = (30000 * (np.sin(9 * x) * np.cos(7 * y) * np.sin(5 * z) + 1)).astype(np.uint16)
    del z, y, x
    if ranged:
        # voxray convert's store: every chunk's value range, so the frame needs no range pass and
        # a worker holds one box at a time (what a volume larger than a worker's memory needs).
        from voxray.convert import convert

        store = str(convert(voxray.Volume(a), folder / "big.ome.zarr", chunks=64, levels=1))
    else:
        store = str(folder / "big.zarr")
        zarr.open_array(store, mode="w", shape=a.shape, chunks=(64, 64, 64), dtype=a.dtype)[...] = a
    kw = dict(size=(size, size), azimuth=30, elevation=20, cmap="viridis", range=(0, 60000),
              opacity=voxray.OpacityTF.ramp(20000, 60000, hi_opacity=0.05))
    results: dict = {"bytes": a.nbytes}
    vol = voxray.Volume(a)
    voxray.render(vol, backend="cpu", threads=1, **{**kw, "size": (32, 32)})
    t = time.perf_counter()
    single = voxray.render(vol, backend="cpu", threads=1, **kw)
    results["single_s"] = time.perf_counter() - t
    del vol
    images = {}
    results["worker_memory"] = worker_memory
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, dashboard_address="127.0.0.1:0",
                          memory_limit=worker_memory) as cluster, Client(cluster) as client:
            ms = voxray.open(store)
            render_on_cluster(ms, client, groups=groups_per_worker * workers, **{**kw, "size": (32, 32)})  # warm: imports, opens
            best = None
            for _ in range(3):
                before = {w: len(log) for w, log in client.run(_incoming).items()}
                img, st = render_on_cluster(ms, client, groups=groups_per_worker * workers, stats=True, **kw)
                after = client.run(_incoming)
                new = [entry for w, log in after.items() for entry in log[before.get(w, 0):]]
                st["transfer"] = sum(d for d, _ in new)
                st["transfer_mib"] = sum(b for _, b in new) / 2**20
                st["transfers"] = len(new)
                if best is None or st["total"] < best["total"]:
                    best = st
            best["rss_mib"] = max(client.run(_peak_rss_mib).values())
            if workers == 2:
                # Moving arrays from one worker to the other, as the tree moves partials: a
                # 16-byte one (the latency of a task that needs a transfer) and a 64 MiB one.
                w = list(client.scheduler_info()["workers"])
                for name, shape in (("latency_s", (1, 1, 4)), ("big_s", (2048, 2048, 4))):
                    array = client.submit(np.ones, shape, np.float32, workers=[w[0]], pure=False)
                    array.result()
                    t = time.perf_counter()
                    client.submit(lambda p: p.shape, array, workers=[w[1]], pure=False).result()
                    best[name] = time.perf_counter() - t
                best["bandwidth"] = 2048 * 2048 * 16 / max(best["big_s"] - best["latency_s"], 1e-6)
                best["transfer_s"] = best["latency_s"] + size * size * 16 / best["bandwidth"]
            results[workers] = best
            images[workers] = img.premultiplied
    results["vs_single"] = float(np.abs(images[2] - single.premultiplied).max())
    results["same_image"] = bool(np.array_equal(images[1], images[2]) or np.abs(images[1] - images[2]).max() <= 1 / 255)
    results["max_diff"] = float(np.abs(images[1] - images[2]).max())
    return results


SCENE_CASES = ("alone", "labels", "masked")


def bench_masked_scene(folder: Path, n: int, size: int, *, groups_per_worker: int = 2,
                       cases: Sequence[str] = SCENE_CASES) -> dict:
    """Frames of the volume alone (``alone``), with a label layer drawn over it (``labels``), and
    masked by that label layer too (``masked``)."""
    import zarr
    from distributed import Client, LocalCluster

    from voxray.distributed import Chunked

    z, y, x = np.mgrid[:n, :n, :n].astype(np.float32) / n
    a = (30000 * (np.sin(9 * x) * np.cos(7 * y) * np.sin(5 * z) + 1)).astype(np.uint16)
    r = np.sqrt((x - 0.5) ** 2 + (y - 0.45) ** 2 + (z - 0.55) ** 2)
    labels = ((r < 0.42).astype(np.uint8) + (r < 0.25)).astype(np.uint8)
    del z, y, x, r
    stores = []
    for name, array in (("big", a), ("labels", labels)):
        stores.append(str(folder / f"{name}.zarr"))
        zarr.open_array(stores[-1], mode="w", shape=array.shape, chunks=(64, 64, 64), dtype=array.dtype)[...] = array
    drawing = dict(cmap="viridis", range=(0, 60000), opacity=voxray.OpacityTF.ramp(20000, 60000, hi_opacity=0.05))
    table = voxray.LabelTable({2: (1.0, 0.3, 0.2)}, opacity=0.05, missing="hide")
    view = dict(size=(size, size), azimuth=30, elevation=20)
    seg = voxray.Layer(voxray.Volume(labels), labels=table)
    scene_layers = [voxray.Layer(voxray.Volume(a), **drawing, mask=voxray.Mask(seg, hide=[2])), seg]
    voxray.render(scene_layers, backend="cpu", threads=1, **{**view, "size": (32, 32)})
    t = time.perf_counter()
    single = voxray.render(scene_layers, backend="cpu", threads=1, **view)
    results: dict = {"bytes": a.nbytes + labels.nbytes, "single_s": time.perf_counter() - t}
    del scene_layers, seg
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, dashboard_address="127.0.0.1:0") \
                as cluster, Client(cluster) as client:
            every = {
                "alone": ("volume alone", [Chunked(voxray.open(stores[0]), **drawing)]),
                "labels": ("volume + label layer", [Chunked(voxray.open(stores[0]), **drawing),
                                                    Chunked(voxray.open(stores[1]), labels=table)]),
                "masked": ("volume + label layer + mask",
                           [Chunked(voxray.open(stores[0]), **drawing, mask=voxray.Mask(1, hide=[2])),
                            Chunked(voxray.open(stores[1]), labels=table)]),
            }
            for name, layers in (every[c] for c in cases):
                groups = groups_per_worker * workers
                render_on_cluster(layers, client, groups=groups, **{**view, "size": (32, 32)})  # warm
                best = None
                for _ in range(3):
                    img, st = render_on_cluster(layers, client, groups=groups, stats=True, **view)
                    if best is None or st["total"] < best["total"]:
                        best = st
                best["rss_mib"] = max(client.run(_peak_rss_mib).values())
                if name == "volume + label layer + mask":
                    best["vs_single"] = float(np.abs(img.premultiplied - single.premultiplied).max())
                results[(name, workers)] = best
    return results


def model(sl: dict, size: int) -> list:
    two = sl[2]
    pixels = size * size
    image_bytes = pixels * 16
    over_per_pixel = two["combine"] / max(1, two["groups"] - 1) / pixels
    bandwidth = two["bandwidth"]
    latency = two["latency_s"]  # a task that needs one small transfer: the per-round latency
    work = sl[1]["read"] + sl[1]["render"]  # one worker's reads and renders of the whole volume
    rows = []
    for p in (8, 64, 256):
        rounds = math.log2(p)
        tree = rounds * (image_bytes / bandwidth + pixels * over_per_pixel + latency)
        swap = 2 * image_bytes / bandwidth + pixels * over_per_pixel + rounds * latency
        rows.append((p, work / p, tree, swap))
    return rows, bandwidth, over_per_pixel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--volumes", type=int, default=24)
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--sort-last-only", action="store_true", help="skip the batch part")
    ap.add_argument("--worker-memory", default="auto", help="each worker's Dask memory_limit (e.g. 320MiB)")
    ap.add_argument("--ranged", action="store_true", help="write the store with voxray convert (chunk ranges)")
    ap.add_argument("--groups-per-worker", type=int, default=2)
    ap.add_argument("--masked-scene", action="store_true", help="only part 4: a volume masked by a label layer")
    ap.add_argument("--scene-cases", default=",".join(SCENE_CASES), help="part 4's cases: alone, labels, masked")
    args = ap.parse_args()
    unknown = set(args.scene_cases.split(",")) - set(SCENE_CASES) - {""}
    if unknown:
        ap.error(f"--scene-cases: unknown {', '.join(sorted(unknown))}; choose from {', '.join(SCENE_CASES)}")
    folder = Path(tempfile.mkdtemp(prefix="voxray-dist-"))
    try:
        if args.masked_scene:
            ms = bench_masked_scene(folder, args.n, args.size, groups_per_worker=args.groups_per_worker,
                                    cases=[c for c in args.scene_cases.split(",") if c])
            print(f"## Masked scene: {args.n}³ uint16 + uint8 labels ({ms['bytes'] / 2**20:.0f} MiB), 64³ chunks, "
                  f"{args.size}² image, {args.groups_per_worker} groups per worker\n")
            print("| scene | workers | frame s | range pass s | reads s (sum) | render s (sum) | combine s (sum) | "
                  "worker peak RSS MiB | max diff from one process |\n|---|---|---|---|---|---|---|---|---|")
            for (name, w), s in ((k, v) for k, v in ms.items() if isinstance(k, tuple)):
                diff = f"{s['vs_single']:.2g}" if "vs_single" in s else "-"
                print(f"| {name} | {w} | {s['total']:.2f} | {s['range_pass']:.2f} | {s['read']:.2f} | {s['render']:.2f} | "
                      f"{s['combine']:.3f} | {s['rss_mib']:.0f} | {diff} |")
            print(f"\nThe masked scene in this process, one thread, no Dask: {ms['single_s']:.2f} s\n")
            return
        if not args.sort_last_only:
            b = bench_batch(folder, args.volumes)
            print(f"## Batch: {args.volumes} volumes of 32³, a still and a montage (4 renders of 64²) each\n")
            print("| run | seconds | volumes/min | cluster start s |\n|---|---|---|---|")
            print(f"| plain loop (workers=0) | {b['loop']:.2f} | {60 * args.volumes / b['loop']:.0f} | - |")
            for w in (1, 2):
                print(f"| batch, {w} worker(s) | {b[f'dask{w}']:.2f} | {60 * args.volumes / b[f'dask{w}']:.0f} | "
                      f"{b[f'start{w}']:.2f} |")
            print(f"\nOverhead per task (1 worker against the loop): {(b['dask1'] - b['loop']) / args.volumes * 1000:.0f} ms\n")
        sl = bench_sort_last(folder, args.n, args.size, worker_memory=args.worker_memory, ranged=args.ranged,
                             groups_per_worker=args.groups_per_worker)
        kind = "voxray convert store (chunk ranges)" if args.ranged else "plain Zarr"
        print(f"## Sort-last: {args.n}³ uint16 ({sl['bytes'] / 2**20:.0f} MiB), 64³ chunks, {args.size}² image, "
              f"worker memory_limit {sl['worker_memory']}, {kind}, {args.groups_per_worker} groups per worker\n")
        print("| workers | groups | frame s | range pass s | reads s (sum) | render s (sum) | transfers s (sum, n, MiB) | "
              "combine s (sum) | rest s | worker peak RSS MiB |\n|---|---|---|---|---|---|---|---|---|---|")
        for w in (1, 2):
            s = sl[w]
            # Reads in the range pass are inside its wall time already.
            rest = s["total"] - s["range_pass"] - (s["read"] - s.get("range_read", 0.0) + s["render"]) / w - s["combine"]
            print(f"| {w} | {s['groups']} | {s['total']:.2f} | {s['range_pass']:.2f} | {s['read']:.2f} | "
                  f"{s['render']:.2f} | {s['transfer']:.3f} ({s['transfers']}, {s['transfer_mib']:.1f}) | "
                  f"{s['combine']:.3f} | {rest:.2f} | {s['rss_mib']:.0f} |")
        print(f"\nThe whole volume in this process, one thread, no Dask: {sl['single_s']:.2f} s (max difference "
              f"of the 2-worker image from it: {sl['vs_single']:.2g}).")
        print(f"\n1-worker / 2-worker frame time: {sl[1]['total'] / sl[2]['total']:.2f}; images equal within 1/255: "
              f"{sl['same_image']} (max {sl['max_diff']:.2g}); one {args.size}² float32 RGBA partial between the "
              f"workers: {sl[2]['transfer_s'] * 1000:.1f} ms\n")
        rows, bandwidth, over = model(sl, args.size)
        print(f"## Model ({args.size}² image, {bandwidth / 2**20:.0f} MiB/s between workers, "
              f"{sl[2]['latency_s'] * 1000:.1f} ms per round, {over * 1e9:.1f} ns per pixel and over)\n")
        print("| workers | reads+render s | tree compositing s | binary-swap / direct-send s |\n|---|---|---|---|")
        for p, work, tree, swap in rows:
            print(f"| {p} | {work:.3f} | {tree:.3f} | {swap:.3f} |")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
