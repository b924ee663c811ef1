"""Splits between trajectories: the lab's flight plan, and the trainer's explicit split
datasets (``simgen train --data A --data B --val-data C --test-data D``) on tiny real runs."""

from __future__ import annotations

import json
from pathlib import Path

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
