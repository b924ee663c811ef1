"""The terminal's machinery (simgen.harbour.machinery), on real layouts, builds and renders.

RTGs stand on rubber tyres (two or four under every leg, flat on the ground), hang their cab
below a girder at one side and above every stack they span, carry an engine house and
stairs; quay cranes wear rust and grime; empty handlers work the depot's stacks and straddle
carriers drive the roads between the blocks, clear of everything else. A rendered frame
shows each part in its class and object; the machinery is deterministic in the seed and
keeps to its triangle budget.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from simgen.core.conventions import CLASS_INDEX, intrinsics, pose_from_mujoco
from simgen.harbour import SceneConfig, plan_layout
from simgen.harbour.build import build_spec, geom_classes
from simgen.harbour.config import STRADDLE_CARRIER, palettes
from simgen.harbour.geometry import add_rtg, add_sts, add_truck
from simgen.harbour.machinery import (
    MACHINE_KINDS,
    RTG_GIRDER,
    RTG_LEG_X,
    RUST,
    WORN_COLOURS,
    machine_rect,
    rtg_cab,
    rtg_legs,
    rtg_wheels,
    worn_paint,
)
from simgen.harbour.materials import class_atlases
from simgen.harbour.mesh import MeshBuilder
from simgen.harbour.objects import _AnyTile, scene_objects
from simgen.harbour.parts import TRAILER_DECK

SEEDS = range(5)


@pytest.fixture(scope="module")
def layouts():
    return {seed: plan_layout(SceneConfig(seed=seed)) for seed in SEEDS}


@pytest.fixture(scope="module")
def crane_atlas():
    atlas = class_atlases(np.random.default_rng(0))["crane"]
    return atlas, atlas.pack()


def _built(add, obj, tiles) -> MeshBuilder:
    mb = MeshBuilder()
    add(mb, obj, tiles)
    return mb


def _on(uvs: np.ndarray, tile) -> np.ndarray:
    """(n,) bool: texcoords inside ``tile``'s rectangle."""
    return (uvs[:, 0] >= tile.u0 - 1e-6) & (uvs[:, 0] <= tile.u1 + 1e-6) & (
        uvs[:, 1] >= tile.v0 - 1e-6) & (uvs[:, 1] <= tile.v1 + 1e-6)


def _luma(img: np.ndarray) -> np.ndarray:
    return img.astype(np.float64) @ [0.2126, 0.7152, 0.0722] / 255.0


# ---------------------------------------------------------------------------------------------
# yard cranes
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", SEEDS)
def test_rtgs_stand_on_black_tyres_under_every_leg(layouts, crane_atlas, seed):
    atlas, img = crane_atlas
    h, w = img.shape[:2]
    for r in layouts[seed].rtgs:
        verts, _, uvs, _ = _built(add_rtg, r, atlas.tiles).arrays()
        assert verts[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # nothing below the ground
        ground = np.abs(verts[:, 2]) < 1e-6
        legs = np.array(rtg_legs(r))
        near = np.linalg.norm(verts[ground, None, :2] - legs[None], axis=-1)  # (n, 4)
        assert near.min(1).max() < 2.0  # only the tyres under the legs touch the ground
        # every tyre's flat contact patch has 4 corners on the ground: 2 or 4 tyres a leg
        points = np.unique(np.round(verts[ground], 3), axis=0)
        per_leg = np.bincount(np.argmin(np.linalg.norm(points[:, None, :2] - legs[None],
                                                       axis=-1), 1), minlength=4) / 4
        assert set(per_leg) == {r.wheels / 4}, per_leg
        assert r.wheels in (8, 16) and len(rtg_wheels(r)) == r.wheels
        # the tyres are rubber: what touches the ground is drawn with dark texels
        px = np.clip((uvs[ground] * [w, h]).astype(int), 0, [w - 1, h - 1])
        assert np.median(_luma(img[px[:, 1], px[:, 0]])) < 0.2


@pytest.mark.parametrize("seed", SEEDS)
def test_rtg_cab_hangs_below_a_girder_at_one_side_above_the_stacks(layouts, seed):
    lay = layouts[seed]
    sides = set()
    for r in lay.rtgs:
        lo, hi = rtg_cab(r)
        assert hi[2] < RTG_GIRDER[0]  # below the girder
        centre = (lo + hi) / 2
        assert abs(centre[0] - r.x) > RTG_LEG_X - 0.5  # under a girder, at one side
        assert np.sign(centre[0] - r.x) == r.cab_side
        sides.add(r.cab_side)
        under = [c.z + c.height for c in lay.containers
                 if lo[0] - 3.3 < c.x < hi[0] + 3.3 and r.y0 < c.y < r.y1]
        assert lo[2] > max(under, default=0.0)  # above every stack it passes
        verts = _built(add_rtg, r, _AnyTile()).arrays()[0]
        inside = np.all((verts >= lo - 1e-6) & (verts <= hi + 1e-6), axis=1)
        assert inside.sum() >= 20  # the cab's faces are drawn
    assert sides <= {-1, 1}


def test_rtgs_of_a_fleet_share_a_model_and_seeds_draw_both(layouts):
    models = {seed: {r.wheels for r in lay.rtgs} for seed, lay in layouts.items()}
    assert all(len(m) == 1 for m in models.values())
    assert set().union(*models.values()) == {8, 16}
    sides = [r.cab_side for lay in layouts.values() for r in lay.rtgs]
    assert set(sides) == {-1, 1}


def test_rtg_engine_house_sits_on_the_sill_and_stairs_climb_a_leg_frame(layouts):
    r = layouts[0].rtgs[0]
    verts = _built(add_rtg, r, _AnyTile()).arrays()[0]
    yb = r.y1 - 0.6
    house = (np.abs(verts[:, 1] - yb) < 0.7) & (np.abs(verts[:, 0] - r.x) < 2.7) & (
        verts[:, 2] > 2.7) & (verts[:, 2] < 5.6)
    assert house.sum() >= 20 and verts[house, 2].min() == pytest.approx(2.8)
    ya = r.y0 + 0.6
    stairs = verts[(verts[:, 1] < ya - 0.45) & (verts[:, 1] > ya - 1.5)]
    assert len(stairs) > 0
    assert stairs[:, 2].min() < 2.2 and stairs[:, 2].max() > 17.0  # from the bogies up


# ---------------------------------------------------------------------------------------------
# quay cranes: wear
# ---------------------------------------------------------------------------------------------

def test_worn_paint_has_rust_running_down_and_grime_at_the_foot(crane_atlas):
    atlas, img = crane_atlas
    h, w = img.shape[:2]
    pal = palettes()["crane"]
    for colour in WORN_COLOURS:
        t = atlas.tiles[f"{colour}_worn"]
        tile = img[round(t.v0 * h):round(t.v1 * h), round(t.u0 * w):round(t.u1 * w)]
        tile = tile.astype(np.float64)
        chroma = (tile + 1) / (tile + 1).sum(-1, keepdims=True)
        rust_c = (np.array(RUST) + 1) / (np.array(RUST) + 1).sum()
        base_c = (np.array(pal[colour]) + 1) / (np.array(pal[colour]) + 1).sum()
        towards = ((chroma - base_c) @ (rust_c - base_c)) / ((rust_c - base_c) ** 2).sum()
        rusty = towards > 0.15  # a stain at least 15 % of the way from the paint to rust
        assert 0.03 < rusty.mean() < 0.45, colour
        # streaks run down: rust is more alike down a column than along a row
        r = rusty.astype(np.float64)
        down = np.mean(r[:-3] * r[3:]) / max(r.mean(), 1e-9)
        across = np.mean(r[:, :-3] * r[:, 3:]) / max(r.mean(), 1e-9)
        assert down > across, colour
        luma = _luma(tile)
        assert luma[-12:].mean() < luma[12:-24].mean()  # grime at the foot
    base = worn_paint(np.random.default_rng(3), pal["white"])
    assert np.array_equal(base, worn_paint(np.random.default_rng(3), pal["white"]))


def test_quay_cranes_wear_their_worn_paint_and_carry_ties_and_a_house(layouts, crane_atlas):
    atlas, _ = crane_atlas
    tiles = atlas.tiles
    for crane in layouts[0].sts:
        mb = _built(add_sts, crane, tiles)
        verts, _, uvs, _ = mb.arrays()
        legs = _on(uvs, tiles[f"{crane.colour}_worn"]) & (verts[:, 2] < 2.0)
        assert legs.sum() >= 16  # the legs' feet wear it
        house = _on(uvs, tiles["house2"])
        assert verts[house, 2].min() > 49.0 and verts[house, 1].min() > 37.0
        # forestays and backstays: members from the apex (z 73) down to the boom
        apex = np.abs(verts[:, 2] - 73.0) < 0.5
        assert apex.sum() >= 40


# ---------------------------------------------------------------------------------------------
# carriers
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", SEEDS)
def test_carriers_work_where_a_terminal_has_them(layouts, seed):
    lay = layouts[seed]
    machines = [t for t in lay.trucks if t.kind in MACHINE_KINDS]
    handlers = [t for t in machines if t.kind == "handler"]
    straddles = [t for t in machines if t.kind == "straddle"]
    assert 2 <= len(handlers) <= 3 and len(straddles) == 2
    assert lay.trucks[-len(machines):] == machines  # after every other vehicle: ids kept
    x0, _, x1, _ = lay.terminal
    for t in handlers:  # at a depot stack beyond the terminal, the spreader at its top
        assert t.x < x0 or t.x > x1
        ahead = np.array([math.cos(t.yaw), math.sin(t.yaw)])
        front = np.array([t.x, t.y]) + 3.2 * ahead
        faced = [c for c in lay.containers if abs(c.x - t.x) < 0.5 and
                 abs((np.array([c.x, c.y]) - front) @ ahead - 1.22) < 0.3]
        assert faced, t
        top = max(d.z + d.height for d in lay.containers
                  if abs(d.x - faced[0].x) < 0.01 and abs(d.y - faced[0].y) < 0.01)
        assert t.lift == pytest.approx(top - 0.45)
    roads = [r.rect for r in lay.roads if r.axis == "x"]
    for t in straddles:  # inside a road between the blocks, laden ones over their box
        fx0, fy0, fx1, fy1 = machine_rect(t)
        assert any(a - 1e-6 <= fx0 and fx1 <= c + 1e-6 and b <= fy0 and fy1 <= d
                   for a, b, c, d in roads), t
        assert fy1 - fy0 == pytest.approx(STRADDLE_CARRIER[1])
        boxes = [c for c in lay.containers if abs(c.x - t.x) < 1e-6 and abs(c.y - t.y) < 1e-6]
        if boxes:
            assert len(boxes) == 1 and boxes[0].z == TRAILER_DECK
            assert t.lift == pytest.approx(TRAILER_DECK + boxes[0].height)
        else:
            assert t.lift > 7.0


@pytest.mark.parametrize("seed", [1, 2, 4])
def test_carriers_overlap_nothing(seed):
    """No carrier's box meets a container, building or vehicle (its own load aside) nor
    holds a crane's vertex (seeds 0 and 3: tests/test_yard.py, every object)."""
    objects = scene_objects(SceneConfig(seed=seed))
    lay = plan_layout(SceneConfig(seed=seed))
    first = next(i for i, t in enumerate(lay.trucks) if t.kind in MACHINE_KINDS)
    names = {f"vehicle/truck-{i}" for i in range(first, len(lay.trucks))}
    machines = [o for o in objects if o.name in names]
    assert len(machines) == len(lay.trucks) - first
    for m in machines:
        lo, hi = m.verts.min(0), m.verts.max(0)
        for o in objects:
            if o is m:
                continue
            olo, ohi = o.verts.min(0), o.verts.max(0)
            inter = np.minimum(hi, ohi) - np.maximum(lo, olo)
            if o.cls in ("container", "vehicle", "building") and np.all(inter > 1e-6):
                assert o.cls == "container" and olo[2] == pytest.approx(TRAILER_DECK), (
                    m.name, o.name)
            if o.cls in ("crane", "ship"):
                inside = np.all((o.verts > lo + 1e-3) & (o.verts < hi - 1e-3), axis=1)
                assert not inside.any(), (m.name, o.name)


def test_machinery_is_deterministic_and_follows_the_seed(layouts):
    again = plan_layout(SceneConfig(seed=0))
    assert again.rtgs == layouts[0].rtgs
    assert [t for t in again.trucks if t.kind in MACHINE_KINDS] == [
        t for t in layouts[0].trucks if t.kind in MACHINE_KINDS]
    draws = {seed: tuple((t.kind, round(t.x, 3), round(t.y, 3)) for t in lay.trucks
                         if t.kind in MACHINE_KINDS) for seed, lay in layouts.items()}
    assert len(set(draws.values())) == len(draws)
    a = class_atlases(np.random.default_rng(5))["crane"].pack()
    assert np.array_equal(a, class_atlases(np.random.default_rng(5))["crane"].pack())


def test_machinery_keeps_to_its_triangle_budget(layouts):
    """Per crane and carrier, the triangles its whole surface takes (a budget for the
    renderers' frame cost: the harbour has about 60,000)."""
    def tris(add, obj) -> int:
        return len(_built(add, obj, _AnyTile()).arrays()[3])

    lay = layouts[0]
    for r in lay.rtgs:
        for wheels in (8, 16):
            assert tris(add_rtg, dataclasses.replace(r, wheels=wheels)) <= 900
    for crane in lay.sts:
        assert tris(add_sts, crane) <= 900
    for t in lay.trucks:
        if t.kind in MACHINE_KINDS:
            assert tris(add_truck, t) <= 420


# ---------------------------------------------------------------------------------------------
# a rendered frame: every part in its class and its object
# ---------------------------------------------------------------------------------------------

H, W, FOVY = 96, 128, 40.0


def _look_at(pos, target) -> list[float]:
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    back = pos - target
    back /= np.linalg.norm(back)
    x = np.cross([0.0, 0.0, 1.0], back)
    x /= np.linalg.norm(x)
    return [*x, *np.cross(back, x)]


def _probes(lay) -> list[tuple[str, str, np.ndarray, np.ndarray, float]]:
    """(object name, class, camera position, target point, its expected z-depth)."""
    out = []
    k = 0
    r = lay.rtgs[k]
    c, radius, _ = max(rtg_wheels(r), key=lambda w: (w[0][0], -w[0][1]))
    out.append((f"crane/rtg-{k}", "crane", c + [6.0, 0.0, 0.6], c, 6.0 - radius))
    lo, hi = rtg_cab(r)
    cab = (lo + hi) / 2
    out.append((f"crane/rtg-{k}", "crane", cab + [10.0 * r.cab_side, 0.0, 0.0], cab,
                10.0 - (hi[0] - lo[0]) / 2))
    yb = r.y1 - 0.6
    roof = np.array([r.x - 0.5, yb, 5.5])
    out.append((f"crane/rtg-{k}", "crane", roof + [0.0, -0.2, 4.0], roof, 4.0))
    ya = r.y0 + 0.6
    stair = np.array([r.x, ya - 0.95, 2.05 + 2.5 * (RTG_GIRDER[0] - 1.4 - 2.05) / 4])
    out.append((f"crane/rtg-{k}", "crane", stair + [0.0, -4.0, 0.0], stair, 3.6))
    for i, s in enumerate(lay.sts):
        if not s.boom_raised:
            cab = np.array([s.x + 2.1, s.trolley_y, 46.5 - 2.8])
            out.append((f"crane/sts-{i}", "crane", cab + [12.0, 0.0, 0.0], cab, 10.5))
            house = np.array([s.x, 51.0, 52.3])  # the machinery house's back wall
            out.append((f"crane/sts-{i}", "crane", house + [0.0, 15.0, 3.0], house, 15.3))
            break
    for i, t in enumerate(lay.trucks):
        if t.kind == "straddle":
            engine = np.array([t.x, t.y, STRADDLE_CARRIER[2]]) + np.array(
                [math.cos(t.yaw), math.sin(t.yaw), 0.0]) * -2.9
            out.append((f"vehicle/truck-{i}", "vehicle", engine + [0.0, 0.3, 15.0], engine,
                        15.0))
        if t.kind == "handler":
            ahead = np.array([math.cos(t.yaw), math.sin(t.yaw), 0.0])
            cab = np.array([t.x, t.y, 4.3]) - 0.0 * ahead
            out.append((f"vehicle/truck-{i}", "vehicle", cab - 5.0 * ahead + [0, 0, 5.0], cab,
                        None))
    return out


@pytest.fixture(scope="module")
def probe_frame():
    from simgen.render.classic import MultiCameraRenderer
    from simgen.render.instances import InstanceLabeler

    config = SceneConfig(seed=0)
    lay = plan_layout(config)
    probes = _probes(lay)
    spec = build_spec(config)
    for j, (_, _, pos, target, _) in enumerate(probes):
        spec.worldbody.add_camera(name=f"probe_{j}", pos=list(pos),
                                  xyaxes=_look_at(pos, target), fovy=FOVY)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = W, H
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with MultiCameraRenderer(model, H, W, geom_classes(model)) as renderer:
        _, depth, seg = renderer.render(data)
    n = len(probes)
    pose = np.stack([pose_from_mujoco(data.cam_xpos[i], data.cam_xmat[i]) for i in range(n)])
    K = np.stack([intrinsics(FOVY, H, W)] * n)
    labeler = InstanceLabeler(config, n)
    far = np.tile([0.0, 0.0, -500.0], (n, 1))
    labels = labeler.label(depth, seg, pose, K, far, np.zeros(n))
    names = {o.id: o.name for o in labeler.objects}
    return probes, depth, seg, labels.instance, names


def test_rendered_machinery_is_its_crane_or_vehicle_in_seg_and_instances(probe_frame):
    probes, depth, seg, instance, names = probe_frame
    v, u = H // 2, W // 2  # every probe camera looks at its part's centre
    for j, (name, cls, _, _, expect) in enumerate(probes):
        window = np.s_[v - 1:v + 2, u - 1:u + 2]
        assert np.all(seg[j][window] == CLASS_INDEX[cls]), (j, name, seg[j][window])
        ids = {names.get(int(i)) for i in instance[j][window].ravel()}
        assert ids == {name}, (j, name, ids)
        if expect is not None:
            assert depth[j, v, u] == pytest.approx(expect, abs=0.8), (j, name)
