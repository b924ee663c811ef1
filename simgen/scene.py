"""The procedural harbour: a seeded container terminal as one MuJoCo model.

The world frame follows DESIGN: z up, metres, the quay/yard surface is the plane z = 0 and the
sea lies below it. The quay edge runs along the x axis at y = 0, the sea is at y < 0 and the
terminal extends inland (y > 0):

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

The file reads top to bottom: settings (:class:`SceneConfig`), procedural textures, the mesh
builder that merges boxes into a few meshes, the layout (pure data drawn from seeded
generators), the assembly into an :class:`mujoco.MjSpec`, the queries the renderer uses
(:func:`flight_area`, :func:`geom_classes`, :func:`sun_position`) and the ``simgen scene``
command.

Speed: the renderer runs on software GL where every geom is a draw call (three times: shadow
map, colour pass, segmentation pass). All static geometry of one class is therefore merged into
one mesh per texture atlas, so the whole harbour is about twenty geoms. Segmentation maps by
geom, so every merged mesh holds exactly one class; its geom is named ``"<class>/<part>"``.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image

from simgen.conventions import CLASS_INDEX, CLASS_NAMES
from simgen.errors import UsageError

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

TEXTURE_CELL = 128  # pixels: height of every atlas tile, width a multiple of it
ATLAS_WIDTH = 1024


class SceneConfigError(UsageError, ValueError):
    """A :class:`SceneConfig` value out of range (the message names it and the valid range)."""


@dataclass(frozen=True)
class SceneConfig:
    """Layout parameters of the harbour; everything random is drawn from ``seed``.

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

    seed: int = 0
    yard_length: float = 360.0
    block_rows: int = 4
    block_columns: int = 4
    max_tier: int = 5
    fill: float = 0.7
    sts_cranes: int = 4
    rtg_cranes: int = 6
    ships: int = 2
    trucks: int = 16
    sun_elevation_deg: float = 50.0
    sun_azimuth_deg: float = 225.0
    shadow_size: int = 1024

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
        check("seed", self.seed >= 0, "an integer >= 0")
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


def _palettes() -> dict:
    """The paint colours shipped in ``scenes/palettes.json``."""
    text = resources.files("simgen.scenes").joinpath("palettes.json").read_text()
    return json.loads(text)


def _noise(rng: np.random.Generator, h: int, w: int, beta: float = 2.0,
           stretch: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """Tileable fractal noise (spectral synthesis: power ~ 1/f^beta), zero mean, unit std.

    Args:
        rng: source of the random phases.
        h, w: size in pixels.
        beta: spectral slope; 2 = cloudy, 1 = grainy.
        stretch: frequency scale along (rows, columns); > 1 stretches features across that
            axis (e.g. (0.1, 1) gives vertical streaks).

    Returns:
        (h, w) float32; periodic in both axes, so textures built on it tile seamlessly.
    """
    fy = np.fft.fftfreq(h)[:, None] * stretch[0]
    fx = np.fft.rfftfreq(w)[None, :] * stretch[1]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    spectrum = (rng.standard_normal(f.shape) + 1j * rng.standard_normal(f.shape)) * f ** (-beta / 2)
    spectrum[0, 0] = 0.0
    n = np.fft.irfft2(spectrum, s=(h, w))
    return (n / (n.std() + 1e-12)).astype(np.float32)


def _shade(rgb: Sequence[float], factor: np.ndarray) -> np.ndarray:
    """(H, W, 3) float image: a base colour times a per-pixel brightness factor."""
    return np.asarray(rgb, np.float32)[None, None, :] * factor[..., None]


def _mix(a: np.ndarray, b: np.ndarray | Sequence[float], t: np.ndarray | float) -> np.ndarray:
    """Per-pixel blend ``a * (1 - t) + b * t``; ``t`` (H, W) or scalar in [0, 1]."""
    t = np.asarray(t, np.float32)
    if t.ndim == 2:
        t = t[..., None]
    return a * (1.0 - t) + np.asarray(b, np.float32) * t


def _u8(img: np.ndarray) -> np.ndarray:
    return np.clip(img, 0, 255).astype(np.uint8)


def _png(img: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 image."""
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _smooth01(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _paint(rng: np.random.Generator, rgb: Sequence[float], h: int = TEXTURE_CELL,
           w: int = TEXTURE_CELL, grain: float = 0.05, edge: float = 0.25,
           grime: float = 0.08) -> np.ndarray:
    """A painted steel or plastic surface: base colour, grain, grime, darkened rim.

    The rim darkening outlines the faces of beams and boxes, which keeps merged geometry
    readable without per-geom colours.
    """
    f = 1.0 + grain * _noise(rng, h, w, beta=1.0) + grime * _noise(rng, h, w, beta=2.5)
    yy, xx = np.mgrid[0:h, 0:w]
    d = np.minimum(np.minimum(yy, h - 1 - yy) / h, np.minimum(xx, w - 1 - xx) / w)
    f = f * (1.0 - edge * (1.0 - _smooth01(d, 0.0, 0.06)))
    return _u8(_shade(rgb, f))


def _container_side(rng: np.random.Generator, rgb: Sequence[float], forty: bool = False
                    ) -> np.ndarray:
    """Long side of a 20 ft (or 40 ft) container: corrugation, rails, corner posts, rust,
    markings. One quad per side, so a 40 ft side has its own, twice as wide, tile."""
    h, w = TEXTURE_CELL, (4 if forty else 2) * TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    corrugation = np.sin(2 * np.pi * xx * (60 if forty else 30) / w)
    corrugation = np.sign(corrugation) * np.abs(corrugation) ** 0.5  # trapezoid ribs
    f = 1.0 + 0.13 * corrugation + 0.05 * _noise(rng, h, w, beta=1.2)
    f = f * (1 - 0.25 * ((yy < 7) | (yy > h - 9)))  # top and bottom side rails
    f = f * (1 - 0.3 * ((xx < 6) | (xx > w - 7)))  # corner posts
    f = f * (1 - 0.18 * _smooth01(yy, h * 0.7, h))  # road dirt near the bottom
    img = _shade(rgb, f)
    rust = _noise(rng, h, w, beta=2.2, stretch=(0.25, 1.0))
    rust_amount = _smooth01(rust + 0.8 * (np.abs(yy - h / 2) / (h / 2)) ** 4, 1.3, 2.4)
    img = _mix(img, np.array([112, 62, 36], np.float32)[None, None] * (0.8 + 0.2 * f[..., None]),
               0.85 * rust_amount)
    # owner code (fake text) top right and sometimes a big pale logo
    code = rng.random((2, 11)) < 0.6
    block = np.kron(code, np.ones((4, 3), bool))
    img[13:13 + block.shape[0], w - 48:w - 48 + block.shape[1]][block] = 235
    if rng.random() < 0.5:
        logo = np.kron(rng.random((3, 9)) < 0.55, np.ones((10, 12), bool))
        y0, x0 = 44, (w - logo.shape[1]) // 2
        sub = img[y0:y0 + logo.shape[0], x0:x0 + logo.shape[1]]
        sub[logo] = sub[logo] * 0.25 + 0.75 * np.array([232, 232, 226], np.float32)
    return _u8(img)


def _container_door(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Door end of a container: two leaves, four locking bars, frame."""
    h = w = TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    ribs = np.sin(2 * np.pi * yy * 5 / h)
    f = 1.0 + 0.06 * ribs + 0.05 * _noise(rng, h, w, beta=1.2)
    frame = (xx < 7) | (xx > w - 8) | (yy < 8) | (yy > h - 9)
    f = f * (1 - 0.3 * frame)
    f = f * (1 - 0.5 * (np.abs(xx - w / 2) < 1.2))  # gap between the leaves
    img = _shade(rgb, f)
    for bx in (18, 44, 84, 110):  # locking bars and handles
        img[8:h - 8, bx - 1:bx + 2] = (150, 150, 146)
        img[60:66, bx - 4:bx + 4] = (120, 120, 116)
    rust = _smooth01(_noise(rng, h, w, beta=2.0, stretch=(0.3, 1.0)), 1.4, 2.4)
    return _u8(_mix(img, (110, 60, 35), 0.8 * rust))


def _container_roof(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Roof (and blank front end) of a container: shallow ribs, rust patches, dirt."""
    h = w = TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    f = 1.0 + 0.06 * np.sin(2 * np.pi * xx * 12 / w) + 0.06 * _noise(rng, h, w, beta=1.5)
    f = f * (1 - 0.12 * _smooth01(_noise(rng, h, w, beta=2.5), 0.5, 2.0))
    img = _shade(rgb, f)
    rust = _smooth01(_noise(rng, h, w, beta=2.2), 1.2, 2.3)
    return _u8(_mix(img, (105, 60, 36), 0.8 * rust))


def _concrete(rng: np.random.Generator, h: int, w: int, rgb: Sequence[float],
              slab_px: tuple[int, int] | None, stains: float = 0.12) -> np.ndarray:
    """Tileable concrete pavement: tone variation, grain, stains and slab joints."""
    f = (1.0 + 0.05 * _noise(rng, h, w, beta=0.8) + 0.07 * _noise(rng, h, w, beta=2.2)
         - stains * _smooth01(_noise(rng, h, w, beta=2.6), 0.8, 2.5))
    if slab_px is not None:
        yy, xx = np.mgrid[0:h, 0:w]
        joints = ((yy % slab_px[0]) < 2) | ((xx % slab_px[1]) < 2)
        f = f * (1 - 0.28 * joints)
        # each slab a slightly different tone
        tone = rng.normal(0, 0.035, (h // slab_px[0] + 1, w // slab_px[1] + 1))
        f = f * (1 + tone[yy // slab_px[0], xx // slab_px[1]])
    return _shade(rgb, f)


def _asphalt(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    f = (1.0 + 0.10 * _noise(rng, h, w, beta=0.3) + 0.06 * _noise(rng, h, w, beta=2.0)
         - 0.10 * _smooth01(_noise(rng, h, w, beta=2.5), 1.0, 2.5))
    return _shade((74, 75, 78), f)


def _road_texture(rng: np.random.Generator) -> np.ndarray:
    """Road strip, 12 m along (u) x 12 m across; top half with markings, bottom half plain.

    Rows 0..255: a two-lane road across its width (edge lines, dashed centre line, tyre
    tracks); rows 256..511: plain asphalt for intersections.
    """
    w, h = 256, 512
    img = _asphalt(rng, h, w)
    px = 256 / ROAD_WIDTH  # pixels per metre across the road
    yy = np.arange(256, dtype=np.float32)[:, None] / px  # metres across
    xx = np.arange(w, dtype=np.float32)[None, :] * (12.0 / w)  # metres along
    tracks = np.zeros((256, w), np.float32)
    for lane in (3.0, 9.0):
        for off in (-0.9, 0.9):
            tracks += np.exp(-((yy - lane - off) / 0.35) ** 2)
    img[:256] *= (1 - 0.12 * np.clip(tracks, 0, 1))[..., None]
    paint = np.zeros((256, w), np.float32)
    paint += (np.abs(yy - 0.45) < 0.075) + (np.abs(yy - (ROAD_WIDTH - 0.45)) < 0.075)
    paint += (np.abs(yy - ROAD_WIDTH / 2) < 0.075) & ((xx % 6.0) < 3.0)
    wear = np.clip(1.0 - 0.35 * _smooth01(_noise(rng, 256, w, beta=1.0), 0.5, 2.0), 0, 1)
    img[:256] = _mix(img[:256], (228, 228, 220), np.clip(paint, 0, 1) * wear)
    return _u8(img)


def _apron_texture(rng: np.random.Generator) -> np.ndarray:
    """Quay apron strip: 10 m along (u) x APRON_WIDTH across (v, row 0 at the quay edge).

    Concrete slabs, a yellow safety line at the edge, the two STS crane rails in their
    channels and dashed white truck lanes between them.
    """
    w, h = 256, 1024
    px = h / APRON_WIDTH
    img = _concrete(rng, h, w, (150, 150, 146), (int(5 * px), 128))
    y = np.arange(h, dtype=np.float32)[:, None] / px + np.zeros((1, w), np.float32)
    x = np.arange(w, dtype=np.float32)[None, :] * (10.0 / w) + np.zeros((h, 1), np.float32)
    img = _mix(img, (60, 60, 62), np.abs(y - 0.3) < 0.3)  # rubbing strip at the edge
    img = _mix(img, (222, 180, 40), np.abs(y - 1.5) < 0.12)
    for ry in STS_RAILS_Y:
        img = _mix(img, (70, 68, 66), np.abs(y - ry) < 0.35)  # rail channel
        img = _mix(img, (168, 168, 172), np.abs(y - ry) < 0.07)  # polished rail head
    for ly in (12.0, 18.0, 24.0, 30.0):
        img = _mix(img, (226, 226, 220), (np.abs(y - ly) < 0.08) & ((x % 5.0) < 2.5))
    img = _mix(img, (226, 226, 220), np.abs(y - (APRON_WIDTH - 0.5)) < 0.08)
    return _u8(img)


def _water_texture(rng: np.random.Generator) -> np.ndarray:
    n = 512
    waves = _noise(rng, n, n, beta=1.6, stretch=(1.0, 0.35))
    swell = _noise(rng, n, n, beta=3.0)
    f = 1.0 + 0.10 * waves + 0.08 * swell
    img = _shade((44, 78, 92), f)
    glint = _smooth01(waves, 1.8, 3.0)
    return _u8(_mix(img, (170, 190, 196), 0.5 * glint))


def _quay_wall_texture(rng: np.random.Generator) -> np.ndarray:
    """Quay wall face: 10 m along x 4 m down (row 0 at the quay top)."""
    w, h = 256, 128
    img = _concrete(rng, h, w, (140, 138, 132), (h, 64), stains=0.05)
    yy = np.arange(h, dtype=np.float32)[:, None] + np.zeros((1, w), np.float32)
    streaks = _noise(rng, h, w, beta=2.0, stretch=(0.1, 1.0))
    img *= (1 - 0.25 * _smooth01(yy, h * 0.3, h) - 0.06 * streaks)[..., None]
    img = _mix(img, (46, 62, 44), 0.7 * _smooth01(yy, h * 0.8, h))  # algae at the waterline
    return _u8(img)


def _hinterland_texture(rng: np.random.Generator) -> np.ndarray:
    """Gravel, dirt and dry grass beyond the terminal fence (tiles every 60 m)."""
    n = 512
    base = _concrete(rng, n, n, (138, 132, 118), None, stains=0.1)
    grass = _smooth01(_noise(rng, n, n, beta=2.4), 0.2, 1.2)
    img = _mix(base, np.array([98, 112, 70], np.float32) * (
        1 + 0.15 * _noise(rng, n, n, beta=0.8))[..., None], 0.8 * grass)
    return _u8(img)


def _cladding(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Corrugated steel wall cladding, one 4 m x 4 m panel."""
    h = w = TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    f = 1.0 + 0.10 * np.sign(np.sin(2 * np.pi * xx * 16 / w)) + 0.04 * _noise(rng, h, w, 1.2)
    f = f * (1 - 0.2 * (yy < 3)) * (1 - 0.1 * _smooth01(yy, h * 0.75, h))
    return _u8(_shade(rgb, f))


def _roller_door(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    f = 1.0 + 0.12 * np.sin(2 * np.pi * yy * 24 / h) + 0.04 * _noise(rng, h, w, 1.0)
    frame = (xx < 12) | (xx > w - 13) | (yy < 14)
    img = _shade((150, 152, 150), f)
    img[frame] = (70, 72, 76)
    img[h - 6:, 12:w - 12] = (210, 170, 40)  # yellow kick plate
    return _u8(img)


def _office_window(rng: np.random.Generator, wall: Sequence[float],
                   glass: Sequence[float]) -> np.ndarray:
    """One office bay: a 4 m x 3.6 m floor with a window band and a spandrel."""
    h = w = TEXTURE_CELL
    img = _shade(wall, 1.0 + 0.05 * _noise(rng, h, w, beta=1.5))
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    win = (yy > 16) & (yy < 82) & (xx > 8) & (xx < w - 8)
    sky = 1.15 - 0.5 * (yy - 16) / 66 + 0.08 * _noise(rng, h, w, beta=2.5)
    img[win] = _shade(glass, sky)[win]
    mullion = win & ((np.abs(xx - w / 2) < 2) | (np.abs(xx - w / 4) < 1) |
                     (np.abs(xx - 3 * w / 4) < 1))
    img[mullion] = (60, 62, 66)
    return _u8(img)


def _roof(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    h = w = TEXTURE_CELL
    f = 1.0 + 0.08 * _noise(rng, h, w, 1.0) - 0.08 * _smooth01(_noise(rng, h, w, 2.4), 0.6, 2)
    return _u8(_shade(rgb, f))


def _hull(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """A 20 m stretch of hull side, deck edge (row 0) down to below the waterline.

    The side spans z = +7 .. -6; the red antifouling shows from 0.6 m above the waterline.
    """
    h, w = TEXTURE_CELL, 2 * TEXTURE_CELL
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    f = 1.0 + 0.05 * _noise(rng, h, w, 1.2) + 0.05 * _noise(rng, h, w, 2.5, (0.2, 1.0))
    f = f * (1 - 0.12 * ((xx % 64) < 1.5)) * (1 - 0.12 * (np.abs(yy - 40) < 1))  # plating
    img = _shade(rgb, f)
    img[:4] = (210, 210, 204)  # white sheer line
    water_row = int(h * (7.0 - (WATER_Z + 0.6)) / 13.0)
    img[water_row:] = _shade((142, 40, 34), f[water_row:])
    return _u8(img)


def _superstructure(rng: np.random.Generator) -> np.ndarray:
    """Accommodation block: white, one deck (3 m) of windows per tile."""
    h = w = TEXTURE_CELL
    img = _shade((224, 224, 218), 1.0 + 0.04 * _noise(rng, h, w, 1.5))
    yy, xx = np.mgrid[0:h, 0:w]
    win = (yy > 34) & (yy < 74) & ((xx % 32) > 6) & ((xx % 32) < 26)
    img[win] = (48, 60, 72)
    img[yy > h - 4] = (170, 170, 164)
    return _u8(img)


def _bridge(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    img = _shade((224, 224, 218), 1.0 + 0.04 * _noise(rng, h, w, 1.5))
    yy, xx = np.mgrid[0:h, 0:w]
    img[(yy > 30) & (yy < 96) & ((xx % 16) > 1)] = (38, 52, 66)
    return _u8(img)


def _hatch(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    f = 1.0 + 0.08 * np.sign(np.sin(2 * np.pi * xx * 6 / w)) + 0.06 * _noise(rng, h, w, 1.5)
    return _u8(_shade((62, 82, 70), f))


def _funnel(rng: np.random.Generator, band: Sequence[float]) -> np.ndarray:
    h = w = TEXTURE_CELL
    img = _shade((196, 60, 40), 1.0 + 0.04 * _noise(rng, h, w, 1.5))
    img[:22] = (30, 30, 32)
    img[44:76] = band
    return _u8(img)


def _cab(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Truck cab side/front: paint with a window in the upper half."""
    img = _paint(rng, rgb, edge=0.2).astype(np.float32)
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w]
    win = (yy > 14) & (yy < 54) & (xx > 14) & (xx < w - 14)
    img[win] = _shade((50, 62, 74), 1.1 - 0.4 * (yy - 14) / 40)[win]
    return _u8(img)


def _wood(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w]
    f = 1.0 + 0.08 * _noise(rng, h, w, 1.0, (1.0, 0.1))
    f = f * (1 - 0.5 * ((yy % 32) < 6))  # gaps between planks
    return _u8(_shade((168, 128, 84), f))


def _hazard(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w]
    stripes = ((xx + yy) % 64) < 32
    img = np.where(stripes[..., None], np.float32([226, 186, 30]), np.float32([30, 30, 30]))
    return _u8(img * (1 + 0.05 * _noise(rng, h, w, 1.0))[..., None])


# ---------------------------------------------------------------------------------------------
# Texture atlases and the mesh builder that merges geometry
# ---------------------------------------------------------------------------------------------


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


class Atlas:
    """Tiles packed row by row into one texture; every tile is TEXTURE_CELL pixels high."""

    INSET_PX = 2.5

    def __init__(self, name: str) -> None:
        self.name = name
        self._images: list[tuple[str, np.ndarray]] = []
        self.tiles: dict[str, Tile] = {}

    def add(self, key: str, image: np.ndarray) -> None:
        """Queue an (TEXTURE_CELL, k * TEXTURE_CELL, 3) uint8 image under ``key``."""
        assert image.shape[0] == TEXTURE_CELL and image.shape[1] % TEXTURE_CELL == 0
        self._images.append((key, image))

    def pack(self) -> np.ndarray:
        """Place the queued images; fills :attr:`tiles` and returns the atlas image."""
        x = y = 0
        spots = []
        for key, img in self._images:
            if x + img.shape[1] > ATLAS_WIDTH:
                x, y = 0, y + TEXTURE_CELL
            spots.append((key, img, x, y))
            x += img.shape[1]
        height = y + TEXTURE_CELL
        atlas = np.zeros((height, ATLAS_WIDTH, 3), np.uint8)
        inset = self.INSET_PX
        for key, img, x, y in spots:
            atlas[y:y + TEXTURE_CELL, x:x + img.shape[1]] = img
            self.tiles[key] = Tile((x + inset) / ATLAS_WIDTH, (y + inset) / height,
                                   (x + img.shape[1] - inset) / ATLAS_WIDTH,
                                   (y + TEXTURE_CELL - inset) / height)
        return atlas


#: Box faces: name -> (outward normal, right, up) axes in the box frame; right x up = normal,
#: and "up" of vertical faces is +z so a tile's top row lands at the top of the face.
_BOX_FACES = {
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
            n, rt, up = (np.asarray(a, np.float64) for a in _BOX_FACES[name])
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

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(verts (n, 3), normals (n, 3), uvs (n, 2), faces (m, 3) int) of the merged mesh."""
        return (np.concatenate(self._verts), np.concatenate(self._normals),
                np.concatenate(self._uvs), np.concatenate(self._faces).astype(np.int32))


# ---------------------------------------------------------------------------------------------
# Layout: what stands where (pure data, drawn from seeded generators)
# ---------------------------------------------------------------------------------------------

Rect = tuple[float, float, float, float]  # (x0, y0, x1, y1), metres


def _stream(config: SceneConfig, name: str) -> np.random.Generator:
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
    tile: int  # position in the colour strip of the container atlas (see _container_strip)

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
                 strip=_colour_strip(_stream(config, "strip")))
    _plan_ground(config, lay)
    _plan_containers(config, lay, _stream(config, "yard"))
    _plan_cranes(config, lay, _stream(config, "cranes"))
    _plan_ships(config, lay, _stream(config, "ships"))
    _plan_buildings(config, lay, _stream(config, "building"))
    _plan_traffic(config, lay, _stream(config, "traffic"))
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


#: Tiles in the container atlas's colour strip (the longest run a stack can use is 7).
STRIP_LEN = 32


def _colour_strip(rng: np.random.Generator) -> np.ndarray:
    """(STRIP_LEN,) int palette indices: the strip's colour order.

    Shuffled rounds of the whole palette (every colour about equally often), no two
    neighbours alike, so stacks that use neighbouring runs still differ.
    """
    n = len(_palettes()["container"])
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
                    int(rng.integers(len(_palettes()["hull"]))), float(rng.uniform(16, 24)))
        lay.ships.append(ship)
        load = rng.uniform(0.35, 0.95)
        for bx, row_y in _ship_stack_positions(ship):
            tiers = int(rng.integers(0, 7)) if rng.random() < load else 0
            _stack(lay, lay.strip, rng, bx, row_y, SHIP_HATCH_TOP, True, tiers)
    # tug boats off the quay
    for _ in range(int(rng.integers(1, 3))):
        lay.ships.append(Ship(float(rng.uniform(x0, x1)), 26.0, 9.0,
                              float(rng.uniform(0, 2 * np.pi)), int(rng.integers(4)), 0.0))


SHIP_DECK_Z = 7.0
SHIP_HATCH_TOP = SHIP_DECK_Z + 1.0
SHIP_BAY = 13.6  # one 40 ft bay plus the gap between hatch covers
SHIP_ROW = 2.55


def _ship_frame(ship: Ship) -> tuple[np.ndarray, np.ndarray]:
    """(rotation (3, 3), origin (3,)) of a ship's frame: x to the bow, centred on the hull."""
    if ship.house_height == 0.0:  # tug: anywhere off the quay
        y = -70.0 - 40.0 * ((ship.x * 7.31) % 1.0)
        return rot_z(ship.yaw), np.array([ship.x, y, 0.0])
    return rot_z(ship.yaw), np.array([ship.x, -4.0 - ship.beam / 2, 0.0])


def _ship_bays(ship: Ship) -> list[float]:
    """Local x of the hatch bays between the accommodation (stern) and the forecastle."""
    start, stop = -ship.length / 2 + 26.0, ship.length / 2 - 0.18 * ship.length - 10.0
    n = int((stop - start) // SHIP_BAY)
    return [start + (i + 0.5) * SHIP_BAY for i in range(n)]


def _ship_stack_positions(ship: Ship) -> list[tuple[float, float]]:
    """World (x, y) of every container stack on the ship's hatch covers."""
    rot, origin = _ship_frame(ship)
    rows = int((ship.beam - 4.0) // SHIP_ROW)
    out = []
    for bx in _ship_bays(ship):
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


TRUCK_CAB = 2.8  # cab length plus the gap to the trailer
TRAILER_DECK = 1.45  # trailer deck height: a container's floor


# ---------------------------------------------------------------------------------------------
# Assembly: textures, merged meshes per class, lights, sky, fog -> MjSpec
# ---------------------------------------------------------------------------------------------


def _atlases(rng: np.random.Generator) -> dict[str, Atlas]:
    """The tile atlases of the atlas-textured classes (one texture per merged mesh)."""
    pal = _palettes()
    out = {name: Atlas(name) for name in ("crane", "building", "ship", "vehicle", "clutter")}
    a = out["crane"]
    for name, rgb in pal["crane"].items():
        a.add(name, _paint(rng, rgb, edge=0.3))
    a.add("cabin", _cab(rng, pal["crane"]["white"]))
    a.add("house", _cladding(rng, pal["crane"]["white"]))
    a = out["building"]
    for k, rgb in enumerate(pal["cladding"]):
        a.add(f"clad{k}", _cladding(rng, rgb))
    a.add("door", _roller_door(rng))
    a.add("office0", _office_window(rng, (214, 214, 208), (70, 100, 130)))
    a.add("office1", _office_window(rng, (150, 150, 146), (50, 70, 86)))
    a.add("office2", _office_window(rng, (148, 80, 60), (60, 78, 92)))
    a.add("office3", _office_window(rng, (190, 182, 160), (64, 90, 110)))
    a.add("office4", _office_window(rng, (90, 96, 104), (80, 110, 140)))
    a.add("roof", _roof(rng, (120, 122, 124)))
    a.add("tank", _paint(rng, (220, 220, 214), edge=0.05))
    a = out["ship"]
    for k, rgb in enumerate(pal["hull"]):
        a.add(f"hull{k}", _hull(rng, rgb))
        a.add(f"hullplain{k}", _paint(rng, rgb, edge=0.1))
    a.add("deck", _paint(rng, (110, 60, 48), edge=0.05))
    a.add("super", _superstructure(rng))
    a.add("bridge", _bridge(rng))
    a.add("hatch", _hatch(rng))
    a.add("funnel", _funnel(rng, (232, 232, 226)))
    a.add("white", _paint(rng, (226, 226, 220), edge=0.1))
    a = out["vehicle"]
    for k, rgb in enumerate(pal["vehicle"]):
        a.add(f"cab{k}", _cab(rng, rgb))
        a.add(f"paint{k}", _paint(rng, rgb, edge=0.15))
    a.add("chassis", _paint(rng, (58, 58, 60), edge=0.2))
    a.add("tyre", _paint(rng, (26, 26, 28), edge=0.1))
    a.add("glass", _paint(rng, (46, 58, 70), edge=0.2))
    a = out["clutter"]
    a.add("galv", _paint(rng, (168, 170, 172), edge=0.2))
    a.add("rubber", _paint(rng, (30, 30, 32), edge=0.1))
    a.add("yellow", _paint(rng, (224, 180, 36), edge=0.2))
    a.add("wood", _wood(rng))
    a.add("lamp", _paint(rng, (250, 246, 224), edge=0.05, grime=0.0))
    a.add("wrap", _paint(rng, (210, 214, 216), edge=0.3))
    a.add("hazard", _hazard(rng))
    return out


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


#: Container strip atlas: columns (20 ft side, 40 ft side, door end, blank end / roof) of
#: STRIP_LEN rows, one container high each; u ranges of the columns in pixels.
_STRIP_COLUMNS = {"side20": (0, 256), "side40": (256, 768), "door": (768, 896),
                  "roof": (896, 1024)}


def _container_strip(rng: np.random.Generator, strip: np.ndarray) -> np.ndarray:
    """The container atlas: row i holds every face texture of a container of colour strip[i].

    Returns:
        (STRIP_LEN * TEXTURE_CELL, 1024, 3) uint8.
    """
    pal = _palettes()["container"]
    rows = []
    for colour in strip:
        rgb = pal[int(colour)]
        rows.append(np.concatenate([_container_side(rng, rgb), _container_side(rng, rgb, True),
                                    _container_door(rng, rgb), _container_roof(rng, rgb)], 1))
    return np.concatenate(rows, 0)


def _strip_tile(column: str, first: int, last: int) -> Tile:
    """The rectangle of strip rows first..last (inclusive) in ``column``."""
    u0, u1 = _STRIP_COLUMNS[column]
    inset = Atlas.INSET_PX
    height = STRIP_LEN * TEXTURE_CELL
    return Tile((u0 + inset) / 1024, (first * TEXTURE_CELL + inset) / height,
                (u1 - inset) / 1024, ((last + 1) * TEXTURE_CELL - inset) / height)


def _add_stacks(mb: MeshBuilder, containers: list[Container]) -> None:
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
        for name in ("+x", "-x", "+y", "-y"):
            covered = _covered_tiers(name, box, same, k)
            if covered >= k:
                continue
            n, rt, up = (np.asarray(a, np.float64) for a in _BOX_FACES[name])
            column = ("side40" if c.forty else "side20") if name in ("+y", "-y") else (
                "door" if name == "+x" else "roof")
            lo, hi = z0 + covered * CONTAINER_HEIGHT, z1
            fc = centre + rot @ (n * half) + np.array([0, 0, (lo + hi) / 2])
            mb.face(fc, rot @ (rt * half), np.array([0.0, 0.0, (hi - lo) / 2]),
                    _strip_tile(column, top_tile, top_tile + k - 1 - covered))
        mb.face(centre + np.array([0, 0, z1]), rot @ np.array([length / 2, 0, 0]),
                rot @ np.array([0, width / 2, 0]), _strip_tile("roof", top_tile, top_tile))


def _covered_tiers(face: str, box: np.ndarray, same: np.ndarray, tiers: int) -> int:
    """How many tiers (from the bottom) of a stack's ``face`` neighbouring stacks cover."""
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
        level = z0 + t * CONTAINER_HEIGHT - 1e-6
        spans = [(b[other], b[other + 3]) for b in near if b[5] >= level]
        if not _covered(lo, hi, spans):
            break
        covered = t
    return covered


def _add_sts(mb: MeshBuilder, crane: StsCrane, tiles: dict[str, Tile]) -> None:
    """Ship-to-shore gantry: portal on the apron rails, boom over the water, A-frame, stays."""
    xc = crane.x
    main, white, dark = tiles[crane.colour], tiles["white"], tiles["dark"]
    sea, land = STS_RAILS_Y
    top = 46.0
    for sx in (-8.0, 8.0):
        x = xc + sx
        for y in (sea, land):
            mb.span((x - 3.0, y - 0.8, 0.0), (x + 3.0, y + 0.8, 1.6), dark)  # bogie
            mb.span((x - 0.8, y - 0.8, 1.6), (x + 0.8, y + 0.8, top), main)  # leg
        mb.span((x - 0.7, sea + 0.4, 12.0), (x + 0.7, land - 0.4, 14.5), main)  # sill beam
        mb.beam((x, sea + 0.4, 14.5), (x, land - 0.4, top - 2.0), 0.8, main)  # portal brace
    for y in (sea, land):
        mb.span((xc - 8.6, y - 0.9, top - 2.0), (xc + 8.6, y + 0.9, top + 0.5), main)
    boom_lo, boom_hi = top + 0.5, top + 3.5
    hinge = 4.0
    if crane.boom_raised:  # idle crane: outreach folded up at 80 degrees
        reach = 62.0
        tip_y = hinge - reach * math.cos(math.radians(80))
        tip_z = (boom_lo + boom_hi) / 2 + reach * math.sin(math.radians(80))
        trolley_y, spreader_z = 42.0, 40.0
    else:
        tip_y, tip_z = -58.0, boom_hi
        trolley_y, spreader_z = crane.trolley_y, crane.spreader_z
    for bx in (-4.0, 4.0):
        x = xc + bx
        mb.span((x - 0.7, hinge, boom_lo), (x + 0.7, 52.0, boom_hi), white)  # backreach
        if crane.boom_raised:
            mb.beam((x, hinge + 0.5, (boom_lo + boom_hi) / 2), (x, tip_y, tip_z), 1.4, white,
                    depth=3.0)
        else:
            mb.span((x - 0.7, tip_y, boom_lo), (x + 0.7, hinge, boom_hi), white)  # outreach
        apex = (x, 30.0, 73.0)
        mb.beam((xc + 2 * bx, sea, top), apex, 1.1, main)  # A-frame front post
        mb.beam((xc + 2 * bx, land, top), apex, 1.1, main)  # A-frame rear strut
        mb.beam(apex, (x, tip_y + 1.0, tip_z), 0.35, dark)  # forestays
        if not crane.boom_raised:
            mb.beam(apex, (x, -22.0, boom_hi), 0.35, dark)
        mb.beam(apex, (x, 51.0, boom_hi), 0.4, dark)  # backstay
    mb.span((xc - 4.8, 29.2, 72.2), (xc + 4.8, 30.8, 74.0), main)  # apex tie
    ys = np.arange(-54.0 if not crane.boom_raised else 8.0, 50.0, 8.0)
    for y in ys:
        if abs(y - trolley_y) > 5.0:
            mb.span((xc - 3.4, y - 0.3, boom_lo), (xc + 3.4, y + 0.3, boom_lo + 0.6), white)
    mb.span((xc - 5.5, 38.0, boom_hi), (xc + 5.5, 51.0, boom_hi + 5.5), tiles["house"])
    mb.span((xc - 4.8, trolley_y - 3.5, boom_lo - 1.2), (xc + 4.8, trolley_y + 3.5, boom_hi - 1.0),
            white)  # trolley
    mb.span((xc + 0.6, trolley_y - 1.6, boom_lo - 4.4), (xc + 3.6, trolley_y + 1.6, boom_lo - 1.2),
            tiles["cabin"], faces=("+x", "-x", "+y", "-y", "-z"))
    mb.span((xc - 6.1, trolley_y - 1.3, spreader_z), (xc + 6.1, trolley_y + 1.3, spreader_z + 0.8),
            tiles["yellow"])
    for rx in (-3.0, 3.0):
        for ry in (-1.0, 1.0):
            mb.beam((xc + rx, trolley_y + ry, spreader_z + 0.7),
                    (xc + rx * 0.8, trolley_y + ry, boom_lo - 1.1), 0.12, dark)


def _add_rtg(mb: MeshBuilder, r: RtgCrane, tiles: dict[str, Tile]) -> None:
    """Rubber-tyred gantry over a block: two leg frames on tyres, girders, trolley."""
    main, white, dark = tiles[r.colour], tiles["white"], tiles["dark"]
    ya, yb = r.y0 + 0.6, r.y1 - 0.6
    for y in (ya, yb):
        for sx in (-3.2, 3.2):
            x = r.x + sx
            mb.span((x - 1.8, y - 0.45, 0.0), (x + 1.8, y + 0.45, 1.1), dark)
            mb.span((x - 0.45, y - 0.45, 1.1), (x + 0.45, y + 0.45, 19.0), main)
        mb.span((r.x - 3.5, y - 0.4, 2.0), (r.x + 3.5, y + 0.4, 2.8), main)
        mb.span((r.x - 3.5, y - 0.5, 18.2), (r.x + 3.5, y + 0.5, 19.6), main)
        mb.beam((r.x - 3.2, y, 3.0), (r.x + 3.2, y, 17.8), 0.35, main)
    for sx in (-3.2, 3.2):
        mb.span((r.x + sx - 0.5, ya - 0.4, 19.6), (r.x + sx + 0.5, yb + 0.4, 21.0), main)
    mb.span((r.x - 3.8, r.trolley_y - 2.0, 21.0), (r.x + 3.8, r.trolley_y + 2.0, 22.8), white)
    mb.span((r.x + 0.6, r.trolley_y - 1.2, 18.0), (r.x + 2.4, r.trolley_y + 1.2, 20.6),
            tiles["cabin"])
    mb.span((r.x - 2.2, yb - 0.5, 3.0), (r.x + 2.2, yb + 0.55, 5.6), white)  # diesel house
    mb.span((r.x - 6.1, r.trolley_y - 1.25, r.spreader_z),
            (r.x + 6.1, r.trolley_y + 1.25, r.spreader_z + 0.6), tiles["yellow"])
    for rx in (-2.5, 2.5):
        for ry in (-0.9, 0.9):
            mb.beam((r.x + rx, r.trolley_y + ry, r.spreader_z + 0.5),
                    (r.x + rx, r.trolley_y + ry, 21.1), 0.1, dark)


def _local_box(mb: MeshBuilder, rot: np.ndarray, origin: np.ndarray, lo: Sequence[float],
               hi: Sequence[float], tiles: Tile | dict[str, Tile],
               faces: Iterable[str] = SIDES) -> None:
    """An axis-aligned box of a body frame (``rot``, ``origin``) given by local corners."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    mb.box(origin + rot @ ((lo + hi) / 2), (hi - lo) / 2, tiles, rot=rot, faces=faces)


def _add_ship(mb: MeshBuilder, ship: Ship, tiles: dict[str, Tile]) -> None:
    """Hull with a raked bow, deck, hatch covers, accommodation, bridge and funnel."""
    rot, origin = _ship_frame(ship)

    def world(outline: list[tuple[float, float]]) -> np.ndarray:
        pts = np.asarray(outline, np.float64)
        return pts @ rot[:2, :2].T + origin[:2]

    lh, bh = ship.length / 2, ship.beam / 2
    hull, plain = tiles[f"hull{ship.hull}"].sized(20.0), tiles[f"hullplain{ship.hull}"]
    if ship.house_height == 0.0:  # tug
        outline = [(-lh + 1, -bh), (lh - 5, -bh), (lh, 0), (lh - 5, bh), (-lh + 1, bh),
                   (-lh, bh - 1), (-lh, -bh + 1)]
        mb.prism(world(outline), WATER_Z - 1.5, WATER_Z + 2.0, plain, tiles["deck"])
        _local_box(mb, rot, origin, (-7, -3, WATER_Z + 2.0), (2, 3, WATER_Z + 4.5),
                   tiles["super"].sized(6.0, 2.5))
        _local_box(mb, rot, origin, (-4, -2.6, WATER_Z + 4.5), (1, 2.6, WATER_Z + 6.5),
                   tiles["bridge"])
        return
    bow = 0.18 * ship.length
    outline = [(-lh + 3, -bh), (lh - bow, -bh), (lh, 0), (lh - bow, bh), (-lh + 3, bh),
               (-lh, bh - 3), (-lh, -bh + 3)]
    mb.prism(world(outline), -6.0, SHIP_DECK_Z, hull, tiles["deck"])
    fore = [(lh - bow - 10, -bh + 0.3), (lh - bow, -bh + 0.3), (lh - 0.6, 0.0),
            (lh - bow, bh - 0.3), (lh - bow - 10, bh - 0.3)]
    mb.prism(world(fore), SHIP_DECK_Z, SHIP_DECK_Z + 2.5, plain, tiles["deck"])
    for bx in _ship_bays(ship):
        _local_box(mb, rot, origin, (bx - 6.4, -bh + 1.6, SHIP_DECK_Z),
                   (bx + 6.4, bh - 1.6, SHIP_HATCH_TOP), tiles["hatch"])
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


def _add_building(mb: MeshBuilder, b: Building, tiles: dict[str, Tile]) -> None:
    x0, y0, x1, y1 = b.rect
    h = b.height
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
        n, rt, up = (np.asarray(a, np.float64) for a in _BOX_FACES[name])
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


def _add_truck(mb: MeshBuilder, t: Truck, tiles: dict[str, Tile]) -> None:
    rot, origin = rot_z(t.yaw), np.array([t.x, t.y, 0.0])
    trailer = 7.2 if t.trailer == "20" else 13.0
    half = (TRUCK_CAB + trailer) / 2
    cab, paint = tiles[f"cab{t.cab}"], tiles[f"paint{t.cab}"]
    tyre, chassis = tiles["tyre"], tiles["chassis"]
    front = half - 2.4
    _local_box(mb, rot, origin, (front, -1.25, 1.0), (half, 1.25, 3.6),
               {"*": cab, "+z": paint, "-x": paint})
    _local_box(mb, rot, origin, (front - 0.8, -1.0, 0.5), (half, 1.0, 1.0), chassis)
    deck_end = half - TRUCK_CAB
    _local_box(mb, rot, origin, (-half, -1.22, TRAILER_DECK - 0.3), (deck_end, 1.22, TRAILER_DECK),
               chassis)
    for ax in (half - 1.4, front - 0.4, -half + 1.2, -half + 2.6):
        for sy in (-1.0, 1.0):
            _local_box(mb, rot, origin, (ax - 0.5, sy - 0.24, 0.0), (ax + 0.5, sy + 0.24, 1.0),
                       tyre)


def _add_car(mb: MeshBuilder, car: tuple[float, float, float, int], tiles: dict[str, Tile]) -> None:
    x, y, yaw, colour = car
    rot, origin = rot_z(yaw), np.array([x, y, 0.0])
    _local_box(mb, rot, origin, (-2.2, -0.9, 0.25), (2.2, 0.9, 0.95), tiles[f"paint{colour}"])
    _local_box(mb, rot, origin, (-1.3, -0.8, 0.95), (0.9, 0.8, 1.45), tiles["glass"])
    _local_box(mb, rot, origin, (-2.0, -0.8, 0.0), (2.0, 0.8, 0.25), tiles["tyre"],
               faces=("+x", "-x", "+y", "-y"))  # wheels and shadow gap under the body


def _add_clutter(mb: MeshBuilder, lay: Layout, tiles: dict[str, Tile]) -> None:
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
    for px, py, layers in lay.pallets:
        mb.span((px - 0.6, py - 0.5, 0.0), (px + 0.6, py + 0.5, 0.15 * layers), tiles["wood"])
        if layers < 3:
            mb.span((px - 0.55, py - 0.45, 0.15 * layers), (px + 0.55, py + 0.45,
                                                             0.15 * layers + 1.1), tiles["wrap"])


def _ground_meshes(lay: Layout) -> dict[str, MeshBuilder]:
    """Water, apron, pavement, hinterland, quay wall and roads, with repeating texcoords.

    Texcoords are world metres over each texture's tile size, so the textures repeat
    seamlessly; large areas are split into cells so per-vertex fog and specular stay smooth.
    """
    x0, _, x1, _ = lay.terminal
    w = WORLD_HALF
    out = {name: MeshBuilder() for name in ("water", "apron", "pavement", "hinterland",
                                            "quay_wall", "road")}

    def tiled(mb: MeshBuilder, rect: Rect, z: float, tile_m: float, cell: float) -> None:
        rx0, ry0, rx1, ry1 = rect
        xs = np.linspace(rx0, rx1, max(1, math.ceil((rx1 - rx0) / cell)) + 1)
        ys = np.linspace(ry0, ry1, max(1, math.ceil((ry1 - ry0) / cell)) + 1)
        for a, b in zip(xs[:-1], xs[1:], strict=True):
            for c, d in zip(ys[:-1], ys[1:], strict=True):
                mb.quad_uv((a, c), (b, d), z, (a / tile_m, c / tile_m), (b / tile_m, d / tile_m))

    tiled(out["water"], (-w, -w, w, 0.0), WATER_Z, 40.0, 150.0)
    for rect in lay.hinterland:
        tiled(out["hinterland"], rect, 0.0, 60.0, 300.0)
    for rect in lay.pavement:
        tiled(out["pavement"], rect, 0.0, 10.0, 200.0)
    out["apron"].quad_uv((x0, 0.0), (x1, APRON_WIDTH), 0.0, (x0 / 10.0, 0.0),
                         (x1 / 10.0, 1.0))
    out["quay_wall"].polygon(
        np.array([[-w, 0, WATER_Z - 0.5], [w, 0, WATER_Z - 0.5], [w, 0, 0.0], [-w, 0, 0.0]]),
        np.array([[-w / 10, 1.0], [w / 10, 1.0], [w / 10, 0.0], [-w / 10, 0.0]]))
    # road texture: v in [0, 0.5] = the marked road across its width, [0.5, 1] = plain asphalt
    eps = 0.004
    for road in lay.roads:
        rx0, ry0, rx1, ry1 = road.rect
        mb = out["road"]
        if road.axis == "x":
            mb.quad_uv((rx0, ry0), (rx1, ry1), 0.0, (rx0 / 12.0, eps), (rx1 / 12.0, 0.5 - eps))
        elif road.axis == "y":  # travel along y: u runs along y, v across x
            pts = np.array([[rx0, ry0, 0], [rx1, ry0, 0], [rx1, ry1, 0], [rx0, ry1, 0]], float)
            uv = np.array([[ry0 / 12.0, 0.5 - eps], [ry0 / 12.0, eps], [ry1 / 12.0, eps],
                           [ry1 / 12.0, 0.5 - eps]])
            mb.polygon(pts, uv)
        else:
            mb.quad_uv((rx0, ry0), (rx1, ry1), 0.0, (rx0 / 12.0, 0.5 + 4 * eps),
                       (rx1 / 12.0, 1.0 - 4 * eps))
    return out


#: Ground textures: name -> (class, texture maker, specular, shininess)
_GROUND = {
    "water": ("water", _water_texture, 0.55, 0.6),
    "apron": ("ground", _apron_texture, 0.05, 0.1),
    "pavement": ("ground", lambda rng: _u8(_concrete(rng, 512, 512, (158, 156, 150), (256, 256))),
                 0.05, 0.1),
    "hinterland": ("ground", _hinterland_texture, 0.02, 0.1),
    "quay_wall": ("ground", _quay_wall_texture, 0.05, 0.1),
    "road": ("road", _road_texture, 0.08, 0.15),
}
#: Atlas classes: atlas name -> (class, specular, shininess)
_ATLAS_MATERIAL = {
    "crane": ("crane", 0.2, 0.3),
    "building": ("building", 0.1, 0.2),
    "ship": ("ship", 0.15, 0.3),
    "vehicle": ("vehicle", 0.3, 0.4),
    "clutter": ("clutter", 0.2, 0.3),
}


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


def _add_textured(spec: mujoco.MjSpec, assets: dict[str, bytes], name: str, image: np.ndarray,
                  specular: float, shininess: float) -> str:
    """Register ``image`` as texture + material ``name`` (file ``<name>.png`` in ``assets``)."""
    file = f"{name}.png"
    assets[file] = _png(image)
    spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, file=file)
    mat = spec.add_material(name=name, specular=specular, shininess=shininess, rgba=[1, 1, 1, 1])
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
    return name


def _add_mesh_geom(spec: mujoco.MjSpec, mb: MeshBuilder, cls: str, part: str,
                   material: str) -> None:
    """One merged, static, collision-free mesh geom named ``"<cls>/<part>"``."""
    if cls not in CLASS_INDEX:
        raise ValueError(f"unknown class {cls!r}; valid: {', '.join(CLASS_NAMES)}")
    verts, normals, uvs, faces = mb.arrays()
    mesh = spec.add_mesh(name=f"{cls}_{part}")
    mesh.uservert = verts.astype(np.float32).ravel().tolist()
    mesh.usernormal = normals.astype(np.float32).ravel().tolist()
    mesh.usertexcoord = uvs.astype(np.float32).ravel().tolist()
    mesh.userface = faces.ravel().tolist()
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # flat parts have no volume
    spec.worldbody.add_geom(name=f"{cls}/{part}", type=mujoco.mjtGeom.mjGEOM_MESH,
                            meshname=mesh.name, material=material, contype=0, conaffinity=0)


def _setup_visual(spec: mujoco.MjSpec, config: SceneConfig) -> None:
    """Near/far planes, shadow box, fog and haze, dim headlight, gradient sky."""
    xmin, xmax, ymin, ymax = flight_area(config)
    spec.stat.extent = EXTENT
    spec.stat.center = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
    vis = spec.visual
    vis.map.znear = ZNEAR / EXTENT
    vis.map.zfar = ZFAR / EXTENT
    vis.map.shadowclip = SHADOW_HALF_WIDTH / EXTENT
    vis.map.fogstart = FOG_START / EXTENT
    vis.map.fogend = FOG_END / EXTENT
    vis.map.haze = 0.35
    vis.quality.shadowsize = config.shadow_size
    vis.rgba.fog = [*FOG_RGB, 1.0]
    vis.rgba.haze = [*SKY_HORIZON, 1.0]
    vis.headlight.ambient = [0.06, 0.06, 0.06]
    vis.headlight.diffuse = [0.10, 0.10, 0.10]
    vis.headlight.specular = [0.0, 0.0, 0.0]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=list(SKY_TOP),
                     rgb2=list(SKY_HORIZON), width=256, height=256)
    centre = [(xmin + xmax) / 2, (ymin + ymax) / 2, 0.0]
    sun = spec.worldbody.add_body(name="sun", mocap=True,
                                  pos=sun_position(config, centre).tolist())
    sun.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                  dir=sun_direction(config).tolist(), castshadow=True,
                  diffuse=list(SUN_DIFFUSE), ambient=[0.0, 0.0, 0.0], specular=[0.35, 0.35, 0.33])
    # MuJoCo draws a shadow-casting light in an additive pass that the shadow blocks entirely
    # (ambient included), so the skylight that fills shadows is a second, shadowless light.
    spec.worldbody.add_light(name="sky", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             dir=list(SKY_FILL_DIR), castshadow=False, diffuse=list(SKY_DIFFUSE),
                             ambient=list(SKY_AMBIENT), specular=[0.0, 0.0, 0.0])


def build_spec(config: SceneConfig) -> mujoco.MjSpec:
    """The static harbour of ``config`` as an MjSpec (same seed -> identical spec).

    The spec holds: a mocap body "sun" with the one shadow-casting directional light, a dim
    headlight, a gradient skybox, fog and haze, and one merged mesh geom per (class, texture)
    named ``"<class>/<part>"`` (see :func:`geom_classes`). Textures are PNG bytes in
    ``spec.assets`` under the file names the textures refer to (``<name>.png``).

    Args:
        config: the layout parameters and seed.

    Returns:
        An uncompiled :class:`mujoco.MjSpec`; the caller adds drones and cameras and compiles.
    """
    lay = plan_layout(config)
    spec = mujoco.MjSpec()
    spec.modelname = "harbour"
    spec.compiler.degree = False
    _setup_visual(spec, config)
    assets: dict[str, bytes] = {}
    tex_rng = _stream(config, "textures")

    # ---- ground, water, roads: repeating textures
    for name, mb in _ground_meshes(lay).items():
        cls, make, specular, shininess = _GROUND[name]
        material = _add_textured(spec, assets, name, make(tex_rng), specular, shininess)
        _add_mesh_geom(spec, mb, cls, name, material)

    # ---- everything else: one atlas and one merged mesh per class
    atlases = _atlases(tex_rng)
    images = {name: atlas.pack() for name, atlas in atlases.items()}
    builders = {name: MeshBuilder() for name in atlases}
    tiles = {name: atlas.tiles for name, atlas in atlases.items()}
    containers = MeshBuilder()
    _add_stacks(containers, lay.containers)
    if not containers.empty:
        material = _add_textured(spec, assets, "container_atlas",
                                 _container_strip(tex_rng, lay.strip), 0.15, 0.25)
        _add_mesh_geom(spec, containers, "container", "stacks", material)
    for crane in lay.sts:
        _add_sts(builders["crane"], crane, tiles["crane"])
    for rtg in lay.rtgs:
        _add_rtg(builders["crane"], rtg, tiles["crane"])
    for ship in lay.ships:
        _add_ship(builders["ship"], ship, tiles["ship"])
    for b in lay.buildings:
        _add_building(builders["building"], b, tiles["building"])
    for t in lay.trucks:
        _add_truck(builders["vehicle"], t, tiles["vehicle"])
    for car in lay.cars:
        _add_car(builders["vehicle"], car, tiles["vehicle"])
    _add_clutter(builders["clutter"], lay, tiles["clutter"])
    for name, mb in builders.items():
        if mb.empty:
            continue
        cls, specular, shininess = _ATLAS_MATERIAL[name]
        material = _add_textured(spec, assets, f"{name}_atlas", images[name], specular, shininess)
        _add_mesh_geom(spec, mb, cls, name, material)
    spec.assets = assets
    return spec


def geom_classes(model: mujoco.MjModel) -> np.ndarray:
    """Semantic class of every geom, from its name ``"<classname>/<anything>"``.

    Args:
        model: a compiled model whose geoms are all named that way (the harbour's merged
            meshes, the drones' ``"drone/<i>..."`` parts).

    Returns:
        (model.ngeom,) uint8 index into :data:`simgen.conventions.CLASS_NAMES`.

    Raises:
        ValueError: a geom without a name, or whose prefix is not a class; the message names
            the geom and the valid classes.
    """
    out = np.zeros(model.ngeom, np.uint8)
    for i in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i)
        prefix = (name or "").split("/", 1)[0]
        if not name or "/" not in name or prefix not in CLASS_INDEX:
            shown = repr(name) if name else "(unnamed)"
            raise ValueError(f"geom {i} {shown} has no class prefix; name it '<class>/...' "
                             f"with class one of: {', '.join(CLASS_NAMES)}")
        out[i] = CLASS_INDEX[prefix]
    return out


# ---------------------------------------------------------------------------------------------
# simgen scene: write the harbour as MJCF with its textures
# ---------------------------------------------------------------------------------------------

_FLAGS = {  # flag -> (field, type, help)
    "--yard-length": ("yard_length", float, "terminal length along the quay, metres"),
    "--block-rows": ("block_rows", int, "container blocks across the yard"),
    "--block-columns": ("block_columns", int, "container blocks along the quay"),
    "--max-tier": ("max_tier", int, "highest container stack"),
    "--fill": ("fill", float, "mean fraction of yard stack positions in use"),
    "--sts-cranes": ("sts_cranes", int, "ship-to-shore cranes on the quay"),
    "--rtg-cranes": ("rtg_cranes", int, "yard gantry cranes over the blocks"),
    "--ships": ("ships", int, "moored container ships"),
    "--trucks": ("trucks", int, "trucks on the roads"),
    "--sun-elevation": ("sun_elevation_deg", float, "sun elevation, degrees"),
    "--sun-azimuth": ("sun_azimuth_deg", float, "direction to the sun, degrees from +x"),
    "--shadow-size": ("shadow_size", int, "shadow map size, pixels"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``simgen scene``."""
    defaults = SceneConfig()
    parser.add_argument("--seed", type=int, default=defaults.seed, help="layout seed")
    parser.add_argument("--out", default="harbour.xml",
                        help="MJCF file to write; textures go to <stem>_textures/ beside it")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    add_layout_arguments(parser)


def add_layout_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """The layout flags of :class:`SceneConfig` other than the seed (scene and render)."""
    defaults = SceneConfig()
    for flag, (name, typ, text) in _FLAGS.items():
        parser.add_argument(flag, dest=name, type=typ, default=getattr(defaults, name), help=text)


def layout_from_args(args: argparse.Namespace) -> dict:
    """Keyword arguments of :class:`SceneConfig` (besides the seed) from parsed layout flags."""
    return {name: getattr(args, name) for name, *_ in _FLAGS.values()}


def config_from_args(args: argparse.Namespace) -> SceneConfig:
    """The :class:`SceneConfig` of parsed ``simgen scene`` flags (raises SceneConfigError)."""
    return SceneConfig(seed=args.seed, **layout_from_args(args))


def write_mjcf(spec: mujoco.MjSpec, out: Path) -> list[Path]:
    """Write ``spec`` as ``out`` (MJCF) plus its textures under ``<stem>_textures/``.

    Returns:
        The paths written, XML first.
    """
    tex_dir = f"{out.stem}_textures"
    assets = dict(spec.assets)
    renamed: dict[str, bytes] = {}
    for tex in spec.textures:
        if tex.file:
            tex.file = f"{tex_dir}/{tex.file}"
            renamed[tex.file] = assets[tex.file.split("/", 1)[1]]
    spec.assets = renamed
    (out.parent / tex_dir).mkdir(parents=True, exist_ok=True)
    written = [out]
    out.write_text(spec.to_xml())
    for file, data in renamed.items():
        path = out.parent / file
        path.write_bytes(data)
        written.append(path)
    return written


def main(args: argparse.Namespace) -> int:
    """``simgen scene``: build the harbour and write it for MuJoCo's viewer."""
    config = config_from_args(args)
    out = Path(args.out)
    if out.suffix.lower() != ".xml":
        raise UsageError(f"--out {str(out)!r} must name an .xml file, e.g. --out harbour.xml")
    if out.exists() and not args.force:
        raise UsageError(f"--out {str(out)!r} exists; pass --force to overwrite it or choose "
                         "another --out")
    if not out.parent.is_dir():
        raise UsageError(f"--out {str(out)!r}: folder {str(out.parent)!r} does not exist; "
                         "create it first")
    spec = build_spec(config)
    spec.compile()  # validate before writing anything
    written = write_mjcf(spec, out)
    print(f"wrote {out} and {len(written) - 1} textures in {out.stem}_textures/; view with: "
          f"python -m mujoco.viewer --mjcf={out}")
    return 0
