"""The recipe levers in real tiny runs: --decoder round trips through checkpoints (old ones read
as the paper's), --init, --class-weights, and bit-determinism of the phased loop."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from simgen.core.errors import UsageError
from train.api import TrainConfig, evaluate, load_checkpoint, train
from train.checkpoint import save_atomic
from train.config import ConfigError
from train.data import FrameDataset, class_pixel_counts, open_datasets
from train.losses import seg_loss, sqrt_inverse_weights
from train.predict import predict

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = dict(width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8),
            batch_size=2, lr=1e-3, progress=False, device="cpu", epochs=1)


@pytest.fixture
def dataset(synthetic_dataset):
    return synthetic_dataset("clean", frames=8, frames_per_shard=2, height=32, width=32)


def run(dataset, out, **kw):
    return train(TrainConfig(data=(str(dataset),), out=str(out), **{**TINY, **kw}))


def weights(path, prefix: str = "") -> dict[str, torch.Tensor]:
    return {k: v for k, v in load_checkpoint(path)["model"].items() if k.startswith(prefix)}


def test_training_is_bit_deterministic(dataset, tmp_path):
    # the prefetch thread reads ahead, but the batches and their order are a serial loop's;
    # and frames kept in memory (the default --cache-mb) are the frames read again (b)
    kw = dict(model="mp-pose", decoder="skip", class_weights="sqrt-inv", epochs=2)
    a, b = run(dataset, tmp_path / "a", **kw), run(dataset, tmp_path / "b", cache_mb=0, **kw)
    lines = [[{k: v for k, v in json.loads(line).items() if "second" not in k
               and "per_s" not in k and "wait" not in k}
              for line in (r / "metrics.jsonl").read_text().splitlines()] for r in (a, b)]
    assert lines[0] == lines[1]
    wa, wb = weights(a / "last.pt"), weights(b / "last.pt")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_a_run_resumed_at_an_epoch_boundary_ends_as_one_never_interrupted(dataset, tmp_path,
                                                                         monkeypatch):
    # What an interrupted experiment relies on: last.pt holds the weights and Adam's state,
    # and the data order is the sampler's (seed, epoch), so resuming changes no bit.
    import train.loop

    kw = dict(model="mp-pose", decoder="skip", epochs=3, schedule="cosine", warmup_steps=2)
    whole = run(dataset, tmp_path / "whole", **kw)
    real = train.loop.save_epoch

    def stop_after_the_first(config, data, parts, epoch, *args):
        real(config, data, parts, epoch, *args)
        if epoch == 1:
            raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(train.loop, "save_epoch", stop_after_the_first)
        with pytest.raises(KeyboardInterrupt):
            run(dataset, tmp_path / "cut", **kw)
    cut = run(dataset, tmp_path / "cut", resume=True, **kw)

    def lines(r):
        return [{k: v for k, v in json.loads(line).items() if "second" not in k
                 and "per_s" not in k and "wait" not in k}
                for line in (r / "metrics.jsonl").read_text().splitlines()]

    assert lines(cut) == lines(whole)
    wa, wb = weights(whole / "last.pt"), weights(cut / "last.pt")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


@pytest.mark.parametrize("decoder", ["paper", "skip"])
def test_checkpoint_records_the_decoder_and_evaluate_predict_read_it(dataset, tmp_path,
                                                                     decoder):
    out = run(dataset, tmp_path / decoder, model="mp", decoder=decoder)
    assert load_checkpoint(out / "best.pt")["config"].decoder == decoder
    has_laterals = any(".lateral." in k for k in weights(out / "best.pt"))
    assert has_laterals == (decoder == "skip")
    result = evaluate(out / "best.pt", [dataset], split="val", device="cpu")
    assert result["miou"] is not None
    pred = predict(out / "best.pt", dataset, 0, device="cpu")
    assert pred.pred_seg.shape == pred.seg.shape == (5, 32, 32)


def test_a_checkpoint_from_before_the_flag_loads_as_the_papers_decoder(dataset, tmp_path):
    out = run(dataset, tmp_path / "old", model="baseline", decoder="paper")
    ckpt = torch.load(out / "best.pt", map_location="cpu", weights_only=True)
    for name in ("decoder", "seg_head", "class_weights", "init"):
        del ckpt["config"][name]  # what an older version wrote
    del ckpt["class_weights"]
    save_atomic(ckpt, out / "old.pt")
    # the default decoder is "skip": read as that, the paper weights would not load (strict)
    assert TrainConfig(data=("d",)).decoder == "skip"
    assert load_checkpoint(out / "old.pt")["config"].decoder == "paper"
    old = evaluate(out / "old.pt", [dataset], split="val", device="cpu")
    new = evaluate(out / "best.pt", [dataset], split="val", device="cpu")
    assert old["miou"] == new["miou"] and old["loss"] == new["loss"]


def test_init_starts_the_encoder_from_another_runs_checkpoint(dataset, tmp_path):
    source = run(dataset, tmp_path / "source", model="baseline", decoder="paper", epochs=2)
    # another model and decoder: only the encoder is taken; lr 0 keeps it as loaded
    target = run(dataset, tmp_path / "target", model="mp-pose", decoder="skip", lr=1e-30,
                 init=str(source / "last.pt"))
    src, dst = weights(source / "last.pt", "encoder."), weights(target / "last.pt", "encoder.")
    floats = [k for k in src if src[k].is_floating_point() and "running" not in k]
    assert floats and all(torch.allclose(src[k], dst[k], atol=1e-20) for k in floats)
    fresh = weights(run(dataset, tmp_path / "fresh", model="mp-pose", decoder="skip",
                        lr=1e-30) / "last.pt", "encoder.")
    assert not all(torch.allclose(fresh[k], dst[k]) for k in floats)


def test_init_parts_encoder_decoder_also_starts_the_decoder_not_message_passing(dataset,
                                                                              tmp_path):
    source = run(dataset, tmp_path / "source", model="baseline", decoder="skip", epochs=2)
    target = run(dataset, tmp_path / "target", model="mp-pose", decoder="skip", lr=1e-30,
                 init=str(source / "last.pt"), init_parts="encoder+decoder")
    src, dst = weights(source / "last.pt"), weights(target / "last.pt")
    taken = [k for k in src if src[k].is_floating_point() and "running" not in k]
    assert any(k.startswith("decoder.") for k in taken)
    assert all(torch.allclose(src[k], dst[k], atol=1e-20) for k in taken)
    # the default (encoder) leaves the decoder fresh
    fresh = weights(run(dataset, tmp_path / "encoder-only", model="mp-pose", decoder="skip",
                        lr=1e-30, init=str(source / "last.pt")) / "last.pt", "decoder.")
    assert not all(torch.allclose(fresh[k], dst[k]) for k in fresh if k in src
                   and fresh[k].is_floating_point())


def test_init_parts_of_another_decoder_or_without_init_is_refused(dataset, tmp_path):
    source = run(dataset, tmp_path / "source", model="baseline", decoder="paper")
    out = tmp_path / "target"
    with pytest.raises(UsageError, match=r"--init-parts encoder\+decoder: its decoder was "
                       r"trained with --decoder paper; pass the same, or --init-parts encoder"):
        run(dataset, out, decoder="skip", init=str(source / "last.pt"),
            init_parts="encoder+decoder")
    assert not out.exists()
    with pytest.raises(ConfigError, match="init_parts needs --init CKPT"):
        TrainConfig(data=("d",), init_parts="encoder+decoder")


def test_init_of_another_width_is_refused_before_anything_is_written(dataset, tmp_path):
    source = run(dataset, tmp_path / "source", model="baseline")
    out = tmp_path / "target"
    with pytest.raises(UsageError, match=r"--init .*--width-mult 0.25 .* pass the same"):
        run(dataset, out, width_mult=0.5, init=str(source / "last.pt"))
    assert not out.exists()
    with pytest.raises(UsageError, match="--init .*nope.pt: no such file"):
        run(dataset, out, init=str(tmp_path / "nope.pt"))


def test_sqrt_inverse_weights_by_hand():
    counts = torch.tensor([900, 100, 0])  # shares 0.9, 0.1 and an absent class
    w = sqrt_inverse_weights(counts)
    raw = torch.tensor([1 / 0.9 ** 0.5, 1 / 0.1 ** 0.5])
    expected = raw / (0.9 * raw[0] + 0.1 * raw[1])  # so that sum_k f_k w_k = 1
    torch.testing.assert_close(w[:2], expected.float())
    assert w[2] == w[1]  # an absent class weighs as the rarest present one
    assert float((torch.tensor([0.9, 0.1, 0.0]) * w).sum()) == pytest.approx(1.0)


def test_weighted_cross_entropy_is_the_weighted_mean_by_hand():
    logits = torch.zeros(1, 1, 2, 1, 2)  # uniform over 2 classes: each pixel's term is ln 2
    logits[0, 0, 0, 0, 0] = 1.0  # pixel 0 (class 0) is more confident
    gt = torch.tensor([[[[0, 1]]]])
    w = torch.tensor([1.0, 3.0])
    terms = torch.stack([torch.log(1 + torch.exp(torch.tensor(-1.0))),
                         torch.log(torch.tensor(2.0))])
    expected = (1.0 * terms[0] + 3.0 * terms[1]) / 4.0
    torch.testing.assert_close(seg_loss(logits, gt, w), expected)


def test_class_weights_come_from_the_training_split_and_are_kept(dataset, tmp_path):
    out = run(dataset, tmp_path / "w", model="baseline", class_weights="sqrt-inv")
    recorded = json.loads((out / "run.json").read_text())["class_weights"]
    train_set = FrameDataset(open_datasets([str(dataset)]), "train")
    counts = class_pixel_counts(train_set).double()
    share = (counts / counts.sum()).numpy()
    np.testing.assert_allclose(recorded, sqrt_inverse_weights(counts).numpy(), rtol=1e-6)
    assert float((share * np.asarray(recorded)).sum()) == pytest.approx(1.0, rel=1e-5)
    assert load_checkpoint(out / "last.pt")["class_weights"] == pytest.approx(recorded)
    plain = run(dataset, tmp_path / "plain", model="baseline")
    assert json.loads((plain / "run.json").read_text())["class_weights"] is None
