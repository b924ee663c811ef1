"""Merged meshes: :class:`MeshBuilder` accumulates textured quads into one mesh.

Speed: the renderer runs on software GL where every geom is a draw call (three times: shadow
map, colour pass, segmentation pass). All static geometry of one class is therefore merged into
one mesh per texture atlas, so the whole harbour is about twenty geoms. A :class:`Tile` is the
rectangle of an atlas a face is textured with.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from simgen.harbour.config import SIDES


@dataclass(frozen=True)
class Tile:
    """A rectangle of an atlas in texture coordinates (v = 0 is the image's top row).

    Attributes:
        u0, v0, u1, v1: the rectangle, inset by a few pixels against mipmap bleeding.
        w_m, h_m: metres one copy of the tile covers on a face; a face is split into as many
            copies as fit (None: stretch one copy over the face).
    """

    u0: float
    v0: float
    u1: float
    v1: float
    w_m: float | None = None
    h_m: float | None = None

    def sized(self, w_m: float | None, h_m: float | None = None) -> Tile:
        """The same rectangle, repeated every ``w_m`` x ``h_m`` metres on a face."""
        return dataclasses.replace(self, w_m=w_m, h_m=h_m)


#: Box faces: name -> (outward normal, right, up) axes in the box frame; right x up = normal,
#: and "up" of vertical faces is +z so a tile's top row lands at the top of the face.
BOX_FACES = {
    "+x": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "-x": ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    "+y": ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "-y": ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    "+z": ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    "-z": ((0, 0, -1), (1, 0, 0), (0, -1, 0)),
}


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about z by ``yaw`` radians."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class MeshBuilder:
    """Accumulates flat-shaded quads (own vertices, normals, texcoords) for one merged mesh.

    Faces wind counter-clockwise seen from outside (the renderer culls back faces).
    """

    def __init__(self) -> None:
        self._verts: list[np.ndarray] = []
        self._normals: list[np.ndarray] = []
        self._uvs: list[np.ndarray] = []
        self._faces: list[np.ndarray] = []
        self._count = 0

    @property
    def empty(self) -> bool:
        return self._count == 0

    def polygon(self, corners: np.ndarray, uvs: np.ndarray) -> None:
        """A planar convex polygon, corners (n, 3) counter-clockwise from outside, uvs (n, 2)."""
        corners = np.asarray(corners, np.float64)
        n = len(corners)
        (ax, ay, az), (bx, by, bz) = corners[1] - corners[0], corners[2] - corners[0]
        normal = np.array([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])
        normal = normal / (math.sqrt(normal @ normal) + 1e-12)
        self._verts.append(corners)
        self._normals.append(np.repeat(normal[None], n, 0))
        self._uvs.append(np.asarray(uvs, np.float64))
        fan = np.array([[0, i, i + 1] for i in range(1, n - 1)]) + self._count
        self._faces.append(fan)
        self._count += n

    def face(self, center: np.ndarray, right: np.ndarray, up: np.ndarray, tile: Tile) -> None:
        """A rectangle ``center +- right +- up`` (half vectors) textured with ``tile``.

        The tile is repeated ``2|right| / tile.w_m`` x ``2|up| / tile.h_m`` times (rounded,
        at least once); its top row lies along ``center + up``.
        """
        center, right, up = (np.asarray(a, np.float64) for a in (center, right, up))
        nu = max(1, round(2 * np.linalg.norm(right) / tile.w_m)) if tile.w_m else 1
        nv = max(1, round(2 * np.linalg.norm(up) / tile.h_m)) if tile.h_m else 1
        uv = np.array([[tile.u0, tile.v1], [tile.u1, tile.v1], [tile.u1, tile.v0],
                       [tile.u0, tile.v0]])
        origin = center - right - up
        dr, du = 2 * right / nu, 2 * up / nv
        for i in range(nu):
            for j in range(nv):
                p = origin + i * dr + j * du
                self.polygon(np.array([p, p + dr, p + dr + du, p + du]), uv)

    def box(self, center: Sequence[float], half: Sequence[float], tiles: Tile | dict[str, Tile],
            rot: np.ndarray | None = None, faces: Iterable[str] = SIDES) -> None:
        """A box (half sizes in its frame, rotated by ``rot``) with one tile per face name.

        Args:
            center: (3,) world position of the box centre.
            half: (3,) half sizes along the box's own x, y, z.
            tiles: one tile for every face, or a dict face name -> tile with "*" as default.
            rot: (3, 3) box-to-world rotation, identity if None.
            faces: which of "+x", "-x", "+y", "-y", "+z", "-z" to emit (default: no bottom).
        """
        c = np.asarray(center, np.float64)
        h = np.asarray(half, np.float64)
        r = np.eye(3) if rot is None else rot
        for name in faces:
            n, rt, up = (np.asarray(a, np.float64) for a in BOX_FACES[name])
            tile = tiles if isinstance(tiles, Tile) else tiles.get(name, tiles.get("*"))
            self.face(c + r @ (n * h), r @ (rt * h), r @ (up * h), tile)

    def span(self, lo: Sequence[float], hi: Sequence[float], tiles: Tile | dict[str, Tile],
             faces: Iterable[str] = SIDES) -> None:
        """An axis-aligned box between corners ``lo`` and ``hi``."""
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        self.box((lo + hi) / 2, (hi - lo) / 2, tiles, faces=faces)

    def beam(self, p0: Sequence[float], p1: Sequence[float], width: float, tile: Tile,
             depth: float | None = None) -> None:
        """A square (or width x depth) section member from ``p0`` to ``p1``."""
        p0, p1 = np.asarray(p0, np.float64), np.asarray(p1, np.float64)
        axis = p1 - p0
        length = np.linalg.norm(axis)
        a = axis / length
        b = np.cross((0.0, 0.0, 1.0), a)
        if np.linalg.norm(b) < 1e-6:
            b = np.array([0.0, 1.0, 0.0])
        b = b / np.linalg.norm(b)
        c = np.cross(a, b)
        rot = np.stack([a, b, c], axis=1)
        d = width if depth is None else depth
        self.box((p0 + p1) / 2, (length / 2, width / 2, d / 2), tile, rot=rot,
                 faces=("+y", "-y", "+z", "-z", "+x", "-x"))

    def prism(self, outline: np.ndarray, z0: float, z1: float, side: Tile, top: Tile | None,
              bottom: bool = False) -> None:
        """A vertical prism over a convex outline (n, 2) counter-clockwise seen from above."""
        outline = np.asarray(outline, np.float64)
        up = np.array([0.0, 0.0, (z1 - z0) / 2])
        for i in range(len(outline)):
            a, b = outline[i], outline[(i + 1) % len(outline)]
            mid = (a + b) / 2
            self.face(np.array([mid[0], mid[1], (z0 + z1) / 2]),
                      np.array([(b - a)[0] / 2, (b - a)[1] / 2, 0.0]), up, side)
        lo, hi = outline.min(0), outline.max(0)
        if top is not None:
            t = (outline - lo) / np.maximum(hi - lo, 1e-9)
            uv = np.stack([top.u0 + t[:, 0] * (top.u1 - top.u0),
                           top.v1 - t[:, 1] * (top.v1 - top.v0)], 1)
            self.polygon(np.column_stack([outline, np.full(len(outline), z1)]), uv)
            if bottom:
                self.polygon(np.column_stack([outline, np.full(len(outline), z0)])[::-1],
                             uv[::-1])

    def cylinder(self, x: float, y: float, radius: float, z0: float, z1: float, side: Tile,
                 top: Tile | None, sides: int = 8) -> None:
        """A vertical ``sides``-gon prism (posts, bollards, tanks)."""
        ang = np.arange(sides) * 2 * np.pi / sides
        outline = np.column_stack([x + radius * np.cos(ang), y + radius * np.sin(ang)])
        self.prism(outline, z0, z1, side, top)

    def quad_uv(self, lo: Sequence[float], hi: Sequence[float], z: float,
                uv_lo: Sequence[float], uv_hi: Sequence[float]) -> None:
        """An upward-facing ground rectangle with explicit (repeating) texcoords."""
        (x0, y0), (x1, y1) = lo, hi
        (u0, v0), (u1, v1) = uv_lo, uv_hi
        self.polygon(np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]),
                     np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]]))

    def polygons(self) -> list[np.ndarray]:
        """The planar convex polygons added so far, each (n, 3) world metres, in order."""
        return list(self._verts)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(verts (n, 3), normals (n, 3), uvs (n, 2), faces (m, 3) int) of the merged mesh."""
        return (np.concatenate(self._verts), np.concatenate(self._normals),
                np.concatenate(self._uvs), np.concatenate(self._faces).astype(np.int32))

