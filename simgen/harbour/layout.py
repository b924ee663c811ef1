"""What stands where in the harbour: pure data drawn from seeded generators (no MuJoCo).

:func:`plan_layout` turns a :class:`~simgen.harbour.config.SceneConfig` into a
:class:`Layout` of containers, cranes, ships, buildings, vehicles, roads and clutter; the
queries :func:`flight_area`, :func:`container_boxes`, :func:`sun_direction` and
:func:`sun_position` need only the config. Each part of the scene draws from its own
generator (:func:`stream`), so changing how one part draws never reshuffles another.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from simgen.harbour.config import (
    APRON_WIDTH,
    BLOCK_DEPTH,
    BUILDING_ZONE_DEPTH,
    CROSS_ROAD_WIDTH,
    HIGH_CUBE_HEIGHT,
    LEG_LANE,
    ROAD_WIDTH,
    ROW_PITCH,
    ROWS_PER_BLOCK,
    SUN_DISTANCE,
    TRUCK_LANE,
    WORLD_HALF,
    SceneConfig,
    palettes,
)
from simgen.harbour.mesh import rot_z
from simgen.harbour.parts import (  # noqa: F401 - Building, Road, Truck: part of the layout
    CAR_PAINTS,
    REACH_STACKER,
    TRACTOR_CAB,
    TRAILER_DECK,
    TRUCK_CAB,
    VEHICLE_KINDS,
    Building,
    Road,
    Truck,
    add_vehicle,
    flight_area,
    overlaps,
    parking_columns,
    parking_rows,
)
from simgen.harbour.yard import (  # noqa: F401 - Container, YardBlock, Rect: part of the layout
    Container,
    Rect,
    Stacker,
    YardBlock,
    colour_strip,
    fleet_shares,
    plan_yard,
    reefer_colour,
)

SHIP_DECK_Z = 7.0
#: Metres of water between the quay wall (y = 0) and a berthed hull's side: the fenders
#: stand 0.9 m proud of the wall, so about 4 m of open water shows between them and the
#: hull, from above and from the quay side.
BERTH_GAP = 5.0
SHIP_HATCH_TOP = SHIP_DECK_Z + 1.0
SHIP_BAY = 13.6  # one 40 ft bay plus the gap between hatch covers
SHIP_ROW = 2.55


def stream(config: SceneConfig, name: str) -> np.random.Generator:
    """An independent generator per part of the scene, derived from the seed and the part's
    name, so that changing how one part draws never reshuffles another."""
    key = int.from_bytes(name.encode()[:8].ljust(8, b"\0"), "little")
    return np.random.default_rng([config.seed, key])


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
    wheels: int = 8  # 8 or 16 tyres (simgen.harbour.machinery.plan_machinery)
    cab_side: int = 1  # the cab hangs below the girder at x + 1 or x - 1


@dataclass(frozen=True)
class Ship:
    x: float  # centre along the quay
    length: float
    beam: float
    yaw: float  # 0: bow towards +x, pi: towards -x
    hull: int  # palette index
    house_height: float


@dataclass
class Layout:
    """Everything the harbour holds, as plain data (metres, world frame)."""

    terminal: Rect
    yard_end: float  # y where the back road ends and the buildings zone starts
    strip: np.ndarray  # (STRIP_LEN,) palette index of each row of the container atlas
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
    parking: list[Rect] = field(default_factory=list)  # staff car parks (painted bays)
    masts: list[tuple[float, float]] = field(default_factory=list)  # 30 m floodlight masts
    lamps: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, arm direction
    pallets: list[tuple[float, float, int]] = field(default_factory=list)  # x, y, layers
    yard: list[YardBlock] = field(default_factory=list)  # the plan of every block
    racks: list[tuple[float, float, float, float]] = field(default_factory=list)  # reefer
    # rack frames across a block at a bay gap: x, y0, y1, height
    wagons: list = field(default_factory=list)  # rail wagons beyond the fence (hinterland)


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


def plan_layout(config: SceneConfig) -> Layout:
    """The harbour's layout for ``config``: deterministic in ``config.seed``."""
    half = config.yard_length / 2
    band = BLOCK_DEPTH + ROAD_WIDTH
    yard_start = APRON_WIDTH + ROAD_WIDTH + config.yard_setback
    yard_end = yard_start + config.block_rows * band
    terminal_end = yard_end + BUILDING_ZONE_DEPTH
    lay = Layout(terminal=(-half, 0.0, half, terminal_end), yard_end=yard_end,
                 strip=colour_strip(stream(config, "strip")))
    stacker = Stacker(lay.strip, lay.containers, stream(config, "paint"),
                      fleet=stream(config, "trailers"))
    _plan_ground(config, lay)
    lay.yard, lay.racks = plan_yard(config, lay.blocks, stream(config, "yard"), stacker,
                                    empties=stream(config, "empties"))
    _plan_cranes(config, lay, stream(config, "cranes"))
    _plan_ships(config, lay, stream(config, "ships"), stacker)
    _plan_buildings(config, lay, stream(config, "building"))
    _plan_traffic(config, lay, stream(config, "traffic"), stacker)
    from simgen.harbour.hinterland import plan_hinterland  # it builds on this module

    plan_hinterland(config, lay, stream(config, "hinterland"), stacker)
    from simgen.harbour.machinery import plan_machinery  # it builds on this module

    plan_machinery(config, lay, stream(config, "machinery"), stacker)
    return lay


def _cross_roads(config: SceneConfig) -> list[float]:
    """x of the left edge of every cross road (block_columns + 1 of them)."""
    step = config.block_length + CROSS_ROAD_WIDTH
    return [-config.yard_length / 2 + k * step for k in range(config.block_columns + 1)]


def _bands(config: SceneConfig) -> list[tuple[float, float]]:
    """(y0, y1) of every block band; a road of ROAD_WIDTH follows each."""
    y0 = APRON_WIDTH + ROAD_WIDTH + config.yard_setback
    band = BLOCK_DEPTH + ROAD_WIDTH
    return [(y0 + k * band, y0 + k * band + BLOCK_DEPTH) for k in range(config.block_rows)]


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
    if config.yard_setback:  # between the quay road and the first band
        y0 = APRON_WIDTH + ROAD_WIDTH
        lay.pavement.append((x0, y0, x1, y0 + config.yard_setback))
    w = WORLD_HALF
    lay.hinterland += [(-w, 0.0, x0, w), (x1, 0.0, w, w), (x0, terminal_end, x1, w)]


def _plan_cranes(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    x0, _, x1, _ = lay.terminal
    sts_colour = str(rng.choice(["red", "blue", "white", "orange"]))
    for x in _spaced(rng, x0 + 4, x1 - 4, [30.0] * config.sts_cranes, 4.0):
        lay.sts.append(StsCrane(x, sts_colour if rng.random() < 0.8 else "blue",
                                bool(rng.random() < 0.25), float(rng.uniform(-38, -10)),
                                float(rng.uniform(30, 38))))  # above 7 tiers on deck
    rtg_colour = str(rng.choice(["yellow", "white", "orange"]))
    placed: list[tuple[int, float]] = []
    stack_top = config.max_tier * HIGH_CUBE_HEIGHT
    for _ in range(config.rtg_cranes):
        for _try in range(30):
            b = int(rng.integers(len(lay.blocks)))
            bx0, by0, bx1, by1 = lay.blocks[b]
            lo, hi = bx0 + 13.5, bx1 - 13.5  # room for a truck under it in the lane
            if hi <= lo:
                continue
            x = float(rng.uniform(lo, hi))
            if all(pb != b or abs(px - x) > 22.0 for pb, px in placed):
                placed.append((b, x))
                lay.rtgs.append(RtgCrane(x, by0, by1, rtg_colour,
                                         float(rng.uniform(by0 + 4, by1 - 4)),
                                         float(rng.uniform(stack_top + 1.0,
                                                           max(stack_top + 1.2, 17.5)))))
                break


def _plan_ships(config: SceneConfig, lay: Layout, rng: np.random.Generator,
                stacker: Stacker) -> None:
    """Container ships along the quay and their deck cargo, stowed bay by bay.

    The first ship is a mainliner of the size the quay cranes serve (280-340 m, beam
    40-47 m: 14-16 rows, its far side within the cranes' 58 m outreach past the BERTH_GAP of
    water at the quay), the others feeders; the quay runs on past the terminal's ends, so a
    long ship may overhang them. Each loaded bay is
    stowed to one height set by its lashing bridges (4-7 tiers on the hatch covers), the
    outer rows sometimes one lower.
    """
    x0, _, x1, _ = lay.terminal
    n = config.ships
    lengths = [float(rng.uniform(280.0, 340.0))] + [float(rng.uniform(120.0, 170.0))
                                                   for _ in range(n - 1)]
    lo, hi = x0 - 80.0, x1 + 80.0
    room = hi - lo - 20.0 * max(0, n - 1) - 10.0
    while n and sum(lengths) > room:  # shrink the feeders first, then the mainliner
        k = int(np.argmax(lengths[1:])) + 1 if n > 1 and max(lengths[1:]) > 90.0 else 0
        lengths[k] *= 0.95
    order = [int(k) for k in rng.permutation(n)]
    centres = _spaced(rng, lo, hi, [lengths[k] for k in order], 20.0) if n else []
    for k, cx in zip(order, centres, strict=True):
        length = lengths[k]
        beam = float(rng.uniform(40.0, 47.0)) if k == 0 else float(np.clip(
            length * 0.16, 22.0, 28.0))
        ship = Ship(cx, length, beam, float(rng.choice([0.0, np.pi])),
                    int(rng.integers(len(palettes()["hull"]))), float(rng.uniform(16, 24)))
        lay.ships.append(ship)
        load = rng.uniform(0.4, 0.75)  # bays loaded: the ship is being worked
        for bay in _ship_stack_positions(ship):
            if rng.random() >= load:
                continue
            tiers = int(rng.integers(4, 8))
            outer_low = rng.random() < 0.4
            for r, (x, y) in enumerate(bay):
                low = outer_low and r in (0, len(bay) - 1)
                stacker.stack(x, y, SHIP_HATCH_TOP, True, tiers - low)
    # tug boats off the quay, apart
    for x in _spaced(rng, x0, x1, [30.0] * int(rng.integers(1, 3)), 10.0):
        # under way out or along the quay, so the wake astern trails away from it
        lay.ships.append(Ship(x, 26.0, 9.0, float(rng.uniform(-0.1, np.pi + 0.1)),
                              int(rng.integers(4)), 0.0))


def ship_frame(ship: Ship) -> tuple[np.ndarray, np.ndarray]:
    """(rotation (3, 3), origin (3,)) of a ship's frame: x to the bow, centred on the hull."""
    if ship.house_height == 0.0:  # tug: anywhere off the quay
        y = -70.0 - 40.0 * ((ship.x * 7.31) % 1.0)
        return rot_z(ship.yaw), np.array([ship.x, y, 0.0])
    return rot_z(ship.yaw), np.array([ship.x, -BERTH_GAP - ship.beam / 2, 0.0])


def under_way(ship: Ship) -> bool:
    """Whether ``ship`` moves (and so draws a wake): the tugs do; the berthed ships lie still."""
    return ship.house_height == 0.0


def ship_bays(ship: Ship) -> list[float]:
    """Local x of the hatch bays between the accommodation (stern) and the forecastle."""
    start, stop = -ship.length / 2 + 26.0, ship.length / 2 - 0.18 * ship.length - 10.0
    n = int((stop - start) // SHIP_BAY)
    return [start + (i + 0.5) * SHIP_BAY for i in range(n)]


def ship_rows(ship: Ship) -> int:
    """Container rows across the ship's hatch covers."""
    return int((ship.beam - 4.0) // SHIP_ROW)


def _ship_stack_positions(ship: Ship) -> list[list[tuple[float, float]]]:
    """World (x, y) of every container stack on the ship's hatch covers, bay by bay."""
    rot, origin = ship_frame(ship)
    rows = ship_rows(ship)
    out = []
    for bx in ship_bays(ship):
        bay = []
        for r in range(rows):
            ly = (r - (rows - 1) / 2) * SHIP_ROW
            p = origin + rot @ np.array([bx, ly, 0.0])
            bay.append((float(p[0]), float(p[1])))
        out.append(bay)
    return out


def _plan_buildings(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    """Warehouses, offices and workshops in the buildings zone; industry beyond the fence."""
    x0, _, x1, terminal_end = lay.terminal
    zy0, zy1 = lay.yard_end + 8.0, terminal_end - 6.0
    kinds = {"warehouse": ((50, 90), (30, 42), (10, 14)), "office": ((22, 36), (14, 20), (0, 0)),
             "workshop": ((24, 40), (20, 28), (7, 10)), "parking": ((30, 50), (26, 34), (0, 0))}
    cursor = x0 + 10.0
    paints = stream(config, "cars")  # the car paints, apart from the buildings' draws
    while True:
        kind = str(rng.choice(list(kinds), p=[0.4, 0.25, 0.2, 0.15]))
        (lw, hw), (ld, hd), (lh, hh) = kinds[kind]
        length, depth = float(rng.uniform(lw, hw)), float(rng.uniform(ld, hd))
        if cursor + length > x1 - 10.0:
            break
        depth = min(depth, zy1 - zy0)
        y0 = zy0 + float(rng.uniform(0, zy1 - zy0 - depth))
        rect = (cursor, y0, cursor + length, y0 + depth)
        if kind == "parking":  # bays of CAR_BAY_M: geometry.parking_bays paints them
            lay.parking.append(rect)
            for gx in parking_columns(rect):
                for gy in parking_rows(rect):
                    if rng.random() < 0.7:
                        lay.cars.append((float(gx), float(gy), np.pi / 2, int(paints.choice(
                            len(CAR_PAINTS), p=CAR_PAINTS))))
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
        if not overlaps(rect, taken, 10.0):
            taken.append(rect)
            lay.buildings.append(Building("industrial", rect, float(rng.uniform(6, 24)),
                                          int(rng.integers(5))))
    for _ in range(24):
        rx0, ry0, rx1, ry1 = regions[0]
        r = float(rng.uniform(7, 15))
        x, y = float(rng.uniform(rx0 + r, rx1 - r)), float(rng.uniform(ry0 + r, ry0 + 250))
        rect = (x - r, y - r, x + r, y + r)
        if not overlaps(rect, taken, 5.0):
            taken.append(rect)
            lay.buildings.append(Building("tank", rect, float(rng.uniform(10, 20)), 0))


def _plan_traffic(config: SceneConfig, lay: Layout, rng: np.random.Generator,
                  stacker: Stacker) -> None:
    """The terminal at work, then lamps and masts.

    Tractor queues (3-5 terminal tractors with 40 ft chassis) under every working quay
    crane, a truck under every yard crane in its block's truck lane, reach stackers at the
    blocks' empty working faces, chassis parked along the back road, and ``trucks`` road
    trucks in the lanes (roads between junctions, apron, RTG truck lanes). A trailer or
    chassis carries a container or not; no two vehicles share lane space.
    """
    x0, _, x1, terminal_end = lay.terminal
    crosses = _cross_roads(config)
    lanes: list[tuple[float, float, float, str, float]] = []  # lo, hi, offset, axis, yaw
    road_rows = [APRON_WIDTH] + [b[1] for b in _bands(config)]
    truck_lane: dict[tuple[float, float], int] = {}  # block (x0, y0) -> its truck lane
    for k in range(len(crosses) - 1):
        lo, hi = crosses[k] + CROSS_ROAD_WIDTH + 1.0, crosses[k + 1] - 1.0
        for ry in road_rows:
            lanes += [(lo, hi, ry + 3.0, "x", np.pi), (lo, hi, ry + 9.0, "x", 0.0)]
        for by0, _ in _bands(config):
            truck_lane[(round(lo - 1.0, 3), round(by0, 3))] = len(lanes)
            lanes.append((lo + 4.0, hi - 4.0, by0 + LEG_LANE + TRUCK_LANE / 2, "x", 0.0))
    apron = len(lanes)
    for ly in (15.0, 21.0, 27.0):
        lanes.append((x0 + 5.0, x1 - 5.0, ly, "x", float(rng.choice([0.0, np.pi]))))
    for cx in crosses:
        for by0, by1 in _bands(config):
            lanes += [(by0 + 1.0, by1 - 1.0, cx + 3.75, "y", -np.pi / 2),
                      (by0 + 1.0, by1 - 1.0, cx + 11.25, "y", np.pi / 2)]
    used: dict[int, list[tuple[float, float]]] = {}

    def place(li: int, c: float, kind: str, trailer: str, cab: int, load: float) -> bool:
        """A vehicle centred at ``c`` along lane ``li`` if it fits there; True if placed."""
        lo, hi, off, axis, yaw = lanes[li]
        truck = Truck(0.0, 0.0, yaw, cab, trailer, kind)
        length = truck.length
        if c - length / 2 < lo or c + length / 2 > hi or any(
                abs(c - u) < (length + w) / 2 + 2.0 for u, w in used.get(li, [])):
            return False
        used.setdefault(li, []).append((c, length))
        x, y = (c, off) if axis == "x" else (off, c)
        add_vehicle(lay, stacker, Truck(x, y, yaw, cab, trailer, kind),
                     rng.random() < load, axis == "x")
        return True

    fleet = int(rng.integers(len(palettes()["vehicle"])))  # the terminal's tractors
    for crane in lay.sts:
        if crane.boom_raised:
            continue
        first = apron + int(rng.integers(2))  # the lanes under the crane's portal
        step = TRACTOR_CAB + 13.0 + 2.5
        queued = int(rng.integers(3, 6))
        # The head of the queue stands under the crane: in the other portal lane when a
        # neighbouring crane's queue already reaches this spot.
        for li in (first, 2 * apron + 1 - first):
            heading = 1.0 if lanes[li][4] == 0.0 else -1.0
            if place(li, crane.x, "tractor", "40", fleet, 0.5):
                break
        for q in range(1, queued):
            place(li, crane.x - heading * q * step, "tractor", "40", fleet, 0.5)
    for rtg in lay.rtgs:
        li = truck_lane.get((round(_block_of(lay, rtg)[0], 3), round(rtg.y0, 3)))
        if li is not None:
            kind = "tractor" if rng.random() < 0.6 else "road"
            place(li, rtg.x, kind, "40", fleet if kind == "tractor" else int(rng.integers(6)),
                  0.7)
    _plan_reach_stackers(config, lay, rng)
    for x in np.arange(x0 + 12.0, x1 - 20.0, 14.5):  # chassis parked along the back road
        if rng.random() < 0.45:
            add_vehicle(lay, stacker, Truck(float(x) + 6.5, lay.yard_end + 3.1, 0.0, 5, "40",
                                             "chassis"), rng.random() < 0.2, True)
    for _ in range(config.trucks):
        for _try in range(40):
            li = int(rng.integers(len(lanes)))
            lo, hi = lanes[li][:2]
            trailer = str(rng.choice(["40", "20", "none"], p=[0.55, 0.25, 0.2]))
            length = Truck(0.0, 0.0, 0.0, 0, trailer).length
            if hi - lo < length + 1.0:
                continue
            if place(li, float(rng.uniform(lo + length / 2, hi - length / 2)), "road",
                     trailer, int(rng.integers(6)), 1.0):
                break
    for k, cx in enumerate(crosses):
        for j, (by0, by1) in enumerate(_bands(config)):
            if (k + j) % 2 == 0:
                lay.masts.append((cx + CROSS_ROAD_WIDTH / 2, (by0 + by1) / 2))
    for x in np.arange(x0 + 15.0, x1 - 10.0, 32.0):
        lay.lamps.append((float(x), lay.yard_end + 1.5, -1.0))
        lay.lamps.append((float(x) + 16.0, APRON_WIDTH - 1.0, 1.0))


def _block_of(lay: Layout, rtg: RtgCrane) -> Rect:
    """The block an RTG crane stands over."""
    return next(b for b in lay.blocks if b[0] <= rtg.x <= b[2] and abs(b[1] - rtg.y0) < 1e-6)


def _plan_reach_stackers(config: SceneConfig, lay: Layout, rng: np.random.Generator) -> None:
    """Reach stackers in the empty bays at the working faces, their boom towards the stacks."""
    length, width, _ = REACH_STACKER
    spots = []
    for block in lay.yard:
        ends = range(len(block.bays)) if block.face == -1 else range(len(block.bays) - 1,
                                                                      -1, -1)
        free = []  # the run of empty bays at the working face
        for k in ends:
            if k in block.used:
                break
            free.append(k)
        if not free:
            continue
        xs = [block.bays[k][0] for k in free]
        lo, hi = min(xs) - 3.3, max(xs) + 3.3  # the empty bays' extent (slot half-pitch)
        if hi - lo < length + 3.0:
            continue
        x = (lo + length / 2 + 1.0) if block.face == 1 else (hi - length / 2 - 1.0)
        spots.append((x, block))
    for k in rng.permutation(len(spots))[:config.reach_stackers]:
        x, block = spots[int(k)]
        _, by0, _, _ = block.rect
        y0 = by0 + LEG_LANE + TRUCK_LANE + 0.25
        y = float(rng.uniform(y0 + width / 2 + 0.5, y0 + ROWS_PER_BLOCK * ROW_PITCH - width / 2
                              - 0.5))
        yaw = np.pi if block.face == 1 else 0.0  # facing the stacks, away from the face
        lay.trucks.append(Truck(float(x), y, yaw, 3, "none", "reach"))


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


def container_boxes(config: SceneConfig) -> np.ndarray:
    """Every container of the scene as an axis-aligned box.

    Returns:
        (n, 6) float64 ``[xmin, ymin, zmin, xmax, ymax, zmax]`` in metres, one row per
        container (yard stacks, ship decks and trailers).
    """
    return np.array([c.bounds() for c in plan_layout(config).containers], np.float64).reshape(-1, 6)

