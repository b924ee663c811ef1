"""No sky inside the ground (issue 19, item 4): the land's merged meshes leave no cracks.

On main, isolated single ``sky`` pixels (depth 0) leaked through seams between the ground
meshes: 22 in 40 frames of a 240 x 320 circle render with the classic renderer, 60 in
circle's 200 frames with Filament. Two causes (T-junctions, and MuJoCo storing every mesh in
its own float32 inertial frame) and their fixes are in :class:`simgen.harbour.geometry._Ground`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simgen.core.conventions import CLASS_INDEX, SKY
from simgen.harbour import SceneConfig
from simgen.harbour.geometry import SKIRT_M, ground_meshes
from simgen.harbour.layout import plan_layout
from simgen.render.backend import filament_problem

LAND = ("apron", "pavement", "hinterland", "road")
#: Frames sampled along the whole 200-frame path, at the size where main showed the leak.
FRAMES, H, W = 8, 240, 320
#: Lattices: a lone sky pixel between a crane's beams or a lamp post's arms is real sky seen
#: through them (pose frames near the horizon show ~2 per frame), not a seam.
LATTICE = (CLASS_INDEX["crane"], CLASS_INDEX["clutter"])


def _neighbours(mask: np.ndarray, fill: bool) -> np.ndarray:
    """How many of each pixel's 8 neighbours are set in (..., H, W) ``mask``."""
    pad = np.pad(mask, [(0, 0)] * (mask.ndim - 2) + [(1, 1), (1, 1)], constant_values=fill)
    h, w = mask.shape[-2:]
    return sum(pad[..., 1 + dy:1 + dy + h, 1 + dx:1 + dx + w].astype(np.int32)
               for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0))


def isolated_sky(seg: np.ndarray) -> int:
    """Sky pixels whose 8 neighbours are all non-sky and none a lattice, over (..., H, W)."""
    sky = seg == SKY
    lattice = np.isin(seg, LATTICE)
    return int((sky & (_neighbours(sky, True) == 0) & (_neighbours(lattice, False) == 0)).sum())


def test_isolated_sky_counts_a_lone_pixel_in_a_surface_only():
    seg = np.full((1, 6, 9), CLASS_INDEX["ground"], np.uint8)
    seg[0, 2, 3] = SKY  # a lone sky pixel inside the ground: a seam
    seg[0, 0, :] = SKY  # a sky band at the top: not isolated
    seg[0, 3:6, 6:9] = CLASS_INDEX["crane"]
    seg[0, 4, 7] = SKY  # sky between crane beams: real
    assert isolated_sky(seg) == 1


def _land_polygons() -> list[np.ndarray]:
    meshes = ground_meshes(plan_layout(SceneConfig(seed=0)))
    return [p for name in LAND for p in meshes[name].polygons()]


def test_land_has_no_t_junctions():
    """No vertex of one land quad lies inside an edge of another (the first cause)."""
    flat = [p for p in _land_polygons() if np.allclose(p[:, 2], 0.0)]
    verts = np.unique(np.round(np.concatenate(flat)[:, :2], 6), axis=0)
    edges = np.concatenate([np.stack([p[:, :2], np.roll(p[:, :2], -1, 0)], 1) for p in flat])
    a, b = edges[:, 0], edges[:, 1]
    for chunk in np.array_split(verts, max(1, len(verts) // 256)):
        d = b - a  # (E, 2)
        t = np.einsum("ved,ed->ve", chunk[:, None, :] - a[None], d) / np.einsum("ed,ed->e", d, d)
        foot = a[None] + t[..., None] * d[None]
        off = np.linalg.norm(chunk[:, None, :] - foot, axis=-1)
        inside = (t > 1e-6) & (t < 1 - 1e-6) & (off < 1e-6)
        assert not inside.any(), f"T-junction at {chunk[np.nonzero(inside)[0][0]]}"


def test_land_edges_carry_skirts():
    """Every inland edge of a land rectangle has a skirt below it (the second cause)."""
    polys = _land_polygons()
    skirts = [p for p in polys if np.ptp(p[:, 2]) > 0]
    assert skirts and all(p[:, 2].min() == pytest.approx(-SKIRT_M) for p in skirts)
    assert all(np.ptp(p[:, 0]) < 1e-9 or np.ptp(p[:, 1]) < 1e-9 for p in skirts)  # vertical
    # the road grid's edges (inland, away from the world's edge) are all skirted
    tops = {tuple(np.round(sorted(map(tuple, p[p[:, 2] == 0][:, :2])), 4).ravel())
            for p in skirts}
    roads = ground_meshes(plan_layout(SceneConfig(seed=0)))["road"].polygons()
    flat = [p for p in roads if np.allclose(p[:, 2], 0.0)]
    assert len(tops) >= len(flat)


@pytest.mark.parametrize("renderer", ["classic", "filament"])
@pytest.mark.parametrize("formation", ["circle", "pose"])
def test_no_sky_pixel_inside_the_ground(renderer, formation, tmp_path):
    if renderer == "filament" and filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    from simgen.formations import FormationConfig
    from simgen.harbour.look import LookConfig
    from simgen.render import FrameSource, RenderPlan

    plan = RenderPlan(FormationConfig(formation=formation, frames=200, height=H, width=W),
                      50, Path(tmp_path), renderer=renderer,
                      look=LookConfig() if renderer == "filament" else None)
    source = FrameSource(plan)
    try:
        found = 0
        for frame in np.linspace(0, 199, FRAMES).astype(int):
            source.set_frame(int(frame))
            _, depth, seg = source.renderer.render(source.data)
            assert np.all(depth[seg == SKY] == 0)
            found += isolated_sky(seg)
    finally:
        source.close()
    assert found == 0, f"{found} isolated sky pixels in {FRAMES} frames"
