"""Training loop options: lr schedules, best.pt selection, precision, memory format, depth cap,
SyncBatchNorm. Tiny real runs on tiny synthetic shards."""

from __future__ import annotations

import json
import math

import pytest
import torch

from train.api import ConfigError, TrainConfig, evaluate, load_checkpoint, train
from train.checkpoint import load_weights
from train.device import check_sync_bn, convert_sync_bn, cpu_has_bf16
from train.losses import depth_loss
from train.metrics import depth_errors
from train.models import build_model
from train.predict import predict
from train.schedule import lr_factor

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = dict(width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8),
            batch_size=2, lr=1e-3, progress=False, device="cpu")


@pytest.fixture
def dataset(synthetic_dataset):
    return synthetic_dataset("clean", frames=8, frames_per_shard=2, height=32, width=32)


def records(run) -> list[dict]:
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


# ---------------------------------------------------------------------------------------------
# schedules


def test_lr_factor_by_hand():
    constant = [lr_factor("constant", s, 10, warmup_steps=4) for s in (0, 1, 3, 9)]
    assert constant == pytest.approx([0.25, 0.5, 1.0, 1.0])
    # cosine, 2 warm-up steps of 10: then t = (step - 2) / 8
    cosine = [lr_factor("cosine", s, 10, warmup_steps=2) for s in (0, 1, 2, 6, 9)]
    assert cosine == pytest.approx([0.5, 1.0, 1.0, 0.5, (1 + math.cos(math.pi * 7 / 8)) / 2])
    assert lr_factor("constant", 5, 10) == lr_factor("cosine", 0, 10) == 1.0


@pytest.mark.parametrize("total, warmup", [(20, 0), (20, 5), (7, 2)])
def test_onecycle_is_torch_onecycle(total, warmup):
    p = torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.SGD([p], lr=1.0)
    ref = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=1.0, total_steps=total, pct_start=warmup / total if warmup else 0.3,
        cycle_momentum=False)
    expected = []
    for _ in range(total):
        expected.append(opt.param_groups[0]["lr"])
        opt.step()
        ref.step()
    got = [lr_factor("onecycle", s, total, warmup) for s in range(total)]
    assert got == pytest.approx(expected, rel=1e-9)


def test_cosine_schedule_in_a_run_and_across_resume(dataset, tmp_path):
    cfg = TrainConfig(data=(str(dataset),), out=str(tmp_path / "run"), epochs=2,
                      steps_per_epoch=1, schedule="cosine", warmup_steps=1, **TINY)
    train(cfg)
    train(cfg.replace(epochs=4, resume=True))
    # 4 steps, 1 of warm-up: t = (step - 1) / 3 -> factors 1, 1, 0.75, 0.25
    assert [r["lr"] for r in records(tmp_path / "run")] == pytest.approx(
        [1e-3, 1e-3, 7.5e-4, 2.5e-4])


# ---------------------------------------------------------------------------------------------
# best.pt


@pytest.mark.parametrize("select, lower", [("val_miou", False), ("val_abs_rel", True)])
def test_best_pt_is_chosen_by_the_selected_figure(dataset, tmp_path, select, lower):
    run = train(TrainConfig(data=(str(dataset),), out=str(tmp_path / "run"), epochs=4,
                            select=select, **{**TINY, "lr": 3e-3}))
    recs = records(run)
    best_epoch, best, flags = None, None, []
    for r in recs:  # the first epoch always writes best.pt; later ones only when strictly better
        v = r[select]
        flags.append(best is None or (v < best if lower else v > best))
        if flags[-1]:
            best_epoch, best = r["epoch"], v
    assert [r["best"] for r in recs] == flags
    if select == "val_miou":  # here the validation loss falls every epoch, the mIoU does not
        assert not all(flags) and all(b["val_loss"] > a["val_loss"] for a, b in
                                      zip(recs[1:], recs[:-1], strict=True))
    assert load_checkpoint(run / "best.pt")["epoch"] == best_epoch
    assert load_checkpoint(run / "best.pt")["best"] == {"metric": select, "value": best}
    assert json.loads((run / "run.json").read_text())["select"] == select
    assert {r["select"] for r in recs} == {select}


def test_default_selection_by_task(dataset, tmp_path):
    assert TrainConfig(data=("d",), task="depth").selected == "val_abs_rel"
    assert TrainConfig(data=("d",), task="seg").selected == "val_miou"
    assert TrainConfig(data=("d",), task="both").selected == "val_loss"
    run = train(TrainConfig(data=(str(dataset),), out=str(tmp_path / "r"), epochs=1,
                            task="seg", **TINY))
    assert json.loads((run / "run.json").read_text())["select"] == "val_miou"
    assert json.loads((run / "config.json").read_text())["select"] is None  # as given


# ---------------------------------------------------------------------------------------------
# precision and memory format


@pytest.mark.skipif(not cpu_has_bf16(), reason="this CPU has no native bfloat16")
def test_bf16_trains_on_cpu_with_finite_loss(dataset, tmp_path):
    run = train(TrainConfig(data=(str(dataset),), out=str(tmp_path / "run"), epochs=2,
                            precision="bf16", **TINY))
    recs = records(run)
    assert all(math.isfinite(r["train_loss"]) and math.isfinite(r["val_loss"]) for r in recs)
    ckpt = load_checkpoint(run / "last.pt")
    assert {v.dtype for v in ckpt["model"].values() if v.is_floating_point()} == {torch.float32}
    result = evaluate(run / "last.pt", [dataset], split="val", device="cpu")
    assert result["precision"] == "bf16" and math.isfinite(result["abs_rel"])


def test_fp16_on_cpu_is_refused_before_anything_is_written(dataset, tmp_path):
    with pytest.raises(ConfigError, match=r"TrainConfig.precision needs CUDA .*, got 'fp16'"):
        train(TrainConfig(data=(str(dataset),), out=str(tmp_path / "run"),
                          **{**TINY, "device": "cpu"}, precision="fp16"))
    assert not (tmp_path / "run").exists()


def test_memory_formats_compute_the_same_network(dataset, tmp_path):
    cfg = TrainConfig(data=("d",), image_size=(32, 32), num_classes=11, num_cameras=3,
                      **TINY)
    torch.manual_seed(0)
    net = build_model(cfg).eval()
    image, p_ij = torch.randn(2, 3, 3, 32, 32), torch.randn(2, 3, 3, 9)
    adj = ~torch.eye(3, dtype=torch.bool).expand(2, 3, 3)
    with torch.no_grad():
        a = net(image, p_ij, adj)
        b = net.to(memory_format=torch.channels_last)(image, p_ij, adj)
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-4)
    run = train(TrainConfig(data=(str(dataset),), out=str(tmp_path / "run"), epochs=1,
                            memory_format="contiguous", **TINY))
    assert json.loads((run / "run.json").read_text())["memory_format"] == "contiguous"


# ---------------------------------------------------------------------------------------------
# depth cap


def test_max_depth_masks_the_loss_by_hand():
    gt = torch.tensor([2.0, 300.0, 0.0, 4.0]).view(1, 1, 2, 2)
    pred = torch.tensor([2.5, 0.0, 9.0, 4.0]).view(1, 1, 2, 2)
    rgb = torch.zeros(1, 1, 3, 2, 2)
    # valid under a 250 m cap: 2 (off by 0.5: 0.125) and 4 (exact: 0); 300 m is left out
    assert depth_loss(pred, gt, rgb, 0.0, max_depth=250.0).item() == pytest.approx(0.0625)
    # without it: 300 vs 0 is linear, 300 - 0.5
    assert depth_loss(pred, gt, rgb, 0.0).item() == pytest.approx((0.125 + 299.5) / 3)


def test_max_depth_masks_and_clamps_the_metrics_by_hand():
    gt = torch.tensor([[[100.0, 300.0, 200.0]]])
    pred = torch.tensor([[[400.0, 50.0, 0.0]]])
    capped = depth_errors(pred, gt, max_depth=250.0)  # 300 left out; 400 -> 250, 0 -> 1e-3
    assert capped["abs_rel"] == pytest.approx((150 / 100 + (200 - 1e-3) / 200) / 2)
    assert capped["rmse"] == pytest.approx(math.sqrt((150**2 + (200 - 1e-3) ** 2) / 2))
    uncapped = depth_errors(pred, gt)
    assert uncapped["abs_rel"] == pytest.approx((3 + 250 / 300 + (200 - 1e-3) / 200) / 3)


def test_evaluate_reports_the_cap_and_the_uncapped_figures(dataset, tmp_path):
    run = train(TrainConfig(data=(str(dataset),), out=str(tmp_path / "run"), epochs=1,
                            max_depth=15.0, **TINY))
    result = evaluate(run / "best.pt", [dataset], split="val", device="cpu")
    assert result["max_depth"] == 15.0
    p = [predict(run / "best.pt", dataset, index=i, split="val") for i in range(2)]
    pred = torch.cat([torch.from_numpy(q.pred_depth) for q in p])
    gt = torch.cat([torch.from_numpy(q.depth) for q in p])
    assert (gt > 15).any() and ((gt > 0) & (gt <= 15)).any()  # the cap matters here
    for key in ("abs_rel", "rmse", "a1"):
        assert result[key] == pytest.approx(depth_errors(pred, gt, 15.0)[key], rel=1e-5)
        assert result["uncapped"][key] == pytest.approx(depth_errors(pred, gt)[key], rel=1e-5)
    assert result["noisy"]["uncapped"]["images"] == 0
    assert result["clean"]["uncapped"]["images"] == result["uncapped"]["images"] == 10


# ---------------------------------------------------------------------------------------------
# SyncBatchNorm


def test_sync_bn_conversion_keeps_the_checkpoint_loadable():
    cfg = TrainConfig(data=("d",), image_size=(32, 32), num_classes=11, num_cameras=3,
                      **TINY)
    plain = build_model(cfg)
    synced = convert_sync_bn(build_model(cfg))
    kinds = {type(m) for m in synced.modules()}
    assert torch.nn.SyncBatchNorm in kinds and torch.nn.BatchNorm2d not in kinds
    assert synced.state_dict().keys() == plain.state_dict().keys()
    load_weights(plain, synced.state_dict(), "synced")  # strict


def test_sync_bn_needs_cuda_under_ddp():
    cpu = torch.device("cpu")
    check_sync_bn(True, cpu, distributed=False)  # one process: nothing to synchronise
    with pytest.raises(ConfigError, match="TrainConfig.sync_bn needs CUDA"):
        check_sync_bn(True, cpu, distributed=True)
