"""Procedural textures of the harbour: numpy -> (H, W, 3) uint8 RGB images -> PNG bytes.

Every texture is drawn from a seeded :class:`numpy.random.Generator` passed in, so the same
seed gives the same pixels. Noise is tileable (spectral synthesis), so textures repeat
without seams.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from PIL import Image

from simgen.harbour.config import (
    APRON_WIDTH,
    BLOCK_DEPTH,
    LEG_LANE,
    ROAD_WIDTH,
    ROW_PITCH,
    ROWS_PER_BLOCK,
    SLOT_PITCH,
    STS_RAILS_Y,
    TEXTURE_CELL,
    TRUCK_LANE,
    WATER_Z,
)
from simgen.harbour.parts import CAR_BAY_M, PARKING_ROWS_M

#: Metres one copy of each ground texture covers (along u; the apron and road also across v).
#: Large enough that no repeat is visible from the drones (35-45 m up, ~0.1-1 m per pixel):
#: 1024 px over 40-60 m is 4-6 cm per texel, and each tile carries low-frequency stains and
#: wear, so neighbouring copies do not read as a grid. geometry.ground_meshes uses these.
TILE_M = {"water": 160.0, "apron": 60.0, "hinterland": 150.0, "quay_wall": 40.0,
          "road": 48.0}
#: Metres along one copy of the foam texture (geometry.foam_mesh), and across its strip of
#: wash along the quay wall and the hulls; rows of each of its two strips (wash, wake).
FOAM_TILE_M, FOAM_ACROSS_M, FOAM_ROWS = 40.0, 2.0, 128
#: A moving boat's wake (geometry.foam_mesh): the trail of churned water astern, WAKE_LENGTH_M
#: long (the texture's whole width), WAKE_STERN_M wide at the stern widening to WAKE_WIDTH_M,
#: and the two arms of its Kelvin wave pattern from the bow, WAKE_ARM_M (long, wide).
WAKE_LENGTH_M, WAKE_STERN_M, WAKE_WIDTH_M = 90.0, 10.0, 16.0
WAKE_ARM_M = (50.0, 5.0)
#: The foam texture's strips, FOAM_ROWS rows each, top to bottom, and the metres (across,
#: along) one copy of each covers (pbr._foam draws their waves at that scale).
FOAM_STRIP_M = {"wash": (FOAM_ACROSS_M, FOAM_TILE_M),
                "trail": ((WAKE_STERN_M + WAKE_WIDTH_M) / 2, WAKE_LENGTH_M),
                "arm": (WAKE_ARM_M[1], WAKE_ARM_M[0])}
#: Rows of open water a wake strip's texcoords stay inside its rows by: filtering at drone
#: range (mip level 3) blends 8 rows, and never reaches the next strip's foam.
FOAM_MARGIN_ROWS = 8


def foam_v(strip: str) -> tuple[float, float]:
    """(v0, v1) texcoords of the foam texture's ``strip`` (:data:`FOAM_STRIP_M`): the wash from
    its row 0 (the wall or hull), a wake strip FOAM_MARGIN_ROWS inside its rows."""
    k, n = list(FOAM_STRIP_M).index(strip), len(FOAM_STRIP_M) * FOAM_ROWS
    margin = 0.5 if strip == "wash" else FOAM_MARGIN_ROWS
    v0 = (k * FOAM_ROWS + (0.0 if strip == "wash" else margin)) / n
    return v0, ((k + 1) * FOAM_ROWS - margin) / n


#: Metres along x one copy of the pavement texture covers: eight yard slots, so its slot
#: markings repeat at SLOT_PITCH; across, its upper half spans one block (BLOCK_DEPTH).
YARD_TILE_M = 8 * SLOT_PITCH
#: Where the lines of a block lie, metres across it from its sea-side edge: the RTG tyre
#: lines (wheel centres 0.6 m inside the block) and the truck lane.
RTG_TRACKS_M = (0.6, BLOCK_DEPTH - 0.6)
TRUCK_LANE_M = (LEG_LANE, LEG_LANE + TRUCK_LANE)
#: First row's edge: the layout's rows start 0.25 m past the truck lane.
ROWS_START_M = LEG_LANE + TRUCK_LANE + 0.25
#: Apron slabs: 5 m across (rows) x 6 m along (columns) of its 1024 x 1024 strip.
APRON_SLAB_M = (5.0, 6.0)
#: The apron texture: APRON_ROWS rows of the strip across APRON_WIDTH, then HATCH_ROWS rows
#: of one hatched no-stop zone (geometry.hatch_zones: along each rail under each quay
#: crane's legs and bogies), HATCH_ZONE_M (along x, across y) metres, the rail in its middle.
APRON_ROWS, HATCH_ROWS = 1024, 256
HATCH_ZONE_M = (30.0, 6.0)
#: Metres between the hatched zone's 45-degree stripes (half yellow, half bare).
HATCH_PITCH_M = 1.2
#: The road texture's car park tile: PARK_ROWS rows below its 512 rows of road and plain
#: asphalt, PARK_TILE_M (ten bays) along u x PARK_SIDE_M across (one long side of a park).
PARK_ROWS = 256
PARK_TILE_M, PARK_SIDE_M = 10 * CAR_BAY_M[0], 12.5
#: Width of a car park's painted lines, metres (bay lines are 0.1-0.15 m).
PARK_LINE_M = 0.15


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


def u8(img: np.ndarray) -> np.ndarray:
    return np.clip(img, 0, 255).astype(np.uint8)


def add_texture(spec, name: str, image: np.ndarray, **kwargs):
    """Add ``image`` ((H, W, 3) uint8) to a ``mujoco.MjSpec`` as texture ``name``, its pixels
    given directly (no PNG round trip: encoding the harbour's ~40 textures took seconds).

    Args:
        spec: the spec.
        name: the texture's name.
        image: the pixels, top row first.
        kwargs: further texture attributes (``type`` defaults to 2-D; ``colorspace``,
            ``gridsize``, ``gridlayout``, ...).

    Returns:
        The ``mjsTexture``. :func:`simgen.harbour.build.write_mjcf` writes it out as a PNG.
    """
    import mujoco

    image = np.ascontiguousarray(image, dtype=np.uint8)
    kwargs.setdefault("type", mujoco.mjtTexture.mjTEXTURE_2D)
    tex = spec.add_texture(name=name, **kwargs)
    tex.height, tex.width, tex.nchannel = image.shape[0], image.shape[1], image.shape[2]
    tex.data = image.tobytes()
    return tex


def texture_image(tex) -> np.ndarray:
    """The (H, W, C) uint8 pixels of a texture added by :func:`add_texture`."""
    return np.frombuffer(bytes(tex.data), np.uint8).reshape(tex.height, tex.width, tex.nchannel)


def png(img: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 image."""
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _smooth01(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def ground_wear(rng: np.random.Generator, h: int, w: int, amount: float = 1.0) -> np.ndarray:
    """Low-frequency multiplicative variation of a large ground tile: broad tone drift, dark
    stains (oil, water run-off) and pale patches (repairs, dust), all tileable.

    Returns:
        (h, w) float32 factor around 1 (about 0.8 .. 1.1).
    """
    drift = 0.05 * _noise(rng, h, w, beta=3.2)
    stains = 0.14 * _smooth01(_noise(rng, h, w, beta=2.4), 1.0, 2.6)
    patches = 0.06 * _smooth01(_noise(rng, h, w, beta=3.0), 0.9, 1.3)
    return (1.0 + amount * (drift - stains + patches)).astype(np.float32)


def tyre_marks(rng: np.random.Generator, h: int, w: int, along_x: bool = True) -> np.ndarray:
    """Tileable streaks of rubber along one axis, in [0, 1] (1 = dark rubber)."""
    stretch = (1.0, 0.04) if along_x else (0.04, 1.0)
    streak = _noise(rng, h, w, beta=1.6, stretch=stretch)
    patchy = _smooth01(_noise(rng, h, w, beta=2.8), -0.3, 1.0)
    return (_smooth01(streak, 1.0, 2.2) * patchy).astype(np.float32)


def paint(rng: np.random.Generator, rgb: Sequence[float], h: int = TEXTURE_CELL,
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
    return u8(_shade(rgb, f))


def steel_paint(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Painted structural steel of a crane: an even coat (little grain), faint rain streaks
    running down, a slightly darker weld seam at the tile's ends and a thin lit edge (the
    flange), unlike the grainy :func:`paint`."""
    h = w = TEXTURE_CELL
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    f = 1.0 + 0.012 * _noise(rng, h, w, beta=1.0) + 0.02 * _noise(rng, h, w, beta=2.8)
    f = f - 0.035 * _smooth01(_noise(rng, h, w, beta=1.8, stretch=(0.08, 1.0)), 0.6, 2.2)
    d = np.minimum(np.minimum(yy, h - 1 - yy) / h, np.minimum(xx, w - 1 - xx) / w)
    f = f * (1.0 + 0.06 * (d < 0.025)) * (1.0 - 0.08 * (1.0 - _smooth01(d, 0.025, 0.07)))
    return u8(_shade(rgb, f))


#: The grime that settles on container roofs (dust, soot, rain tracks), sRGB.
_GRIME = (96, 90, 82)
#: Rust brown of Corten steel where the paint has gone.
_RUST = (112, 62, 36)


def _rust_runs(rng: np.random.Generator, h: int, w: int, top: int) -> np.ndarray:
    """(h, w) in [0, 1]: rust that starts at the top rail (row ``top``) and at a few spots
    and runs down in thin streaks, fading with the distance it has run."""
    yy = np.arange(h, dtype=np.float32)[:, None]
    streak = _smooth01(_noise(rng, h, w, beta=1.4, stretch=(0.06, 1.0)), 1.0, 2.4)
    length = (0.25 + 0.6 * rng.random()) * h
    run = np.exp(-np.clip(yy - top, 0, None) / length) * (yy >= top - 2)
    spots = _smooth01(_noise(rng, h, w, beta=2.4), 1.8, 2.8)
    return np.clip(streak * run + spots, 0, 1).astype(np.float32)


def _repair(rng: np.random.Generator, img: np.ndarray, rgb: Sequence[float],
            lo: int, hi: int) -> np.ndarray:
    """A repair patch between columns lo and hi: a rectangle repainted a slightly different
    shade, with a dark seam (no-op with probability 0.6)."""
    h, w = img.shape[:2]
    if rng.random() < 0.6 or hi - lo < 24:
        return img
    pw, ph = int(rng.integers(12, max(13, (hi - lo) // 3))), int(rng.integers(20, h // 2))
    x0, y0 = int(rng.integers(lo, hi - pw)), int(rng.integers(10, h - 10 - ph))
    shade = np.asarray(rgb, np.float32) * float(rng.uniform(0.88, 1.1))
    patch = img[y0:y0 + ph, x0:x0 + pw]
    patch[:] = patch * 0.35 + 0.65 * shade
    patch[[0, -1], :] *= 0.75
    patch[:, [0, -1]] *= 0.75
    return img


def logo_layout(rng: np.random.Generator) -> dict:
    """One line's marking layout: its logo (a pale block pattern), where it sits on a side
    and its owner code's pattern; one per paint, so every box of a line looks alike."""
    return {"logo": rng.random((3, 9)) < 0.55, "code": rng.random((2, 11)) < 0.6,
            "row": int(rng.integers(36, 56)), "size": int(rng.integers(9, 13)),
            "has_logo": bool(rng.random() < 0.7), "pale": float(rng.uniform(0.55, 0.8))}


def container_side(rng: np.random.Generator, rgb: Sequence[float], forty: bool = False,
                   layout: dict | None = None) -> np.ndarray:
    """Long side of a 20 ft (or 40 ft) container: corrugation, rails, corner posts, rust
    that runs down from the top rail, a repair patch, the line's owner code and logo
    (``layout``, see :func:`logo_layout`). One quad per side, so a 40 ft side has its own,
    twice as wide, tile."""
    layout = layout or logo_layout(rng)
    h, w = TEXTURE_CELL, (4 if forty else 2) * TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    corrugation = np.sin(2 * np.pi * xx * (60 if forty else 30) / w)
    corrugation = np.sign(corrugation) * np.abs(corrugation) ** 0.5  # trapezoid ribs
    f = 1.0 + 0.13 * corrugation + 0.05 * _noise(rng, h, w, beta=1.2)
    f = f * (1 - 0.25 * ((yy < 7) | (yy > h - 9)))  # top and bottom side rails
    f = f * (1 - 0.3 * ((xx < 6) | (xx > w - 7)))  # corner posts
    f = f * (1 - 0.18 * _smooth01(yy, h * 0.7, h))  # road dirt near the bottom
    img = _repair(rng, _shade(rgb, f), rgb, 8, w - 8)
    rust = _rust_runs(rng, h, w, 7)
    img = _mix(img, np.array(_RUST, np.float32)[None, None] * (0.8 + 0.2 * f[..., None]),
               0.7 * rust)
    block = np.kron(layout["code"], np.ones((4, 3), bool))  # owner code, top right
    img[13:13 + block.shape[0], w - 48:w - 48 + block.shape[1]][block] = 235
    if layout["has_logo"]:
        size = layout["size"]
        logo = np.kron(layout["logo"], np.ones((size, size + 2), bool))
        logo = logo[:, :w - 16]
        y0, x0 = layout["row"], (w - logo.shape[1]) // 2
        sub = img[y0:y0 + logo.shape[0], x0:x0 + logo.shape[1]]
        pale = layout["pale"]
        sub[logo[:sub.shape[0]]] = sub[logo[:sub.shape[0]]] * (1 - pale) + pale * np.array(
            [232, 232, 226], np.float32)
    return u8(img)


def high_cube_marks(img: np.ndarray, side: bool) -> np.ndarray:
    """A copy of a container face with high-cube hatching: yellow and black diagonal
    stripes along the top rail at both corners (sides) or across the top (door end)."""
    out = img.copy()
    h, w = out.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    stripes = ((xx + yy) % 10) < 5
    band = (yy >= 2) & (yy < 12)
    where = band & ((xx < 40) | (xx >= w - 40)) if side else band & (xx > 8) & (xx < w - 8)
    out[where & stripes] = (222, 178, 36)
    out[where & ~stripes] = (34, 32, 30)
    return out


def container_door(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Door end of a container: two leaves, four locking bars, frame, rust running down."""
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
    return u8(_mix(img, _RUST, 0.7 * _rust_runs(rng, h, w, 8)))


def container_roof(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Roof (and blank front end) of a container: its own paint chalked by the sun (less
    saturated, towards the paint's own grey, not towards a common pale grey), shallow
    trapezoid corrugation, broad dents that catch the light, puddle stains and rust
    patches: steel, not planks (no streaky grain)."""
    h = w = TEXTURE_CELL
    paint = np.asarray(rgb, np.float32)
    grey = float(paint @ np.array([0.2126, 0.7152, 0.0722], np.float32))
    chalk = paint * 0.84 + 0.16 * grey
    # dust, soot and rain tracks: a dirty mid tone that pale paints show most
    chalk = 0.92 * (chalk * 0.8 + 0.2 * np.asarray(_GRIME, np.float32))
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    ribs = np.sin(2 * np.pi * xx * 12 / w)
    ribs = np.sign(ribs) * np.abs(ribs) ** 0.5  # trapezoid ribs
    f = 1.0 + 0.035 * ribs + 0.02 * _noise(rng, h, w, beta=1.0)  # ribs, worn speckle
    f = f + 0.05 * _noise(rng, h, w, beta=3.6)  # dents: broad and soft
    f = f * (1 - 0.16 * _smooth01(_noise(rng, h, w, beta=2.6), 0.7, 1.9))  # puddle stains
    img = _shade(chalk, f)
    rust = _smooth01(_noise(rng, h, w, beta=2.2), 1.2, 2.3)
    return u8(_mix(img, (105, 60, 36), 0.8 * rust))


def concrete(rng: np.random.Generator, h: int, w: int, rgb: Sequence[float],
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


def _blobs(rng: np.random.Generator, h: int, w: int, n: int, radius_px: tuple[float, float],
           where: np.ndarray | None = None) -> np.ndarray:
    """``n`` soft round stains in [0, 1] (oil drips, puddle marks), centres drawn where
    ``where`` ((h, w) bool) holds; wrapped along the columns so the texture still tiles."""
    out = np.zeros((h, w), np.float32)
    rows, cols = np.nonzero(where) if where is not None else (None, None)
    yy = np.arange(h, dtype=np.float32)[:, None]
    xx = np.arange(w, dtype=np.float32)[None, :]
    for _ in range(n):
        if rows is None:
            cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        else:
            k = int(rng.integers(len(rows)))
            cy, cx = float(rows[k]), float(cols[k])
        r = rng.uniform(*radius_px)
        dx = np.abs(xx - cx)
        dx = np.minimum(dx, w - dx)
        d2 = ((yy - cy) / (r * rng.uniform(0.6, 1.0))) ** 2 + (dx / r) ** 2
        out = np.maximum(out, np.exp(-d2 * 2.0) * rng.uniform(0.5, 1.0))
    return out


def _patches(rng: np.random.Generator, h: int, w: int, n: int, size_px: tuple[int, int]
             ) -> np.ndarray:
    """(h, w) float32 tone offsets of ``n`` rectangular repairs (a different pour), 0
    elsewhere; wrapped along the columns."""
    out = np.zeros((h, w), np.float32)
    for _ in range(n):
        ph, pw = (int(rng.integers(size_px[0], size_px[1])) for _ in range(2))
        y0, x0 = int(rng.integers(0, max(1, h - ph))), int(rng.integers(0, w))
        cols = np.arange(x0, x0 + pw) % w
        out[y0:y0 + ph, cols] = rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.10)
    return out


#: A container's footprint on the ground, metres (a 20 ft box; a 40 ft bay's corners fall
#: 0.2 m from the same slot ends): where it stood, the ground keeps its outline.
FOOTPRINT_M = (6.058, 2.438)
#: Grime of a slot footprint (rain-shadowed dust, rust run-off), sRGB.
_FOOTPRINT_GRIME = (104, 92, 80)


def _paint_wear(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """(h, w) in [0, 1]: how much of a painted line is left: broad faded stretches (sun,
    traffic) and chipped speckle."""
    broad = 0.25 + 0.75 * (1.0 - _smooth01(_noise(rng, h, w, beta=2.6), -0.8, 1.0))
    chips = _smooth01(_noise(rng, h, w, beta=0.6), -1.6, 0.4)
    return np.clip(broad * chips, 0, 1).astype(np.float32)


def _slot_footprints(rng: np.random.Generator, img: np.ndarray, x: np.ndarray,
                     y: np.ndarray) -> np.ndarray:
    """The yard pavement's slot footprints, where boxes have stood for years: a grimy,
    slightly darker rectangle per slot and row (its strength drawn per footprint), drip
    lines along the long edges where rain runs off the roofs, and rust rings under the four
    corner castings. ``x``, ``y``: (h, w) metres along and across the block."""
    h, w = x.shape
    per_slot = int(round(YARD_TILE_M / SLOT_PITCH))
    hx, hy = FOOTPRINT_M[0] / 2, FOOTPRINT_M[1] / 2
    s = np.clip(np.floor(x / SLOT_PITCH).astype(int), 0, per_slot - 1)
    r = np.floor((y - ROWS_START_M) / ROW_PITCH).astype(int)
    inside_rows = (r >= 0) & (r < ROWS_PER_BLOCK)
    r = np.clip(r, 0, ROWS_PER_BLOCK - 1)
    dx = np.abs(x - (s + 0.5) * SLOT_PITCH)  # from the footprint's centre
    dy = np.abs(y - (ROWS_START_M + (r + 0.5) * ROW_PITCH))
    strength = rng.uniform(0.25, 1.0, (ROWS_PER_BLOCK, per_slot)).astype(np.float32)[r, s]
    strength = strength * inside_rows
    mottle = 0.7 + 0.3 * _smooth01(_noise(rng, h, w, beta=2.0), -1.0, 1.0)
    soft = 0.12  # the stain's edge blurs over ~0.1 m
    area = np.clip((hx - dx) / soft + 0.5, 0, 1) * np.clip((hy - dy) / soft + 0.5, 0, 1)
    img = _mix(img, _FOOTPRINT_GRIME, 0.4 * strength * mottle * area)
    drip = np.exp(-((dy - hy - 0.08) / 0.08) ** 2) * (dx < hx) * strength * mottle
    img = _mix(img, (70, 66, 60), 0.55 * drip)
    # each corner casting its own: some leave a rust ring, most a faint smudge
    corner = rng.uniform(0.0, 1.0, (ROWS_PER_BLOCK, per_slot, 2, 2)).astype(np.float32) ** 1.5
    cx = (x > (s + 0.5) * SLOT_PITCH).astype(int)
    cy = (y > ROWS_START_M + (r + 0.5) * ROW_PITCH).astype(int)
    ring = np.hypot(dx - (hx - 0.12), dy - (hy - 0.12))  # from the nearest corner casting
    rust = np.exp(-(ring / 0.14) ** 2) + 0.5 * np.exp(-((ring - 0.24) / 0.07) ** 2)
    rough = _smooth01(_noise(rng, h, w, beta=1.2), -1.5, 1.0)
    return _mix(img, _RUST, np.clip(0.9 * rust * rough * corner[r, s, cx, cy], 0, 1)
                * inside_rows)


def _blackouts(rng: np.random.Generator, img: np.ndarray, x: np.ndarray, y: np.ndarray,
               lines: np.ndarray, n: int = 5) -> np.ndarray:
    """``n`` stretches of marking painted out in dark grey (a re-marked yard), each 2-7 m
    long, over rows where ``lines`` ((h, w) bool) holds; wrapped along the tile."""
    cover = 0.6 + 0.3 * _smooth01(_noise(rng, *x.shape, beta=1.0), -1.0, 1.0)
    for _ in range(n):
        x0 = rng.uniform(0, YARD_TILE_M)
        run = rng.uniform(2.0, 7.0)
        rows = np.flatnonzero(lines.any(1))
        if len(rows) == 0:
            return img
        y0 = y[int(rng.choice(rows)), 0]
        along = ((x - x0) % YARD_TILE_M) < run
        img = _mix(img, (88, 87, 85), cover * (along & (np.abs(y - y0) < 0.2)))
    return img


def pavement_texture(rng: np.random.Generator) -> np.ndarray:
    """Yard pavement: YARD_TILE_M (52 m, eight slots) along u, tileable along u.

    Rows 0..511 span one yard block across (BLOCK_DEPTH, the sea-side edge at row 0), drawn
    as a working RTG block is: concrete runway beams under the two tyre lines with dark rubber
    tracks, the truck lane with yellow edge lines, oil drips and tyre marks, and the stacking
    area with white ground-slot markings (row edges and a tick every SLOT_PITCH, fading)
    and repair patches. Rows 512..1023: plain, worn yard concrete (the buildings zone). No
    slab joints: a regular joint grid (5 m) reads as floor tiles from the air.
    """
    w, h = 1024, 512
    px_u = w / YARD_TILE_M  # pixels per metre along
    top = concrete(rng, h, w, (161, 159, 154), None, stains=0.06)
    y = (np.arange(h, dtype=np.float32)[:, None] + 0.5) * BLOCK_DEPTH / h + np.zeros((1, w))
    x = (np.arange(w, dtype=np.float32)[None, :] + 0.5) / px_u + np.zeros((h, 1))
    top *= ground_wear(rng, h, w, 0.8)[..., None]
    top *= (1 + _patches(rng, h, w, 10, (20, 70)))[..., None]
    # RTG runway beams (lighter concrete) with the rubber of the tyres down their middle
    for ty in RTG_TRACKS_M:
        beam = np.abs(y - ty) < 0.75
        top = _mix(top, top * 1.10, beam)
        rubber = np.exp(-((y - ty) / 0.28) ** 2) * (0.7 + 0.3 * _smooth01(
            _noise(rng, h, w, 2.0, (1.0, 0.2)), -1.0, 1.0))
        top = _mix(top, (52, 52, 54), 0.75 * rubber)
    # truck lane: darker, tyre marks, oil down the middle, yellow edge lines
    lane_lo, lane_hi = TRUCK_LANE_M
    lane = (y > lane_lo) & (y < lane_hi)
    top = _mix(top, top * 0.86, lane)
    centre = (lane_lo + lane_hi) / 2
    tracks = sum(np.exp(-((y - centre - off) / 0.3) ** 2) for off in (-0.95, 0.95))
    top = _mix(top, (58, 58, 60), 0.6 * tracks * _smooth01(_noise(rng, h, w, 2.0, (1.0, 0.3)),
                                                            -1.2, 1.0))
    oil = _blobs(rng, h, w, 60, (4.0, 14.0), np.abs(y - centre) < 0.6)
    top = _mix(top, (44, 42, 40), 0.7 * oil)
    paint_wear = _paint_wear(rng, h, w)
    for edge in (lane_lo + 0.1, lane_hi - 0.1):
        top = _mix(top, (204, 166, 50), 0.9 * (np.abs(y - edge) < 0.075) * paint_wear)
    # stacking area: slot markings (row edges along x, a tick every slot) and drips under boxes
    rows_lo, rows_hi = ROWS_START_M, ROWS_START_M + ROWS_PER_BLOCK * ROW_PITCH
    in_rows = (y > rows_lo - 0.1) & (y < rows_hi + 0.1)
    edges = np.zeros_like(y, dtype=bool)
    for k in range(ROWS_PER_BLOCK + 1):
        edges |= np.abs(y - (rows_lo + k * ROW_PITCH)) < 0.06
    slot = (x % SLOT_PITCH)
    ticks = (np.minimum(slot, SLOT_PITCH - slot) < 0.06) & in_rows
    top = _slot_footprints(rng, top, x, y)  # where boxes stood: stains, drip lines, rust
    top = _mix(top, (208, 206, 196), 0.8 * ((edges & in_rows) | ticks) * paint_wear)
    top = _blackouts(rng, top, x, y, edges & in_rows)
    drips = _blobs(rng, h, w, 90, (2.0, 8.0), in_rows)
    top = _mix(top, (60, 58, 54), 0.55 * drips)
    top = _mix(top, (40, 38, 36), 0.6 * _blobs(rng, h, w, 8, (10.0, 24.0), in_rows))  # oil
    # plain yard concrete for the rest of the pavement
    plain = concrete(rng, h, w, (150, 148, 142), None)
    marks = np.maximum(tyre_marks(rng, h, w, True), tyre_marks(rng, h, w, False))
    plain *= (ground_wear(rng, h, w) * (1 - 0.12 * marks) * (1 + _patches(rng, h, w, 6, (30, 90)))
              )[..., None]
    plain = _mix(plain, (50, 48, 46), 0.6 * _blobs(rng, h, w, 30, (3.0, 12.0)))
    return u8(np.concatenate([top, plain]))


def _asphalt(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    f = (1.0 + 0.10 * _noise(rng, h, w, beta=0.3) + 0.06 * _noise(rng, h, w, beta=2.0)
         - 0.10 * _smooth01(_noise(rng, h, w, beta=2.5), 1.0, 2.5))
    return _shade((74, 75, 78), f)


def road_texture(rng: np.random.Generator) -> np.ndarray:
    """Road strip, TILE_M["road"] (48 m) along (u) x 12 m across, plain asphalt, and a
    car park's side.

    Rows 0..255: a two-lane road across its width (edge lines, dashed centre line, tyre
    tracks); rows 256..511: plain asphalt for intersections; rows 512..767: one long side of
    a car park with its painted bays (:func:`_car_park`).
    """
    w, h = 1024, 512
    img = _asphalt(rng, h, w) * ground_wear(rng, h, w, 0.8)[..., None]
    px = 256 / ROAD_WIDTH  # pixels per metre across the road
    yy = np.arange(256, dtype=np.float32)[:, None] / px  # metres across
    xx = np.arange(w, dtype=np.float32)[None, :] * (TILE_M["road"] / w)  # metres along
    tracks = np.zeros((256, w), np.float32)
    for lane in (3.0, 9.0):
        for off in (-0.9, 0.9):
            tracks += np.exp(-((yy - lane - off) / 0.35) ** 2)
    fade = 0.6 + 0.4 * _smooth01(_noise(rng, 256, w, 2.5, (1, .2)), -1, 1)
    tracks = np.clip(tracks, 0, 1) * fade
    img[:256] *= (1 - 0.14 * tracks)[..., None]
    paint = np.zeros((256, w), np.float32)
    paint += (np.abs(yy - 0.45) < 0.075) + (np.abs(yy - (ROAD_WIDTH - 0.45)) < 0.075)
    paint += (np.abs(yy - ROAD_WIDTH / 2) < 0.075) & ((xx % 6.0) < 3.0)
    wear = np.clip(1.0 - 0.35 * _smooth01(_noise(rng, 256, w, beta=1.0), 0.5, 2.0), 0, 1)
    img[:256] = _mix(img[:256], (228, 228, 220), np.clip(paint, 0, 1) * wear)
    return u8(np.concatenate([img, _car_park(rng, w)]))


def _car_park(rng: np.random.Generator, w: int) -> np.ndarray:
    """(PARK_ROWS, w, 3) float: one long side of a car park, PARK_TILE_M along (ten bays)
    x PARK_SIDE_M across (row 0 at the park's edge): asphalt, two rows of bays (CAR_BAY_M)
    centred PARKING_ROWS_M from the edge, outlined by worn white lines, an oil drip under
    each engine and tyre scuffs at the bay mouths. Tileable along u."""
    h = PARK_ROWS
    img = _asphalt(rng, h, w) * ground_wear(rng, h, w, 0.6)[..., None]
    y = (np.arange(h, dtype=np.float32)[:, None] + 0.5) * PARK_SIDE_M / h + np.zeros((1, w),
                                                                                   np.float32)
    x = (np.arange(w, dtype=np.float32)[None, :] + 0.5) * PARK_TILE_M / w + np.zeros((h, 1),
                                                                                   np.float32)
    bay_w, bay_d = CAR_BAY_M
    lines = np.zeros((h, w), bool)
    for row in PARKING_ROWS_M:
        inside = np.abs(y - row) < bay_d / 2 + PARK_LINE_M / 2
        divider = np.minimum(x % bay_w, bay_w - x % bay_w) < PARK_LINE_M / 2
        lines |= inside & divider
        lines |= (np.abs(np.abs(y - row) - bay_d / 2) < PARK_LINE_M / 2)
        mouth = np.exp(-((np.abs(y - row) - bay_d / 2 + 0.8) / 0.7) ** 2)
        img *= (1 - 0.12 * mouth * _smooth01(_noise(rng, h, w, 2.0, (1.0, 0.3)), -1.0, 1.0)
                )[..., None]
    drips = _blobs(rng, h, w, 40, (3.0, 9.0), np.abs(((y - PARKING_ROWS_M[0]) % 6.0) - 1.0)
                   < 0.3)
    img = _mix(img, (30, 30, 32), 0.5 * drips)
    return _mix(img, (226, 226, 218), 0.9 * lines * (0.5 + 0.5 * _paint_wear(rng, h, w)))


def apron_texture(rng: np.random.Generator) -> np.ndarray:
    """Quay apron strip: TILE_M["apron"] (60 m) along (u) x APRON_WIDTH across (rows
    0..APRON_ROWS - 1, row 0 at the quay edge), then the tile of one hatched no-stop zone
    (rows APRON_ROWS.., :func:`_hatch_zone`).

    Concrete slabs, a yellow safety line at the edge, the two STS crane rails in their
    channels, dashed white truck lanes between them, stains and tyre marks along the lanes.
    """
    w, h = 1024, APRON_ROWS
    px = h / APRON_WIDTH
    img = concrete(rng, h, w, (150, 150, 146),
                   (int(APRON_SLAB_M[0] * px), int(APRON_SLAB_M[1] * w / TILE_M["apron"])))
    img *= (ground_wear(rng, h, w) * (1 - 0.10 * tyre_marks(rng, h, w)))[..., None]
    y = np.arange(h, dtype=np.float32)[:, None] / px + np.zeros((1, w), np.float32)
    x = np.arange(w, dtype=np.float32)[None, :] * (TILE_M["apron"] / w) + np.zeros((h, 1),
                                                                                  np.float32)
    img = _mix(img, (60, 60, 62), np.abs(y - 0.3) < 0.3)  # rubbing strip at the edge
    img = _mix(img, (222, 180, 40), np.abs(y - 1.5) < 0.12)
    for ry in STS_RAILS_Y:
        img = _mix(img, (70, 68, 66), np.abs(y - ry) < 0.35)  # rail channel
        img = _mix(img, (168, 168, 172), np.abs(y - ry) < 0.07)  # polished rail head
    for ly in (12.0, 18.0, 24.0, 30.0):
        img = _mix(img, (226, 226, 220), (np.abs(y - ly) < 0.08) & ((x % 5.0) < 2.5))
    img = _mix(img, (226, 226, 220), np.abs(y - (APRON_WIDTH - 0.5)) < 0.08)
    return u8(np.concatenate([img, _hatch_zone(rng, w)]))


def _hatch_zone(rng: np.random.Generator, w: int) -> np.ndarray:
    """(HATCH_ROWS, w, 3) float: the tile of one no-stop zone (HATCH_ZONE_M, the rail
    along its middle): a worn yellow outline and 45-degree yellow hatching on apron concrete,
    the rail channel and its head left bare."""
    h = HATCH_ROWS
    zx, zy = HATCH_ZONE_M
    img = concrete(rng, h, w, (150, 150, 146), None)
    img *= ground_wear(rng, h, w, 0.8)[..., None]
    y = (np.arange(h, dtype=np.float32)[:, None] + 0.5) * zy / h + np.zeros((1, w), np.float32)
    x = (np.arange(w, dtype=np.float32)[None, :] + 0.5) * zx / w + np.zeros((h, 1), np.float32)
    edge = np.minimum(np.minimum(x, zx - x), np.minimum(y, zy - y))  # metres from the rim
    rail = np.abs(y - zy / 2)
    outline = (edge > 0.08) & (edge < 0.23)
    stripes = (((x + y) % HATCH_PITCH_M) < HATCH_PITCH_M / 2) & (edge >= 0.23) & (rail > 0.5)
    wear = _paint_wear(rng, h, w)
    img = _mix(img, (222, 178, 30), 0.92 * (outline | stripes) * (0.6 + 0.4 * wear))
    img = _mix(img, (70, 68, 66), rail < 0.35)  # rail channel
    return _mix(img, (168, 168, 172), rail < 0.07)  # polished rail head


#: Harbour water's body colour (sRGB): turbid olive-grey, silt and plankton; its silt tint.
WATER_RGB, SILT_RGB = (30, 46, 44), (50, 56, 44)
#: Foam, sRGB: slightly grey-green, as dirty harbour foam is.
FOAM_RGB = (196, 200, 194)


def water_texture(rng: np.random.Generator) -> np.ndarray:
    """Harbour water, TILE_M["water"] (160 m) square: dark, turbid olive-grey (silt and
    plankton: dock water is not open-sea blue) with broad, faint patches of murk and silt.
    Waves, glints and the sky's reflection come from the material (pbr.water_normal), not
    from this colour."""
    n = 1024
    murk = _noise(rng, n, n, beta=3.0)
    fine = _noise(rng, n, n, beta=1.8)
    img = _shade(WATER_RGB, 1.0 + 0.07 * murk + 0.02 * fine)
    return u8(_mix(img, SILT_RGB, 0.25 * _smooth01(murk, 0.2, 1.6)))


def _water_rows(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """(h, w, 3) float water colour for the foam texture's rows: as :func:`water_texture`
    looks over a few metres (its murk is 10-100 m across)."""
    return _shade(WATER_RGB, 1.0 + 0.02 * _noise(rng, h, w, beta=1.8))


def _wake_strip(rng: np.random.Generator, h: int, w: int, width0: float, spread: float,
                fade: tuple[float, float]) -> np.ndarray:
    """(h, w) foam amount of a wake strip, rows across (the track in the middle), columns
    along from the boat: churned foam ``width0`` of the strip wide at the boat, ``spread``
    more at the end, breaking into streaks and fading out over ``fade`` (fractions of the
    length); its outer rows open water."""
    across = (np.arange(h, dtype=np.float32)[:, None] + 0.5) / h
    along = (np.arange(w, dtype=np.float32)[None, :] + 0.5) / w  # 0 at the boat
    centre = np.abs(across - 0.5) * 2  # 0 on the track, 1 at the strip's edges
    width = width0 + spread * np.sqrt(along)  # the churned water spreads behind the boat
    churn = _smooth01(_noise(rng, h, w, beta=1.8, stretch=(0.2, 1.0)) + 1.8 * (1 - along)
                      - 0.6 * _noise(rng, h, w, beta=2.4), 0.4, 1.6)
    return (np.clip(1.0 - centre / width, 0, 1) ** 0.7 * churn
            * (1 - _smooth01(along, *fade)) * (1 - _smooth01(centre, 0.55, 0.8)))


def foam_texture(rng: np.random.Generator) -> np.ndarray:
    """Foam on the water, (3 * FOAM_ROWS, 1024, 3) uint8, the strips of :data:`FOAM_STRIP_M`
    (rows across each, columns along; :func:`foam_v` gives their texcoords):

    * ``wash`` along the quay wall and the hulls, FOAM_TILE_M along (u repeats), row 0 at
      the wall or hull: a line of foam where the wavelets break on the steel or concrete,
      patches and streaks of wash beyond it, open water from 60 % of the way out;
    * ``trail``, a wake astern, the whole strip once along (column 0 at the stern): churned
      white water behind the propeller that spreads, breaks into streaks and fades out;
    * ``arm``, a Kelvin arm from the bow: a thin broken line of white caps that fades sooner.

    The strips' outer rows carry the water's colour (:data:`WATER_RGB`).
    """
    w, h = 1024, FOAM_ROWS
    across = (np.arange(h, dtype=np.float32)[:, None] + 0.5) / h  # 0 at the wall or hull
    streaks = _noise(rng, h, w, beta=2.0, stretch=(0.25, 1.0))
    clumps = _noise(rng, h, w, beta=2.6)
    line = np.exp(-(across / 0.13) ** 2) * (0.75 + 0.25 * _smooth01(clumps, -1.5, 1.0))
    wash = _smooth01(streaks - 0.4 * clumps + 1.4 * (1 - across) ** 3, 0.5, 1.8)
    edge = np.clip(0.9 * line + 0.55 * wash * (1 - _smooth01(across, 0.3, 0.6)), 0, 1)
    strips = [edge, _wake_strip(rng, h, w, 0.35, 0.45, (0.35, 1.0)),
              0.8 * _wake_strip(rng, h, w, 0.25, 0.2, (0.1, 0.8))]
    return u8(np.concatenate([_mix(_water_rows(rng, h, w), FOAM_RGB, 0.9 * a) for a in strips],
                             0))


def quay_wall_texture(rng: np.random.Generator) -> np.ndarray:
    """Quay wall face: TILE_M["quay_wall"] (40 m) along x 4 m down (row 0 at the quay top)."""
    w, h = 1024, 128
    img = concrete(rng, h, w, (140, 138, 132), (h, 64), stains=0.05)
    img *= ground_wear(rng, h, w, 0.7)[..., None]
    yy = np.arange(h, dtype=np.float32)[:, None] + np.zeros((1, w), np.float32)
    streaks = _noise(rng, h, w, beta=2.0, stretch=(0.1, 1.0))
    img *= (1 - 0.25 * _smooth01(yy, h * 0.3, h) - 0.06 * streaks)[..., None]
    img = _mix(img, (46, 62, 44), 0.7 * _smooth01(yy, h * 0.8, h))  # algae at the waterline
    return u8(img)


def hinterland_texture(rng: np.random.Generator) -> np.ndarray:
    """Port land beyond the terminal fence (TILE_M["hinterland"], 150 m square, tiles both
    ways): a rail siding of four tracks along x (ballast, sleepers, steel rails), the paved
    pads of an empty-container depot and a neighbouring yard with faded lane markings, and
    gravel lots; no grass plane (from 40 m up a grass field made the top third of a frame)."""
    n = 1024
    px = n / TILE_M["hinterland"]
    y = (np.arange(n, dtype=np.float32)[:, None] + 0.5) / px + np.zeros((1, n), np.float32)
    x = (np.arange(n, dtype=np.float32)[None, :] + 0.5) / px + np.zeros((n, 1), np.float32)
    gravel = concrete(rng, n, n, (128, 124, 114), None, stains=0.12)
    asphalt = _asphalt(rng, n, n) * 1.15
    img = _mix(gravel, asphalt, _smooth01(np.sin(2 * np.pi * y / 150.0), -0.2, 0.2))
    img *= ground_wear(rng, n, n, 1.2)[..., None]
    # the depot / neighbouring yard (paved half): lane lines along x, pads every 6.5 m
    paved = np.sin(2 * np.pi * y / 150.0) > 0.2
    lines = (np.abs((y % 25.0) - 12.5) < 0.08) | ((np.abs((x % 6.5)) < 0.08) &
                                                   ((y % 25.0) > 15.0))
    fade = 0.5 + 0.5 * _smooth01(_noise(rng, n, n, beta=1.2), -0.5, 1.0)
    img = _mix(img, (206, 204, 194), 0.7 * (lines & paved) * fade)
    img = _mix(img, (46, 44, 42), 0.6 * _blobs(rng, n, n, 50, (3.0, 12.0), paved))
    # the rail siding (gravel half): four tracks, 4.5 m apart
    for k in range(4):
        cy = 100.0 + 4.5 * k
        img = _mix(img, (112, 104, 94), np.abs(y - cy) < 1.6)  # ballast bed
        img = _mix(img, (84, 66, 50), (np.abs(y - cy) < 1.25) & ((x % 0.6) < 0.25))  # sleepers
        for rail in (-0.72, 0.72):
            img = _mix(img, (96, 92, 90), np.abs(y - cy - rail) < 0.08)
    weeds = _smooth01(_noise(rng, n, n, beta=2.4), 1.4, 2.4) * ~paved
    img = _mix(img, (92, 98, 72), 0.5 * weeds)  # a little scrub on the gravel, not a lawn
    return u8(img)


def cladding(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Corrugated steel wall cladding, one 4 m x 4 m panel."""
    h = w = TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    f = 1.0 + 0.10 * np.sign(np.sin(2 * np.pi * xx * 16 / w)) + 0.04 * _noise(rng, h, w, 1.2)
    f = f * (1 - 0.2 * (yy < 3)) * (1 - 0.1 * _smooth01(yy, h * 0.75, h))
    return u8(_shade(rgb, f))


def roller_door(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    yy = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    f = 1.0 + 0.12 * np.sin(2 * np.pi * yy * 24 / h) + 0.04 * _noise(rng, h, w, 1.0)
    frame = (xx < 12) | (xx > w - 13) | (yy < 14)
    img = _shade((150, 152, 150), f)
    img[frame] = (70, 72, 76)
    img[h - 6:, 12:w - 12] = (210, 170, 40)  # yellow kick plate
    return u8(img)


def office_window(rng: np.random.Generator, wall: Sequence[float],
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
    return u8(img)


def roof(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    h = w = TEXTURE_CELL
    f = 1.0 + 0.08 * _noise(rng, h, w, 1.0) - 0.08 * _smooth01(_noise(rng, h, w, 2.4), 0.6, 2)
    return u8(_shade(rgb, f))


def hull(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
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
    return u8(img)


def superstructure(rng: np.random.Generator) -> np.ndarray:
    """Accommodation block: white, one deck (3 m) of windows per tile."""
    h = w = TEXTURE_CELL
    img = _shade((224, 224, 218), 1.0 + 0.04 * _noise(rng, h, w, 1.5))
    yy, xx = np.mgrid[0:h, 0:w]
    win = (yy > 34) & (yy < 74) & ((xx % 32) > 6) & ((xx % 32) < 26)
    img[win] = (48, 60, 72)
    img[yy > h - 4] = (170, 170, 164)
    return u8(img)


def bridge(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    img = _shade((224, 224, 218), 1.0 + 0.04 * _noise(rng, h, w, 1.5))
    yy, xx = np.mgrid[0:h, 0:w]
    img[(yy > 30) & (yy < 96) & ((xx % 16) > 1)] = (38, 52, 66)
    return u8(img)


def hatch(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    xx = np.arange(w, dtype=np.float32)[None, :].repeat(h, 0)
    f = 1.0 + 0.08 * np.sign(np.sin(2 * np.pi * xx * 6 / w)) + 0.06 * _noise(rng, h, w, 1.5)
    return u8(_shade((62, 82, 70), f))


def funnel(rng: np.random.Generator, band: Sequence[float]) -> np.ndarray:
    h = w = TEXTURE_CELL
    img = _shade((196, 60, 40), 1.0 + 0.04 * _noise(rng, h, w, 1.5))
    img[:22] = (30, 30, 32)
    img[44:76] = band
    return u8(img)


def cab(rng: np.random.Generator, rgb: Sequence[float]) -> np.ndarray:
    """Truck cab side/front: paint with a window in the upper half."""
    img = paint(rng, rgb, edge=0.2).astype(np.float32)
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w]
    win = (yy > 14) & (yy < 54) & (xx > 14) & (xx < w - 14)
    img[win] = _shade((50, 62, 74), 1.1 - 0.4 * (yy - 14) / 40)[win]
    return u8(img)


def wood(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w]
    f = 1.0 + 0.08 * _noise(rng, h, w, 1.0, (1.0, 0.1))
    f = f * (1 - 0.5 * ((yy % 32) < 6))  # gaps between planks
    return u8(_shade((168, 128, 84), f))


def hazard(rng: np.random.Generator) -> np.ndarray:
    h = w = TEXTURE_CELL
    yy, xx = np.mgrid[0:h, 0:w]
    stripes = ((xx + yy) % 64) < 32
    img = np.where(stripes[..., None], np.float32([226, 186, 30]), np.float32([30, 30, 30]))
    return u8(img * (1 + 0.05 * _noise(rng, h, w, 1.0))[..., None])
