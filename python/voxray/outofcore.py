"""Output-sensitive rendering of a :class:`~voxray.multiscale.Multiscale`: per frame, each part
of the view from the level whose voxel projects to about one pixel there, and only the
chunk-aligned bricks the view can reach, through an LRU brick cache with a byte budget; then the
existing engine, on its own sample grid.

The bricks a level needs are those whose box, grown by an apron of :data:`APRON` voxels (a
trilinear sample reads the voxel after its cell; a gradient one more), meets the view frustum: a
ray stays inside the frustum, so every voxel any ray of the image reads lies in those bricks.
They are copied into a zero-filled array of the level's full shape, whose untouched pages the
operating system never allocates (they read as its shared zero page), and the engine renders
that array as it renders any volume.

**One level in view** (the common case; always with a pinned level): the samples are anchored
on the level's own box, so the image is the in-memory render of that level, bit for bit
(tested), while memory holds only the bricks in view.

**Several levels in view** (:func:`plan_bricks`: a perspective view whose depth spans levels):
the level-0 bricks in view are grouped in octree blocks, each block drawn from the level its
nearest point asks for. The frame is then a scene of one layer per level, each masked, by the
core's one mask rule (the nearest voxel's label), by a hidden owner layer that holds one voxel
per level-0 brick (the level drawing it), all sampled on the scene's one sample grid and mixed:
each sample is drawn by exactly one level, from that level's voxels (its apron bricks read, so
its interpolation is the level's own). Where two levels meet, the image changes from one
level's render to the other's, with no gap and no overlap: the seam is bounded by the levels'
own difference (tested: no pixel further from the level-0 image than the coarsest level drawn
alone is).
"""
from __future__ import annotations

import itertools
import math
import os
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .errors import VoxrayError

__all__ = ["BrickCache", "FramePlan", "BrickPlan", "plan_frame", "plan_bricks", "resident_plan", "choose_level", "visible_bricks",
           "transparent_bricks", "next_camera"]

#: Voxels around a brick that a ray inside the frustum may read for a sample outside it.
APRON = 2

Brick = Tuple[int, int, int]  # the brick's index along (z, y, x)


class BrickCache:
    """An LRU cache of bricks (numpy arrays) with a byte budget: the least recently used bricks
    are dropped when a new one would exceed it. ``misses`` counts the bricks read from the store.

    Examples
    --------
    >>> cache = BrickCache(16)
    >>> a = cache.get(("l", 0), lambda: np.zeros(8, np.uint8))
    >>> b = cache.get(("l", 1), lambda: np.zeros(8, np.uint8))
    >>> c = cache.get(("l", 2), lambda: np.zeros(8, np.uint8))  # drops ("l", 0)
    >>> cache.misses, cache.nbytes, ("l", 0) in cache
    (3, 16, False)
    """

    def __init__(self, budget: int):
        self.budget = int(budget)
        self._bricks: "OrderedDict[Any, np.ndarray]" = OrderedDict()
        self.nbytes = 0
        self.misses = 0
        # A prefetch (FrameVolumes.prefetch) fills the cache from another thread.
        self._lock = threading.RLock()

    def __contains__(self, key: Any) -> bool:
        return key in self._bricks

    def get(self, key: Any, read: Any) -> np.ndarray:
        """The brick under ``key``, from the cache (now the most recently used) or ``read()``."""
        brick = self.lookup(key)
        if brick is None:
            brick = np.ascontiguousarray(read())
            self.misses += 1
            self.put(key, brick)
        return brick

    def lookup(self, key: Any) -> Optional[np.ndarray]:
        """The brick under ``key`` (now the most recently used), or None."""
        with self._lock:
            brick = self._bricks.get(key)
            if brick is not None:
                self._bricks.move_to_end(key)
            return brick

    def take(self, key: Any) -> Optional[np.ndarray]:
        """Removes and returns the brick under ``key`` (None if absent)."""
        with self._lock:
            brick = self._bricks.pop(key, None)
            if brick is not None:
                self.nbytes -= brick.nbytes
            return brick

    def put(self, key: Any, brick: np.ndarray) -> None:
        """Keeps ``brick``, dropping the least recently used ones beyond the budget (a brick
        larger than the whole budget is not kept)."""
        with self._lock:
            if key in self._bricks:
                self.nbytes -= self._bricks.pop(key).nbytes
            while self._bricks and self.nbytes + brick.nbytes > self.budget:
                _, old = self._bricks.popitem(last=False)
                self.nbytes -= old.nbytes
            if brick.nbytes <= self.budget:
                self._bricks[key] = brick
                self.nbytes += brick.nbytes


def _frame_axes(camera: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(eye, forward, right, up) of a camera, unit vectors (the core's camera frame)."""
    eye = np.asarray(camera.position, dtype=np.float64)
    forward = np.asarray(camera.focal_point, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(camera.view_up, dtype=np.float64))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return eye, forward, right, up


def _pixel_size(camera: Any, height: int, depth: float) -> float:
    """World size of one pixel at ``depth`` in front of the camera."""
    if camera.parallel_projection:
        return 2.0 * camera.parallel_scale / height
    return 2.0 * math.tan(math.radians(camera.view_angle) / 2.0) * max(depth, 0.0) / height


def choose_level(ms: Any, camera: Any, width: int, height: int, *, lod_bias: float = 0.0) -> int:
    """The coarsest level whose smallest voxel spacing, at the nearest point of the volume, is at
    most ``2**lod_bias`` pixels (0 when even level 0's voxels are bigger): a positive bias trades
    quality for speed, a negative one samples finer than the pixels."""
    bounds = np.asarray(_level_bounds(ms.levels[0]))
    # The finest level's box as one block of plan_bricks' rule.
    return int(_wanted_levels(ms, camera, height, bounds[None, 0::2], bounds[None, 1::2], lod_bias)[0])


def _level_bounds(lv: Any) -> Tuple[float, ...]:
    out: List[float] = []
    for axis in range(3):
        n = lv.shape[2 - axis]
        out += [lv.origin[axis], lv.origin[axis] + (n - 1) * lv.spacing[axis]]
    return tuple(out)


def _brick_boxes(lv: Any) -> Tuple[List[Brick], np.ndarray]:
    """Every brick of a level (indices along z, y, x) and its voxel index box ``(z0, z1, y0, y1,
    x0, x1)``, ends exclusive."""
    counts = [-(-n // c) for n, c in zip(lv.shape, lv.chunks)]
    bricks = list(itertools.product(*(range(c) for c in counts)))
    starts = np.array(bricks, dtype=np.int64).reshape(-1, 3) * np.asarray(lv.chunks)
    ends = np.minimum(starts + np.asarray(lv.chunks), np.asarray(lv.shape))
    return bricks, np.stack([starts[:, 0], ends[:, 0], starts[:, 1], ends[:, 1], starts[:, 2], ends[:, 2]], axis=1)


def visible_bricks(lv: Any, camera: Any, width: int, height: int) -> List[Brick]:
    """The bricks of level ``lv`` whose box grown by :data:`APRON` voxels meets the view frustum
    (the half-space in front of a perspective camera, within the image's four side planes)."""
    bricks, boxes = _brick_boxes(lv)
    spacing = np.asarray(lv.spacing)[::-1]  # z, y, x
    origin = np.asarray(lv.origin)[::-1]
    lo = (np.maximum(boxes[:, 0::2] - APRON, 0)) * spacing + origin  # world z, y, x of the first voxel
    hi = (np.minimum(boxes[:, 1::2] - 1 + APRON, np.asarray(lv.shape) - 1)) * spacing + origin
    # The 8 corners of every box, world (x, y, z).
    corners = np.stack([np.stack([np.where(c[2], hi[:, 2], lo[:, 2]), np.where(c[1], hi[:, 1], lo[:, 1]),
                                  np.where(c[0], hi[:, 0], lo[:, 0])], axis=1)
                        for c in itertools.product((0, 1), repeat=3)], axis=1)  # (bricks, 8, 3)
    inside = _in_frustum(corners, camera, width, height)
    return [b for b, keep in zip(bricks, inside) if keep]


def _in_frustum(corners: np.ndarray, camera: Any, width: int, height: int) -> np.ndarray:
    """Per box (its 8 world corners, shape (boxes, 8, 3)): whether it may meet the view frustum.
    A box is outside when all its corners lie outside one plane (conservative: never misses one)."""
    eye, forward, right, up = _frame_axes(camera)
    rel = corners - eye
    depth, x, y = rel @ forward, rel @ right, rel @ up
    if camera.parallel_projection:
        half_h = camera.parallel_scale
        half_w = half_h * width / height
        planes = [x + half_w, half_w - x, y + half_h, half_h - y]
    else:
        th = math.tan(math.radians(camera.view_angle) / 2.0)
        tw = th * width / height
        planes = [depth, tw * depth + x, tw * depth - x, th * depth + y, th * depth - y]
    inside = np.ones(len(corners), dtype=bool)
    for side in planes:
        inside &= (side >= 0).any(axis=1)
    return inside


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 corners (boxes, 8, 3) of world boxes given by their (boxes, 3) lower and upper
    corners (x, y, z)."""
    return np.stack([np.where(np.array(c, dtype=bool), hi, lo) for c in itertools.product((0, 1), repeat=3)], axis=1)


@dataclass
class BrickPlan:
    """A frame whose bricks come from several levels (:func:`plan_bricks`): per level its
    :class:`FramePlan` (the bricks it reads), and the owner grid, one voxel per level-0 brick
    (z, y, x), holding ``level + 1`` of the level that draws it (0: out of view)."""

    plans: Dict[int, FramePlan]
    owner: np.ndarray
    #: The octree's leaves: a block of level-0 bricks (z0, z1, y0, y1, x0, x1) and its level.
    leaves: List[Tuple[np.ndarray, int]]
    view: Tuple[Any, int, int]  # camera, width, height

    @property
    def levels(self) -> List[int]:
        return sorted(self.plans)

    @property
    def nbytes(self) -> int:
        return sum(p.nbytes for p in self.plans.values())

    @property
    def held_bytes(self) -> int:
        return sum(p.held_bytes for p in self.plans.values())


def _wanted_levels(ms: Any, camera: Any, height: int, lo: np.ndarray, hi: np.ndarray, lod_bias: float) -> np.ndarray:
    """Per world box (x, y, z corners ``lo``, ``hi``): the coarsest level whose smallest voxel
    spacing, at the box's nearest point in front of the camera, is at most ``2**lod_bias`` pixels
    (:func:`choose_level`'s rule, box by box)."""
    eye, forward, _, _ = _frame_axes(camera)
    if camera.parallel_projection:
        depth = np.zeros(len(lo))
    else:
        depth = np.maximum((_box_corners(lo, hi) - eye) @ forward, 0.0).min(axis=1)
        depth[np.all((eye >= lo) & (eye <= hi), axis=1)] = 0.0
    if camera.parallel_projection:
        pixel = np.full(len(lo), _pixel_size(camera, height, 0.0))
    else:  # _pixel_size for every depth at once
        pixel = 2.0 * math.tan(math.radians(camera.view_angle) / 2.0) * np.maximum(depth, 0.0) / height
    pixel = pixel * 2.0 ** float(lod_bias)
    wanted = np.zeros(len(lo), dtype=np.int64)
    for lv in ms.levels:
        wanted[min(lv.spacing) <= pixel * (1 + 1e-9)] = lv.index
    return wanted


def plan_bricks(ms: Any, camera: Any, width: int, height: int, *, lod_bias: float = 0.0) -> BrickPlan:
    """Each part of the view at its own level: the level-0 bricks in view, in blocks of an
    octree over them, each block at the level :func:`choose_level`'s rule gives its nearest
    point (so near bricks are drawn fine and far ones coarse), and per level the bricks of that
    level the blocks it draws need (their boxes grown by :data:`APRON` voxels of that level).

    A block is split (in halves along every axis longer than one brick) until it is one brick
    or no larger than one brick of its level, so the work follows the bricks in view, not the
    volume's size."""
    fine = ms.levels[0]
    counts = np.array([-(-n // c) for n, c in zip(fine.shape, fine.chunks)])  # z, y, x
    chunk0 = np.asarray(fine.chunks)[::-1] * np.asarray(fine.spacing)  # world size of a level-0 brick, x, y, z
    # How many level-0 bricks a brick of each level spans (its smallest extent).
    span = [float(np.min(np.asarray(lv.chunks)[::-1] * np.asarray(lv.spacing) / chunk0)) for lv in ms.levels]
    origin0, spacing0 = np.asarray(fine.origin), np.asarray(fine.spacing)
    last0 = (np.asarray(fine.shape)[::-1] - 1)  # x, y, z index of the last voxel
    blocks = np.array([[0, counts[0], 0, counts[1], 0, counts[2]]], dtype=np.int64)  # z0, z1, y0, y1, x0, x1
    leaves: List[Tuple[np.ndarray, int]] = []
    while len(blocks):
        b_lo = blocks[:, [4, 2, 0]] * np.asarray(fine.chunks)[::-1]  # first voxel, x, y, z
        b_hi = np.minimum(blocks[:, [5, 3, 1]] * np.asarray(fine.chunks)[::-1] - 1, last0)
        lo, hi = origin0 + (b_lo - APRON).clip(0) * spacing0, origin0 + np.minimum(b_hi + APRON, last0) * spacing0
        keep = _in_frustum(_box_corners(lo, hi), camera, width, height)
        blocks, lo, hi = blocks[keep], lo[keep], hi[keep]
        if not len(blocks):
            break
        wanted = _wanted_levels(ms, camera, height, lo, hi, lod_bias)
        extent = np.stack([blocks[:, 1] - blocks[:, 0], blocks[:, 3] - blocks[:, 2], blocks[:, 5] - blocks[:, 4]], axis=1)
        done = (extent.max(axis=1) <= 1) | (extent.max(axis=1) <= np.maximum(1.0, np.asarray(span)[wanted]))
        for block, level in zip(blocks[done], wanted[done]):
            leaves.append((block, int(level)))
        children = []
        for block, ext in zip(blocks[~done], extent[~done]):
            cuts = [[(block[2 * a], block[2 * a + 1])] if ext[a] <= 1 else
                    [(block[2 * a], block[2 * a] + ext[a] // 2), (block[2 * a] + ext[a] // 2, block[2 * a + 1])]
                    for a in range(3)]
            children += [[z[0], z[1], y[0], y[1], x[0], x[1]] for z in cuts[0] for y in cuts[1] for x in cuts[2]]
        blocks = np.array(children, dtype=np.int64).reshape(-1, 6)
    return _brick_plan(ms, leaves, (camera, width, height))


def _leaves_bricks(ms: Any, blocks: np.ndarray, level: int, view: Tuple[Any, int, int]) -> Tuple[np.ndarray, np.ndarray]:
    """The bricks of ``level`` that drawing each level-0 block of ``blocks`` (leaves, 6) in
    ``view`` (camera, width, height) reads: those whose box, grown by the level's :data:`APRON`,
    meets both the block's box (a sample in the block reads voxels within the apron of it) and
    the frustum (as :func:`visible_bricks` asks).

    Returns ``(leaf, bricks)``: for each (leaf, brick) pair the leaf's row in ``blocks`` and the
    brick (z, y, x), so that one call serves every leaf of a level (the octree has ~10^4 leaves in
    a close view; a call per leaf cost most of the plan)."""
    fine, lv = ms.levels[0], ms.levels[level]
    blocks = np.asarray(blocks, dtype=np.int64).reshape(-1, 6)
    origin0, spacing0 = np.asarray(fine.origin), np.asarray(fine.spacing)
    chunks0, last0 = np.asarray(fine.chunks)[::-1], np.asarray(fine.shape)[::-1] - 1
    first = origin0 + (blocks[:, [4, 2, 0]] * chunks0 - 0.5) * spacing0  # world x, y, z
    end = origin0 + (np.minimum(blocks[:, [5, 3, 1]] * chunks0, last0 + 1) - 0.5) * spacing0
    i0 = np.floor((first - np.asarray(lv.origin)) / np.asarray(lv.spacing)) - APRON
    i1 = np.ceil((end - np.asarray(lv.origin)) / np.asarray(lv.spacing)) + APRON
    shape_xyz, chunks_xyz = np.asarray(lv.shape)[::-1], np.asarray(lv.chunks)[::-1]
    b0 = (np.clip(i0, 0, shape_xyz - 1) // chunks_xyz).astype(np.int64)[:, ::-1]  # z, y, x
    b1 = (np.clip(i1, 0, shape_xyz - 1) // chunks_xyz).astype(np.int64)[:, ::-1]
    # Every leaf's brick range, enumerated by offsets within the largest range (ranges are a few
    # bricks wide: a leaf is no larger than a brick of its level, plus the apron).
    widths = b1 - b0 + 1
    offsets = np.stack(np.meshgrid(*(np.arange(w) for w in widths.max(axis=0, initial=1)), indexing="ij"),
                       axis=-1).reshape(-1, 3)
    inside_range = np.all(offsets[None, :, :] < widths[:, None, :], axis=2)  # (leaves, offsets)
    leaf, which = np.nonzero(inside_range)
    bricks = b0[leaf] + offsets[which]
    # The frustum test depends on the brick only: once per distinct brick.
    unique, back = _unique_bricks(lv, bricks)
    starts = unique * np.asarray(lv.chunks)  # z, y, x
    ends = np.minimum(starts + np.asarray(lv.chunks), np.asarray(lv.shape)) - 1
    spacing, origin = np.asarray(lv.spacing), np.asarray(lv.origin)
    lo = np.maximum(starts[:, ::-1] - APRON, 0) * spacing + origin
    hi = np.minimum(ends[:, ::-1] + APRON, shape_xyz - 1) * spacing + origin
    inside = _in_frustum(_box_corners(lo, hi), *view)
    keep = inside[np.asarray(back).reshape(-1)]
    return leaf[keep], bricks[keep]


def _unique_bricks(lv: Any, bricks: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """The distinct bricks (z, y, x) of ``bricks`` in lexicographic order, and each row's index
    into them (``np.unique(axis=0)``'s result, through one integer key per brick: the row sort
    of ``axis=0`` is several times slower)."""
    counts = np.array([-(-n // c) for n, c in zip(lv.shape, lv.chunks)], dtype=np.int64)
    bricks = np.asarray(bricks, dtype=np.int64).reshape(-1, 3)
    keys, back = np.unique(np.ravel_multi_index(bricks.T, counts), return_inverse=True)
    return np.stack(np.unravel_index(keys, counts), axis=1).astype(np.int64), np.asarray(back).reshape(-1)


def _brick_plan(ms: Any, leaves: Sequence[Tuple[np.ndarray, int]], view: Tuple[Any, int, int]) -> BrickPlan:
    """The plan of octree leaves (a level-0 block and the level drawing it) in ``view``."""
    fine = ms.levels[0]
    owner = np.zeros(tuple(-(-n // c) for n, c in zip(fine.shape, fine.chunks)), dtype=np.uint8)
    by_level: Dict[int, List[np.ndarray]] = {}
    for block, level in leaves:
        owner[block[0]:block[1], block[2]:block[3], block[4]:block[5]] = level + 1
        by_level.setdefault(int(level), []).append(block)
    plans = {}
    for level, blocks in by_level.items():
        lv = ms.levels[level]
        _, bricks = _leaves_bricks(ms, np.array(blocks), level, view)
        ordered = [tuple(int(i) for i in b) for b in _unique_bricks(lv, bricks)[0]]  # sorted, distinct
        plans[level] = FramePlan(level=level, bricks=ordered, nbytes=sum(_brick_bytes(lv, b) for b in ordered),
                                 held_bytes=_held_bytes(lv, ordered))
    return BrickPlan(plans=plans, owner=owner, leaves=list(leaves), view=view)


def resident_plan(ms: Any, plan: BrickPlan, resident: Any) -> Tuple[BrickPlan, int]:
    """``plan`` drawn from what is in memory now: each leaf from its own level where all the
    bricks it reads are ``resident(level, brick)``, else from the finest coarser level whose
    bricks are (the coarsest level if none is: a store's coarsest level is one brick or a few),
    never a hole. Returns that plan and how many of ``plan``'s bricks are not resident (what a
    read-ahead fetches before the frame is drawn again at full quality)."""
    missing = sum(1 for level, p in plan.plans.items() for b in p.bricks if not resident(level, b))
    if not missing:
        return plan, 0
    coarsest = len(ms.levels) - 1
    chosen = np.full(len(plan.leaves), -1, dtype=np.int64)
    wanted = np.array([level for _, level in plan.leaves], dtype=np.int64)
    blocks = np.array([block for block, _ in plan.leaves], dtype=np.int64).reshape(-1, 6)
    for candidate in range(int(wanted.min(initial=coarsest)), coarsest + 1):
        open_ = np.nonzero((chosen < 0) & (wanted <= candidate))[0]
        if not len(open_):
            continue
        if candidate == coarsest:
            chosen[open_] = candidate
            break
        leaf, bricks = _leaves_bricks(ms, blocks[open_], candidate, plan.view)
        unique, back = _unique_bricks(ms.levels[candidate], bricks)
        absent = np.array([not resident(candidate, tuple(int(i) for i in b)) for b in unique], dtype=bool)
        lacking = np.bincount(leaf[absent[np.asarray(back).reshape(-1)]], minlength=len(open_)) > 0
        chosen[open_[~lacking]] = candidate
    leaves = [(block, int(level)) for (block, _), level in zip(plan.leaves, chosen)]
    return _brick_plan(ms, leaves, plan.view), missing


def next_camera(previous: Any, current: Any) -> Any:
    """The camera one more step along the motion from ``previous`` to ``current``: the focal
    point moved on by the same offset, the eye turned about it by the same rotation and its
    distance scaled by the same ratio (a dolly), the view up turned alike. The rotation is the
    one taking ``previous``'s camera frame (view direction, view up) to ``current``'s, so an
    orbit (azimuth, elevation, roll, in any mix) stays the same orbit. What a prefetch reads the
    bricks of while the user moves the camera.

    Examples
    --------
    >>> from voxray import Camera
    >>> a, b, c = Camera(), Camera(), Camera()
    >>> for cam, step in ((a, 0), (b, 1), (c, 2)):
    ...     cam.elevation(10); cam.orthogonalize_view_up(); cam.azimuth(25 * step)
    >>> bool(np.allclose(next_camera(a, b).position, c.position))
    True
    """
    def frame(cam: Any) -> Tuple[np.ndarray, float]:
        back = np.asarray(cam.position, float) - np.asarray(cam.focal_point, float)
        distance = float(np.linalg.norm(back))
        w = back / distance
        up = np.asarray(cam.view_up, float)
        u = up - w * float(np.dot(up, w))
        u /= np.linalg.norm(u)
        return np.stack([w, u, np.cross(w, u)], axis=1), distance

    (b0, d0), (b1, d1) = frame(previous), frame(current)
    turn = b1 @ b0.T  # the rotation taking the previous frame to the current one
    f0, f1 = np.asarray(previous.focal_point, float), np.asarray(current.focal_point, float)
    focal = f1 + (f1 - f0)
    eye = focal + turn @ (np.asarray(current.position, float) - f1) * (d1 / d0)
    nxt = current.copy()
    nxt.position, nxt.focal_point = tuple(map(float, eye)), tuple(map(float, focal))
    nxt.view_up = tuple(map(float, turn @ np.asarray(current.view_up, float)))
    return nxt


@dataclass
class FramePlan:
    """What one frame of a Multiscale draws: the level and the bricks in view."""

    level: int
    bricks: List[Brick]
    nbytes: int  # of the bricks in view, per channel
    #: The memory the frame's array of the level holds for them, per channel
    #: (:func:`_held_bytes`; at least ``nbytes``): what the budget counts.
    held_bytes: int = 0


def plan_frame(ms: Any, camera: Any, width: int, height: int, *, level: Optional[int] = None,
               lod_bias: float = 0.0, channels: int = 1) -> FramePlan:
    """The level (``level``, the Multiscale's pinned one, else :func:`choose_level`, made coarser
    until the bricks in view fit half of ``memory_limit``) and its bricks in view."""
    pinned = level if level is not None else ms.level
    chosen = ms._level(pinned) if pinned is not None else choose_level(ms, camera, width, height, lod_bias=lod_bias)
    budget = ms.memory_limit // 2  # the other half holds the brick cache
    while True:
        lv = ms.levels[chosen]
        bricks = visible_bricks(lv, camera, width, height)
        nbytes = sum(_brick_bytes(lv, b) for b in bricks)
        held = _held_bytes(lv, bricks)
        if held * channels <= budget or (pinned is None and chosen == len(ms.levels) - 1):
            break
        if pinned is not None:
            raise VoxrayError(f"{ms.source}: level {chosen} needs {held * channels} bytes of memory for its bricks in view, "
                              f"more than half of memory_limit={ms.memory_limit} bytes; pick a coarser level or raise "
                              "memory_limit")
        chosen += 1
    if held * channels > budget:
        raise VoxrayError(f"{ms.source}: even level {chosen} needs {held * channels} bytes of memory for its bricks in "
                          f"view, more than half of memory_limit={ms.memory_limit} bytes; raise memory_limit")
    return FramePlan(level=chosen, bricks=bricks, nbytes=nbytes, held_bytes=held)


def _neighbourhood_ranges(ranges: np.ndarray) -> np.ndarray:
    """Per brick, the (min, max) over the brick and its 26 neighbours (those inside the level)."""
    lo = np.pad(ranges[..., 0], 1, constant_values=np.inf)
    hi = np.pad(ranges[..., 1], 1, constant_values=-np.inf)
    out = np.empty_like(ranges)
    out[..., 0], out[..., 1] = np.inf, -np.inf
    nz, ny, nx = ranges.shape[:3]
    for dz, dy, dx in itertools.product(range(3), repeat=3):
        np.minimum(out[..., 0], lo[dz:dz + nz, dy:dy + ny, dx:dx + nx], out=out[..., 0])
        np.maximum(out[..., 1], hi[dz:dz + nz, dy:dy + ny, dx:dx + nx], out=out[..., 1])
    return out


def transparent_bricks(ms: Any, plan: FramePlan, drawing: Dict[str, Any]) -> Dict[Brick, float]:
    """The bricks in view that need not be read: per brick, the value to fill it with instead.

    A brick is left unread when its store gives value ranges (``ms.brick_ranges``) and the
    colouring gives no opacity to any value between the smallest and the largest of the brick
    and its 26 neighbours (as the renderer's lookup table decides). Every sample that reads one
    of its voxels, by trilinear interpolation or a gradient's differences, lies within two
    voxels of it, so all the voxels it reads lie in those bricks: its value, the same blend of
    values in that span with the brick's voxels or with the fill (the brick's own minimum),
    draws nothing either way, and the image is the one with the brick read, bit for bit
    (tested). Only ``blend="composite"`` is skipped so (the other modes read transparent values
    too), with a colouring fixed before the voxels are read (``labels``, ``opacity`` or
    ``range``), no mask, and bricks at least 4 voxels wide (so that two voxels from a brick lie
    in its neighbours)."""
    ranges = ms.brick_ranges(plan.level)
    if ranges is None or drawing.get("blend", "composite") != "composite" or drawing.get("mask") is not None:
        return {}
    if all(drawing.get(k) is None for k in ("labels", "opacity", "range")):
        return {}
    lv = ms.levels[plan.level]
    if any(c < 4 and c < n for c, n in zip(lv.chunks, lv.shape)):
        return {}
    frames = ms._frames
    hull = frames.neighbourhoods.get(plan.level) if frames is not None else None
    if hull is None:
        hull = _neighbourhood_ranges(ranges)
        if frames is not None:
            frames.neighbourhoods[plan.level] = hull
    wanted = [b for b in plan.bricks if np.isfinite(hull[b]).all()]
    if not wanted:
        return {}
    from .layer import Layer
    from .volume import Volume

    # The colouring on a stand-in volume: the table is built from the colouring alone (and, for
    # labels, the ids' span, which any_visible is given); the stand-in holds one of the table's
    # ids, as a label layer's volume must.
    keywords = {k: v for k, v in drawing.items() if k != "mask"}
    fill = 0
    if drawing.get("labels") is not None:
        table = drawing["labels"]
        info = np.iinfo(lv.dtype) if lv.dtype.kind in "iu" else None
        ids = [i for i in table.labels() if i != table._background and (info is None or info.min <= i <= info.max)]
        if not ids:
            return {}
        fill = ids[0]
    probe = Layer(Volume(np.full((2, 2, 2), fill, dtype=lv.dtype)), **keywords)
    visible = probe._layer.any_visible([tuple(hull[b]) for b in wanted])
    return {b: float(ranges[b][0]) for b, seen in zip(wanted, visible) if not seen}


def _brick_bytes(lv: Any, brick: Brick) -> int:
    n = 1
    for b, c, size in zip(brick, lv.chunks, lv.shape):
        n *= min(c, size - b * c)
    return n * lv.dtype.itemsize


def _brick_slices(lv: Any, brick: Brick, start: Sequence[int] = (0, 0, 0)) -> Tuple[slice, ...]:
    """Where ``brick`` lies in an array of level ``lv`` whose first voxel is ``start`` (z, y, x)."""
    return tuple(slice(b * c - s, min((b + 1) * c, n) - s) for b, c, n, s in zip(brick, lv.chunks, lv.shape, start))


def _full_level_limit() -> int:
    """The largest level a frame holds in an array of the level's full shape (its untouched pages
    are never allocated, but the operating system refuses to reserve more than about its memory
    at once): a quarter of the machine's memory."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 4
    except (ValueError, OSError, AttributeError):
        return 4 << 30


#: See :func:`_full_level_limit` (a module attribute, so that tests can lower it).
FULL_LEVEL_BYTES = _full_level_limit()


def _held_bytes(lv: Any, bricks: Sequence[Brick]) -> int:
    """The memory a frame's array of level ``lv`` (:func:`_window`) holds once ``bricks`` are
    written into it. The array is z-y-x in the window's full width, so a brick's rows are
    strided: writing it touches every page of its rows across the whole width, and the bricks
    side by side along x share those pages. Counted as the distinct (z, y) brick rows times the
    bytes of their slab across the window, at most the window's size."""
    if not len(bricks):
        return 0
    first, shape = _window(lv, bricks)
    b = np.asarray(bricks, dtype=np.int64).reshape(-1, 3)
    chunks, full = np.asarray(lv.chunks), np.asarray(lv.shape)
    rows = np.unique(b[:, :2], axis=0)
    dz = np.minimum((rows[:, 0] + 1) * chunks[0], full[0]) - rows[:, 0] * chunks[0]
    dy = np.minimum((rows[:, 1] + 1) * chunks[1], full[1]) - rows[:, 1] * chunks[1]
    row_bytes = int(shape[2]) * np.dtype(lv.dtype).itemsize
    held = int((dz * dy).sum()) * row_bytes
    return max(min(held, int(np.prod(shape)) * np.dtype(lv.dtype).itemsize), sum(_brick_bytes(lv, x) for x in bricks))


def _window(lv: Any, bricks: Sequence[Brick]) -> Tuple[Tuple[int, ...], Tuple[int, ...]]:
    """The (start, shape) in voxels (z, y, x) of a frame's array of level ``lv`` holding
    ``bricks``: the level's full shape, else, for a level larger than :data:`FULL_LEVEL_BYTES`,
    the bricks' bounding box."""
    if lv.nbytes <= FULL_LEVEL_BYTES or not bricks:
        return (0, 0, 0), tuple(lv.shape)
    b = np.asarray(bricks, dtype=np.int64)
    chunks, shape = np.asarray(lv.chunks), np.asarray(lv.shape)
    start = b.min(axis=0) * chunks
    stop = np.minimum((b.max(axis=0) + 1) * chunks, shape)
    return tuple(int(v) for v in start), tuple(int(v) for v in stop - start)


class FrameVolumes:
    """The arrays a Multiscale's frames render: per (level, channel) a zero-filled array of the
    level's shape holding the bricks in view, kept while the next frame needs the same bricks
    (then its :class:`voxray.Volume`, with its skip grids, is reused as it is), and the brick
    cache of bricks that left the view, which spares re-reading them when they come back.

    A brick is held once: in the frame's array while in view (the next frame copies it from
    there), in the cache once out of view. While one frame gives way to the next, the bricks the
    next keeps are copied out of the last frame's array and that array is dropped before the new
    one is made, so memory peaks at the new frame's array, the bricks it keeps (compact) and the
    cache, not at two frames' arrays."""

    #: Bricks read from the store per Dask computation: enough to keep the threads busy, few
    #: enough that the blocks waiting to be copied stay a small part of the frame.
    BATCH = 32

    def __init__(self, ms: Any):
        self.ms = ms
        self.cache = BrickCache(ms.memory_limit // 2)
        # Per (level, channel): the bricks read into the frame's array, the bricks filled instead
        # (brick -> fill value), the Volume.
        self._frames: Dict[Tuple[int, int], Tuple[frozenset, Dict[Brick, float], Any]] = {}
        # Per (level, channel): bricks taken out of a dropped frame array for the next one.
        self._carried: Dict[Tuple[int, int], Dict[Brick, np.ndarray]] = {}
        self.neighbourhoods: Dict[int, np.ndarray] = {}  # per level: _neighbourhood_ranges
        self.last_reads = 0  # bricks read from the store by the last frame
        self.last_skipped = 0  # bricks in view the last frame filled instead of reading
        self.prefetched = 0  # bricks read ahead of a frame into the cache (prefetch), in all
        # A frame holds it throughout; a prefetch only while it looks at or fills the cache, so it
        # never delays a frame by its reads.
        self._lock = threading.RLock()

    def keep_levels(self, levels: set) -> None:
        """Moves the bricks of the frames of other levels into the cache and drops their arrays."""
        with self._lock:
            self._keep_levels(levels)

    def _keep_levels(self, levels: set) -> None:
        for key in [k for k in self._frames if k[0] not in levels]:
            held, _, vol, start = self._frames.pop(key)
            lv = self.ms.levels[key[0]]
            for brick in held:
                self.cache.put(key + (brick,), vol.stored_array[_brick_slices(lv, brick, start)].copy())

    def release(self, plans: Dict[int, FramePlan], channels: Sequence[int]) -> None:
        """Before a frame of ``plans`` (per level) is built: every last frame's array that it does
        not reuse as it is gives up its bricks (those the new frame keeps copied out compactly,
        the others into the cache) and is dropped, so that no old array is held while the new
        ones are made."""
        with self._lock:
            for key, bricks in self._carried.items():  # left by a frame that failed: into the cache
                for brick, block in bricks.items():
                    self.cache.put(key + (brick,), block)
            self._carried.clear()
            self._keep_levels(set(plans))
            for key in list(self._frames):
                level, channel = key
                held, filled, _, _ = self._frames[key]
                if channel in channels and set(held) | set(filled) != set(plans[level].bricks):
                    self._carry_out(key, set(plans[level].bricks))

    def _carry_out(self, key: Tuple[int, int], wanted: set) -> None:
        """Drops the frame's array of ``key``: its bricks in ``wanted`` go to ``_carried`` (for
        the next :meth:`volume` of that key), the others into the cache."""
        held, _, vol, before = self._frames.pop(key)
        lv, previous = self.ms.levels[key[0]], vol.stored_array
        carried = self._carried.setdefault(key, {})
        for brick in held:
            block = previous[_brick_slices(lv, brick, before)].copy()
            if brick in wanted:
                carried[brick] = block
            else:  # out of view now: into the cache
                self.cache.put(key + (brick,), block)

    def resident(self, level: int, brick: Brick, channels: Sequence[int]) -> bool:
        """Whether ``brick`` of ``level`` is in memory for every channel in ``channels``: in the
        last frame's array of that level, or in the cache."""
        with self._lock:
            for c in channels:
                kept = self._frames.get((level, c))
                if not ((kept is not None and (brick in kept[0] or brick in kept[1])) or (level, c, brick) in self.cache):
                    return False
            return True

    def prefetch(self, plan: FramePlan, channel: int, *, skip: Optional[Dict[Brick, float]] = None) -> int:
        """Reads into the cache the bricks of ``plan`` that neither the frame's array nor the cache
        holds (but those in ``skip``), at most half the cache's budget; returns how many it read.
        A later frame of that plan then reads nothing from the store."""
        import dask

        from .multiscale import _network_errors, dask_scheduler

        key = (plan.level, channel)
        lv = self.ms.levels[plan.level]
        with self._lock:
            kept = self._frames.get(key)
            held = kept[0] if kept is not None else frozenset()
            wanted = [b for b in plan.bricks if b not in held and b not in (skip or {}) and key + (b,) not in self.cache]
        budget, chosen = self.cache.budget // 2, []
        for brick in wanted:
            budget -= _brick_bytes(lv, brick)
            if budget < 0:
                break
            chosen.append(brick)
        lazy = self.ms.array(plan.level, channel=channel)
        with _network_errors(f"{self.ms.source} level {plan.level}"):
            for start in range(0, len(chosen), self.BATCH):
                part = chosen[start:start + self.BATCH]
                blocks = dask.compute(*[lazy[_brick_slices(lv, b)] for b in part], **dask_scheduler())
                with self._lock:
                    for brick, block in zip(part, blocks):
                        self.cache.put(key + (brick,), np.ascontiguousarray(block))
        with self._lock:
            self.prefetched += len(chosen)
        return len(chosen)

    def volume(self, plan: FramePlan, channel: int, *, skip: Optional[Dict[Brick, float]] = None) -> Any:
        """The frame's Volume of one channel: the bricks in view read (from the last frame's
        array, the cache, else the store), but those in ``skip`` (see
        :func:`transparent_bricks`) that would need a read, which are filled with their value."""
        with self._lock:
            return self._volume(plan, channel, skip=skip)

    def _volume(self, plan: FramePlan, channel: int, *, skip: Optional[Dict[Brick, float]] = None) -> Any:
        from .multiscale import _network_errors, dask_scheduler
        from .volume import Volume

        skip = skip or {}
        key = (plan.level, channel)
        kept = self._frames.get(key)
        if kept is not None and set(kept[0]) | set(kept[1]) == set(plan.bricks) and \
                all(skip.get(b) == v for b, v in kept[1].items()):
            self.last_skipped += len(kept[1])
            return kept[2]
        lv = self.ms.levels[plan.level]
        lazy = self.ms.array(plan.level, channel=channel)
        # The last frame's bricks are taken out of its array (those still in view, compactly;
        # the others into the cache) and the array dropped before the new one is made: the two
        # arrays, each touching the pages of its bricks' rows across its width, never coexist.
        # (A frame's release() has done this for every level already.)
        if key in self._frames:
            self._carry_out(key, set(plan.bricks))
        carried = self._carried.pop(key, {})
        first, shape = _window(lv, plan.bricks)
        voxels = np.zeros(shape, dtype=lv.dtype)
        missing = []
        read = set()
        filled: Dict[Brick, float] = {}
        for brick in plan.bricks:
            where = _brick_slices(lv, brick, first)
            if brick in carried:
                voxels[where] = carried.pop(brick)
                read.add(brick)
                continue
            cached = self.cache.take(key + (brick,))
            if cached is not None:
                voxels[where] = cached
                read.add(brick)
            elif brick in skip:
                filled[brick] = skip[brick]
                if skip[brick] != 0:
                    voxels[where] = skip[brick]
            else:
                missing.append((where, _brick_slices(lv, brick)))
                read.add(brick)
        self.last_skipped += len(filled)
        if missing:
            import dask

            with _network_errors(f"{self.ms.source} level {plan.level}"):
                for start in range(0, len(missing), self.BATCH):
                    part = missing[start:start + self.BATCH]
                    # One computation per batch: the store's reads (or the chunks' computations)
                    # run in parallel on dask's threads, not one round trip per brick.
                    for (where, _), block in zip(part, dask.compute(*[lazy[w] for _, w in part],
                                                                         **dask_scheduler())):
                        voxels[where] = block
            self.cache.misses += len(missing)
            self.last_reads += len(missing)
        # The GPU keeps volumes by the voxels' address (with a sparse fingerprint): a new frame's
        # array may take the freed address of the last one with other bricks filled in, so the
        # GPU's copies are dropped (a no-op without a GPU in use).
        from . import _core

        _core.forget_gpu_volumes()
        name = self.ms.name if len(self.ms.channels) == 1 else f"{self.ms.name}:{self.ms.channels[channel]}"
        # A window's array is placed at its first voxel (x, y, z in the world).
        origin = tuple(o + s * d for o, s, d in zip(lv.origin, first[::-1], lv.spacing))
        vol = Volume(voxels, spacing=lv.spacing, origin=origin, name=name)
        self._frames[key] = (frozenset(read), filled, vol, first)
        return vol
