"""Tests of simgen/harbour/pbr.py (normal + ORM maps) and simgen/harbour/sky.py (cube sky)."""

from __future__ import annotations

import numpy as np
import pytest

from simgen.harbour.config import STRIP_LEN, TEXTURE_CELL
from simgen.harbour.materials import _STRIP_COLUMNS, container_strip
from simgen.harbour.pbr import decode_normal, material_maps, normal_from_height, water_normal
from simgen.harbour.sky import GRIDLAYOUT, face_directions, sky_texture
from simgen.harbour.textures import pavement_texture, road_texture

SUN = np.array([-0.4, 0.5, -0.77])  # light travels down; the sun is up at -SUN


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


@pytest.fixture(scope="module")
def strip() -> np.ndarray:
    return container_strip(_rng(3), np.arange(STRIP_LEN) % 4)


@pytest.fixture(scope="module")
def strip_maps(strip) -> dict[str, np.ndarray]:
    return material_maps("container_atlas", strip, _rng(4))


# ---------------------------------------------------------------------------------------------
# normal / ORM maps
# ---------------------------------------------------------------------------------------------

def test_maps_shape_dtype_match_albedo(strip, strip_maps):
    road = road_texture(_rng(1))
    for name, albedo, maps in (("container_atlas", strip, strip_maps),
                               ("road", road, material_maps("road", road, _rng(2)))):
        assert set(maps) == {"normal", "orm"}, name
        for img in maps.values():
            assert img.shape == albedo.shape and img.dtype == np.uint8, name


def test_normals_unit_length_when_decoded(strip_maps):
    n = decode_normal(strip_maps["normal"])
    length = np.linalg.norm(n, axis=-1)
    assert np.abs(length - 1).max() < 0.02  # 8-bit quantisation only
    assert (n[..., 2] > 0).all()  # all point out of the surface


def test_normal_from_height_convention():
    """R = +dh/drow, G = +dh/dcol (see the pbr module docstring); flat height -> (128,128,255)."""
    rows = np.arange(64, dtype=np.float32)[:, None].repeat(64, 1)
    ramp = np.sin(2 * np.pi * rows / 64)  # periodic ramp along rows
    n = decode_normal(normal_from_height(ramp, 4.0))
    assert n[0, 10, 0] > 0.3 and abs(n[0, 10, 1]) < 0.02  # rising along rows at row 0
    flat = normal_from_height(np.zeros((8, 8)))
    assert (flat == [128, 128, 255]).all()


def test_container_columns_follow_strip_layout(strip_maps):
    """Sides have vertical corrugation (normals tilt along columns), door ends horizontal ribs
    (tilt along rows): the maps line up with materials._STRIP_COLUMNS."""
    n = decode_normal(strip_maps["normal"])
    row = np.s_[20:100]  # inside the first container row, away from rails
    for col in ("side20", "side40"):
        c0, c1 = _STRIP_COLUMNS[col]
        tile = n[row, c0 + 10:c1 - 10]
        assert np.abs(tile[..., 1]).mean() > 2 * np.abs(tile[..., 0]).mean(), col
    c0, c1 = _STRIP_COLUMNS["door"]
    tile = n[row, c0 + 50:c0 + 78]  # between the locking bars, ribs run across
    assert np.abs(tile[..., 0]).mean() > np.abs(tile[..., 1]).mean()
    assert strip_maps["normal"].shape[0] == STRIP_LEN * TEXTURE_CELL


def test_determinism_and_seed_dependence():
    albedo = road_texture(_rng(1))
    a = material_maps("road", albedo, _rng(5))
    b = material_maps("road", albedo, _rng(5))
    c = material_maps("road", albedo, _rng(6))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["normal"], c["normal"])


def test_water_smoother_than_asphalt_and_concrete():
    water = material_maps("water", np.full((256, 256, 3), 60, np.uint8), _rng(0))
    road = material_maps("road", road_texture(_rng(1)), _rng(0))
    pave = material_maps("pavement", pavement_texture(_rng(2)), _rng(0))
    rough = {k: m["orm"][..., 1].mean() / 255 for k, m in
             (("water", water), ("road", road), ("pavement", pave))}
    assert rough["water"] < 0.35 < 0.8 < rough["road"]  # ripples under a texel: 0.2-0.3
    assert rough["pavement"] > 0.7
    assert water["orm"][..., 2].max() == 0  # water and asphalt are dielectrics


def test_water_normal_tileable():
    n = water_normal(_rng(0), 256, 160.0).astype(np.int16)
    seam = np.abs(n[0] - n[-1]).mean() + np.abs(n[:, 0] - n[:, -1]).mean()
    inner = np.abs(n[100] - n[101]).mean() + np.abs(n[:, 100] - n[:, 101]).mean()
    assert seam < 2.5 * inner + 1  # wrapping neighbours differ no more than inner ones


def test_unknown_material_names_valid_ones():
    with pytest.raises(ValueError, match="unknown material 'lava'.*water"):
        material_maps("lava", np.zeros((8, 8, 3), np.uint8), _rng(0))


# ---------------------------------------------------------------------------------------------
# sky
# ---------------------------------------------------------------------------------------------

def _lum(img: np.ndarray) -> np.ndarray:
    return (img.astype(np.float32) / 255) @ np.array([0.2126, 0.7152, 0.0722], np.float32)


def _sample(sky, direction: np.ndarray) -> float:
    """Luminance of the sky texel nearest to ``direction``."""
    size = sky.image.shape[0] // 3
    dirs = face_directions(size)
    best, where = -2.0, None
    for k, ch in enumerate(GRIDLAYOUT):
        if ch == ".":
            continue
        dot = dirs[ch] @ (direction / np.linalg.norm(direction))
        i = np.unravel_index(np.argmax(dot), dot.shape)
        if dot[i] > best:
            r, c = divmod(k, 4)
            best, where = dot[i], (r * size + i[0], c * size + i[1])
    return float(_lum(sky.image[where]))


def test_face_directions_cover_the_sphere():
    dirs = face_directions(8)
    centres = {k: v[4, 4] for k, v in dirs.items()}
    assert np.argmax(centres["U"]) == 2 and centres["U"][2] > 0.9
    assert centres["D"][2] < -0.9 and centres["R"][0] > 0.9 and centres["B"][1] > 0.9


def test_clear_sky_brighter_at_horizon_than_zenith_away_from_sun():
    sky = sky_texture("clear", SUN, 0.0, _rng(0), size=32)
    away = np.array([SUN[0], SUN[1], 0.0])  # azimuth opposite the sun (which is at -SUN)
    assert _sample(sky, away + [0, 0, 0.05]) > _sample(sky, np.array([0, 0, 1.0]))
    assert _sample(sky, -SUN) > 0.95  # the sun disk saturates


def test_overcast_zenith_brighter_and_no_sun_disk():
    sky = sky_texture("overcast", SUN, 0.3, _rng(0), size=32)
    assert sky.cloud_cover >= 0.9
    assert _sample(sky, np.array([0, 0, 1.0])) > _sample(sky, np.array([1.0, 0, 0.05]))
    assert _lum(sky.image).max() < 0.9  # nothing near white: no disk
    near_sun = _sample(sky, -SUN)
    assert near_sun < 1.2 * _sample(sky, np.array([SUN[0], SUN[1], -SUN[2]]))


def test_sky_shape_determinism_and_cover():
    a = sky_texture("haze", SUN, 0.5, _rng(1), size=16)
    b = sky_texture("haze", SUN, 0.5, _rng(1), size=16)
    c = sky_texture("haze", SUN, 0.5, _rng(2), size=16)
    assert a.image.shape == (48, 64, 3) and a.image.dtype == np.uint8
    assert np.array_equal(a.image, b.image) and not np.array_equal(a.image, c.image)
    with pytest.raises(ValueError, match="unknown weather 'fog'.*clear"):
        sky_texture("fog", SUN, 0.5, _rng(0))
