"""The yard ground has been used: stained slot footprints with rust under the corner
castings, faded and painted-out markings, yellow hatched no-stop zones under every quay crane,
empties spread along the blocks and cars parked in painted bays; measured on the built
textures through the ground meshes' texcoords, on the layouts of seeds 0-4, and on a real
Filament render."""

from __future__ import annotations

import numpy as np
import pytest

from simgen.harbour import SceneConfig
from simgen.harbour.config import ROW_PITCH, ROWS_PER_BLOCK, SLOT_PITCH, STS_RAILS_Y
from simgen.harbour.geometry import ground_meshes, hatch_zones, parking_bays
from simgen.harbour.layout import plan_layout
from simgen.harbour.parts import CAR_BAY_M
from simgen.harbour.textures import (
    FOOTPRINT_M,
    HATCH_ZONE_M,
    ROWS_START_M,
    YARD_TILE_M,
    apron_texture,
    pavement_texture,
    road_texture,
)

LUMA = np.array([0.2126, 0.7152, 0.0722])
SEEDS = range(5)


def _luma(img: np.ndarray) -> np.ndarray:
    return (img.astype(np.float64) / 255.0) @ LUMA


def _yellow(rgb: np.ndarray) -> np.ndarray:
    rgb = rgb.astype(np.int32)
    return (rgb[..., 0] > rgb[..., 2] + 50) & (rgb[..., 1] > rgb[..., 2] + 35)


@pytest.fixture(scope="module")
def layouts():
    return {seed: plan_layout(SceneConfig(seed=seed)) for seed in SEEDS}


@pytest.fixture(scope="module")
def meshes(layouts):
    return {seed: ground_meshes(layouts[seed]) for seed in (0, 3)}


class _Sampler:
    """What a ground mesh shows at world (x, y): its texture through its texcoords."""

    def __init__(self, mesh, image: np.ndarray) -> None:
        verts, _, uvs, faces = mesh.arrays()
        p = verts[faces]  # (T, 3, 3)
        top = (np.ptp(p[..., 2], axis=1) < 1e-9) & (np.abs(p[:, 0, 2] - p[..., 2].max()) < 1e-9)
        # (its top only: the land lies at its LAND_Z, the skirts below it)
        self.p, self.uv = p[top][..., :2], uvs[faces[top]]
        self.image = image

    def uv_at(self, x: float, y: float) -> np.ndarray:
        a, b, c = self.p[:, 0], self.p[:, 1], self.p[:, 2]
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        l1 = ((x - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (y - a[:, 1])) / det
        l2 = ((b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (x - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
        hit = np.flatnonzero((l1 >= -1e-9) & (l2 >= -1e-9) & (l1 + l2 <= 1 + 1e-9))
        assert len(hit), f"no ground quad of this mesh at ({x:.2f}, {y:.2f})"
        k = hit[0]
        return (1 - l1[k] - l2[k]) * self.uv[k, 0] + l1[k] * self.uv[k, 1] + l2[k] * self.uv[k, 2]

    def __call__(self, x: float, y: float, r: int = 0) -> np.ndarray:
        """(n, 3) uint8 texels within ``r`` texels of the one (x, y) maps to."""
        u, v = self.uv_at(x, y)
        h, w = self.image.shape[:2]
        row, col = int(np.clip(v * h, 0, h - 1)), int((u % 1.0) * w) % w
        rows = np.clip(np.arange(row - r, row + r + 1), 0, h - 1)
        cols = np.arange(col - r, col + r + 1) % w
        return self.image[np.ix_(rows, cols)].reshape(-1, 3)


# --------------------------------------------------------------------------------------------
# the yard pavement (its marked tile, aligned with the layout's slots and rows)
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def block_tile():
    """(luma, rgb, x, y) of the pavement's marked half: metres along and across a block."""
    img = pavement_texture(np.random.default_rng(3))[:512]
    h, w = img.shape[:2]
    from simgen.harbour.config import BLOCK_DEPTH

    y = (np.arange(h) + 0.5)[:, None] * BLOCK_DEPTH / h + np.zeros((1, w))
    x = (np.arange(w) + 0.5)[None, :] * YARD_TILE_M / w + np.zeros((h, 1))
    return _luma(img), img.astype(np.int32), x, y


def _footprint_geometry(x: np.ndarray, y: np.ndarray):
    """Distances (dx, dy) from the nearest slot footprint's centre, and the stacking rows."""
    s = np.floor(x / SLOT_PITCH)
    r = np.floor((y - ROWS_START_M) / ROW_PITCH)
    rows = (r >= 0) & (r < ROWS_PER_BLOCK)
    dx = np.abs(x - (s + 0.5) * SLOT_PITCH)
    dy = np.abs(y - (ROWS_START_M + (r + 0.5) * ROW_PITCH))
    return dx, dy, rows


def test_slot_footprints_are_stained_darker_than_the_bare_slab_between_them(block_tile):
    """Where boxes stood, the slab is grimier than the strip of bare concrete between two
    footprints along a row (clear of the slot tick and the corner castings)."""
    luma, _, x, y = block_tile
    dx, dy, rows = _footprint_geometry(x, y)
    hx, hy = FOOTPRINT_M[0] / 2, FOOTPRINT_M[1] / 2
    inside = rows & (dx < hx - 0.3) & (dy < hy - 0.3)
    between = rows & (dx > hx + 0.02) & (SLOT_PITCH / 2 - dx > 0.1) & (dy < hy - 0.5)
    assert between.sum() > 1000
    gap = np.median(luma[between]) - np.median(luma[inside])
    assert gap > 0.03, f"footprints only {gap:.3f} darker than the bare slab"


def test_corner_castings_leave_rust(block_tile):
    _, rgb, x, y = block_tile
    dx, dy, rows = _footprint_geometry(x, y)
    hx, hy = FOOTPRINT_M[0] / 2, FOOTPRINT_M[1] / 2
    corner = rows & (np.hypot(dx - (hx - 0.12), dy - (hy - 0.12)) < 0.12)
    middle = rows & (dx < 1.0) & (dy < 0.5)
    warmth = rgb[..., 0] - rgb[..., 2]
    assert warmth[corner].mean() > warmth[middle].mean() + 6


def _line_contrast(luma: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Along every row-edge line of the marked tile: its paint's luma over the concrete
    0.45 m either side, per texel column."""
    from simgen.harbour.config import BLOCK_DEPTH

    h = luma.shape[0]
    out = []
    for k in range(ROWS_PER_BLOCK + 1):
        at = ROWS_START_M + k * ROW_PITCH
        r = int(at / BLOCK_DEPTH * h)
        beside = np.median([luma[int((at + d) / BLOCK_DEPTH * h)] for d in (-0.45, 0.45)], 0)
        out.append(luma[r - 1:r + 2].max(0) - beside)
    return np.concatenate(out)


def test_markings_are_faded_and_patched_not_crisp(block_tile):
    """Along the row edges the white paint is fresh in places and faded or painted out over
    others (contrast under 0.05 over a tenth of their length; 1 % with even paint)."""
    luma, _, _, y = block_tile
    contrast = _line_contrast(luma, y)
    assert np.mean(contrast > 0.15) > 0.25  # fresh paint shows
    assert np.mean(contrast < 0.05) > 0.08  # worn away or painted out elsewhere


# --------------------------------------------------------------------------------------------
# the apron: hatched no-stop zones under every quay crane
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 3])
def test_a_hatched_zone_lies_under_every_quay_cranes_legs(layouts, meshes, seed):
    lay = layouts[seed]
    see = _Sampler(meshes[seed]["apron"], apron_texture(np.random.default_rng(4)))
    assert len(hatch_zones(lay)) == 2 * len(lay.sts) > 0
    for crane in lay.sts:
        for rail in STS_RAILS_Y:
            under = np.concatenate([see(crane.x + dx, rail + dy)
                                    for dx in np.linspace(-11, 11, 23) for dy in (-2.2, -1.2,
                                                                                  1.2, 2.2)])
            assert _yellow(under).mean() > 0.3, (seed, crane.x, rail)
            for leg in (-8.0, 8.0):  # the legs stand in the zone
                assert abs(leg) < HATCH_ZONE_M[0] / 2
            away = np.concatenate([see(crane.x + dx, rail + dy) for dx in (-17.0, 17.0)
                                   for dy in (-2.2, 2.2)
                                   if lay.terminal[0] < crane.x + dx < lay.terminal[2]])
            if not any(abs(other.x - crane.x - dx) < HATCH_ZONE_M[0] / 2 + 0.5
                       for other in lay.sts for dx in (-17.0, 17.0)):
                assert _yellow(away).mean() < 0.1, (seed, crane.x, rail)


def test_the_apron_away_from_the_cranes_has_no_hatching(layouts, meshes):
    lay = layouts[0]
    see = _Sampler(meshes[0]["apron"], apron_texture(np.random.default_rng(4)))
    zones = hatch_zones(lay)
    xs = [x for x in np.arange(lay.terminal[0] + 2, lay.terminal[2] - 2, 3.0)
          if all(not (z[0] - 1 < x < z[2] + 1) for z in zones)]
    assert len(xs) > 20
    texels = np.concatenate([see(x, y) for x in xs for y in (STS_RAILS_Y[0] + 1.4, 20.0)])
    assert _yellow(texels).mean() < 0.02


# --------------------------------------------------------------------------------------------
# empties and the car park
# --------------------------------------------------------------------------------------------

def _face_run(block) -> list[int]:
    ends = range(len(block.bays)) if block.face == -1 else range(len(block.bays) - 1, -1, -1)
    run = []
    for k in ends:
        if k in block.used:
            break
        run.append(k)
    return run


def test_empties_are_spread_along_the_blocks_not_all_at_their_ends(layouts):
    spread = blocks = 0
    face_slots = all_slots = 0
    for lay in layouts.values():
        for block in lay.yard:
            empty = [k for k in range(len(block.bays)) if k not in block.used]
            run = _face_run(block)
            assert run, "a run of empties at the working face (the reach stackers' room)"
            slots = [1 + block.bays[k][1] for k in empty]
            face_slots += sum(1 + block.bays[k][1] for k in run)
            all_slots += sum(slots)
            blocks += 1
            spread += len(empty) > len(run)
    assert spread >= 0.6 * blocks, f"{spread} of {blocks} blocks have empties inside"
    assert face_slots <= 0.8 * all_slots, f"{face_slots} of {all_slots} empty slots at the faces"


@pytest.mark.parametrize("seed", SEEDS)
def test_every_parked_car_stands_in_a_painted_bay(layouts, seed):
    lay = layouts[seed]
    assert lay.parking or seed != 0
    see = _Sampler(ground_meshes(lay)["road"], road_texture(np.random.default_rng(5)))
    half_w, half_d = CAR_BAY_M[0] / 2, CAR_BAY_M[1] / 2
    n = 0
    for park in lay.parking:
        bx0, bx1 = parking_bays(park)
        for x, y, _, _ in lay.cars:
            if not (park[0] < x < park[2] and park[1] < y < park[3]):
                continue
            n += 1
            assert bx0 < x - half_w + 1e-6 and x + half_w - 1e-6 < bx1
            floor = _luma(see(x, y, 2)).mean()  # the asphalt under the car
            for side in (-half_w + 0.03, half_w - 0.03):  # its bay's side lines
                assert _luma(see(x + side, y, 2)).max() > floor + 0.15, (seed, x, y, side)
            mouth = [_luma(see(x + 0.4, y + s * (half_d - 0.03), 2)).max() for s in (-1, 1)]
            assert min(mouth) > floor + 0.15, (seed, x, y)  # and its end lines
    assert n >= 10 or not lay.parking


# --------------------------------------------------------------------------------------------
# a real render from drone altitude
# --------------------------------------------------------------------------------------------

def _look_at(pos, target) -> np.ndarray:
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    f = (target - pos) / np.linalg.norm(target - pos)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = r, np.cross(f, r), f, pos
    return pose


def test_hatching_and_bay_lines_show_from_drone_altitude(layouts, tmp_path):
    """Filament at 240 x 320 from 30 m: the apron pixels that fall in a hatched zone are
    yellow where the rest of the apron is not, and the car park's pixels on its bay lines
    are brighter than those mid-bay (each pixel placed on the ground by its depth)."""
    from simgen.core.conventions import CLASS_INDEX, backproject
    from simgen.formations import FormationConfig
    from simgen.harbour.look import LookConfig
    from simgen.render import FrameSource, RenderPlan
    from simgen.render.backend import filament_problem

    if filament_problem() is not None:
        pytest.skip(f"Filament cannot start here: {filament_problem()}")
    lay = layouts[0]
    crane = next(c for c in lay.sts if not c.boom_raised)
    park = lay.parking[0]
    px, py = (park[0] + park[2]) / 2, park[1] + 9.0
    poses = np.stack([_look_at((crane.x + 6.0, 62.0, 30.0), (crane.x, STS_RAILS_Y[1], 0.0)),
                      _look_at((px, py - 18.0, 30.0), (px, py, 0.0))])
    plan = RenderPlan(FormationConfig(formation="pose", frames=1, height=240, width=320,
                                      cameras=2), 1, tmp_path, renderer="filament",
                      look=LookConfig(weather="clear"))
    source = FrameSource(plan)
    try:
        source.poses[0] = poses
        source.set_frame(0)
        rgb, depth, seg = source.renderer.render(source.data)
        world = [backproject(depth[i], source.K[i], poses[i]) for i in range(2)]
    finally:
        source.close()
    # the apron: in a zone (clear of its rail channel) against the rest of the apron
    x, y = world[0][..., 0], world[0][..., 1]
    apron = (seg[0] == CLASS_INDEX["ground"]) & (y > 0.5) & (y < 44.0)
    zoned = np.zeros_like(apron)
    for zx0, zy0, zx1, zy1 in hatch_zones(lay):
        zoned |= (x > zx0 + 0.3) & (x < zx1 - 0.3) & (y > zy0 + 0.3) & (y < zy1 - 0.3) & (
            np.abs(y - (zy0 + zy1) / 2) > 0.6)
    lines = np.zeros_like(apron)  # the painted lines of the apron (safety line, lanes)
    for ly in (1.5, 12.0, 18.0, 24.0, 30.0):
        lines |= np.abs(y - ly) < 0.4
    inside, outside = apron & zoned, apron & ~zoned & ~lines
    assert inside.sum() > 200 and outside.sum() > 2000
    share_in, share_out = _yellow(rgb[0][inside]).mean(), _yellow(rgb[0][outside]).mean()
    assert share_in > 0.25 and share_out < 0.03, (share_in, share_out)
    # the car park: on a bay's side line against mid-bay, where no car covers the asphalt
    x, y = world[1][..., 0], world[1][..., 1]
    asphalt = seg[1] == CLASS_INDEX["road"]
    bx0, bx1 = parking_bays(park)
    rows = np.zeros_like(asphalt)
    for row in (park[1] + 3.0, park[1] + 9.0):
        rows |= np.abs(y - row) < CAR_BAY_M[1] / 2 - 0.3
    phase = np.abs(((x - bx0 + CAR_BAY_M[0] / 2) % CAR_BAY_M[0]) - CAR_BAY_M[0] / 2)
    in_bays = asphalt & rows & (x > bx0) & (x < bx1)
    on_line, mid_bay = in_bays & (phase < 0.08), in_bays & (phase > 0.6)
    assert on_line.sum() > 30 and mid_bay.sum() > 300
    luma = _luma(rgb[1])
    contrast = np.median(luma[on_line]) - np.median(luma[mid_bay])
    assert contrast > 0.08, f"bay lines only {contrast:.3f} brighter than the bays"
