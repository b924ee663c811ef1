"""The world past the fence: a port city's edge around the terminal.

:func:`plan_hinterland` lays a road grid over the land beyond the terminal and gives every
parcel between the roads a use, all drawn from the harbour seed (its own stream):

- beside the terminal, one side an empty-container depot (a neighbouring yard: lessor boxes
  stacked 3-7 high on concrete, a repair shed) and the other rail sidings;
- behind the ring road, logistics (warehouses with trucks at their docks), depots and
  industry, then a rail corridor across the whole width with trains (container flats, box and
  tank wagons) on the tracks of the hinterland texture (:func:`~simgen.harbour.textures.
  hinterland_texture` lays four tracks every 150 m);
- then city blocks of buildings of varied heights with window facades and textured roofs,
  and beyond FAR_M a coarse skyline of taller blocks, which the look's fog turns into a hazy
  silhouette at the horizon (aerial perspective from the same fog as everything else).

Classes: buildings (the skyline too: it is geometry, with exact depth inside ZFAR) are
``building``, the roads ``road``, rail and parcels ``ground``, wagons, cars and trucks
``vehicle``, the depot's boxes and the wagons' loads ``container``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simgen.harbour.config import (
    CONTAINER_20FT,
    CONTAINER_40FT,
    ROAD_WIDTH,
    ROW_PITCH,
    TEXTURE_CELL,
    WORLD_HALF,
    SceneConfig,
)
from simgen.harbour.mesh import MeshBuilder, Tile, rot_z
from simgen.harbour.parts import (
    CAR_PAINTS,
    Building,
    Road,
    Truck,
    add_vehicle,
    flight_area,
    overlaps,
)

#: Buildings whose centre lies farther than this from the flight area's centre cast no
#: shadow (their own mesh, out of the shadow maps: under the fog a shadow there shows little).
SHADOW_M = 420.0
#: Parcels farther than this get the coarse skyline, nearer ones city blocks.
FAR_M = 680.0
#: No building's corner lies farther than this from the flight area's centre.
SKYLINE_M = 790.0
#: Nothing is planned beyond this distance (the far plane, ZFAR, is 1000 m from the camera).
LIMIT_M = 900.0
#: Traffic drives on hinterland roads within this distance.
TRAFFIC_M = 400.0
#: The hinterland texture's rail siding: tracks at y = 150 k + 100 + 4.5 i (i = 0..3).
RAIL_PERIOD, RAIL_FIRST, RAIL_PITCH, RAIL_TRACKS = 150.0, 100.0, 4.5, 4
#: City facade tile: 4 bays x 4 floors of 3.5 m.
FLOOR_M = 3.5
CITY_FACADES, CITY_ROOFS = 6, 4


@dataclass(frozen=True)
class Wagon:
    """A rail wagon: centre, length, kind ("flat", "box", "tank"), vehicle palette index."""

    x: float
    y: float
    length: float
    kind: str
    colour: int


def _far(lay_center: tuple[float, float], rect: Sequence[float]) -> float:
    cx, cy = (rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2
    return math.hypot(cx - lay_center[0], cy - lay_center[1])


def plan_hinterland(config: SceneConfig, lay, rng: np.random.Generator, stacker) -> None:
    """Roads, parcels, buildings, depot stacks, trains and traffic beyond the fence.

    Replaces ``lay.hinterland`` by the parcels that keep the hinterland texture (rail,
    industry), adds the roads to ``lay.roads``, the paved parcels (depot, logistics, city) to
    ``lay.pavement``, buildings, trucks, cars, wagons and containers; the land stays one
    partition at z = 0.
    """

    x0, _, x1, te = lay.terminal
    # the sheds and tanks layout.py scatters beyond the fence give way to the planned land
    lay.buildings[:] = [b for b in lay.buildings if b.kind not in ("industrial", "tank")]
    w = WORLD_HALF
    fx0, fx1, fy0, fy1 = flight_area(config)
    centre = ((fx0 + fx1) / 2, (fy0 + fy1) / 2)
    rw = ROAD_WIDTH
    ring = te + 10.0
    k = math.ceil((ring + rw + 60.0 - RAIL_FIRST) / RAIL_PERIOD)
    rail_lo = k * RAIL_PERIOD + RAIL_FIRST - 10.0
    rail_hi = rail_lo + 10.0 + RAIL_PITCH * (RAIL_TRACKS - 1) + 10.0
    hroads = [ring, rail_hi + 2.0]
    while hroads[-1] + rw + 150.0 < w:
        hroads.append(hroads[-1] + rw + float(rng.uniform(118.0, 150.0)))
    # vertical roads: (x of the left edge, y where they start)
    left, right = x0 - 30.0 - rw, x1 + 30.0
    vroads = [(left, 0.0), (right, 0.0)]
    step = float(rng.uniform(210.0, 250.0))
    while vroads[-2][0] - step > -w + 20.0:
        vroads += [(vroads[-2][0] - step, 0.0), (vroads[-1][0] + step, 0.0)]
    vroads.append(((x0 + x1) / 2 - rw / 2 + float(rng.uniform(-50.0, 50.0)), ring + rw))
    vroads.sort()

    # ---- roads: horizontal ones across the world, vertical ones cut at the crossings
    first_road = len(lay.roads)
    for hy in hroads:
        cuts = [vx for vx, vy in vroads if vy <= hy]
        xa = -w
        for vx in cuts:
            lay.roads.append(Road((xa, hy, vx, hy + rw), "x"))
            lay.roads.append(Road((vx, hy, vx + rw, hy + rw), "plain"))
            xa = vx + rw
        lay.roads.append(Road((xa, hy, w, hy + rw), "x"))
    for vx, vy in vroads:
        ya = vy
        for hy in hroads:
            if hy < vy:
                continue
            lay.roads.append(Road((vx, ya, vx + rw, hy), "y"))
            ya = hy + rw
        lay.roads.append(Road((vx, ya, vx + rw, w), "y"))

    # ---- parcels between the roads
    rows = [(0.0, ring)] + [(a + rw, b) for a, b in zip(hroads, hroads[1:] + [w], strict=True)]
    side = 1 if rng.random() < 0.5 else -1  # which side of the terminal holds the depot
    parcels: list[tuple[tuple[float, float, float, float], str]] = []
    for r, (ya, yb) in enumerate(rows):
        cuts = [vx for vx, vy in vroads if vy <= ya]
        edges = [-w] + [v for vx in cuts for v in (vx, vx + rw)] + [w]
        for ca, cb in zip(edges[0::2], edges[1::2], strict=True):
            rect = (ca, ya, cb, yb)
            if r == 0 and ca < x1 and cb > x0:  # around the terminal: a U of buffer land
                parcels += [((ca, 0.0, x0, ring), "buffer"), ((x1, 0.0, cb, ring), "buffer"),
                            ((x0, te, x1, ring), "buffer")]
                continue
            if r == 0:
                near = (cb == left) or (ca == right + rw)
                depot_side = (cb == left) == (side < 0)
                use = ("depot" if depot_side else "rail") if near else "industrial"
            elif r == 1:
                parcels.append(((ca, rail_lo, cb, yb), "rail"))
                rect = (ca, ya, cb, rail_lo)
                use = str(rng.choice(["logistics", "depot", "industrial"], p=[0.5, 0.15, 0.35]))
            else:
                use = "city"
            parcels.append((rect, use))
    lay.hinterland = []
    for rect, use in parcels:
        d = _far(centre, rect)
        if use in ("city", "industrial") and d > FAR_M:
            use = "skyline"
        if d > LIMIT_M + 150.0 or use in ("buffer", "rail", "industrial"):
            lay.hinterland.append(rect)
        else:
            lay.pavement.append(rect)
        if d > LIMIT_M:
            continue
        plan = {"depot": _depot, "rail": _rail, "industrial": _industrial, "city": _city,
                "skyline": _skyline, "logistics": _logistics}.get(use)
        if plan is not None:
            plan(rect, rng, lay, stacker, Building)

    # no building reaches past the far plane from a camera (cameras stay within ~200 m of
    # the flight area's centre, ZFAR is 1000 m): a clipped one would show sky through it
    lay.buildings[:] = [b for b in lay.buildings if max(
        math.hypot(x - centre[0], y - centre[1]) for x in b.rect[0::2] for y in b.rect[1::2])
        <= SKYLINE_M]
    # ---- traffic on the roads near the terminal: cars and road trucks in both lanes
    paints = np.asarray(CAR_PAINTS)
    for road in lay.roads[first_road:]:
        if road.axis == "plain":
            continue
        rx0, ry0, rx1, ry1 = road.rect
        along_x = road.axis == "x"
        lo, hi = (rx0, rx1) if along_x else (ry0, ry1)
        for off, yaw in ((3.0, math.pi), (9.0, 0.0)) if along_x else ((3.0, -math.pi / 2),
                                                                      (9.0, math.pi / 2)):
            c = lo + 6.0 + float(rng.exponential(40.0))
            while c < hi - 12.0:
                x, y = (c, ry0 + off) if along_x else (rx0 + off, c)
                if math.hypot(x - centre[0], y - centre[1]) > TRAFFIC_M:
                    c += 40.0
                    continue
                if rng.random() < 0.88:
                    lay.cars.append((float(x), float(y), yaw,
                                     int(rng.choice(len(paints), p=paints))))
                    c += 4.4 + 6.0 + float(rng.exponential(60.0))
                else:
                    trailer = str(rng.choice(["40", "20", "none"], p=[0.6, 0.25, 0.15]))
                    t = Truck(float(x), float(y), yaw, int(rng.integers(6)), trailer, "road")
                    if c + t.length > hi - 6.0:
                        break
                    cx = c + t.length / 2
                    t = Truck(*((cx, ry0 + off) if along_x else (rx0 + off, cx)), yaw,
                              t.cab, trailer, "road")
                    add_vehicle(lay, stacker, t, rng.random() < 0.7, along_x)
                    c += t.length + 8.0 + float(rng.exponential(60.0))


def _stack_run(rng: np.random.Generator, stacker, x: float, y: float, z: float, forty: bool,
               tiers: int, along_x: bool = True) -> None:
    """A stack of ``tiers`` boxes from the yard's paint allocator and high-cube count (the
    depot's and the wagons' boxes keep the fleet shares and six high cubes in ten)."""
    stacker.stack(x, y, z, forty, tiers, along_x=along_x)


def _depot(rect, rng, lay, stacker, Building) -> None:
    """An empty-container depot: lanes of six rows stacked 3-7 high, a repair shed."""
    x0, y0, x1, y1 = rect
    shed = (x0 + 10.0, y0 + 8.0, x0 + 10.0 + float(rng.uniform(40, 60)),
            y0 + 8.0 + float(rng.uniform(22, 30)))
    lay.buildings.append(Building("workshop", shed, float(rng.uniform(8, 11)),
                                  int(rng.integers(5))))
    lane_y = shed[3] + 14.0
    depth = 6 * ROW_PITCH
    lanes = 0
    while lane_y + depth < y1 - 8.0 and lanes < 3:
        forty = rng.random() < 0.7
        pitch = CONTAINER_40FT[0] + 0.8 if forty else CONTAINER_20FT[0] + 0.45
        xs = np.arange(x0 + 12.0 + pitch / 2, x1 - 12.0 - pitch / 2, pitch)
        for xc in xs:
            if rng.random() < 0.2:
                continue
            base = int(rng.integers(3, 8))
            for row in range(6):
                tiers = int(np.clip(base + rng.integers(-1, 2), 1, 7))
                _stack_run(rng, stacker, float(xc), lane_y + (row + 0.5) * ROW_PITCH, 0.0,
                           forty, tiers)
        lane_y += depth + float(rng.uniform(14.0, 20.0))
        lanes += 1


def _trains(rect, rng, lay, stacker, tracks: Sequence[float]) -> None:
    x0, _, x1, _ = rect
    kinds = ("flat", "box", "tank")
    for ty in tracks:
        if rng.random() < 0.3:
            continue
        kind_p = rng.dirichlet((3.0, 1.0, 1.0))
        x = x0 + 8.0 + float(rng.uniform(0.0, 0.4)) * (x1 - x0)
        end = x1 - 8.0 - float(rng.uniform(0.0, 0.2)) * (x1 - x0)
        colour = int(rng.integers(9))
        while True:
            kind = str(rng.choice(kinds, p=kind_p))
            length = {"flat": 19.7, "box": 15.8, "tank": 16.6}[kind]
            if x + length > end:
                break
            wagon = Wagon(x + length / 2, float(ty), length, kind, colour if kind != "flat"
                          else int(rng.choice([5, 6, 8])))
            lay.wagons.append(wagon)
            if kind == "flat" and rng.random() < 0.85:
                if rng.random() < 0.7:
                    _stack_run(rng, stacker, wagon.x, ty, WAGON_DECK, True, 1)
                else:
                    for dx in (-3.3, 3.3):
                        _stack_run(rng, stacker, wagon.x + dx, ty, WAGON_DECK, False, 1)
            x += length + 1.2


def _rail(rect, rng, lay, stacker, Building) -> None:
    """Sidings: trains on the texture's tracks inside ``rect``, a signal box."""
    x0, y0, x1, y1 = rect
    tracks = [k * RAIL_PERIOD + RAIL_FIRST + i * RAIL_PITCH
              for k in range(int(y0 // RAIL_PERIOD) - 1, int(y1 // RAIL_PERIOD) + 2)
              for i in range(RAIL_TRACKS)]
    tracks = [t for t in tracks if y0 + 3.0 < t < y1 - 3.0]
    _trains(rect, rng, lay, stacker, tracks)
    if y1 - y0 > 60.0:  # room beside the sidings: a shed
        _industrial(rect, rng, lay, stacker, Building, avoid=tracks, n=3)


def _industrial(rect, rng, lay, stacker, Building, avoid: Sequence[float] = (), n: int = 6
                ) -> None:
    """Sheds and halls of 6-22 m, now and then a few tanks."""

    x0, y0, x1, y1 = rect
    taken: list = []
    for _ in range(n * 3):
        if len(taken) >= n:
            break
        wd, dp = float(rng.uniform(24, 80)), float(rng.uniform(18, 50))
        if x1 - x0 < wd + 16 or y1 - y0 < dp + 16:
            continue
        x, y = float(rng.uniform(x0 + 8, x1 - 8 - wd)), float(rng.uniform(y0 + 8, y1 - 8 - dp))
        r = (x, y, x + wd, y + dp)
        if overlaps(r, taken, 8.0) or any(y - 4 < t < y + dp + 4 for t in avoid):
            continue
        taken.append(r)
        lay.buildings.append(Building("industrial", r, float(rng.uniform(6, 22)),
                                      int(rng.integers(5))))
    if rng.random() < 0.35 and not avoid:
        for _ in range(6):
            rad = float(rng.uniform(7, 13))
            x, y = float(rng.uniform(x0 + rad + 6, x1 - rad - 6)), float(
                rng.uniform(y0 + rad + 6, y1 - rad - 6))
            r = (x - rad, y - rad, x + rad, y + rad)
            if x1 - x0 > 2 * rad + 12 and not overlaps(r, taken, 5.0):
                taken.append(r)
                lay.buildings.append(Building("tank", r, float(rng.uniform(10, 20)), 0))


def _logistics(rect, rng, lay, stacker, Building) -> None:
    """Warehouses with trucks at their docks."""

    x0, y0, x1, y1 = rect
    x = x0 + 10.0
    while x + 60.0 < x1 - 10.0:
        wd = min(float(rng.uniform(60, 130)), x1 - 10.0 - x)
        dp = min(float(rng.uniform(36, 55)), y1 - y0 - 40.0)
        if dp < 20.0:
            return
        by0 = y1 - 8.0 - dp
        lay.buildings.append(Building("warehouse", (x, by0, x + wd, y1 - 8.0),
                                      float(rng.uniform(10, 15)), int(rng.integers(5))))
        for dx in np.arange(x + 6.0, x + wd - 6.0, 5.0):  # trucks backed up to the docks
            if rng.random() < 0.2:
                t = Truck(float(dx), by0 - 9.0, -math.pi / 2, int(rng.integers(6)), "40", "road")
                add_vehicle(lay, stacker, t, rng.random() < 0.5, False)
        x += wd + float(rng.uniform(14, 30))


def _city(rect, rng, lay, stacker, Building, far: bool = False) -> None:
    """A city block: lots of 30-60 m along the street, two deep, built 2-14 floors high (the
    skyline: 5-26 floors, larger lots), now and then a lot left as a car park."""
    x0, y0, x1, y1 = rect
    lot_w = (30.0, 60.0) if far else (28.0, 60.0)
    x = x0 + 4.0
    while x < x1 - 20.0:
        lw = min(float(rng.uniform(*lot_w)), x1 - 4.0 - x)
        for ya, yb in ((y0 + 4.0, (y0 + y1) / 2 - 3.0), ((y0 + y1) / 2 + 3.0, y1 - 4.0)):
            if lw < 14.0 or rng.random() < (0.25 if far else 0.12):
                continue
            inset = float(rng.uniform(1.0, 5.0))
            r = (x + inset, ya + inset, x + lw - inset, yb - float(rng.uniform(0.0, 6.0)))
            if r[3] - r[1] < 10.0:
                continue
            floors = int(rng.integers(4, 22)) if far else int(
                np.clip(rng.lognormal(math.log(4.5), 0.6), 2, 14))
            style = int(rng.integers(CITY_FACADES * CITY_ROOFS))
            lay.buildings.append(Building("skyline" if far else "block", r, floors * FLOOR_M,
                                          style))
        x += lw + float(rng.uniform(4.0, 10.0))


def _skyline(rect, rng, lay, stacker, Building) -> None:
    _city(rect, rng, lay, stacker, Building, far=True)


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------

#: Deck height of a container flat wagon (the box's floor): a trailer's, so every box still
#: rests on a known floor (tests/test_harbour.py).
WAGON_DECK = 1.45


def add_city_building(mb: MeshBuilder, b, tiles: dict[str, Tile]) -> None:
    """A city block or a skyline block: window facades (one tile per 4 bays x 4 floors) and a
    textured flat roof, with a plant room on the taller ones."""
    x0, y0, x1, y1 = b.rect
    h = b.height
    facade = tiles[f"city{b.style % CITY_FACADES}"]
    roof = tiles[f"croof{(b.style // CITY_FACADES) % CITY_ROOFS}"]
    cell = 4 * FLOOR_M
    if b.kind == "skyline":
        facade = facade.sized(2 * cell, 2 * cell)
    else:
        facade = facade.sized(cell, cell)
    mb.span((x0, y0, 0.0), (x1, y1, h), {"*": facade, "+z": roof})
    if h > 20.0 and b.kind == "block":
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        sx, sy = min(6.0, (x1 - x0) / 4), min(4.0, (y1 - y0) / 4)
        mb.span((cx - sx, cy - sy, h), (cx + sx, cy + sy, h + 3.0),
                {"*": tiles["clad1"].sized(4, 4), "+z": tiles["roof"]})


def add_wagon(mb: MeshBuilder, wagon: Wagon, tiles: dict[str, Tile]) -> None:
    """A rail wagon along x on two bogies: a container flat, a box wagon or a tank wagon."""
    rot, origin = rot_z(0.0), np.array([wagon.x, wagon.y, 0.0])
    hl = wagon.length / 2
    dark, paint = tiles["chassis"], tiles[f"paint{wagon.colour}"]
    for bx in (-hl + 2.6, hl - 2.6):  # bogies
        mb.box(origin + np.array([bx, 0.0, 0.45]), (1.4, 1.2, 0.45), tiles["tyre"], rot=rot,
               faces=("+y", "-y"))
    if wagon.kind == "flat":
        mb.box(origin + np.array([0.0, 0.0, WAGON_DECK - 0.2]), (hl, 1.3, 0.2), dark, rot=rot)
        return
    mb.box(origin + np.array([0.0, 0.0, 1.05]), (hl, 1.35, 0.15), dark, rot=rot)
    if wagon.kind == "box":
        mb.box(origin + np.array([0.0, 0.0, 2.65]), (hl - 0.3, 1.45, 1.45),
               {"*": paint.sized(8.0, 3.0), "+z": tiles["paint8"]}, rot=rot)
    else:  # tank: an octagonal barrel along x
        r, zc = 1.4, 2.65
        ang = (np.arange(6) + 0.5) * np.pi / 3
        pts = np.stack([np.cos(ang), np.sin(ang)], -1) * r
        for (ya, za), (yb, zb) in zip(pts, np.roll(pts, -1, 0), strict=True):
            quad = np.array([[-hl + 0.4, ya, zc + za], [-hl + 0.4, yb, zc + zb],
                             [hl - 0.4, yb, zc + zb], [hl - 0.4, ya, zc + za]]) + origin
            uv = np.array([[paint.u0, paint.v1], [paint.u1, paint.v1], [paint.u1, paint.v0],
                           [paint.u0, paint.v0]])
            mb.polygon(quad[::-1] if (ya * zb - za * yb) < 0 else quad, uv)
        for sx in (-1.0, 1.0):
            cap = np.array([[sx * (hl - 0.4), y, zc + z] for y, z in pts]) + origin
            mb.polygon(cap if sx > 0 else cap[::-1], np.full((6, 2), (paint.u0 + paint.u1) / 2))


# ---------------------------------------------------------------------------------------------
# textures (tiles of the building atlas, drawn from their own stream)
# ---------------------------------------------------------------------------------------------

#: City facades: wall and glass (sRGB): concrete, brick, render, dark glass, white, grey-blue.
_FACADES = (((150, 148, 142), (60, 74, 88)), ((132, 76, 58), (52, 62, 72)),
            ((198, 188, 166), (70, 86, 100)), ((58, 66, 74), (36, 50, 64)),
            ((212, 210, 204), (72, 96, 118)), ((112, 124, 136), (48, 64, 80)))
#: Flat roofs: bitumen, pale membrane, gravel, red-brown sheet.
_ROOFS = ((72, 72, 74), (176, 176, 170), (128, 122, 112), (122, 70, 56))


def city_facade(rng: np.random.Generator, wall: Sequence[float], glass: Sequence[float],
                ribbon: bool) -> np.ndarray:
    """4 bays x 4 floors of a city facade: punched windows or ribbon glazing, some windows
    brighter (blinds, reflections), grime under the sills."""
    from simgen.harbour.textures import _noise, _shade, u8

    n = TEXTURE_CELL
    img = _shade(wall, 1.0 + 0.05 * _noise(rng, n, n, beta=1.8))
    yy, xx = np.mgrid[0:n, 0:n]
    fy, fx = yy % 32, xx % 32
    win = ((fy > 8) & (fy < 26) & (((fx > 4) & (fx < 28)) | ribbon))
    shade = 1.0 + rng.normal(0, 0.18, (4, 4)).repeat(32, 0).repeat(32, 1)
    shade += 0.3 * (rng.random((4, 4)) < 0.15).repeat(32, 0).repeat(32, 1)
    sky = _shade(glass, shade * (1.1 - 0.25 * (fy - 8) / 18))
    img[win] = sky[win]
    img[(fy >= 26) & (fy < 28)] *= 0.8  # sills
    return u8(img)


def city_roof(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """A flat roof: membrane or gravel with a parapet, patches, skylights and plant."""
    from simgen.harbour.textures import _noise, _shade, _smooth01, u8

    n = TEXTURE_CELL
    f = 1.0 + 0.06 * _noise(rng, n, n, beta=1.0) - 0.12 * _smooth01(
        _noise(rng, n, n, beta=2.6), 0.5, 2.0)
    img = _shade(rgb, f)
    yy, xx = np.mgrid[0:n, 0:n]
    edge = np.minimum(np.minimum(yy, n - 1 - yy), np.minimum(xx, n - 1 - xx))
    img[edge < 4] = np.asarray(rgb, np.float32) * 0.7 + 30  # parapet
    for _ in range(int(rng.integers(2, 6))):  # skylights and plant boxes
        h, w = int(rng.integers(6, 20)), int(rng.integers(6, 24))
        y, x = int(rng.integers(10, n - 10 - h)), int(rng.integers(10, n - 10 - w))
        tone = (190, 194, 196) if rng.random() < 0.5 else (70, 84, 96)
        img[y:y + h, x:x + w] = tone
        img[y + h:y + h + 2, x:x + w] *= 0.55  # its shadow
    return u8(img)


def add_city_tiles(atlas, rng: np.random.Generator) -> None:
    """The city facades and roofs into the building atlas (``cityK``, ``croofK``)."""
    for k, (wall, glass) in enumerate(_FACADES):
        atlas.add(f"city{k}", city_facade(rng, wall, glass, ribbon=k in (3, 5)))
    for k, rgb in enumerate(_ROOFS):
        atlas.add(f"croof{k}", city_roof(rng, rgb))


def casts_shadow(config: SceneConfig, building) -> bool:
    """Whether ``building`` goes into the shadow maps: those within SHADOW_M of the flight
    area's centre (the rest is drawn by a mesh of its own without shadows)."""

    fx0, fx1, fy0, fy1 = flight_area(config)
    return _far(((fx0 + fx1) / 2, (fy0 + fy1) / 2), building.rect) <= SHADOW_M
