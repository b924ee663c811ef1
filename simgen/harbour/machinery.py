"""The terminal's machinery close up: what makes a crane or a carrier read as a machine.

Geometry, drawn into the merged meshes by :mod:`simgen.harbour.geometry` (its ``add_rtg``,
``add_sts`` and ``add_truck`` call the builders here):

- yard cranes (RTG): a bogie with rubber tyres under every leg (an 8-wheel crane: two tyres
  a leg; a 16-wheel crane: two axles of twin tyres), the diesel engine house on one sill
  beam, stairs zigzagging up the other leg frame, the operator cab hanging below a girder
  at one side of the trolley, and the trolley with its hoist drum, motor and electrical room;
- quay cranes (STS): rail bogies with their wheels, the machinery house on the backreach
  with a walkway deck and railings, the trolley and the cab under it, forestays and
  backstays from the A-frame apex to the boom, catwalks and hoist ropes along the outreach;
- straddle carriers and empty-container handlers (class ``vehicle``, kinds of
  :class:`~simgen.harbour.parts.Truck`).

Textures, added to the crane atlas by :func:`add_crane_tiles`: worn paint for every crane
colour (rust that bleeds from the joints and runs down in streaks, chipped spots, grime at
the foot), tyre tread and sidewall, louvred machinery cladding, stair flights, grating and
the rail bogie's side.

Planning (:func:`plan_machinery`, from the layout's ``machinery`` stream): the RTG fleet's
model (8 or 16 wheels) and each crane's cab side, empty handlers at the faces of the
container depot's lanes, straddle carriers in the lanes of the roads between the blocks.
Every part of a crane keeps the class ``crane``; carriers are ``vehicle`` and a box a
straddle carrier holds is ``container``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence

import numpy as np

from simgen.harbour.config import (
    APRON_WIDTH,
    BLOCK_DEPTH,
    CONTAINER_40FT,
    CONTAINER_HEIGHT,
    CROSS_ROAD_WIDTH,
    EMPTY_HANDLER,
    HIGH_CUBE_HEIGHT,
    HIGH_CUBE_SHARE,
    ROAD_WIDTH,
    ROW_PITCH,
    SIDES,
    STRADDLE_CARRIER,
    TEXTURE_CELL,
    SceneConfig,
    palettes,
)
from simgen.harbour.mesh import MeshBuilder, Tile, rot_z
from simgen.harbour.parts import TRAILER_DECK, Truck, overlaps
from simgen.harbour.textures import _mix, _noise, _shade, _smooth01, cladding, steel_paint, u8

# ---------------------------------------------------------------------------------------------
# dimensions
# ---------------------------------------------------------------------------------------------

#: RTG leg frames: legs RTG_LEG_X either side of the crane's x, RTG_LEG_INSET inside its block.
RTG_LEG_X, RTG_LEG_INSET = 3.2, 0.6
#: RTG tyres (an 18.00-25 size: 1.6 m across), the two axles of a bogie RTG_AXLE either side
#: of its leg; the bogie's top, where the leg stands.
RTG_TYRE_R, RTG_AXLE, RTG_BOGIE_TOP = 0.8, 0.95, 2.05
#: Widths of a single tyre (8-wheel crane) and of each of a twin pair (16-wheel), metres.
RTG_TYRE_W, RTG_TWIN_W = 0.56, 0.46
#: The RTG's girders: bottom and top (the trolley runs on them).
RTG_GIRDER = (19.6, 21.0)
#: The engine house on the sill beam of the leg frame away from the truck lane: its top.
RTG_HOUSE_TOP = 5.5
#: The operator cab: height and its gap below the girders, metres.
RTG_CAB_H, RTG_CAB_GAP = 2.3, 0.15
#: Sides of a tyre's polygon: a flat side lies on the ground (the tyre's contact patch).
TYRE_SIDES = 8
#: Where an idle STS crane (boom raised) parks its trolley and spreader: y, z.
STS_PARKED_TROLLEY_Y, STS_PARKED_SPREADER_Z = 42.0, 40.0
#: Crane colours with a worn variant ``<colour>_worn`` in the crane atlas.
WORN_COLOURS = ("red", "blue", "white", "yellow", "orange")
#: Carriers per harbour: empty handlers at the depot's lanes, straddle carriers on the roads.
EMPTY_HANDLERS, STRADDLE_CARRIERS = (2, 3), 2
#: A straddle carrier keeps this far (metres, in plan) from every other object; a handler
#: stands HANDLER_GAP from the stack it works and a little less from everything else.
CARRIER_CLEARANCE, HANDLER_GAP = 0.8, 0.45


def tyre_z(radius: float, sides: int = TYRE_SIDES) -> float:
    """Height of a tyre's axle over the ground when its flat bottom side lies at z = 0."""
    return radius * math.cos(math.pi / sides)


def rtg_legs(r) -> list[tuple[float, float]]:
    """(x, y) of an RTG's four legs (:class:`~simgen.harbour.layout.RtgCrane` ``r``)."""
    ya, yb = r.y0 + RTG_LEG_INSET, r.y1 - RTG_LEG_INSET
    return [(r.x + sx, y) for y in (ya, yb) for sx in (-RTG_LEG_X, RTG_LEG_X)]


def rtg_wheels(r) -> list[tuple[np.ndarray, float, float]]:
    """Every tyre of an RTG: (centre (3,), radius, width), axles along y (it drives along x).

    ``r.wheels`` 8: two tyres a leg, one on each axle of its bogie; 16: twin tyres on both.
    """
    z = tyre_z(RTG_TYRE_R)
    out = []
    for lx, ly in rtg_legs(r):
        for ax in (-RTG_AXLE, RTG_AXLE):
            if r.wheels == 16:
                for dy in (-(RTG_TWIN_W / 2 + 0.05), RTG_TWIN_W / 2 + 0.05):
                    out.append((np.array([lx + ax, ly + dy, z]), RTG_TYRE_R, RTG_TWIN_W))
            else:
                out.append((np.array([lx + ax, ly, z]), RTG_TYRE_R, RTG_TYRE_W))
    return out


def rtg_cab(r) -> tuple[np.ndarray, np.ndarray]:
    """(lo (3,), hi (3,)) corners of an RTG's operator cab: below the girder on the side
    ``r.cab_side`` of the trolley, its floor at most a metre below the spreader (which the
    layout hangs at least a metre above the stacks: so above every stack the crane spans)."""
    s = r.cab_side
    top = RTG_GIRDER[0] - RTG_CAB_GAP
    floor = max(top - RTG_CAB_H, r.spreader_z - 1.0)
    xa, xb = r.x + s * (RTG_LEG_X - 0.35), r.x + s * (RTG_LEG_X + 1.45)
    return (np.array([min(xa, xb), r.trolley_y - 1.1, floor]),
            np.array([max(xa, xb), r.trolley_y + 1.1, top]))


# ---------------------------------------------------------------------------------------------
# primitives
# ---------------------------------------------------------------------------------------------

def _poly(mb: MeshBuilder, corners: np.ndarray, uvs: np.ndarray, outward: np.ndarray) -> None:
    """A planar convex polygon wound so its normal points along ``outward``."""
    corners, uvs = np.asarray(corners, np.float64), np.asarray(uvs, np.float64)
    n = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    if n @ outward < 0:
        corners, uvs = corners[::-1], uvs[::-1]
    mb.polygon(corners, uvs)


def wheel(mb: MeshBuilder, centre: Sequence[float], radius: float, width: float, axis: str,
          tread: Tile, face: Tile, sides: int = TYRE_SIDES,
          caps: tuple[bool, bool] = (True, True)) -> None:
    """A tyre: a ``sides``-gon prism about a horizontal axle along world ``axis`` ("x" or
    "y"), one flat side at the bottom (the contact patch, at ``centre[2] - tyre_z``).

    The tread tile wraps each side once; ``face`` is mapped onto the caps as a disc (its
    inscribed circle is the tyre's outline). ``caps``: draw the (-axis, +axis) caps.
    """
    c = np.asarray(centre, np.float64)
    a = np.array([1.0, 0.0, 0.0]) if axis == "x" else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, (0.0, 0.0, 1.0))
    w = np.array([0.0, 0.0, 1.0])
    ang = -math.pi / 2 + (2 * np.arange(sides) + 1) * math.pi / sides
    ring = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * w  # (sides, 3) unit
    hw = a * width / 2
    t = tread
    quad_uv = np.array([[t.u0, t.v1], [t.u1, t.v1], [t.u1, t.v0], [t.u0, t.v0]])
    for i in range(sides - 1):  # the last side is the flat bottom on the ground: unseen
        p, q = ring[i], ring[(i + 1) % sides]
        _poly(mb, [c + radius * p - hw, c + radius * q - hw, c + radius * q + hw,
                   c + radius * p + hw], quad_uv, p + q)
    cu, cv = (face.u0 + face.u1) / 2, (face.v0 + face.v1) / 2
    disc = np.stack([cu + 0.5 * (face.u1 - face.u0) * np.cos(ang),
                     cv - 0.5 * (face.v1 - face.v0) * np.sin(ang)], -1)
    for sign, draw in zip((-1.0, 1.0), caps, strict=True):
        if draw:
            _poly(mb, c + sign * hw + radius * ring, disc, sign * a)


def _box(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray, lo: Sequence[float],
         hi: Sequence[float], tiles: Tile | dict[str, Tile], faces: Iterable[str] = SIDES) -> None:
    """An axis-aligned box of a body frame (``rot``, ``origin``) between local corners."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    mb.box(origin + rot @ ((lo + hi) / 2), (hi - lo) / 2, tiles, rot=rot, faces=faces)


def _beam(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray, p0: Sequence[float],
          p1: Sequence[float], width: float, tile: Tile) -> None:
    """A square member between two points of a body frame."""
    mb.beam(origin + rot @ np.asarray(p0, np.float64), origin + rot @ np.asarray(p1, np.float64),
            width, tile)


def worn(tiles: dict[str, Tile], colour: str) -> Tile:
    """The worn variant of crane paint ``colour`` (rust streaks, grime), else the paint."""
    return tiles.get(f"{colour}_worn", tiles[colour])


# ---------------------------------------------------------------------------------------------
# yard cranes (RTG)
# ---------------------------------------------------------------------------------------------

def rtg_machinery(mb: MeshBuilder, r, tiles: dict[str, Tile]) -> None:
    """What hangs on an RTG's frame (``add_rtg`` draws legs, ties and girders): tyred
    bogies, engine house, stairs, trolley with hoist, cab, spreader and ropes."""
    white, dark, grey = tiles["white"], tiles["dark"], tiles["grey"]
    tyre, face = tiles["tyre"], tiles["tyre_face"]
    twin = r.wheels == 16
    for c, radius, width in rtg_wheels(r):
        caps = (True, True)
        if twin:  # only the outer cap of each twin: the inner ones face each other, unseen
            leg_y = min((ly for _, ly in rtg_legs(r)), key=lambda ly: abs(ly - c[1]))
            caps = (bool(c[1] < leg_y), bool(c[1] > leg_y))
        wheel(mb, c, radius, width, "y", tyre, face, caps=caps)
    half = RTG_TWIN_W + 0.1 if twin else RTG_TYRE_W / 2 + 0.06
    wheel_top = tyre_z(RTG_TYRE_R) + RTG_TYRE_R
    for lx, ly in rtg_legs(r):  # the bogie frame over the tyres, the leg's pivot on it
        mb.span((lx - 1.15, ly - half, wheel_top + 0.06), (lx + 1.15, ly + half, RTG_BOGIE_TOP),
                dark, faces=SIDES + ("-z",))
        mb.span((lx - 0.3, ly - 0.3, 0.55), (lx + 0.3, ly + 0.3, wheel_top + 0.06), dark,
                faces=("+x", "-x", "+y", "-y"))
    _rtg_engine_house(mb, r, tiles)
    _rtg_stairs(mb, r, tiles)
    ty = r.trolley_y
    g1 = RTG_GIRDER[1]
    # trolley: frame on the girders, hoist drum and motor, the electrical room
    mb.span((r.x - 3.8, ty - 2.0, g1), (r.x + 3.8, ty + 2.0, g1 + 0.6), white,
            faces=SIDES + ("-z",))
    wheel(mb, (r.x - 0.4, ty - 1.0, g1 + 1.05), 0.45, 3.6, "x", dark, grey, sides=8)
    mb.span((r.x + 1.5, ty - 1.55, g1 + 0.6), (r.x + 2.9, ty - 0.45, g1 + 1.6), grey)  # motor
    mb.span((r.x - 3.5, ty + 0.2, g1 + 0.6), (r.x + 0.9, ty + 1.9, g1 + 2.4),
            {"*": tiles["house2"], "+z": grey})  # electrical room
    # the cab below the girder on one side, hung from a bracket of the trolley
    lo, hi = rtg_cab(r)
    s = r.cab_side
    mb.span(lo, hi, {"*": tiles["cabin"], "+z": grey}, faces=SIDES + ("-z",))
    hx = r.x + s * (RTG_LEG_X + 1.05)
    mb.span((min(r.x + s * 3.8, hx + s * 0.3), ty - 1.0, g1 + 0.2),
            (max(r.x + s * 3.8, hx + s * 0.3), ty + 1.0, g1 + 0.6), white)  # bracket
    for dy in (-0.8, 0.8):
        mb.span((hx - 0.08, ty + dy - 0.08, hi[2]), (hx + 0.08, ty + dy + 0.08, g1 + 0.2), dark,
                faces=("+x", "-x", "+y", "-y"))
    # spreader and hoist ropes
    mb.span((r.x - 6.1, ty - 1.25, r.spreader_z), (r.x + 6.1, ty + 1.25, r.spreader_z + 0.6),
            tiles["yellow"])
    for rx in (-2.5, 2.5):
        for ry in (-0.9, 0.9):
            mb.beam((r.x + rx, ty + ry, r.spreader_z + 0.5), (r.x + rx, ty + ry, g1 + 0.1),
                    0.1, dark)


def _rtg_engine_house(mb: MeshBuilder, r, tiles: dict[str, Tile]) -> None:
    """The diesel generator set on the sill beam of the leg frame away from the truck lane:
    louvred house, radiator at one end, exhaust stack, fuel tank below the sill."""
    yb = r.y1 - RTG_LEG_INSET
    grey, dark = tiles["grey"], tiles["dark"]
    z0 = 2.8  # the sill beam's top (add_rtg)
    mb.span((r.x - 2.6, yb - 0.6, z0), (r.x + 1.9, yb + 0.55, RTG_HOUSE_TOP),
            {"*": tiles["house2"], "+z": grey})
    mb.span((r.x + 1.9, yb - 0.55, z0), (r.x + 2.6, yb + 0.5, RTG_HOUSE_TOP - 0.3),
            {"*": dark, "+x": tiles["grating"]})  # radiator
    mb.cylinder(r.x + 1.2, yb + 0.1, 0.13, RTG_HOUSE_TOP, RTG_HOUSE_TOP + 1.5, dark, dark, 6)
    mb.span((r.x - 2.4, yb - 0.35, 1.75), (r.x - 0.6, yb + 0.35, 2.0), tiles[r.colour],
            faces=SIDES + ("-z",))  # fuel tank under the sill


def _rtg_stairs(mb: MeshBuilder, r, tiles: dict[str, Tile]) -> None:
    """Stairs up the outer face of the truck-lane leg frame: four flights between its legs,
    landings at the legs."""
    ya = r.y0 + RTG_LEG_INSET
    stair, grating = tiles["stair"], tiles["grating"]
    y = ya - 0.45 - 0.5  # the flights' centre line, 0.1 m off the legs' outer faces
    z = RTG_BOGIE_TOP
    rise = (RTG_GIRDER[0] - 1.4 - z) / 4
    ends = (r.x - RTG_LEG_X + 0.6, r.x + RTG_LEG_X - 0.6)
    for k in range(4):
        xa, xb = ends if k % 2 == 0 else ends[::-1]
        mb.beam((xa, y, z), (xb, y, z + rise), 0.8, stair, depth=0.16)
        z += rise
    for k in range(5):  # a landing at the foot of every flight and at the top
        sx = -1.0 if k % 2 == 0 else 1.0
        xa, xb = sorted((r.x + sx * (RTG_LEG_X + 0.45), ends[k % 2]))
        zl = RTG_BOGIE_TOP + k * rise
        mb.span((xa, y - 0.4, zl - 0.1), (xb, y + 0.4, zl), grating, faces=SIDES + ("-z",))


# ---------------------------------------------------------------------------------------------
# quay cranes (STS)
# ---------------------------------------------------------------------------------------------

def sts_machinery(mb: MeshBuilder, crane, tiles: dict[str, Tile], boom: tuple[float, float],
                  tip: tuple[float, float], apex: tuple[float, float]) -> None:
    """What an STS crane carries (``add_sts`` draws portal, boom and A-frame): boom ties, the
    machinery house on the backreach, trolley, cab, spreader, ropes and catwalks.

    Args:
        crane: the :class:`~simgen.harbour.layout.StsCrane`.
        boom: (bottom, top) z of the boom girders.
        tip: (y, z) of the boom's tip (raised or lowered).
        apex: (y, z) of the A-frame's apex.
    """
    xc = crane.x
    boom_lo, boom_hi = boom
    tip_y, tip_z = tip
    white, dark, grey = tiles["white"], tiles["dark"], tiles["grey"]
    grating = tiles["grating"]
    if crane.boom_raised:
        trolley_y, spreader_z = STS_PARKED_TROLLEY_Y, STS_PARKED_SPREADER_Z
    else:
        trolley_y, spreader_z = crane.trolley_y, crane.spreader_z
    # boom ties: forestays to the outreach, backstays to the backreach's end
    for bx in (-4.0, 4.0):
        x = xc + bx
        top = (x, *apex)
        fore = [(tip_y + 1.0, tip_z)] if crane.boom_raised else [
            (tip_y + 1.0, boom_hi), (-40.0, boom_hi), (-22.0, boom_hi)]
        for y, z in fore:
            mb.beam(top, (x, y, z), 0.3, dark)
        for y in (44.0, 51.0):
            mb.beam(top, (x, y, boom_hi), 0.35, dark)
    # machinery house on a walkway deck with railings, fans on its roof
    mb.span((xc - 6.7, 36.6, boom_hi), (xc + 6.7, 52.2, boom_hi + 0.15), grating,
            faces=SIDES + ("-z",))
    for sx in (-6.6, 6.6):
        mb.beam((xc + sx, 36.8, boom_hi + 1.1), (xc + sx, 52.0, boom_hi + 1.1), 0.06, dark)
    hz = boom_hi + 0.15
    mb.span((xc - 5.5, 38.0, hz), (xc + 5.5, 51.0, hz + 5.4), tiles["house2"])
    mb.span((xc - 5.5, 38.0, hz + 5.4), (xc + 5.5, 51.0, hz + 5.7), grey,
            faces=("+x", "-x", "+y", "-y", "+z"))  # machinery house roof
    mb.span((xc - 2.5, 44.0, hz + 5.7), (xc + 2.5, 49.0, hz + 7.1), tiles[crane.colour])  # fans
    mb.span((xc + 2.6, 39.0, hz + 5.7), (xc + 4.6, 41.5, hz + 6.7), grey)  # air conditioner
    if not crane.boom_raised:  # catwalks outside the boom girders, hoist ropes along it
        for sx in (-1.0, 1.0):
            xa, xb = sorted((xc + sx * 4.7, xc + sx * 5.6))
            mb.span((xa, tip_y + 1.0, boom_lo), (xb, 36.6, boom_lo + 0.12), grating,
                    faces=SIDES + ("-z",))
            mb.beam((xc + sx * 5.55, tip_y + 1.0, boom_lo + 1.1),
                    (xc + sx * 5.55, 36.6, boom_lo + 1.1), 0.05, dark)
            mb.beam((xc + sx * 1.2, tip_y + 1.5, boom_lo + 0.4), (xc + sx * 1.2, 38.0,
                                                                  boom_lo + 0.4), 0.07, dark)
    # trolley, the cab under it, spreader and ropes
    mb.span((xc - 4.8, trolley_y - 3.5, boom_lo - 1.2), (xc + 4.8, trolley_y + 3.5, boom_hi - 1.0),
            white)
    mb.span((xc + 0.6, trolley_y - 1.6, boom_lo - 4.4), (xc + 3.6, trolley_y + 1.6, boom_lo - 1.2),
            tiles["cabin"], faces=("+x", "-x", "+y", "-y", "-z"))
    mb.span((xc - 6.1, trolley_y - 1.3, spreader_z), (xc + 6.1, trolley_y + 1.3, spreader_z + 0.8),
            tiles["yellow"])
    for rx in (-3.0, 3.0):
        for ry in (-1.0, 1.0):
            mb.beam((xc + rx, trolley_y + ry, spreader_z + 0.7),
                    (xc + rx * 0.8, trolley_y + ry, boom_lo - 1.1), 0.12, dark)


# ---------------------------------------------------------------------------------------------
# carriers (class vehicle)
# ---------------------------------------------------------------------------------------------

MACHINE_KINDS = ("straddle", "handler")


def add_machine(mb: MeshBuilder, t: Truck, tiles: dict[str, Tile]) -> None:
    """A straddle carrier or an empty-container handler (``t.kind``), local x to the front,
    its spreader at ``t.lift`` metres."""
    rot, origin = rot_z(t.yaw), np.array([t.x, t.y, 0.0])
    if t.kind == "straddle":
        _straddle(mb, rot, origin, t, tiles)
    elif t.kind == "handler":
        _handler(mb, rot, origin, t, tiles)
    else:
        raise ValueError(f"no machine of kind {t.kind!r}; valid: {', '.join(MACHINE_KINDS)}")


def _local_wheel(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray, x: float, y: float,
                 radius: float, width: float, tyre: Tile) -> None:
    """A tyre of a body frame yawed by a multiple of 90 degrees (axle along local y)."""
    c = origin + rot @ np.array([x, y, tyre_z(radius)])
    axis = "y" if abs(rot[1, 1]) > 0.5 else "x"
    wheel(mb, c, radius, width, axis, tyre, tyre)


def _straddle(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray, t: Truck,
              tiles: dict[str, Tile]) -> None:
    """A straddle carrier (1-over-3): two side frames on four tyres each, legs, a top frame
    with the engine, the cab at the front, a 40 ft spreader between the legs."""
    paint, dark, tyre = tiles[f"paint{t.cab}"], tiles["chassis"], tiles["tyre"]
    length, width, height = STRADDLE_CARRIER
    ys = width / 2 - 0.35
    for sy in (-ys, ys):
        for x in (-3.75, -1.25, 1.25, 3.75):
            _local_wheel(mb, rot, origin, x, sy, 0.6, 0.45, tyre)
        _box(mb, rot, origin, (-4.6, sy - 0.3, 1.2), (4.6, sy + 0.3, 2.0), paint,
             faces=SIDES + ("-z",))
        for x in (-3.3, 3.3):
            _box(mb, rot, origin, (x - 0.3, sy - 0.28, 2.0), (x + 0.3, sy + 0.28, 12.8), paint,
                 faces=("+x", "-x", "+y", "-y"))
        _beam(mb, rot, origin, (-3.0, sy, 2.4), (3.0, sy, 12.3), 0.25, dark)
        _box(mb, rot, origin, (-4.8, sy - 0.32, 12.8), (4.8, sy + 0.32, 13.6), paint,
             faces=SIDES + ("-z",))
    for x0 in (-4.8, 4.0):
        _box(mb, rot, origin, (x0, -ys + 0.32, 12.9), (x0 + 0.8, ys - 0.32, 13.6), paint,
             faces=SIDES + ("-z",))
    _box(mb, rot, origin, (-4.6, -ys - 0.2, 13.6), (-1.2, ys + 0.2, height), paint)  # engine
    _box(mb, rot, origin, (4.8, 0.4, 11.6), (6.0, ys + 0.3, 14.0),
         {"*": tiles[f"cab{t.cab}"], "+z": paint}, faces=SIDES + ("-z",))  # cab
    lift = t.lift
    _box(mb, rot, origin, (-6.12, -1.25, lift), (6.12, 1.25, lift + 0.5), dark,
         faces=SIDES + ("-z",))  # spreader
    for x in (-4.4, 4.4):
        for y in (-0.9, 0.9):
            _box(mb, rot, origin, (x - 0.06, y - 0.06, lift + 0.5), (x + 0.06, y + 0.06, 12.9),
                 dark, faces=("+x", "-x", "+y", "-y"))


def _handler(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray, t: Truck,
             tiles: dict[str, Tile]) -> None:
    """An empty-container handler: counterweighted body on four tyres, offset cab, a
    two-stage mast at the front and a 40 ft side-lift spreader at ``t.lift``."""
    paint, dark, tyre = tiles[f"paint{t.cab}"], tiles["chassis"], tiles["tyre"]
    _, spread, mast = EMPTY_HANDLER
    half = spread / 2
    _box(mb, rot, origin, (-3.2, -1.75, 0.7), (1.6, 1.75, 1.9), paint, faces=SIDES + ("-z",))
    _box(mb, rot, origin, (-3.45, -1.75, 0.6), (-2.3, 1.75, 2.6), {"*": paint, "+z": dark},
         faces=SIDES + ("-z",))  # counterweight
    _box(mb, rot, origin, (-2.3, -1.4, 1.9), (-0.9, 1.4, 2.5), paint)  # engine hood
    _box(mb, rot, origin, (-0.9, -0.3, 1.9), (0.9, 1.5, 4.3), {"*": tiles[f"cab{t.cab}"],
                                                                "+z": paint})
    for y in (-1.55, 1.55):
        _local_wheel(mb, rot, origin, 0.7, y, 0.62, 0.6, tyre)
        _local_wheel(mb, rot, origin, -2.4, y, 0.55, 0.45, tyre)
    lift = t.lift
    top = max(mast, lift + 1.6)
    for y in (-0.9, 0.9):  # outer mast, and the inner one run out above it when lifting high
        _box(mb, rot, origin, (1.7, y - 0.16, 0.3), (2.05, y + 0.16, min(top, mast)), dark,
             faces=SIDES + ("-z",))
        if top > mast:
            _box(mb, rot, origin, (1.75, y * 0.7 - 0.12, mast - 1.5), (2.0, y * 0.7 + 0.12, top),
                 dark, faces=SIDES)
    _box(mb, rot, origin, (1.7, -1.06, min(top, mast) - 0.4), (2.05, 1.06, min(top, mast)), dark)
    _box(mb, rot, origin, (2.05, -1.0, lift - 0.8), (2.3, 1.0, lift + 0.6), dark,
         faces=SIDES + ("-z",))  # carriage
    _box(mb, rot, origin, (2.3, -half, lift), (2.75, half, lift + 0.45), tiles["paint3"],
         faces=SIDES + ("-z",))  # spreader
    for y in (-half + 0.1, half - 0.1):  # its locking arms
        _box(mb, rot, origin, (2.3, y - 0.1, lift - 0.5), (2.75, y + 0.1, lift), dark,
             faces=("+x", "-x", "+y", "-y", "-z"))


def machine_rect(t: Truck) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1): the plan footprint of a machine (its local extent, yawed)."""
    if t.kind == "straddle":
        lo, hi = (-STRADDLE_CARRIER[0] / 2, -STRADDLE_CARRIER[1] / 2), (
            STRADDLE_CARRIER[0] / 2, STRADDLE_CARRIER[1] / 2)
    else:
        lo, hi = (-3.45, -EMPTY_HANDLER[1] / 2), (2.75, EMPTY_HANDLER[1] / 2)
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    c, s = math.cos(t.yaw), math.sin(t.yaw)
    w = corners @ np.array([[c, s], [-s, c]]) + (t.x, t.y)
    return (float(w[:, 0].min()), float(w[:, 1].min()), float(w[:, 0].max()),
            float(w[:, 1].max()))


# ---------------------------------------------------------------------------------------------
# planning
# ---------------------------------------------------------------------------------------------

def plan_machinery(config: SceneConfig, lay, rng: np.random.Generator, stacker) -> None:
    """The RTG fleet's model and cab sides; empty handlers and straddle carriers.

    Runs after every other planner (its own stream: nothing else draws differently); the
    carriers go to the end of ``lay.trucks`` and keep CARRIER_CLEARANCE from every box,
    building, vehicle and crane leg in plan.
    """
    wheels = 16 if rng.random() < 0.5 else 8  # one model for the whole fleet
    lay.rtgs[:] = [dataclasses.replace(r, wheels=wheels, cab_side=int(rng.choice([-1, 1])))
                   for r in lay.rtgs]
    taken = _footprints(lay)
    n = int(rng.integers(EMPTY_HANDLERS[0], EMPTY_HANDLERS[1] + 1))
    faces = _depot_faces(lay)
    for k in rng.permutation(len(faces))[:4 * n]:
        if n == 0:
            break
        face_y, side, stacks = faces[int(k)]
        x, z_top = stacks[int(rng.integers(len(stacks)))]
        yaw = math.pi / 2 if side > 0 else -math.pi / 2  # towards the lane
        y = face_y - side * (HANDLER_GAP + 2.75)
        t = Truck(x, y, yaw, 3 if rng.random() < 0.7 else 0, "none", "handler",
                  lift=max(1.0, z_top - 0.45))
        if not overlaps(machine_rect(t), taken, HANDLER_GAP - 0.15):
            lay.trucks.append(t)
            taken.append(machine_rect(t))
            n -= 1
    lanes = _road_lanes(config, lay)
    placed = 0
    for _ in range(40 * STRADDLE_CARRIERS):
        if placed == STRADDLE_CARRIERS or not lanes:
            break
        lo, hi, y, yaw = lanes[int(rng.integers(len(lanes)))]
        half = STRADDLE_CARRIER[0] / 2
        if hi - lo < 2 * half + 2.0:
            continue
        x = float(rng.uniform(lo + half + 1.0, hi - half - 1.0))
        laden = rng.random() < 0.6
        high = bool(rng.random() < HIGH_CUBE_SHARE)
        lift = TRAILER_DECK + (HIGH_CUBE_HEIGHT if high else CONTAINER_HEIGHT) if laden else \
            float(rng.uniform(8.0, 10.5))
        t = Truck(x, y, yaw, 3 if rng.random() < 0.5 else 2, "none", "straddle", lift=lift)
        if overlaps(machine_rect(t), taken, CARRIER_CLEARANCE):
            continue
        lay.trucks.append(t)
        taken.append(machine_rect(t))
        placed += 1
        if laden:
            stacker.stack(x, y, TRAILER_DECK, True, 1, stacker.fleet_tile(), high=high)


def _footprints(lay) -> list[tuple[float, float, float, float]]:
    """Plan rectangles of what a carrier must keep clear of: containers, buildings,
    vehicles (a road width of 2.6 m; reach stackers 4.2 m), RTGs with their stairs, masts."""
    out = [tuple(c.bounds()[i] for i in (0, 1, 3, 4)) for c in lay.containers]
    out += [b.rect for b in lay.buildings]
    for t in lay.trucks:
        half_w = 2.1 if t.kind == "reach" else 1.3
        length = t.length if t.kind != "reach" else 11.5
        along = abs(math.cos(t.yaw)) > 0.5
        hx, hy = (length / 2, half_w) if along else (half_w, length / 2)
        out.append((t.x - hx, t.y - hy, t.x + hx, t.y + hy))
    for r in lay.rtgs:
        out.append((r.x - RTG_LEG_X - 1.8, r.y0 - 1.0, r.x + RTG_LEG_X + 1.8, r.y1 + 0.2))
    out += [(x - 2.0, y - 2.0, x + 2.0, y + 2.0) for x, y in lay.masts]
    out += [(x - 0.5, y - 3.0, x + 0.5, y + 3.0) for x, y, _ in lay.lamps]
    return out


def _depot_faces(lay) -> list[tuple[float, int, list[tuple[float, float]]]]:
    """The faces of the container depot's lanes (ground stacks beyond the terminal, six rows
    a lane): (y of the face, +1 if the lane lies towards +y of it, [(x, top z) of the stacks
    in the face row])."""
    x0, _, x1, terminal_end = lay.terminal
    ground = [c for c in lay.containers if c.z == 0.0 and c.along_x and (
        c.x < x0 - 20.0 or c.x > x1 + 20.0)]
    rows: dict[tuple[int, float], list] = {}
    for c in ground:  # group by side of the terminal and row
        rows.setdefault((int(c.x > 0), round(c.y, 2)), []).append(c)
    tops: dict[tuple[float, float], float] = {}
    for c in lay.containers:
        key = (round(c.x, 2), round(c.y, 2))
        tops[key] = max(tops.get(key, 0.0), c.z + c.height)
    faces = []
    for side in (0, 1):
        ys = sorted(y for s, y in rows if s == side)
        lanes, cur = [], []
        for y in ys:
            if cur and y - cur[-1] > ROW_PITCH + 0.5:
                lanes.append(cur)
                cur = []
            cur.append(y)
        if cur:
            lanes.append(cur)
        for lane in lanes:
            for row_y, sign in ((lane[0], 1), (lane[-1], -1)):
                stacks = sorted({(round(c.x, 2), tops[(round(c.x, 2), round(c.y, 2))])
                                 for c in rows[(side, row_y)]})
                faces.append((row_y - sign * CONTAINER_40FT[1] / 2, sign, stacks))
    return faces


def _road_lanes(config: SceneConfig, lay) -> list[tuple[float, float, float, float]]:
    """(x lo, x hi, y, yaw) of the driving lanes of the roads between the block bands (not
    the quay road or the back road, where lamp arms reach over the kerb lane)."""
    x0 = -config.yard_length / 2
    step = config.block_length + CROSS_ROAD_WIDTH
    crosses = [x0 + k * step for k in range(config.block_columns + 1)]
    first = APRON_WIDTH + ROAD_WIDTH + config.yard_setback  # the first band's y0
    out = []
    for j in range(config.block_rows - 1):
        ry = first + j * (BLOCK_DEPTH + ROAD_WIDTH) + BLOCK_DEPTH  # the road after band j
        for k in range(len(crosses) - 1):
            lo, hi = crosses[k] + CROSS_ROAD_WIDTH + 1.0, crosses[k + 1] - 1.0
            out += [(lo, hi, ry + 3.0, math.pi), (lo, hi, ry + 9.0, 0.0)]
    return out


# ---------------------------------------------------------------------------------------------
# textures of the crane atlas
# ---------------------------------------------------------------------------------------------

#: Rust of bare crane steel and the grime on a leg's foot, sRGB (the rust matches the colour
#: :func:`simgen.harbour.pbr._rustiness` roughens).
RUST, GRIME = (112, 62, 36), (72, 68, 62)


def worn_paint(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Crane steel after years at the quay: the coat of :func:`steel_paint`, faded and
    soiled in broad patches, rust that bleeds from the joints (the tile's top and its thirds:
    a 40 m leg has a joint every 13 m) and runs down in streaks, rust at the chipped edges
    and spots, and grime splashed on the lowest fifth (the foot of a leg)."""
    h = w = TEXTURE_CELL
    img = steel_paint(rng, rgb).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    img = img * (1.0 + 0.05 * _noise(rng, h, w, beta=2.6))[..., None]  # faded patches
    soil = _smooth01(_noise(rng, h, w, beta=2.0, stretch=(1.0, 0.25)), -0.2, 1.6)
    img = _mix(img, GRIME, 0.16 * soil)  # rain-washed dirt, in vertical runs
    streaks = _smooth01(_noise(rng, h, w, beta=2.2, stretch=(1.0, 0.04)), -0.2, 1.5)
    rust = np.zeros((h, w), np.float32)
    for top, strength in ((0.0, 1.0), (h / 3, 0.75), (2 * h / 3, 0.75)):
        length = (0.2 + 0.2 * rng.random()) * h
        bleed = _smooth01(_noise(rng, 4, w, beta=1.2)[0], -0.3, 1.0)[None, :]  # which columns
        run = np.exp(-np.clip(yy - top, 0, None) / length) * (yy >= top - 2)
        rust = np.maximum(rust, strength * run * bleed)
    edge = np.minimum(np.minimum(xx, w - 1 - xx), np.minimum(yy, h - 1 - yy))
    chipped = 0.7 * _smooth01(_noise(rng, h, w, beta=1.6), 0.6, 1.8) * (edge < 2.5)
    rust = rust * streaks + chipped + _smooth01(_noise(rng, h, w, beta=2.2), 1.9, 2.8)
    grime = _smooth01(yy / h, 0.78, 1.0) * (0.75 + 0.25 * _noise(rng, h, w, beta=2.0))
    img = _mix(img, RUST, 0.85 * np.clip(rust, 0, 1))
    grime = np.clip(grime, 0, 1)
    return u8(_mix(img * (1.0 - 0.3 * grime)[..., None], GRIME, 0.3 * grime))


def tyre_tread(rng: np.random.Generator) -> np.ndarray:
    """Black rubber tread: chevron lugs across the tyre's width (rows), grooves between."""
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    lug = ((xx + 0.6 * np.abs(yy - h / 2)) % 32) < 18
    f = np.where(lug, 1.0, 0.55) * (1.0 + 0.06 * _noise(rng, h, w, beta=1.5))
    f = f * (1 - 0.3 * ((yy < 6) | (yy > h - 7)))  # shoulders
    return u8(_shade((34, 34, 36), f))


def tyre_face(rng: np.random.Generator) -> np.ndarray:
    """A tyre's sidewall seen along its axle: black rubber ring, grey rim, dark hub, bolts
    (its inscribed circle is the tyre's outline)."""
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    d = np.hypot(yy - (h - 1) / 2, xx - (w - 1) / 2) / (h / 2)
    img = _shade((30, 30, 32), 1.0 + 0.05 * _noise(rng, h, w, beta=1.5))
    rim = d < 0.6
    img[rim] = (148, 148, 144)
    img[d < 0.22] = (70, 70, 72)
    ang = np.arctan2(yy - h / 2, xx - w / 2)
    bolts = (np.abs(d - 0.4) < 0.05) & (np.cos(10 * ang) > 0.7)
    img[bolts] = (92, 92, 90)
    img[(np.abs(d - 0.6) < 0.03)] = (60, 60, 60)  # the bead seat
    return u8(img)


def machinery_cladding(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Cladding of a machinery or engine house: corrugated panels with two louvred vents, a
    door, and grime streaking down from the vents."""
    h = w = TEXTURE_CELL
    img = cladding(rng, rgb).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for x0 in (10, 74):  # louvres: dark slats
        vent = (xx >= x0) & (xx < x0 + 34) & (yy >= 20) & (yy < 52)
        slat = np.where(((yy - 20) % 5) < 2, 0.35, 0.6)
        img[vent] = (np.asarray(rgb, np.float32) * slat[..., None])[vent]
        below = (xx >= x0) & (xx < x0 + 34) & (yy >= 52)
        img[below] *= (1 - 0.18 * np.exp(-(yy[below] - 52) / 30))[:, None]
    door = (xx >= 50) & (xx < 68) & (yy >= 54) & (yy < h - 4)
    img[door] *= 0.88
    img[door & ((xx < 51) | (xx > 66) | (yy < 55))] = (70, 70, 72)
    return u8(img)


def stair_flight(rng: np.random.Generator) -> np.ndarray:
    """A galvanised stair flight: treads across it (the columns run along the flight)."""
    h = w = TEXTURE_CELL
    _, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    f = np.where((xx % (w / 22)) < 2.0, 0.6, 1.0) * (1 + 0.05 * _noise(rng, h, w, beta=1.5))
    return u8(_shade((166, 168, 166), f))


def grating(rng: np.random.Generator) -> np.ndarray:
    """Walkway grating: a fine galvanised grid over the dark below it."""
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w]
    bars = ((xx % 4) == 0) | ((yy % 8) == 0)
    f = np.where(bars, 1.0, 0.45) * (1 + 0.05 * _noise(rng, h, w, beta=1.5))
    return u8(_shade((150, 152, 150), f))


def rail_bogie(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """The side of an STS rail bogie (drawn for a 6 m x 1.6 m face): four steel wheels on the
    rail, a frame above them, yellow buffers at its ends."""
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    img = _shade(rgb, 1.0 + 0.04 * _noise(rng, h, w, beta=1.5))
    sx, sy = w / 6.0, h / 1.6  # pixels per metre across and up the face
    for cx_m in (0.9, 2.3, 3.7, 5.1):
        d = np.hypot((xx - cx_m * sx) / sx, (yy - (1.6 - 0.45) * sy) / sy)
        img[d < 0.45] = (38, 38, 40)
        img[d < 0.12] = (120, 120, 118)
    img[yy < 0.5 * sy] *= 1.15  # the frame, lit from above
    buffers = ((xx < 0.25 * sx) | (xx > w - 0.25 * sx)) & (yy > 0.35 * sy) & (yy < 0.9 * sy)
    img[buffers] = (214, 170, 36)
    return u8(img)


def add_crane_tiles(atlas, rng: np.random.Generator) -> None:
    """Queue the machinery's tiles in the crane atlas (``rng``: their own stream, so the
    other atlases draw as they would without them)."""
    pal = palettes()["crane"]
    for colour in WORN_COLOURS:
        atlas.add(f"{colour}_worn", worn_paint(rng, pal[colour]))
    atlas.add("house2", machinery_cladding(rng, pal["white"]))
    atlas.add("tyre", tyre_tread(rng))
    atlas.add("tyre_face", tyre_face(rng))
    atlas.add("stair", stair_flight(rng))
    atlas.add("grating", grating(rng))
    atlas.add("bogie", rail_bogie(rng, pal["dark"]))
