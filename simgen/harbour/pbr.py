"""PBR data maps of the harbour's materials: tangent-space normal map and packed ORM.

:func:`material_maps` turns a material's albedo texture (the one build.py makes today) into a
normal map and an ORM map of the same size and texel layout, so atlas tiles line up.

Conventions, measured with MuJoCo 4.0.1's Filament renderer (mjrf, lavapipe) on lit test
planes (probe scenes, not kept in the repository: normal-mapped planes facing each way, their
uv swapped, rotated and mirrored):

* **Tangent frame: from the vertex normal only, not from the texcoords.** Swapping, rotating
  or mirroring a plane's uv does not change which way a normal map tilts, so neither the
  OpenGL (+Y) nor the DirectX (-Y) convention holds in general. The frame is T (red) then
  B = T x N (green), left-handed: on an up-facing (+z) face T = -y, B = -x (world); on every
  wall measured (normal -y, +x) T = +z (up) and B = z x N (the viewer's right). This module
  therefore encodes, for a height field h over the texture (row r, column c):
  ``R = +dh/dr``, ``G = +dh/dc``, B = z (with n = normalize(-grad h, 1) then (n+1)/2). That
  is exact on the ground (u along +x, v along +y, image row 0 at v = 0); on walls the red
  tilt is exact (rows run down) and the green tilt is mirrored where u runs to the viewer's
  right, which only shifts the lit flank of symmetric ribs.
* **Data maps must be linear.** A flat normal (128, 128, 255) marked ``colorspace="sRGB"`` is
  decoded to (0.22, 0.22, 1) and tilts the whole face (measured: 83 vs 3 brightness with the
  sun from opposite sides; linear: 58 vs 58). Normal and ORM textures: ``colorspace="linear"``.
* **ORM multiplies the material's scalars** (glTF): with ORM blue = 255 a material with
  ``metallic=0.5`` shades as metallic 0.5, and with ``metallic=0`` as a dielectric. Set the
  material's ``metallic = roughness = 1`` when an ORM layer is attached (:func:`attach`).
* AO (red) affects only indirect (image) light, as in Filament.

Everything is numpy and seeded only by the Generator passed in.
"""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np

from simgen.harbour.config import APRON_WIDTH, STRIP_LEN, STS_RAILS_Y, TEXTURE_CELL
from simgen.harbour.textures import (
    APRON_ROWS,
    APRON_SLAB_M,
    FOAM_STRIP_M,
    HATCH_ZONE_M,
    TILE_M,
    _noise,
    _smooth01,
    add_texture,
)

#: Base (roughness, metallic) of each material family; the maps modulate around these.
#: Concrete and asphalt are rough dielectrics (0.85-0.95); marine and industrial paint is
#: semi-gloss (0.4-0.55), slightly metallic here to stand for metal flake and thin coats;
#: rust is rough (0.9); glass is smooth (0.05); calm sea water 0.06. Container paint is a
#: weathered dielectric coat (0.62, not metallic: paint is no metal).
ROUGH_METAL = {
    "water": (0.06, 0.0), "concrete": (0.88, 0.0), "asphalt": (0.92, 0.0),
    "road_paint": (0.6, 0.0), "gravel": (0.95, 0.0), "paint": (0.48, 0.15),
    "rust": (0.9, 0.0), "glass": (0.05, 0.2), "galvanised": (0.45, 0.8),
    "rubber": (0.85, 0.0), "wood": (0.8, 0.0), "plastic": (0.5, 0.0),
    "container_paint": (0.62, 0.0),
}
#: Height-to-slope gain: the normal is normalize(-strength * grad h, 1) with h in [0, ~1]
#: over one pixel, so strength ~ 1 tilts a one-pixel step by 45 degrees.
_FLAT = np.array([128, 128, 255], np.uint8)


# ---------------------------------------------------------------------------------------------
# encoding
# ---------------------------------------------------------------------------------------------

def normal_from_height(height: np.ndarray, strength: float = 1.0) -> np.ndarray:
    """Tangent-space normal map of a tileable height field (see the module docstring).

    Args:
        height: (H, W) float, in pixels of relief times ``strength``; wraps around.
        strength: slope gain.

    Returns:
        (H, W, 3) uint8 with R = +dh/drow, G = +dh/dcol, B = z, each as (n + 1) / 2 * 255.
    """
    h = np.asarray(height, np.float32) * strength
    d_row = 0.5 * (np.roll(h, -1, 0) - np.roll(h, 1, 0))  # periodic central differences
    d_col = 0.5 * (np.roll(h, -1, 1) - np.roll(h, 1, 1))
    n = np.stack([d_row, d_col, np.ones_like(h)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.clip(np.round((n * 0.5 + 0.5) * 255.0), 0, 255).astype(np.uint8)


def decode_normal(img: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 unit vectors of an encoded normal map."""
    return img.astype(np.float32) / 255.0 * 2.0 - 1.0


def _orm(ao: np.ndarray, rough: np.ndarray, metal: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 packed occlusion, roughness, metallic from [0, 1] fields."""
    out = np.stack(np.broadcast_arrays(ao, rough, metal), -1) * 255.0 + 0.5
    return np.clip(out, 0, 255).astype(np.uint8)


def _lum(albedo: np.ndarray) -> np.ndarray:
    """(H, W) float32 luminance in [0, 1] of an sRGB uint8 image (approximately linearised)."""
    lin = (albedo.astype(np.float32) / 255.0) ** 2.2
    return lin @ np.array([0.2126, 0.7152, 0.0722], np.float32)


def _box_blur(x: np.ndarray, r: int) -> np.ndarray:
    """Periodic box blur of radius r along both axes (cumulative sums, O(HW))."""
    for axis in (0, 1):
        x = np.moveaxis(x, axis, 0)
        n = x.shape[0]
        pad = np.concatenate([x[n - r:], x, x[:r]], 0)
        c = np.concatenate([np.zeros_like(pad[:1]), np.cumsum(pad, 0, dtype=np.float32)], 0)
        x = np.moveaxis((c[2 * r + 1:] - c[:n]) / (2 * r + 1), 0, axis)
    return x.astype(np.float32)


def _detail(albedo: np.ndarray, r: int = 6) -> np.ndarray:
    """Albedo luminance relative to its neighbourhood (dark < 0 < bright), (H, W) float32."""
    lum = _lum(albedo)
    return lum / (_box_blur(lum, r) + 1e-3) - 1.0


def _rustiness(albedo: np.ndarray) -> np.ndarray:
    """(H, W) in [0, 1]: closeness of each texel's chroma to the rust colours textures.py
    paints (about (110, 61, 36))."""
    a = albedo.astype(np.float32) + 1.0
    chroma = a / a.sum(-1, keepdims=True)
    rust = np.array([110, 61, 36], np.float32) / 207.0
    d2 = ((chroma - rust) ** 2).sum(-1)
    return np.exp(-d2 / 0.0015).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# ground materials
# ---------------------------------------------------------------------------------------------

def _grooves(coord: np.ndarray, period: float, width: float) -> np.ndarray:
    """Depth in [0, 1] of joints every ``period`` pixels along ``coord`` (rounded V profile)."""
    d = np.abs(((coord + period / 2) % period) - period / 2)
    return np.clip(1.0 - d / width, 0.0, 1.0) ** 1.5


def _concrete_maps(albedo: np.ndarray, rng: np.random.Generator,
                   joints: np.ndarray | None) -> dict[str, np.ndarray]:
    h, w = albedo.shape[:2]
    detail = _detail(albedo)
    pores = _noise(rng, h, w, beta=0.6)
    height = 0.15 * pores + 0.6 * detail
    rough0, _ = ROUGH_METAL["concrete"]
    dark = _smooth01(-detail, 0.05, 0.3)  # oil, rubber: smoother; cracks: rougher but small
    bright = _smooth01(detail, 0.15, 0.5)  # painted lines: semi-gloss
    rough = rough0 - 0.25 * dark - 0.25 * bright + 0.04 * _noise(rng, h, w, beta=2.0)
    ao = np.ones((h, w), np.float32)
    if joints is not None:
        height = height - 2.0 * joints
        ao = ao - 0.5 * joints
        rough = rough + 0.05 * joints
    return {"normal": normal_from_height(height, 1.0),
            "orm": _orm(ao, np.clip(rough, 0.3, 1.0), 0.0)}


def _pavement(albedo, rng):
    # no joint grid: the yard concrete is poured in lanes (textures.pavement_texture)
    return _concrete_maps(albedo, rng, None)


def _apron(albedo, rng):
    h, w = albedo.shape[:2]
    ha = APRON_ROWS  # the apron strip's rows; below them the hatched zone's tile
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ry = APRON_SLAB_M[0] * ha / APRON_WIDTH
    rx = int(APRON_SLAB_M[1] * w / TILE_M["apron"])
    joints = np.maximum(_grooves(yy + 1, int(ry), 2.0), _grooves(xx + 1, rx, 2.0))
    joints[ha:] = 0.0  # the painted zone has no slab joints
    maps = _concrete_maps(albedo, rng, joints)
    # rail heads (polished steel, as textures.apron_texture paints them): smooth and metallic
    y_m = (np.arange(h, dtype=np.float32) + 0.5) * APRON_WIDTH / ha
    rail = np.zeros(h, bool)
    for ry in STS_RAILS_Y:
        rail[:ha] |= np.abs(y_m[:ha] - ry) < 0.07
    zone_y = (np.arange(h - ha, dtype=np.float32) + 0.5) * HATCH_ZONE_M[1] / max(1, h - ha)
    rail[ha:] = np.abs(zone_y - HATCH_ZONE_M[1] / 2) < 0.07  # the rail through the zone
    orm = maps["orm"]
    orm[rail, :, 1], orm[rail, :, 2] = 90, 230
    return maps


def _road(albedo, rng):
    h, w = albedo.shape[:2]
    detail = _detail(albedo, 4)
    height = 0.35 * _noise(rng, h, w, beta=0.4) + 0.4 * detail  # aggregate, tracks, paint
    paint = _smooth01(_lum(albedo), 0.25, 0.55)  # white/yellow markings on dark asphalt
    tracks = _smooth01(-detail, 0.04, 0.2)  # rubbed-in tracks are polished
    rough0, _ = ROUGH_METAL["asphalt"]
    rough = rough0 - 0.12 * tracks + (ROUGH_METAL["road_paint"][0] - rough0) * paint
    height = height + 0.8 * paint  # thermoplastic markings stand ~1 mm proud
    return {"normal": normal_from_height(height, 0.8),
            "orm": _orm(1.0, np.clip(rough + 0.03 * _noise(rng, h, w, 2.0), 0.3, 1.0), 0.0)}


def _hinterland(albedo, rng):
    h, w = albedo.shape[:2]
    height = 0.5 * _noise(rng, h, w, beta=0.8) + 0.6 * _detail(albedo)
    rough = ROUGH_METAL["gravel"][0] - 0.05 * _smooth01(_noise(rng, h, w, 2.5), 0.5, 2)
    return {"normal": normal_from_height(height, 1.0), "orm": _orm(1.0, rough, 0.0)}


def _quay_wall(albedo, rng):
    h, w = albedo.shape[:2]
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    joints = _grooves(xx + 1, 64 * w / 1024.0, 2.0)
    maps = _concrete_maps(albedo, rng, joints)
    algae = np.linspace(0, 1, h, dtype=np.float32)[:, None] > 0.8  # wet, slimy waterline
    maps["orm"][algae.repeat(w, 1), 1] = 110
    return maps


#: Harbour water under a light wind (about 3 m/s, sheltered): Cox and Munk (1954) give a total
#: slope variance of 0.003 + 0.00512 U, about 0.018 (0.095 per axis). The normal map carries
#: the waves it resolves (WAVE_BAND_M: four texels of the water map up to a short chop),
#: WAVE_SLOPE per axis; the ripples under a texel go into the roughness as GGX
#: alpha = sqrt(2) * RIPPLE_SLOPE (Filament's roughness is sqrt(alpha)), so the sun's glint
#: spreads into a glitter zone as on real water. Slicks (calm streaks) carry less of both.
WAVE_SLOPE, RIPPLE_SLOPE = 0.06, 0.05
WAVE_BAND_M = (0.62, 14.0)
#: Per axis slope of the ripples inside a slick, as a fraction of RIPPLE_SLOPE.
SLICK_CALM = 0.35


def _wave_slopes(rng: np.random.Generator, shape: tuple[int, int], texel_m: tuple[float, float],
                 band_m: tuple[float, float] = WAVE_BAND_M, wind: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Tileable slopes of a wind sea: spectral synthesis with an equilibrium-range spectrum
    (elevation power ~ k^-4, so every octave of the band adds the same slope variance) and a
    cos^2 spread about the wind.

    Args:
        rng: phases.
        shape: (rows, columns) pixels.
        texel_m: metres per pixel along rows and along columns (may differ: foam strips).
        band_m: shortest and longest wavelength, metres (soft edges, an octave wide).
        wind: wind direction, radians from the column axis.

    Returns:
        (dh/drow, dh/dcol), each (rows, columns) float32 in metres per metre, zero mean,
        together of per-axis std 1 (scale them to the slope wanted).
    """
    h, w = shape
    fr = np.fft.fftfreq(h, d=texel_m[0])[:, None]  # cycles per metre along rows
    fc = np.fft.rfftfreq(w, d=texel_m[1])[None, :]
    f = np.hypot(fr, fc)
    f[0, 0] = 1.0
    lo, hi = 1.0 / band_m[1], 1.0 / band_m[0]
    window = _smooth01(np.log2(f / lo), -1.0, 0.0) * (1.0 - _smooth01(np.log2(f / hi), -1.0, 0.0))
    spread = 0.35 + np.cos(np.arctan2(fr, fc) - wind) ** 2
    amp = window * np.sqrt(spread) * f ** -2.0
    amp[0, 0] = 0.0
    spec = (rng.standard_normal(f.shape) + 1j * rng.standard_normal(f.shape)) * amp
    s_row = np.fft.irfft2(2j * np.pi * fr * spec, s=shape).astype(np.float32)
    s_col = np.fft.irfft2(2j * np.pi * fc * spec, s=shape).astype(np.float32)
    norm = np.sqrt(0.5 * (s_row.var() + s_col.var())) + 1e-12
    return s_row / norm, s_col / norm


def _encode_slopes(s_row: np.ndarray, s_col: np.ndarray) -> np.ndarray:
    """Normal map (module convention, as :func:`normal_from_height`) of metric slopes."""
    n = np.stack([s_row, s_col, np.ones_like(s_row)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.clip(np.round((n * 0.5 + 0.5) * 255.0), 0, 255).astype(np.uint8)


def _sea_state(rng: np.random.Generator, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(gust, slick) fields of a water tile, (h, w) float32: gust ~ 1 (0.6..1.5, the wave
    energy under passing gusts), slick in [0, 1] (calm streaks along the wind)."""
    gust = np.exp(0.25 * _noise(rng, h, w, beta=3.2)).astype(np.float32)
    slick = _smooth01(_noise(rng, h, w, beta=2.8, stretch=(1.0, 0.3)), 0.9, 1.9)
    return gust / gust.mean(), slick.astype(np.float32)


def water_normal(rng: np.random.Generator, size: int, tile_m: float) -> np.ndarray:
    """Tileable wind-sea normal map: an equilibrium-range wave field of WAVE_SLOPE per axis
    over WAVE_BAND_M, stronger under gusts and calm in slicks.

    Args:
        rng: phases.
        size: pixels per side.
        tile_m: metres the map covers.

    Returns:
        (size, size, 3) uint8 normal map (module convention).
    """
    maps = _water_maps(rng, size, tile_m)
    return maps["normal"]


def _water_maps(rng: np.random.Generator, size: int, tile_m: float) -> dict[str, np.ndarray]:
    texel = tile_m / size
    band = (max(WAVE_BAND_M[0], 4.0 * texel), WAVE_BAND_M[1])
    s_row, s_col = _wave_slopes(rng, (size, size), (texel, texel), band, wind=0.4)
    gust, slick = _sea_state(rng, size, size)
    calm = gust * (1.0 - (1.0 - SLICK_CALM) * slick)
    normal = _encode_slopes(WAVE_SLOPE * calm * s_row, WAVE_SLOPE * calm * s_col)
    rough = np.sqrt(np.sqrt(2.0) * RIPPLE_SLOPE * calm)  # Filament roughness = sqrt(alpha)
    return {"normal": normal, "orm": _orm(1.0, rough, 0.0)}


#: Open water's roughness (no gust, no slick): what the foam strips blend into.
WATER_ROUGHNESS = float(np.sqrt(np.sqrt(2.0) * RIPPLE_SLOPE))


def _water(albedo, rng):
    h, w = albedo.shape[:2]
    if h == w:
        return _water_maps(rng, h, TILE_M["water"])
    return {"normal": normal_from_height(np.zeros((h, w)), 1.0),
            "orm": _orm(1.0, WATER_ROUGHNESS, 0.0)}


def _foam(albedo, rng):
    """Foam (textures.foam_texture: its strips of FOAM_STRIP_M, rows across and columns along
    each): rough, bumpy foam where the albedo is white; around it the open water's waves (at
    each strip's own scale) and roughness, so a strip's outer edge reads as the water beside
    it."""
    h, w = albedo.shape[:2]
    foam = _smooth01(_lum(albedo), 0.06, 0.45)  # white foam on dark water (linear luminance)
    rows = h // len(FOAM_STRIP_M)
    s_row, s_col = [], []
    for across_m, along_m in FOAM_STRIP_M.values():
        texel = (across_m / rows, along_m / w)
        band = (max(WAVE_BAND_M[0], 4.0 * max(texel)), WAVE_BAND_M[1])
        a, b = _wave_slopes(rng, (rows, w), texel, band)
        s_row.append(a)
        s_col.append(b)
    bumps = normal_from_height(2.0 * foam + 0.4 * _noise(rng, h, w, beta=1.5), 1.0)
    waves = _encode_slopes(WAVE_SLOPE * np.concatenate(s_row), WAVE_SLOPE * np.concatenate(s_col))
    t = foam[..., None]
    normal = np.clip(np.round((1 - t) * waves + t * bumps), 0, 255).astype(np.uint8)
    rough = WATER_ROUGHNESS + (0.85 - WATER_ROUGHNESS) * foam
    return {"normal": normal, "orm": _orm(1.0, rough, 0.0)}


# ---------------------------------------------------------------------------------------------
# atlases: tile kinds
# ---------------------------------------------------------------------------------------------

def _ribs(coord: np.ndarray, n_per: float, sharp: float = 0.5) -> np.ndarray:
    """Trapezoid corrugation in [-1, 1] along ``coord`` (pixels), ``n_per`` pixels per rib."""
    s = np.sin(2 * np.pi * coord / n_per)
    return np.sign(s) * np.abs(s) ** sharp


class _Fields:
    """Per-texel fields of one tile, cut from whole-atlas fields computed once (speed)."""

    def __init__(self, albedo: np.ndarray, rust: np.ndarray, detail: np.ndarray,
                 dents: np.ndarray, grain: np.ndarray, mottle: np.ndarray) -> None:
        self.albedo, self.rust, self.detail = albedo, rust, detail
        self.dents, self.grain, self.mottle = dents, grain, mottle


def _painted(f: _Fields, height: np.ndarray, rough_metal=ROUGH_METAL["paint"],
             dents: float = 0.0, strength: float = 1.0):
    """Normal + ORM fields of a painted steel tile: rust rougher and not metallic, grime and
    chipped edges rougher, crevices occluded."""
    rust, detail = f.rust, f.detail
    height = height + dents * f.dents
    height = height + 0.15 * detail + 0.4 * rust * f.grain  # rust scale
    rough0, metal0 = rough_metal
    rough = rough0 + (ROUGH_METAL["rust"][0] - rough0) * rust + 0.06 * f.mottle
    rough += 0.15 * _smooth01(-detail, 0.1, 0.4)  # grime
    metal = metal0 * (1.0 - rust)
    ao = 1.0 - 0.35 * _smooth01(-height / (np.abs(height).max() + 1e-6), 0.3, 1.0)
    return normal_from_height(height, strength), np.clip(rough, 0.05, 1.0), metal, ao


def _tile_maps(kind: str, f: _Fields):
    """(normal (h, w, 3) uint8, roughness, metallic, ao (h, w) float) of one atlas tile."""
    tile = f.albedo
    h, w = tile.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    zero = np.zeros((h, w), np.float32)
    rm = ROUGH_METAL
    if kind in ("side20", "side40"):
        ribs = _ribs(xx, w / (30 if kind == "side20" else 60))
        rails = ((yy < 7) | (yy > h - 9)) * 1.5
        posts = ((xx < 6) | (xx > w - 7)) * 2.0
        return _painted(f, 1.2 * ribs + rails + posts, rm["container_paint"], dents=0.3)
    if kind == "door":
        ribs = np.sin(2 * np.pi * yy * 5 / h)
        bars = np.zeros_like(zero)
        for bx in (18, 44, 84, 110):
            bars = np.maximum(bars, np.clip(1.6 - np.abs(xx - bx), 0, 1))
        frame = ((xx < 7) | (xx > w - 8) | (yy < 8) | (yy > h - 9)) * 1.5
        n, r, m, ao = _painted(f, 0.8 * ribs + 2.0 * bars + frame, rm["container_paint"])
        bar_px = bars > 0.5
        r[bar_px], m[bar_px] = 0.45, 0.6  # galvanised locking bars
        return n, r, m, ao
    if kind == "roof":
        return _painted(f, 0.6 * _ribs(xx, w / 12), rm["container_paint"], dents=1.2)
    if kind == "cladding":
        return _painted(f, 1.2 * _ribs(xx, w / 16, 0.3), rm["paint"])
    if kind == "roller":
        return _painted(f, np.sin(2 * np.pi * yy * 24 / h), (0.45, 0.5))
    if kind == "hatch":
        return _painted(f, 1.2 * _ribs(xx, w / 6, 0.3), dents=0.5)
    if kind == "hull":
        seams = np.maximum(np.clip(1.5 - np.abs((xx % 64) - 0.75), 0, 1),
                           np.clip(1.5 - np.abs(yy - 40), 0, 1))
        return _painted(f, -0.8 * seams, (0.45, 0.1), dents=0.8)
    if kind == "wood":
        gaps = ((yy % 32) < 6).astype(np.float32)
        n, r, m, ao = _painted(f, -1.5 * gaps + 0.3 * f.grain,
                               rm["wood"])
        return n, r, m, ao - 0.4 * gaps
    if kind in ("office", "cab", "super", "bridge", "glass"):
        if kind == "office":
            win = (yy > 16) & (yy < 82) & (xx > 8) & (xx < w - 8)
        elif kind == "cab":
            win = (yy > 14) & (yy < 54) & (xx > 14) & (xx < w - 14)
        elif kind == "super":
            win = (yy > 34) & (yy < 74) & ((xx % 32) > 6) & ((xx % 32) < 26)
        elif kind == "bridge":
            win = (yy > 30) & (yy < 96) & ((xx % 16) > 1)
        else:
            win = np.ones((h, w), bool)
        base = rm["plastic"] if kind == "office" else rm["paint"]
        n, r, m, ao = _painted(f, -1.0 * win, base)
        mullion = win & (_lum(tile) < 0.06) if kind == "office" else np.zeros_like(win)
        glass = win & ~mullion
        n[glass] = _FLAT
        r[glass], m[glass] = rm["glass"]
        return n, r, m, ao
    if kind == "galvanised":
        return _painted(f, zero, rm["galvanised"], dents=0.3)
    if kind == "rubber":
        return _painted(f, 0.4 * f.grain, rm["rubber"])
    if kind == "lamp":
        return _painted(f, zero, (0.3, 0.0))
    if kind == "concrete_roof":
        return _painted(f, 0.4 * f.grain, (0.85, 0.0))
    return _painted(f, zero, rm["paint"], dents=0.4)  # painted steel, plastic wrap


def _kind(atlas: str, key: str) -> str:
    """Tile kind of atlas tile ``key`` (keys as materials.class_atlases adds them)."""
    stem = key.rstrip("0123456789")
    table = {"house": "cladding", "clad": "cladding", "cabin": "cab", "door": "roller",
             "office": "office", "roof": "concrete_roof", "hull": "hull", "super": "super",
             "bridge": "bridge", "hatch": "hatch", "cab": "cab", "glass": "glass",
             "tyre": "rubber", "rubber": "rubber", "galv": "galvanised", "wood": "wood",
             "lamp": "lamp", "chassis": "paint", "deck": "paint"}
    if atlas == "crane" and stem == "door":
        return "paint"
    return table.get(stem, "paint")


@cache
def _atlas_layout(atlas: str) -> tuple[tuple[str, int, int, int, int], ...]:
    """(key, row0, row1, col0, col1) in pixels of every tile of a class atlas.

    The layout depends only on the tile list, not on the pixels; a fixed-seed generator draws
    the throw-away images (it never touches the caller's randomness).
    """
    from simgen.harbour.config import ATLAS_WIDTH
    from simgen.harbour.materials import Atlas, class_atlases

    a = class_atlases(np.random.Generator(np.random.PCG64(0)))[atlas]
    img = a.pack()
    height, inset = img.shape[0], Atlas.INSET_PX
    out = []
    for key, t in a.tiles.items():
        out.append((key, round(t.v0 * height - inset), round(t.v1 * height + inset),
                    round(t.u0 * ATLAS_WIDTH - inset), round(t.u1 * ATLAS_WIDTH + inset)))
    return tuple(out)


def _atlas_maps(atlas: str, albedo: np.ndarray, rng: np.random.Generator):
    h, w = albedo.shape[:2]
    normal = np.broadcast_to(_FLAT, (h, w, 3)).copy()
    rough = np.ones((h, w), np.float32)
    metal = np.zeros((h, w), np.float32)
    ao = np.ones((h, w), np.float32)
    if atlas == "container":
        spans = [(f"{col}", r * TEXTURE_CELL, (r + 1) * TEXTURE_CELL, c0, c1)
                 for r in range(h // TEXTURE_CELL)
                 for col, (c0, c1) in _strip_columns().items()]
        kinds = {col: col for col in _strip_columns()}
    else:
        spans = list(_atlas_layout(atlas))
        kinds = {key: _kind(atlas, key) for key, *_ in spans}
    rust, detail = _rustiness(albedo), _detail(albedo, 4)
    dents, grain = _tall_noise(rng, h, w, 3.0), _tall_noise(rng, h, w, 1.0)
    mottle = _tall_noise(rng, h, w, 1.5)
    for key, r0, r1, c0, c1 in spans:
        if r1 > h or c1 > w:
            raise ValueError(f"{atlas} atlas tile {key!r} at rows {r0}:{r1}, cols {c0}:{c1} "
                             f"lies outside the {h}x{w} albedo; pass the albedo build.py makes")
        sl = np.s_[r0:r1, c0:c1]
        f = _Fields(albedo[sl], rust[sl], detail[sl], dents[sl], grain[sl], mottle[sl])
        n, r, m, o = _tile_maps(kinds[key], f)
        normal[r0:r1, c0:c1], rough[r0:r1, c0:c1] = n, r
        metal[r0:r1, c0:c1], ao[r0:r1, c0:c1] = m, o
    return {"normal": normal, "orm": _orm(np.clip(ao, 0, 1), rough, np.clip(metal, 0, 1))}


def _tall_noise(rng: np.random.Generator, h: int, w: int, beta: float) -> np.ndarray:
    """Noise for a tall atlas: at most w rows drawn, repeated down the atlas (rows of
    containers w / TEXTURE_CELL apart share grain, which nothing shows)."""
    rows = min(h, w)
    n = _noise(rng, rows, w, beta=beta)
    return np.tile(n, (-(-h // rows), 1))[:h]


def _strip_columns() -> dict[str, tuple[int, int]]:
    from simgen.harbour.materials import _STRIP_COLUMNS
    return dict(_STRIP_COLUMNS)


_GROUND = {"water": _water, "apron": _apron, "pavement": _pavement, "hinterland": _hinterland,
           "quay_wall": _quay_wall, "road": _road, "water_foam": _foam}
_ATLASES = {"container_atlas": "container", "crane_atlas": "crane",
            "building_atlas": "building", "ship_atlas": "ship", "vehicle_atlas": "vehicle",
            "clutter_atlas": "clutter"}
MATERIALS = tuple(_GROUND) + tuple(_ATLASES)
#: The water's materials: their maps draw from a stream of their own (look.apply_materials).
WATER_MATERIALS = ("water", "water_foam")


def material_maps(name: str, albedo: np.ndarray, rng: np.random.Generator
                  ) -> dict[str, np.ndarray]:
    """Normal and ORM maps of harbour material ``name``, texel-aligned with its albedo.

    Args:
        name: one of :data:`MATERIALS` (the 13 materials build.py makes).
        albedo: (H, W, 3) uint8, the material's colour texture as build.py makes it (for the
            atlases: the packed atlas, whose tile layout the maps follow).
        rng: source of all randomness (grain, dents, wave phases).

    Returns:
        {"normal": (H, W, 3) uint8 tangent-space normal map (module convention: R = +dh/drow,
        G = +dh/dcol, B = z), "orm": (H, W, 3) uint8 (R = ambient occlusion, G = roughness,
        B = metallic, each 0..1 as 0..255)}. Both must be loaded ``colorspace="linear"``.

    Raises:
        ValueError: unknown ``name`` or an albedo of the wrong shape.
    """
    albedo = np.asarray(albedo)
    if albedo.ndim != 3 or albedo.shape[2] != 3 or albedo.dtype != np.uint8:
        raise ValueError(f"albedo must be (H, W, 3) uint8, got {albedo.shape} {albedo.dtype}")
    if name in _GROUND:
        return _GROUND[name](albedo, rng)
    if name in _ATLASES:
        if name == "container_atlas" and albedo.shape[:2] != (STRIP_LEN * TEXTURE_CELL, 1024):
            raise ValueError(f"container_atlas albedo must be ({STRIP_LEN * TEXTURE_CELL}, 1024"
                             f", 3), got {albedo.shape}")
        return _atlas_maps(_ATLASES[name], albedo, rng)
    raise ValueError(f"unknown material {name!r}; valid: {', '.join(MATERIALS)}")


def attach(spec: mujoco.MjSpec, name: str, maps: dict[str, np.ndarray]) -> None:
    """Add ``maps`` as linear textures ``<name>_normal`` / ``<name>_orm`` and bind them to
    material ``name`` as NORMAL and ORM layers.

    The material's scalar ``metallic`` and ``roughness`` become 1: Filament multiplies them
    with the ORM channels. Call after build_spec and after any look that sets those scalars.
    """
    mat = spec.material(name)
    if mat is None:
        raise ValueError(f"spec has no material {name!r}")
    for role, key in ((mujoco.mjtTextureRole.mjTEXROLE_NORMAL, "normal"),
                      (mujoco.mjtTextureRole.mjTEXROLE_ORM, "orm")):
        tex = f"{name}_{key}"
        add_texture(spec, tex, maps[key], colorspace=mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR)
        mat.textures[role] = tex
    mat.metallic, mat.roughness = 1.0, 1.0
