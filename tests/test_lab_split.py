"""Splits between trajectories: the lab's flight plan, and the trainer's explicit split
datasets (``simgen train --data A --data B --val-data C --test-data D``) on tiny real runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lab.scale import UNSEEN_HARBOUR_OFFSET, Flights
from simgen.cli import main

pytest.importorskip("torch")
pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = ["--width-mult", "0.25", "--feature-channels", "16", "--decoder-channels",
        "8,8,8,8,8", "--batch-size", "2", "--no-progress", "--lr", "1e-3", "--epochs", "1"]


@pytest.mark.parametrize("seed", [0, 7])
def test_flight_plan_gives_every_flight_its_own_path(seed: int) -> None:
    plan = Flights(train=3, val=1, test=2, unseen=2).plan(seed)
    assert [f.name for f in plan] == ["train0", "train1", "train2", "val0", "test0", "test1",
                                      "unseen0", "unseen1"]
    trajectories = [(f.harbour_seed, f.path_seed) for f in plan]
    assert len(set(trajectories)) == len(plan)  # no trajectory in two roles
    home = {f.harbour_seed for f in plan if f.role != "unseen"}
    unseen = {f.harbour_seed for f in plan if f.role == "unseen"}
    assert home == {seed} and unseen == {seed + UNSEEN_HARBOUR_OFFSET}


def test_flights_need_a_train_and_a_test_flight() -> None:
    with pytest.raises(ValueError, match="need a train and a test flight"):
        Flights(train=1, test=0)


@pytest.fixture
def flights(synthetic_dataset) -> dict[str, Path]:
    """Four 'flights' of different shard counts (so the split is visible in run.json)."""
    sizes = {"a": 4, "b": 2, "c": 2, "d": 6}
    return {name: synthetic_dataset(name, frames=n, frames_per_shard=2, height=32, width=32,
                                    seed=i)
            for i, (name, n) in enumerate(sizes.items())}


def test_explicit_split_trains_on_every_frame_of_data(flights, tmp_path) -> None:
    from train.api import evaluate

    out = tmp_path / "run"
    a, b, c, d = (str(flights[k]) for k in "abcd")
    assert main(["train", "--data", a, "--data", b, "--val-data", c, "--test-data", d,
                 "--model", "mp-pose", "--out", str(out), *TINY]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["splits"]["train"] == {a: ["shard-00000.h5", "shard-00001.h5"],
                                      b: ["shard-00000.h5"]}
    assert run["splits"]["val"] == {c: ["shard-00000.h5"]}
    assert run["splits"]["test"] == {d: [f"shard-0000{i}.h5" for i in range(3)]}
    assert run["frames"] == {"train": 6, "val": 2}
    config = json.loads((out / "config.json").read_text())
    assert config["val_data"] == [c] and config["test_data"] == [d]
    assert config["val_fraction"] == 0.0 and config["test_fraction"] == 0.0
    # Validation ran on the val flight: it picked best.pt by its mIoU.
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert records[-1]["val_miou"] is not None
    # The test flight is scored whole; no shard of a training flight is held out of training.
    scored = evaluate(out / "best.pt", [d], split="all")
    assert scored["frames"] == 6
    with pytest.raises(Exception, match="no frames"):
        evaluate(out / "best.pt", [a], split="test")


def test_a_split_dataset_that_also_trains_is_refused(flights, tmp_path, capsys) -> None:
    a = str(flights["a"])
    out = tmp_path / "run"
    assert main(["train", "--data", a, "--val-data", a, "--out", str(out), *TINY]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--val-data" in err[0] and a in err[0]
    assert "a split shares no frames" in err[0]
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# A held-out test area and a harbour nobody saw (issue 35), from the trajectories and the
# cameras alone (no rendering)


@pytest.mark.parametrize("scale", ["quick", "cpu"])
def test_validation_and_test_flights_fly_ground_no_training_flight_saw(scale: str) -> None:
    """Every validation and test ring centre lies >= 60 m from every training ring centre (of
    any formation: the warm start trains on all of them), and at most 20 % of the 5 m ground
    cells a held-out camera sees within 100 m were seen by a training camera. The plan before
    issue 35 (one flight area for every role) fails both: its test flights cross the training
    paths and see almost nothing new."""
    from dataclasses import replace

    from lab.experiment import SCALES
    from lab.scale import SHARED_GROUND
    from lab.split import MAX_SEEN_SHARE, MIN_CENTRE_DISTANCE, plan_separations

    formations = ("pose", "circle", "rotation")
    new = plan_separations(SCALES[scale], 0, formations)
    assert len(new) == 6 and all(s.held_out for s in new), new
    old = plan_separations(replace(SCALES[scale], flights=SHARED_GROUND), 0, formations)
    tests = [s for s in old if "-test" in s.flight]
    assert all(s.min_distance < MIN_CENTRE_DISTANCE for s in tests), old
    assert all(s.seen_share > 0.9 for s in tests), old
    assert all(s.seen_share > MAX_SEEN_SHARE for s in old), old


def test_circle_and_rotation_fly_paths_of_their_own() -> None:
    from lab.experiment import SCALES
    from lab.scale import SHARED_GROUND
    from lab.workspace import flight_config
    from simgen.formations import centre_path
    from simgen.harbour import SceneConfig, flight_area

    scale = SCALES["cpu"]
    area = flight_area(SceneConfig(seed=0))
    for flight in scale.flights.plan(0):
        scene_area = flight_area(SceneConfig(seed=flight.harbour_seed, **dict(flight.scene)))
        paths = [centre_path(flight_config(scale, f, flight), scene_area)
                 for f in ("circle", "rotation")]
        assert np.abs(paths[0] - paths[1]).max() > 10.0, flight
    old = SHARED_GROUND.plan(0)[0]
    same = [centre_path(flight_config(scale, f, old), area) for f in ("circle", "rotation")]
    assert np.array_equal(same[0], same[1])


def _road_mask(config, extent=(-420.0, 420.0, -50.0, 450.0), cell=1.0) -> np.ndarray:
    from simgen.harbour.layout import plan_layout

    x0, _, y0, _ = extent
    mask = np.zeros((int((extent[3] - y0) / cell), int((extent[1] - x0) / cell)), bool)
    lay = plan_layout(config)
    tx0, _, tx1, ty1 = lay.terminal
    for road in lay.roads:
        a, b, c, d = road.rect
        if a < tx0 or c > tx1 or d > ty1:
            continue  # the terminal's roads only (not the hinterland's, beyond its fence)
        mask[int((b - y0) / cell):int((d - y0) / cell), int((a - x0) / cell):int((c - x0) / cell)] \
            = True
    return mask


def test_the_unseen_harbour_has_a_road_grid_of_its_own() -> None:
    """The unseen column's harbour (seed + 1000, :data:`lab.scale.UNSEEN_SCENE`) against the
    home harbour: road masks (1 m cells, world frame) of IoU <= 0.3, other block counts, its
    own terminal buildings; the same structure with only another seed (before issue 35)
    shares every road."""
    from lab.experiment import SCALES
    from simgen.harbour import SceneConfig
    from simgen.harbour.layout import plan_layout

    plan = SCALES["cpu"].flights.plan(0)
    home = SceneConfig(seed=plan[0].harbour_seed)
    unseen_flight = next(f for f in plan if f.role == "unseen")
    unseen = SceneConfig(seed=unseen_flight.harbour_seed, **dict(unseen_flight.scene))
    a, b = _road_mask(home), _road_mask(unseen)
    iou = (a & b).sum() / (a | b).sum()
    assert iou <= 0.3, iou
    assert len(plan_layout(home).blocks) != len(plan_layout(unseen).blocks)
    same = _road_mask(SceneConfig(seed=unseen_flight.harbour_seed))
    assert (a & same).sum() / (a | same).sum() == 1.0
    homes = {b.rect for b in plan_layout(home).buildings}
    assert not homes & {b.rect for b in plan_layout(unseen).buildings}
