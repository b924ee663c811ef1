"""What stands where in the harbour: pure data drawn from seeded generators (no MuJoCo).

:func:`plan_layout` turns a :class:`~simgen.harbour.config.SceneConfig` into a
:class:`Layout` of containers, cranes, ships, buildings, vehicles, roads and clutter; the
queries :func:`flight_area`, :func:`container_boxes`, :func:`sun_direction` and
:func:`sun_position` need only the config. Each part of the scene draws from its own
generator (:func:`stream`), so changing how one part draws never reshuffles another.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from simgen.harbour.config import (
    APRON_WIDTH,
    BLOCK_DEPTH,
    BUILDING_ZONE_DEPTH,
    CONTAINER_20FT,
    CONTAINER_40FT,
    CONTAINER_HEIGHT,
    CROSS_ROAD_WIDTH,
    LEG_LANE,
    ROAD_WIDTH,
    ROW_PITCH,
    ROWS_PER_BLOCK,
    SLOT_PITCH,
    STRIP_LEN,
    STS_BACKREACH_CLEARANCE,
    SUN_DISTANCE,
    TRUCK_LANE,
    WORLD_HALF,
    SceneConfig,
    palettes,
)
from simgen.harbour.mesh import rot_z

#: Trucks: cab length plus the gap to the trailer; the trailer deck is a container's floor.
TRUCK_CAB = 2.8  # cab length plus the gap to the trailer
TRAILER_DECK = 1.45  # trailer deck height: a container's floor

SHIP_DECK_Z = 7.0
SHIP_HATCH_TOP = SHIP_DECK_Z + 1.0
SHIP_BAY = 13.6  # one 40 ft bay plus the gap between hatch covers
SHIP_ROW = 2.55

Rect = tuple[float, float, float, float]  # (x0, y0, x1, y1), metres


def stream(config: SceneConfig, name: str) -> np.random.Generator:
    """An independent generator per part of the scene, derived from the seed and the part's
    name, so that changing how one part draws never reshuffles another."""
    key = int.from_bytes(name.encode()[:8].ljust(8, b"\0"), "little")
    return np.random.default_rng([config.seed, key])


@dataclass(frozen=True)
class Container:
    """One container: bottom centre (x, y, z), long axis along x or y, 20/40 ft, colour."""

    x: float
    y: float
    z: float
    along_x: bool
    forty: bool
    colour: int  # palette index (= strip[tile])
    tile: int  # position in the colour strip of the container atlas (see container_strip)

    def bounds(self) -> tuple[float, float, float, float, float, float]:
        """(xmin, ymin, zmin, xmax, ymax, zmax) of the container, metres."""
        length, width, height = CONTAINER_40FT if self.forty else CONTAINER_20FT
        hx, hy = (length / 2, width / 2) if self.along_x else (width / 2, length / 2)
        return (self.x - hx, self.y - hy, self.z, self.x + hx, self.y + hy, self.z + height)


@dataclass(frozen=True)
class Road:
    """A road rectangle; ``axis`` is the direction of travel ("x", "y") or "plain" (junction)."""

    rect: Rect
    axis: str


@dataclass(frozen=True)
class StsCrane:
    x: float
    colour: str
    boom_raised: bool
    trolley_y: float
    spreader_z: float


@dataclass(frozen=True)
class RtgCrane:
    x: float
    y0: float  # block band
    y1: float
    colour: str
    trolley_y: float
    spreader_z: float


@dataclass(frozen=True)
class Ship:
    x: float  # centre along the quay
    length: float
    beam: float
    yaw: float  # 0: bow towards +x, pi: towards -x
    hull: int  # palette index
    house_height: float


@dataclass(frozen=True)
class Building:
    kind: str  # "warehouse", "office", "workshop", "industrial", "tank"
    rect: Rect
    height: float
    style: int


@dataclass(frozen=True)
class Truck:
    x: float  # centre of the footprint
    y: float
    yaw: float  # heading
    cab: int  # vehicle palette index
    trailer: str  # "40", "20" or "none"


@dataclass
class Layout:
    """Everything the harbour holds, as plain data (metres, world frame)."""

    terminal: Rect
    yard_end: float  # y where the back road ends and the buildings zone starts
    strip: np.ndarray  # (STRIP_LEN,) palette index of each tile of the container colour strip
    roads: list[Road] = field(default_factory=list)
    pavement: list[Rect] = field(default_factory=list)
    hinterland: list[Rect] = field(default_factory=list)
    blocks: list[Rect] = field(default_factory=list)
    containers: list[Container] = field(default_factory=list)
    sts: list[StsCrane] = field(default_factory=list)
    rtgs: list[RtgCrane] = field(default_factory=list)
    ships: list[Ship] = field(default_factory=list)
    buildings: list[Building] = field(default_factory=list)
    trucks: list[Truck] = field(default_factory=list)
    cars: list[tuple[float, float, float, int]] = field(default_factory=list)  # x, y, yaw, col
    masts: list[tuple[float, float]] = field(default_factory=list)  # 30 m floodlight masts
    lamps: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, arm direction
    pallets: list[tuple[float, float, int]] = field(default_factory=list)  # x, y, layers


def _spaced(rng: np.random.Generator, lo: float, hi: float, widths: Sequence[float],
            gap: float) -> list[float]:
    """Random centres of intervals of ``widths`` in [lo, hi], ``gap`` apart, in order."""
    slack = (hi - lo) - sum(widths) - gap * (len(widths) - 1)
    if slack < 0:
        return []
    offsets = np.sort(rng.uniform(0.0, slack, len(widths)))
    centres, cursor = [], lo
    for w, off in zip(widths, offsets, strict=True):
        centres.append(cursor + off + w / 2)
        cursor += w + gap
    return centres


def _overlaps(r: Rect, others: Iterable[Rect], margin: float) -> bool:
    return any(r[0] < o[2] + margin and o[0] < r[2] + margin and
               r[1] < o[3] + margin and o[1] < r[3] + margin for o in others)


def plan_layout(config: SceneConfig) -> Layout:
    """The harbour's layout for ``config``: deterministic in ``config.seed``."""
    half = config.yard_length / 2
    band = BLOCK_DEPTH + ROAD_WIDTH
    yard_start = APRON_WIDTH + ROAD_WIDTH
    yard_end = yard_start + config.block_rows * band
    terminal_end = yard_end + BUILDING_ZONE_DEPTH
    lay = Layout(terminal=(-half, 0.0, half, terminal_end), yard_end=yard_end,
                 strip=_colour_strip(stream(config, "strip")))
    _plan_ground(config, lay)
    _plan_containers(config, lay, stream(config, "yard"))
    _plan_cranes(config, lay, stream(config, "cranes"))
    _plan_ships(config, lay, stream(config, "ships"))
    _plan_buildings(config, lay, stream(config, "building"))
    _plan_traffic(config, lay, stream(config, "traffic"))
    return lay


def _cross_roads(config: SceneConfig) -> list[float]:
    """x of the left edge of every cross road (block_columns + 1 of them)."""
    step = config.block_length + CROSS_ROAD_WIDTH
    return [-config.yard_length / 2 + k * step for k in range(config.block_columns + 1)]


def _bands(config: SceneConfig) -> list[tuple[float, float]]:
    """(y0, y1) of every block band; a road of ROAD_WIDTH follows each."""
    y0 = APRON_WIDTH + ROAD_WIDTH
    band = BLOCK_DEPTH + ROAD_WIDTH
    return [(y0 + k * band, y0 + k * band + BLOCK_DEPTH) for k in range(config.block_rows)]




def _colour_strip(rng: np.random.Generator) -> np.ndarray:
    """(STRIP_LEN,) int palette indices: the strip's colour order.

    Shuffled rounds of the whole palette (every colour about equally often), no two
    neighbours alike, so stacks that use neighbouring runs still differ.
    """
    n = len(palettes()["container"])
    out: list[int] = []
    while len(out) < STRIP_LEN:
        perm = [int(c) for c in rng.permutation(n)]
        if out and perm[0] == out[-1]:
            perm = perm[1:] + perm[:1]
        out += perm
    return np.array(out[:STRIP_LEN])


def _plan_ground(config: SceneConfig, lay: Layout) -> None:
    """Partition the land into roads, pavement and hinterland (disjoint, all at z = 0)."""
    x0, _, x1, terminal_end = lay.terminal
    crosses = _cross_roads(config)
    road_rows = [APRON_WIDTH] + [b[1] for b in _bands(config)]  # y0 of the roads along x
    for ry in road_rows:
        for k, cx in enumerate(crosses):
            lay.roads.append(Road((cx, ry, cx + CROSS_ROAD_WIDTH, ry + ROAD_WIDTH), "plain"))
            if k < len(crosses) - 1:
                lay.roads.append(Road((cx + CROSS_ROAD_WIDTH, ry, crosses[k + 1], ry + ROAD_WIDTH),
                                      "x"))
    for by0, by1 in _bands(config):
        for k, cx in enumerate(crosses):
            lay.roads.append(Road((cx, by0, cx + CROSS_ROAD_WIDTH, by1), "y"))
            if k < len(crosses) - 1:
                block = (cx + CROSS_ROAD_WIDTH, by0, crosses[k + 1], by1)
                lay.blocks.append(block)
                lay.pavement.append(block)
    lay.pavement.append((x0, lay.yard_end, x1, terminal_end))
    w = WORLD_HALF
    lay.hinterland += [(-w, 0.0, x0, w), (x1, 0.0, w, w), (x0, terminal_end, x1, w)]


def _plan_containers(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    """Stacks in every block: rows along x, 20 ft in one slot or 40 ft in two, exact tiers."""
    strip = lay.strip
    for bx0, by0, bx1, _ in lay.blocks:
        n_slots = int((bx1 - bx0) // SLOT_PITCH)
        sx0 = bx0 + ((bx1 - bx0) - n_slots * SLOT_PITCH) / 2
        fill = float(np.clip(config.fill + rng.normal(0.0, 0.12), 0.0, 1.0))
        for row in range(ROWS_PER_BLOCK):
            y = by0 + LEG_LANE + TRUCK_LANE + 0.25 + (row + 0.5) * ROW_PITCH
            s = 0
            while s < n_slots:
                forty = s + 1 < n_slots and rng.random() < 0.6
                width = 2 if forty else 1
                x = sx0 + (s + width / 2) * SLOT_PITCH
                s += width
                if rng.random() >= fill:
                    continue
                tiers = int(np.clip(config.max_tier - abs(rng.normal(0, config.max_tier / 2.5)),
                                    1, config.max_tier))
                _stack(lay, strip, rng, x, y, 0.0, forty, tiers)


def _stack(lay: Layout, strip: np.ndarray, rng: np.random.Generator, x: float, y: float,
           z: float, forty: bool, tiers: int) -> None:
    """A stack of ``tiers`` containers standing at height ``z``, exactly one on another.

    Its colours are a run of the colour strip, top container first, so each face of the
    whole stack is one quad textured with that run of the atlas.
    """
    if tiers == 0:
        return
    start = int(rng.integers(STRIP_LEN - tiers + 1))
    for t in range(tiers):
        tile = start + tiers - 1 - t
        lay.containers.append(Container(x, y, z + t * CONTAINER_HEIGHT, True, forty,
                                        int(strip[tile]), tile))


def _plan_cranes(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    x0, _, x1, _ = lay.terminal
    sts_colour = str(rng.choice(["red", "blue", "white", "orange"]))
    for x in _spaced(rng, x0 + 4, x1 - 4, [30.0] * config.sts_cranes, 4.0):
        lay.sts.append(StsCrane(x, sts_colour if rng.random() < 0.8 else "blue",
                                bool(rng.random() < 0.25), float(rng.uniform(-38, -10)),
                                float(rng.uniform(26, 36))))
    rtg_colour = str(rng.choice(["yellow", "white", "orange"]))
    placed: list[tuple[int, float]] = []
    stack_top = config.max_tier * CONTAINER_HEIGHT
    for _ in range(config.rtg_cranes):
        for _try in range(30):
            b = int(rng.integers(len(lay.blocks)))
            bx0, by0, bx1, by1 = lay.blocks[b]
            lo, hi = bx0 + 6.0, bx1 - 6.0
            if hi <= lo:
                continue
            x = float(rng.uniform(lo, hi))
            if all(pb != b or abs(px - x) > 14.0 for pb, px in placed):
                placed.append((b, x))
                lay.rtgs.append(RtgCrane(x, by0, by1, rtg_colour,
                                         float(rng.uniform(by0 + 4, by1 - 4)),
                                         float(rng.uniform(stack_top + 1.0, 17.0))))
                break


def _plan_ships(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    """Container ships along the quay and their deck cargo (exact tiers on hatch covers)."""
    x0, _, x1, _ = lay.terminal
    if config.ships:
        room = (config.yard_length - 20.0 * (config.ships + 1)) / config.ships
        lengths = [float(rng.uniform(min(140.0, room), min(250.0, room)))
                   for _ in range(config.ships)]
        centres = _spaced(rng, x0 + 10, x1 - 10, lengths, 20.0)
    else:
        lengths, centres = [], []
    for length, cx in zip(lengths, centres, strict=True):
        beam = float(np.clip(length * 0.14, 22.0, 36.0))
        ship = Ship(cx, length, beam, float(rng.choice([0.0, np.pi])),
                    int(rng.integers(len(palettes()["hull"]))), float(rng.uniform(16, 24)))
        lay.ships.append(ship)
        load = rng.uniform(0.35, 0.95)
        for bx, row_y in _ship_stack_positions(ship):
            tiers = int(rng.integers(0, 7)) if rng.random() < load else 0
            _stack(lay, lay.strip, rng, bx, row_y, SHIP_HATCH_TOP, True, tiers)
    # tug boats off the quay
    for _ in range(int(rng.integers(1, 3))):
        lay.ships.append(Ship(float(rng.uniform(x0, x1)), 26.0, 9.0,
                              float(rng.uniform(0, 2 * np.pi)), int(rng.integers(4)), 0.0))




def ship_frame(ship: Ship) -> tuple[np.ndarray, np.ndarray]:
    """(rotation (3, 3), origin (3,)) of a ship's frame: x to the bow, centred on the hull."""
    if ship.house_height == 0.0:  # tug: anywhere off the quay
        y = -70.0 - 40.0 * ((ship.x * 7.31) % 1.0)
        return rot_z(ship.yaw), np.array([ship.x, y, 0.0])
    return rot_z(ship.yaw), np.array([ship.x, -4.0 - ship.beam / 2, 0.0])


def ship_bays(ship: Ship) -> list[float]:
    """Local x of the hatch bays between the accommodation (stern) and the forecastle."""
    start, stop = -ship.length / 2 + 26.0, ship.length / 2 - 0.18 * ship.length - 10.0
    n = int((stop - start) // SHIP_BAY)
    return [start + (i + 0.5) * SHIP_BAY for i in range(n)]


def _ship_stack_positions(ship: Ship) -> list[tuple[float, float]]:
    """World (x, y) of every container stack on the ship's hatch covers."""
    rot, origin = ship_frame(ship)
    rows = int((ship.beam - 4.0) // SHIP_ROW)
    out = []
    for bx in ship_bays(ship):
        for r in range(rows):
            ly = (r - (rows - 1) / 2) * SHIP_ROW
            p = origin + rot @ np.array([bx, ly, 0.0])
            out.append((float(p[0]), float(p[1])))
    return out


def _plan_buildings(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    """Warehouses, offices and workshops in the buildings zone; industry beyond the fence."""
    x0, _, x1, terminal_end = lay.terminal
    zy0, zy1 = lay.yard_end + 8.0, terminal_end - 6.0
    kinds = {"warehouse": ((50, 90), (30, 42), (10, 14)), "office": ((22, 36), (14, 20), (0, 0)),
             "workshop": ((24, 40), (20, 28), (7, 10)), "parking": ((30, 50), (26, 34), (0, 0))}
    cursor = x0 + 10.0
    while True:
        kind = str(rng.choice(list(kinds), p=[0.4, 0.25, 0.2, 0.15]))
        (lw, hw), (ld, hd), (lh, hh) = kinds[kind]
        length, depth = float(rng.uniform(lw, hw)), float(rng.uniform(ld, hd))
        if cursor + length > x1 - 10.0:
            break
        depth = min(depth, zy1 - zy0)
        y0 = zy0 + float(rng.uniform(0, zy1 - zy0 - depth))
        rect = (cursor, y0, cursor + length, y0 + depth)
        if kind == "parking":
            for gx in np.arange(rect[0] + 2.5, rect[2] - 2.0, 2.7):
                for gy in (rect[1] + 3.0, rect[1] + 9.0, rect[3] - 9.0, rect[3] - 3.0):
                    if rng.random() < 0.7:
                        lay.cars.append((float(gx), float(gy), np.pi / 2,
                                         int(rng.integers(6))))
        else:
            height = (3.6 * int(rng.integers(3, 8))) if kind == "office" else float(
                rng.uniform(lh, hh))
            lay.buildings.append(Building(kind, rect, height, int(rng.integers(5))))
            if kind == "warehouse":
                for px in np.arange(rect[0] + 3.0, rect[2] - 3.0, 6.0):
                    if rng.random() < 0.5:
                        lay.pallets.append((float(px), y0 - 3.0, int(rng.integers(1, 6))))
        cursor += length + float(rng.uniform(10, 20))
    # the industrial hinterland: sheds and a tank farm beyond the fence
    taken: list[Rect] = [(x0 - 30, -10, x1 + 30, terminal_end + 30)]
    regions = [(-560, 30, x0 - 40, 640), (x1 + 40, 30, 560, 640),
               (-500, terminal_end + 40, 500, 640)]
    for _ in range(60):
        rx0, ry0, rx1, ry1 = regions[int(rng.integers(len(regions)))]
        if rx1 - rx0 < 40:
            continue
        w, d = float(rng.uniform(20, 80)), float(rng.uniform(15, 50))
        x, y = float(rng.uniform(rx0, rx1 - w)), float(rng.uniform(ry0, ry1 - d))
        rect = (x, y, x + w, y + d)
        if not _overlaps(rect, taken, 10.0):
            taken.append(rect)
            lay.buildings.append(Building("industrial", rect, float(rng.uniform(6, 24)),
                                          int(rng.integers(5))))
    for _ in range(24):
        rx0, ry0, rx1, ry1 = regions[0]
        r = float(rng.uniform(7, 15))
        x, y = float(rng.uniform(rx0 + r, rx1 - r)), float(rng.uniform(ry0 + r, ry0 + 250))
        rect = (x - r, y - r, x + r, y + r)
        if not _overlaps(rect, taken, 5.0):
            taken.append(rect)
            lay.buildings.append(Building("tank", rect, float(rng.uniform(10, 20)), 0))


def _plan_traffic(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    """Trucks in lanes (roads between junctions, apron, RTG truck lanes); lamps and masts."""
    x0, _, x1, terminal_end = lay.terminal
    crosses = _cross_roads(config)
    lanes: list[tuple[float, float, float, str, float]] = []  # lo, hi, offset, axis, yaw
    road_rows = [APRON_WIDTH] + [b[1] for b in _bands(config)]
    for k in range(len(crosses) - 1):
        lo, hi = crosses[k] + CROSS_ROAD_WIDTH + 1.0, crosses[k + 1] - 1.0
        for ry in road_rows:
            lanes += [(lo, hi, ry + 3.0, "x", np.pi), (lo, hi, ry + 9.0, "x", 0.0)]
        for by0, _ in _bands(config):
            lanes.append((lo + 4.0, hi - 4.0, by0 + LEG_LANE + TRUCK_LANE / 2, "x", 0.0))
    for ly in (15.0, 21.0, 27.0):
        lanes.append((x0 + 5.0, x1 - 5.0, ly, "x", float(rng.choice([0.0, np.pi]))))
    for cx in crosses:
        for by0, by1 in _bands(config):
            lanes += [(by0 + 1.0, by1 - 1.0, cx + 3.75, "y", -np.pi / 2),
                      (by0 + 1.0, by1 - 1.0, cx + 11.25, "y", np.pi / 2)]
    used: dict[int, list[tuple[float, float]]] = {}
    for _ in range(config.trucks):
        for _try in range(40):
            li = int(rng.integers(len(lanes)))
            lo, hi, off, axis, yaw = lanes[li]
            trailer = str(rng.choice(["40", "20", "none"], p=[0.55, 0.25, 0.2]))
            length = TRUCK_CAB + (7.2 if trailer == "20" else 13.0)
            if hi - lo < length + 1.0:
                continue
            c = float(rng.uniform(lo + length / 2, hi - length / 2))
            if any(abs(c - u) < (length + w) / 2 + 2.0 for u, w in used.get(li, [])):
                continue
            used.setdefault(li, []).append((c, length))
            x, y = (c, off) if axis == "x" else (off, c)
            truck = Truck(x, y, yaw, int(rng.integers(6)), trailer)
            lay.trucks.append(truck)
            if trailer != "none":
                rot = rot_z(yaw)
                p = np.array([x, y, 0.0]) + rot @ np.array([-TRUCK_CAB / 2, 0.0, 0.0])
                tile = int(rng.integers(STRIP_LEN))
                lay.containers.append(Container(float(p[0]), float(p[1]), TRAILER_DECK,
                                                axis == "x", trailer == "40",
                                                int(lay.strip[tile]), tile))
            break
    for k, cx in enumerate(crosses):
        for j, (by0, by1) in enumerate(_bands(config)):
            if (k + j) % 2 == 0:
                lay.masts.append((cx + CROSS_ROAD_WIDTH / 2, (by0 + by1) / 2))
    for x in np.arange(x0 + 15.0, x1 - 10.0, 32.0):
        lay.lamps.append((float(x), lay.yard_end + 1.5, -1.0))
        lay.lamps.append((float(x) + 16.0, APRON_WIDTH - 1.0, 1.0))



def sun_direction(config: SceneConfig) -> np.ndarray:
    """(3,) unit vector the sunlight travels along (from the sun towards the ground)."""
    el, az = math.radians(config.sun_elevation_deg), math.radians(config.sun_azimuth_deg)
    to_sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return -to_sun


def sun_position(config: SceneConfig, target: Sequence[float]) -> np.ndarray:
    """Where to put the "sun" mocap body so its shadow box is centred on ``target``.

    MuJoCo renders a directional light's shadow map orthographically from the light's position
    along its direction, +-shadowclip * extent wide and from the camera's znear to zfar deep.
    Placing the light SUN_DISTANCE up-sun of ``target`` centres that box on ``target`` and
    keeps everything up to the crane tops beyond its near plane.

    Args:
        config: the scene (its sun direction).
        target: (3,) world point the shadows must cover, e.g. the formation centre on z = 0.

    Returns:
        (3,) float64 world position for ``data.mocap_pos`` of the sun body.
    """
    return np.asarray(target, np.float64) - SUN_DISTANCE * sun_direction(config)


def flight_area(config: SceneConfig) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax), metres: where the formation centre may fly.

    The container yard between the quay road and the back road, kept 15 m inside the
    terminal's ends along the quay and STS_BACKREACH_CLEARANCE inland of the apron, where
    the quay cranes' backreach rises to 55 m.
    """
    half = config.yard_length / 2
    yard_end = APRON_WIDTH + ROAD_WIDTH + config.block_rows * (BLOCK_DEPTH + ROAD_WIDTH)
    return (-half + 15.0, half - 15.0, APRON_WIDTH + STS_BACKREACH_CLEARANCE, yard_end)


def container_boxes(config: SceneConfig) -> np.ndarray:
    """Every container of the scene as an axis-aligned box.

    Returns:
        (n, 6) float64 ``[xmin, ymin, zmin, xmax, ymax, zmax]`` in metres, one row per
        container (yard stacks, ship decks and trailers).
    """
    return np.array([c.bounds() for c in plan_layout(config).containers], np.float64).reshape(-1, 6)

