"""Which texture and material each class gets: texture atlases and material parameters.

The atlas-textured classes (cranes, buildings, ships, vehicles, clutter) each get one atlas
of tiles; containers get a strip atlas (one row per colour of the layout's colour strip);
ground, water and roads get repeating textures. Parameters are MuJoCo material specular and
shininess.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources

import numpy as np

from simgen.harbour.config import ATLAS_WIDTH, STRIP_COLOURS, STRIP_LEN, TEXTURE_CELL, palettes
from simgen.harbour.machinery import add_crane_tiles
from simgen.harbour.mesh import Tile
from simgen.harbour.textures import (
    apron_texture,
    bridge,
    cab,
    cladding,
    container_door,
    container_roof,
    container_side,
    funnel,
    hatch,
    hazard,
    high_cube_marks,
    hinterland_texture,
    hull,
    logo_layout,
    office_window,
    paint,
    pavement_texture,
    quay_wall_texture,
    road_texture,
    roller_door,
    roof,
    steel_paint,
    superstructure,
    water_texture,
    wood,
)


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


def class_atlases(rng: np.random.Generator) -> dict[str, Atlas]:
    """The tile atlases of the atlas-textured classes (one texture per merged mesh)."""
    pal = palettes()
    out = {name: Atlas(name) for name in ("crane", "building", "ship", "vehicle", "clutter")}
    a = out["crane"]
    for name, rgb in pal["crane"].items():
        a.add(name, steel_paint(rng, rgb))
    a.add("cabin", cab(rng, pal["crane"]["white"]))
    a.add("house", cladding(rng, pal["crane"]["white"]))
    add_crane_tiles(a, rng.spawn(1)[0])  # wear, tyres, stairs: a stream of their own
    a = out["building"]
    for k, rgb in enumerate(pal["cladding"]):
        a.add(f"clad{k}", cladding(rng, rgb))
    a.add("door", roller_door(rng))
    a.add("office0", office_window(rng, (214, 214, 208), (70, 100, 130)))
    a.add("office1", office_window(rng, (150, 150, 146), (50, 70, 86)))
    a.add("office2", office_window(rng, (148, 80, 60), (60, 78, 92)))
    a.add("office3", office_window(rng, (190, 182, 160), (64, 90, 110)))
    a.add("office4", office_window(rng, (90, 96, 104), (80, 110, 140)))
    a.add("roof", roof(rng, (120, 122, 124)))
    a.add("tank", paint(rng, (220, 220, 214), edge=0.05))
    a = out["ship"]
    for k, rgb in enumerate(pal["hull"]):
        a.add(f"hull{k}", hull(rng, rgb))
        a.add(f"hullplain{k}", paint(rng, rgb, edge=0.1))
    a.add("deck", paint(rng, (110, 60, 48), edge=0.05))
    a.add("super", superstructure(rng))
    a.add("bridge", bridge(rng))
    a.add("hatch", hatch(rng))
    a.add("funnel", funnel(rng, (232, 232, 226)))
    a.add("white", paint(rng, (226, 226, 220), edge=0.1))
    a.add("lashing", steel_paint(rng, (150, 152, 150)))
    a = out["vehicle"]
    for k, rgb in enumerate(pal["vehicle"]):
        a.add(f"cab{k}", cab(rng, rgb))
        a.add(f"paint{k}", paint(rng, rgb, edge=0.15))
    a.add("chassis", paint(rng, (58, 58, 60), edge=0.2))
    a.add("tyre", paint(rng, (26, 26, 28), edge=0.1))
    a.add("glass", paint(rng, (46, 58, 70), edge=0.2))
    a = out["clutter"]
    a.add("galv", paint(rng, (168, 170, 172), edge=0.2))
    a.add("rubber", paint(rng, (30, 30, 32), edge=0.1))
    a.add("yellow", paint(rng, (224, 180, 36), edge=0.2))
    a.add("wood", wood(rng))
    a.add("lamp", paint(rng, (250, 246, 224), edge=0.05, grime=0.0))
    a.add("wrap", paint(rng, (210, 214, 216), edge=0.3))
    a.add("hazard", hazard(rng))
    return out


#: Container strip atlas: columns (20 ft side, 40 ft side, door end, blank end / roof) of
#: STRIP_LEN rows, one container high each; u ranges of the columns in pixels.
_STRIP_COLUMNS = {"side20": (0, 256), "side40": (256, 768), "door": (768, 896),
                  "roof": (896, 1024)}


def container_strip(rng: np.random.Generator, strip: np.ndarray) -> np.ndarray:
    """The container atlas: row i holds every face texture of a container of colour strip[i].

    Rows STRIP_COLOURS and on repeat the first STRIP_COLOURS with high-cube hatching (the
    layout's high cubes use them). Every box of one paint (one line) carries that line's
    marking layout.

    Returns:
        (STRIP_LEN * TEXTURE_CELL, 1024, 3) uint8.
    """
    pal = palettes()["container"]
    layouts = [logo_layout(rng) for _ in pal]
    rows = []
    for colour in strip[:STRIP_COLOURS]:
        rgb, layout = pal[int(colour)], layouts[int(colour)]
        rows.append(np.concatenate([container_side(rng, rgb, False, layout),
                                    container_side(rng, rgb, True, layout),
                                    container_door(rng, rgb), container_roof(rng, rgb)], 1))
    for row in rows[:STRIP_COLOURS]:
        c = _STRIP_COLUMNS
        marked = row.copy()
        for col, side in (("side20", True), ("side40", True), ("door", False)):
            u0, u1 = c[col]
            marked[:, u0:u1] = high_cube_marks(row[:, u0:u1], side)
        rows.append(marked)
    return np.concatenate(rows, 0)


def strip_tile(column: str, first: int, last: int) -> Tile:
    """The rectangle of strip rows first..last (inclusive) in ``column``."""
    u0, u1 = _STRIP_COLUMNS[column]
    inset = Atlas.INSET_PX
    height = STRIP_LEN * TEXTURE_CELL
    return Tile((u0 + inset) / 1024, (first * TEXTURE_CELL + inset) / height,
                (u1 - inset) / 1024, ((last + 1) * TEXTURE_CELL - inset) / height)


@dataclass(frozen=True)
class MaterialParams:
    """One material's parameters (``simgen/scenes/materials.json``).

    Attributes:
        cls: the semantic class of the mesh that wears it.
        specular, shininess: MuJoCo's Phong parameters (the classic renderer).
        metallic, roughness: physically based parameters (the Filament renderer).
    """

    cls: str
    specular: float
    shininess: float
    metallic: float
    roughness: float


def _material_table(group: str) -> dict[str, MaterialParams]:
    table = json.loads(resources.files("simgen.scenes").joinpath("materials.json").read_text())
    return {name: MaterialParams(m["class"], m["classic"]["specular"], m["classic"]["shininess"],
                                 m["pbr"]["metallic"], m["pbr"]["roughness"])
            for name, m in table[group].items()}


#: Ground materials (repeating textures): name -> parameters, from simgen/scenes/materials.json.
GROUND_MATERIALS: dict[str, MaterialParams] = _material_table("ground")
#: Atlas materials (one per class): atlas name -> parameters (the container atlas included).
ATLAS_MATERIALS: dict[str, MaterialParams] = _material_table("atlas")
#: Ground textures: material name -> texture maker (rng -> (H, W, 3) uint8).
GROUND_TEXTURES = {
    "water": water_texture,
    "apron": apron_texture,
    "pavement": pavement_texture,
    "hinterland": hinterland_texture,
    "quay_wall": quay_wall_texture,
    "road": road_texture,
}
