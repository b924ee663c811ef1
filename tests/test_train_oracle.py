"""The stride oracle (train/oracle.py): hand-computed cases, and on a dataset's test split."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from train.oracle import cell_shares, dataset_oracle, stride_oracle

REPO = Path(__file__).resolve().parents[1]


def stripes() -> np.ndarray:
    """(8, 32): class 0 in columns 0-15, class 1 in 16-23, class 2 in 24-31."""
    seg = np.zeros((8, 32), np.int64)
    seg[:, 16:24] = 1
    seg[:, 24:] = 2
    return seg


def test_oracle_by_hand():
    names = ("a", "b", "c")
    res = stride_oracle([stripes()], names, strides=(1, 8, 32))
    # stride 8: every cell holds one class, and the bilinear shares switch at cell edges
    assert res[1]["miou"] == 1.0 and res[8]["miou"] == 1.0
    # stride 32: one cell, shares 1/2, 1/4, 1/4: everything is "a", IoU a = 16/32, b = c = 0
    assert res[32]["miou"] == pytest.approx((0.5 + 0 + 0) / 3)
    assert res[32]["per_class_iou"] == {"a": 0.5, "b": 0.0, "c": 0.0}
    assert res[32]["pixels"] == 8 * 32


def test_cell_shares_of_partial_edge_cells_sum_to_one():
    seg = torch.from_numpy(stripes()[None, :, :20])  # (1, 8, 20): 20 = 8 + 8 + 4
    shares = cell_shares(seg, 8, 3)
    assert shares.shape == (1, 3, 1, 3)
    torch.testing.assert_close(shares.sum(1), torch.ones(1, 1, 3))
    assert shares[0, :, 0, 2].tolist() == [0.0, 1.0, 0.0]  # the 4-column edge cell: all "b"


def test_absent_class_is_not_scored_and_ignore_is_left_out():
    seg = stripes()
    seg[:, :2] = 255
    res = stride_oracle([seg], ("a", "b", "c", "d"), strides=(8,))
    assert res[8]["per_class_iou"]["d"] is None
    assert res[8]["pixels"] == 8 * 30


def test_dataset_oracle_on_the_test_split(synthetic_dataset):
    data = synthetic_dataset(frames=10, frames_per_shard=2, height=32, width=40)
    res = dataset_oracle([data], split="test")
    assert res["frames"] == 2  # the last of 5 shards, as the trainer splits them
    miou = {s: r["miou"] for s, r in res["strides"].items()}
    assert set(miou) == {32, 16, 8}
    assert 0 < miou[32] <= miou[16] <= miou[8] <= 1
    assert dataset_oracle([data], split="all")["frames"] == 10


def test_script_prints_one_json_line(synthetic_dataset):
    data = synthetic_dataset(frames=6, frames_per_shard=2, height=32, width=40)
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "stride_oracle.py"), str(data),
                           "--split", "all"], capture_output=True, text=True, check=True)
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(report["oracle_miou"][str(data)]) == {"frames", "stride_32", "stride_16",
                                                     "stride_8"}
    bad = subprocess.run([sys.executable, str(REPO / "scripts" / "stride_oracle.py"),
                          str(data / "nope")], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
