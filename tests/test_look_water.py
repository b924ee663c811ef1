"""Water and ships read as a harbour photo: a physically based water material (sun glint, the
sky's Fresnel reflection at grazing angles), a sea texture that shows no repeat, foam along
the hulls and the quay wall, wakes behind the tugs under way, and berthed hulls that float
clear of the quay with water between them and the fenders.

The render tests draw one Filament frame of seed 0 (480 x 640, the default clear look, sun at
50 deg elevation, azimuth 225) from hand-placed cameras, one per check.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from simgen.core.conventions import CLASS_INDEX, backproject
from simgen.harbour import SceneConfig
from simgen.harbour.config import WATER_Z
from simgen.harbour.geometry import (
    KELVIN_ANGLE,
    SEA_UV_CELL,
    SEA_WARP_U,
    SEA_WARP_V,
    add_clutter,
    add_ship,
    foam_mesh,
    hull_outline,
    sea_mesh,
    sea_uv,
)
from simgen.harbour.layout import BERTH_GAP, SHIP_DECK_Z, plan_layout, ship_frame, under_way
from simgen.harbour.mesh import MeshBuilder, Tile
from simgen.harbour.pbr import WATER_ROUGHNESS, material_maps
from simgen.harbour.textures import (
    FOAM_MARGIN_ROWS,
    FOAM_ROWS,
    FOAM_STRIP_M,
    TILE_M,
    WATER_RGB,
    foam_texture,
    foam_v,
    water_texture,
)
from simgen.render.backend import filament_problem

SEEDS = (0, 1, 2, 3, 4)
H, W = 480, 640
LUMA = np.array([0.2126, 0.7152, 0.0722])
#: Open water between a berthed hull's side and the quay's fender line (0.9 m proud of the
#: wall), metres, at least.
MIN_WATER_TO_FENDERS = 3.5
#: Correlation of the sea's brightness with itself one water tile (TILE_M["water"]) away,
#: along x, y or a diagonal: at most this. The texture laid straight (x / 160 m) correlates
#: at 1.0 in texture space and at 0.29 and 0.40 in the renders from 20 and 60 m; warped at
#: 0.00-0.01 and 0.08-0.09.
MAX_REPEAT_CORRELATION = 0.2


def _luma(rgb: np.ndarray) -> np.ndarray:
    return rgb.astype(np.float64) @ LUMA


def _look_pose(position, yaw_deg: float, pitch_deg: float) -> np.ndarray:
    from simgen.formations import _look_pose

    return _look_pose(np.asarray(position, np.float64), math.radians(yaw_deg),
                      math.radians(pitch_deg))


# ---------------------------------------------------------------------------------------------
# geometry and textures (no renderer)
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", SEEDS)
def test_berthed_hulls_float_clear_of_the_quay(seed):
    """Every berthed hull's quay-side face stands BERTH_GAP off the wall, >= 3.5 m of water
    to the fenders; its waterline lies below the quay top and the hull reaches under it."""
    lay = plan_layout(SceneConfig(seed=seed))
    fenders = MeshBuilder()
    add_clutter(fenders, lay, _AnyTile())
    fender_face = min(float(np.concatenate(fenders.polygons())[:, 1].min()), 0.0)
    berthed = [s for s in lay.ships if not under_way(s)]
    assert berthed
    for ship in berthed:
        mb = MeshBuilder()
        add_ship(mb, ship, _AnyTile())
        verts = np.concatenate(mb.polygons())
        hull = verts[verts[:, 2] <= SHIP_DECK_Z + 1e-9]  # the hull, below its deck edge
        assert hull[:, 1].max() == pytest.approx(-BERTH_GAP)
        assert fender_face - hull[:, 1].max() >= MIN_WATER_TO_FENDERS
        assert hull[:, 2].min() < WATER_Z < 0.0  # floats: its waterline under the quay top
        # the hull's quay side is straight along the quay for most of its length
        rot, origin = ship_frame(ship)
        side = hull_outline(ship) @ rot[:2, :2].T + origin[:2]
        near = side[np.isclose(side[:, 1], -BERTH_GAP)]
        assert np.ptp(near[:, 0]) > 0.5 * ship.length


class _AnyTile(dict):
    """Tiles for any key: the whole texture (only the geometry matters here)."""

    def __missing__(self, key: str) -> Tile:
        return Tile(0.0, 0.0, 1.0, 1.0)


def test_sea_texcoords_follow_the_warp_without_folds():
    mesh = sea_mesh()
    verts, _, uvs, _ = mesh.arrays()
    np.testing.assert_allclose(uvs, sea_uv(verts[:, 0], verts[:, 1]), atol=1e-9)
    assert np.allclose(verts[:, 2], WATER_Z) and verts[:, 1].max() == 0.0
    # the warp's Jacobian stays near the identity: waves stretch a little, never fold
    x, y = np.meshgrid(np.arange(-1200.0, 1200.0, 5.0), np.arange(-1200.0, 0.0, 5.0))
    e = 0.01
    tile = TILE_M["water"]
    du_dx = (sea_uv(x + e, y) - sea_uv(x - e, y)) * tile / (2 * e)
    du_dy = (sea_uv(x, y + e) - sea_uv(x, y - e)) * tile / (2 * e)
    det = du_dx[..., 0] * du_dy[..., 1] - du_dx[..., 1] * du_dy[..., 0]
    assert 0.45 < det.min() and det.max() < 1.7  # area stretch, never a fold (det <= 0)
    slope = np.sqrt((du_dx[..., 0] - 1) ** 2 + du_dx[..., 1] ** 2 + du_dy[..., 0] ** 2
                    + (du_dy[..., 1] - 1) ** 2)
    assert slope.max() < 0.5
    shortest = min(t[1] for t in SEA_WARP_U + SEA_WARP_V)
    assert SEA_UV_CELL <= shortest / 3.5


def _sample(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Nearest texel of a repeating (H, W) texture at texcoords uv (..., 2), row 0 at v = 0."""
    h, w = texture.shape
    rows = np.floor((uv[..., 1] % 1.0) * h).astype(int) % h
    cols = np.floor((uv[..., 0] % 1.0) * w).astype(int) % w
    return texture[rows, cols]


def _repeat_correlation(field: np.ndarray, lag: int,
                        lags: tuple[tuple[int, int], ...] = ((0, 1), (1, 0), (1, 1), (1, -1))
                        ) -> float:
    """Largest correlation of a (H, W) field with itself shifted by ``lag`` cells times each
    of ``lags`` (rows, columns), after removing its broad trend (a 15-cell box mean); NaN
    cells (nothing seen) are left out."""
    from scipy.ndimage import uniform_filter

    seen = np.isfinite(field)
    values = np.where(seen, field, 0.0)
    trend = uniform_filter(values, 15, mode="nearest") / np.maximum(
        uniform_filter(seen.astype(float), 15, mode="nearest"), 1e-9)
    f = np.where(seen, field - trend, np.nan)
    h, w = f.shape
    out = []
    for di, dj in lags:
        di, dj = di * lag, dj * lag
        a = f[max(0, -di):h - max(0, di), max(0, -dj):w - max(0, dj)]
        b = f[max(0, di):h + min(0, di), max(0, dj):w + min(0, dj)]
        ok = np.isfinite(a) & np.isfinite(b)
        out.append(np.corrcoef(a[ok], b[ok])[0, 1] if ok.sum() > 1000 else -1.0)
    return float(max(out))


def test_the_sea_texture_shows_no_repeat_at_its_tile():
    """The water's albedo and wave normals sampled through the sea's texcoords over a
    480 m square: uncorrelated with themselves one tile away (an untouched x / 160 m mapping:
    1.0), while neighbours 1 m apart stay alike (the texture is there)."""
    rng = np.random.default_rng(5)
    albedo = _luma(water_texture(rng))
    normal = material_maps("water", water_texture(rng), rng)["normal"][..., 0].astype(float)
    x, y = np.meshgrid(np.arange(-240.0, 240.0, 1.0), np.arange(-560.0, -80.0, 1.0))
    lag = int(TILE_M["water"])
    for texture in (albedo, normal):
        warped = _sample(texture, sea_uv(x, y))
        plain = _sample(texture, np.stack([x, y], -1) / TILE_M["water"])
        assert _repeat_correlation(plain, lag) > 0.95
        assert _repeat_correlation(warped, lag) < MAX_REPEAT_CORRELATION
        assert _repeat_correlation(warped, 1) > 0.3


@pytest.mark.parametrize("seed", SEEDS)
def test_every_tug_under_way_draws_a_wake_astern_on_the_water(seed):
    lay = plan_layout(SceneConfig(seed=seed))
    tugs = [s for s in lay.ships if under_way(s)]
    assert tugs
    polys = foam_mesh(lay).polygons()
    wakes = [p for p in polys if p[0, 2] > WATER_Z + 0.07]  # the trails (WAKE_TRAIL_DZ)
    assert len(wakes) == len(tugs)
    for tug, trail in zip(tugs, wakes, strict=True):
        rot, origin = ship_frame(tug)
        local = (trail[:, :2] - origin[:2]) @ rot[:2, :2]  # into the tug's frame
        assert local[:, 0].max() < -tug.length / 2 + 1.5  # all of it astern
        assert trail[:, 1].max() < -BERTH_GAP  # on the water, clear of the quay
    arms = [p for p in polys if abs(p[0, 2] - (WATER_Z + 0.045)) < 1e-9]
    assert len(arms) == 2 * len(tugs)
    heading = [rot[:2, 0] for rot, _ in (ship_frame(t) for t in tugs)]
    for k, arm in enumerate(arms):
        d = arm[1, :2] - arm[0, :2]
        off_track = math.acos(-(d @ heading[k // 2]) / np.linalg.norm(d))
        assert off_track == pytest.approx(KELVIN_ANGLE, abs=0.05)


def test_foam_texture_wash_at_the_edge_wakes_astern_water_outside():
    foam = foam_texture(np.random.default_rng(1))
    assert foam.shape == (len(FOAM_STRIP_M) * FOAM_ROWS, 1024, 3)
    y = _luma(foam)
    water = float(np.asarray(WATER_RGB) @ LUMA)
    rows = lambda v: slice(round(v[0] * len(y)), round(v[1] * len(y)))  # noqa: E731
    wash = y[rows(foam_v("wash"))]
    assert wash[:8].mean() > water + 80  # the white line where wavelets break on the hull
    assert abs(wash[-20:].mean() - water) < 6  # open water at the strip's outer edge
    for strip in ("trail", "arm"):
        wake = y[rows(foam_v(strip))]
        centre = wake[len(wake) // 2 - 6:len(wake) // 2 + 6]
        assert centre[:, :100].mean() > centre[:, -100:].mean() + 40  # white at the boat
        # open water at its edges, and filtering at drone range (8 rows) stays in its rows
        for edge in (wake[:4], wake[-4:]):
            assert abs(edge.mean() - water) < 3
        k = list(FOAM_STRIP_M).index(strip) * FOAM_ROWS
        assert np.abs(y[k:k + FOAM_ROWS][:FOAM_MARGIN_ROWS] - water).max() < 12


def test_water_is_a_smooth_dielectric():
    maps = material_maps("water", water_texture(np.random.default_rng(0)),
                         np.random.default_rng(0))
    rough = maps["orm"][..., 1] / 255.0
    assert maps["orm"][..., 2].max() == 0  # no metal
    assert 0.15 < np.median(rough) < 0.45 and rough.min() > 0.1
    assert abs(np.median(rough) - WATER_ROUGHNESS) < 0.05
    n = maps["normal"].astype(np.float64) / 255.0 * 2.0 - 1.0
    slope = np.hypot(n[..., 0], n[..., 1]) / n[..., 2]
    assert 0.04 < np.sqrt(np.mean(slope ** 2) / 2) < 0.12  # per axis, a light wind sea


# ---------------------------------------------------------------------------------------------
# real renders
# ---------------------------------------------------------------------------------------------

def _views(lay) -> dict[str, np.ndarray]:
    """Camera poses (OpenCV, camera-to-world) of the render checks."""
    sun_el, sun_az = 50.0, 225.0  # SceneConfig's defaults
    views = {
        # over open water, looking down at the sun's mirror point / away from the sun
        "sunward": _look_pose((60.0, -250.0, 40.0), sun_az, sun_el),
        "antisun": _look_pose((60.0, -250.0, 40.0), sun_az - 180.0, sun_el),
        # the same water 50-75 m away at grazing incidence (4 m up) and near the vertical
        "grazing": _look_pose((420.0, -300.0, 4.0), sun_az - 180.0 + 60.0, 4.0),
        "steep": _look_pose((420.0, -300.0, 62.0), sun_az - 180.0 + 60.0, 89.9),
        # the sea from 20 and 60 m, obliquely, away from the sun and the tugs
        "sea20": _look_pose((420.0, -220.0, 20.0), -45.0, 35.0),
        "sea60": _look_pose((420.0, -220.0, 60.0), -45.0, 35.0),
    }
    for k, ship in enumerate(s for s in lay.ships if not under_way(s)):
        views[f"gap{k}"] = _look_pose((ship.x - 0.1 * ship.length, -BERTH_GAP / 2, 40.0),
                                      90.0, 89.9)
    return views


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """{view: (rgb, depth, seg, world points)} of one Filament frame of seed 0."""
    if filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    from simgen.formations import FormationConfig
    from simgen.harbour.look import LookConfig
    from simgen.render import FrameSource, RenderPlan

    lay = plan_layout(SceneConfig(seed=0))
    views = _views(lay)
    plan = RenderPlan(FormationConfig(formation="pose", frames=2, height=H, width=W, seed=0,
                                      cameras=len(views)), 2, tmp_path_factory.mktemp("water"),
                      renderer="filament", look=LookConfig())
    source = FrameSource(plan)
    try:
        source.poses[0] = np.stack(list(views.values()))
        poses = source.set_frame(0)
        rgb, depth, seg = source.renderer.render(source.data)
    finally:
        source.close()
    return {name: (rgb[i], depth[i], seg[i], backproject(depth[i], source.K[i], poses[i]))
            for i, name in enumerate(views)}


def test_the_sun_glints_on_the_water_where_it_mirrors(frames):
    """Facing the sun at its elevation: a glitter zone around the mirror point, many times
    brighter than the water's median; facing away: none."""
    def water(name):
        rgb, _, seg, _ = frames[name]
        return _luma(rgb), seg == CLASS_INDEX["water"]

    y, wet = water("sunward")
    centre = np.zeros_like(wet)
    centre[H // 2 - 90:H // 2 + 90, W // 2 - 120:W // 2 + 120] = True
    median = np.median(y[wet])
    glint = wet & centre & (y > 2.5 * median)
    assert glint.mean() > 0.01, f"glint pixels {glint.mean():.2%}"
    assert np.percentile(y[wet & centre], 99.5) > 3.5 * median  # saturated: 255
    y2, wet2 = water("antisun")  # the same water seen from the other side
    median2 = np.median(y2[wet2])
    assert (wet2 & centre & (y2 > 2.5 * median2)).mean() == 0.0
    assert np.percentile(y2[wet2 & centre], 99.5) < 1.5 * median2


def test_grazing_water_mirrors_the_sky(frames):
    """The same stretch of water (50-75 m from the camera, so the same haze) at grazing
    incidence is brighter than seen from above (Fresnel) and takes the colour of the sky at
    the horizon, which it mirrors."""
    def band(name):
        rgb, depth, seg, pts = frames[name]
        cam = _views(plan_layout(SceneConfig(seed=0)))[name][:3, 3]
        dist = np.linalg.norm(pts - cam, axis=-1)
        sel = (seg == CLASS_INDEX["water"]) & (dist > 50) & (dist < 75)
        ray = (pts - cam)[sel]
        incidence = np.degrees(np.arccos(-ray[:, 2] / np.linalg.norm(ray, axis=-1)))
        return rgb[sel].astype(np.float64), incidence

    low, inc_low = band("grazing")
    high, inc_high = band("steep")
    assert inc_low.min() > 78 and inc_high.max() < 40
    y_low, y_high = np.median(low @ LUMA), np.median(high @ LUMA)
    assert y_low > 1.4 * y_high, (y_low, y_high)  # seed 0: 1.6 x
    rgb, _, seg, _ = frames["grazing"]
    sky = seg == CLASS_INDEX["sky"]
    horizon = np.flatnonzero(sky.any(1)).max()
    sky_rgb = np.median(rgb[horizon - 20:horizon][sky[horizon - 20:horizon]], axis=0)

    def chroma(c):
        c = np.median(c, axis=0) if c.ndim == 2 else c
        return c / c.sum()

    to_sky = lambda c: np.linalg.norm(chroma(c) - chroma(sky_rgb))  # noqa: E731
    assert to_sky(low) < 0.65 * to_sky(high), (to_sky(low), to_sky(high))  # seed 0: 0.5 x


@pytest.mark.parametrize("view", ["sea20", "sea60"])
def test_the_rendered_sea_does_not_repeat(frames, view):
    """The water seen from 20 and 60 m, laid out on a 1 m world grid (from depth): its
    brightness one tile away is uncorrelated (an exactly tiled sea correlates there)."""
    rgb, _, seg, pts = frames[view]
    wet = seg == CLASS_INDEX["water"]
    assert wet.mean() > 0.5
    wet &= np.isfinite(pts[..., 0])  # not past the far plane
    x, y, lum = pts[wet, 0], pts[wet, 1], _luma(rgb)[wet]
    x0, y0 = np.floor(x.min()), np.floor(y.min())
    i, j = (y - y0).astype(int), (x - x0).astype(int)
    grid = np.full((i.max() + 1, j.max() + 1), np.nan)
    total = np.zeros_like(grid)
    count = np.zeros_like(grid)
    np.add.at(total, (i, j), lum)
    np.add.at(count, (i, j), 1)
    grid[count > 0] = total[count > 0] / count[count > 0]
    lag = int(TILE_M["water"])
    assert min(grid.shape) > lag + 30  # the view spans more than a tile each way
    assert _repeat_correlation(grid, lag) < MAX_REPEAT_CORRELATION
    assert _repeat_correlation(grid, 2) > 0.3  # the waves are resolved on the grid


def test_water_shows_between_every_berthed_ship_and_the_quay(frames):
    """Looking straight down over the gap: every image column crosses >= 3 m of water
    between the quay wall and the hull, and the water at the hull is foam-white."""
    gaps = [name for name in frames if name.startswith("gap")]
    assert gaps
    for name in gaps:
        rgb, _, seg, pts = frames[name]
        wet = (seg == CLASS_INDEX["water"]) & (pts[..., 1] < 0) & (pts[..., 1] > -BERTH_GAP)
        spans = [np.ptp(pts[wet[:, c], c, 1]) if wet[:, c].sum() > 1 else 0.0
                 for c in range(W)]
        assert np.min(spans) >= 3.0, f"{name}: {np.min(spans):.2f} m of water"
        y = _luma(rgb)
        at_hull = wet & (pts[..., 1] < -BERTH_GAP + 0.4)
        open_water = wet & (pts[..., 1] > -3.4) & (pts[..., 1] < -1.6)
        assert np.median(y[at_hull]) > 1.5 * np.median(y[open_water]), name
        assert (seg == CLASS_INDEX["ship"]).any() and (seg == CLASS_INDEX["ground"]).any()
