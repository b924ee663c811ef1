"""simgen export coco: a real tiny render with --instances, read back with pycocotools."""

from __future__ import annotations

import errno
import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from PIL import Image
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from simgen import cli
from simgen.core.errors import DiskFullError
from simgen.core.shards import read_attrs, read_dataset_json
from simgen.export import export_coco

# pycocotools 2.0.10's mask.decode trips numpy 2's copy-keyword deprecation, once per mask.
pytestmark = pytest.mark.filterwarnings(
    "ignore:__array__ implementation doesn't accept a copy keyword:DeprecationWarning")

#: Two shards of one frame each, so ids must run on across shards.
RENDER = ["--formation", "circle", "--frames", "2", "--frames-per-shard", "1",
          "--height", "48", "--width", "64", "--renderer", "classic", "--no-progress"]


def render(out: Path, *flags: str) -> Path:
    assert cli.main(["render", *RENDER, *flags, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return render(tmp_path_factory.mktemp("export") / "circle", "--instances")


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> Path:
    return render(tmp_path_factory.mktemp("export") / "plain")


@pytest.fixture(scope="module")
def coco_json(dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("coco") / "coco.json"
    assert cli.main(["export", "coco", str(dataset), "--out", str(out), "--no-progress"]) == 0
    return out


def shards(dataset: Path) -> dict[str, dict[str, np.ndarray]]:
    """shard file name -> every dataset of it, loaded."""
    out = {}
    for s in read_dataset_json(dataset)["shards"]:
        with h5py.File(dataset / s["file"], "r") as f:
            out[s["file"]] = {name: f[name][()] for name in f}
            out[s["file"]]["attrs"] = read_attrs(f)
    return out


def tight_box(mask: np.ndarray) -> list[float]:
    """[x, y, w, h] of a mask in pixel edges."""
    rows, cols = np.nonzero(mask)
    return [float(cols.min()), float(rows.min()), float(cols.max() - cols.min() + 1),
            float(rows.max() - rows.min() + 1)]


def test_the_json_holds_every_image_visible_box_and_thing_class(dataset, coco_json):
    coco = COCO(str(coco_json))
    data = shards(dataset)
    first = next(iter(data.values()))
    frames, cameras, height, width = first["instance"].shape
    assert len(coco.imgs) == sum(d["instance"].shape[0] * cameras for d in data.values()) == 10
    assert sorted(coco.imgs) == list(range(1, len(coco.imgs) + 1))
    visible = sum(int((d["box_pixels"] > 0).sum()) for d in data.values())
    assert visible > 0, "the tiny render sees objects"
    assert sorted(coco.anns) == list(range(1, visible + 1))
    names = first["attrs"]["class_names"]
    assert {c["id"]: c["name"] for c in coco.dataset["categories"]} == {
        names.index(c): c for c in first["attrs"]["thing_classes"]}
    assert all(c["supercategory"] for c in coco.dataset["categories"])
    image = coco.imgs[1]
    assert (image["width"], image["height"]) == (width, height)
    assert image["file_name"] == "shard-00000.h5#frame=0&camera=0"
    assert coco.imgs[cameras + 4]["file_name"] == "shard-00001.h5#frame=0&camera=3"
    assert coco.imgs[cameras + 4]["global_frame"] == 1
    info = coco.dataset["info"]
    assert info["dataset"] == str(dataset) and info["simgen_version"] and info["date_created"]
    assert coco.dataset["licenses"] == []


def mean_ap(evaluation: COCOeval) -> float:
    """AP@[.5:.95], all areas, at the most detections per image: ``stats[0]`` of
    ``summarize()``, which hard-codes 100 detections (``_summarize(1)``, pycocotools 2.0.10)."""
    precision = evaluation.eval["precision"][:, :, :, 0, -1]  # (T, R, K) area all, last maxDets
    return float(precision[precision > -1].mean())


@pytest.mark.parametrize("iou_type", ["bbox", "segm"])
def test_the_ground_truth_scores_ap_1_against_itself(coco_json, iou_type):
    gt = COCO(str(coco_json))
    key = "bbox" if iou_type == "bbox" else "segmentation"
    results = [{"image_id": a["image_id"], "category_id": a["category_id"], key: a[key],
                "score": 1.0} for a in gt.dataset["annotations"]]
    evaluation = COCOeval(gt, gt.loadRes(results), iou_type)
    # COCO keeps 100 detections per image; a yard seen from above holds hundreds of objects.
    most = max(len(anns) for anns in gt.imgToAnns.values())
    evaluation.params.maxDets = [1, 10, max(100, most)]
    evaluation.evaluate()
    evaluation.accumulate()
    evaluation.summarize()
    assert mean_ap(evaluation) == 1.0
    assert evaluation.stats[1] == evaluation.stats[2] == 1.0  # AP50, AP75 at maxDets[2]
    assert evaluation.stats[8] == 1.0  # recall


def test_every_annotation_is_the_shards_instance_mask(dataset, coco_json):
    coco = json.loads(coco_json.read_text())
    data = shards(dataset)
    images = {i["id"]: i for i in coco["images"]}
    for ann in coco["annotations"]:
        image = images[ann["image_id"]]
        d = data[image["shard"]]
        frame, camera = image["frame"], image["camera"]
        assert image["global_frame"] == d["frame"][frame]
        truth = d["instance"][frame, camera] == ann["object_id"]
        mask = mask_utils.decode(ann["segmentation"]).astype(bool)
        np.testing.assert_array_equal(mask, truth)
        assert ann["bbox"] == tight_box(truth)
        assert ann["area"] == truth.sum() > 0
        assert ann["iscrowd"] == 0
        assert set(np.unique(d["seg"][frame, camera][truth])) == {ann["category_id"]}
        row = np.flatnonzero((d["box_frame"] == frame) & (d["box_camera"] == camera)
                             & (d["box_id"] == ann["object_id"]))
        assert row.size == 1
        m = row[0]
        assert ann["area"] == d["box_pixels"][m]
        assert ann["truncation"] == pytest.approx(d["box_truncation"][m])
        assert ann["visibility"] == pytest.approx(d["box_visibility"][m])
        corners = np.array(ann["corners"], dtype=float)  # null -> NaN
        np.testing.assert_allclose(corners, d["box_corners"][m], rtol=1e-6, equal_nan=True)
        k = np.flatnonzero(d["object_id"] == ann["object_id"])[0]
        assert ann["object_name"] == d["object_name"][k].decode()
        assert ann["category_id"] == d["object_class"][k]
        np.testing.assert_allclose(ann["box3d"], d["object_box"][frame, k], rtol=1e-6)


def test_images_are_written_as_pngs_equal_to_the_rgb(dataset, tmp_path):
    out, images = tmp_path / "coco.json", tmp_path / "images"
    assert cli.main(["export", "coco", str(dataset), "--out", str(out), "--images",
                     str(images), "--no-progress"]) == 0
    coco = COCO(str(out))
    data = shards(dataset)
    assert coco.imgs[7]["file_name"] == "shard-00001/f0000_c1.png"
    for image in coco.imgs.values():
        png = np.asarray(Image.open(images / image["file_name"]))
        np.testing.assert_array_equal(png, data[image["shard"]]["rgb"][image["frame"],
                                                                        image["camera"]])
    assert len(list(images.rglob("*.png"))) == len(coco.imgs)
    # a second export into the same folders is refused, and allowed with --force
    again = ["export", "coco", str(dataset), "--out", str(tmp_path / "b.json"), "--images",
             str(images), "--no-progress"]
    assert cli.main(again) == 2
    assert not (tmp_path / "b.json").exists()
    assert cli.main([*again, "--force"]) == 0


def test_a_dataset_without_instances_is_refused_with_the_remedy(plain, tmp_path, capsys):
    out = tmp_path / "coco.json"
    assert cli.main(["export", "coco", str(plain), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert re.fullmatch(rf"simgen export: error: {re.escape(str(plain))}: has no instance "
                        r"labels .*re-render it with: simgen render .*--instances .*", err)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_an_existing_output_is_refused_without_force(dataset, tmp_path, capsys):
    out = tmp_path / "coco.json"
    out.write_text("mine")
    assert cli.main(["export", "coco", str(dataset), "--out", str(out), "--no-progress"]) == 2
    assert "already holds a file; add --force" in capsys.readouterr().err
    assert out.read_text() == "mine"
    assert cli.main(["export", "coco", str(dataset), "--out", str(out), "--no-progress",
                     "--force"]) == 0
    assert COCO(str(out)).imgs


@pytest.mark.parametrize("failure", [OSError(errno.ENOSPC, "No space left on device"),
                                     KeyboardInterrupt()], ids=["disk-full", "ctrl-c"])
def test_a_failed_export_leaves_nothing(dataset, tmp_path, monkeypatch, failure):
    """The third PNG fails: the two written before it, their folders, the images folder and
    the JSON are all gone, and no temporary file is left."""
    real_save, calls = Image.Image.save, []

    def save(self, fp, *args, **kwargs):
        calls.append(fp)
        if len(calls) == 3:
            raise failure
        return real_save(self, fp, *args, **kwargs)

    monkeypatch.setattr(Image.Image, "save", save)
    expected = DiskFullError if isinstance(failure, OSError) else KeyboardInterrupt
    with pytest.raises(expected):
        export_coco(dataset, tmp_path / "coco.json", images_dir=tmp_path / "images")
    assert len(calls) == 3
    assert list(tmp_path.iterdir()) == []


def test_an_image_of_a_lens_shard_carries_its_lens_as_opencv_reads_it(dataset, coco_json,
                                                                        tmp_path):
    """Every image of a shard drawn through a lens says so: model, coefficients and K as the
    shard stores them (cv2.projectPoints takes them as they are); a pinhole's says nothing,
    and the lens changes no other key."""
    import shutil

    import cv2
    from conftest import mark_lens

    from simgen.core.lens import Lens

    lens = Lens("brown-conrady", (-0.2, 0.04, 0.0005, -0.0004, 0.0))
    lensed = mark_lens(Path(shutil.copytree(dataset, tmp_path / "lens")), lens)
    out = tmp_path / "lens.json"
    assert cli.main(["export", "coco", str(lensed), "--out", str(out), "--no-progress"]) == 0
    coco, plain = json.loads(out.read_text()), json.loads(coco_json.read_text())
    arrays = shards(lensed)
    assert len(coco["images"]) == len(plain["images"])
    for image, before in zip(coco["images"], plain["images"], strict=True):
        assert "lens" not in before
        got = image.pop("lens")
        assert image == before
        K = arrays[image["shard"]]["K"][image["camera"]]
        assert got == {"model": "brown-conrady", "distortion": list(lens.opencv()),
                       "K": K.tolist()}
        point = np.array([[-3.0, 2.0, 5.0]])  # camera frame, metres
        uv, _ = cv2.projectPoints(point, np.zeros(3), np.zeros(3), np.array(got["K"]),
                                  np.array(got["distortion"]))
        np.testing.assert_allclose(uv[0, 0], lens.project(point[0], K), atol=1e-9)
    assert coco["annotations"] == plain["annotations"]
