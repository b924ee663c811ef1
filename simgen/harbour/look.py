"""The physically based look of the harbour for the Filament renderer: light, sky, weather.

:class:`LookConfig` holds what a dataset can vary (weather, haze, cloud cover, exposure, the
container palette); :func:`apply_look` turns it into MJCF: sRGB textures, metallic/roughness
materials (``simgen/scenes/materials.json``), a photometric sun (the shadow-casting
directional light, ``intensity`` in lux), the sky as an image-based light, PCF shadows,
screen-space ambient occlusion, homogeneous fog for aerial perspective and the
``pbr_neutral`` tone mapper. The sun's direction is the scene's
(:class:`~simgen.harbour.config.SceneConfig`), so both renderers cast the same shadows;
:func:`sun_from_hour` derives it from a time of day.

Measured choices (MuJoCo 4.0.1 on lavapipe, see the README's realism section):

- fog: Filament's fog floor is relative to the camera, so a height fog with its default
  falloff is opaque below a drone; a falloff of 0.001 /m makes it homogeneous, density is then
  extinction per metre (0.0012: ~6 % at 50 m, ~30 % at 300 m);
- shadows: ``pcf``; ``pcss`` (soft contact-hardening) costs 4x the whole frame on a CPU;
- tone mapping: ``pbr_neutral`` at +0.3 EV keeps the 5th-95th luminance percentiles at
  0.12-0.80 on a clear day; ACES came out dull, filmic washed out.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from simgen.core.flags import setting
from simgen.harbour.config import SUN_DIFFUSE, SceneConfig, SceneConfigError
from simgen.harbour.layout import sun_direction
from simgen.harbour.materials import ATLAS_MATERIALS, GROUND_MATERIALS
from simgen.harbour.textures import texture_image

WEATHERS: tuple[str, ...] = ("clear", "haze", "overcast")
#: The help group of the look's flags (and ``--renderer``'s).
LOOK_GROUP = "renderer and look"
#: Filament's vignette midpoint that gives a mild lens fall-off: corner / centre brightness
#: 0.82 at 4:3 (tests/test_look_camera.py measures it; the issue asks for 0.75-0.9).
VIGNETTE_MIDPOINT = 0.82
#: The model's custom numeric that carries the bloom strength to the renderer. Filament's own
#: bloom (``filament.bloom.*``, even at 3 levels) cost +31 % per frame on lavapipe; the glare
#: of :func:`bloom`, on the read-back RGB, costs about 2 %.
BLOOM_FLAG = "simgen.bloom.strength"
#: What a Filament shard's RGB bytes depend on beyond its settings (attr ``render``, compared on
#: ``--resume``): 1 up to simgen 0.1.0 (recorded as absent); 2 since 0.2.0, the flat land and
#: sea out of the shadow maps (the same depth and ids; 0.01 % of the RGB values move by more
#: than 8 levels), so a dataset begun by 0.1.0 is not finished with other bytes; 3: the
#: light with a colour (sun and sky from the sun's elevation, metered exposure, overcast
#: without fog) and dielectric container paint; 4: the world past the fence (roads, depot,
#: sidings, warehouses, city blocks and a skyline); 5: used yard ground (stained footprints,
#: worn markings, hatched zones under the quay cranes, painted car bays, empties spread along
#: the blocks), machinery (RTG bogies, cabs and engine houses, quay-crane machinery houses and
#: stays, empty handlers, straddle carriers) and water (waves, glitter and the sky's
#: reflection, foam and wakes, hulls off the quay wall); 6: the land's seams (hinterland 1 mm
#: and roads 2 mm below the apron and pavement, the skirts of a shared edge apart: no pixel two
#: land meshes share at one depth, whose depth, class and colour the draw order chose); 7: a
#: fixed draw order (the renderables' material instances made in geom order and kept across
#: the frame's two render calls: simgen.render.filament, *Draw order*), which redraws the
#: noise of the lit colour (PSNR about 49 dB against revision 6; depth and ids the same bar
#: the ties the draw order decided).
LOOK_REVISION = 7
#: Bloom: sRGB level above which a pixel glows, the glow's scale (pixels per step of the
#: quarter-resolution blur) and its passes.
BLOOM_THRESHOLD, BLOOM_DOWNSAMPLE, BLOOM_PASSES = 0.78, 4, 3
#: The camera chain's ranges (LookConfig validates against them; --randomize stays inside).
GRADE_RANGES: dict[str, tuple[float, float]] = {
    "temperature": (-0.5, 0.5), "contrast": (0.8, 1.2), "saturation": (0.6, 1.3),
    "vignette": (0.3, 1.0), "bloom": (0.0, 0.3)}

#: Per weather: sun illuminance (lux on a surface facing the sun), sky light intensity, fog
#: density (1/m), fog colour (linear RGB), cloud cover (0..1), exposure (EV) and the sky's
#: zenith and horizon colours (linear RGB of the gradient sky); then the camera chain:
#: white balance (``temperature``, -1 cool .. 1 warm), ``contrast`` and ``saturation``
#: (1 = neutral), the vignette's midpoint (Filament's, 0..1: lower darkens more of the frame)
#: and the bloom strength (0..1).
WEATHER_DEFAULTS: dict[str, dict] = {
    "clear": dict(sun_lux=110000.0, sky_lux=8000.0, fog=0.0012, fog_rgb=(0.75, 0.80, 0.88),
                  clouds=0.15, exposure=0.3, zenith=(0.42, 0.62, 0.86),
                  horizon=(0.80, 0.85, 0.90), temperature=0.06, contrast=1.04,
                  saturation=0.92, vignette=VIGNETTE_MIDPOINT, bloom=0.05),
    "haze": dict(sun_lux=60000.0, sky_lux=10000.0, fog=0.0030, fog_rgb=(0.82, 0.82, 0.80),
                 clouds=0.35, exposure=0.4, zenith=(0.58, 0.66, 0.76),
                 horizon=(0.86, 0.85, 0.82), temperature=0.03, contrast=0.96,
                 saturation=0.88, vignette=VIGNETTE_MIDPOINT, bloom=0.08),
    # overcast: flat diffuse light under a high deck with far visibility (not fog: haze is
    # its own weather), so less extinction than a clear day's and colours that hold
    "overcast": dict(sun_lux=12000.0, sky_lux=26000.0, fog=0.0006, fog_rgb=(0.74, 0.76, 0.79),
                     clouds=1.0, exposure=0.0, zenith=(0.62, 0.65, 0.70),
                     horizon=(0.82, 0.83, 0.85), temperature=-0.03, contrast=1.04,
                     saturation=0.98, vignette=VIGNETTE_MIDPOINT, bloom=0.03),
}
#: Where the harbour lies, for :func:`sun_from_hour`: a North Sea port at midsummer.
LATITUDE_DEG = 51.9
DAY_OF_YEAR = 172
#: Random streams of the maps and the sky, apart from every other use of the seed.
PBR_STREAM, SKY_STREAM = 0x9B2, 0x5C7
#: The filament.* flags every look sets (values measured, see the module docstring).
FIXED_FLAGS: dict[str, float | str] = {
    "filament.shadows.type": "pcf",
    "filament.shadows.map_size": 2048.0,
    "filament.ao.enabled": 1.0,
    "filament.ao.quality": "medium",
    "filament.cg.tone_mapping": "pbr_neutral",
    "filament.fog.enabled": 1.0,
    "filament.fog.height_falloff": 0.001,
    "filament.fog.height": 0.0,
}


class LookError(SceneConfigError):
    """A look value out of range: the message names it and the valid range; ``field`` is the
    setting (``weather``, ``exposure``, ``haze``, ``cloud_cover``, ``palette_shift``,
    ``time_of_day``), so a command line can name its flag."""

    def __init__(self, message: str, field: str) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class LookConfig:
    """What a dataset's look can vary; None takes the weather's default.

    Attributes:
        weather: ``clear``, ``haze`` or ``overcast``.
        exposure: exposure compensation, EV (stops).
        haze: fog extinction per metre (aerial perspective).
        cloud_cover: 0 (clear sky) .. 1 (overcast).
        palette_shift: rotates the container paint palette (domain randomisation).
        temperature, contrast, saturation: Filament colour grading (white balance -1..1,
            1 = neutral contrast and saturation).
        vignette: the vignette's midpoint (0..1; lower darkens more of the frame).
        bloom: bloom strength (0..1; glare around bright surfaces).
    """

    weather: str = setting("clear", "sky, sun and haze of the Filament look",
                           group=LOOK_GROUP, choices=WEATHERS)
    exposure: float | None = setting(None, "exposure compensation of the Filament look, stops "
                                     "(default: the weather's)", group=LOOK_GROUP,
                                     metavar="EV", type=float)
    haze: float | None = setting(None, "fog extinction per metre (default: the weather's, "
                                 "0.0012 clear)", group=LOOK_GROUP, metavar="PER_M", type=float)
    cloud_cover: float | None = setting(None, cli=False)
    palette_shift: int = setting(0, cli=False)
    temperature: float | None = setting(None, cli=False)
    contrast: float | None = setting(None, cli=False)
    saturation: float | None = setting(None, cli=False)
    vignette: float | None = setting(None, cli=False)
    bloom: float | None = setting(None, cli=False)

    def __post_init__(self) -> None:
        if self.weather not in WEATHERS:
            raise LookError(f"weather {self.weather!r} is not one of: {', '.join(WEATHERS)}",
                            field="weather")
        if self.exposure is not None and not -4.0 <= self.exposure <= 4.0:
            raise LookError(f"exposure {self.exposure} is outside -4..4 EV", field="exposure")
        if self.haze is not None and not 0.0 <= self.haze <= 0.02:
            raise LookError(f"haze {self.haze} is outside 0..0.02 per metre", field="haze")
        if self.cloud_cover is not None and not 0.0 <= self.cloud_cover <= 1.0:
            raise LookError(f"cloud cover {self.cloud_cover} is outside 0..1", field="cloud_cover")
        if isinstance(self.palette_shift, bool) or not isinstance(self.palette_shift, int) \
                or self.palette_shift < 0:
            raise LookError(f"palette shift {self.palette_shift!r} must be an integer >= 0",
                            field="palette_shift")
        for name, (lo, hi) in GRADE_RANGES.items():
            value = getattr(self, name)
            if value is not None and not lo <= value <= hi:
                raise LookError(f"{name} {value} is outside {lo:g}..{hi:g}", field=name)

    def resolved(self) -> dict:
        """Every parameter of the look, the weather's defaults filled in."""
        d = dict(WEATHER_DEFAULTS[self.weather])
        for field, key in (("exposure", "exposure"), ("haze", "fog"), ("cloud_cover", "clouds"),
                           *((name, name) for name in GRADE_RANGES)):
            if getattr(self, field) is not None:
                d[key] = getattr(self, field)
        return d

    def to_json(self) -> dict:
        """The settings and their resolved values (stored in every shard)."""
        return {**dataclasses.asdict(self), "resolved": self.resolved()}


def sun_from_hour(hour: float, latitude_deg: float = LATITUDE_DEG,
                  day_of_year: int = DAY_OF_YEAR) -> tuple[float, float]:
    """The sun's (elevation, azimuth) in degrees at local solar time ``hour``.

    Azimuth in the harbour's convention (counter-clockwise from +x; +x is east along the
    quay, +y north, inland; the sea is to the south). Declination from Cooper's formula,
    elevation and azimuth from the hour angle (no refraction).

    Raises:
        LookError: the sun is lower than 10 degrees then (the shadows' range); names the
            hours that work on that day.
    """
    if not 0.0 <= hour <= 24.0:
        raise LookError(f"time of day {hour} is outside 0..24 hours", field="time_of_day")
    decl = math.radians(23.44) * math.sin(2 * math.pi * (284 + day_of_year) / 365)
    lat = math.radians(latitude_deg)
    h = math.radians(15.0 * (hour - 12.0))  # hour angle, positive in the afternoon
    sin_el = math.sin(lat) * math.sin(decl) + math.cos(lat) * math.cos(decl) * math.cos(h)
    elevation = math.degrees(math.asin(max(-1.0, min(1.0, sin_el))))
    # Compass azimuth (clockwise from north), then the harbour's counter-clockwise from east.
    compass = math.degrees(math.atan2(math.sin(h), math.cos(h) * math.sin(lat)
                                      - math.tan(decl) * math.cos(lat))) + 180.0
    azimuth = (90.0 - compass) % 360.0
    if elevation < 10.0:
        hours = [x / 4 for x in range(97)]
        ok = [x for x in hours if _elevation(x, lat, decl) >= 10.0]
        raise LookError(f"time of day {hour:g} h puts the sun {elevation:.1f} deg high; the "
                        f"scene needs >= 10 deg: {ok[0]:g} to {ok[-1]:g} h at this harbour",
                        field="time_of_day")
    return elevation, azimuth


#: Optical depth per unit air mass at the wavelengths that stand for R, G, B (610, 550, 465
#: nm): Rayleigh scattering 0.008735 lambda^-4.08 (lambda in um) plus aerosol (Angstrom
#: turbidity 0.13, a port's summer air, exponent 1.3), for :func:`sun_tint`.
_SUN_LAMBDA_UM = np.array([0.610, 0.550, 0.465])
_SUN_TAU = 0.008735 * _SUN_LAMBDA_UM ** -4.08 + 0.13 * _SUN_LAMBDA_UM ** -1.3
#: The elevation whose sunlight the look was tuned with (noon at the harbour, ~62 deg).
SUN_REFERENCE_ELEVATION = 60.0


def air_mass(elevation_deg: float) -> float:
    """Relative optical air mass towards a sun ``elevation_deg`` high (Kasten and Young,
    1989: 1 at the zenith, ~2 at 30 deg, ~4 at 14 deg)."""
    el = max(float(elevation_deg), 0.0)
    return 1.0 / (math.sin(math.radians(el)) + 0.50572 * (el + 6.07995) ** -1.6364)


def sun_tint(elevation_deg: float) -> np.ndarray:
    """(3,) linear RGB factor of direct sunlight at ``elevation_deg`` relative to the sun at
    SUN_REFERENCE_ELEVATION: the solar beam attenuated along the air mass (Beer-Lambert,
    :data:`_SUN_TAU`), scaled to unit Rec. 709 luminance, so a low sun is warm (at 14 deg
    R/B is ~1.9x noon's, about 4,000 K) and the exposure stays the look's."""
    dm = air_mass(elevation_deg) - air_mass(SUN_REFERENCE_ELEVATION)
    t = np.exp(-_SUN_TAU * dm)
    return t / float(t @ np.array([0.2126, 0.7152, 0.0722]))


def sky_light_scale(elevation_deg: float, weather: str) -> float:
    """The clear sky's light relative to its level at SUN_REFERENCE_ELEVATION: the diffuse
    irradiance of a cloudless sky falls with the sun, about as sqrt(sin(elevation)) (half of
    noon's at 14 deg); an overcast sky's light comes through the deck whatever the sun."""
    if weather == "overcast":
        return 1.0
    ref = math.sin(math.radians(SUN_REFERENCE_ELEVATION))
    return math.sqrt(max(math.sin(math.radians(elevation_deg)), 0.0) / ref)


#: How much of the fall in light a low sun brings the camera's metering makes up (an
#: evening photo is darker than a noon one, but by less than the light).
METERING = 0.5


def metered_ev(resolved: dict, elevation_deg: float, weather: str) -> float:
    """Exposure (EV) the camera's metering adds for a sun ``elevation_deg`` high: METERING
    of log2 of the fall in horizontal illuminance (sun and sky) from the reference sun."""
    def lux(el: float) -> float:
        sun = resolved["sun_lux"] * max(math.sin(math.radians(el)), 0.0)
        return sun + resolved["sky_lux"] * sky_light_scale(el, weather)
    return METERING * math.log2(lux(SUN_REFERENCE_ELEVATION) / max(lux(elevation_deg), 1.0))


def _elevation(hour: float, lat: float, decl: float) -> float:
    h = math.radians(15.0 * (hour - 12.0))
    s = math.sin(lat) * math.sin(decl) + math.cos(lat) * math.cos(decl) * math.cos(h)
    return math.degrees(math.asin(max(-1.0, min(1.0, s))))


def randomized(scene: SceneConfig, look: LookConfig, rng: np.random.Generator
               ) -> tuple[SceneConfig, LookConfig]:
    """One shard's domain-randomised sun and look (``simgen render --randomize``).

    Draws the sun (elevation 20-70 deg, any azimuth), the weather, haze (x0.5..2 of the
    weather's), cloud cover, exposure (+-0.4 EV) and the camera chain (white balance +-0.08,
    contrast and saturation +-0.06, vignette midpoint +-0.03, i.e. corner/centre brightness
    0.77-0.88; bloom x0.5..1.5), from ``rng`` alone, so a shard's look depends only on the
    seed and the shard index. The container palette is not rotated: the liners' paints are
    allocated by fleet share (simgen.harbour.yard), which a rotation would break.
    """
    weather = str(rng.choice(WEATHERS, p=[0.6, 0.25, 0.15]))
    base = WEATHER_DEFAULTS[weather]
    sun = dataclasses.replace(scene, sun_elevation_deg=float(rng.uniform(20.0, 70.0)),
                              sun_azimuth_deg=float(rng.uniform(0.0, 360.0)))
    new = LookConfig(
        weather=weather,
        exposure=float(base["exposure"] + rng.uniform(-0.4, 0.4)),
        haze=float(base["fog"] * np.exp(rng.uniform(np.log(0.5), np.log(2.0)))),
        cloud_cover=float(np.clip(base["clouds"] + rng.uniform(-0.15, 0.15), 0.0, 1.0)),
        temperature=float(base["temperature"] + rng.uniform(-0.08, 0.08)),
        contrast=float(base["contrast"] + rng.uniform(-0.06, 0.06)),
        saturation=float(base["saturation"] + rng.uniform(-0.06, 0.06)),
        vignette=float(base["vignette"] + rng.uniform(-0.03, 0.03)),
        bloom=float(base["bloom"] * rng.uniform(0.5, 1.5)),
    )
    return sun, new


def _flag(spec, name: str, value) -> None:
    if isinstance(value, str):
        spec.add_text(name=name, data=value)
    else:
        spec.add_numeric(name=name, data=[float(v) for v in np.atleast_1d(value)])


def apply_look(spec, look: LookConfig, config: SceneConfig) -> None:
    """Edit the harbour's ``mujoco.MjSpec`` (built by :func:`simgen.harbour.build.build_spec`)
    in place into its physically based look: :func:`apply_materials`, then
    :func:`apply_lighting`."""
    apply_materials(spec, config)
    apply_lighting(spec, look, config)


def apply_materials(spec, config: SceneConfig) -> None:
    """The part of the look that no look setting and no sun changes (most of its cost): sRGB
    colour textures, metallic and roughness, and the normal and occlusion/roughness/metallic
    maps drawn from the seed."""
    import mujoco

    from simgen.harbour import pbr

    # Colour textures are sRGB-encoded PNGs: decoded to linear before lighting.
    for texture in spec.textures:
        if texture.type == mujoco.mjtTexture.mjTEXTURE_2D:
            texture.colorspace = mujoco.mjtColorSpace.mjCOLORSPACE_SRGB
    params = {**GROUND_MATERIALS, **{f"{k}_atlas": v for k, v in ATLAS_MATERIALS.items()}}
    for material in spec.materials:
        if material.name in params:
            material.metallic = params[material.name].metallic
            material.roughness = params[material.name].roughness
    # Normal and occlusion/roughness/metallic maps, texel-aligned with each colour texture.
    rng = np.random.default_rng([config.seed, PBR_STREAM])
    water_rng = np.random.default_rng([config.seed, PBR_STREAM, 1])  # the water's own stream
    for name in pbr.MATERIALS:
        if spec.material(name) is not None:
            albedo = texture_image(spec.texture(name))
            draw = water_rng if name in pbr.WATER_MATERIALS else rng
            pbr.attach(spec, name, pbr.material_maps(name, albedo, draw))


def apply_lighting(spec, look: LookConfig, config: SceneConfig) -> None:
    """The part of the look that its settings and the sun change: the sky, the photometric
    sun and sky light, fog and the camera chain. The classic renderer's lights stay for the
    shadow geometry; Filament reads the photometric intensities instead."""
    import mujoco

    from simgen.harbour import sky

    d = look.resolved()
    # The sun's colour from its elevation (air-mass attenuation): warm when low, as tuned at
    # noon. Under cloud the beam is diffuse light through the deck: no reddening.
    tint = sun_tint(config.sun_elevation_deg) if look.weather != "overcast" else np.ones(3)
    # The sky: a procedural cube with sun glow and clouds, the skybox and the sky light.
    sky_image = sky.sky_texture(look.weather, sun_direction(config), d["clouds"],
                                np.random.default_rng([config.seed, SKY_STREAM]),
                                sun_tint=tint)
    sky.attach(spec, sky_image)
    sun = spec.light("sun")
    sun.intensity = d["sun_lux"]
    sun.diffuse = (np.asarray(SUN_DIFFUSE) * tint).tolist()
    sun.bulbradius = 0.0
    # The classic renderer's shadowless fill light stands in for the sky; here the sky is a
    # light of its own (image-based, from the sky texture).
    spec.light("sky").active = False
    intensity = sky.ibl_intensity(sky_image, reference_intensity=d["sky_lux"]
                                  * sky_light_scale(config.sun_elevation_deg, look.weather))
    spec.worldbody.add_light(name="sky_ibl", type=mujoco.mjtLightType.mjLIGHT_IMAGE,
                             texture="sky", castshadow=False, intensity=intensity)
    for name, value in FIXED_FLAGS.items():
        _flag(spec, name, value)
    _flag(spec, "filament.cg.exposure", d["exposure"] + metered_ev(d, config.sun_elevation_deg,
                                                                    look.weather))
    _flag(spec, "filament.fog.density", d["fog"])
    _flag(spec, "filament.fog.color", d["fog_rgb"])
    # the camera chain: white balance, contrast, saturation, lens vignette, bloom
    _flag(spec, "filament.cg.temperature", d["temperature"])
    _flag(spec, "filament.cg.contrast", d["contrast"])
    _flag(spec, "filament.cg.saturation", d["saturation"])
    _flag(spec, "filament.vignette.enabled", 1.0)
    _flag(spec, "filament.vignette.midpoint", d["vignette"])
    _flag(spec, BLOOM_FLAG, d["bloom"])  # applied to RGB by simgen.render.filament (bloom())


def _box_blur(x: np.ndarray, axis: int) -> np.ndarray:
    """3-tap box blur along ``axis``, edges repeated."""
    pad = [(0, 0)] * x.ndim
    pad[axis] = (1, 1)
    p = np.pad(x, pad, mode="edge")
    n = x.shape[axis]
    take = [slice(None)] * x.ndim
    parts = []
    for k in range(3):
        take[axis] = slice(k, k + n)
        parts.append(p[tuple(take)])
    return (parts[0] + parts[1] + parts[2]) / 3.0


def bloom(rgb: np.ndarray, strength: float) -> np.ndarray:
    """Glare around bright surfaces (white boxes, glints, the sun-lit sky), like a lens's.

    The part of each pixel above BLOOM_THRESHOLD, at quarter resolution, blurred (three box
    passes per axis, ~a Gaussian of 1.4 quarter-pixels), upsampled and added back with
    weight ``strength``. Deterministic; labels never see it.

    Args:
        rgb: (N, H, W, 3) uint8 sRGB.
        strength: 0 (none) .. 1; the looks use 0.03-0.08.

    Returns:
        (N, H, W, 3) uint8.
    """
    if strength <= 0.0:
        return rgb
    f = BLOOM_DOWNSAMPLE
    n, h, w, _ = rgb.shape
    hh, ww = h // f * f, w // f * f
    if hh == 0 or ww == 0:
        return rgb
    sums = rgb[:, :hh, :ww].reshape(n, hh // f, f, ww // f, f, 3).sum(axis=(2, 4),
                                                                     dtype=np.uint16)
    small = sums.astype(np.float32) / (255.0 * f * f)  # (N, H/f, W/f, 3), 0..1
    glow = np.clip(small - BLOOM_THRESHOLD, 0.0, None) / (1.0 - BLOOM_THRESHOLD)
    if not glow.any():
        return rgb
    for axis in (1, 2):
        for _ in range(BLOOM_PASSES):
            glow = _box_blur(glow, axis)
    add = np.round((255.0 * strength) * glow).astype(np.uint16)  # integer work at full size
    out = rgb.astype(np.uint16)
    out[:, :hh, :ww] += np.repeat(np.repeat(add, f, axis=1), f, axis=2)
    return np.minimum(out, 255).astype(np.uint8)
