"""Instance ids, 3-D boxes and 2-D boxes of rendered frames (``simgen render --instances``).

The renderers draw merged meshes, so a pixel knows its class (``seg``) and its depth but not
its object. Every pixel of a things class is put back into the world through its depth, pose
and K, and given to the object of its class whose box it lies in (the boxes are the tight
boxes of the very surfaces drawn, :mod:`simgen.harbour.objects`); where boxes of one class
touch, the nearest box wins. No second render pass: the labels cost a few numpy operations
per image, and they are aligned with ``seg`` by construction (an instance pixel always has
its object's class).

2-D boxes come from the masks: the tight box of the visible pixels, their count, the share of
the object's silhouette outside the image (truncation) and the visible share of its silhouette
inside the image (visibility); the silhouette is the object's own surface polygons filled
with OpenCV, without anything in front.

Under a lens (:mod:`simgen.core.lens`) a pixel is put back into the world along its own
undistorted ray (:meth:`~simgen.core.lens.Lens.rays`), and the box corners and the silhouette
polygons' vertices are projected with :meth:`~simgen.core.lens.Lens.project`
(``cv2.projectPoints``); the polygons' edges are filled straight between those vertices, so a
lens's silhouette is its polygons' vertices' (truncation and visibility are within the
curvature of the edges).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from simgen.core.conventions import CLASS_INDEX
from simgen.core.lens import Lens
from simgen.harbour.mesh import rot_z
from simgen.harbour.objects import THING_CLASSES, SceneObject, box_polygons, scene_objects

#: Grid cell of the box lookup, metres.
CELL = 4.0
#: A point farther than this outside every box of its class stays unlabelled (0): metres,
#: plus DEPTH_TOLERANCE of its depth (depth-buffer precision at range).
TOLERANCE = 0.3
DEPTH_TOLERANCE = 0.002
#: Points of one image handled at a time (bounds the memory of the candidate tests).
BLOCK = 65536
#: Silhouettes whose bounding box has at most SUPERSAMPLE_MAX_PIXELS pixels are filled on a
#: grid SUPERSAMPLE times finer each way (their area is then counted to a sixteenth pixel).
SUPERSAMPLE = 4
SUPERSAMPLE_MAX_PIXELS = 16384
#: Closer than this to the camera (metres), a silhouette polygon is clipped.
NEAR = 0.05
#: Signs of the 8 box corners in the box frame, in ``box_corners`` order.
CORNER_SIGNS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
#: The six faces of a box as corner indices (into CORNER_SIGNS order), each a cycle.
BOX_FACES = np.array([[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4],
                      [1, 3, 7, 5]])
#: Drone geometry of :func:`simgen.formations.add_drones` in the body frame: hub, two arms
#: and four rotors, as boxes (centre, half size, yaw).
_DRONE_PARTS = (((0.0, 0.0, 0.0), (0.12, 0.12, 0.05), 0.0),
                ((0.0, 0.0, 0.0), (0.32, 0.02, 0.015), math.pi / 4),
                ((0.0, 0.0, 0.0), (0.32, 0.02, 0.015), -math.pi / 4),
                *(((0.3 * math.cos(a), 0.3 * math.sin(a), 0.03), (0.12, 0.12, 0.005), a)
                  for a in (math.pi / 4 + k * math.pi / 2 for k in range(4))))


def _drone_body() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(verts, starts, box centre, box size) of one drone in its body frame."""
    polygons = [p for c, h, yaw in _DRONE_PARTS
                for p in box_polygons(np.array(c), np.array(h), yaw)]
    verts = np.concatenate(polygons)
    lo, hi = verts.min(0), verts.max(0)
    return verts, np.cumsum([0] + [len(p) for p in polygons]), (lo + hi) / 2, hi - lo


@dataclass
class _Boxes:
    """Boxes of one class as arrays: id, centre, half size, cos and sin of yaw."""

    ids: np.ndarray
    center: np.ndarray
    half: np.ndarray
    cos: np.ndarray
    sin: np.ndarray

    @classmethod
    def of(cls, objects: list[SceneObject]) -> _Boxes:
        yaw = np.array([o.yaw for o in objects])
        return cls(np.array([o.id for o in objects], np.int64),
                   np.array([o.center for o in objects]).reshape(-1, 3),
                   np.array([o.size / 2 for o in objects]).reshape(-1, 3),
                   np.cos(yaw), np.sin(yaw))

    def distance(self, points: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """Signed distance (n, k) of each point to its candidate boxes (negative inside)."""
        centre, half = self.center[cand], self.half[cand]
        dx, dy = points[:, None, 0] - centre[..., 0], points[:, None, 1] - centre[..., 1]
        c, s = self.cos[cand], self.sin[cand]
        qx = np.abs(c * dx + s * dy) - half[..., 0]
        qy = np.abs(c * dy - s * dx) - half[..., 1]
        qz = np.abs(points[:, None, 2] - centre[..., 2]) - half[..., 2]
        out = np.sqrt(np.maximum(qx, 0) ** 2 + np.maximum(qy, 0) ** 2 + np.maximum(qz, 0) ** 2)
        return out + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)


class _Grid:
    """A uniform xy grid: cell -> the boxes (indices) whose footprint reaches it."""

    def __init__(self, boxes: _Boxes, margin: float) -> None:
        # Footprint of each yawed box: its xy half extents in world axes.
        ex = np.abs(boxes.cos) * boxes.half[:, 0] + np.abs(boxes.sin) * boxes.half[:, 1]
        ey = np.abs(boxes.sin) * boxes.half[:, 0] + np.abs(boxes.cos) * boxes.half[:, 1]
        lo = boxes.center[:, :2] - np.stack([ex, ey], 1) - margin
        hi = boxes.center[:, :2] + np.stack([ex, ey], 1) + margin
        self.origin = lo.min(0) if len(lo) else np.zeros(2)
        top = hi.max(0) if len(hi) else np.ones(2)
        self.shape = np.maximum(np.ceil((top - self.origin) / CELL).astype(int), 1)
        cells: list[list[int]] = [[] for _ in range(int(self.shape.prod()))]
        first = np.floor((lo - self.origin) / CELL).astype(int)
        last = np.floor((hi - self.origin) / CELL).astype(int)
        for k in range(len(lo)):
            for i in range(first[k, 0], last[k, 0] + 1):
                for j in range(first[k, 1], last[k, 1] + 1):
                    cells[i * self.shape[1] + j].append(k)
        width = max([len(c) for c in cells] + [1])
        self.table = np.full((len(cells), width), -1, np.int64)
        for n, c in enumerate(cells):
            self.table[n, :len(c)] = c

        self.counts = (self.table >= 0).sum(axis=1)

    def cells(self, xy: np.ndarray) -> np.ndarray:
        """(n,) the cell of each point; -1 off the grid."""
        ij = np.floor((xy - self.origin) / CELL).astype(np.int64)
        inside = ((ij >= 0) & (ij < self.shape)).all(axis=1)
        return np.where(inside, ij[:, 0] * self.shape[1] + ij[:, 1], -1)


@dataclass
class FrameInstances:
    """One frame's labels: the instance maps and the rows of its 2-D box table."""

    instance: np.ndarray  # (N, H, W) uint16
    camera: np.ndarray  # (M,) uint8
    ids: np.ndarray  # (M,) uint16
    xyxy: np.ndarray  # (M, 4) float32
    pixels: np.ndarray  # (M,) int32
    truncation: np.ndarray  # (M,) float32
    visibility: np.ndarray  # (M,) float32
    corners: np.ndarray  # (M, 8, 2) float32
    boxes: dict[int, np.ndarray]  # id -> (7,) box of this frame, every object seen
    drones: np.ndarray  # (N, 7) the drones' boxes this frame
    unassigned: int  # things pixels no box took (0 when the geometry is exact)


class InstanceLabeler:
    """Labels frames of one scene: instance maps, 3-D boxes and 2-D boxes.

    Args:
        scene: the scene config (its objects: :func:`simgen.harbour.objects.scene_objects`).
        cameras: N; drone ``i`` gets id ``len(objects) + 1 + i``.
    """

    def __init__(self, scene, cameras: int) -> None:
        self.objects = scene_objects(scene)
        self.cameras = cameras
        self.drone_first_id = len(self.objects) + 1
        self._verts, self._starts, self._drone_center, self._drone_size = _drone_body()
        self.by_id: dict[int, SceneObject] = {o.id: o for o in self.objects}
        # Every object's surface polygons in one array; object i's are polygons
        # _object_polys[i - 1] to _object_polys[i].
        self._scene_verts = np.concatenate([o.verts for o in self.objects]).reshape(-1, 3)
        offsets = np.cumsum([0] + [len(o.verts) for o in self.objects])
        self._scene_starts = np.concatenate(
            [o.starts[:-1] + off for o, off in zip(self.objects, offsets, strict=False)]
            + [[offsets[-1]]]).astype(np.int64)
        self._object_polys = np.cumsum([0] + [len(o.starts) - 1 for o in self.objects])
        self._box7 = np.array([o.box7() for o in self.objects]).reshape(-1, 7)
        self._is_box = np.array([o.cls == "container" for o in self.objects], bool)
        self._classes: dict[int, tuple[_Boxes, _Grid]] = {}
        for cls in THING_CLASSES:
            members = [o for o in self.objects if o.cls == cls]
            if members:
                boxes = _Boxes.of(members)
                self._classes[CLASS_INDEX[cls]] = (boxes, _Grid(boxes, TOLERANCE))

    # ---- the objects of a frame
    def table(self) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """(ids, class indices, names) of every object, drones last."""
        ids = [o.id for o in self.objects] + [self.drone_first_id + i for i in range(self.cameras)]
        classes = [o.class_index for o in self.objects] + [CLASS_INDEX["drone"]] * self.cameras
        names = [o.name for o in self.objects] + [f"drone/{i}" for i in range(self.cameras)]
        return np.array(ids, np.uint16), np.array(classes, np.uint8), names

    def drone_boxes(self, body_pos: np.ndarray, body_yaw: np.ndarray) -> np.ndarray:
        """(N, 7) boxes of the drones at their body positions and yaws."""
        out = np.empty((len(body_pos), 7))
        for i, (p, yaw) in enumerate(zip(body_pos, body_yaw, strict=True)):
            out[i, :3] = p + rot_z(yaw) @ self._drone_center
            out[i, 3:6] = self._drone_size
            out[i, 6] = math.atan2(math.sin(yaw), math.cos(yaw))
        return out

    def label(self, depth: np.ndarray, seg: np.ndarray, pose: np.ndarray, K: np.ndarray,
              body_pos: np.ndarray, body_yaw: np.ndarray, lens: Lens | None = None,
              ) -> FrameInstances:
        """Instance maps and 2-D boxes of one frame of all cameras.

        Args:
            depth, seg: (N, H, W) the frame's z-depth (metres, 0 = none) and classes.
            pose: (N, 4, 4) camera-to-world (OpenCV axes); K: (N, 3, 3).
            body_pos, body_yaw: (N, 3) and (N,) the drones' body positions and yaws.
            lens: the cameras' lens (None: the pinhole).
        """
        if lens is not None and lens.is_pinhole:
            lens = None  # the pinhole's own arithmetic, to the bit
        n, h, w = seg.shape
        drones = self.drone_boxes(body_pos, body_yaw)
        drone_set = _Boxes(np.arange(self.drone_first_id, self.drone_first_id + n),
                           drones[:, :3], drones[:, 3:6] / 2, np.cos(drones[:, 6]),
                           np.sin(drones[:, 6]))
        instance = np.zeros((n, h, w), np.uint16)
        unassigned = 0
        rows: list[tuple] = []
        boxes: dict[int, np.ndarray] = {}
        for cam in range(n):
            rays = None if lens is None else lens.rays(K[cam], h, w)
            unassigned += self._label_image(instance[cam], depth[cam], seg[cam], pose[cam],
                                            K[cam], drone_set, rays)
            for row in self._boxes_2d(instance[cam], pose[cam], K[cam], drones, lens):
                rows.append((cam, *row))
                boxes[row[0]] = self._box_of(row[0], drones)
        m = len(rows)
        return FrameInstances(
            instance=instance,
            camera=np.array([r[0] for r in rows], np.uint8),
            ids=np.array([r[1] for r in rows], np.uint16),
            xyxy=np.array([r[2] for r in rows], np.float32).reshape(m, 4),
            pixels=np.array([r[3] for r in rows], np.int32),
            truncation=np.array([r[4] for r in rows], np.float32),
            visibility=np.array([r[5] for r in rows], np.float32),
            corners=np.array([r[6] for r in rows], np.float32).reshape(m, 8, 2),
            boxes=boxes, drones=drones, unassigned=unassigned)

    def box_at(self, oid: int, frame: FrameInstances) -> np.ndarray:
        """(7,) box of object ``oid`` in the frame ``frame`` labelled."""
        return self._box_of(oid, frame.drones)

    def _box_of(self, oid: int, drones: np.ndarray) -> np.ndarray:
        if oid >= self.drone_first_id:
            return drones[oid - self.drone_first_id]
        return self._box7[oid - 1]

    def _label_image(self, out: np.ndarray, depth: np.ndarray, seg: np.ndarray,
                     pose: np.ndarray, K: np.ndarray, drone_set: _Boxes,
                     rays: np.ndarray | None = None) -> int:
        """Fill ``out`` (H, W) with the ids of one image; return the pixels left at 0.
        ``rays``: (H, W, 2) each pixel's undistorted ray under a lens (None: K's)."""
        missed = 0
        valid = depth > 0
        for cls, (boxes, grid) in [*self._classes.items(), (CLASS_INDEX["drone"], (None, None))]:
            rows, cols = np.nonzero((seg == cls) & valid)
            if not len(rows):
                continue
            z = depth[rows, cols].astype(np.float64)
            if rays is None:
                cam = np.stack([(cols - K[0, 2]) / K[0, 0] * z, (rows - K[1, 2]) / K[1, 1] * z,
                                z], 1)
            else:
                xy = rays[rows, cols]
                cam = np.stack([xy[:, 0] * z, xy[:, 1] * z, z], 1)
            world = cam @ pose[:3, :3].T + pose[:3, 3]
            if grid is None:  # the drones: a handful of boxes, every one a candidate
                boxes, cells = drone_set, np.zeros(len(z), np.int64)
                table = np.arange(len(drone_set.ids))[None]
                counts = np.array([len(drone_set.ids)])
            else:
                cells, table, counts = grid.cells(world[:, :2]), grid.table, grid.counts
            ids = np.zeros(len(z), np.int64)
            # Points grouped by how many boxes their cell holds: each group tests only those.
            k_of = np.where(cells >= 0, counts[np.maximum(cells, 0)], 0)
            for k in np.unique(k_of[k_of > 0]).tolist():
                group = np.flatnonzero(k_of == k)
                for s in range(0, len(group), BLOCK):
                    g = group[s:s + BLOCK]
                    cand = table[cells[g], :k]
                    dist = boxes.distance(world[g], cand)
                    best = dist.argmin(axis=1)
                    near = (dist[np.arange(len(g)), best]
                            <= TOLERANCE + DEPTH_TOLERANCE * z[g])
                    ids[g] = np.where(near, boxes.ids[cand[np.arange(len(g)), best]], 0)
            out[rows, cols] = ids
            missed += int((ids == 0).sum())
        return missed

    def _boxes_2d(self, instance: np.ndarray, pose: np.ndarray, K: np.ndarray,
                  drones: np.ndarray, lens: Lens | None = None):
        """Rows (id, xyxy, pixels, truncation, visibility, corners) of one image's objects."""
        h, w = instance.shape
        flat = instance.ravel()
        nz = np.flatnonzero(flat)
        if not len(nz):
            return
        ids, inverse, counts = np.unique(flat[nz], return_inverse=True, return_counts=True)
        r, c = np.divmod(nz, w)
        x0 = np.full(len(ids), w)
        y0 = np.full(len(ids), h)
        x1 = np.zeros(len(ids), np.int64)
        y1 = np.zeros(len(ids), np.int64)
        np.minimum.at(x0, inverse, c)
        np.minimum.at(y0, inverse, r)
        np.maximum.at(x1, inverse, c + 1)
        np.maximum.at(y1, inverse, r + 1)
        world_to_cam = np.linalg.inv(pose)
        scene = _Projected(self._scene_verts, self._scene_starts, world_to_cam, K, lens)
        drone_verts = [(self._verts - self._drone_center) @ rot_z(b[6]).T + b[:3] for b in drones]
        drone = _Projected(np.concatenate(drone_verts),
                           np.concatenate([self._starts[:-1] + i * len(self._verts)
                                           for i in range(len(drones))]
                                          + [[len(drones) * len(self._verts)]]),
                           world_to_cam, K, lens)
        per_drone = len(self._starts) - 1
        corners = project_corners(np.array([self._box_of(oid, drones) for oid in ids.tolist()]),
                                  world_to_cam, K, lens)
        # A container is its box: seen whole, its silhouette is the projected box, whose area
        # is half the summed areas of its six projected faces (each silhouette point lies on
        # one front and one back face). Exact, and no fill needed.
        static = ids < self.drone_first_id
        is_box = np.zeros(len(ids), bool)
        is_box[static] = self._is_box[ids[static] - 1]
        u, v = corners[..., 0], corners[..., 1]
        whole = is_box & ~np.isnan(u).any(1) & (u.min(1, initial=np.inf) >= -0.5) \
            & (v.min(1, initial=np.inf) >= -0.5) & (u.max(1, initial=-np.inf) <= w - 0.5) \
            & (v.max(1, initial=-np.inf) <= h - 0.5)
        box_area = np.zeros(len(ids))
        if whole.any():
            q = corners[whole][:, BOX_FACES]  # (n, 6, 4, 2)
            x, y = q[..., 0], q[..., 1]
            shoelace = (x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y).sum(-1)
            box_area[whole] = np.abs(shoelace).sum(-1) / 4  # |shoelace| / 2 per face, halved
        for k, oid in enumerate(ids.tolist()):
            if whole[k]:
                inside = total = box_area[k]
            elif oid >= self.drone_first_id:
                i = oid - self.drone_first_id
                inside, total = drone.silhouette(i * per_drone, (i + 1) * per_drone, h, w)
            else:
                first, last = self._object_polys[oid - 1], self._object_polys[oid]
                inside, total = scene.silhouette(first, last, h, w)
            truncation = 0.0 if total == 0 else 1.0 - inside / total
            visibility = 1.0 if inside == 0 else min(1.0, counts[k] / inside)
            yield (oid, (x0[k], y0[k], x1[k], y1[k]), int(counts[k]), truncation, visibility,
                   corners[k])


class _Projected:
    """A set of surface polygons projected into one camera (fixed-point pixels for OpenCV)."""

    SHIFT = 4

    def __init__(self, verts: np.ndarray, starts: np.ndarray, world_to_cam: np.ndarray,
                 K: np.ndarray, lens: Lens | None = None) -> None:
        self.cam = verts @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
        self.starts, self.K, self.lens = starts, K, lens
        z = self.cam[:, 2]
        self.nearest = np.minimum.reduceat(z, starts[:-1])
        self.farthest = np.maximum.reduceat(z, starts[:-1])
        if lens is None:
            self.uv = (self.cam @ K.T)[:, :2] / np.maximum(z, NEAR)[:, None]
        else:  # (only polygons wholly in front of NEAR use these)
            self.uv = lens.project(np.concatenate([self.cam[:, :2], np.maximum(z, NEAR)[:, None]],
                                                  axis=1), K)

    def silhouette(self, first: int, last: int, h: int, w: int) -> tuple[float, float]:
        """(pixels inside the image, pixels in all) of polygons ``first:last`` filled.

        Filled within a window of three times the image each way, centred on it: a
        silhouette that reaches beyond that counts as the window's share of it.
        """
        st = self.starts
        if self.nearest[first:last].min() >= NEAR:  # all in front of the camera
            every = self.uv[st[first]:st[last]]
            bounds = st[first:last + 1] - st[first]
        else:
            front = self.nearest[first:last] >= NEAR
            polys = [self.uv[st[i]:st[i + 1]] for i in range(first, last) if front[i - first]]
            cut = (~front) & (self.farthest[first:last] >= NEAR)
            for i in np.flatnonzero(cut) + first:  # through the near plane: clipped
                p = _clip_near(self.cam[st[i]:st[i + 1]])
                if len(p) >= 3:
                    polys.append((p @ self.K.T)[:, :2] / p[:, 2:3] if self.lens is None
                                 else self.lens.project(p, self.K))
            if not polys:
                return 0, 0
            every = np.concatenate(polys)
            bounds = np.cumsum([0] + [len(p) for p in polys])
        every = np.clip(every, (-w - 1.0, -h - 1.0), (2.0 * w, 2.0 * h))
        lo = np.floor(every.min(0)).astype(int)
        hi = np.ceil(every.max(0)).astype(int) + 1
        # OpenCV fills every pixel an edge touches: on a finer grid that overcount shrinks
        # (a small object's silhouette would otherwise be half edge).
        size = (hi - lo + 1)
        k = SUPERSAMPLE if size.prod() <= SUPERSAMPLE_MAX_PIXELS else 1
        canvas = np.zeros((size[1] * k, size[0] * k), np.uint8)
        fixed = (((every - lo + 0.5) * k - 0.5) * (1 << self.SHIFT) + 0.5).astype(np.int32)
        # One convex fill per polygon: fillPoly given them all at once fills by parity, so
        # where a front and a back face overlap it would leave a hole.
        for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
            cv2.fillConvexPoly(canvas, fixed[a:b], 1, lineType=cv2.LINE_8, shift=self.SHIFT)
        total = cv2.countNonZero(canvas) / k ** 2
        r0, c0 = max(0, -lo[1]) * k, max(0, -lo[0]) * k
        window = canvas[r0:max(r0, (h - lo[1]) * k), c0:max(c0, (w - lo[0]) * k)]
        inside = cv2.countNonZero(window) / k ** 2 if window.size else 0.0
        return inside, total


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """(..., 8, 3) world corners of ``[cx, cy, cz, sx, sy, sz, yaw]`` boxes (..., 7), in
    :data:`CORNER_SIGNS` order."""
    boxes = np.asarray(boxes, np.float64)
    local = CORNER_SIGNS * boxes[..., None, 3:6] / 2
    c, s = np.cos(boxes[..., None, 6]), np.sin(boxes[..., None, 6])
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    return boxes[..., None, :3] + np.stack([x, y, local[..., 2]], axis=-1)


def project_corners(boxes: np.ndarray, world_to_cam: np.ndarray, K: np.ndarray,
                    lens: Lens | None = None) -> np.ndarray:
    """(..., 8, 2) pixels (u, v) of the boxes' corners (through ``lens``: as
    ``cv2.projectPoints``); NaN for corners behind the camera."""
    cam = box_corners(boxes) @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    z = cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam @ K.T)[..., :2] / z[..., None] if lens is None else lens.project(cam, K)
    uv[z <= NEAR] = np.nan
    return uv


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """A camera-frame polygon clipped to z >= NEAR (Sutherland-Hodgman, one plane)."""
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        ina, inb = a[2] >= NEAR, b[2] >= NEAR
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)
