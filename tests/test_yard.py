"""The container terminal as planned (issue 20): facts of real yards, on ``simgen scene``
layouts (pure numpy, fast) and on a few real renders along the ``pose`` path.

Bays hold one length across all rows; blocks have a target height most stacks reach and
900-1,500 TEU/ha; ``--fill`` is the share of bays in use, the empty ones from the working
face on; paints follow the fleet shares and stay muted for every seed; about 60 % of 40 ft boxes
are high cubes; quay cranes serve a mainliner stowed bay by bay; tractors queue under the
working quay cranes; and no two objects of the instance table overlap.
"""

from __future__ import annotations

import numpy as np
import pytest

from simgen.core.conventions import CLASS_INDEX
from simgen.harbour import SceneConfig, plan_layout
from simgen.harbour.config import (
    BLOCK_DENSITY_TEU_HA,
    CONTAINER_PAINTS,
    HIGH_CUBE_HEIGHT,
    REEFER_TIERS,
    STS_RAILS_Y,
    palettes,
)
from simgen.harbour.layout import (
    BERTH_GAP,
    SHIP_HATCH_TOP,
    Layout,
    fleet_shares,
    ship_bays,
    ship_frame,
)
from simgen.harbour.materials import class_atlases, container_strip
from simgen.harbour.objects import scene_objects

SEEDS = range(5)


@pytest.fixture(scope="module")
def layouts() -> dict[int, Layout]:
    return {seed: plan_layout(SceneConfig(seed=seed)) for seed in SEEDS}


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) sRGB 0-255 -> (..., 3) CIELAB (D65)."""
    c = np.asarray(rgb, np.float64) / 255.0
    c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = c @ m.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > 216 / 24389, np.cbrt(xyz), (24389 / 27 * xyz + 16) / 116)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


def colourfulness(rgb: np.ndarray) -> float:
    """Hasler-Suesstrunk colourfulness of (n, 3) sRGB pixels (0-255)."""
    r, g, b = (rgb[:, i].astype(np.float64) for i in range(3))
    rg, yb = r - g, 0.5 * (r + g) - b
    return float(np.hypot(rg.std(), yb.std()) + 0.3 * np.hypot(rg.mean(), yb.mean()))


def yard_stacks(lay: Layout, block) -> dict[tuple[float, float], list]:
    """The ground stacks of one block: (x, y) -> containers bottom first."""
    x0, y0, x1, y1 = block.rect
    out: dict[tuple[float, float], list] = {}
    for c in lay.containers:
        if x0 <= c.x <= x1 and y0 <= c.y <= y1 and c.along_x and c.z < 30 and (
                c.z == 0 or out.get((round(c.x, 3), round(c.y, 3)))):
            out.setdefault((round(c.x, 3), round(c.y, 3)), []).append(c)
    return {k: sorted(v, key=lambda c: c.z) for k, v in out.items()}


def teu_per_hectare(lay: Layout, block) -> float:
    x0, y0, x1, y1 = block.rect
    teu = sum(c.teu for stack in yard_stacks(lay, block).values() for c in stack)
    return teu / ((x1 - x0) * (y1 - y0) / 1e4)


@pytest.mark.parametrize("seed", SEEDS)
def test_every_bay_holds_one_length_across_its_rows(layouts, seed: int) -> None:
    lay = layouts[seed]
    for block in lay.yard:
        stacks = yard_stacks(lay, block)
        assert stacks
        spans = [(s[0].bounds()[0], s[0].bounds()[3], s[0].forty) for s in stacks.values()]
        for a0, a1, af in spans:  # a 20 ft and a 40 ft box never share x in one block
            for b0, b1, bf in spans:
                if af != bf:
                    assert a1 <= b0 or b1 <= a0, (seed, block.rect)
        centres = {round(x, 3): forty for x, forty in block.bays}
        for (x, _), stack in stacks.items():
            assert centres[x] == stack[0].forty


@pytest.mark.parametrize("seed", SEEDS)
def test_stacks_reach_their_block_target_and_empties_start_at_the_face(layouts, seed):
    lay, config = layouts[seed], SceneConfig(seed=seed)
    tops = []
    for block in lay.yard:
        tiers = np.array([len(s) for s in yard_stacks(lay, block).values()])
        tops += tiers.tolist()
        assert np.mean(tiers == block.target) >= 0.25, (seed, block.target, tiers)
        assert np.all(np.abs(tiers - block.target) <= 2)
        if block.reefer:
            assert tiers.max() <= REEFER_TIERS
        used = sorted(block.used)  # from the far end; the bay at the working face is empty
        assert (used[0] == 0) if block.face == 1 else (used[-1] == len(block.bays) - 1)
        assert (len(block.bays) - 1 if block.face == 1 else 0) not in block.used
    assert max(tops) == config.max_tier
    assert np.bincount(tops)[config.max_tier] > 0.2 * len(tops)


@pytest.mark.parametrize("max_tier", [3, 6])
def test_max_tier_is_reached_and_never_passed(max_tier: int) -> None:
    lay = plan_layout(SceneConfig(seed=1, max_tier=max_tier))
    tiers = [len(s) for block in lay.yard for s in yard_stacks(lay, block).values()]
    assert max(tiers) == max_tier


@pytest.mark.parametrize("fill", [0.3, 0.7, 1.0])
def test_fill_is_the_share_of_bays_in_use(fill: float) -> None:
    lay = plan_layout(SceneConfig(seed=2, fill=fill))
    used = [sum(1 + forty for k, (_, forty) in enumerate(b.bays) if k in b.used) /
            sum(1 + forty for _, forty in b.bays) for b in lay.yard]
    assert np.mean(used) == pytest.approx(fill, abs=0.05)


@pytest.mark.parametrize("seed", SEEDS)
def test_blocks_hold_an_rtg_yards_density(layouts, seed: int) -> None:
    lo, hi = BLOCK_DENSITY_TEU_HA
    lay = layouts[seed]
    dry = [b for b in lay.yard if not b.reefer]
    assert dry and len(dry) == len(lay.yard) - SceneConfig().reefer_blocks
    for block in dry:
        assert lo <= teu_per_hectare(lay, block) <= hi, (seed, block.rect)


@pytest.mark.parametrize("seed", SEEDS)
def test_paints_follow_the_fleet_shares_and_stay_muted(layouts, seed: int) -> None:
    lay = layouts[seed]
    chroma = np.hypot(*srgb_to_lab(np.array(palettes()["container"]))[:, 1:].T)
    colour = np.array([c.colour for c in lay.containers])
    teu = np.array([c.teu for c in lay.containers])
    assert (chroma[colour] * teu).sum() / teu.sum() <= 28.0
    assert np.mean(chroma[colour] > 50.0) <= 0.10
    reefer = {b.rect for b in lay.yard if b.reefer}
    dry = np.array([not any(r[0] <= c.x <= r[2] and r[1] <= c.y <= r[3] for r in reefer)
                    for c in lay.containers])
    share = np.bincount(colour[dry], minlength=len(CONTAINER_PAINTS)) / dry.sum()
    assert np.abs(share - fleet_shares()).max() <= 0.02  # allocated, not drawn
    same = pairs = 0
    for block in lay.yard:
        for stack in yard_stacks(lay, block).values():
            pairs += len(stack) - 1
            same += sum(a.colour == b.colour for a, b in zip(stack[:-1], stack[1:], strict=True))
    assert 0.40 <= same / pairs <= 0.75


@pytest.mark.parametrize("seed", [0, 3])
def test_six_in_ten_forty_foot_boxes_are_high_cubes(layouts, seed: int) -> None:
    boxes = np.array([c.bounds() for c in layouts[seed].containers])
    forty = np.array([c.forty for c in layouts[seed].containers])
    height = boxes[:, 5] - boxes[:, 2]
    assert np.allclose(height[~forty], 2.591)
    assert np.all(np.isclose(height[forty], 2.591) | np.isclose(height[forty], HIGH_CUBE_HEIGHT))
    assert np.mean(np.isclose(height[forty], HIGH_CUBE_HEIGHT)) == pytest.approx(0.6, abs=0.03)


def test_container_atlas_marks_high_cubes_and_pales_roofs() -> None:
    lay = plan_layout(SceneConfig(seed=0))
    atlas = container_strip(np.random.default_rng(0), lay.strip).astype(np.float64)
    n = len(lay.strip) // 2
    rows = atlas.reshape(2 * n, 128, 1024, 3)
    hatch_band = np.s_[:, 2:12, 256 + 4:256 + 36]  # top corner of a 40 ft side
    diff = np.abs(rows[n:] - rows[:n]).sum(-1)
    assert np.all(diff[hatch_band].mean((1, 2)) > 40)  # hatched: every high-cube row
    assert np.all(diff[:, 20:, 300:700].max((1, 2)) == 0)  # ...and nothing else changed
    side, roof = rows[:n, 20:100, 256:768], rows[:n, 20:100, 896:1024]
    side_c = np.hypot(*srgb_to_lab(side.reshape(-1, 3))[:, 1:].T).reshape(n, -1).mean(1)
    roof_c = np.hypot(*srgb_to_lab(roof.reshape(-1, 3))[:, 1:].T).reshape(n, -1).mean(1)
    assert np.all(roof_c <= side_c + 1.0)


def test_a_mainliner_lies_under_the_quay_cranes_stowed_bay_by_bay() -> None:
    lay = plan_layout(SceneConfig(seed=0))
    big = [s for s in lay.ships if s.beam >= 40.0]
    assert big and 280.0 <= big[0].length <= 400.0 and big[0].beam <= 60.0
    ship = big[0]
    assert -BERTH_GAP - ship.beam >= STS_RAILS_Y[0] - 58.0  # within the cranes' outreach
    rot, origin = ship_frame(ship)
    on_deck = [c for c in lay.containers if c.z >= SHIP_HATCH_TOP - 1e-6 and c.y < 0]
    local = np.array([rot.T @ (np.array([c.x, c.y, 0.0]) - origin) for c in on_deck])
    bays = np.array(ship_bays(ship))
    loaded = 0
    for bx in bays:
        in_bay = [c for c, p in zip(on_deck, local, strict=True) if abs(p[0] - bx) < 1.0]
        if not in_bay:
            continue
        loaded += 1
        stacks: dict[float, int] = {}
        for c in in_bay:
            stacks[round(c.y, 2)] = stacks.get(round(c.y, 2), 0) + 1
        heights = [stacks[k] for k in sorted(stacks)]
        inner = heights[1:-1]
        assert len(set(inner)) == 1, heights  # one height across the bay...
        assert all(inner[0] - 1 <= h <= inner[0] for h in (heights[0], heights[-1]))
    assert loaded >= len(bays) // 3


@pytest.mark.parametrize("seed", SEEDS)
def test_tractors_queue_under_working_cranes_and_trucks_under_yard_cranes(layouts, seed):
    config, lay = SceneConfig(seed=seed), layouts[seed]
    tractors = [t for t in lay.trucks if t.kind == "tractor"]
    for crane in lay.sts:
        if not crane.boom_raised:
            queue = [t for t in tractors if abs(t.x - crane.x) < 60.0 and
                     STS_RAILS_Y[0] < t.y < STS_RAILS_Y[1]]
            assert len(queue) >= 3
            assert min(abs(t.x - crane.x) for t in queue) < 1e-6  # the first under the crane
    for rtg in lay.rtgs:
        assert any(abs(t.x - rtg.x) < 1e-6 and rtg.y0 < t.y < rtg.y1 for t in lay.trucks)
    assert sum(t.kind == "reach" for t in lay.trucks) == config.reach_stackers
    assert sum(t.kind == "chassis" for t in lay.trucks) >= 3


def _world_aabbs(objects) -> np.ndarray:
    return np.array([[*o.verts.min(0), *o.verts.max(0)] for o in objects])


def _pairs_overlapping(a: np.ndarray, b: np.ndarray, eps: float = 1e-6) -> list[tuple[int, int]]:
    """(i, j) of boxes a[i], b[j] ((n, 6) min/max) whose interiors overlap (sweep along x)."""
    order = np.argsort(b[:, 0])
    bx0 = b[order, 0]
    out = []
    for i, box in enumerate(a):
        cand = order[:np.searchsorted(bx0, box[3] - eps)]
        cand = cand[b[cand, 3] > box[0] + eps]
        inter = np.minimum(box[3:], b[cand, 3:]) - np.maximum(box[:3], b[cand, :3])
        out += [(i, int(j)) for j in cand[np.all(inter > eps, axis=1)]]
    return out


@pytest.mark.parametrize("seed", [0, 3])
def test_no_two_objects_of_the_instance_table_overlap(seed: int) -> None:
    objects = scene_objects(SceneConfig(seed=seed))
    assert len(objects) > 1500
    solid = [o for o in objects if o.cls in ("container", "vehicle", "building")]
    boxes = _world_aabbs(solid)
    vehicles = {i for i, o in enumerate(solid) if o.cls == "vehicle"}
    for i, j in _pairs_overlapping(boxes, boxes):
        if i >= j:
            continue
        pair = {solid[i].cls, solid[j].cls}
        if pair == {"container", "vehicle"}:  # a box on a trailer or chassis deck
            v, c = (i, j) if i in vehicles else (j, i)
            assert boxes[c, 2] == pytest.approx(1.45) and np.all(
                boxes[c, :2] >= boxes[v, :2] - 0.05) and np.all(boxes[c, 3:5] <= boxes[v, 3:5] +
                                                                 0.05), (solid[i].name,
                                                                         solid[j].name)
            continue
        raise AssertionError(f"{solid[i].name} overlaps {solid[j].name}")
    for o in objects:  # hollow things (gantries, ships): no part inside a solid object
        if o.cls not in ("crane", "ship"):
            continue
        pts = o.verts
        lo, hi = pts.min(0), pts.max(0)
        near = np.all((boxes[:, :3] < hi) & (boxes[:, 3:] > lo), axis=1)
        for k in np.flatnonzero(near):
            inside = np.all((pts > boxes[k, :3] + 1e-3) & (pts < boxes[k, 3:] - 1e-3), axis=1)
            assert not inside.any(), (o.name, solid[k].name)


@pytest.fixture(scope="module")
def pose_frames(tmp_path_factory) -> tuple[np.ndarray, np.ndarray]:
    """RGB and seg of six frames spread along the whole ``pose`` path (classic renderer)."""
    from simgen.formations import FormationConfig
    from simgen.render import FrameSource, RenderPlan

    frames = 200
    plan = RenderPlan(FormationConfig(formation="pose", frames=frames, height=90, width=120),
                      frames, tmp_path_factory.mktemp("pose"), renderer="classic")
    source = FrameSource(plan)
    rgbs, segs = [], []
    try:
        for f in np.linspace(0, frames - 1, 6).astype(int):
            source.set_frame(int(f))
            rgb, _, seg = source.renderer.render(source.data)
            rgbs.append(rgb)
            segs.append(seg)
    finally:
        source.close()
    return np.stack(rgbs), np.stack(segs)


def test_vehicles_show_along_the_path(pose_frames) -> None:
    _, seg = pose_frames
    assert np.mean(seg == CLASS_INDEX["vehicle"]) >= 0.006


def test_container_pixels_are_muted_along_the_path(pose_frames) -> None:
    rgb, seg = pose_frames
    pixels = rgb[seg == CLASS_INDEX["container"]]
    assert len(pixels) > 0.1 * seg.size
    assert colourfulness(pixels) <= 45.0


def test_crane_steel_is_an_even_coat_of_paint() -> None:
    atlas = class_atlases(np.random.default_rng(0))["crane"]
    img = atlas.pack().astype(np.float64)
    h, w = img.shape[:2]
    for key in palettes()["crane"]:
        t = atlas.tiles[key]
        luma = img[int(t.v0 * h):int(t.v1 * h), int(t.u0 * w):int(t.u1 * w)] @ [
            0.2126, 0.7152, 0.0722]
        assert luma.std() / luma.mean() <= 0.05, key  # the old grainy paint: 0.107
