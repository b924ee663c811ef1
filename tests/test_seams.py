"""The land's seams: no sky inside the ground, and no pixel that two land meshes share.

Isolated single ``sky`` pixels (depth 0) leaked through seams between the ground meshes (22
in 40 frames of a 240 x 320 circle render with the classic renderer, 60 in circle's 200
frames with Filament). Two causes (T-junctions, and MuJoCo storing every mesh in its own
float32 inertial frame) and their fixes are in :class:`simgen.harbour.geometry._Ground`. A
third: where two meshes' tops, or their skirts, lay in one plane, the float32 copies of a
shared edge overlapped, and the renderer's draw order (which varies from run to run) chose
the pixel's depth and class; tops at different heights and skirts apart remove it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simgen.core.conventions import CLASS_INDEX, SKY
from simgen.harbour import SceneConfig
from simgen.harbour.geometry import LAND_Z, SKIRT_LEAN, SKIRT_M, ground_meshes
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


def _land(seed: int = 0) -> dict[str, list[np.ndarray]]:
    """Each land mesh's polygons (world metres, float64) for harbour ``seed``."""
    meshes = ground_meshes(plan_layout(SceneConfig(seed=seed)))
    return {name: meshes[name].polygons() for name in LAND}


def _tops(polys: list[np.ndarray], name: str) -> list[np.ndarray]:
    return [p for p in polys if np.ptp(p[:, 2]) == 0 and p[0, 2] == LAND_Z[name]]


def _key(a: np.ndarray, b: np.ndarray) -> tuple:
    return tuple(sorted([tuple(np.round(a[:2], 6)), tuple(np.round(b[:2], 6))]))


def shared_edges(land: dict[str, list[np.ndarray]]) -> dict[tuple, set[str]]:
    """Top-quad edges ((x, y), (x, y)) that two meshes have in common, with the two names."""
    edges: dict[tuple, set[str]] = {}
    for name, polys in land.items():
        for p in _tops(polys, name):
            for a, b in zip(p, np.roll(p, -1, 0), strict=True):
                edges.setdefault(_key(a, b), set()).add(name)
    return {k: v for k, v in edges.items() if len(v) > 1}


def test_land_has_no_t_junctions():
    """No vertex of one land quad lies inside an edge of another (the first cause)."""
    land = _land()
    flat = [p for name, polys in land.items() for p in _tops(polys, name)]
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


def _walls(polys: list[np.ndarray]) -> list[tuple[int, float, float, float]]:
    """Each vertical quad of a mesh as (axis it is constant in, that coordinate, span)."""
    out = []
    for p in polys:
        if np.ptp(p[:, 2]) == 0 or min(np.ptp(p[:, 0]), np.ptp(p[:, 1])) > 1e-9:
            continue
        axis = 0 if np.ptp(p[:, 0]) < 1e-9 else 1
        along = p[:, 1 - axis]
        out.append((axis, float(p[0, axis]), float(along.min()), float(along.max())))
    return out


def _has_wall(walls: list[tuple[int, float, float, float]], axis: int, at: float,
              span: tuple[float, float]) -> bool:
    """Whether a vertical quad stands at ``axis`` = ``at`` over all of ``span``."""
    return any(a == axis and abs(c - at) < 2e-6 and s0 <= span[0] + 2e-6
               and s1 >= span[1] - 2e-6 for a, c, s0, s1 in walls)


@pytest.mark.parametrize("seed", [0, 1000])
def test_land_edges_carry_skirts(seed):
    """Every edge where two land meshes meet has a skirt of each below it (the second
    cause), down to SKIRT_M below its mesh's top: the upper mesh's hangs on the edge, the
    lower mesh's slopes SKIRT_LEAN out under the upper one and hangs there (the third cause:
    two skirts back to back in one plane met a ray through the hairline crack at one depth)."""
    land = _land(seed)
    for name, polys in land.items():
        top = LAND_Z[name]
        sides = [p for p in polys if np.ptp(p[:, 2]) > 0]
        assert sides, name
        for p in sides:
            if min(np.ptp(p[:, 0]), np.ptp(p[:, 1])) > 1e-9:  # a slope, from the top, facing up
                assert p[:, 2].max() == pytest.approx(top, abs=1e-12)
                assert np.ptp(p[:, 2]) == pytest.approx(SKIRT_LEAN, abs=1e-12)
                d1, d2 = p[1] - p[0], p[2] - p[0]
                assert d1[0] * d2[1] - d1[1] * d2[0] > 0  # its normal's z
            else:
                assert p[:, 2].max() in (pytest.approx(top, abs=1e-12),
                                         pytest.approx(top - SKIRT_LEAN, abs=1e-12))
                assert p[:, 2].min() == pytest.approx(top - SKIRT_M, abs=1e-12)
    walls = {name: _walls(polys) for name, polys in land.items()}
    edges = shared_edges(land)
    assert len(edges) > 500
    for ((ax, ay), (bx, by)), names in edges.items():
        upper, lower = sorted(names, key=lambda n: (LAND_Z[n], n), reverse=True)
        axis = 0 if abs(ax - bx) < 1e-9 else 1  # the coordinate the edge is constant in
        at, span = (ax, (ay, by)) if axis == 0 else (ay, (ax, bx))
        assert _has_wall(walls[upper], axis, at, span), (upper, (ax, ay), (bx, by))
        # the lower mesh's stands SKIRT_LEAN out under the upper's top, past both ends
        quad = next(p for p in _tops(land[upper], upper)
                    if np.isclose(p[:, axis], at, atol=2e-6).sum() == 2
                    and p[:, 1 - axis].min() <= span[0] + 2e-6
                    and p[:, 1 - axis].max() >= span[1] - 2e-6)
        side = np.sign(quad[:, axis].mean() - at)
        longer = (span[0] - SKIRT_LEAN, span[1] + SKIRT_LEAN)
        assert _has_wall(walls[lower], axis, at + side * SKIRT_LEAN, longer), (
            lower, upper, (ax, ay), (bx, by))


@pytest.mark.parametrize("seed", [0, 1, 2, 1000])
def test_neighbouring_land_tops_lie_at_different_heights(seed):
    """Two land meshes that share an edge have their tops at least a millimetre apart (the
    third cause: tops in one plane overlapped in float32 slivers)."""
    edges = shared_edges(_land(seed))
    pairs = {tuple(sorted(names)) for names in edges.values()}
    assert pairs
    for a, b in pairs:
        assert abs(LAND_Z[a] - LAND_Z[b]) >= 1e-3, (a, b)


def test_rays_through_the_seams_meet_no_two_surfaces_in_one_plane():
    """The third cause, on the compiled float32 meshes the renderers draw: a ray aimed at a
    seam (on it, or a few micrometres either side) that meets two land meshes at one depth
    (within 10 um) meets them where they cross at an angle (a top against a skirt), never in
    two surfaces of one orientation. Two surfaces in one plane at one depth were the pixels
    whose depth and class the renderer's draw order chose, from run to run."""
    import mujoco

    from simgen.harbour.build import _add_mesh_geom

    land = ground_meshes(plan_layout(SceneConfig(seed=0)))
    spec = mujoco.MjSpec()
    for name in LAND:
        spec.add_material(name=name)
        _add_mesh_geom(spec, land[name], "road" if name == "road" else "ground", name, name)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    edges = list(shared_edges({n: land[n].polygons() for n in LAND}))
    rng = np.random.default_rng(0)
    ties = close = 0
    normal = np.zeros(3)
    for k in rng.choice(len(edges), 600, replace=False):
        (ax, ay), (bx, by) = edges[k]
        t = rng.uniform(0.05, 0.95)
        across = np.array([-(by - ay), bx - ax]) / np.hypot(bx - ax, by - ay)
        for off in (-3e-5, -1e-5, -3e-6, 0.0, 3e-6, 1e-5, 3e-5):
            tilt, azimuth = np.radians(rng.uniform(20, 80)), rng.uniform(0, 2 * np.pi)
            vec = -np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                             np.cos(tilt)])
            target = np.array([ax + t * (bx - ax), ay + t * (by - ay), -0.001])
            target[:2] += off * across
            hits = []
            for g in range(model.ngeom):
                dist = mujoco.mj_rayMesh(model, data, g, target - 30 * vec, vec, normal)
                if dist >= 0:
                    hits.append((dist, normal.copy()))
            hits.sort(key=lambda h: h[0])
            if len(hits) > 1 and hits[1][0] - hits[0][0] < 1e-5:
                close += 1
                ties += abs(hits[0][1] @ hits[1][1]) > 0.999
    assert close > 0  # the seams are hit (top against skirt), so the check has cases
    assert ties == 0, f"{ties} rays met two land meshes in one plane at one depth"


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
