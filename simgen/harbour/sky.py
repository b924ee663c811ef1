"""Procedural sky: one cube image for MuJoCo's skybox and the image-based light (IBL).

Layout (measured with the classic and the Filament renderer on probe skies, scenes not kept
in the repository; both agree): a single PNG in a 3 x 4 grid of square faces, loaded with
``gridsize="3 4" gridlayout=".U..LFRB.D.."``. With s = 2u - 1 (u: column in the face, 0..1)
and t = 2v - 1 (v: row, 0 = top), each face texel looks along the world direction

    R: (+1, s, -t)   L: (-1, -s, -t)   B: (-s, +1, -t)   F: (s, -1, -t)
    U: (s, -t, +1)   D: (s, t, -1)

The ``type="image"`` light given the same texture lights from the same directions (a sky
bright only in U lights a sphere from +z). The texture is sRGB-encoded 8 bit.

8 bit cannot hold the sun (10^5 times the sky), so the sun's energy stays in the directional
light and the sky image only carries the sky's diffuse radiance, scaled to 0..1. The IBL
``intensity`` restores the absolute level: :func:`ibl_intensity` scales a reference intensity
by the ratio of the reference sky's irradiance to this sky's, so swapping skies keeps the
exposure the look was tuned for.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from simgen.harbour.textures import _noise, _smooth01, png

GRIDSIZE = (3, 4)
GRIDLAYOUT = ".U..LFRB.D.."
WEATHERS = ("clear", "haze", "overcast")

#: Linear RGB radiance (relative) of zenith and horizon per weather. Clear: Rayleigh blue,
#: darker at the zenith than at the horizon (longer path, more scattering there). Overcast:
#: CIE overcast sky, luminance (1 + 2 sin(elevation)) / 3, so the zenith is 3x the horizon.
_SKY = {
    "clear": dict(zenith=(0.10, 0.23, 0.55), horizon=(0.55, 0.66, 0.80), glow=0.9, halo=0.25,
                  cloud=(0.95, 0.95, 0.96), cloud_base=(0.55, 0.58, 0.64)),
    "haze": dict(zenith=(0.30, 0.40, 0.58), horizon=(0.72, 0.74, 0.76), glow=1.2, halo=0.5,
                 cloud=(0.85, 0.85, 0.85), cloud_base=(0.62, 0.63, 0.65)),
    "overcast": dict(zenith=(0.62, 0.64, 0.67), horizon=(0.21, 0.215, 0.225), glow=0.0,
                     halo=0.0, cloud=(0.66, 0.67, 0.70), cloud_base=(0.40, 0.41, 0.44)),
}
#: Below the horizon: light bounced by the sunlit ground (albedo ~0.25 under ~130 klx is as
#: bright as the sky itself), for the IBL's lower half.
_GROUND = (0.36, 0.35, 0.32)
#: Minimum cloud cover of an overcast sky (thick layer, no sun disk).
OVERCAST_COVER = 0.95
#: Angular radius of the drawn sun disk (radians): 0.27 deg is the real one, wider so it
#: spans a few texels of a 256 px face.
SUN_DISK = 0.012


@dataclass(frozen=True)
class Sky:
    """A cube sky image and how to load it.

    Attributes:
        image: (3 * size, 4 * size, 3) uint8 sRGB, faces in :data:`GRIDLAYOUT`.
        weather, cloud_cover: as asked (cover raised to OVERCAST_COVER when overcast).
        irradiance: cosine-weighted mean linear luminance of the upper hemisphere (0..1
            units of the texture; :func:`ibl_intensity` uses it).
    """

    image: np.ndarray
    weather: str
    cloud_cover: float
    irradiance: float


def face_directions(size: int) -> dict[str, np.ndarray]:
    """Unit world direction of every texel of each face, {face: (size, size, 3) float32}."""
    c = (np.arange(size, dtype=np.float32) + 0.5) / size * 2.0 - 1.0
    t, s = np.meshgrid(c, c, indexing="ij")  # t: rows (down), s: columns
    one = np.ones_like(s)
    dirs = {"R": (one, s, -t), "L": (-one, -s, -t), "B": (-s, one, -t), "F": (s, -one, -t),
            "U": (s, -t, one), "D": (s, t, -one)}
    out = {}
    for k, v in dirs.items():
        d = np.stack(v, -1)
        out[k] = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return out


def _bilinear(img: np.ndarray, y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Periodic bilinear lookup of a (h, w) image at float pixel coordinates."""
    h, w = img.shape
    y0, x0 = np.floor(y).astype(np.int64), np.floor(x).astype(np.int64)
    fy, fx = y - y0, x - x0
    y0, x0 = y0 % h, x0 % w
    y1, x1 = (y0 + 1) % h, (x0 + 1) % w
    return ((img[y0, x0] * (1 - fx) + img[y0, x1] * fx) * (1 - fy)
            + (img[y1, x0] * (1 - fx) + img[y1, x1] * fx) * fy)


def _radiance(d: np.ndarray, sun: np.ndarray, weather: str, cover: float,
              clouds: np.ndarray, tint: np.ndarray | None = None) -> np.ndarray:
    """(…, 3) linear radiance of directions d (…, 3); ``tint``: the sunlight's colour
    (:func:`simgen.harbour.look.sun_tint`), which the glow, the haze near the sun, the
    horizon on the sun's side and the sunlit ground take on."""
    p = _SKY[weather]
    tint = np.ones(3, np.float32) if tint is None else np.asarray(tint, np.float32)
    el = np.arcsin(np.clip(d[..., 2], -1.0, 1.0))
    up = np.clip(np.sin(el), 0.0, 1.0)[..., None]
    zen, hor = np.asarray(p["zenith"], np.float32), np.asarray(p["horizon"], np.float32)
    if weather == "overcast":
        sky = hor + (zen - hor) * up  # CIE overcast: linear in sin(elevation)
    else:
        sky = hor + (zen - hor) * (1.0 - np.exp(-3.0 * up))  # quick fall-off of the haze band
    cos_g = np.clip(d @ sun, -1.0, 1.0)
    gamma = np.arccos(cos_g)[..., None]
    # a low sun reddens the haze band on its side of the sky; the zenith stays blue
    near = np.exp(-gamma / 1.2) * (1.0 - up) ** 1.5
    sky = sky * (1.0 + (tint - 1.0) * near)
    sky = sky + p["glow"] * np.exp(-gamma / 0.08) * np.asarray((1.0, 0.92, 0.8), np.float32) * tint
    sky = sky + p["halo"] * np.exp(-gamma / 0.5) * np.asarray((1.0, 0.95, 0.88), np.float32) * tint
    # clouds on a plane 2 km up, sampled from a tileable noise map of 8 km per side
    size = clouds.shape[0]
    k = size * 2000.0 / 8000.0
    dz = np.maximum(d[..., 2], 0.03)
    cy, cx = d[..., 1] / dz * k, d[..., 0] / dz * k
    n = _bilinear(clouds, cy, cx)
    thresh = float(np.quantile(clouds, 1.0 - cover)) if cover > 0 else float(clouds.max()) + 1
    dens = _smooth01(n, thresh - 0.35, thresh + 0.6) if cover > 0 else np.zeros_like(n)
    dens = dens * _smooth01(d[..., 2], 0.0, 0.12)  # cloud plane fades into the haze band
    lit = np.asarray(p["cloud"], np.float32)
    base = np.asarray(p["cloud_base"], np.float32)
    shade = _smooth01(n - thresh, 0.0, 1.5)[..., None]  # thick parts show dark bases
    cloud = lit + (base - lit) * shade
    if weather != "overcast":
        cloud = cloud * (1.0 + 0.6 * np.exp(-gamma / 0.3))  # silver lining near the sun
    sky = sky + (cloud - sky) * dens[..., None]
    if weather != "overcast":
        disk = _smooth01(-gamma[..., 0], -SUN_DISK, -SUN_DISK * 0.5) * (1.0 - dens)
        sky = sky + 20.0 * disk[..., None]
    ground = np.asarray(_GROUND, np.float32) * tint  # the ground bounces sunlight
    below = _smooth01(-d[..., 2], 0.0, 0.08)[..., None]
    return sky + (ground - sky) * below


def _srgb(lin: np.ndarray) -> np.ndarray:
    lin = np.clip(lin, 0.0, 1.0)
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)


def sky_texture(weather: str, sun_direction: np.ndarray, cloud_cover: float,
                rng: np.random.Generator, size: int = 256,
                sun_tint: np.ndarray | None = None) -> Sky:
    """A procedural sky cube for the skybox and the image light.

    Args:
        weather: "clear", "haze" or "overcast" (overcast: thick grey cover, no sun disk).
        sun_direction: (3,) direction the sunlight travels (the light's ``dir``, pointing
            down); the sun sits at ``-sun_direction``.
        cloud_cover: fraction of the sky under cloud, 0..1.
        rng: source of the cloud field.
        size: pixels per face side.
        sun_tint: (3,) colour of the sunlight relative to a high sun (default neutral).

    Returns:
        :class:`Sky`; load ``sky.image`` with :func:`attach`.

    Raises:
        ValueError: unknown weather, cover outside [0, 1], or a zero sun direction.
    """
    if weather not in _SKY:
        raise ValueError(f"unknown weather {weather!r}; valid: {', '.join(WEATHERS)}")
    if not 0.0 <= cloud_cover <= 1.0:
        raise ValueError(f"cloud_cover must be in [0, 1], got {cloud_cover}")
    sun = -np.asarray(sun_direction, np.float32)
    if not np.linalg.norm(sun) > 0:
        raise ValueError("sun_direction must be a non-zero 3-vector")
    sun = sun / np.linalg.norm(sun)
    cover = max(cloud_cover, OVERCAST_COVER) if weather == "overcast" else cloud_cover
    clouds = _noise(rng, 512, 512, beta=3.0) + 0.15 * _noise(rng, 512, 512, beta=2.0)
    dirs = face_directions(size)
    image = np.zeros((GRIDSIZE[0] * size, GRIDSIZE[1] * size, 3), np.uint8)
    up_sum = up_w = 0.0
    for k, ch in enumerate(GRIDLAYOUT):
        if ch == ".":
            continue
        d = dirs[ch]
        lin = _radiance(d, sun, weather, cover, clouds, sun_tint)
        r, c = divmod(k, GRIDSIZE[1])
        image[r * size:(r + 1) * size, c * size:(c + 1) * size] = np.round(
            _srgb(lin) * 255.0).astype(np.uint8)
        # cosine-weighted irradiance of the upper hemisphere (texel solid angle ~ 1/|v|^3)
        lum = np.clip(lin, 0, 1) @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        cos = np.clip(d[..., 2], 0.0, None)
        sa = np.abs(d).max(-1) ** 3  # d is unit; dA / r^2 * cos -> (max component)^3
        up_sum += float((lum * cos * sa).sum())
        up_w += float((cos * sa).sum())
    return Sky(image, weather, float(cover), up_sum / max(up_w, 1e-12))


def ibl_intensity(sky: Sky, reference: Sky | None = None,
                  reference_intensity: float = 6000.0) -> float:
    """Image-light intensity for ``sky`` that gives the irradiance ``reference`` had at
    ``reference_intensity`` (default: a clear sky at the tuned look's 6000)."""
    ref = reference.irradiance if reference is not None else _CLEAR_IRRADIANCE
    return float(reference_intensity * ref / max(sky.irradiance, 1e-6))


#: Irradiance of sky_texture("clear", sun 45 deg up, cover 0.15): the tuned look's sky level.
_CLEAR_IRRADIANCE = 0.42


def attach(spec: mujoco.MjSpec, sky: Sky, name: str = "sky") -> None:
    """Make ``sky`` the spec's skybox texture ``name`` (replacing a texture of that name) and
    the source of every image light that refers to it."""
    old = spec.texture(name)
    if old is not None:
        spec.delete(old)
    # A PNG asset, not raw pixels: MuJoCo reads a cube's grid layout from an image file only.
    file = f"{name}.png"
    spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, file=file,
                     gridsize=list(GRIDSIZE), gridlayout=GRIDLAYOUT,
                     colorspace=mujoco.mjtColorSpace.mjCOLORSPACE_SRGB)
    spec.assets = {**dict(spec.assets), file: png(sky.image)}
