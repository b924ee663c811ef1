"""The harbour's geometry: layout objects -> quads in merged meshes.

Each ``add_*`` function adds one kind of object of a :class:`~simgen.harbour.layout.Layout`
to a :class:`~simgen.harbour.mesh.MeshBuilder`, textured with tiles of its class's atlas;
:func:`ground_meshes` builds water, apron, pavement, hinterland, quay wall and roads.
Faces that neighbours hide are left out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from simgen.harbour.config import (
    APRON_WIDTH,
    CONTAINER_20FT,
    CONTAINER_40FT,
    HIGH_CUBE_HEIGHT,
    ROW_PITCH,
    ROWS_PER_BLOCK,
    SIDES,
    SLOT_PITCH,
    STS_RAILS_Y,
    WATER_Z,
    WORLD_HALF,
)
from simgen.harbour.hinterland import add_city_building
from simgen.harbour.layout import (
    REACH_STACKER,
    SHIP_BAY,
    SHIP_DECK_Z,
    SHIP_HATCH_TOP,
    TRAILER_DECK,
    Building,
    Container,
    Layout,
    Rect,
    RtgCrane,
    Ship,
    StsCrane,
    Truck,
    ship_bays,
    ship_frame,
    under_way,
)
from simgen.harbour.machinery import (
    MACHINE_KINDS,
    RTG_BOGIE_TOP,
    RTG_GIRDER,
    RTG_HOUSE_TOP,
    RTG_LEG_INSET,
    RTG_LEG_X,
    STS_PARKED_TROLLEY_Y,
    add_machine,
    rtg_machinery,
    sts_machinery,
    worn,
)
from simgen.harbour.materials import strip_tile
from simgen.harbour.mesh import BOX_FACES, MeshBuilder, Tile, rot_z
from simgen.harbour.parts import CAR_BAY_M, parking_columns

#: Lashing bridges between a ship's bays stand this high above the hatch covers (2 tiers).
LASHING_BRIDGE = 5.4

#: Neighbours closer than this hide a face (yard: 0.35 m between rows, 0.44 or 0.81 m between
#: ends in a row; ships: 0.11 m between rows). Wider gaps (ship bays, trucks) keep their faces.
HIDE_GAP = 0.9


def _covered(lo: float, hi: float, intervals: list[tuple[float, float]]) -> bool:
    """Whether ``intervals`` cover [lo, hi], bridging gaps up to HIDE_GAP (narrow slits)."""
    reach = lo
    for a, b in sorted(intervals):
        if a > reach + HIDE_GAP:
            break
        reach = max(reach, b)
    return reach >= hi - 1e-6


def add_stacks(mb: MeshBuilder, containers: list[Container]) -> None:
    """Every container stack as one box whose faces are single quads over a strip run.

    A side is drawn only above the tiers at which neighbours closer than HIDE_GAP cover it
    (in a dense yard most of them, which halves the triangles every pass must draw).
    """
    stacks: dict[tuple, list[Container]] = {}
    for c in containers:
        stacks.setdefault((round(c.x, 3), round(c.y, 3), c.along_x, c.forty), []).append(c)
    keys = list(stacks)
    cols = [sorted(stacks[k], key=lambda c: c.z) for k in keys]
    boxes = np.array([[*col[0].bounds()[:5], col[-1].bounds()[5]] for col in cols], np.float64)
    for col, box in zip(cols, boxes, strict=True):
        c = col[0]
        x0, y0, z0, x1, y1, z1 = box
        k = len(col)
        length, width, _ = CONTAINER_40FT if c.forty else CONTAINER_20FT
        top_tile = col[-1].tile
        assert all(col[i].tile == top_tile + k - 1 - i for i in range(k)), "not a strip run"
        same = boxes[np.abs(boxes[:, 2] - z0) < 1e-6] if c.along_x else boxes[:0]
        rot = np.eye(3) if c.along_x else rot_z(np.pi / 2)
        centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
        half = np.array([length / 2, width / 2, 0.0])
        tier = c.height
        for name in ("+x", "-x", "+y", "-y"):
            covered = _covered_tiers(name, box, same, k, tier)
            if covered >= k:
                continue
            n, rt, up = (np.asarray(a, np.float64) for a in BOX_FACES[name])
            column = ("side40" if c.forty else "side20") if name in ("+y", "-y") else (
                "door" if name == "+x" else "roof")
            lo, hi = z0 + covered * tier, z1
            fc = centre + rot @ (n * half) + np.array([0, 0, (lo + hi) / 2])
            mb.face(fc, rot @ (rt * half), np.array([0.0, 0.0, (hi - lo) / 2]),
                    strip_tile(column, top_tile, top_tile + k - 1 - covered))
        mb.face(centre + np.array([0, 0, z1]), rot @ np.array([length / 2, 0, 0]),
                rot @ np.array([0, width / 2, 0]), strip_tile("roof", top_tile, top_tile))


def _covered_tiers(face: str, box: np.ndarray, same: np.ndarray, tiers: int,
                   tier: float) -> int:
    """How many tiers (``tier`` metres each, from the bottom) of a stack's ``face``
    neighbouring stacks cover."""
    x0, y0, z0, x1, y1, _ = box
    if len(same) == 0:
        return 0
    axis = {"+x": 0, "-x": 0, "+y": 1, "-y": 1}[face]
    if face[0] == "+":
        gap = same[:, axis] - box[axis + 3]
    else:
        gap = box[axis] - same[:, axis + 3]
    other = 1 - axis
    overlap = (same[:, other] < box[other + 3]) & (same[:, other + 3] > box[other])
    near = same[(gap > 0) & (gap < HIDE_GAP) & overlap]
    lo, hi = (y0, y1) if axis == 0 else (x0, x1)
    covered = 0
    for t in range(1, tiers + 1):
        level = z0 + t * tier - 1e-6
        spans = [(b[other], b[other + 3]) for b in near if b[5] >= level]
        if not _covered(lo, hi, spans):
            break
        covered = t
    return covered


def add_sts(mb: MeshBuilder, crane: StsCrane, tiles: dict[str, Tile]) -> None:
    """Ship-to-shore gantry: portal on the apron rails, boom over the water, A-frame, stays
    (its machinery, ties and trolley: :func:`simgen.harbour.machinery.sts_machinery`)."""
    xc = crane.x
    main, white, dark = worn(tiles, crane.colour), tiles["white"], tiles["dark"]  # rust, grime
    boom = worn(tiles, "white")
    sea, land = STS_RAILS_Y
    top = 46.0
    for sx in (-8.0, 8.0):
        x = xc + sx
        for y in (sea, land):
            mb.span((x - 3.0, y - 0.8, 0.0), (x + 3.0, y + 0.8, 1.6),
                    {"*": dark, "+y": tiles["bogie"], "-y": tiles["bogie"]})  # bogie
            mb.span((x - 0.8, y - 0.8, 1.6), (x + 0.8, y + 0.8, top), main)  # leg
        mb.span((x - 0.7, sea + 0.4, 12.0), (x + 0.7, land - 0.4, 14.5), main)  # sill beam
        mb.beam((x, sea + 0.4, 14.5), (x, land - 0.4, top - 2.0), 0.8, main)  # portal brace
        mb.beam((x, land - 0.4, 14.5), (x, sea + 0.4, top - 2.0), 0.6, main)  # leg frame X
        for y in (sea, land):  # knee braces under the sill beam and the stair tower
            mb.beam((x, y + (0.5 if y == sea else -0.5), 5.0),
                    (x, y + (5.0 if y == sea else -5.0), 12.0), 0.5, main)
    for y in (sea, land):  # leg frames along the rails: a tie and diagonals between legs
        mb.span((xc - 7.2, y - 0.5, 22.0), (xc + 7.2, y + 0.5, 23.2), main)
        mb.beam((xc - 7.4, y, 23.5), (xc + 7.4, y, top - 2.5), 0.45, main)
        mb.beam((xc + 7.4, y, 23.5), (xc - 7.4, y, top - 2.5), 0.45, main)
    mb.span((xc + 8.9, land - 2.2, 1.6), (xc + 10.9, land + 0.2, top), tiles["grey"],
            faces=("+x", "-x", "+y", "-y"))  # stair tower
    mb.span((xc + 5.3, land - 2.6, top + 0.5), (xc + 8.6, land + 1.6, top + 3.6),
            tiles["house"])  # electrical house on the portal
    for y in (sea, land):
        mb.span((xc - 8.6, y - 0.9, top - 2.0), (xc + 8.6, y + 0.9, top + 0.5), main)
    boom_lo, boom_hi = top + 0.5, top + 3.5
    hinge = 4.0
    if crane.boom_raised:  # idle crane: outreach folded up at 80 degrees
        reach = 62.0
        tip_y = hinge - reach * math.cos(math.radians(80))
        tip_z = (boom_lo + boom_hi) / 2 + reach * math.sin(math.radians(80))
        trolley_y = STS_PARKED_TROLLEY_Y
    else:
        tip_y, tip_z = -58.0, boom_hi
        trolley_y = crane.trolley_y
    for bx in (-4.0, 4.0):
        x = xc + bx
        mb.span((x - 0.7, hinge, boom_lo), (x + 0.7, 52.0, boom_hi), boom)  # backreach
        if crane.boom_raised:
            mb.beam((x, hinge + 0.5, (boom_lo + boom_hi) / 2), (x, tip_y, tip_z), 1.4, white,
                    depth=3.0)
        else:
            mb.span((x - 0.7, tip_y, boom_lo), (x + 0.7, hinge, boom_hi), boom)  # outreach
        apex = (x, 30.0, 73.0)
        mb.beam((xc + 2 * bx, sea, top), apex, 1.1, main)  # A-frame front post
        mb.beam((xc + 2 * bx, land, top), apex, 1.1, main)  # A-frame rear strut
    mb.span((xc - 4.8, 29.2, 72.2), (xc + 4.8, 30.8, 74.0), main)  # apex tie
    ys = np.arange(-54.0 if not crane.boom_raised else 8.0, 50.0, 8.0)
    for y in ys:
        if abs(y - trolley_y) > 5.0:
            mb.span((xc - 3.4, y - 0.3, boom_lo), (xc + 3.4, y + 0.3, boom_lo + 0.6), white)
    sts_machinery(mb, crane, tiles, (boom_lo, boom_hi), (tip_y, tip_z), (30.0, 73.0))


def add_rtg(mb: MeshBuilder, r: RtgCrane, tiles: dict[str, Tile]) -> None:
    """Rubber-tyred gantry over a block: two leg frames on tyred bogies, girders (tyres,
    engine house, stairs, trolley and cab: :func:`simgen.harbour.machinery.rtg_machinery`)."""
    main = worn(tiles, r.colour)  # rust streaks, grime
    ya, yb = r.y0 + RTG_LEG_INSET, r.y1 - RTG_LEG_INSET
    for y in (ya, yb):
        for sx in (-RTG_LEG_X, RTG_LEG_X):
            x = r.x + sx
            mb.span((x - 0.45, y - 0.45, RTG_BOGIE_TOP), (x + 0.45, y + 0.45, 19.0), main)
        mb.span((r.x - 3.5, y - 0.4, 2.0), (r.x + 3.5, y + 0.4, 2.8), main)  # sill beam
        mb.span((r.x - 3.5, y - 0.4, 10.2), (r.x + 3.5, y + 0.4, 10.9), main)  # mid tie
        mb.span((r.x - 3.5, y - 0.5, 18.2), (r.x + 3.5, y + 0.5, 19.6), main)
        z0 = 3.0 if y == ya else RTG_HOUSE_TOP + 0.5  # above the engine house on yb's sill
        mb.beam((r.x - 3.2, y, z0), (r.x + 3.2, y, 17.8), 0.35, main)  # leg frame: an X
        mb.beam((r.x + 3.2, y, z0), (r.x - 3.2, y, 17.8), 0.35, main)
    for sx in (-RTG_LEG_X, RTG_LEG_X):
        mb.span((r.x + sx - 0.5, ya - 0.4, RTG_GIRDER[0]),
                (r.x + sx + 0.5, yb + 0.4, RTG_GIRDER[1]), main)  # girder
    rtg_machinery(mb, r, tiles)


def _local_box(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray, lo: Sequence[float],
               hi: Sequence[float], tiles: Tile | dict[str, Tile],
               faces: Iterable[str] = SIDES) -> None:
    """An axis-aligned box of a body frame (``rot``, ``origin``) given by local corners."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    mb.box(origin + rot @ ((lo + hi) / 2), (hi - lo) / 2, tiles, rot=rot, faces=faces)


def add_ship(mb: MeshBuilder, ship: Ship, tiles: dict[str, Tile]) -> None:
    """Hull with a raked bow, deck, hatch covers, accommodation, bridge and funnel."""
    rot, origin = ship_frame(ship)

    def world(outline: list[tuple[float, float]]) -> np.ndarray:
        pts = np.asarray(outline, np.float64)
        return pts @ rot[:2, :2].T + origin[:2]

    lh, bh = ship.length / 2, ship.beam / 2
    hull, plain = tiles[f"hull{ship.hull}"].sized(20.0), tiles[f"hullplain{ship.hull}"]
    outline = hull_outline(ship)
    if ship.house_height == 0.0:  # tug
        mb.prism(world(outline), WATER_Z - 1.5, WATER_Z + 2.0, plain, tiles["deck"])
        _local_box(mb, rot, origin, (-7, -3, WATER_Z + 2.0), (2, 3, WATER_Z + 4.5),
                   tiles["super"].sized(6.0, 2.5))
        _local_box(mb, rot, origin, (-4, -2.6, WATER_Z + 4.5), (1, 2.6, WATER_Z + 6.5),
                   tiles["bridge"])
        return
    bow = 0.18 * ship.length
    mb.prism(world(outline), WATER_Z - 3.0, SHIP_DECK_Z, hull, tiles["deck"])
    fore = [(lh - bow - 10, -bh + 0.3), (lh - bow, -bh + 0.3), (lh - 0.6, 0.0),
            (lh - bow, bh - 0.3), (lh - bow - 10, bh - 0.3)]
    mb.prism(world(fore), SHIP_DECK_Z, SHIP_DECK_Z + 2.5, plain, tiles["deck"])
    bays = ship_bays(ship)
    for bx in bays:
        _local_box(mb, rot, origin, (bx - 6.4, -bh + 1.6, SHIP_DECK_Z),
                   (bx + 6.4, bh - 1.6, SHIP_HATCH_TOP), tiles["hatch"])
    lash = tiles["lashing"]
    for gx in sorted({round(bx + side * SHIP_BAY / 2, 3) for bx in bays for side in (-1, 1)}):
        # lashing bridge between two bays: posts and a walkway deck across the hatches
        for py in (-bh + 1.8, 0.0, bh - 1.8):
            _local_box(mb, rot, origin, (gx - 0.3, py - 0.15, SHIP_DECK_Z),
                       (gx + 0.3, py + 0.15, SHIP_HATCH_TOP + LASHING_BRIDGE), lash,
                       faces=("+x", "-x", "+y", "-y"))
        _local_box(mb, rot, origin, (gx - 0.35, -bh + 1.6, SHIP_HATCH_TOP + LASHING_BRIDGE),
                   (gx + 0.35, bh - 1.6, SHIP_HATCH_TOP + LASHING_BRIDGE + 0.3), lash,
                   faces=SIDES + ("-z",))
    hz = SHIP_DECK_Z + ship.house_height
    _local_box(mb, rot, origin, (-lh + 10, -bh + 2, SHIP_DECK_Z), (-lh + 22, bh - 2, hz),
               {"*": tiles["super"].sized(8.0, 3.0), "+z": tiles["white"]})
    _local_box(mb, rot, origin, (-lh + 13, -bh - 1.5, hz), (-lh + 21, bh + 1.5, hz + 3.2),
               {"*": tiles["bridge"].sized(6.0), "+z": tiles["white"]},
               faces=("+x", "-x", "+y", "-y", "+z", "-z"))
    _local_box(mb, rot, origin, (-lh + 3.5, -3.2, SHIP_DECK_Z), (-lh + 9, 3.2, hz + 7.0),
               tiles["funnel"])


def _facade(mb: MeshBuilder, center: np.ndarray, right: np.ndarray, up: np.ndarray,
            cell: tuple[float, float], tile_at: Callable[[int, int], Tile]) -> None:
    """A wall split into cells of about ``cell`` metres, each textured by ``tile_at(i, j)``."""
    nu = max(1, round(2 * np.linalg.norm(right) / cell[0]))
    nv = max(1, round(2 * np.linalg.norm(up) / cell[1]))
    origin = center - right - up
    for i in range(nu):
        for j in range(nv):
            c = origin + (2 * i + 1) * right / nu + (2 * j + 1) * up / nv
            mb.face(c, right / nu, up / nv, tile_at(i, j))


def add_building(mb: MeshBuilder, b: Building, tiles: dict[str, Tile]) -> None:
    x0, y0, x1, y1 = b.rect
    h = b.height
    if b.kind in ("block", "skyline"):  # beyond the fence: simgen.harbour.hinterland
        add_city_building(mb, b, tiles)
        return
    if b.kind == "tank":
        r = (x1 - x0) / 2
        mb.cylinder((x0 + x1) / 2, (y0 + y1) / 2, r, 0.0, h, tiles["tank"], tiles["roof"], 16)
        return
    far = b.kind == "industrial"  # beyond the fence, seen from afar: coarse cells
    roof = tiles["roof"] if far else tiles["roof"].sized(12.0, 12.0)
    if b.kind == "office":
        wall = tiles[f"office{b.style}"]
        mb.span((x0, y0, 0.0), (x1, y1, h), {"*": wall.sized(4.0, 3.6), "+z": roof})
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        mb.span((cx - 4, cy - 3, h), (cx + 4, cy + 3, h + 2.5), tiles["clad1"].sized(4, 4))
        return
    clad, door = tiles[f"clad{b.style}"], tiles["door"]
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, h / 2])
    hx, hy, hz = (x1 - x0) / 2, (y1 - y0) / 2, h / 2
    doors = b.kind in ("warehouse", "workshop")
    for name in ("+x", "-x", "+y", "-y"):
        n, rt, up = (np.asarray(a, np.float64) for a in BOX_FACES[name])
        half = np.array([hx, hy, hz])
        front = doors and name == "-y"

        def tile_at(i: int, j: int, front: bool = front) -> Tile:
            return door if front and j == 0 and i % 3 == 1 else clad

        cell = (16.0, 12.0) if far else (4.5, 4.5)
        _facade(mb, c + n * half, rt * half, up * half, cell, tile_at)
    mb.face(c + np.array([0, 0, hz]), np.array([hx, 0, 0]), np.array([0, hy, 0]), roof)
    if b.kind == "warehouse":  # roof vents
        for vx in np.linspace(x0 + 8, x1 - 8, max(2, int((x1 - x0) // 15))):
            mb.span((vx - 1.2, c[1] - 1.2, h), (vx + 1.2, c[1] + 1.2, h + 1.2), tiles["clad1"])


def add_truck(mb: MeshBuilder, t: Truck, tiles: dict[str, Tile]) -> None:
    """A vehicle of ``t.kind``: a road truck (cab and flat trailer), a terminal tractor
    (low body, single offset cab, skeletal chassis), a parked chassis (landing legs) or a
    reach stacker. Local x runs to the front; the footprint is ``t.length`` long."""
    if t.kind in MACHINE_KINDS:  # straddle carriers, empty handlers
        add_machine(mb, t, tiles)
        return
    rot, origin = rot_z(t.yaw), np.array([t.x, t.y, 0.0])
    if t.kind == "reach":
        _reach_stacker(mb, rot, origin, tiles)
        return
    half = t.length / 2
    cab, paint = tiles[f"cab{t.cab}"], tiles[f"paint{t.cab}"]
    tyre, chassis = tiles["tyre"], tiles["chassis"]
    deck_end = half - t.front
    axles = [-half + 1.2, -half + 2.6] if t.trailer != "none" else []
    if t.kind == "road":
        front = half - 2.4
        _local_box(mb, rot, origin, (front, -1.25, 1.0), (half, 1.25, 3.6),
                   {"*": cab, "+z": paint, "-x": paint})
        _local_box(mb, rot, origin, (front - 0.8, -1.0, 0.5), (half, 1.0, 1.0), chassis)
        axles += [half - 1.4, front - 0.4]
    elif t.kind == "tractor":
        _local_box(mb, rot, origin, (deck_end - 1.2, -1.25, 0.45), (half, 1.25, 1.35), paint)
        _local_box(mb, rot, origin, (half - 2.3, 0.05, 1.35), (half - 0.2, 1.25, 3.2),
                   {"*": cab, "+z": paint})  # single offset cab
        _local_box(mb, rot, origin, (half - 3.0, -1.0, 1.35), (half - 2.6, -0.6, 2.9),
                   chassis)  # exhaust stack
        axles += [half - 1.0, deck_end - 0.4]
    if t.trailer == "none":
        pass
    elif t.kind == "road":
        _local_box(mb, rot, origin, (-half, -1.22, TRAILER_DECK - 0.3),
                   (deck_end, 1.22, TRAILER_DECK), chassis)
    else:  # skeletal chassis: two main beams, cross members, twistlock bolsters
        for sy in (-0.75, 0.45):
            _local_box(mb, rot, origin, (-half, sy, TRAILER_DECK - 0.35),
                       (deck_end, sy + 0.3, TRAILER_DECK - 0.05), chassis)
        for bx in (-half, deck_end - 0.3):
            _local_box(mb, rot, origin, (bx, -1.22, TRAILER_DECK - 0.3),
                       (bx + 0.3, 1.22, TRAILER_DECK), chassis)
        if t.kind == "chassis":  # landing legs under the front end
            for sy in (-0.9, 0.7):
                _local_box(mb, rot, origin, (deck_end - 2.0, sy, 0.0),
                           (deck_end - 1.8, sy + 0.2, TRAILER_DECK - 0.35), chassis)
    for ax in axles:  # both wheels of an axle as one box (the middle hides under the deck)
        _local_box(mb, rot, origin, (ax - 0.5, -1.24, 0.0), (ax + 0.5, 1.24, 1.0), tyre,
                   faces=("+x", "-x", "+y", "-y"))


def _reach_stacker(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray,
                   tiles: dict[str, Tile]) -> None:
    """A reach stacker (REACH_STACKER long and wide), boom raised to the front (+x)."""
    length, width, top = REACH_STACKER
    hl, hw = length / 2, width / 2
    body, dark, tyre = tiles["paint3"], tiles["chassis"], tiles["tyre"]
    _local_box(mb, rot, origin, (-hl, -hw + 0.3, 0.7), (hl - 1.6, hw - 0.3, 1.9), body)
    _local_box(mb, rot, origin, (-hl, -hw + 0.3, 1.9), (-hl + 1.4, hw - 0.3, 3.0), dark)
    _local_box(mb, rot, origin, (-1.6, 0.2, 1.9), (0.4, hw - 0.3, 4.2),
               {"*": tiles["cab3"], "+z": body})
    mb.beam(tuple(origin + rot @ np.array([-3.5, -0.6, 2.6])),
            tuple(origin + rot @ np.array([hl - 1.2, -0.6, top - 0.6])), 0.45, body)
    _local_box(mb, rot, origin, (hl - 1.9, -hw, top - 1.0), (hl - 0.5, hw, top), dark)
    for ax, r in ((hl - 3.2, 0.85), (-hl + 1.6, 0.7)):
        _local_box(mb, rot, origin, (ax - r, -hw, 0.0), (ax + r, hw, 2 * r), tyre,
                   faces=("+x", "-x", "+y", "-y"))


def add_car(mb: MeshBuilder, car: tuple[float, float, float, int], tiles: dict[str, Tile]) -> None:
    x, y, yaw, colour = car
    rot, origin = rot_z(yaw), np.array([x, y, 0.0])
    _local_box(mb, rot, origin, (-2.2, -0.9, 0.25), (2.2, 0.9, 0.95), tiles[f"paint{colour}"])
    _local_box(mb, rot, origin, (-1.3, -0.8, 0.95), (0.9, 0.8, 1.45), tiles["glass"])
    _local_box(mb, rot, origin, (-2.0, -0.8, 0.0), (2.0, 0.8, 0.25), tiles["tyre"],
               faces=("+x", "-x", "+y", "-y"))  # wheels and shadow gap under the body


def add_clutter(mb: MeshBuilder, lay: Layout, tiles: dict[str, Tile]) -> None:
    """Bollards, fenders, floodlight masts, street lamps, the perimeter fence, pallets."""
    x0, _, x1, terminal_end = lay.terminal
    galv = tiles["galv"]
    for x in np.arange(x0 + 8.0, x1 - 4.0, 16.0):
        mb.cylinder(float(x), 0.9, 0.32, 0.0, 0.85, tiles["rubber"], tiles["yellow"], 8)
        fx = float(x) + 8.0
        mb.span((fx - 1.0, -0.9, WATER_Z + 0.4), (fx + 1.0, -0.05, -0.3), tiles["rubber"],
                faces=("+x", "-x", "-y", "+z", "-z"))
    for mx, my in lay.masts:
        mb.cylinder(mx, my, 0.4, 0.0, 30.0, galv, galv, 8)
        mb.span((mx - 1.8, my - 1.8, 29.2), (mx + 1.8, my + 1.8, 30.4),
                {"*": tiles["lamp"], "+z": galv}, faces=SIDES + ("-z",))
    for lx, ly, d in lay.lamps:
        mb.cylinder(lx, ly, 0.14, 0.0, 10.0, galv, galv, 6)
        mb.beam((lx, ly, 9.8), (lx, ly + 2.6 * d, 9.9), 0.14, galv)
        mb.span((lx - 0.3, ly + 2.2 * d - 0.45, 9.6), (lx + 0.3, ly + 2.2 * d + 0.45, 9.8),
                {"*": galv, "-z": tiles["lamp"]}, faces=SIDES + ("-z",))
    # perimeter fence just outside the terminal (posts and rails)
    runs = [((x0 - 0.8, APRON_WIDTH), (x0 - 0.8, terminal_end + 0.8)),
            ((x1 + 0.8, APRON_WIDTH), (x1 + 0.8, terminal_end + 0.8)),
            ((x0 - 0.8, terminal_end + 0.8), (x1 + 0.8, terminal_end + 0.8))]
    for (ax, ay), (bx, by) in runs:
        length = math.hypot(bx - ax, by - ay)
        for s in np.arange(0.0, length + 0.01, 4.0):
            t = s / length
            px, py = ax + t * (bx - ax), ay + t * (by - ay)
            mb.span((px - 0.06, py - 0.06, 0.0), (px + 0.06, py + 0.06, 2.4), galv,
                    faces=("+x", "-x", "+y", "-y"))
        for z in (1.2, 2.3):
            mb.beam((ax, ay, z), (bx, by, z), 0.05, galv)
    for gx, ry0, ry1, height in lay.racks:  # reefer racks: posts between rows, walkways
        for k in range(0, ROWS_PER_BLOCK + 1, 2):
            py = ry0 + k * ROW_PITCH - 0.25 * (k == 0) + 0.25 * (k == ROWS_PER_BLOCK)
            mb.span((gx - 0.08, py - 0.08, 0.0), (gx + 0.08, py + 0.08, height + 1.1), galv,
                    faces=("+x", "-x", "+y", "-y"))
        for z in np.arange(HIGH_CUBE_HEIGHT, height, HIGH_CUBE_HEIGHT):
            mb.span((gx - 0.34, ry0 - 0.3, z + 0.05), (gx + 0.34, ry1 + 0.3, z + 0.15), galv,
                    faces=SIDES + ("-z",))
        mb.span((gx - 0.34, ry0 - 0.3, height), (gx + 0.34, ry1 + 0.3, height + 0.1), galv,
                faces=SIDES + ("-z",))
        mb.beam((gx, ry0 - 0.25, height + 1.05), (gx, ry1 + 0.25, height + 1.05), 0.05, galv)
    for px, py, layers in lay.pallets:
        mb.span((px - 0.6, py - 0.5, 0.0), (px + 0.6, py + 0.5, 0.15 * layers), tiles["wood"])
        if layers < 3:
            mb.span((px - 0.55, py - 0.45, 0.15 * layers), (px + 0.55, py + 0.45,
                                                             0.15 * layers + 1.1), tiles["wrap"])


#: Spacing of the regular grid lines of the land, metres: large areas are split into cells
#: this size so per-vertex fog and specular stay smooth (the sea: SEA_UV_CELL).
GROUND_CELL = 300.0
#: Inset of texcoords from the edge of a half-texture (roads, yard pavement), so filtering
#: does not bleed the other half in.
UV_INSET = 0.004

UvMap = Callable[[np.ndarray, np.ndarray], np.ndarray]


def slot_origin(block: Rect) -> float:
    """x of the first slot boundary of a yard block: its slots (SLOT_PITCH apart) are centred
    in it, as :func:`simgen.harbour.layout.plan_layout` places the stacks."""
    bx0, _, bx1, _ = block
    n_slots = int((bx1 - bx0) // SLOT_PITCH)
    return bx0 + ((bx1 - bx0) - n_slots * SLOT_PITCH) / 2


def _grid_lines(values: Iterable[float], lo: float, hi: float) -> np.ndarray:
    """Sorted, de-duplicated (1 mm) cut lines: the given edges plus every GROUND_CELL."""
    regular = np.arange(math.ceil(lo / GROUND_CELL), math.floor(hi / GROUND_CELL) + 1)
    v = np.sort(np.concatenate([np.asarray(list(values), np.float64), regular * GROUND_CELL]))
    return v[np.concatenate([[True], np.diff(v) > 1e-3])]


def _snap(lines: np.ndarray, value: float) -> int:
    return int(np.argmin(np.abs(lines - value)))


#: Depth of the skirt every land rectangle hangs below its edges, metres.
SKIRT_M = 0.5

#: Height of each land mesh's top, metres. No two meshes that share an edge lie in one plane:
#: MuJoCo stores each mesh re-centred in float32, so two meshes' copies of a shared edge differ
#: by ~1e-5 m, and where two tops at one height overlapped in a sliver the order in which the
#: renderer drew them chose the pixel's depth, class and colour. A step of a millimetre or two
#: gives a seam's pixels one nearest surface; the few ties left where two surfaces meet go the
#: same way every time (simgen.render.filament, *Draw order*).
LAND_Z: dict[str, float] = {"apron": 0.0, "pavement": 0.0, "hinterland": -0.001,
                            "road": -0.002}

#: How far the lower mesh's skirt leans out under the upper one at a shared edge, metres: from
#: its top's edge it slopes this far out and down, then hangs straight (the upper mesh's skirt
#: hangs on the edge itself). Two skirts back to back in one plane met a ray through the
#: hairline crack at one depth; a skirt set in from its top's edge instead left a gap that the
#: rasteriser's snapping opened to the sky now and then.
SKIRT_LEAN = 0.001


class _Ground:
    """Land rectangles cut on one global grid, each with a skirt hanging below its edges.

    Cracks between two merged meshes let the sky (depth 0) through as isolated pixels in the
    middle of the ground. Two causes, two fixes: (1) T-junctions, where one mesh's edge
    vertex lies mid-edge of its neighbour's; cutting every rectangle at every grid line gives
    both sides of a shared edge the same vertices. (2) MuJoCo re-centres and rotates each
    mesh into its inertial frame and stores it in float32, so two meshes' copies of the same
    vertex differ by rounding (~1e-5 m): a hairline gap remains. A ray through it passes
    below the edge of one of the two rectangles, so a vertical skirt under every edge where
    two meshes meet (part of its rectangle's mesh, so watertight with its quads) stops it
    there. Edges inside one mesh, on the quay line (y = 0, the quay wall hangs there) and on
    the world's edge get none. Neighbouring meshes' tops lie at different heights
    (:data:`LAND_Z`) and the lower one's skirt leans out under the upper (:data:`SKIRT_LEAN`),
    so hardly a pixel of a seam sees two surfaces at one depth (which the renderer's draw
    order decides).
    """

    def __init__(self, rects: Sequence[tuple[str, Rect]]) -> None:
        w = WORLD_HALF
        self.xs = _grid_lines([v for _, r in rects for v in (r[0], r[2])], -w, w)
        self.ys = _grid_lines([v for _, r in rects for v in (r[1], r[3])], -w, w)
        # which mesh owns each grid cell ("" = none): skirts go only where meshes meet
        self.owner = np.full((len(self.xs) - 1, len(self.ys) - 1), "", dtype=object)
        for name, rect in rects:
            i0, j0, i1, j1 = self._cells(rect)
            self.owner[i0:i1, j0:j1] = name

    def _cells(self, rect: Rect) -> tuple[int, int, int, int]:
        return (_snap(self.xs, rect[0]), _snap(self.ys, rect[1]), _snap(self.xs, rect[2]),
                _snap(self.ys, rect[3]))

    def add(self, mb: MeshBuilder, name: str, rect: Rect, uv: UvMap) -> None:
        """``rect`` of mesh ``name`` at its :data:`LAND_Z`, cut at the grid, texcoords
        ``uv(x, y)`` (an affine map), with skirts where it borders another mesh."""
        i0, j0, i1, j1 = self._cells(rect)
        for i in range(i0, i1):
            for j in range(j0, j1):
                a, b, c, d = self.xs[i], self.xs[i + 1], self.ys[j], self.ys[j + 1]
                x = np.array([a, b, b, a])
                y = np.array([c, c, d, d])
                mb.polygon(np.stack([x, y, np.full(4, LAND_Z[name])], -1), uv(x, y))
        self._skirts(mb, name, (i0, j0, i1, j1), uv)

    def _other(self, name: str, i: int, j: int) -> bool:
        """Whether cell (i, j) exists and belongs to a mesh other than ``name``."""
        inside = 0 <= i < self.owner.shape[0] and 0 <= j < self.owner.shape[1]
        return inside and self.owner[i, j] not in ("", name)

    def _upper(self, name: str, i: int, j: int) -> bool:
        """Whether ``name``'s top lies above that of the mesh owning cell (i, j) (by
        :data:`LAND_Z`, the name breaking a tie)."""
        other = self.owner[i, j]
        return (LAND_Z[name], name) > (LAND_Z[other], other)

    def _skirts(self, mb: MeshBuilder, name: str, cells: tuple[int, int, int, int],
                uv: UvMap) -> None:
        """Outward-facing quads from the mesh's top down SKIRT_M under the edges of ``cells``
        that border another mesh (inside one mesh the shared vertices are the same numbers,
        so no crack opens there).

        Where this mesh is the upper of the two, its skirt hangs straight down from the edge.
        Where it is the lower, its skirt slopes from the edge SKIRT_LEAN out and down under the
        upper mesh (its foot SKIRT_LEAN longer at each end, so the slopes of a corner meet),
        then hangs straight. Either way a skirt's top is its top's edge, vertex for vertex, so
        whatever the rasteriser's snapping opens between two meshes' edges shows a skirt, from
        either side; and no two surfaces of a seam lie in one plane.
        """
        i0, j0, i1, j1 = cells
        xs, ys, z = self.xs, self.ys, LAND_Z[name]
        s = z - SKIRT_M
        runs = []  # (start, end, neighbour cell), ordered so the face looks outward
        runs += [((xs[i], ys[j0]), (xs[i + 1], ys[j0]), (i, j0 - 1)) for i in range(i0, i1)
                 if self._other(name, i, j0 - 1)]  # south edge, facing -y
        runs += [((xs[i + 1], ys[j1]), (xs[i], ys[j1]), (i, j1)) for i in range(i0, i1)
                 if self._other(name, i, j1)]  # north edge, facing +y
        runs += [((xs[i0], ys[j + 1]), (xs[i0], ys[j]), (i0 - 1, j)) for j in range(j0, j1)
                 if self._other(name, i0 - 1, j)]  # west edge, facing -x
        runs += [((xs[i1], ys[j]), (xs[i1], ys[j + 1]), (i1, j)) for j in range(j0, j1)
                 if self._other(name, i1, j)]  # east edge, facing +x
        e = SKIRT_LEAN
        for (ax, ay), (bx, by), cell in runs:
            if self._upper(name, *cell):
                x, y = np.array([ax, bx, bx, ax]), np.array([ay, by, by, ay])
                mb.polygon(np.stack([x, y, np.array([s, s, z, z])], -1), uv(x, y))
                continue
            length = math.hypot(bx - ax, by - ay)
            tx, ty = (bx - ax) / length * e, (by - ay) / length * e  # along the edge
            ox, oy = ty, -tx  # outward, under the upper mesh
            # the slope's top is the edge itself, its foot reaches e past either end
            top_x, top_y = np.array([bx, ax]), np.array([by, ay])
            foot_x, foot_y = np.array([ax - tx, bx + tx]) + ox, np.array([ay - ty, by + ty]) + oy
            x, y = np.concatenate([foot_x, top_x]), np.concatenate([foot_y, top_y])
            mb.polygon(np.stack([x, y, np.array([z - e, z - e, z, z])], -1), uv(x, y))
            x, y = np.concatenate([foot_x, foot_x[::-1]]), np.concatenate([foot_y, foot_y[::-1]])
            mb.polygon(np.stack([x, y, np.array([s, s, z - e, z - e])], -1), uv(x, y))


def _affine_uv(u0: float, du_dx: float, du_dy: float, v0: float, dv_dx: float,
               dv_dy: float) -> UvMap:
    def uv(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.stack([u0 + du_dx * x + du_dy * y, v0 + dv_dx * x + dv_dy * y], -1)
    return uv


#: The meshes of :func:`ground_meshes` that rise nowhere above z = 0 (all but the quay wall):
#: the land (its top at z = 0 or just below, skirts below it) and the sea below that.
FLAT_GROUND: tuple[str, ...] = ("water", "apron", "pavement", "hinterland", "road")


def hatch_zones(lay: Layout) -> list[Rect]:
    """The yellow hatched no-stop zones on the apron: under every quay crane, a zone of
    textures.HATCH_ZONE_M along each of its two rails, centred on the crane (its legs and
    bogies, 8 m either side of its centre, stand in it)."""
    from simgen.harbour.textures import HATCH_ZONE_M

    zx, zy = HATCH_ZONE_M
    return [(c.x - zx / 2, ry - zy / 2, c.x + zx / 2, ry + zy / 2)
            for c in lay.sts for ry in STS_RAILS_Y]


def parking_bays(rect: Rect) -> tuple[float, float]:
    """(x0, x1): the stretch of car park ``rect`` its painted bays cover, from the first
    bay's west line to the last bay's east line (the park's ends are bare asphalt)."""
    cols = parking_columns(rect)
    half = CAR_BAY_M[0] / 2
    return float(cols[0] - half), float(cols[-1] + half)


def _parking_sides(park: Rect, depth: float) -> list[Rect]:
    """The two long sides of car park ``park`` that hold its bays, ``depth`` metres each
    (the near side first): the painted stretch of :func:`parking_bays` along x."""
    bx0, bx1 = parking_bays(park)
    return [(bx0, park[1], bx1, park[1] + depth), (bx0, park[3] - depth, bx1, park[3])]


def _partition(rect: Rect, holes: Sequence[Rect]) -> list[tuple[Rect, int]]:
    """``rect`` cut at the edges of ``holes`` (inside it, disjoint): every piece with the
    index of the hole it lies in, -1 outside them all."""
    x0, y0, x1, y1 = rect
    xs = sorted({x0, x1, *(v for h in holes for v in (h[0], h[2]) if x0 < v < x1)})
    ys = sorted({y0, y1, *(v for h in holes for v in (h[1], h[3]) if y0 < v < y1)})
    out = []
    for a, b in zip(xs[:-1], xs[1:], strict=True):
        for c, d in zip(ys[:-1], ys[1:], strict=True):
            mx, my = (a + b) / 2, (c + d) / 2
            inside = [k for k, h in enumerate(holes) if h[0] < mx < h[2] and h[1] < my < h[3]]
            out.append(((a, c, b, d), inside[0] if inside else -1))
    return out


def ground_meshes(lay: Layout) -> dict[str, MeshBuilder]:
    """Water, apron, pavement, hinterland, quay wall and roads, with repeating texcoords.

    Texcoords are world metres over each texture's tile size, so the textures repeat
    seamlessly. The land (apron, pavement, roads, hinterland at z = 0 or a millimetre or two
    below: :data:`LAND_Z`) is cut on one global grid (:class:`_Ground`), so neighbouring
    meshes share their edge vertices; the quay wall is cut at the same x lines. Yard blocks
    take the marked half of the pavement texture, aligned to their slots and rows; other
    pavement takes its plain half.
    """
    from simgen.harbour.textures import (  # metres per texture copy, tiles of a texture
        APRON_ROWS,
        HATCH_ROWS,
        PARK_ROWS,
        PARK_SIDE_M,
        PARK_TILE_M,
        TILE_M,
        YARD_TILE_M,
    )

    x0, _, x1, _ = lay.terminal
    out = {name: MeshBuilder() for name in ("water", "apron", "pavement", "hinterland",
                                            "quay_wall", "road")}
    # the apron around its hatched zones; the pavement around the car parks, which are
    # asphalt with painted bays (in the road mesh: the road texture's car park tile)
    zones = hatch_zones(lay)
    apron_rect = (x0, 0.0, x1, APRON_WIDTH)
    apron_parts = _partition(apron_rect, zones)
    parks = [(r[0], r[1], r[2], r[3]) for r in lay.parking]
    pavement_parts = [(rect, piece, k) for rect in lay.pavement
                      for piece, k in _partition(rect, parks)]
    park_parts = [(park, piece, side) for park in parks for piece, side in _partition(
        park, _parking_sides(park, PARK_SIDE_M))]
    land = ([("apron", piece) for piece, _ in apron_parts]
            + [("pavement", piece) for _, piece, k in pavement_parts if k < 0]
            + [("road", piece) for _, piece, _ in park_parts]
            + [("hinterland", r) for r in lay.hinterland] + [("road", r.rect) for r in lay.roads])
    ground = _Ground(land)

    def repeat(tile_m: float) -> UvMap:
        return _affine_uv(0.0, 1 / tile_m, 0.0, 0.0, 0.0, 1 / tile_m)

    out["water"] = sea_mesh()  # the sea: its own plane below the quay
    for rect in lay.hinterland:
        ground.add(out["hinterland"], "hinterland", rect, repeat(TILE_M["hinterland"]))
    half = 0.5 - 2 * UV_INSET
    blocks = {tuple(round(v, 6) for v in b) for b in lay.blocks}
    for rect, piece, k in pavement_parts:
        if k >= 0:  # under a car park
            continue
        rx0, ry0, rx1, ry1 = rect
        if tuple(round(v, 6) for v in rect) in blocks:  # slots and lanes across the block
            sx0 = slot_origin(rect)
            uv = _affine_uv(-sx0 / YARD_TILE_M, 1 / YARD_TILE_M, 0.0,
                            UV_INSET - ry0 * half / (ry1 - ry0), 0.0, half / (ry1 - ry0))
        else:  # plain pavement: the lower half, stretched across the rectangle
            uv = _affine_uv(0.0, 1 / YARD_TILE_M, 0.0,
                            0.5 + UV_INSET - ry0 * half / (ry1 - ry0), 0.0, half / (ry1 - ry0))
        ground.add(out["pavement"], "pavement", piece, uv)
    apron, quay, road_m = TILE_M["apron"], TILE_M["quay_wall"], TILE_M["road"]
    strip_v = APRON_ROWS / (APRON_ROWS + HATCH_ROWS)  # the apron strip's share of the rows
    for piece, k in apron_parts:
        if k < 0:
            uv = _affine_uv(0.0, 1 / apron, 0.0, 0.0, 0.0, strip_v / APRON_WIDTH)
        else:  # the zone's own tile, inset so filtering keeps the strip out
            zx0, zy0, zx1, zy1 = zones[k]
            v0, v1 = strip_v + UV_INSET, 1.0 - UV_INSET
            uv = _affine_uv(UV_INSET - zx0 * (1 - 2 * UV_INSET) / (zx1 - zx0),
                            (1 - 2 * UV_INSET) / (zx1 - zx0), 0.0,
                            v0 - zy0 * (v1 - v0) / (zy1 - zy0), 0.0, (v1 - v0) / (zy1 - zy0))
        ground.add(out["apron"], "apron", piece, uv)
    # road texture: v in [0, 0.5] = the marked road across its width, [0.5, 1] = plain
    # asphalt, of its first 512 rows (road_uv); then the car park tile (v from park_v)
    park_v = 512 / (512 + PARK_ROWS)

    def road_uv(u0: float, du_dx: float, du_dy: float, v0: float, dv_dx: float,
                dv_dy: float) -> UvMap:
        return _affine_uv(u0, du_dx, du_dy, park_v * v0, park_v * dv_dx, park_v * dv_dy)

    for park, piece, side in park_parts:
        py0, py1 = park[1], park[3]
        bx0, _ = parking_bays(park)
        k = (1 - park_v) / PARK_SIDE_M  # v per metre across the tile (asphalt at both
        if side == 0:  # the near side's bays                      ends: no inset needed)
            uv = _affine_uv(-bx0 / PARK_TILE_M, 1 / PARK_TILE_M, 0.0, park_v - py0 * k, 0.0, k)
        elif side == 1:  # the far side's, mirrored
            uv = _affine_uv(-bx0 / PARK_TILE_M, 1 / PARK_TILE_M, 0.0, park_v + py1 * k, 0.0, -k)
        else:  # the aisle and the ends: plain asphalt, as a junction
            qy0, qy1 = piece[1], piece[3]
            uv = road_uv(0.0, 1 / road_m, 0.0, 0.5 + 4 * UV_INSET - qy0 * (0.5 - 8 * UV_INSET)
                         / (qy1 - qy0), 0.0, (0.5 - 8 * UV_INSET) / (qy1 - qy0))
        ground.add(out["road"], "road", piece, uv)
    for a, b in zip(ground.xs[:-1], ground.xs[1:], strict=True):  # cut where the land is
        out["quay_wall"].polygon(
            np.array([[a, 0, WATER_Z - 0.5], [b, 0, WATER_Z - 0.5], [b, 0, 0.0], [a, 0, 0.0]]),
            np.array([[a / quay, 1.0], [b / quay, 1.0], [b / quay, 0.0], [a / quay, 0.0]]))
    eps = UV_INSET
    for road in lay.roads:
        rx0, ry0, rx1, ry1 = road.rect
        if road.axis == "x":  # u along x, v across y
            uv = road_uv(0.0, 1 / road_m, 0.0, eps - ry0 * (0.5 - 2 * eps) / (ry1 - ry0),
                         0.0, (0.5 - 2 * eps) / (ry1 - ry0))
        elif road.axis == "y":  # travel along y: u runs along y, v across x (from rx1)
            uv = road_uv(0.0, 0.0, 1 / road_m, eps + rx1 * (0.5 - 2 * eps) / (rx1 - rx0),
                         -(0.5 - 2 * eps) / (rx1 - rx0), 0.0)
        else:
            uv = road_uv(0.0, 1 / road_m, 0.0, 0.5 + 4 * eps - ry0 * (0.5 - 8 * eps)
                         / (ry1 - ry0), 0.0, (0.5 - 8 * eps) / (ry1 - ry0))
        ground.add(out["road"], "road", road.rect, uv)
    return out


#: The sea's texcoords are warped (:func:`sea_uv`): (amplitude m, wavelength m, direction
#: rad, phase rad) of the sinusoids displacing u and v. Long ones shift neighbouring copies
#: of the 160 m water tile by tens of metres against each other, short ones by a few metres
#: where the long ones are flat, so no copy lines up with the next: the tile shows no
#: repeat. The warp's slope (its Jacobian's distance from the identity) stays under 0.5,
#: 0.26 in the median: the waves stretch a little from place to place and never fold.
SEA_WARP_U = ((26.0, 1130.0, 0.35, 0.4), (17.0, 770.0, 2.2, 2.1), (4.0, 215.0, 1.1, 4.4),
              (3.0, 163.0, 2.9, 0.9))
SEA_WARP_V = ((24.0, 1010.0, 1.4, 5.2), (18.0, 690.0, 2.9, 1.3), (4.0, 197.0, 0.2, 3.0),
              (3.0, 151.0, 1.9, 5.9))
#: The sea mesh's cells, metres: small enough that its piecewise-linear texcoords follow the
#: warp (its shortest wavelength over nearly four cells, a metre off the sinusoid at most),
#: out to SEA_NEAR_M from the origin along x and y (the terminal and the water the drones
#: see); beyond it, where the short sinusoids have faded out (over SEA_TAPER_M), cells of
#: SEA_FAR_CELL. The lines run across the whole sea, so cells meet without T-junctions.
SEA_UV_CELL, SEA_FAR_CELL = 40.0, 300.0
SEA_NEAR_M, SEA_TAPER_M = 600.0, 150.0
#: Sinusoids shorter than this fade out towards the coarse cells.
_SHORT_WARP_M = 300.0


def _warp(x: np.ndarray, y: np.ndarray, terms) -> np.ndarray:
    reach = np.maximum(np.abs(x), np.abs(y))
    near = 1.0 - np.clip((reach - (SEA_NEAR_M - SEA_TAPER_M)) / SEA_TAPER_M, 0.0, 1.0)
    near = near * near * (3 - 2 * near)  # smoothstep: 1 inside, 0 from SEA_NEAR_M out
    out = np.zeros(np.broadcast(x, y).shape)
    for amp, lam, angle, phase in terms:
        wave = amp * np.sin(2 * np.pi * (x * np.cos(angle) + y * np.sin(angle)) / lam + phase)
        out += wave * near if lam < _SHORT_WARP_M else wave
    return out


def sea_uv(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Texcoords of the sea at world (x, y) metres: the water tile (TILE_M["water"]) laid
    over the warped plane (x + du, y + dv) (:data:`SEA_WARP_U`, :data:`SEA_WARP_V`).

    Returns:
        (..., 2) float64 (u, v), in copies of the tile.
    """
    from simgen.harbour.textures import TILE_M

    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    tile = TILE_M["water"]
    return np.stack([(x + _warp(x, y, SEA_WARP_U)) / tile,
                     (y + _warp(x, y, SEA_WARP_V)) / tile], -1)


def sea_mesh() -> MeshBuilder:
    """The sea: the plane z = WATER_Z in front of the quay (y < 0) out to WORLD_HALF, in
    cells whose corners carry :func:`sea_uv` (SEA_UV_CELL near, SEA_FAR_CELL far)."""
    w, near = WORLD_HALF, SEA_NEAR_M
    far = np.linspace(near, w, round((w - near) / SEA_FAR_CELL) + 1)
    fine = np.linspace(-near, near, round(2 * near / SEA_UV_CELL) + 1)
    xs = np.unique(np.concatenate([-far, fine, far]))
    ys = xs[xs <= 0.0]
    uv = sea_uv(xs[:, None], ys[None, :])  # (nx, ny, 2)
    sea = MeshBuilder()
    for i in range(len(xs) - 1):
        for j in range(len(ys) - 1):
            a, b, c, d = xs[i], xs[i + 1], ys[j], ys[j + 1]
            sea.polygon(np.array([[a, c, WATER_Z], [b, c, WATER_Z], [b, d, WATER_Z],
                                  [a, d, WATER_Z]]),
                        np.array([uv[i, j], uv[i + 1, j], uv[i + 1, j + 1], uv[i, j + 1]]))
    return sea


#: Heights of the foam above the water surface, metres (apart, so they never fight): the
#: wash along the quay wall, the rings around the hulls, a wake's Kelvin arms, its trail.
FOAM_QUAY_DZ, FOAM_HULL_DZ, WAKE_ARM_DZ, WAKE_TRAIL_DZ = 0.03, 0.06, 0.045, 0.075
#: The arms of a Kelvin wake run 19.47 degrees off the boat's track (arcsin 1/3, for any speed
#: in deep water); the trail and arms' sizes: textures.WAKE_LENGTH_M and the lines after it.
KELVIN_ANGLE = math.asin(1.0 / 3.0)
#: Inset of the wake's u from the texture's ends (its u runs once along the strip; the
#: texture repeats, so filtering would bleed the stern's foam into the far end).
WAKE_U_INSET = 0.002


def hull_outline(ship: Ship) -> np.ndarray:
    """(n, 2) local (x to the bow, y to port) waterline outline of a hull, counter-clockwise:
    a tug's short bow, or a ship's raked bow over 18 % of its length and chamfered stern."""
    lh, bh = ship.length / 2, ship.beam / 2
    if ship.house_height == 0.0:  # tug
        outline = [(-lh + 1, -bh), (lh - 5, -bh), (lh, 0), (lh - 5, bh), (-lh + 1, bh),
                   (-lh, bh - 1), (-lh, -bh + 1)]
    else:
        bow = 0.18 * ship.length
        outline = [(-lh + 3, -bh), (lh - bow, -bh), (lh, 0), (lh - bow, bh), (-lh + 3, bh),
                   (-lh, bh - 3), (-lh, -bh + 3)]
    return np.asarray(outline, np.float64)


def _wake_strip(mb: MeshBuilder, strip: str, start: np.ndarray, direction: np.ndarray,
                length: float, widths: tuple[float, float], z: float) -> None:
    """A wake strip from ``start`` (world xy) along unit ``direction``: the foam texture's
    ``strip`` rows across it, its columns once along it (u 0..1 from the boat)."""
    from simgen.harbour.textures import foam_v

    side = np.array([-direction[1], direction[0]])
    end = start + length * direction
    corners = [start - widths[0] / 2 * side, end - widths[1] / 2 * side,
               end + widths[1] / 2 * side, start + widths[0] / 2 * side]
    lo, hi = WAKE_U_INSET, 1.0 - WAKE_U_INSET
    v0, v1 = foam_v(strip)
    mb.polygon(np.array([[*c, z] for c in corners]),
               np.array([[lo, v0], [hi, v0], [hi, v1], [lo, v1]]))


def foam_mesh(lay: Layout) -> MeshBuilder:
    """Foam on the water (its own material, class water), on the foam texture's two strips
    (:func:`simgen.harbour.textures.foam_texture`):

    * wash along the quay wall the length of the terminal and a ring around every hull at
      the waterline, FOAM_ACROSS_M wide: u along the edge (metres / FOAM_TILE_M), v from the
      wash strip's row 0 at the wall or hull outwards;
    * the wake of every boat under way (the tugs): a trail astern and two Kelvin arms from
      the bow, each its strip's rows across, u 0..1 along.
    """
    from simgen.harbour.textures import (
        FOAM_ACROSS_M,
        FOAM_TILE_M,
        WAKE_ARM_M,
        WAKE_LENGTH_M,
        WAKE_STERN_M,
        WAKE_WIDTH_M,
        foam_v,
    )

    mb = MeshBuilder()
    x0, _, x1, _ = lay.terminal
    z = WATER_Z + FOAM_QUAY_DZ
    v1 = foam_v("wash")[1]
    xs = np.linspace(x0 - 60.0, x1 + 60.0, max(2, math.ceil((x1 - x0 + 120.0) / 150.0)) + 1)
    for a, b in zip(xs[:-1], xs[1:], strict=True):
        mb.polygon(np.array([[a, -FOAM_ACROSS_M, z], [b, -FOAM_ACROSS_M, z], [b, 0.0, z],
                             [a, 0.0, z]]),
                   np.array([[a / FOAM_TILE_M, v1], [b / FOAM_TILE_M, v1],
                             [b / FOAM_TILE_M, 0.0], [a / FOAM_TILE_M, 0.0]]))
    for ship in lay.ships:
        rot, origin = ship_frame(ship)
        pts = hull_outline(ship) @ rot[:2, :2].T + origin[:2]
        zh = WATER_Z + FOAM_HULL_DZ
        along = 0.0
        for p, q in zip(pts, np.roll(pts, -1, axis=0), strict=True):
            edge = q - p
            length = float(np.hypot(*edge))
            out = np.array([edge[1], -edge[0]]) / length  # outward for a CCW outline
            u0, u1 = along / FOAM_TILE_M, (along + length) / FOAM_TILE_M
            po, qo = p + FOAM_ACROSS_M * out, q + FOAM_ACROSS_M * out
            mb.polygon(np.array([[*p, zh], [*po, zh], [*qo, zh], [*q, zh]]),
                       np.array([[u0, 0.0], [u0, v1], [u1, v1], [u1, 0.0]]))
            along += length
        if not under_way(ship):
            continue
        ahead = rot[:2, 0]  # the bow's direction
        lh = ship.length / 2
        _wake_strip(mb, "trail", origin[:2] - (lh - 1.0) * ahead, -ahead, WAKE_LENGTH_M,
                    (WAKE_STERN_M, WAKE_WIDTH_M), WATER_Z + WAKE_TRAIL_DZ)
        for sign in (-1.0, 1.0):
            c, s = math.cos(sign * KELVIN_ANGLE), math.sin(sign * KELVIN_ANGLE)
            arm = np.array([[c, -s], [s, c]]) @ -ahead
            _wake_strip(mb, "arm", origin[:2] + (lh - 0.5) * ahead, arm, WAKE_ARM_M[0],
                        (WAKE_ARM_M[1], WAKE_ARM_M[1]), WATER_Z + WAKE_ARM_DZ)
    return mb
