"""Settings of the harbour: fixed dimensions, rendering constants and :class:`SceneConfig`.

The world frame (docs/schema.md): z up, metres, the quay/yard surface is the plane z = 0 and
the sea lies below it. The quay edge runs along the x axis at y = 0, the sea is at y < 0 and
the terminal extends inland (y > 0):

```
  y
  ^   hinterland (industrial plots, tanks)            fence
  |   buildings zone: warehouses, offices, parking    ----
  |   back road
  |   [block][x-road][block] ...  container yard: blocks of stacks, RTG cranes, roads
  |   quay road
  |   apron: STS crane rails, bollards
  +-------------------------------------------------------> x      quay edge, y = 0
      moored ships, water (z = WATER_Z)
```
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from importlib import resources

from simgen.core.errors import UsageError
from simgen.core.flags import check_bounds, flag_of, setting, settings_field

# ---------------------------------------------------------------------------------------------
# Dimensions (metres) and fixed parts of the layout
# ---------------------------------------------------------------------------------------------

#: ISO 668 container outer dimensions: 20 ft and 40 ft long, 8 ft wide, 8 ft 6 in high.
CONTAINER_20FT = (6.058, 2.438, 2.591)
CONTAINER_40FT = (12.192, 2.438, 2.591)
CONTAINER_HEIGHT = CONTAINER_20FT[2]
#: High cube (9 ft 6 in): most 40 ft boxes built in the last 15 years.
HIGH_CUBE_HEIGHT = 2.896
#: Share of 40 ft boxes that are high cubes (allocated by count, so every seed matches it).
HIGH_CUBE_SHARE = 0.6
#: Gross density of an RTG block (TEU per hectare of the block band) the yard plan aims at.
BLOCK_DENSITY_TEU_HA = (900.0, 1500.0)
#: Reefer racks hold at most this many tiers (steel plug-in frames with walkways).
REEFER_TIERS = 3
#: Yard slot pitch along a row: one 20 ft (0.44 m gap) or two slots per 40 ft (0.81 m gap).
SLOT_PITCH = 6.5
#: Row pitch across a block: 0.35 m between neighbouring rows (no shared faces).
ROW_PITCH = 2.79
ROWS_PER_BLOCK = 6
#: A block band across y: RTG leg lane, truck lane, six rows, RTG leg lane.
LEG_LANE = 1.2
TRUCK_LANE = 4.5
BLOCK_DEPTH = 2 * LEG_LANE + TRUCK_LANE + ROWS_PER_BLOCK * ROW_PITCH + 0.5  # 23.14 m
ROAD_WIDTH = 12.0
CROSS_ROAD_WIDTH = 15.0
APRON_WIDTH = 45.0
#: Drones keep this far inland of the apron: the STS cranes' backreach overhangs it.
STS_BACKREACH_CLEARANCE = 15.0
STS_RAILS_Y = (6.0, 36.0)  # ship-to-shore crane rails (30 m gauge) on the apron
#: Straddle carrier (1-over-3): length over its 40 ft spreader, width, height.
STRADDLE_CARRIER = (12.24, 4.9, 14.6)
#: Empty-container handler: length (counterweight to spreader), width of its 40 ft
#: side-lift spreader, height of its outer mast.
EMPTY_HANDLER = (6.2, 12.24, 11.5)
BUILDING_ZONE_DEPTH = 70.0
#: The sea surface lies below the quay; the quay wall shows between.
WATER_Z = -3.0
#: Land, sea and hinterland extend this far from the origin, beyond the fog's end.
WORLD_HALF = 1200.0

#: Rendering: stat.extent is the length unit of visual.map's fractions below.
EXTENT = 100.0
ZNEAR = 0.05  # metres
ZFAR = 1000.0  # metres; depth is 0 beyond this
SHADOW_HALF_WIDTH = 120.0  # metres: half-size of the directional light's shadow box
FOG_START = 200.0  # metres
FOG_END = 900.0  # metres
#: The sun light sits this far up-sun of the point its shadow box is centred on, so that
#: everything in the box (cranes up to ~110 m) lies beyond the light's near plane.
SUN_DISTANCE = 300.0

#: Light: direct sun (blocked in shadow) plus a shadowless skylight from above-behind.
SUN_DIFFUSE = (0.72, 0.70, 0.64)
SKY_AMBIENT = (0.30, 0.32, 0.36)
SKY_DIFFUSE = (0.22, 0.23, 0.26)
SKY_FILL_DIR = (0.25, 0.3, -0.92)

SKY_TOP = (0.42, 0.62, 0.86)
FOG_RGB = (0.80, 0.85, 0.90)
SKY_HORIZON = FOG_RGB  # the haze band and the fogged far ground meet without a seam

#: Faces of a box drawn by default: all but the bottom, which no camera above sees.
SIDES = ("+x", "-x", "+y", "-y", "+z")

#: Colour tiles of the container atlas's strip (the longest run a stack can use is 7)...
STRIP_COLOURS = 32
#: ...followed by the same tiles with high-cube hatching: tile i + STRIP_COLOURS is tile i of
#: a high cube. STRIP_LEN rows in all.
STRIP_LEN = 2 * STRIP_COLOURS
TEXTURE_CELL = 128  # pixels: height of every atlas tile, width a multiple of it
ATLAS_WIDTH = 1024


class SceneConfigError(UsageError, ValueError):
    """A :class:`SceneConfig` value out of range (the message names it and the valid range)."""


@dataclass(frozen=True)
class SceneConfig:
    """Layout parameters of the harbour; everything random is drawn from ``seed``.

    Each field carries its flag and bounds (:func:`simgen.core.flags.setting`; the seed's flag
    is the formation's ``--seed``); the ranges that depend on other fields are checked in
    ``__post_init__``.

    Attributes:
        seed: root of every random choice (layout and textures).
        yard_length: terminal length along the quay (x), metres.
        block_rows: container blocks across the yard (y), each a band of six rows.
        block_columns: container blocks along the quay (x), separated by cross roads.
        max_tier: highest container stack, in containers (the stacking height of the yard
            cranes, "1 over max_tier"); export blocks reach it.
        fill: mean fraction of the yard's bays in use (a bay: one 20 ft or 40 ft slot
            across all six rows of a block); of the empty bays, a run lies at each block's
            working face and the rest are single bays spread along the block.
        sts_cranes: ship-to-shore gantry cranes on the quay.
        rtg_cranes: rubber-tyred gantry cranes over the container blocks.
        ships: moored container ships at the quay.
        trucks: container trucks and terminal tractors on the roads (besides the tractor
            queues under working quay cranes and the trucks under yard cranes).
        reefer_blocks: blocks racked for reefers (white, at most REEFER_TIERS high).
        reach_stackers: reach stackers working at the blocks' empty working faces.
        sun_elevation_deg: sun elevation above the horizon, degrees.
        sun_azimuth_deg: direction towards the sun, degrees counter-clockwise from +x
            (225 = from the south-west over the sea, an afternoon sun).
        shadow_size: shadow-map texture size in pixels (the main shadow cost on software GL).
        yard_setback: pavement between the quay road and the first block band, metres: moves
            the yard's road grid inland of the quay (0: the bands follow the quay road).
            Left out of :meth:`to_json` when 0, so harbours made before it keep their settings.
    """

    seed: int = setting(0, "layout seed", low=0, high=2**32 - 1, cli=False)
    yard_length: float = setting(360.0, "terminal length along the quay, metres", low=200.0,
                                  high=800.0)
    block_rows: int = setting(4, "container blocks across the yard", low=1, high=8)
    block_columns: int = setting(2, "container blocks along the quay", low=1, high=12)
    max_tier: int = setting(5, "highest container stack", low=1, high=6)
    fill: float = setting(0.7, "share of the yard's bays in use (the empty ones: a run at "
                          "each block's working face, single bays along it)", low=0.0, high=1.0)
    sts_cranes: int = setting(4, "ship-to-shore cranes on the quay", low=0)
    rtg_cranes: int = setting(6, "yard gantry cranes over the blocks", low=0)
    ships: int = setting(2, "moored container ships", low=0)
    trucks: int = setting(16, "trucks on the roads", low=0, high=64)
    reefer_blocks: int = setting(1, "racked reefer blocks (white high cubes, at most 3 high)",
                                 low=0)
    reach_stackers: int = setting(3, "reach stackers at the blocks' working faces", low=0,
                                  high=8)
    sun_elevation_deg: float = setting(50.0, "sun elevation, degrees", flag="--sun-elevation",
                                       low=10.0, high=90.0)
    sun_azimuth_deg: float = setting(225.0, "direction to the sun, degrees from +x",
                                     flag="--sun-azimuth", low=-360.0, high=360.0)
    shadow_size: int = setting(1024, "shadow map size, pixels (512, 1024, 2048 or 4096)",
                               low=512, high=4096)
    yard_setback: float = setting(0.0, "pavement between the quay road and the first block "
                                  "band, metres (moves the yard's road grid inland)", low=0.0,
                                  high=200.0)

    def __post_init__(self) -> None:
        check_bounds(self, error=SceneConfigError)

        def check(name: str, ok: bool, valid: str) -> None:  # the ranges other fields set
            if not ok:
                field = settings_field(SceneConfig, name)
                raise SceneConfigError(f"{flag_of(field)} {getattr(self, name)!r}: must be {valid}")

        check("block_columns", self.block_length >= 4 * SLOT_PITCH,
              f"at most {self._max_columns()} for --yard-length {self.yard_length:g} "
              "(blocks need 26 m)")
        check("sts_cranes", self.sts_cranes <= int(self.yard_length // 34),
              f"in 0..{int(self.yard_length // 34)} (34 m per crane along the quay)")
        check("rtg_cranes", self.rtg_cranes <= 2 * self.block_rows * self.block_columns,
              f"in 0..{2 * self.block_rows * self.block_columns} (two per block)")
        check("ships", self.ships <= int(self.yard_length // 160),
              f"in 0..{int(self.yard_length // 160)} (160 m of quay per ship)")
        check("reefer_blocks", self.reefer_blocks <= self.block_rows * self.block_columns,
              f"in 0..{self.block_rows * self.block_columns} (the number of blocks)")
        check("shadow_size", self.shadow_size in (512, 1024, 2048, 4096),
              "512, 1024, 2048 or 4096")

    def _max_columns(self) -> int:
        n = 1
        while (self.yard_length - (n + 2) * CROSS_ROAD_WIDTH) / (n + 1) >= 4 * SLOT_PITCH:
            n += 1
        return n

    @property
    def block_length(self) -> float:
        """Length (x) of one container block between cross roads, metres."""
        n = self.block_columns
        return (self.yard_length - (n + 1) * CROSS_ROAD_WIDTH) / n

    def to_json(self) -> dict:
        """The parameters as a JSON-serialisable dict (stored in every shard's ``scene``);
        ``yard_setback`` only when set."""
        out = dataclasses.asdict(self)
        if not out["yard_setback"]:
            del out["yard_setback"]
        return out


# ---------------------------------------------------------------------------------------------
# Procedural textures: numpy -> uint8 RGB arrays -> PNG bytes
# ---------------------------------------------------------------------------------------------


#: Container paints (sRGB, slightly weathered) and their share of the boxes: the liners'
#: colours weighted by fleet share and the lessors' (about half the fleet: maroon, brown,
#: beige, grey); white is one-way boxes and, in reefer blocks, reefers (the lines' fleet
#: shares and the lessors' colours as published by the lines, Triton, Textainer and Florens).
#: Weighted CIELAB chroma 26.7; 8 % above chroma 50.
CONTAINER_PAINTS: tuple[tuple[str, tuple[int, int, int], float], ...] = (
    ("lessor maroon", (118, 44, 40), 0.17),
    ("lessor brown", (104, 72, 54), 0.07),
    ("lessor beige", (190, 180, 158), 0.06),
    ("lessor grey", (132, 136, 136), 0.06),
    ("Maersk grey", (192, 194, 192), 0.14),
    ("MSC ochre", (186, 152, 84), 0.12),
    ("CMA CGM navy", (38, 54, 90), 0.10),
    ("COSCO blue", (52, 88, 140), 0.07),
    ("Hapag-Lloyd orange", (204, 106, 40), 0.05),
    ("Evergreen green", (48, 98, 64), 0.05),
    ("ONE magenta", (150, 44, 98), 0.04),
    ("white", (218, 218, 212), 0.04),
    ("Hamburg Sud red", (156, 44, 38), 0.03),
)


def palettes() -> dict:
    """The paint colours shipped in ``simgen/scenes/palettes.json``, plus ``"container"``: the
    CONTAINER_PAINTS colours (palette index = position)."""
    text = resources.files("simgen.scenes").joinpath("palettes.json").read_text()
    out = json.loads(text)
    out["container"] = [list(rgb) for _, rgb, _ in CONTAINER_PAINTS]
    return out
