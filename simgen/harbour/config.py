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

import numpy as np

from simgen.errors import UsageError
from simgen.flags import setting

# ---------------------------------------------------------------------------------------------
# Dimensions (metres) and fixed parts of the layout
# ---------------------------------------------------------------------------------------------

#: ISO container outer dimensions: 20 ft and 40 ft long, 8 ft wide, 8 ft 6 in high.
CONTAINER_20FT = (6.058, 2.438, 2.591)
CONTAINER_40FT = (12.192, 2.438, 2.591)
CONTAINER_HEIGHT = CONTAINER_20FT[2]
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

#: Tiles in the container atlas's colour strip (the longest run a stack can use is 7).
STRIP_LEN = 32
TEXTURE_CELL = 128  # pixels: height of every atlas tile, width a multiple of it
ATLAS_WIDTH = 1024


class SceneConfigError(UsageError, ValueError):
    """A :class:`SceneConfig` value out of range (the message names it and the valid range)."""


@dataclass(frozen=True)
class SceneConfig:
    """Layout parameters of the harbour; everything random is drawn from ``seed``.

    Each field carries its flag (:func:`simgen.flags.setting`; the seed's is the formation's
    ``--seed``); the ranges, some of which depend on other fields, are checked below.

    Attributes:
        seed: root of every random choice (layout and textures).
        yard_length: terminal length along the quay (x), metres.
        block_rows: container blocks across the yard (y), each a band of six rows.
        block_columns: container blocks along the quay (x), separated by cross roads.
        max_tier: highest container stack, in containers.
        fill: mean fraction of yard stack positions holding containers.
        sts_cranes: ship-to-shore gantry cranes on the quay.
        rtg_cranes: rubber-tyred gantry cranes over the container blocks.
        ships: moored container ships at the quay.
        trucks: container trucks and terminal tractors on the roads.
        sun_elevation_deg: sun elevation above the horizon, degrees.
        sun_azimuth_deg: direction towards the sun, degrees counter-clockwise from +x
            (225 = from the south-west over the sea, an afternoon sun).
        shadow_size: shadow-map texture size in pixels (the main shadow cost on software GL).
    """

    seed: int = setting(0, "layout seed", low=0, high=2**32 - 1, cli=False)
    yard_length: float = setting(360.0, "terminal length along the quay, metres")
    block_rows: int = setting(4, "container blocks across the yard")
    block_columns: int = setting(4, "container blocks along the quay")
    max_tier: int = setting(5, "highest container stack")
    fill: float = setting(0.7, "mean fraction of yard stack positions in use")
    sts_cranes: int = setting(4, "ship-to-shore cranes on the quay")
    rtg_cranes: int = setting(6, "yard gantry cranes over the blocks")
    ships: int = setting(2, "moored container ships")
    trucks: int = setting(16, "trucks on the roads")
    sun_elevation_deg: float = setting(50.0, "sun elevation, degrees", flag="--sun-elevation")
    sun_azimuth_deg: float = setting(225.0, "direction to the sun, degrees from +x",
                                     flag="--sun-azimuth")
    shadow_size: int = setting(1024, "shadow map size, pixels")

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, valid: str) -> None:
            if not ok:
                raise SceneConfigError(
                    f"scene {name}={getattr(self, name)!r} is out of range; valid: {valid}")

        for name in ("seed", "block_rows", "block_columns", "max_tier", "sts_cranes",
                     "rtg_cranes", "ships", "trucks", "shadow_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise SceneConfigError(f"scene {name}={value!r} must be an integer")
        check("seed", 0 <= self.seed <= 2**32 - 1, "an integer in 0..4294967295")
        check("yard_length", 200.0 <= self.yard_length <= 800.0, "200 to 800 metres")
        check("block_rows", 1 <= self.block_rows <= 8, "1 to 8")
        check("block_columns", 1 <= self.block_columns <= 12, "1 to 12")
        check("block_columns", self.block_length >= 4 * SLOT_PITCH,
              f"at most {self._max_columns()} for yard_length={self.yard_length:g} "
              "(blocks need 26 m)")
        check("max_tier", 1 <= self.max_tier <= 6, "1 to 6")
        check("fill", 0.0 <= self.fill <= 1.0, "0 to 1")
        check("sts_cranes", 0 <= self.sts_cranes <= int(self.yard_length // 34),
              f"0 to {int(self.yard_length // 34)} (34 m per crane along the quay)")
        check("rtg_cranes", 0 <= self.rtg_cranes <= 2 * self.block_rows * self.block_columns,
              f"0 to {2 * self.block_rows * self.block_columns} (two per block)")
        check("ships", 0 <= self.ships <= int(self.yard_length // 160),
              f"0 to {int(self.yard_length // 160)} (160 m of quay per ship)")
        check("trucks", 0 <= self.trucks <= 64, "0 to 64")
        check("sun_elevation_deg", 10.0 <= self.sun_elevation_deg <= 90.0, "10 to 90 degrees")
        check("sun_azimuth_deg", -360.0 <= self.sun_azimuth_deg <= 360.0, "-360 to 360 degrees")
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
        """The parameters as a JSON-serialisable dict (stored in every shard's ``scene``)."""
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------------------------
# Procedural textures: numpy -> uint8 RGB arrays -> PNG bytes
# ---------------------------------------------------------------------------------------------



def palettes() -> dict:
    """The paint colours shipped in ``scenes/palettes.json``."""
    text = resources.files("simgen.scenes").joinpath("palettes.json").read_text()
    return json.loads(text)

