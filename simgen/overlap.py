"""Field-of-view overlap of the cameras on the ground plane (``simgen overlap``).

The paper characterises a formation by projecting each robot's field of view onto the ground
plane and comparing the union of the projected areas with their sum (Industrial-circle 24.4%,
Industrial-rotation 18.4%). Its wording ("the ratio between the union and the sum") and its
numbers disagree: the formation with more overlap has the larger number, which fits
``1 - union / sum``. Both are reported, named for what they are:

- ``union_over_sum = union / sum``: 1 when no two footprints overlap, 1/N when all N coincide;
- ``overlap_ratio = 1 - union / sum``: 0 without overlap, grows with it (the paper's figures).

Footprint of a camera (:func:`ground_footprint`): the part of the plane z = 0 seen through its
image rectangle (pixel edges, ``u`` in [-0.5, W - 0.5], ``v`` in [-0.5, H - 0.5], so the
rectangle spans exactly ``fovy`` vertically). A pinhole maps the image plane to the ground by a
homography, so the rectangle's corners map to the corners of a convex ground polygon, as long as
every ray points below the horizon. Rays at or above the horizon never meet the ground, and rays
just below it meet it arbitrarily far away, so the footprint is clipped at ``max_range``: only
ground within ``max_range`` metres horizontally of the point below the camera counts (a disk,
approximated by a polygon of :data:`DISK_SEGMENTS` per quarter circle). A camera that sees no
ground (looking up, or below the plane) has an empty footprint. Polygon arithmetic is shapely's.
Under a lens (a dataset's attr ``lens``, :mod:`simgen.core.lens`) the image's edges are curves
on the plane z = 1: the rectangle is sampled at :data:`BORDER_SAMPLES` points per side, each
taken through :meth:`~simgen.core.lens.Lens.pixels_to_rays`, and the footprint is that
polygon's image on the ground (not its convex hull: barrel distortion bends the edges in).

Per frame: ``union_m2`` (area of the union), ``sum_m2`` (sum of the areas), the two ratios, and
``pairwise_iou[i][j] = |F_i & F_j| / |F_i | F_j|`` (1 on the diagonal, 0 for two empty
footprints). Every figure reported for a trajectory is the mean over its frames.

**In 3-D** (``--method depth``, a rendered dataset only): the ground plane ignores everything
that stands on it (containers, cranes, ships hide each other) and everything beyond the
footprint's clip. With the stored depth, poses and K, :func:`covisibility` measures for each
ordered pair (i, j) the share of camera i's valid pixels (depth > 0) whose scene point camera j
sees: back-projected with i's depth and pose, transformed into j's frame, in front of j,
inside its image, and passing a depth test against j's own depth at the nearest pixel
(``|z_j - depth_j| <= tolerance * z_j``; a point j sees as sky is not seen). A shard with a
lens (attr ``lens``, dataset ``distortion``; :func:`simgen.core.lens.read_lens`) is read
through it: i's pixels are back-projected along their undistorted rays
(:meth:`~simgen.core.lens.Lens.rays`) and the points projected into j with
:meth:`~simgen.core.lens.Lens.project`; a pinhole shard is read through ``K`` alone. Not symmetric:
``covis[i][j]`` is the part of i's view that j can confirm. Means over frames (frames where i
has no valid pixel are skipped); ``mean_pairwise`` is the mean off the diagonal.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.ops import unary_union

from simgen.core.checks.gate import check_dataset, reading
from simgen.core.errors import UsageError
from simgen.core.files import check_output, dataset_files, output_file
from simgen.core.flags import add_shared_argument
from simgen.core.lens import COEFFICIENT_NAMES, Lens, read_lens
from simgen.core.limits import MAX_RANGE_LIMIT
from simgen.core.shards import read_attrs
from simgen.harbour import SceneConfig, flight_area

#: Default clipping range, metres from the point below the camera: the renderer's far plane
#: (``simgen.harbour.config.ZFAR``), beyond which the data has no depth, so the footprint is
#: the ground the dataset can show. The figures depend on it when a camera sees near the
#: horizon (the default 50 deg pitch with fovy 90 puts the top row 5 deg below it): pass
#: --max-range.
DEFAULT_MAX_RANGE = 1000.0
#: Segments per quarter circle of the clipping disk: the polygon's area is within 0.02% of pi R^2.
DISK_SEGMENTS = 64
#: Under a lens, points per side of the image rectangle taken through the lens: a side's
#: curve is then within 0.01 % of the image's diagonal of its chords for any lens
#: :meth:`simgen.core.lens.Lens.check` accepts.
BORDER_SAMPLES = 64
#: ``--method depth``: relative depth tolerance of the visibility test: a point is seen by j
#: when its depth in j's frame is within this share of what j measured at its nearest pixel
#: (nearest-pixel rounding on a ground seen at 50 deg pitch changes depth by well under 5 %).
DEFAULT_DEPTH_TOLERANCE = 0.05
METHODS: tuple[str, ...] = ("ground", "depth")
#: The paper's overlap figures (Table I, "Industrial" datasets), reported beside ours.
PAPER_OVERLAP_RATIO = {"circle": 0.244, "rotation": 0.184}

EMPTY = Polygon()


# ---------------------------------------------------------------------------------------------
# One camera


def _image_rectangle(K: np.ndarray, height: int, width: int) -> np.ndarray:
    """Corners of the image rectangle on the normalised image plane z = 1, camera frame.

    Returns:
        (4, 2) float64 ``(x, y)`` of the pixel-edge corners, in order around the rectangle.
    """
    uv1 = np.array(
        [[-0.5, -0.5, 1.0], [width - 0.5, -0.5, 1.0],
         [width - 0.5, height - 0.5, 1.0], [-0.5, height - 0.5, 1.0]]
    )
    xy1 = uv1 @ np.linalg.inv(K).T  # (4, 3); z = 1 for intrinsics with last row (0, 0, 1)
    return xy1[:, :2] / xy1[:, 2:3]


def _image_border(K: np.ndarray, height: int, width: int, lens: Lens) -> np.ndarray:
    """The image rectangle's pixel-edge border seen through ``lens``: (4 S, 2) undistorted
    ``(x, y)`` on the plane z = 1, S = :data:`BORDER_SAMPLES` per side, in order around it."""
    t = np.linspace(0.0, 1.0, BORDER_SAMPLES, endpoint=False)  # (S,)
    u0, u1, v0, v1 = -0.5, width - 0.5, -0.5, height - 0.5
    uv = np.concatenate([
        np.stack([u0 + t * (u1 - u0), np.full_like(t, v0)], 1),  # top, left to right
        np.stack([np.full_like(t, u1), v0 + t * (v1 - v0)], 1),  # right, downwards
        np.stack([u1 - t * (u1 - u0), np.full_like(t, v1)], 1),  # bottom, right to left
        np.stack([np.full_like(t, u0), v1 - t * (v1 - v0)], 1),  # left, upwards
    ])  # (4 S, 2) pixels
    return lens.pixels_to_rays(uv, K)


def _half_plane(a: float, b: float, c: float, extent: float) -> Polygon:
    """The half-plane ``a x + b y <= c`` as a polygon covering the square ``|x|, |y| <= extent``."""
    n = np.array([a, b]) / math.hypot(a, b)
    c = c / math.hypot(a, b)
    foot = n * c  # closest point of the line to the origin
    along = np.array([-n[1], n[0]])
    big = 4.0 * (extent + abs(c))
    return Polygon([foot + big * along, foot - big * along,
                    foot - big * along - big * n, foot + big * along - big * n])


def ground_footprint(
    pose: np.ndarray, K: np.ndarray, height: int, width: int,
    max_range: float = DEFAULT_MAX_RANGE, lens: Lens | None = None,
) -> Polygon:
    """The part of the ground plane z = 0 a camera sees, within ``max_range``.

    A ray ``d = R [x, y, 1]`` through the normalised image point ``(x, y)`` meets the ground at
    ``c + t d`` with ``t = -c_z / d_z`` when ``d_z < 0``; its horizontal distance from the point
    below the camera is ``c_z |d_xy| / -d_z``. Since ``|d_xy| >= sqrt(1 - d_z^2)`` is not linear
    in ``(x, y)``, the image polygon is first clipped to the half-plane ``-d_z >= delta`` with
    ``delta = c_z / sqrt(c_z^2 + max_range^2)``: every ray it drops lands beyond ``max_range``,
    and the exact cut is then the disk of radius ``max_range``.

    Args:
        pose: (4, 4) camera-to-world, OpenCV axes, metres.
        K: (3, 3) intrinsics.
        height, width: image size in pixels.
        max_range: metres; ground further than this horizontally from the camera is dropped.
        lens: the camera's lens; None (or a pinhole): the image rectangle of ``K`` alone.

    Returns:
        A shapely polygon in world (x, y) metres (convex for a pinhole), empty when no ground
        is in view.
    """
    pose = np.asarray(pose, dtype=np.float64)
    R, c = pose[:3, :3], pose[:3, 3]
    cam_height = c[2]
    if cam_height <= 0.0 or max_range <= 0.0:
        return EMPTY
    curved = lens is not None and not lens.is_pinhole
    K = np.asarray(K, dtype=np.float64)
    corners = (_image_border(K, height, width, lens) if curved
               else _image_rectangle(K, height, width))  # (4 S, 2) or (4, 2)
    image = Polygon(corners)
    # d_z = r . (x, y, 1) with r the third row of R; keep -d_z >= delta.
    r = R[2]
    delta = cam_height / math.hypot(cam_height, max_range)
    if math.hypot(r[0], r[1]) < 1e-12:  # optical axis vertical: d_z = r[2] everywhere
        if -r[2] < delta:
            return EMPTY
        below = image
    else:
        extent = float(np.abs(corners).max())
        below = image.intersection(_half_plane(r[0], r[1], -r[2] - delta, extent))
    if below.is_empty or below.area == 0.0:
        return EMPTY
    if curved:
        return _curved_footprint(below, R, c, max_range)
    xy = np.asarray(below.exterior.coords)[:-1]  # (V, 2)
    d = np.column_stack([xy, np.ones(len(xy))]) @ R.T  # (V, 3) world rays
    t = -cam_height / d[:, 2]  # (V,) > 0 by the clip
    ground = c[:2] + t[:, None] * d[:, :2]  # (V, 2) metres
    footprint = shapely.convex_hull(shapely.MultiPoint(ground))  # exact: homography of convex
    disk = Point(c[0], c[1]).buffer(max_range, quad_segs=DISK_SEGMENTS)
    clipped = footprint.intersection(disk)
    return clipped if isinstance(clipped, Polygon) and clipped.area > 0.0 else EMPTY


def _curved_footprint(below, R: np.ndarray, c: np.ndarray, max_range: float) -> Polygon:
    """The ground under the part ``below`` (a polygon, or after the horizon's clip several,
    on the plane z = 1) of a lens's image: each vertex's ray met with z = 0 (a homography, so
    the polygon stays simple), clipped at ``max_range``; the largest piece if it splits."""
    parts = list(getattr(below, "geoms", [below]))
    ground_parts = []
    for part in parts:
        if not isinstance(part, Polygon) or part.area == 0.0:
            continue
        xy = np.asarray(part.exterior.coords)[:-1]  # (V, 2)
        d = np.column_stack([xy, np.ones(len(xy))]) @ R.T  # (V, 3) world rays
        t = -c[2] / d[:, 2]  # (V,) > 0 by the clip
        ground_parts.append(Polygon(c[:2] + t[:, None] * d[:, :2]))
    if not ground_parts:
        return EMPTY
    disk = Point(c[0], c[1]).buffer(max_range, quad_segs=DISK_SEGMENTS)
    clipped = unary_union(ground_parts).intersection(disk)
    if not isinstance(clipped, Polygon):
        pieces = [g for g in getattr(clipped, "geoms", []) if isinstance(g, Polygon)]
        clipped = max(pieces, key=lambda g: g.area) if pieces else EMPTY
    return clipped if clipped.area > 0.0 else EMPTY


# ---------------------------------------------------------------------------------------------
# One frame, a trajectory


@dataclass(frozen=True)
class FrameOverlap:
    """Overlap of the N footprints of one frame.

    Attributes:
        areas_m2: (N,) area of each footprint, m^2.
        union_m2: area of their union, m^2.
        sum_m2: sum of their areas, m^2.
        pairwise_iou: (N, N) intersection over union, 1 on the diagonal.
    """

    areas_m2: np.ndarray
    union_m2: float
    sum_m2: float
    pairwise_iou: np.ndarray

    @property
    def union_over_sum(self) -> float:
        """``union / sum`` (NaN when no camera sees ground)."""
        return self.union_m2 / self.sum_m2 if self.sum_m2 > 0 else float("nan")

    @property
    def overlap_ratio(self) -> float:
        """``1 - union / sum``: 0 without overlap (the paper's figure)."""
        return 1.0 - self.union_over_sum


def frame_overlap(footprints: Sequence[Polygon]) -> FrameOverlap:
    """Union, sum and pairwise IoU of one frame's footprints."""
    n = len(footprints)
    areas = np.array([p.area for p in footprints], dtype=np.float64)
    union = unary_union([p for p in footprints if not p.is_empty])
    iou = np.eye(n)
    for i in range(n):
        for j in range(i + 1, n):
            a, b = footprints[i], footprints[j]
            inter = a.intersection(b).area if a.intersects(b) else 0.0
            both = areas[i] + areas[j] - inter
            iou[i, j] = iou[j, i] = inter / both if both > 0 else 0.0
    return FrameOverlap(areas, float(union.area), float(areas.sum()), iou)


@dataclass
class OverlapResult:
    """Overlap figures of a trajectory, each the mean over its frames.

    Attributes:
        formation: the formation's name (or what the dataset's attrs say).
        frames: frames averaged over.
        cameras: N.
        max_range_m: the clipping range used.
        per_frame: the figures of every frame.
        source: where the poses came from (a dataset path, or ``"trajectory"``).
        poses: (F, N, 4, 4) the camera-to-world poses measured.
        K: (N, 3, 3) their intrinsics.
        height, width: image size in pixels.
        lens: the cameras' lens (a dataset's attr ``lens``; the pinhole for a formation).
    """

    formation: str
    frames: int
    cameras: int
    max_range_m: float
    per_frame: list[FrameOverlap] = field(repr=False)
    source: str
    poses: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    height: int
    width: int
    lens: Lens = field(default_factory=Lens)

    def footprints(self, frame: int) -> list[Polygon]:
        """The N footprints of one frame."""
        return footprints_of_frame(self.poses[frame], self.K, self.height, self.width,
                                   self.max_range_m, self.lens)

    def _mean(self, values: Sequence[float]) -> float:
        values = np.asarray(values, dtype=np.float64)
        values = values[np.isfinite(values)]
        return float(values.mean()) if values.size else float("nan")

    def to_json(self) -> dict:
        """The figures as one JSON-ready object (means over frames; NaN becomes None)."""
        fr = self.per_frame

        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else round(float(x), 6)

        iou = np.mean([f.pairwise_iou for f in fr], axis=0)
        areas = np.mean([f.areas_m2 for f in fr], axis=0)
        return {
            "formation": self.formation,
            "source": self.source,
            "frames": self.frames,
            "cameras": self.cameras,
            "max_range_m": self.max_range_m,
            "union_m2": num(self._mean([f.union_m2 for f in fr])),
            "sum_m2": num(self._mean([f.sum_m2 for f in fr])),
            "union_over_sum": num(self._mean([f.union_over_sum for f in fr])),
            "overlap_ratio": num(self._mean([f.overlap_ratio for f in fr])),
            "footprint_m2": [num(a) for a in areas],
            "pairwise_iou": [[num(x) for x in row] for row in iou],
            "paper_overlap_ratio": PAPER_OVERLAP_RATIO.get(self.formation),
            **_lens_json(self.lens),
        }


def footprints_of_frame(
    pose: np.ndarray, K: np.ndarray, height: int, width: int,
    max_range: float = DEFAULT_MAX_RANGE, lens: Lens | None = None,
) -> list[Polygon]:
    """Footprints of the N cameras of one frame.

    Args:
        pose: (N, 4, 4) camera-to-world.
        K: (N, 3, 3) intrinsics (or one (3, 3) shared by all).
        height, width: image size in pixels.
        max_range: clipping range in metres.
        lens: the cameras' lens; None: the pinhole.
    """
    K = np.broadcast_to(np.asarray(K, dtype=np.float64), (len(pose), 3, 3))
    return [ground_footprint(p, k, height, width, max_range, lens)
            for p, k in zip(pose, K, strict=True)]


def overlap_of_poses(
    poses: np.ndarray, K: np.ndarray, height: int, width: int,
    max_range: float = DEFAULT_MAX_RANGE, formation: str = "unknown", source: str = "trajectory",
    lens: Lens | None = None,
) -> OverlapResult:
    """Overlap figures of a trajectory.

    Args:
        poses: (F, N, 4, 4) camera-to-world, OpenCV axes, metres.
        K: (N, 3, 3) or (3, 3) intrinsics.
        height, width: image size in pixels.
        max_range: clipping range in metres.
        formation: name reported with the figures.
        source: where the poses came from, reported with the figures.
        lens: the cameras' lens; None: the pinhole.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 4 or poses.shape[2:] != (4, 4):
        raise ValueError(f"poses must be (F, N, 4, 4), got {poses.shape}")
    K = np.broadcast_to(np.asarray(K, dtype=np.float64), (poses.shape[1], 3, 3))
    lens = lens or Lens()
    per_frame = [frame_overlap(footprints_of_frame(p, K, height, width, max_range, lens))
                 for p in poses]
    return OverlapResult(formation, len(poses), poses.shape[1], float(max_range), per_frame,
                         source, poses, K, int(height), int(width), lens)


def read_poses(path: str | Path, verify: bool = False,
               ) -> tuple[np.ndarray, np.ndarray, dict, Lens]:
    """Poses, intrinsics and lens of a dataset directory or shard, without touching the images.

    Returns:
        poses (F, N, 4, 4), K (N, 3, 3) of the first shard, its root attributes and its lens
        (:func:`simgen.core.lens.read_lens`).
    """
    shards, _ = check_dataset(path, verify)
    poses, K, attrs, lens = [], None, {}, Lens()
    for shard in shards:
        with h5py.File(shard, "r") as f:
            for name in ("pose", "K"):
                if name not in f:
                    raise UsageError(f"{shard}: no {name!r} dataset; check it with: simgen info "
                                     f"{shard}")
            with reading(shard, "poses"):
                poses.append(f["pose"][()])
                if K is None:
                    K, attrs, lens = f["K"][()], read_attrs(f), read_lens(f)
    return np.concatenate(poses), K, attrs, lens


def overlap_of_dataset(path: str | Path, max_range: float = DEFAULT_MAX_RANGE,
                       verify: bool = False) -> OverlapResult:
    """Overlap figures of a rendered dataset (directory or one shard) from its stored poses;
    ``verify`` checks every shard's sha256 first."""
    poses, K, attrs, lens = read_poses(path, verify)
    return overlap_of_poses(poses, K, int(attrs["height"]), int(attrs["width"]), max_range,
                            formation=str(attrs.get("formation", "unknown")), source=str(path),
                            lens=lens)


def overlap_of_formation(config, area: tuple[float, float, float, float],
                         max_range: float = DEFAULT_MAX_RANGE) -> OverlapResult:
    """Overlap figures of a formation's trajectory, computed without rendering.

    Args:
        config: a :class:`simgen.formations.FormationConfig`.
        area: (xmin, xmax, ymin, ymax) flight area of the ring centre, metres.
        max_range: clipping range in metres.
    """
    from simgen.core.conventions import intrinsics
    from simgen.formations import trajectory

    poses, _ = trajectory(config, area)
    K = intrinsics(config.fovy_deg, config.height, config.width)
    return overlap_of_poses(poses, K, config.height, config.width, max_range,
                            formation=config.formation, source="trajectory")


# ---------------------------------------------------------------------------------------------
# In 3-D: co-visibility from depth


def covisibility(depth_i: np.ndarray, K_i: np.ndarray, pose_i: np.ndarray,
                 depth_j: np.ndarray, K_j: np.ndarray, pose_j: np.ndarray,
                 tolerance: float = DEFAULT_DEPTH_TOLERANCE, lens_i: Lens | None = None,
                 lens_j: Lens | None = None, rays_i: np.ndarray | None = None,
                 ) -> tuple[float, np.ndarray]:
    """The share of camera i's valid pixels whose scene point camera j sees.

    Args:
        depth_i, depth_j: (H, W) float32 metres, z-depth, 0 = invalid.
        K_i, K_j: (3, 3) intrinsics (of the distorted camera, under a lens).
        pose_i, pose_j: (4, 4) camera-to-world, OpenCV axes.
        tolerance: relative depth tolerance of the visibility test.
        lens_i, lens_j: the cameras' lenses; None (or a pinhole): ``K`` alone.
        rays_i: (H, W, 2) i's undistorted rays (``lens_i.rays(K_i, H, W)``) where the caller
            has them already; None: computed from ``lens_i``.

    Returns:
        (share, mask): the share (NaN when i has no valid pixel) and the (H, W) bool
        co-visibility mask of i's pixels.
    """
    height, width = depth_i.shape
    valid = depth_i > 0
    seen = np.zeros(depth_i.shape, dtype=bool)
    if not valid.any():
        return float("nan"), seen
    z = depth_i[valid].astype(np.float64)  # (P,)
    if rays_i is None and lens_i is not None and not lens_i.is_pinhole:
        rays_i = lens_i.rays(K_i, height, width)  # (H, W, 2)
    if rays_i is None:
        v, u = np.mgrid[0:height, 0:width].astype(np.float64)
        uv1 = np.stack([u[valid], v[valid], np.ones_like(z)], axis=-1)  # (P, 3)
        points_i = (uv1 @ np.linalg.inv(K_i).T) * z[:, None]  # (P, 3) camera i, metres
    else:
        xy1 = np.concatenate([rays_i[valid], np.ones((len(z), 1))], axis=-1)  # (P, 3), z = 1
        points_i = xy1 * z[:, None]  # (P, 3) camera i, metres
    T = np.linalg.inv(pose_j) @ pose_i  # camera i -> camera j
    points_j = points_i @ T[:3, :3].T + T[:3, 3]  # (P, 3)
    zj = points_j[:, 2]
    front = zj > 1e-6
    if lens_j is None or lens_j.is_pinhole:
        proj = points_j @ np.asarray(K_j, dtype=np.float64).T  # (P, 3)
        uj = np.rint(proj[:, 0] / np.where(front, zj, 1.0)).astype(np.int64)
        vj = np.rint(proj[:, 1] / np.where(front, zj, 1.0)).astype(np.int64)
    else:
        uv = lens_j.project(np.where(front[:, None], points_j, [0.0, 0.0, 1.0]),
                            np.asarray(K_j, dtype=np.float64))  # (P, 2), through the lens
        uv = np.clip(uv, -2.0**40, 2.0**40)  # far outside the image, still an integer
        uj, vj = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
    hj, wj = depth_j.shape
    inside = front & (uj >= 0) & (uj < wj) & (vj >= 0) & (vj < hj)
    measured = np.zeros_like(zj)
    measured[inside] = depth_j[vj[inside], uj[inside]]
    ok = inside & (measured > 0) & (np.abs(zj - measured) <= tolerance * zj)
    seen[valid] = ok
    return float(ok.mean()), seen


@dataclass
class DepthOverlapResult:
    """Co-visibility in 3-D of a dataset (:func:`covisibility` for every ordered pair).

    Attributes:
        formation: from the dataset's attrs.
        source: the dataset path.
        frames: frames averaged over.
        tolerance: the relative depth tolerance used.
        covis: (N, N) mean over frames of ``covis[i][j]`` (1 on the diagonal).
        per_frame: (F, N, N) every frame's matrix (NaN where i has no valid pixel).
        lens: the lens the depth was read through (the first shard's).
    """

    formation: str
    source: str
    frames: int
    tolerance: float
    covis: np.ndarray = field(repr=False)
    per_frame: np.ndarray = field(repr=False)
    lens: Lens = field(default_factory=Lens)

    @property
    def mean_pairwise(self) -> float:
        """The mean of ``covis`` off the diagonal."""
        n = len(self.covis)
        off = self.covis[~np.eye(n, dtype=bool)]
        off = off[np.isfinite(off)]
        return float(off.mean()) if off.size else float("nan")

    def to_json(self) -> dict:
        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else round(float(x), 6)

        return {"method": "depth", "formation": self.formation, "source": self.source,
                "frames": self.frames, "depth_tolerance": self.tolerance,
                "mean_pairwise_covisibility": num(self.mean_pairwise),
                "covisibility": [[num(x) for x in row] for row in self.covis],
                **_lens_json(self.lens)}


def _lens_json(lens: Lens) -> dict:
    """``{"lens": {"model", "distortion"}}`` of a shard with a lens; nothing for a pinhole."""
    return {} if lens.model == "pinhole" else {"lens": lens.to_json()}


def _lens_words(lens: Lens) -> str:
    """``", through its brown-conrady lens (k1 k2 p1 p2 k3 = -0.1 0.05 0 0 0)"``; empty for
    a pinhole."""
    if lens.model == "pinhole":
        return ""
    names = COEFFICIENT_NAMES[lens.model].replace("[", "").replace("]", "").split()
    coeffs = " ".join(f"{c:g}" for c in lens.distortion)
    return (f", through its {lens.model} lens ({' '.join(names[:len(lens.distortion)])} = "
            f"{coeffs})")


def depth_overlap_of_dataset(path: str | Path, tolerance: float = DEFAULT_DEPTH_TOLERANCE,
                             verify: bool = False) -> DepthOverlapResult:
    """:class:`DepthOverlapResult` of a rendered dataset (directory or one shard), read one
    frame at a time; ``verify`` checks every shard's sha256 first."""
    shards, _ = check_dataset(path, verify)
    matrices, attrs, first_lens = [], {}, None
    for shard in shards:
        with h5py.File(shard, "r") as f:
            for name in ("depth", "pose", "K"):
                if name not in f:
                    raise UsageError(f"{shard}: no {name!r} dataset; check it with: simgen "
                                     f"info {shard}")
            attrs = attrs or read_attrs(f)
            with reading(shard, "depth and poses"):
                K, poses = f["K"][()], f["pose"][()]
                lens = read_lens(f)
                first_lens = first_lens or lens
                height, width = f["depth"].shape[2:]
                # each camera's undistorted rays, once per shard (None: the pinhole's, from K)
                rays = [None if lens.is_pinhole else lens.rays(k, height, width) for k in K]
                for frame in range(poses.shape[0]):
                    depth = f["depth"][frame]  # (N, H, W)
                    n = depth.shape[0]
                    m = np.full((n, n), np.nan)
                    for i in range(n):
                        for j in range(n):
                            m[i, j] = 1.0 if i == j and (depth[i] > 0).any() else (
                                covisibility(depth[i], K[i], poses[frame, i], depth[j], K[j],
                                             poses[frame, j], tolerance, lens_i=lens,
                                             lens_j=lens, rays_i=rays[i])[0]
                                if i != j else np.nan)
                    matrices.append(m)
    per_frame = np.asarray(matrices)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: no valid pixel
        covis = np.nanmean(per_frame, axis=0)
    return DepthOverlapResult(str(attrs.get("formation", "unknown")), str(path), len(per_frame),
                              float(tolerance), covis, per_frame, first_lens or Lens())


def format_depth_table(result: DepthOverlapResult) -> str:
    """The 3-D co-visibility as a readable table."""
    j = result.to_json()
    n = len(result.covis)
    lines = [
        f"co-visibility in 3-D of {j['formation']} ({j['source']}): {j['frames']} frame(s), "
        f"depth tolerance {100 * result.tolerance:g} %{_lens_words(result.lens)}; means over "
        "frames",
        f"  mean over ordered pairs      {100 * result.mean_pairwise:5.1f}%",
        "  share of row camera's valid pixels the column camera sees:",
        "        " + "".join(f"{f'cam{i}':>7}" for i in range(n)),
    ]
    for i, row in enumerate(result.covis):
        lines.append(f"    cam{i}" + "".join(f"{x:7.3f}" for x in row))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Output


def format_table(result: OverlapResult) -> str:
    """The figures as a readable table."""
    j = result.to_json()

    def pct(x: float | None) -> str:
        return "   n/a" if x is None else f"{100 * x:5.1f}%"

    lines = [
        f"overlap of {j['formation']} ({j['source']}): {j['frames']} frame(s), "
        f"{j['cameras']} cameras, footprints clipped at {j['max_range_m']:g} m"
        f"{_lens_words(result.lens)}; means over frames",
        f"  union of footprints        {j['union_m2']:12.1f} m^2",
        f"  sum of footprints          {j['sum_m2']:12.1f} m^2",
        f"  union / sum                {pct(j['union_over_sum']):>12}",
        f"  overlap 1 - union / sum    {pct(j['overlap_ratio']):>12}"
        + (f"   (paper: {pct(j['paper_overlap_ratio']).strip()})"
           if j["paper_overlap_ratio"] is not None else ""),
        "  footprint per camera (m^2) " + " ".join(f"{a:.0f}" for a in j["footprint_m2"]),
        "  pairwise IoU:",
        "        " + "".join(f"{f'cam{i}':>7}" for i in range(j["cameras"])),
    ]
    for i, row in enumerate(j["pairwise_iou"]):
        lines.append(f"    cam{i}" + "".join(f"{x:7.3f}" for x in row))
    return "\n".join(lines)


def plot_footprints(footprints: Sequence[Polygon], poses: np.ndarray, out_png: str | Path,
                    title: str = "") -> Path:
    """Draw one frame's footprints on the ground plane, one colour per camera.

    Args:
        footprints: N polygons (world x, y metres).
        poses: (N, 4, 4) camera-to-world, for the camera positions.
        out_png: file to write.
        title: figure title.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 6.0), dpi=100)
    FigureCanvasAgg(fig)  # off-screen, no pyplot state
    ax = fig.add_subplot()
    colours = colormaps["tab10"]
    for i, (poly, pose) in enumerate(zip(footprints, poses, strict=True)):
        colour = colours(i % 10)
        if not poly.is_empty:
            x, y = poly.exterior.xy
            ax.fill(x, y, color=colour, alpha=0.25, lw=0)
            ax.plot(x, y, color=colour, lw=1.5, label=f"camera {i}: {poly.area:.0f} m$^2$")
        else:
            ax.plot([], [], color=colour, label=f"camera {i}: no ground")
        ax.plot(pose[0, 3], pose[1, 3], "^", color=colour, ms=8, mec="black")
    ax.set_aspect("equal")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    with output_file(out_png, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    return Path(out_png)


# ---------------------------------------------------------------------------------------------
# Command line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen overlap``: a dataset, or the formation flags of ``simgen render``."""
    parser.add_argument("path", nargs="?", metavar="DIR|SHARD",
                        help="a rendered dataset (or one shard): use its stored poses and K")
    try:
        from simgen.formations import add_formation_arguments
    except ImportError:  # formations not installed yet: only the dataset path works
        parser.add_argument("--formation", default=None, help="circle|rotation|pose")
    else:
        add_formation_arguments(parser)
    # None tells "--formation given" apart from the render default.
    parser.set_defaults(formation=None)
    parser.add_argument("--max-range", type=float, default=DEFAULT_MAX_RANGE,
                        help="clip footprints at this horizontal distance from the camera, m "
                        "(rays at or above the horizon never meet the ground)")
    parser.add_argument("--method", choices=METHODS, default="ground",
                        help="ground: footprints on the plane z = 0; depth: also co-visibility "
                        "in 3-D from the stored depth (a dataset DIR only)")
    parser.add_argument("--depth-tolerance", type=float, default=DEFAULT_DEPTH_TOLERANCE,
                        help="--method depth: relative depth tolerance of the visibility test")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_shared_argument(parser, "verify")
    parser.add_argument("--plot", metavar="OUT.png", default=None,
                        help="draw the footprints of one frame on the ground plane")
    parser.add_argument("--plot-frame", type=int, default=0, help="the frame --plot draws")
    add_shared_argument(parser, "force", help="overwrite an existing --plot file")


def main(args: argparse.Namespace) -> int:
    """Run ``simgen overlap``; returns the exit status."""
    if not 0 < args.max_range <= MAX_RANGE_LIMIT:  # also refuses nan
        raise UsageError(f"--max-range {args.max_range}: must be in (0, {MAX_RANGE_LIMIT:g}] "
                         f"metres, e.g. {DEFAULT_MAX_RANGE:g}")
    if args.path is not None and args.formation is not None:
        raise UsageError("give either a dataset DIR or --formation, not both")
    method = getattr(args, "method", "ground")
    if method == "depth" and args.path is None:
        raise UsageError("--method depth needs a rendered dataset DIR (it reads the stored "
                         "depth); --formation has poses only: use --method ground")
    tolerance = getattr(args, "depth_tolerance", DEFAULT_DEPTH_TOLERANCE)
    if not 0 < tolerance < 1:
        raise UsageError(f"--depth-tolerance {tolerance}: must be in (0, 1), e.g. "
                         f"{DEFAULT_DEPTH_TOLERANCE}")
    if args.plot:
        inputs = dataset_files(args.path) if args.path is not None else []
        check_output(args.plot, "--plot", force=args.force, inputs=inputs)
    if args.path is not None:
        result = overlap_of_dataset(args.path, args.max_range, args.verify)
    elif args.formation is not None:
        try:
            from simgen.formations import formation_config_from_args
        except ImportError:
            raise UsageError("--formation needs simgen.formations, which is not installed; "
                             "give a rendered dataset DIR instead") from None
        config = formation_config_from_args(args)
        area = flight_area(SceneConfig(seed=config.seed))
        result = overlap_of_formation(config, area, args.max_range)
    else:
        raise UsageError("nothing to measure: give a dataset DIR (simgen overlap data/circle) "
                         "or a formation (simgen overlap --formation circle|rotation|pose)")
    if args.plot:
        if not 0 <= args.plot_frame < result.frames:
            raise UsageError(f"--plot-frame {args.plot_frame} is outside 0..{result.frames - 1}")
        fo = result.per_frame[args.plot_frame]
        plot_footprints(result.footprints(args.plot_frame), result.poses[args.plot_frame],
                        args.plot, title=f"{result.formation}, frame {args.plot_frame}: "
                        f"overlap 1 - union/sum = {100 * fo.overlap_ratio:.1f}%")
    depth = depth_overlap_of_dataset(args.path, tolerance) if method == "depth" else None
    if args.json:
        obj = result.to_json()
        if depth is not None:
            obj["depth"] = depth.to_json()
        json.dump(obj, sys.stdout, indent=2)
        print()
    else:
        print(format_table(result))
        if depth is not None:
            print(format_depth_table(depth))
        if args.plot:
            print(f"footprints of frame {args.plot_frame} drawn in {args.plot}")
    return 0
