"""The trainer honours ``available``: an unavailable robot sends no messages, and is left out
of the loss and the metrics; ``evaluate`` reports figures per corruption / failure kind."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import torch

from simgen.corrupt import CORRUPTION_CODE, FAILURES, CorruptSettings, corrupt_dataset
from train.api import TrainConfig, evaluate, train
from train.data import FrameDataset, adjacency, open_datasets
from train.loop import loss_of
from train.metrics import GroupMetrics, kind_group
from train.models import build_model

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = dict(width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8),
            batch_size=2, lr=1e-3, progress=False, device="cpu")


def test_adjacency_drops_the_edges_of_an_unavailable_sender():
    pose = np.repeat(np.eye(4)[None], 4, axis=0)
    adj = adjacency(pose, None, np.array([True, False, True, True]))
    assert not adj[1].any()  # robot 1 sends to nobody
    assert adj[:, 1].sum() == 3  # (what it would receive does not matter: it is not scored)
    np.testing.assert_array_equal(adjacency(pose, None, None), ~np.eye(4, dtype=bool))


@pytest.mark.parametrize("model", ["mp", "mp-pose", "mp-att"])
def test_an_unavailable_robot_sends_no_messages(model):
    """The others' outputs do not depend on the unavailable robot's image at all."""
    cfg = TrainConfig(data=("d",), image_size=(32, 32), num_classes=11, num_cameras=3,
                      model=model, task="both", **TINY)
    torch.manual_seed(0)
    net = build_model(cfg).eval()
    image, p_ij = torch.randn(1, 3, 3, 32, 32), torch.randn(1, 3, 3, 9)
    available = np.array([True, False, True])
    adj = torch.from_numpy(adjacency(np.repeat(np.eye(4)[None], 3, 0), None, available))[None]
    other = image.clone()
    other[:, 1] = torch.randn(3, 32, 32) * 5
    with torch.no_grad():
        a, b = net(image, p_ij, adj), net(other, p_ij, adj)
        full = ~torch.eye(3, dtype=torch.bool)[None]
        c = net(other, p_ij, full)
    for k in a:
        torch.testing.assert_close(a[k][:, [0, 2]], b[k][:, [0, 2]])
        assert not torch.equal(a[k][:, [0, 2]], c[k][:, [0, 2]])  # with its edges, it would


def test_loss_leaves_the_unavailable_robot_out():
    cfg = TrainConfig(data=("d",), task="both", smooth_weight=0.1, **TINY)
    torch.manual_seed(1)
    b, n, h, w = 2, 3, 8, 8
    out = {"depth": torch.rand(b, n, h, w) * 50 + 1, "seg": torch.randn(b, n, 11, h, w)}
    batch = {"image": torch.randn(b, n, 3, h, w), "depth": torch.rand(b, n, h, w) * 50 + 1,
             "seg": torch.randint(0, 11, (b, n, h, w)),
             "available": torch.tensor([[True, False, True], [True, True, True]])}
    loss = loss_of(out, batch, cfg)
    changed = {k: v.clone() for k, v in batch.items()}
    changed["depth"][0, 1] = 999.0
    changed["seg"][0, 1] = 0
    out2 = {k: v.clone() for k, v in out.items()}
    out2["depth"][0, 1] = 0.5
    assert loss_of(out2, changed, cfg) == pytest.approx(float(loss))
    # the same as the loss of a "frame" of the 5 available robots
    keep = batch["available"]
    alone = loss_of({k: v[keep][None] for k, v in out.items()},
                    {k: batch[k][keep][None] for k in ("image", "depth", "seg")}, cfg)
    assert float(alone) == pytest.approx(float(loss))
    everyone = loss_of(out, {**batch, "available": torch.ones(b, n, dtype=torch.bool)}, cfg)
    assert float(everyone) != pytest.approx(float(loss))


def test_group_metrics_skip_unavailable_and_split_by_kind():
    b, n, h, w = 1, 3, 4, 4
    gt = torch.full((b, n, h, w), 10.0)
    pred = gt.clone()
    pred[0, 1] = 1000.0  # terrible, but unavailable: must not count
    pred[0, 2] = 12.0
    codes = torch.tensor([[CORRUPTION_CODE["blackout"], CORRUPTION_CODE["dropout"], 0]])
    batch = {"depth": gt, "seg": torch.zeros(b, n, h, w, dtype=torch.long),
             "noisy": codes > 0, "corruption": codes,
             "available": torch.tensor([[True, False, True]])}
    acc = GroupMetrics(("depth",), 11)
    acc.update({"depth": pred}, batch)
    res = acc.result("all", [str(i) for i in range(11)])
    assert res["images"] == 2 and res["abs_rel"] == pytest.approx(0.1)
    assert acc.unavailable == 1
    kinds = acc.by_kind([str(i) for i in range(11)])
    assert set(kinds) == {"blackout", "dropout"}
    assert kinds["dropout"]["cameras"]["images"] == 0 and kinds["dropout"]["frames"] == 1
    assert kinds["dropout"]["others"]["images"] == 1  # camera 2, unperturbed
    assert kinds["blackout"]["cameras"]["abs_rel"] == pytest.approx(0.0)
    assert kind_group(CORRUPTION_CODE["frozen"], "others") == "frozen/others"


def test_train_and_evaluate_on_failures(synthetic_dataset, tmp_path):
    clean = synthetic_dataset("clean", frames=8, frames_per_shard=2, height=32, width=32)
    failed = tmp_path / "failed"
    corrupt_dataset(clean, failed, CorruptSettings(noisy=2, seed=1, corruptions=FAILURES))
    specs = open_datasets([str(failed)])
    ds = FrameDataset(specs, "all")
    unavailable = 0
    for k in range(len(ds)):
        s = ds[k]
        assert s["available"].dtype == torch.bool and s["corruption"].dtype == torch.int64
        for i in np.flatnonzero(~s["available"].numpy()):
            unavailable += 1
            assert not s["adjacency"][i].any()
            assert s["corruption"][i] == CORRUPTION_CODE["dropout"]
    assert unavailable > 0
    with h5py.File(failed / "shard-00000.h5") as f:
        assert "available" in f
    run = train(TrainConfig(data=(str(failed),), out=str(tmp_path / "run"), epochs=1,
                            steps_per_epoch=2, model="mp-pose", task="both", **TINY))
    result = evaluate(run / "last.pt", [str(failed)], device="cpu")
    assert result["unavailable"] == unavailable
    assert set(result["by_kind"]) <= set(FAILURES) and "dropout" in result["by_kind"]
    assert result["by_kind"]["dropout"]["cameras"]["images"] == 0
    assert result["images"] == 8 * 5 - unavailable
    for kind, figures in result["by_kind"].items():
        assert figures["frames"] > 0
        if kind != "dropout":
            assert figures["cameras"]["images"] > 0
