"""The harbour's objects one by one: ids, classes, names, 3-D boxes and surfaces.

The renderers draw merged meshes (one per class and texture, see :mod:`simgen.harbour.mesh`),
so a rendered pixel knows its class but not its object. This module lists every object of
the things classes (containers, buildings, cranes, ships, vehicles; the drones are added per
frame by :mod:`simgen.render.instances`) with the exact geometry the renderers draw: each
object's surface is built by the same ``add_*`` function of :mod:`simgen.harbour.geometry`
into a mesh of its own, and its box is the tight box of that surface in the object's own
yaw frame. Ids are stable for a scene config: every shard and camera names an object alike.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from simgen.core.conventions import CLASS_INDEX
from simgen.harbour.config import SceneConfig
from simgen.harbour.geometry import add_building, add_car, add_rtg, add_ship, add_sts, add_truck
from simgen.harbour.hinterland import add_wagon
from simgen.harbour.layout import plan_layout
from simgen.harbour.mesh import MeshBuilder, Tile, rot_z

#: Classes whose pixels belong to objects; every other class (sky, water, ground, road and
#: the clutter of poles, bollards, fences, lamps and pallets) has instance id 0.
THING_CLASSES: tuple[str, ...] = ("container", "building", "crane", "ship", "vehicle", "drone")


@dataclass(frozen=True)
class SceneObject:
    """One object: id (1-based), class, name, box and surface.

    Attributes:
        id: instance id (>= 1; 0 means no object).
        cls: class name (a key of :data:`simgen.core.conventions.CLASS_INDEX`).
        name: ``"<class>/<label>"``, e.g. ``container/00412`` or ``crane/sts-1``.
        center: (3,) box centre, world metres.
        size: (3,) box size along the box's own x, y, z, metres.
        yaw: rotation of the box about world z, radians.
        polygons: the object's surface as planar convex polygons, world metres: ``verts``
            (n, 3) and ``starts`` (p + 1,) offsets (polygon i is ``verts[starts[i]:
            starts[i + 1]]``). Their union is what the renderers draw.
    """

    id: int
    cls: str
    name: str
    center: np.ndarray
    size: np.ndarray
    yaw: float
    verts: np.ndarray
    starts: np.ndarray

    @property
    def class_index(self) -> int:
        return CLASS_INDEX[self.cls]

    def box7(self) -> np.ndarray:
        """(7,) ``[cx, cy, cz, sx, sy, sz, yaw]``, the layout of the shard's ``object_box``."""
        return np.array([*self.center, *self.size, self.yaw], np.float64)


class _Whole(Tile):
    """A tile that never repeats: an object's surface needs one polygon per face."""

    def sized(self, w_m=None, h_m=None):  # noqa: ARG002 - same signature as Tile.sized
        return self


class _AnyTile(dict):
    """``tiles[name]`` for every name: geometry positions do not depend on the atlas."""

    def __missing__(self, key: str) -> Tile:
        return _Whole(0.0, 0.0, 1.0, 1.0)


def box_polygons(center, half, yaw: float = 0.0) -> list[np.ndarray]:
    """The six faces of a box (half sizes along its own axes, yawed about z) as (4, 3)."""
    rot = rot_z(yaw)
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)
    out = []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        for side in (-1.0, 1.0):
            local = np.zeros((4, 3))
            local[:, axis] = side
            local[:, a], local[:, b] = signs[:, 0], signs[:, 1]
            out.append(np.asarray(center) + (local * half) @ rot.T)
    return out


def tight_box(verts: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), size (3,)) of the smallest box yawed by ``yaw`` that holds ``verts``."""
    rot = rot_z(yaw)
    local = verts @ rot  # world -> box frame (rows: rot.T @ v)
    lo, hi = local.min(0), local.max(0)
    return rot @ ((lo + hi) / 2), hi - lo


def _from_polygons(id_: int, cls: str, name: str, polygons: list[np.ndarray],
                   yaw: float = 0.0) -> SceneObject:
    verts = np.concatenate(polygons).astype(np.float64)
    starts = np.cumsum([0] + [len(p) for p in polygons])
    center, size = tight_box(verts, yaw)
    return SceneObject(id_, cls, name, center, size, float(yaw), verts, starts)


def _built(add, *args) -> list[np.ndarray]:
    """The polygons one ``add_*`` geometry function draws for one object."""
    mb = MeshBuilder()
    add(mb, *args, _AnyTile())
    return mb.polygons()


@functools.lru_cache(maxsize=4)
def scene_objects(config: SceneConfig) -> tuple[SceneObject, ...]:
    """Every object of the scene's things classes, ids 1, 2, ... in a fixed order.

    Containers first (yard stacks, ship decks, trailers: one object per container), then
    the quay cranes, the yard cranes, ships, buildings, trucks, cars and rail wagons. Drones are not
    scene objects; :mod:`simgen.render.instances` numbers them after these.
    """
    lay = plan_layout(config)
    objects: list[SceneObject] = []

    def add(cls: str, label: str, polygons: list[np.ndarray], yaw: float = 0.0) -> None:
        objects.append(_from_polygons(len(objects) + 1, cls, f"{cls}/{label}", polygons, yaw))

    for i, c in enumerate(lay.containers):
        x0, y0, z0, x1, y1, z1 = c.bounds()
        lo, hi = np.array([x0, y0, z0]), np.array([x1, y1, z1])
        add("container", f"{i:05d}", box_polygons((lo + hi) / 2, (hi - lo) / 2))
    for i, crane in enumerate(lay.sts):
        add("crane", f"sts-{i}", _built(add_sts, crane))
    for i, rtg in enumerate(lay.rtgs):
        add("crane", f"rtg-{i}", _built(add_rtg, rtg))
    for i, ship in enumerate(lay.ships):
        add("ship", str(i), _built(add_ship, ship), _unit_yaw(ship.yaw))
    for i, b in enumerate(lay.buildings):
        add("building", f"{b.kind}-{i}", _built(add_building, b))
    for i, t in enumerate(lay.trucks):
        add("vehicle", f"truck-{i}", _built(add_truck, t), _unit_yaw(t.yaw))
    for i, car in enumerate(lay.cars):
        add("vehicle", f"car-{i}", _built(add_car, car), _unit_yaw(car[2]))
    for i, wagon in enumerate(lay.wagons):
        add("vehicle", f"wagon-{i}", _built(add_wagon, wagon))
    return tuple(objects)


def _unit_yaw(yaw: float) -> float:
    """``yaw`` wrapped to (-pi, pi]."""
    return float(math.atan2(math.sin(yaw), math.cos(yaw)))
