"""train.predict: one frame through a checkpoint, read the way evaluate reads it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from simgen.core.errors import UsageError
from train.api import TrainConfig, evaluate, train
from train.metrics import depth_errors
from train.predict import Prediction, predict

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = dict(width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8),
            batch_size=2, lr=1e-3, epochs=1, progress=False, device="cpu")


@pytest.fixture
def run(synthetic_dataset, tmp_path):
    data = synthetic_dataset("clean", frames=8, frames_per_shard=2, height=32, width=32)
    out = train(TrainConfig(data=(str(data),), out=str(tmp_path / "run"), **TINY))
    return data, out


def test_predict_agrees_with_evaluate_on_the_same_frames(run):
    data, out = run
    preds = [predict(out / "best.pt", data, index=i, split="val") for i in range(2)]
    p = preds[0]
    assert isinstance(p, Prediction)
    assert p.rgb.shape == (5, 32, 32, 3) and p.rgb.dtype == np.uint8
    assert p.pred_depth.shape == p.depth.shape == (5, 32, 32)
    assert p.pred_seg.shape == p.seg.shape and p.pred_seg.dtype == np.int64
    assert p.noisy.shape == (5,) and not p.noisy.any()
    # the val split holds these two frames: evaluate's depth errors are theirs
    pred = torch.from_numpy(np.concatenate([q.pred_depth for q in preds]))
    gt = torch.from_numpy(np.concatenate([q.depth for q in preds]))
    result = evaluate(out / "best.pt", [data], split="val", device="cpu")
    expected = depth_errors(pred, gt, max_depth=result["max_depth"])
    assert result["abs_rel"] == pytest.approx(expected["abs_rel"], rel=1e-5)
    assert result["rmse"] == pytest.approx(expected["rmse"], rel=1e-5)


def test_predict_errors(run, synthetic_dataset):
    data, out = run
    with pytest.raises(IndexError, match="the val split of .* has 2 frames"):
        predict(out / "best.pt", data, index=2, split="val")
    four = synthetic_dataset("four", cameras=4, height=32, width=32)
    with pytest.raises(UsageError, match="4 cameras, the model was trained with 5"):
        predict(out / "best.pt", four, split="all")
