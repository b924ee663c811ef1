"""The ground reads as a used terminal: slot markings at the slot pitch, no floor-tile grid,
port land instead of grass, turbid water with foam (issue 20, items 4 and 8)."""

from __future__ import annotations

import numpy as np
import pytest

from simgen.harbour import SceneConfig
from simgen.harbour.config import BLOCK_DEPTH, SLOT_PITCH, WATER_Z
from simgen.harbour.geometry import foam_mesh, ground_meshes, slot_origin
from simgen.harbour.layout import plan_layout
from simgen.harbour.textures import (
    ROWS_START_M,
    TRUCK_LANE_M,
    YARD_TILE_M,
    foam_texture,
    hinterland_texture,
    pavement_texture,
    water_texture,
)

LUMA = np.array([0.2126, 0.7152, 0.0722])


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _luma(img: np.ndarray) -> np.ndarray:
    return (img.astype(np.float64) / 255.0) @ LUMA


@pytest.fixture(scope="module")
def layout():
    return plan_layout(SceneConfig(seed=0))


@pytest.fixture(scope="module")
def pavement():
    return pavement_texture(_rng(3))


def _block_uv(layout, block) -> np.ndarray:
    """(3, 3) affine map world (x, y, 1) -> (u, v, 1) of the pavement quad over ``block``."""
    mb = ground_meshes(layout)["pavement"]
    verts, _, uvs, faces = mb.arrays()
    cx, cy = (block[0] + block[2]) / 2, (block[1] + block[3]) / 2
    for tri in faces:
        p = verts[tri]
        if np.ptp(p[:, 2]) > 1e-9 or abs(p[0, 2]) > 1e-9:  # skirts: vertical faces
            continue
        a = np.c_[p[:, :2], np.ones(3)]
        bary = np.linalg.solve(a.T, [cx, cy, 1.0])
        if (bary >= -1e-9).all():
            return np.linalg.solve(a, np.c_[uvs[tri], np.ones(3)])
    raise AssertionError("no pavement quad covers the block's centre")


def _profile(luma: np.ndarray) -> np.ndarray:
    """Mean over rows, high-passed (a 1.5 m box average removed): the periodic lines only."""
    prof = luma.mean(0)
    k = int(round(1.5 * len(prof) / YARD_TILE_M))
    smooth = np.convolve(np.tile(prof, 3), np.ones(k) / k, mode="same")[len(prof):2 * len(prof)]
    return prof - smooth


def _autocorrelation(prof: np.ndarray, lag_m: float) -> float:
    lag = lag_m * len(prof) / YARD_TILE_M
    x = np.arange(len(prof), dtype=np.float64)
    shifted = np.interp(x + lag, np.arange(2 * len(prof)), np.tile(prof, 2))
    return float((prof * shifted).mean() / prof.var())


def test_yard_ground_repeats_at_the_slot_pitch_not_a_5m_tile_grid(pavement):
    """The stacking area along a row: the markings repeat at 6.5 m (main had 5 m slab joints:
    autocorrelation 0.97 at 5 m, -0.01 at 6.5 m)."""
    h = pavement.shape[0] // 2
    rows = slice(int(h * (ROWS_START_M + 0.5) / BLOCK_DEPTH),
                 int(h * (ROWS_START_M + 16.0) / BLOCK_DEPTH))
    prof = _profile(_luma(pavement[rows]))
    assert _autocorrelation(prof, SLOT_PITCH) > 0.8
    assert abs(_autocorrelation(prof, 5.0)) < 0.2
    plain = _profile(_luma(pavement[h:]))  # the buildings zone's pavement has no grid either
    assert abs(_autocorrelation(plain, 5.0)) < 0.2


def test_slot_markings_lie_on_the_layouts_slot_boundaries(layout, pavement):
    """White ticks where the layout's slots meet, mapped through the mesh's texcoords."""
    block = layout.blocks[0]
    m = _block_uv(layout, block)
    h, w = pavement.shape[0] // 2, pavement.shape[1]
    y = block[1] + ROWS_START_M + 4.0  # inside the second row
    luma = _luma(pavement)
    boundaries = slot_origin(block) + SLOT_PITCH * np.arange(1, 6)
    mids = boundaries + SLOT_PITCH / 2

    def sample(xs):
        uv = np.c_[xs, np.full(len(xs), y), np.ones(len(xs))] @ m
        cols = np.floor((uv[:, 0] % 1.0) * w).astype(int)
        rows = np.floor(uv[:, 1] * 2 * h).astype(int)
        return np.array([luma[r, max(c - 1, 0):c + 2].max() for r, c in zip(rows, cols,
                                                                            strict=True)])
    assert np.median(sample(boundaries)) > np.median(sample(mids)) + 0.15
    # the container stacks stand between the ticks: a stack centre is mid-slot
    xs = sorted({round(c.x, 3) for c in layout.containers
                 if not c.forty and c.z < 1e-6 and block[0] < c.x < block[2]
                 and block[1] < c.y < block[3]})
    if xs:
        offset = (np.asarray(xs) - slot_origin(block)) % SLOT_PITCH
        assert np.allclose(offset, SLOT_PITCH / 2, atol=1e-6)


def test_truck_lane_has_yellow_edges_and_rtg_tracks_are_dark(pavement):
    h = pavement.shape[0] // 2
    px = h / BLOCK_DEPTH
    img = pavement.astype(np.float64)
    edge = img[int((TRUCK_LANE_M[0] + 0.1) * px)]  # the row on the edge line
    yellow = (edge[:, 0] > edge[:, 2] + 60) & (edge[:, 1] > edge[:, 2] + 40)
    assert yellow.mean() > 0.3
    track = _luma(img[int(0.6 * px)])  # the RTG tyre line
    beside = _luma(img[int(1.0 * px)])
    assert track.mean() < beside.mean() - 0.08


def test_port_land_is_not_a_grass_plane():
    """Beyond the fence: rail sidings and depot pads (main: 21 % green-dominant pixels)."""
    img = hinterland_texture(_rng(1)).astype(int)
    green = (img[..., 1] > img[..., 0] + 4) & (img[..., 1] > img[..., 2] + 4)
    assert green.mean() < 0.03
    col = img[:, img.shape[1] // 2]
    rails = np.abs(col[:, 0] - col[:, 2]) < 10  # steel-grey rails and ballast rows exist
    assert rails.mean() > 0.02


def test_water_is_dark_and_turbid_with_foam_at_the_quay_and_hulls(layout):
    water = water_texture(_rng(2))
    assert _luma(water).mean() < 0.2  # main: 0.28, open-sea blue
    r, g, b = water.reshape(-1, 3).mean(0)
    assert g > b and b - r < 20  # olive-grey, not blue
    foam = _luma(foam_texture(_rng(2)))
    assert foam[:16].mean() > foam[-16:].mean() + 0.15  # white at the wall, water outside
    polys = foam_mesh(layout).polygons()
    assert all(np.allclose(p[:, 2], p[0, 2]) and p[0, 2] > WATER_Z for p in polys)
    ys = np.concatenate([p[:, 1] for p in polys])
    assert ys.max() == pytest.approx(0.0)  # at the quay wall
    assert len(polys) > 5 * len(layout.ships)  # a ring around each hull
