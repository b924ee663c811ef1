"""``simgen render --instances``: instance maps, object table, 3-D and 2-D boxes (schema v2).

Proofs on real renders: the labels agree with an independent id pass (every object its own
geom, drawn by MuJoCo's segmentation pass), instance pixels back-project into their object's
box, the classes agree with ``seg``, 2-D boxes are the masks' tight boxes, the instance run
leaves rgb, depth and seg untouched (so version-1 readers read it), and the bytes do not depend
on the number of workers.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import mujoco
import numpy as np
import pytest

from simgen import cli
from simgen.core.conventions import CLASS_INDEX, backproject
from simgen.core.schema import INSTANCE_DATASETS
from simgen.core.shards import read_attrs
from simgen.formations import FormationConfig, add_drones, drone_bodies, drone_mocap_poses
from simgen.harbour.build import build_spec
from simgen.harbour.objects import THING_CLASSES, scene_objects
from simgen.render.classic import MultiCameraRenderer
from simgen.render.instances import InstanceLabeler, box_corners
from simgen.render.shard import FrameSource, RenderPlan

H, W = 60, 80
THINGS = [CLASS_INDEX[c] for c in THING_CLASSES]


def _render(out: Path, *flags: str, frames: int = 3) -> Path:
    assert cli.main(["render", "--formation", "circle", "--frames", str(frames),
                     "--frames-per-shard", "2", "--height", str(H), "--width", str(W),
                     "--out", str(out), "--no-progress", *flags]) == 0
    return out


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("instances")
    return {"instances": _render(root / "inst", "--instances", "--renderer", "classic"),
            "plain": _render(root / "plain", "--renderer", "classic")}


def _shard(path: Path, index: int = 0) -> dict:
    with h5py.File(path / f"shard-{index:05d}.h5", "r") as f:
        out = {k: f[k][()] for k in f}
        out["attrs"] = read_attrs(f)
    return out


def test_instance_datasets_follow_the_schema(datasets):
    s = _shard(datasets["instances"])
    for name in INSTANCE_DATASETS:
        assert name in s, name
    f, n = s["rgb"].shape[:2]
    k, m = len(s["object_id"]), len(s["box_id"])
    assert s["instance"].shape == (f, n, H, W) and s["instance"].dtype == np.uint16
    assert s["object_box"].shape == (f, k, 7)
    assert s["box_xyxy"].shape == (m, 4) and s["box_corners"].shape == (m, 8, 2)
    assert s["attrs"]["schema_version"] == 2 and s["attrs"]["instances"] is True
    assert s["attrs"]["thing_classes"] == list(THING_CLASSES)
    names = [b.decode() for b in s["object_name"]]
    assert len(set(s["object_id"].tolist())) == k and all("/" in x for x in names)
    assert {x.split("/")[0] for x in names} <= set(THING_CLASSES)


def test_instances_leave_rgb_depth_and_seg_untouched(datasets):
    """A version-1 reader sees exactly the data a render without --instances writes."""
    a, b = _shard(datasets["instances"]), _shard(datasets["plain"])
    for name in ("rgb", "depth", "seg", "pose", "K", "time", "frame"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert not set(INSTANCE_DATASETS) & set(b)


def test_instance_classes_agree_with_seg(datasets):
    s = _shard(datasets["instances"])
    cls_of = dict(zip(s["object_id"].tolist(), s["object_class"].tolist(), strict=True))
    inst, seg, depth = s["instance"], s["seg"], s["depth"]
    labelled = inst > 0
    lut = np.zeros(65536, np.int64) - 1
    lut[list(cls_of)] = list(cls_of.values())
    assert (lut[inst[labelled]] == seg[labelled]).all()  # every id is in the table, same class
    things = np.isin(seg, THINGS) & (depth > 0)
    assert labelled[things].mean() > 0.999  # every things pixel has its object
    assert not labelled[~np.isin(seg, THINGS)].any()  # stuff and clutter have none


def test_instance_pixels_lie_in_their_objects_box(datasets):
    s = _shard(datasets["instances"])
    row = {int(i): k for k, i in enumerate(s["object_id"])}
    checked = 0
    for t in range(s["rgb"].shape[0]):
        for cam in range(s["rgb"].shape[1]):
            pts = backproject(s["depth"][t, cam], s["K"][cam], s["pose"][t, cam])
            ids = s["instance"][t, cam]
            for oid in np.unique(ids[ids > 0])[:40]:
                box = s["object_box"][t, row[int(oid)]].astype(np.float64)
                p = pts[ids == oid] - box[:3]
                c, sn = np.cos(box[6]), np.sin(box[6])
                local = np.stack([c * p[:, 0] + sn * p[:, 1], -sn * p[:, 0] + c * p[:, 1],
                                  p[:, 2]], 1)
                assert (np.abs(local) <= box[3:6] / 2 + 0.35).all(), oid
                checked += 1
    assert checked > 50


def test_boxes_are_the_masks_tight_boxes(datasets):
    s = _shard(datasets["instances"])
    assert len(s["box_id"]) > 100
    for r in range(0, len(s["box_id"]), 7):
        t, cam, oid = s["box_frame"][r], s["box_camera"][r], s["box_id"][r]
        rows, cols = np.nonzero(s["instance"][t, cam] == oid)
        assert s["box_pixels"][r] == len(rows) > 0
        np.testing.assert_array_equal(s["box_xyxy"][r], [cols.min(), rows.min(),
                                                         cols.max() + 1, rows.max() + 1])
    # one row per object and image, and every labelled object has its row
    for t in range(s["rgb"].shape[0]):
        for cam in range(s["rgb"].shape[1]):
            ids = np.unique(s["instance"][t, cam])
            mine = s["box_id"][(s["box_frame"] == t) & (s["box_camera"] == cam)]
            assert sorted(mine.tolist()) == ids[ids > 0].tolist()
    x0, y0, x1, y1 = s["box_xyxy"].T
    assert (x0 >= 0).all() and (y0 >= 0).all() and (x1 <= W).all() and (y1 <= H).all()
    assert ((s["box_truncation"] >= 0) & (s["box_truncation"] <= 1)).all()
    assert ((s["box_visibility"] > 0) & (s["box_visibility"] <= 1)).all()


def test_truncation_marks_objects_cut_by_the_border(datasets):
    s = _shard(datasets["instances"])
    x0, y0, x1, y1 = s["box_xyxy"].T
    border = (x0 == 0) | (y0 == 0) | (x1 == W) | (y1 == H)
    assert border.any() and (~border).any()
    # a mask that touches the border is cut by it unless the object's projected box lies in
    # the image (to half a pixel): such an object is seen whole, its edge on the last pixel
    u, v = s["box_corners"][..., 0], s["box_corners"][..., 1]
    held = ~np.isnan(u).any(1) & (u.min(1) >= -0.5) & (v.min(1) >= -0.5) & (
        u.max(1) <= W - 0.5) & (v.max(1) <= H - 0.5)
    # Most border boxes are cut; the rest are far, small boxes (the depot's stacks past the
    # fence, 60 x 80 images) that end on the edge pixel: 78 % cut at seed 0.
    assert (border & ~held).sum() > 0.7 * border.sum()
    assert (s["box_truncation"][border & ~held] > 0).mean() > 0.9
    # an object the image holds whole, and that nothing hides, is untruncated and fully seen
    whole = ~border & (s["box_truncation"] == 0)
    assert whole.any()
    assert s["box_visibility"][whole].max() > 0.8


def test_projected_corners_enclose_the_mask(datasets):
    s = _shard(datasets["instances"])
    inside = total = 0
    for r in range(len(s["box_id"])):
        corners = s["box_corners"][r]
        if np.isnan(corners).any():
            continue
        t, cam, oid = s["box_frame"][r], s["box_camera"][r], s["box_id"][r]
        rows, cols = np.nonzero(s["instance"][t, cam] == oid)
        lo, hi = corners.min(0) - 1.0, corners.max(0) + 1.0
        inside += ((cols >= lo[0]) & (cols <= hi[0]) & (rows >= lo[1]) & (rows <= hi[1])).sum()
        total += len(rows)
    assert total > 1000 and inside / total > 0.999


def test_drone_boxes_follow_the_drones(datasets):
    s = _shard(datasets["instances"])
    labeler = InstanceLabeler(RenderPlan(FormationConfig(formation="circle", frames=3),
                                         renderer="classic").scene_config(), 5)
    body, yaw = drone_bodies(s["pose"][1])
    boxes = labeler.drone_boxes(body, yaw)
    assert np.abs(boxes[:, :2] - body[:, :2]).max() < 1e-9
    corners = box_corners(boxes)
    z = corners[..., 2]
    assert (z.max(1) > body[:, 2]).all() and (z.min(1) < body[:, 2]).all()


def _per_object_model(plan: RenderPlan):
    """The harbour with every things object its own geom ``obj/<id>`` (both windings)."""
    scene = plan.scene_config()
    spec = build_spec(scene)
    for g in list(spec.geoms):
        if g.name.split("/")[0] in THING_CLASSES:
            spec.delete(g)
    for o in scene_objects(scene):
        tris = [t for a, b in zip(o.starts[:-1], o.starts[1:], strict=True)
                for k in range(a + 1, b - 1) for t in ((a, k, k + 1), (a, k + 1, k))]
        mesh = spec.add_mesh(name=f"m{o.id}")
        mesh.uservert = o.verts.astype(np.float32).ravel().tolist()
        mesh.userface = np.array(tris).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        spec.worldbody.add_geom(name=f"obj/{o.id}", type=mujoco.mjtGeom.mjGEOM_MESH,
                                meshname=mesh.name, contype=0, conaffinity=0)
    add_drones(spec, plan.formation)
    spec.visual.global_.offwidth = plan.formation.width
    spec.visual.global_.offheight = plan.formation.height
    return spec.compile()


def test_labels_agree_with_an_independent_id_pass(tmp_path):
    """Every object drawn as its own geom and read back by MuJoCo's segmentation pass gives
    the same ids as the labels made from depth and seg (pixel-centre ties at seams aside)."""
    form = FormationConfig(formation="circle", frames=20, height=96, width=128, seed=0)
    plan = RenderPlan(form, renderer="classic", out=tmp_path / "x", instances=True)
    src = FrameSource(plan)
    model = _per_object_model(plan)
    geom_obj = np.zeros(model.ngeom, np.int64)
    for i in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or ""
        if name.startswith("obj/"):
            geom_obj[i] = int(name[4:])
        elif name.startswith("drone/"):
            geom_obj[i] = src.labeler.drone_first_id + int(name[6:].split("-")[0])
    data = mujoco.MjData(model)
    drones = [model.body(f"drone_{i}").mocapid[0] for i in range(form.cameras)]
    cams = [model.body(f"camera_{i}").mocapid[0] for i in range(form.cameras)]
    agree = total = 0
    with MultiCameraRenderer(model, form.height, form.width,
                             np.zeros(model.ngeom, np.uint8)) as ref:
        for g in (0, 11):
            pose = src.set_frame(g)
            _, depth, seg = src.renderer.render(src.data)
            fi = src.labeler.label(depth, seg, pose, src.K, *drone_bodies(pose))
            bp, bq, cp, cq = drone_mocap_poses(src.poses[g])
            data.mocap_pos[drones], data.mocap_quat[drones] = bp, bq
            data.mocap_pos[cams], data.mocap_quat[cams] = cp, cq
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            for cam in range(form.cameras):
                gid = ref.geom_ids(data, cam)
                truth = np.where(gid >= 0, geom_obj[np.maximum(gid, 0)], 0)
                things = np.isin(seg[cam], THINGS) & (depth[cam] > 0)
                agree += (truth[things] == fi.instance[cam][things]).sum()
                total += things.sum()
    src.close()
    assert total > 20000
    assert agree / total > 0.99


def test_instance_shards_are_identical_for_any_number_of_workers(tmp_path):
    one = _render(tmp_path / "w1", "--instances", "--renderer", "classic", frames=4)
    two = _render(tmp_path / "w2", "--instances", "--renderer", "classic", "--workers", "2",
                  frames=4)
    for i in range(2):
        a, b = (p / f"shard-{i:05d}.h5" for p in (one, two))
        assert a.read_bytes() == b.read_bytes()


def test_filament_instances_agree_with_its_seg(tmp_path):
    s = _shard(_render(tmp_path / "fil", "--instances", "--renderer", "filament", frames=2))
    things = np.isin(s["seg"], THINGS) & (s["depth"] > 0)
    assert things.sum() > 1000
    assert (s["instance"][things] > 0).mean() > 0.999
    assert not (s["instance"][~np.isin(s["seg"], THINGS)] > 0).any()


def test_corrupt_keeps_the_instance_labels(datasets, tmp_path):
    out = tmp_path / "noisy"
    assert cli.main(["corrupt", str(datasets["instances"]), "--noisy", "2", "--out", str(out)]) == 0
    a, b = _shard(datasets["instances"]), _shard(out)
    for name in INSTANCE_DATASETS:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert b["attrs"]["instances"] is True
    assert cli.main(["info", str(out)]) == 0


def _as_version_1(directory: Path) -> None:
    """Rewrite a plain dataset as a version-1 simgen wrote it (the version number only: the
    datasets of version 1 are those of version 2 without instances)."""
    import json

    meta = json.loads((directory / "dataset.json").read_text())
    for entry in meta["shards"]:
        with h5py.File(directory / entry["file"], "r+") as f:
            f.attrs["schema_version"] = 1
        from simgen.core.shards import sha256_file

        entry["sha256"] = sha256_file(directory / entry["file"])
    meta["schema_version"] = 1
    (directory / "dataset.json").write_text(json.dumps(meta))


def test_version_1_datasets_still_read(datasets, tmp_path, capsys):
    import shutil

    old = tmp_path / "v1"
    shutil.copytree(datasets["plain"], old)
    _as_version_1(old)
    assert cli.main(["info", str(old)]) == 0
    assert "schema_version 1" in capsys.readouterr().out
    out = tmp_path / "v1-noisy"
    assert cli.main(["corrupt", str(old), "--noisy", "1", "--out", str(out)]) == 0
    import json

    assert json.loads((out / "dataset.json").read_text())["schema_version"] == 1
    assert cli.main(["info", str(out)]) == 0
    from train.data import FrameDataset, open_datasets

    sample = FrameDataset(open_datasets([str(out)]))[0]  # the trainer reads version 1
    assert tuple(sample["image"].shape[-2:]) == (H, W)


def test_info_says_which_version_and_what_instances(datasets, capsys):
    assert cli.main(["info", str(datasets["instances"])]) == 0
    text = capsys.readouterr().out
    assert "schema_version 2" in text and "2-D boxes" in text
    assert cli.main(["info", str(datasets["plain"])]) == 0
    assert "render with --instances" in capsys.readouterr().out


def test_info_finds_damaged_instance_fields(datasets, tmp_path, capsys):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(datasets["instances"], bad)
    with h5py.File(bad / "shard-00000.h5", "r+") as f:
        f["box_xyxy"][0] = [0, 0, W + 5, 3]
        ids = f["object_id"][()]
        f["object_class"][0] = CLASS_INDEX["ship"] if f["object_class"][0] != CLASS_INDEX[
            "ship"] else CLASS_INDEX["crane"]
        inst = f["instance"][0]
        inst[0, 0, 0] = 65000 if 65000 not in ids else 65001
        f["instance"][0] = inst
    assert cli.main(["info", str(bad)]) == 1
    text = capsys.readouterr().out
    assert "box(es) outside the" in text
    assert "whose object's class differs from seg" in text or f"{ids[0]}" in text
    assert "not in object_id" in text


def test_drones_seen_by_other_drones_are_objects_that_move(tmp_path):
    """Cameras pitched up see the formation's other drones: each is an object with the drone
    class, and its 3-D box follows it from frame to frame."""
    out = tmp_path / "drones"
    assert cli.main(["render", "--formation", "circle", "--frames", "2", "--pitch", "20",
                     "--height", "240", "--width", "320", "--renderer", "classic",
                     "--instances", "--out", str(out), "--no-progress"]) == 0
    s = _shard(out)
    names = [b.decode() for b in s["object_name"]]
    drones = [k for k, name in enumerate(names) if name.startswith("drone/")]
    assert len(drones) >= 2
    assert (s["object_class"][drones] == CLASS_INDEX["drone"]).all()
    moved = np.linalg.norm(s["object_box"][1, drones, :3] - s["object_box"][0, drones, :3], axis=1)
    assert (moved > 0.1).all()  # 3 m/s at 5 frames/s
    rows = np.isin(s["box_id"], s["object_id"][drones])
    assert (s["box_pixels"][rows] > 0).all() and (s["box_visibility"][rows] > 0.5).mean() > 0.5
    drone_pixels = s["seg"] == CLASS_INDEX["drone"]
    assert drone_pixels.any() and (s["instance"][drone_pixels] > 0).all()


def test_silhouette_fill_agrees_with_the_exact_box_area(tmp_path):
    """Visibility needs each object's unoccluded silhouette: for a container seen whole it is
    computed exactly (its projected box), otherwise filled polygon by polygon. Both ways agree
    on the same containers, so neither leaves holes where faces overlap."""
    form = FormationConfig(formation="circle", frames=5, height=120, width=160, seed=0)
    src = FrameSource(RenderPlan(form, renderer="classic", out=tmp_path / "x", instances=True))
    pose = src.set_frame(2)
    _, depth, seg = src.renderer.render(src.data)
    src.close()
    labeler = src.labeler
    exact = labeler.label(depth, seg, pose, src.K, *drone_bodies(pose))
    labeler._is_box[:] = False  # every silhouette filled
    filled = labeler.label(depth, seg, pose, src.K, *drone_bodies(pose))
    labeler._is_box[:] = [o.cls == "container" for o in labeler.objects]
    differ = exact.visibility != filled.visibility
    assert differ.sum() > 100
    ratio = filled.visibility[differ] / exact.visibility[differ]
    assert 0.8 < np.median(ratio) <= 1.0  # the fill counts edge pixels: a little more area
    assert (exact.truncation[differ] == 0).all()  # seen whole
    assert np.median(filled.truncation[differ]) < 0.05  # but for edge pixels a fill spills
